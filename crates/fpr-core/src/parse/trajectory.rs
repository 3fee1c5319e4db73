//! Reference trajectory files (`trajectories/*.toml`).

use super::table::{FieldErr, Tab, per_coordinate};
use super::{LoadError, LoadErrorKind};
use crate::control::trajectory::{Trajectory, Waypoint};

use std::borrow::ToOwned;
use std::format;
use std::path::Path;
use std::string::{String, ToString};
use std::vec::Vec;
use toml::Table;

/// A parsed trajectory file.
#[derive(Debug, Clone)]
pub struct TrajectoryFile {
    /// Name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// Names of the coordinates, in the order of the values.
    pub coordinates: Vec<String>,
    /// The trajectory.
    pub trajectory: Trajectory,
}

/// Loads a trajectory file: `name`, `description`, `coordinates = [...]`,
/// `continuity` (default 4: the thesis's 9th degree) and `[[waypoint]]` tables with
/// `t` (s), `q` and optional `qd`, `qdd`, `q3`, `q4` (derivatives, one value per coordinate).
pub fn load_trajectory(path: impl AsRef<Path>) -> Result<TrajectoryFile, LoadError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| LoadError {
        file: file.clone(),
        kind: LoadErrorKind::Io(e),
    })?;
    parse_trajectory(&text, &file)
}

/// Like [`load_trajectory`] from the text; `file` names it in errors.
pub fn parse_trajectory(text: &str, file: &str) -> Result<TrajectoryFile, LoadError> {
    let fe = |(field, value, message): FieldErr| LoadError {
        file: file.to_owned(),
        kind: LoadErrorKind::Field { field, value, message },
    };
    let table: Table = text.parse().map_err(|e: toml::de::Error| LoadError {
        file: file.to_owned(),
        kind: LoadErrorKind::Syntax(e.to_string()),
    })?;
    let root = Tab::new(&table, "");
    root.keys(&["name", "description", "coordinates", "continuity", "waypoint"])
        .map_err(fe)?;
    let name = root.string("name").map_err(fe)?;
    let description = root.opt_string("description").map_err(fe)?.unwrap_or_default();
    let coordinates = root.strings("coordinates").map_err(fe)?;
    let n = coordinates.len();
    if n == 0 {
        return Err(fe(("coordinates".into(), "[]".into(), "required".into())));
    }
    let continuity = root.opt_num("continuity", 4.0).map_err(fe)?;
    if continuity.fract() != 0.0 || !(0.0..=5.0).contains(&continuity) {
        return Err(fe((
            "continuity".into(),
            continuity.to_string(),
            "expected an integer in 0..=5".into(),
        )));
    }
    let mut wps = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    for (i, wt) in root.tables("waypoint").map_err(fe)?.into_iter().enumerate() {
        let w = Tab::new(wt, format!("waypoint[{i}]"));
        w.keys(&["t", "q", "qd", "qdd", "q3", "q4", "note"]).map_err(fe)?;
        let t = w.num("t").map_err(fe)?;
        if !(t > last_t) {
            return Err(fe((
                w.f("t"),
                t.to_string(),
                "waypoint times must strictly increase".into(),
            )));
        }
        last_t = t;
        let mut values = std::vec![[0.0; 6]; n];
        for (d, key) in ["q", "qd", "qdd", "q3", "q4"].iter().enumerate() {
            if d > 0 && w.get(key).is_none() {
                continue;
            }
            let v = per_coordinate(&w, key, n, None).map_err(fe)?;
            for c in 0..n {
                values[c][d] = v[c];
            }
        }
        wps.push(Waypoint { t, values });
    }
    if wps.is_empty() {
        return Err(fe((
            "waypoint".into(),
            "(missing)".into(),
            "at least one [[waypoint]] is required".into(),
        )));
    }
    let trajectory =
        Trajectory::new(&wps, continuity as usize).map_err(|e| fe(("waypoint".into(), "…".into(), e.to_string())))?;
    // Every segment must evaluate to finite values: waypoints far too close in time for
    // their values overflow the polynomials (found by the input fuzzer).
    let mut out = std::vec![[0.0; 6]; n];
    for (i, pair) in wps.windows(2).enumerate() {
        let (t0, t1) = (pair[0].t, pair[1].t);
        for k in 0..=8 {
            trajectory.eval(t0 + (t1 - t0) * k as f64 / 8.0, &mut out);
            if out.iter().flatten().any(|x| !x.is_finite()) {
                return Err(fe((
                    std::format!("waypoint[{i}].t"),
                    t0.to_string(),
                    std::format!(
                        "the segment to waypoint[{}] (t = {t1}) evaluates to non-finite values: waypoints too close in time for their values",
                        i + 1
                    ),
                )));
            }
        }
    }
    Ok(TrajectoryFile {
        name,
        description,
        coordinates,
        trajectory,
    })
}
