//! TOML helpers shared by the file formats of [`crate::parse`]: a table view that
//! names every field by its path, refuses unknown keys and reads numbers or
//! expressions (`"-2*pi/3"`), so each error names the field and the value.

use std::borrow::ToOwned;
use std::fmt;
use std::format;
use std::string::{String, ToString};
use std::vec::Vec;
use toml::{Table, Value};

/// A field error before the file is known: `(field path, value as written, what was expected)`.
pub(crate) type FieldErr = (String, String, String);

/// An error on `field` with its `value` and what was expected.
pub(crate) fn err<T>(field: &str, value: impl fmt::Display, message: &str) -> Result<T, FieldErr> {
    Err((field.to_owned(), value.to_string(), message.to_owned()))
}

/// A TOML table with its path (`body.B1`, `controller.outer`; empty at the root),
/// which names the fields in errors.
pub(crate) struct Tab<'a> {
    /// The table.
    pub(crate) t: &'a Table,
    /// Its path, `.`-separated.
    pub(crate) path: String,
}

impl<'a> Tab<'a> {
    pub(crate) fn new(t: &'a Table, path: impl Into<String>) -> Self {
        Self { t, path: path.into() }
    }
    pub(crate) fn f(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_owned()
        } else {
            format!("{}.{key}", self.path)
        }
    }
    pub(crate) fn keys(&self, allowed: &[&str]) -> Result<(), FieldErr> {
        for k in self.t.keys() {
            if !allowed.contains(&k.as_str()) {
                return err(
                    &self.f(k),
                    "…",
                    &format!("unknown key (allowed here: {})", allowed.join(", ")),
                );
            }
        }
        Ok(())
    }
    pub(crate) fn get(&self, key: &str) -> Option<&'a Value> {
        self.t.get(key)
    }
    pub(crate) fn string(&self, key: &str) -> Result<String, FieldErr> {
        match self.get(key) {
            Some(Value::String(s)) => Ok(s.clone()),
            Some(v) => err(&self.f(key), v, "expected a string"),
            None => err(&self.f(key), "(missing)", "required"),
        }
    }
    pub(crate) fn opt_string(&self, key: &str) -> Result<Option<String>, FieldErr> {
        match self.get(key) {
            None => Ok(None),
            Some(_) => self.string(key).map(Some),
        }
    }
    pub(crate) fn num(&self, key: &str) -> Result<f64, FieldErr> {
        match self.get(key) {
            Some(v) => number(&self.f(key), v),
            None => err(&self.f(key), "(missing)", "required"),
        }
    }
    pub(crate) fn opt_num(&self, key: &str, default: f64) -> Result<f64, FieldErr> {
        match self.get(key) {
            Some(v) => number(&self.f(key), v),
            None => Ok(default),
        }
    }
    pub(crate) fn array<const N: usize>(&self, key: &str) -> Result<[f64; N], FieldErr> {
        let field = self.f(key);
        match self.get(key) {
            Some(Value::Array(a)) if a.len() == N => {
                let mut out = [0.0; N];
                for (i, v) in a.iter().enumerate() {
                    out[i] = number(&format!("{field}[{i}]"), v)?;
                }
                Ok(out)
            }
            Some(v) => err(&field, v, &format!("expected an array of {N} numbers")),
            None => err(&field, "(missing)", "required"),
        }
    }
    pub(crate) fn strings(&self, key: &str) -> Result<Vec<String>, FieldErr> {
        let field = self.f(key);
        match self.get(key) {
            None => Ok(Vec::new()),
            Some(Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(i, v)| match v {
                    Value::String(s) => Ok(s.clone()),
                    _ => err(&format!("{field}[{i}]"), v, "expected a string"),
                })
                .collect(),
            Some(v) => err(&field, v, "expected an array of strings"),
        }
    }
    pub(crate) fn table(&self, key: &str) -> Result<Option<Tab<'a>>, FieldErr> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Table(t)) => Ok(Some(Tab::new(t, self.f(key)))),
            Some(v) => err(&self.f(key), v, "expected a table"),
        }
    }
    pub(crate) fn tables(&self, key: &str) -> Result<Vec<&'a Table>, FieldErr> {
        match self.get(key) {
            None => Ok(Vec::new()),
            Some(Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(i, v)| match v {
                    Value::Table(t) => Ok(t),
                    _ => err(&format!("{}[{i}]", self.f(key)), v, "expected a table ([[{key}]])"),
                })
                .collect(),
            Some(v) => err(&self.f(key), v, &format!("expected an array of tables ([[{key}]])")),
        }
    }
}

/// The largest magnitude of any number of a robot, controller or trajectory file
/// (ours): physical values of flying robots are many orders of magnitude below it
/// (lengths of metres, masses of kilograms, speeds of 10³ rad/s), and the dynamics
/// square lengths and the trajectories raise times to the 9th power, so much larger
/// values overflow to infinities (found by the input fuzzer, `tests/tests/fuzz.rs`).
pub(crate) const MAX_MAGNITUDE: f64 = 1e6;

/// A finite number of magnitude at most [`MAX_MAGNITUDE`] — a float, an integer or an
/// expression string (`"pi/2"`) — at `field`.
pub(crate) fn number(field: &str, v: &Value) -> Result<f64, FieldErr> {
    let x = match v {
        Value::Float(x) => *x,
        Value::Integer(i) => *i as f64,
        Value::String(s) => match crate::expr::eval(s) {
            Some(x) => x,
            None => return err(field, v, "expected a number or an expression such as \"-2*pi/3\""),
        },
        _ => return err(field, v, "expected a number"),
    };
    if !x.is_finite() {
        return err(field, v, "expected a finite number");
    }
    if x.abs() > MAX_MAGNITUDE {
        return err(field, v, "magnitude above 1e6: out of scale for a robot (SI units)");
    }
    Ok(x)
}

/// A number or an array of `n` numbers (a scalar is repeated).
pub(crate) fn per_coordinate(t: &Tab<'_>, key: &str, n: usize, default: Option<f64>) -> Result<Vec<f64>, FieldErr> {
    let field = t.f(key);
    match t.get(key) {
        None => match default {
            Some(d) => Ok(std::vec![d; n]),
            None => err(&field, "(missing)", "required"),
        },
        Some(Value::Array(a)) => {
            if a.len() != n {
                return err(
                    &field,
                    format!("{} entries", a.len()),
                    &format!("expected {n} entries (or one number)"),
                );
            }
            a.iter()
                .enumerate()
                .map(|(i, v)| number(&format!("{field}[{i}]"), v))
                .collect()
        }
        Some(v) => Ok(std::vec![number(&field, v)?; n]),
    }
}
