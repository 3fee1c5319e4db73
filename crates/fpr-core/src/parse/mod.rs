//! Robot description files (`robots/*.toml`, feature `std`).
//!
//! Human-written TOML, SI units. Angles and lengths may be numbers or simple
//! expressions in strings (`"pi/2"`, `"-2*pi/3"`). Every table refuses unknown
//! keys; every error names the file, the field and the value. Layout:
//!
//! ```toml
//! name = "three_drones"
//! gravity = 9.81                       # optional, m/s², default 9.81
//! coordinates = ["x", "y", "z", "phi", "theta", "psi", "q1", "q2", "q3"]
//!
//! [[body]]                             # one per DHKK row
//! name = "V1"
//! ant = "world"                        # antecedent body, or "world"
//! joint = "prismatic"                  # "revolute" | "prismatic" | "fixed"
//! q = "z"                              # coordinate moved by the joint (not for "fixed")
//! gamma = 0.0                          # DHKK γ, b, α, d, θ, r (default 0; θ, r constant parts)
//! alpha = "-pi/2"
//! part = "passive"                     # or "drone" (default "passive")
//! [body.inertia]                       # optional (virtual bodies have none)
//! mass = 0.6
//! first_moment = [0.24, 0.0, 0.0]      # Khalil MX MY MZ (kg·m), with
//! inertia = [1e-5, 0.106, 0.106, 0, 0, 0]  # XX YY ZZ XY XZ YZ at the frame origin
//! # or: com = [0.4, 0, 0] and inertia_com = [...] at the centre of mass
//!
//! [[drone]]
//! name = "D1"
//! attachment = "spherical"             # at the drone's centre of mass O_i ...
//! body = "B1"
//! point = [0.8, 0.0, 0.0]              # O_i in the body frame
//! mass = 1.5
//! inertia = [0.015, 0.015, 0.03, 0, 0, 0]  # at O_i, drone frame
//! # ... or attachment = "rigid": body = "<drone body>", origin, x_axis, z_axis of F_d
//! [drone.rotors]
//! k_t = 1.5e-5                         # N·s²
//! k_d = 5e-7                           # N·m·s²
//! d = 0.3                              # adjacent-rotor distance, m
//! spin = [1, 1, -1, -1]                # default: rotors 1, 2 direct (§1.1.1)
//! speed_min = 100.0                    # rad/s
//! speed_max = 900.0
//!
//! [passive]                            # optional: q_p subset and force axes
//! coordinates = ["y", "z", "phi", "q2"]
//! force_axes = ["y", "z"]
//!
//! [[attitude]]                         # optional: rows of Ψ (§3.2.4)
//! name = "phi2"
//! terms = { phi = 1, q2 = 1, q3 = 1 }
//!
//! [controller]                         # free-form, read by the controllers
//! ```

use crate::description::*;
use crate::error::ModelError;
use crate::model::Model;
use std::borrow::ToOwned;
use std::fmt;
use std::format;
use std::path::Path;
use std::string::{String, ToString};
use std::vec::Vec;
use toml::{Table, Value};

/// What went wrong loading a robot file.
#[derive(Debug)]
pub enum LoadErrorKind {
    /// The file could not be read.
    Io(std::io::Error),
    /// The file is not valid TOML.
    Syntax(String),
    /// A field is missing, unknown, or of the wrong type.
    Field {
        /// Field path, e.g. `body.B1.alpha`.
        field: String,
        /// The value as written (or `(missing)`).
        value: String,
        /// What was expected.
        message: String,
    },
    /// The description is well formed but refused by [`Model::from_description`].
    Model(ModelError),
}

/// Error loading a robot file: the file and what is wrong in it.
#[derive(Debug)]
pub struct LoadError {
    /// The file (as given).
    pub file: String,
    /// What is wrong.
    pub kind: LoadErrorKind,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            LoadErrorKind::Io(e) => write!(f, "{}: cannot read: {e}", self.file),
            LoadErrorKind::Syntax(e) => write!(f, "{}: invalid TOML: {e}", self.file),
            LoadErrorKind::Field { field, value, message } => {
                write!(f, "{}: field `{field}` = {value}: {message}", self.file)
            }
            LoadErrorKind::Model(e) => write!(f, "{}: {e}", self.file),
        }
    }
}

impl std::error::Error for LoadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.kind {
            LoadErrorKind::Io(e) => Some(e),
            LoadErrorKind::Model(e) => Some(e),
            _ => None,
        }
    }
}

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
    Ok((model, rf))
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

type FieldErr = (String, String, String);

fn err<T>(field: &str, value: impl fmt::Display, message: &str) -> Result<T, FieldErr> {
    Err((field.to_owned(), value.to_string(), message.to_owned()))
}

struct Tab<'a> {
    t: &'a Table,
    path: String,
}

impl<'a> Tab<'a> {
    fn new(t: &'a Table, path: impl Into<String>) -> Self {
        Self { t, path: path.into() }
    }
    fn f(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_owned()
        } else {
            format!("{}.{key}", self.path)
        }
    }
    fn keys(&self, allowed: &[&str]) -> Result<(), FieldErr> {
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
    fn get(&self, key: &str) -> Option<&'a Value> {
        self.t.get(key)
    }
    fn string(&self, key: &str) -> Result<String, FieldErr> {
        match self.get(key) {
            Some(Value::String(s)) => Ok(s.clone()),
            Some(v) => err(&self.f(key), v, "expected a string"),
            None => err(&self.f(key), "(missing)", "required"),
        }
    }
    fn opt_string(&self, key: &str) -> Result<Option<String>, FieldErr> {
        match self.get(key) {
            None => Ok(None),
            Some(_) => self.string(key).map(Some),
        }
    }
    fn num(&self, key: &str) -> Result<f64, FieldErr> {
        match self.get(key) {
            Some(v) => number(&self.f(key), v),
            None => err(&self.f(key), "(missing)", "required"),
        }
    }
    fn opt_num(&self, key: &str, default: f64) -> Result<f64, FieldErr> {
        match self.get(key) {
            Some(v) => number(&self.f(key), v),
            None => Ok(default),
        }
    }
    fn array<const N: usize>(&self, key: &str) -> Result<[f64; N], FieldErr> {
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
    fn strings(&self, key: &str) -> Result<Vec<String>, FieldErr> {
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
    fn table(&self, key: &str) -> Result<Option<Tab<'a>>, FieldErr> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Table(t)) => Ok(Some(Tab::new(t, self.f(key)))),
            Some(v) => err(&self.f(key), v, "expected a table"),
        }
    }
    fn tables(&self, key: &str) -> Result<Vec<&'a Table>, FieldErr> {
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

fn number(field: &str, v: &Value) -> Result<f64, FieldErr> {
    match v {
        Value::Float(x) => Ok(*x),
        Value::Integer(i) => Ok(*i as f64),
        Value::String(s) => match crate::expr::eval(s) {
            Some(x) => Ok(x),
            None => err(field, v, "expected a number or an expression such as \"-2*pi/3\""),
        },
        _ => err(field, v, "expected a number"),
    }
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

// ---------------------------------------------------------------------------
// Controller parameters from the `[controller]` table.

use crate::control::Controller;
use crate::control::adaptive::AdaptiveParams;
use crate::control::butterworth::Butterworth;
use crate::control::cascade::Cascade;
use crate::control::cascade::{CascadeParams, OuterLaw};
use crate::control::pid::PidParams;
use crate::control::sliding_mode::SlidingModeParams;
use crate::control::two_drone::{LateralParams, TwoDrone, TwoDroneParams};
use std::boxed::Box;

/// A number or an array of `n` numbers (a scalar is repeated).
fn per_coordinate(t: &Tab<'_>, key: &str, n: usize, default: Option<f64>) -> Result<Vec<f64>, FieldErr> {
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

fn pid_from(o: &Tab<'_>, n: usize) -> Result<PidParams, FieldErr> {
    o.keys(&["kp", "kd", "ki", "integral_limit"])?;
    let g = PidParams {
        kp: per_coordinate(o, "kp", n, None)?,
        kd: per_coordinate(o, "kd", n, None)?,
        ki: per_coordinate(o, "ki", n, Some(0.0))?,
        integral_limit: per_coordinate(o, "integral_limit", n, Some(f64::INFINITY))?,
    };
    g.validate()
        .map_err(|e| (o.path.clone(), "…".to_owned(), e.to_owned()))?;
    Ok(g)
}

fn filter_from(t: &Tab<'_>, dt: f64) -> Result<Butterworth, FieldErr> {
    t.keys(&["order", "cutoff_hz"])?;
    let order = t.num("order")?;
    if order.fract() != 0.0 || order < 1.0 {
        return err(&t.f("order"), order, "expected a positive integer");
    }
    let fc = t.num("cutoff_hz")?;
    Butterworth::new(order as usize, fc, dt).map_err(|e| (t.f("cutoff_hz"), fc.to_string(), e.to_string()))
}

fn adaptive_from(t: &Tab<'_>) -> Result<AdaptiveParams, FieldErr> {
    t.keys(&[
        "lambda_p",
        "lambda_i",
        "k_sigma",
        "gamma",
        "alpha_min",
        "alpha_max",
        "integral_limit",
    ])?;
    let d = AdaptiveParams::thesis();
    let a = AdaptiveParams {
        lambda_p: t.opt_num("lambda_p", d.lambda_p)?,
        lambda_i: t.opt_num("lambda_i", d.lambda_i)?,
        k_sigma: t.opt_num("k_sigma", d.k_sigma)?,
        gamma: t.opt_num("gamma", d.gamma)?,
        alpha_min: t.opt_num("alpha_min", d.alpha_min)?,
        alpha_max: t.opt_num("alpha_max", d.alpha_max)?,
        integral_limit: t.opt_num("integral_limit", d.integral_limit)?,
    };
    a.validate()
        .map_err(|e| (t.path.clone(), "…".to_owned(), e.to_owned()))?;
    Ok(a)
}

fn inner_from(t: &Tab<'_>, n: usize) -> Result<SlidingModeParams, FieldErr> {
    t.keys(&["lambda", "lambda_i", "ks", "epsilon"])?;
    let p = SlidingModeParams {
        lambda: per_coordinate(t, "lambda", n, None)?,
        lambda_i: per_coordinate(t, "lambda_i", n, Some(0.0))?,
        ks: per_coordinate(t, "ks", n, None)?,
        epsilon: per_coordinate(t, "epsilon", n, None)?,
    };
    p.validate()
        .map_err(|e| (t.path.clone(), "…".to_owned(), e.to_owned()))?;
    Ok(p)
}

fn controller_err(e: FieldErr) -> LoadError {
    LoadError {
        file: String::new(),
        kind: LoadErrorKind::Field {
            field: e.0,
            value: e.1,
            message: e.2,
        },
    }
}

/// Chapter-2 cascade parameters (spherical-drone robots) from the file's
/// `[controller]` table, thesis defaults for absent keys. Keys: `outer = { kp, kd, ki,
/// integral_limit }` (numbers or one per `q_p` coordinate), `law = "pid" | "adaptive"`,
/// `adaptive = { lambda_p, … }`, `inner = { lambda, lambda_i, ks, epsilon }` (one per
/// drone angle or a number), `filter = { order, cutoff_hz }`, `min_vertical_thrust`,
/// `workspace = { q_min, q_max }`. `file_name` names the file in errors.
pub fn cascade_params(file: &RobotFile, model: &Model, dt: f64, file_name: &str) -> Result<CascadeParams, LoadError> {
    let name = |mut e: LoadError| {
        e.file = file_name.to_owned();
        e
    };
    let mut p = CascadeParams::thesis(model, dt)
        .map_err(|e| name(controller_err(("controller".into(), "…".into(), e.to_string()))))?;
    let c = Tab::new(&file.controller, "controller");
    let res: Result<(), FieldErr> = (|| {
        c.keys(&[
            "kind",
            "outer",
            "law",
            "adaptive",
            "inner",
            "filter",
            "min_vertical_thrust",
            "workspace",
        ])?;
        let np = model.np();
        if let Some(o) = c.table("outer")? {
            p.outer = OuterLaw::Pid(pid_from(&o, np)?);
        }
        match c.opt_string("law")?.as_deref() {
            None | Some("pid") => {}
            Some("adaptive") => {
                let a = match c.table("adaptive")? {
                    Some(t) => adaptive_from(&t)?,
                    None => AdaptiveParams::thesis(),
                };
                p.outer = OuterLaw::Adaptive(a);
            }
            Some(o) => return err(&c.f("law"), format!("\"{o}\""), "expected \"pid\" or \"adaptive\""),
        }
        if let Some(i) = c.table("inner")? {
            p.inner = inner_from(&i, 3 * model.n_drones())?;
        }
        if let Some(f) = c.table("filter")? {
            p.filter = filter_from(&f, dt)?;
        }
        p.min_vertical_thrust = c.opt_num("min_vertical_thrust", p.min_vertical_thrust)?;
        if let Some(w) = c.table("workspace")? {
            w.keys(&["q_min", "q_max"])?;
            p.q_min = per_coordinate(&w, "q_min", np, Some(f64::NEG_INFINITY))?;
            p.q_max = per_coordinate(&w, "q_max", np, Some(f64::INFINITY))?;
        }
        Ok(())
    })();
    res.map_err(|e| name(controller_err(e)))?;
    p.validate(model)
        .map_err(|e| name(controller_err(("controller".into(), "…".into(), e.to_string()))))?;
    Ok(p)
}

/// Two-drone controller parameters from the file's `[controller]` table (thesis
/// defaults for absent keys). Keys: `lateral = { kp_x, kd_x, kp_psi, kd_psi,
/// handover_close, handover_far }`, `outer_adaptive = { lambda_p, … }` or `outer_pid
/// = { kp, kd, ki }`, `inner = { lambda, lambda_i, ks, epsilon }` (rows θ1, φ1, φ2, θ2;
/// θ, φ1, φ2 without the pivot),
/// `filter_theta`, `filter_phi = { order, cutoff_hz }`, `min_vertical_thrust`,
/// `workspace = { q_min, q_max }` (on `q_x`).
pub fn two_drone_params(
    file: &RobotFile,
    model: &Model,
    dt: f64,
    file_name: &str,
) -> Result<TwoDroneParams, LoadError> {
    let name = |mut e: LoadError| {
        e.file = file_name.to_owned();
        e
    };
    let mut p = TwoDroneParams::thesis(model, dt)
        .map_err(|e| name(controller_err(("controller".into(), "…".into(), e.to_string()))))?;
    let c = Tab::new(&file.controller, "controller");
    let res: Result<(), FieldErr> = (|| {
        c.keys(&[
            "kind",
            "lateral",
            "outer_adaptive",
            "outer_pid",
            "inner",
            "filter_theta",
            "filter_phi",
            "min_vertical_thrust",
            "workspace",
        ])?;
        if let Some(l) = c.table("lateral")? {
            l.keys(&["kp_x", "kd_x", "kp_psi", "kd_psi", "handover_close", "handover_far"])?;
            let d = LateralParams::thesis();
            p.lateral = LateralParams {
                kp_x: l.opt_num("kp_x", d.kp_x)?,
                kd_x: l.opt_num("kd_x", d.kd_x)?,
                kp_psi: l.opt_num("kp_psi", d.kp_psi)?,
                kd_psi: l.opt_num("kd_psi", d.kd_psi)?,
                handover_close: l.opt_num("handover_close", d.handover_close)?,
                handover_far: l.opt_num("handover_far", d.handover_far)?,
            };
        }
        if let Some(a) = c.table("outer_adaptive")? {
            p.outer = OuterLaw::Adaptive(adaptive_from(&a)?);
        }
        if let Some(o) = c.table("outer_pid")? {
            if c.get("outer_adaptive").is_some() {
                return err(&c.f("outer_pid"), "…", "give either outer_adaptive or outer_pid");
            }
            p.outer = OuterLaw::Pid(pid_from(&o, 4)?);
        }
        if let Some(i) = c.table("inner")? {
            // One gain per controlled angle row: 4 with the pivot (θ1 φ1 φ2 θ2), 3 without (θ φ1 φ2).
            p.inner = inner_from(&i, p.inner.len())?;
        }
        if let Some(f) = c.table("filter_theta")? {
            p.filter_theta = filter_from(&f, dt)?;
        }
        if let Some(f) = c.table("filter_phi")? {
            p.filter_phi = filter_from(&f, dt)?;
        }
        p.min_vertical_thrust = c.opt_num("min_vertical_thrust", p.min_vertical_thrust)?;
        if let Some(w) = c.table("workspace")? {
            w.keys(&["q_min", "q_max"])?;
            let lo = per_coordinate(&w, "q_min", 4, Some(f64::NEG_INFINITY))?;
            let hi = per_coordinate(&w, "q_max", 4, Some(f64::INFINITY))?;
            p.q_min.copy_from_slice(&lo);
            p.q_max.copy_from_slice(&hi);
        }
        Ok(())
    })();
    res.map_err(|e| name(controller_err(e)))?;
    p.validate(model)
        .map_err(|e| name(controller_err(("controller".into(), "…".into(), e.to_string()))))?;
    Ok(p)
}

/// Builds a law from a robot file's `[controller]` table for a model at tick `dt`, s;
/// the last argument names the file in errors.
pub type LawBuilder = fn(&RobotFile, &Model, f64, &str) -> Result<Box<dyn Controller>, LoadError>;

/// A control law a robot file can select with `[controller] kind = "name"`.
#[derive(Debug, Clone, Copy)]
pub struct Law {
    /// The value of `kind` (also [`Controller::name`]).
    pub name: &'static str,
    /// Builds the law from the file's `[controller]` table for `model` at tick `dt`
    /// (s); the last argument names the file in errors.
    pub build: LawBuilder,
}

fn build_cascade(file: &RobotFile, model: &Model, dt: f64, name: &str) -> Result<Box<dyn Controller>, LoadError> {
    let p = cascade_params(file, model, dt, name)?;
    Cascade::new(p, model)
        .map(|c| Box::new(c) as Box<dyn Controller>)
        .map_err(|e| model_refused(name, e.to_string()))
}

fn build_two_drone(file: &RobotFile, model: &Model, dt: f64, name: &str) -> Result<Box<dyn Controller>, LoadError> {
    let p = two_drone_params(file, model, dt, name)?;
    TwoDrone::new(p, model)
        .map(|c| Box::new(c) as Box<dyn Controller>)
        .map_err(|e| model_refused(name, e.to_string()))
}

fn model_refused(file: &str, message: String) -> LoadError {
    let mut e = controller_err(("controller".into(), "…".into(), message));
    e.file = file.to_owned();
    e
}

/// Every control law, by name: a new law is one line here (and its file in
/// [`crate::control`]).
pub const LAWS: &[Law] = &[
    Law {
        name: "cascade",
        build: build_cascade,
    },
    Law {
        name: "two_drone",
        build: build_two_drone,
    },
];

/// The law that flies `model`: the one named by the file's `[controller] kind`, or
/// else the one the robot's structure calls for — the chapter-2 cascade when every
/// drone is attached by a spherical joint and the forces are 3-D
/// ([`crate::control::cascade::supports`]), the two-drone controller otherwise.
/// `file_name` names the file in errors (an unknown `kind` lists the laws).
pub fn controller_law(file: &RobotFile, model: &Model, file_name: &str) -> Result<&'static Law, LoadError> {
    let c = Tab::new(&file.controller, "controller");
    let kind = c.opt_string("kind").map_err(|e| {
        let mut e = controller_err(e);
        e.file = file_name.to_owned();
        e
    })?;
    let name = match kind.as_deref() {
        Some(k) => k,
        None if crate::control::cascade::supports(model) && model.n_spherical() == model.n_drones() => "cascade",
        None => "two_drone",
    };
    LAWS.iter().find(|l| l.name == name).ok_or_else(|| {
        let names: Vec<String> = LAWS.iter().map(|l| format!("\"{}\"", l.name)).collect();
        let mut e = controller_err((
            "controller.kind".into(),
            format!("\"{name}\""),
            format!("expected one of {}", names.join(", ")),
        ));
        e.file = file_name.to_owned();
        e
    })
}

/// The controller of the robot file (the one factory of the simulator, the daemon and
/// the Python package): the law of [`controller_law`] with its parameters from the
/// `[controller]` table (thesis defaults for absent keys), for a tick `dt`, s.
/// `file_name` names the file in errors.
pub fn controller(file: &RobotFile, model: &Model, dt: f64, file_name: &str) -> Result<Box<dyn Controller>, LoadError> {
    (controller_law(file, model, file_name)?.build)(file, model, dt, file_name)
}

// ---------------------------------------------------------------------------
// Reference trajectories (`trajectories/*.toml`).

use crate::control::trajectory::{Trajectory, Waypoint};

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
    Ok(TrajectoryFile {
        name,
        description,
        coordinates,
        trajectory,
    })
}
