//! Tiny arithmetic-expression evaluator for angles and lengths written in robot
//! files: numbers, `pi`, `+ - * /`, parentheses, unary minus (e.g. `"-2*pi/3"`).

/// Evaluates `s`; `None` if it is not a valid expression or not finite.
pub(crate) fn eval(s: &str) -> Option<f64> {
    let b = s.as_bytes();
    let mut p = Parser { b, i: 0 };
    let v = p.sum()?;
    p.ws();
    if p.i == b.len() && v.is_finite() { Some(v) } else { None }
}

struct Parser<'a> {
    b: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn ws(&mut self) {
        while self.i < self.b.len() && self.b[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.b.get(self.i).copied()
    }
    fn sum(&mut self) -> Option<f64> {
        let mut v = self.product()?;
        loop {
            match self.peek() {
                Some(b'+') => {
                    self.i += 1;
                    v += self.product()?;
                }
                Some(b'-') => {
                    self.i += 1;
                    v -= self.product()?;
                }
                _ => return Some(v),
            }
        }
    }
    fn product(&mut self) -> Option<f64> {
        let mut v = self.unary()?;
        loop {
            match self.peek() {
                Some(b'*') => {
                    self.i += 1;
                    v *= self.unary()?;
                }
                Some(b'/') => {
                    self.i += 1;
                    v /= self.unary()?;
                }
                _ => return Some(v),
            }
        }
    }
    fn unary(&mut self) -> Option<f64> {
        match self.peek()? {
            b'-' => {
                self.i += 1;
                Some(-self.unary()?)
            }
            b'+' => {
                self.i += 1;
                self.unary()
            }
            b'(' => {
                self.i += 1;
                let v = self.sum()?;
                if self.peek()? != b')' {
                    return None;
                }
                self.i += 1;
                Some(v)
            }
            b'p' => {
                if self.b[self.i..].starts_with(b"pi") {
                    self.i += 2;
                    Some(core::f64::consts::PI)
                } else {
                    None
                }
            }
            _ => self.number(),
        }
    }
    fn number(&mut self) -> Option<f64> {
        let start = self.i;
        while self.i < self.b.len() {
            let c = self.b[self.i];
            let exp_sign = (c == b'-' || c == b'+') && self.i > start && matches!(self.b[self.i - 1], b'e' | b'E');
            if c.is_ascii_digit() || c == b'.' || c == b'e' || c == b'E' || exp_sign {
                self.i += 1;
            } else {
                break;
            }
        }
        core::str::from_utf8(&self.b[start..self.i]).ok()?.parse().ok()
    }
}

#[cfg(test)]
mod tests {
    use super::eval;
    use core::f64::consts::PI;

    #[test]
    fn expressions() {
        assert_eq!(eval("pi/2"), Some(PI / 2.0));
        assert_eq!(eval("-2*pi/3"), Some(-2.0 * PI / 3.0));
        assert_eq!(eval(" 4 * pi / 3 "), Some(4.0 * PI / 3.0));
        assert_eq!(eval("-(pi/2) + 1e-1"), Some(-(PI / 2.0) + 0.1));
        assert_eq!(eval("1.5e-5"), Some(1.5e-5));
        assert_eq!(eval("pi/"), None);
        assert_eq!(eval("p"), None);
        assert_eq!(eval("1/0"), None);
        assert_eq!(eval("2 pi"), None);
    }
}
