//! Robot files (`robots/*.toml`): the layout is in [`crate::parse`].

use super::table::{FieldErr, Tab, err, number};
use super::{LoadError, LoadErrorKind};
use crate::description::*;
use crate::model::Model;
use std::borrow::ToOwned;
use std::format;
use std::path::Path;
use std::string::ToString;
use std::vec::Vec;
use toml::{Table, Value};

/// A parsed robot file.
#[derive(Debug, Clone)]
pub struct RobotFile {
    /// The robot description.
    pub description: RobotDescription,
    /// The `[controller]` table, kept raw for the controllers (empty if absent).
    pub controller: Table,
}

/// Loads, parses and validates a robot file into a [`Model`] (and its raw controller table).
pub fn load(path: impl AsRef<Path>) -> Result<(Model, RobotFile), LoadError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| LoadError {
        file: file.clone(),
        kind: LoadErrorKind::Io(e),
    })?;
    load_str(&text, &file)
}

/// Like [`load`] from the file's text; `file` names it in errors.
pub fn load_str(text: &str, file: &str) -> Result<(Model, RobotFile), LoadError> {
    let rf = parse_str(text, file)?;
    let model = Model::from_description(&rf.description).map_err(|e| LoadError {
        file: file.to_owned(),
        kind: LoadErrorKind::Model(e),
    })?;
    check_mass_matrix(&model).map_err(|e| LoadError {
        file: file.to_owned(),
        kind: LoadErrorKind::Model(e),
    })?;
    Ok((model, rf))
}

/// The generalized inertia matrix `M(q = 0)` of the whole tree must be finite and
/// positive definite: every body valid on its own (checked by
/// [`Model::from_description`]) can still make a robot whose joints are not independent
/// (two prismatic joints along one axis, a revolute joint about an axis through a
/// point mass only) or whose scales overflow (found by the input fuzzer,
/// `tests/tests/fuzz.rs`). Such a model would fail every dynamics evaluation later.
fn check_mass_matrix(model: &Model) -> Result<(), crate::error::ModelError> {
    use crate::error::{ModelError, ModelErrorKind};
    let mut d = crate::Data::new(model);
    let q = std::vec![0.0; model.nq()];
    let bad = |value: std::string::String| ModelError {
        field: "body".into(),
        value,
        kind: ModelErrorKind::Invalid(
            "the generalized inertia matrix M(q = 0) is not positive definite: joints that are not independent, or masses or lengths out of scale",
        ),
    };
    crate::kinematics::forward_kinematics(model, &mut d, &q).map_err(|e| bad(e.to_string()))?;
    crate::dynamics::mass_matrix(model, &mut d, crate::model::InertiaSet::Full);
    let m = &d.mass_matrix;
    if !m.iter().all(|x| x.is_finite()) {
        return Err(bad("M(q = 0) with non-finite entries".into()));
    }
    let scale = m.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    match m.clone().cholesky() {
        // A squared pivot 1e-14 below the largest entry is rank loss in floating point
        // (a light marker on a free joint, 1e-12 kg·m² beside a 1.7 kg drone, is 6e-13).
        Some(c) if c.l().diagonal().iter().all(|p| p * p > 1e-14 * scale) => Ok(()),
        _ => Err(bad(format!("M(q = 0) (largest entry {scale:.3e})"))),
    }
}

/// Parses a robot file's text into a description (no semantic validation).
pub fn parse_str(text: &str, file: &str) -> Result<RobotFile, LoadError> {
    let table: Table = text.parse().map_err(|e: toml::de::Error| LoadError {
        file: file.to_owned(),
        kind: LoadErrorKind::Syntax(e.to_string()),
    })?;
    parse_table(&table).map_err(|(field, value, message)| LoadError {
        file: file.to_owned(),
        kind: LoadErrorKind::Field { field, value, message },
    })
}

fn parse_table(t: &Table) -> Result<RobotFile, FieldErr> {
    let root = Tab::new(t, "");
    root.keys(&[
        "name",
        "description",
        "gravity",
        "coordinates",
        "body",
        "drone",
        "passive",
        "attitude",
        "controller",
    ])?;
    let name = root.string("name")?;
    if let Some(v) = root.get("description")
        && !v.is_str()
    {
        return err("description", v, "expected a string");
    }
    let gravity = root.opt_num("gravity", crate::STANDARD_GRAVITY)?;
    let coordinates = root.strings("coordinates")?;
    if coordinates.is_empty() {
        return err("coordinates", "[]", "required: the generalized coordinates, in order");
    }
    let mut bodies = Vec::new();
    for (i, bt) in root.tables("body")?.into_iter().enumerate() {
        bodies.push(parse_body(i, bt)?);
    }
    if bodies.is_empty() {
        return err("body", "(missing)", "at least one [[body]] is required");
    }
    let mut drones = Vec::new();
    for (i, dt) in root.tables("drone")?.into_iter().enumerate() {
        drones.push(parse_drone(i, dt)?);
    }
    if drones.is_empty() {
        return err("drone", "(missing)", "at least one [[drone]] is required");
    }
    let passive = match root.table("passive")? {
        None => PassiveModelDescription {
            coordinates: Vec::new(),
            force_axes: Vec::new(),
        },
        Some(p) => {
            p.keys(&["coordinates", "force_axes"])?;
            PassiveModelDescription {
                coordinates: p.strings("coordinates")?,
                force_axes: p.strings("force_axes")?,
            }
        }
    };
    let mut attitude = Vec::new();
    for (i, at) in root.tables("attitude")?.into_iter().enumerate() {
        let a = Tab::new(at, format!("attitude[{i}]"));
        a.keys(&["name", "terms"])?;
        let name = a.string("name")?;
        let Some(terms) = a.table("terms")? else {
            return err(&a.f("terms"), "(missing)", "required");
        };
        let mut v = Vec::new();
        for (k, val) in terms.t {
            v.push((k.clone(), number(&terms.f(k), val)?));
        }
        attitude.push(AttitudeCoordinateDescription { name, terms: v });
    }
    let controller = match root.table("controller")? {
        Some(c) => c.t.clone(),
        None => Table::new(),
    };
    Ok(RobotFile {
        description: RobotDescription {
            name,
            gravity,
            coordinates,
            bodies,
            drones,
            passive,
            attitude,
        },
        controller,
    })
}

fn parse_body(i: usize, bt: &Table) -> Result<BodyDescription, FieldErr> {
    let tmp = Tab::new(bt, format!("body[{i}]"));
    let name = tmp.string("name")?;
    let b = Tab::new(bt, format!("body.{name}"));
    b.keys(&[
        "name", "ant", "joint", "q", "mu", "gamma", "b", "alpha", "d", "theta", "r", "inertia", "part", "note",
    ])?;
    let joint = match b.string("joint")?.as_str() {
        "revolute" => JointKind::Revolute,
        "prismatic" => JointKind::Prismatic,
        "fixed" => JointKind::Fixed,
        other => {
            return err(
                &b.f("joint"),
                format!("\"{other}\""),
                "expected \"revolute\", \"prismatic\" or \"fixed\"",
            );
        }
    };
    let part = match b.opt_string("part")?.as_deref() {
        None | Some("passive") => BodyPart::Passive,
        Some("drone") => BodyPart::Drone,
        Some(other) => {
            return err(
                &b.f("part"),
                format!("\"{other}\""),
                "expected \"passive\" or \"drone\"",
            );
        }
    };
    let actuated = match b.get("mu") {
        None => false,
        Some(Value::Integer(0)) => false,
        Some(Value::Integer(1)) => true,
        Some(v) => return err(&b.f("mu"), v, "expected 0 (passive) or 1 (actuated)"),
    };
    let inertia = match b.table("inertia")? {
        None => InertialParameters::default(),
        Some(it) => {
            it.keys(&["mass", "first_moment", "inertia", "com", "inertia_com"])?;
            let mass = it.num("mass")?;
            let khalil = it.get("first_moment").is_some() || it.get("inertia").is_some();
            let com = it.get("com").is_some() || it.get("inertia_com").is_some();
            match (khalil, com) {
                (true, false) => InertialParameters {
                    mass,
                    first_moment: it.array("first_moment")?,
                    inertia: it.array("inertia")?,
                },
                (false, true) => InertialParameters::from_com(mass, it.array("com")?, it.array("inertia_com")?),
                _ => {
                    return err(
                        &it.f("inertia"),
                        "…",
                        "give either first_moment + inertia (Khalil, at the frame origin) or com + inertia_com",
                    );
                }
            }
        }
    };
    Ok(BodyDescription {
        name,
        ant: b.string("ant")?,
        joint,
        coordinate: b.opt_string("q")?,
        actuated,
        gamma: b.opt_num("gamma", 0.0)?,
        b: b.opt_num("b", 0.0)?,
        alpha: b.opt_num("alpha", 0.0)?,
        d: b.opt_num("d", 0.0)?,
        theta: b.opt_num("theta", 0.0)?,
        r: b.opt_num("r", 0.0)?,
        inertia,
        part,
    })
}

fn parse_drone(i: usize, dt: &Table) -> Result<DroneDescription, FieldErr> {
    let tmp = Tab::new(dt, format!("drone[{i}]"));
    let name = tmp.string("name")?;
    let d = Tab::new(dt, format!("drone.{name}"));
    let kind = d.string("attachment")?;
    let attachment = match kind.as_str() {
        "spherical" => {
            d.keys(&[
                "name",
                "attachment",
                "body",
                "point",
                "mass",
                "inertia",
                "rotors",
                "note",
            ])?;
            AttachmentDescription::Spherical {
                body: d.string("body")?,
                point: d.array("point")?,
                mass: d.num("mass")?,
                inertia: d.array("inertia")?,
            }
        }
        "rigid" => {
            d.keys(&[
                "name",
                "attachment",
                "body",
                "origin",
                "x_axis",
                "z_axis",
                "rotors",
                "note",
            ])?;
            AttachmentDescription::Rigid {
                body: d.string("body")?,
                origin: d.array("origin")?,
                x_axis: d.array("x_axis")?,
                z_axis: d.array("z_axis")?,
            }
        }
        other => {
            return err(
                &d.f("attachment"),
                format!("\"{other}\""),
                "expected \"spherical\" or \"rigid\"",
            );
        }
    };
    let Some(r) = d.table("rotors")? else {
        return err(&d.f("rotors"), "(missing)", "required");
    };
    r.keys(&["k_t", "k_d", "d", "spin", "speed_min", "speed_max"])?;
    let spin = match r.get("spin") {
        None => [1, 1, -1, -1],
        Some(Value::Array(a)) if a.len() == 4 => {
            let mut s = [0i8; 4];
            for (k, v) in a.iter().enumerate() {
                s[k] = match v {
                    Value::Integer(1) => 1,
                    Value::Integer(-1) => -1,
                    _ => {
                        return err(&format!("{}[{k}]", r.f("spin")), v, "expected 1 (direct) or -1");
                    }
                };
            }
            s
        }
        Some(v) => return err(&r.f("spin"), v, "expected an array of 4 spins (1 or -1)"),
    };
    let rotors = RotorsDescription {
        k_t: r.num("k_t")?,
        k_d: r.num("k_d")?,
        d: r.num("d")?,
        spin,
        speed_min: r.num("speed_min")?,
        speed_max: r.num("speed_max")?,
    };
    Ok(DroneDescription {
        name,
        attachment,
        rotors,
    })
}
