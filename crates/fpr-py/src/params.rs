//! Keyword overrides of a robot file's `[controller]` table.
//!
//! Overrides use the file's own schema (`fpr_core::parse::cascade_params`,
//! `two_drone_params`): `outer={"kp": 5.0}`, `law="adaptive"`, `inner={"ks": [..]}`.
//! A dict merges into the file's table of the same name (keys not given keep the file's
//! values), any other value replaces the entry, `None` removes it (back to the thesis
//! default). The merged table is then validated by the core loader, so an unknown key or
//! an invalid value is refused with the same message as in a file (field path and value).

use crate::errors::{Error, Result};
use numpy::PyUntypedArray;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};
use toml::{Table, Value};

/// A Python value as a TOML value (`field` names it in errors).
pub(crate) fn to_toml(v: &Bound<'_, PyAny>, field: &str) -> Result<Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(Value::Boolean(v.extract::<bool>().unwrap_or(false)));
    }
    if v.is_instance_of::<PyInt>() {
        return match v.extract::<i64>() {
            Ok(i) => Ok(Value::Integer(i)),
            Err(_) => Err(Error::parameter(field, Some(repr(v)), "integer out of range")),
        };
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(v.extract::<f64>().unwrap_or(f64::NAN)));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(Value::String(v.extract::<String>().unwrap_or_default()));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = Table::new();
        for (k, x) in d.iter() {
            let Ok(k) = k.extract::<String>() else {
                return Err(Error::parameter(field, Some(repr(&k)), "table keys must be strings"));
            };
            let sub = format!("{field}.{k}");
            t.insert(k, to_toml(&x, &sub)?);
        }
        return Ok(Value::Table(t));
    }
    // numpy arrays and scalars: through their Python values.
    if v.is_instance_of::<PyUntypedArray>() || v.hasattr("dtype").unwrap_or(false) {
        let list = v
            .call_method0("tolist")
            .map_err(|_| Error::parameter(field, Some(repr(v)), "cannot convert this array"))?;
        return to_toml(&list, field);
    }
    if !v.is_instance_of::<PyString>()
        && let Ok(seq) = v.try_iter()
    {
        let mut out = Vec::new();
        for (i, x) in seq.enumerate() {
            let x = x.map_err(|_| Error::parameter(field, Some(repr(v)), "cannot iterate"))?;
            out.push(to_toml(&x, &format!("{field}[{i}]"))?);
        }
        return Ok(Value::Array(out));
    }
    Err(Error::parameter(
        field,
        Some(repr(v)),
        "expected a number, a string, a boolean, a sequence of numbers or a dict",
    ))
}

fn repr(v: &Bound<'_, PyAny>) -> String {
    v.repr().map(|r| r.to_string()).unwrap_or_else(|_| "?".to_owned())
}

/// Merges `value` into `table[key]` (dicts merge key by key, `None` removes).
fn merge(table: &mut Table, key: &str, value: Option<Value>) {
    match value {
        None => {
            table.remove(key);
        }
        Some(Value::Table(new)) => match table.get_mut(key) {
            Some(Value::Table(old)) => {
                for (k, v) in new {
                    merge(old, &k, Some(v));
                }
            }
            _ => {
                table.insert(key.to_owned(), Value::Table(new));
            }
        },
        Some(v) => {
            table.insert(key.to_owned(), v);
        }
    }
}

/// `base` with the keyword overrides merged in; `prefix` names the table in errors
/// (`"controller"`).
pub(crate) fn merged(base: &Table, overrides: Option<&Bound<'_, PyDict>>, prefix: &str) -> Result<Table> {
    let mut t = base.clone();
    if let Some(d) = overrides {
        for (k, v) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| Error::parameter(prefix, Some(repr(&k)), "keywords must be strings"))?;
            let field = format!("{prefix}.{k}");
            let v = if v.is_none() { None } else { Some(to_toml(&v, &field)?) };
            merge(&mut t, &k, v);
        }
    }
    Ok(t)
}

/// The robot file's text with its `[controller]` table replaced by `controller`.
pub(crate) fn with_controller(text: &str, file: &str, controller: Table) -> Result<String> {
    let mut root: Table = text
        .parse()
        .map_err(|e: toml::de::Error| Error::Value(format!("{file}: invalid TOML: {e}")))?;
    if controller.is_empty() {
        root.remove("controller");
    } else {
        root.insert("controller".to_owned(), Value::Table(controller));
    }
    toml::to_string(&root).map_err(|e| Error::Value(format!("{file}: cannot write the robot file back: {e}")))
}
