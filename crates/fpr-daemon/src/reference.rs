//! The reference the controller tracks in each mode (pure, no allocation in
//! [`Ramp::eval`]): rest-to-rest quintic ramps for take-off and landing, a frozen point
//! for hold. Not a control law: it only shapes the setpoint handed to
//! `fpr_core::control::two_drone::step`.

/// A point of the reference in `q_x = [y_1 z_1 y_2 z_2]` (m, m/s, m/s², `F_o`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefPoint {
    /// `q_x`, m.
    pub q: [f64; 4],
    /// `q̇_x`, m/s.
    pub qd: [f64; 4],
    /// `q̈_x`, m/s².
    pub qdd: [f64; 4],
}

impl RefPoint {
    /// At rest at `q`.
    pub fn still(q: [f64; 4]) -> Self {
        Self {
            q,
            ..Default::default()
        }
    }
}

/// Rest-to-rest move from `from` to `to` starting at `t0` (s), quintic profile
/// `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` (zero rate and acceleration at both ends), then rest at
/// `to`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ramp {
    from: [f64; 4],
    to: [f64; 4],
    t0: f64,
    duration: f64,
}

impl Ramp {
    /// A ramp lasting `max(min_time, largest coordinate change / speed)` (speed in m/s,
    /// > 0).
    pub fn new(from: [f64; 4], to: [f64; 4], t0: f64, speed: f64, min_time: f64) -> Self {
        let d = from.iter().zip(&to).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max);
        // Peak rate of the quintic is 1.875 × the mean rate.
        let t = if speed > 0.0 { 1.875 * d / speed } else { 0.0 };
        Self {
            from,
            to,
            t0,
            duration: t.max(min_time).max(0.0),
        }
    }

    /// Duration, s.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// End of the move, s.
    pub fn end(&self) -> f64 {
        self.t0 + self.duration
    }

    /// Target.
    pub fn target(&self) -> [f64; 4] {
        self.to
    }

    /// The reference at `t`.
    pub fn eval(&self, t: f64) -> RefPoint {
        if self.duration <= 0.0 || t >= self.end() {
            return RefPoint::still(self.to);
        }
        let tau = ((t - self.t0) / self.duration).clamp(0.0, 1.0);
        let s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
        let ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / self.duration;
        let dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (self.duration * self.duration);
        let mut p = RefPoint::default();
        for k in 0..4 {
            let d = self.to[k] - self.from[k];
            p.q[k] = self.from[k] + s * d;
            p.qd[k] = ds * d;
            p.qdd[k] = dds * d;
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_is_rest_to_rest_and_respects_the_speed() {
        let from = [-0.45, 0.2, 0.45, 0.2];
        let to = [-0.45, 1.2, 0.45, 1.2];
        let r = Ramp::new(from, to, 2.0, 0.5, 1.0);
        assert!((r.duration() - 1.875 * 1.0 / 0.5).abs() < 1e-12);
        assert_eq!(r.eval(0.0), RefPoint::still(from));
        assert_eq!(r.eval(2.0).q, from);
        assert_eq!(r.eval(2.0).qd, [0.0; 4]);
        let mid = r.eval(2.0 + r.duration() / 2.0);
        assert!((mid.q[1] - 0.7).abs() < 1e-12);
        assert!((mid.qd[1] - 0.5).abs() < 1e-12, "peak rate = speed");
        assert!(mid.qdd[1].abs() < 1e-9);
        assert_eq!(r.eval(r.end() + 1.0), RefPoint::still(to));
        // Numerical derivative agrees with the rate.
        let t = 2.0 + 0.3 * r.duration();
        let h = 1e-6;
        let num = (r.eval(t + h).q[3] - r.eval(t - h).q[3]) / (2.0 * h);
        assert!((num - r.eval(t).qd[3]).abs() < 1e-6);
        let numa = (r.eval(t + h).qd[3] - r.eval(t - h).qd[3]) / (2.0 * h);
        assert!((numa - r.eval(t).qdd[3]).abs() < 1e-5);
    }

    #[test]
    fn short_moves_take_the_minimum_time() {
        let r = Ramp::new([0.0; 4], [0.0, 0.01, 0.0, 0.0], 0.0, 0.5, 2.0);
        assert_eq!(r.duration(), 2.0);
    }
}
