//! `fpr.Controller`: the thesis's controllers (chapter-2 cascade, two-drone controller)
//! with the gains of the robot file's `[controller]` table and keyword overrides.

use crate::convert::{ArrayArg, Buf};
use crate::errors::{Error, Len, Result};
use crate::params;
use crate::record::Record;
use crate::robot::Robot;
use fpr_core::Model;
use fpr_core::control::adaptive::AdaptiveParams;
use fpr_core::control::butterworth::Butterworth;
use fpr_core::control::cascade::{Cascade, CascadeStatus, OuterLaw};
use fpr_core::control::pid::PidParams;
use fpr_core::control::rotor_command::RotorCommand;
use fpr_core::control::sliding_mode::SlidingModeParams;
use fpr_core::control::two_drone::{TwoDrone, TwoDroneStatus};
use fpr_core::control::{Controller as CoreController, Estimate, Reference, ReferenceSpace, Signal};
use fpr_core::linalg::PinvReport;
use fpr_core::parse;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyMapping};
use std::sync::Arc;

/// The controller flying a robot (parameters + state): any law of
/// `fpr_core::control`, built by `fpr_core::parse::controller`.
pub(crate) type Law = Box<dyn CoreController>;

/// Parameters for `model` from the file's `[controller]` table merged with overrides.
pub(crate) fn build_law(model: &Model, file_text: &str, file: &str, table: &toml::Table, dt: f64) -> Result<Law> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(Error::parameter(
            "dt",
            Some(dt.to_string()),
            "expected a positive number of seconds",
        ));
    }
    let mut rf = parse::parse_str(file_text, file)?;
    rf.controller = table.clone();
    parse::controller(&rf, model, dt, file).map_err(Error::from_controller)
}

fn rotors(rec: &mut Record, cmds: &[RotorCommand]) {
    let n = cmds.len();
    let mut v = Vec::with_capacity(4 * n);
    for c in cmds {
        v.extend_from_slice(&c.omega);
    }
    rec.put("omega", &[n, 4], &v);
    let thrust: Vec<f64> = cmds.iter().map(|c| c.thrust).collect();
    rec.put("rotor_thrust", &[n], &thrust);
    let m: Vec<f64> = cmds.iter().flat_map(|c| c.moment).collect();
    rec.put("rotor_moment", &[n, 3], &m);
    let clamped: Vec<bool> = cmds.iter().map(|c| c.thrust_clamped).collect();
    rec.flags("thrust_clamped", &[n], &clamped);
    let tilt: Vec<f64> = cmds.iter().map(|c| c.tilt_scale).collect();
    rec.put("tilt_scale", &[n], &tilt);
    let yaw: Vec<f64> = cmds.iter().map(|c| c.yaw_scale).collect();
    rec.put("yaw_scale", &[n], &yaw);
}

fn pinv(rec: &mut Record, p: &PinvReport) {
    rec.flag("pinv_via_svd", p.via_svd);
    rec.scalar("pinv_sigma_min", p.sigma_min);
    rec.scalar("pinv_sigma_max", p.sigma_max);
    rec.flag("pinv_damped", p.damped);
}

/// Appends the cascade's status (one sample).
pub(crate) fn record_cascade(rec: &mut Record, st: &CascadeStatus) {
    let (np, n) = (st.e_p.len(), st.thrust.len());
    for (name, v) in [
        ("e_p", &st.e_p),
        ("ed_p", &st.ed_p),
        ("sigma_p", &st.sigma_p),
        ("nu_p", &st.nu_p),
        ("nu", &st.nu),
    ] {
        rec.put(name, &[np], v);
    }
    rec.put("nu_j", &[st.nu_j.len()], &st.nu_j);
    rec.put("thrust_desired", &[n], &st.thrust_desired);
    rec.put("thrust", &[n], &st.thrust);
    for (name, v) in [
        ("qa_desired_raw", &st.qa_desired_raw),
        ("qa_desired", &st.qa_desired),
        ("qa_desired_rate", &st.qa_desired_rate),
        ("qa_desired_accel", &st.qa_desired_accel),
        ("e_a", &st.e_a),
        ("sigma_a", &st.sigma_a),
        ("moment", &st.moment),
    ] {
        rec.put(name, &[3 * n], v);
    }
    rec.put("alpha_hat", &[n], &st.alpha_hat);
    rotors(rec, &st.rotors);
    pinv(rec, &st.pinv);
    let f = st.flags;
    rec.flag("invalid_input", f.invalid_input);
    rec.flag("setpoint_clamped", f.setpoint_clamped);
    rec.flag("vertical_thrust_clamped", f.vertical_thrust_clamped);
    rec.flag("rotor_saturated", f.rotor_saturated);
    rec.flag("near_singular", f.near_singular);
    rec.flag("model_singular", f.model_singular);
}

/// Appends the two-drone controller's status (one sample; `na` angle rows).
pub(crate) fn record_two_drone(rec: &mut Record, st: &TwoDroneStatus, na: usize) {
    for (name, v) in [
        ("q_x", &st.q_x),
        ("e_x", &st.e_x),
        ("ed_x", &st.ed_x),
        ("sigma_x", &st.sigma_x),
        ("nu_x", &st.nu_x),
        ("nu", &st.nu),
        ("nu_j", &st.nu_j),
    ] {
        rec.put(name, &[4], v);
    }
    rec.put("f_x", &[2], &st.f_x);
    rec.scalar("handover", st.handover);
    rec.put("x_g", &[2], &st.x_g);
    rec.scalar("e_psi", st.e_psi);
    rec.scalar("nu_psi", st.nu_psi);
    rec.put("thrust_desired", &[2], &st.thrust_desired);
    rec.put("thrust", &[2], &st.thrust);
    for (name, v) in [
        ("qa_desired_raw", &st.qa_desired_raw),
        ("qa_desired", &st.qa_desired),
        ("qa_desired_rate", &st.qa_desired_rate),
        ("qa_desired_accel", &st.qa_desired_accel),
        ("e_a", &st.e_a),
        ("sigma_a", &st.sigma_a),
    ] {
        rec.put(name, &[na], &v[..na]);
    }
    let m: Vec<f64> = st.moment.iter().flatten().copied().collect();
    rec.put("moment", &[2, 3], &m);
    rec.put("alpha_hat", &[2], &st.alpha_hat);
    rotors(rec, &st.rotors);
    pinv(rec, &st.pinv);
    let f = st.flags;
    rec.flag("invalid_input", f.invalid_input);
    rec.flag("setpoint_clamped", f.setpoint_clamped);
    rec.flag("vertical_thrust_clamped", f.vertical_thrust_clamped);
    rec.flag("rotor_saturated", f.rotor_saturated);
    rec.flag("near_singular", f.near_singular);
}

/// Appends the status of a law other than the thesis's two (its log signals, rotor
/// commands and flags).
fn record_signals(rec: &mut Record, law: &dyn CoreController) {
    law.signals(&mut |sig| match sig {
        Signal::Scalar(name, v) => rec.scalar(name, v),
        Signal::Vector(name, v) => rec.put(name.trim_end_matches('_'), &[v.len()], v),
    });
    rotors(rec, law.rotors());
    let f = law.flags();
    rec.flag("invalid_input", f.invalid_input);
    rec.flag("setpoint_clamped", f.setpoint_clamped);
    rec.flag("vertical_thrust_clamped", f.vertical_thrust_clamped);
    rec.flag("rotor_saturated", f.rotor_saturated);
    rec.flag("near_singular", f.near_singular);
    rec.flag("model_singular", f.model_singular);
}

/// Appends the last tick's status of `law` (one sample).
pub(crate) fn record_status(rec: &mut Record, law: &dyn CoreController) {
    let any = law.as_any();
    if let Some(c) = any.downcast_ref::<Cascade>() {
        record_cascade(rec, &c.state.status);
    } else if let Some(c) = any.downcast_ref::<TwoDrone>() {
        record_two_drone(rec, &c.state.status, c.angles());
    } else {
        record_signals(rec, law);
    }
}

/// Rotor speeds of the last tick, `[ω_1..ω_4]` per drone.
fn omega(law: &dyn CoreController, out: &mut Buf) {
    law.rotors().iter().for_each(|r| out.extend(&r.omega));
}

/// The status of one tick, kept as the Rust struct; converted to numpy on first access.
#[derive(Debug)]
enum StatusData {
    Cascade(Box<CascadeStatus>),
    TwoDrone(Box<TwoDroneStatus>, usize),
    /// Another law: a copy of it, its signals recorded on first access.
    Other(Law),
}

impl StatusData {
    fn of(law: &dyn CoreController) -> Self {
        let any = law.as_any();
        if let Some(c) = any.downcast_ref::<Cascade>() {
            Self::Cascade(Box::new(c.state.status.clone()))
        } else if let Some(c) = any.downcast_ref::<TwoDrone>() {
            Self::TwoDrone(Box::new(c.state.status.clone()), c.angles())
        } else {
            Self::Other(law.boxed_clone())
        }
    }
}

/// Signals of one controller tick (:meth:`Controller.step`), a read-only mapping:
/// ``status["nu_j"]`` or ``status.nu_j`` (numpy arrays; floats and bools for scalars),
/// ``status.keys()``, ``status.as_dict()``. The arrays are made on first access.
///
/// Cascade (``n`` drones, ``n_p`` passive coordinates): ``e_p``, ``ed_p``, ``sigma_p``,
/// ``nu_p``, ``nu`` ``(n_p,)``; ``nu_j`` ``(3n,)`` (world forces at the ``O_i``, N);
/// ``thrust_desired``, ``thrust`` ``(n,)`` (N); ``qa_desired_raw``, ``qa_desired``,
/// ``qa_desired_rate``, ``qa_desired_accel``, ``e_a``, ``sigma_a``, ``moment``
/// ``(3n,)``; ``alpha_hat`` ``(n,)``; flag ``model_singular``. Two-drone: ``q_x``,
/// ``e_x``, ``ed_x``, ``sigma_x``, ``nu_x``, ``nu``, ``nu_j`` ``(4,)``; ``f_x``, ``x_g``
/// ``(2,)``; ``handover``, ``e_psi``, ``nu_psi``; ``thrust_desired``, ``thrust``,
/// ``alpha_hat`` ``(2,)``; ``qa_desired*``, ``e_a``, ``sigma_a`` ``(n_angles,)``;
/// ``moment`` ``(2, 3)``. Both: ``omega`` ``(n, 4)`` rad/s, ``rotor_thrust`` ``(n,)``,
/// ``rotor_moment`` ``(n, 3)``, ``thrust_clamped`` ``(n,)``, ``tilt_scale``,
/// ``yaw_scale`` ``(n,)``, ``pinv_via_svd``, ``pinv_sigma_min``, ``pinv_sigma_max``,
/// ``pinv_damped``, flags ``invalid_input``, ``setpoint_clamped``,
/// ``vertical_thrust_clamped``, ``rotor_saturated``, ``near_singular``.
#[pyclass(frozen, module = "fpr._fpr")]
pub struct Status {
    data: StatusData,
    dict: pyo3::sync::PyOnceLock<Py<PyDict>>,
}

impl Status {
    fn dict<'py>(&self, py: Python<'py>) -> PyResult<&Bound<'py, PyDict>> {
        let d = self.dict.get_or_try_init(py, || {
            let mut rec = Record::new(None);
            match &self.data {
                StatusData::Cascade(st) => record_cascade(&mut rec, st),
                StatusData::TwoDrone(st, na) => record_two_drone(&mut rec, st, *na),
                StatusData::Other(law) => record_signals(&mut rec, &**law),
            }
            rec.into_dict(py)
        })?;
        Ok(d.bind(py))
    }

    fn lookup<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.dict(py)?.get_item(key)
    }
}

#[pymethods]
impl Status {
    fn __getitem__<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        self.lookup(py, key)?.ok_or_else(|| {
            let keys: Vec<String> = self
                .dict(py)
                .map(|d| d.keys().iter().map(|k| k.to_string()).collect())
                .unwrap_or_default();
            pyo3::exceptions::PyKeyError::new_err(format!("no status signal {key:?} (signals: {})", keys.join(", ")))
        })
    }

    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        self.lookup(py, name)?
            .ok_or_else(|| pyo3::exceptions::PyAttributeError::new_err(format!("no status signal {name:?}")))
    }

    fn __contains__(&self, py: Python<'_>, key: &str) -> PyResult<bool> {
        Ok(self.lookup(py, key)?.is_some())
    }

    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        Ok(self.dict(py)?.len())
    }

    fn __iter__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.dict(py)?.keys().into_any().try_iter().map(|i| i.into_any())
    }

    /// Names of the signals.
    fn keys<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyList>> {
        Ok(self.dict(py)?.keys())
    }

    /// ``(name, value)`` pairs.
    fn items<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyList>> {
        Ok(self.dict(py)?.items())
    }

    /// The signals as a new ``dict``.
    fn as_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.dict(py)?.copy()
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let keys: Vec<String> = self.dict(py)?.keys().iter().map(|k| k.to_string()).collect();
        Ok(format!("Status({})", keys.join(", ")))
    }
}

/// Shape of one input entry: a vector of a given length or a scalar.
#[derive(Clone, Copy)]
enum Shape {
    Vec(usize),
    Scalar,
}

struct Entry {
    key: &'static str,
    shape: Shape,
    required: bool,
}

const fn e(key: &'static str, shape: Shape, required: bool) -> Entry {
    Entry { key, shape, required }
}

/// Values of a mapping argument (`what` = `"estimate"` / `"setpoint"`), each entry
/// flattened; with `rows = Some(None)` a batch whose size is read from the first
/// entry, `Some(Some(n))` a batch of `n`. Absent optional entries are zeros.
fn read_mapping(
    obj: &Bound<'_, PyAny>,
    what: &str,
    spec: &[Entry],
    batch: bool,
    mut rows: Option<usize>,
) -> Result<(Option<usize>, Vec<Vec<f64>>)> {
    let Ok(map) = obj.cast::<PyMapping>() else {
        let keys: Vec<&str> = spec.iter().map(|s| s.key).collect();
        return Err(Error::parameter(
            what,
            Some(obj.get_type().name().map(|n| n.to_string()).unwrap_or_default()),
            &format!("expected a mapping (dict) with keys {keys:?}"),
        ));
    };
    let keys = map
        .keys()
        .map_err(|_| Error::parameter(what, None, "cannot list the keys of this mapping"))?;
    for k in keys.iter() {
        let name: String = k.extract().unwrap_or_else(|_| format!("{k}"));
        if !spec.iter().any(|s| s.key == name) {
            let allowed: Vec<&str> = spec.iter().map(|s| s.key).collect();
            return Err(Error::parameter(
                format!("{what}.{name}"),
                None,
                &format!("unknown key (allowed: {})", allowed.join(", ")),
            ));
        }
    }
    let mut out = Vec::with_capacity(spec.len());
    let mut missing = Vec::new();
    for s in spec {
        let arg = format!("{what}.{}", s.key);
        let item = map.get_item(s.key).ok();
        let Some(item) = item else {
            if s.required {
                return Err(Error::parameter(arg, None, "required"));
            }
            missing.push(out.len());
            out.push(Vec::new());
            continue;
        };
        let arr: ArrayArg<'_> = item
            .extract()
            .map_err(|_| Error::parameter(&arg, Some(format!("{item}")), "expected an array of numbers"))?;
        let mut expected = Vec::new();
        if batch {
            expected.push(rows.map_or(Len::Any, Len::Is));
        }
        if let Shape::Vec(n) = s.shape {
            expected.push(Len::Is(n));
        }
        let (shape, v) = crate::convert::values(&arr, &arg, &expected)?;
        if batch && rows.is_none() {
            rows = Some(shape[0]);
        }
        out.push(v);
    }
    for k in missing {
        let item = match spec[k].shape {
            Shape::Vec(n) => n,
            Shape::Scalar => 1,
        };
        out[k] = vec![0.0; item * rows.unwrap_or(1)];
    }
    Ok((rows, out))
}

fn cascade_spec(model: &Model) -> ([Entry; 4], [Entry; 6]) {
    let (nq, np, n) = (model.nq(), model.np(), model.n_drones());
    (
        [
            e("q", Shape::Vec(nq), true),
            e("qd", Shape::Vec(nq), true),
            e("eta", Shape::Vec(3 * n), true),
            e("eta_dot", Shape::Vec(3 * n), true),
        ],
        [
            e("q", Shape::Vec(np), true),
            e("qd", Shape::Vec(np), false),
            e("qdd", Shape::Vec(np), false),
            e("psi", Shape::Vec(n), false),
            e("psi_d", Shape::Vec(n), false),
            e("psi_dd", Shape::Vec(n), false),
        ],
    )
}

fn two_drone_spec(model: &Model) -> ([Entry; 2], [Entry; 7]) {
    let nq = model.nq();
    (
        [e("q", Shape::Vec(nq), true), e("qd", Shape::Vec(nq), true)],
        [
            e("q", Shape::Vec(4), true),
            e("qd", Shape::Vec(4), false),
            e("qdd", Shape::Vec(4), false),
            e("x_g", Shape::Scalar, false),
            e("psi", Shape::Scalar, false),
            e("psi_d", Shape::Scalar, false),
            e("psi_dd", Shape::Scalar, false),
        ],
    )
}

/// Inputs of `rows` ticks, flattened per entry.
struct Inputs {
    est: Vec<Vec<f64>>,
    sp: Vec<Vec<f64>>,
    rows: usize,
}

fn read_inputs(
    model: &Model,
    law: &Law,
    estimate: &Bound<'_, PyAny>,
    setpoint: &Bound<'_, PyAny>,
    batch: bool,
) -> Result<Inputs> {
    let (rows, est, sp) = match law.reference_space() {
        ReferenceSpace::Passive => {
            let (es, ss) = cascade_spec(model);
            let (r, est) = read_mapping(estimate, "estimate", &es, batch, None)?;
            let (r, sp) = read_mapping(setpoint, "setpoint", &ss, batch, r)?;
            (r, est, sp)
        }
        ReferenceSpace::TwoDroneJoints => {
            let (es, ss) = two_drone_spec(model);
            let (r, est) = read_mapping(estimate, "estimate", &es, batch, None)?;
            let (r, sp) = read_mapping(setpoint, "setpoint", &ss, batch, r)?;
            (r, est, sp)
        }
    };
    Ok(Inputs {
        est,
        sp,
        rows: rows.unwrap_or(1),
    })
}

fn row(v: &[f64], rows: usize, r: usize) -> &[f64] {
    let n = v.len() / rows.max(1);
    &v[r * n..(r + 1) * n]
}

/// Runs tick `r` of `inp`.
fn tick(model: &Model, law: &mut Law, inp: &Inputs, r: usize, dt: f64) {
    let n = inp.rows;
    let est = |k: usize| row(&inp.est[k], n, r);
    let sp = |k: usize| row(&inp.sp[k], n, r);
    let (reference, estimate) = match law.reference_space() {
        ReferenceSpace::Passive => (
            Reference {
                q: sp(0),
                qd: sp(1),
                qdd: sp(2),
                psi: sp(3),
                psi_d: sp(4),
                psi_dd: sp(5),
                x_g: 0.0,
            },
            Estimate {
                q: est(0),
                qd: est(1),
                eta: est(2),
                eta_dot: est(3),
            },
        ),
        ReferenceSpace::TwoDroneJoints => (
            Reference {
                q: sp(0),
                qd: sp(1),
                qdd: sp(2),
                x_g: sp(3)[0],
                psi: sp(4),
                psi_d: sp(5),
                psi_dd: sp(6),
            },
            Estimate {
                q: est(0),
                qd: est(1),
                eta: &[],
                eta_dot: &[],
            },
        ),
    };
    law.step(model, &reference, &estimate, dt);
}

fn pid_dict<'py>(py: Python<'py>, g: &PidParams) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("kp", crate::convert::slice_to_py(py, &g.kp)?)?;
    d.set_item("kd", crate::convert::slice_to_py(py, &g.kd)?)?;
    d.set_item("ki", crate::convert::slice_to_py(py, &g.ki)?)?;
    d.set_item("integral_limit", crate::convert::slice_to_py(py, &g.integral_limit)?)?;
    Ok(d)
}

fn adaptive_dict<'py>(py: Python<'py>, a: &AdaptiveParams) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("lambda_p", a.lambda_p)?;
    d.set_item("lambda_i", a.lambda_i)?;
    d.set_item("k_sigma", a.k_sigma)?;
    d.set_item("gamma", a.gamma)?;
    d.set_item("alpha_min", a.alpha_min)?;
    d.set_item("alpha_max", a.alpha_max)?;
    d.set_item("integral_limit", a.integral_limit)?;
    Ok(d)
}

fn inner_dict<'py>(py: Python<'py>, s: &SlidingModeParams) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("lambda", crate::convert::slice_to_py(py, &s.lambda)?)?;
    d.set_item("lambda_i", crate::convert::slice_to_py(py, &s.lambda_i)?)?;
    d.set_item("ks", crate::convert::slice_to_py(py, &s.ks)?)?;
    d.set_item("epsilon", crate::convert::slice_to_py(py, &s.epsilon)?)?;
    Ok(d)
}

fn filter_dict<'py>(py: Python<'py>, f: &Butterworth) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("order", f.order())?;
    d.set_item("cutoff_hz", f.cutoff_hz())?;
    Ok(d)
}

fn outer_into(py: Python<'_>, d: &Bound<'_, PyDict>, outer: &OuterLaw) -> PyResult<()> {
    match outer {
        OuterLaw::Pid(g) => {
            d.set_item("law", "pid")?;
            d.set_item("outer", pid_dict(py, g)?)?;
        }
        OuterLaw::Adaptive(a) => {
            d.set_item("law", "adaptive")?;
            d.set_item("adaptive", adaptive_dict(py, a)?)?;
        }
    }
    Ok(())
}

/// A controller of the thesis for a robot: the chapter-2 cascade (§2.4, Fig. 2.8) for
/// robots whose drones are attached by spherical joints (``three_drones``), the
/// two-drone controller (§3.2.5–§3.2.6) for the two-drone robots.
///
/// ``Controller(robot, dt=0.001, **overrides)``: gains from the robot file's
/// ``[controller]`` table (thesis values for absent keys), overridden by keywords in the
/// file's schema — e.g. ``outer={"kp": 5.0}``, ``law="adaptive"``,
/// ``inner={"ks": 20.0}``, ``workspace=None`` (a dict merges into the file's table of
/// that name, ``None`` removes the entry). ``dt`` (s) is the tick the filters are
/// discretised for. An unknown keyword or an invalid value raises
/// :class:`fpr.ParameterError` naming the field and the value.
///
/// Cascade: ``estimate = {"q": (n_q,), "qd": (n_q,), "eta": (3n,), "eta_dot": (3n,)}``
/// (Bryant angles ``[φ_i, θ_i, ψ_i]`` of each drone), ``setpoint = {"q": (n_p,),
/// "qd", "qdd": (n_p,), "psi", "psi_d", "psi_dd": (n,)}``. Two-drone: ``estimate =
/// {"q": (n_q,), "qd": (n_q,)}``, ``setpoint = {"q": (4,), "qd", "qdd": (4,), "x_g",
/// "psi", "psi_d", "psi_dd": float}`` with ``q = q_x = [y_1, z_1, y_2, z_2]`` (the
/// joint points in the robot plane, m). Absent setpoint entries other than ``q`` are
/// zero. A non-finite input holds the last valid command and sets the status flag
/// ``invalid_input`` (as in flight); wrong shapes raise :class:`fpr.DimensionError`.
#[pyclass(module = "fpr._fpr")]
pub struct Controller {
    robot: Py<Robot>,
    model: Arc<Model>,
    law: Law,
    dt: f64,
    table: toml::Table,
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (robot, dt = 0.001, **overrides))]
    fn new(robot: Bound<'_, Robot>, dt: f64, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let r = robot.get();
        let rf = parse::parse_str(&r.text, &r.file).map_err(Error::from)?;
        let table = params::merged(&rf.controller, overrides, "controller")?;
        let law = build_law(&r.model, &r.text, &r.file, &table, dt)?;
        Ok(Self {
            model: Arc::clone(&r.model),
            robot: robot.unbind(),
            law,
            dt,
            table,
        })
    }

    /// The robot.
    #[getter]
    fn robot(&self, py: Python<'_>) -> Py<Robot> {
        self.robot.clone_ref(py)
    }

    /// ``"cascade"`` (chapter 2, spherical drones) or ``"two_drone"`` (§3.2.5–§3.2.6).
    #[getter]
    fn kind(&self) -> &'static str {
        self.law.name()
    }

    /// Outer-loop law: ``"pid"`` (computed torque, E2.36) or ``"adaptive"`` (E2.54, E2.65);
    /// the controller's kind for a law without that choice.
    #[getter]
    fn law(&self) -> &'static str {
        let any = self.law.as_any();
        let outer = if let Some(c) = any.downcast_ref::<Cascade>() {
            &c.params.outer
        } else if let Some(c) = any.downcast_ref::<TwoDrone>() {
            &c.params.outer
        } else {
            return self.law.name();
        };
        match outer {
            OuterLaw::Pid(_) => "pid",
            OuterLaw::Adaptive(_) => "adaptive",
        }
    }

    /// Tick the filters are discretised for, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }

    /// Number of drones (rows of the rotor-speed arrays).
    #[getter]
    fn n_drones(&self) -> usize {
        self.model.n_drones()
    }

    /// The effective ``[controller]`` table (file + overrides) as a dict.
    #[getter]
    fn table(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        toml_to_py(py, &toml::Value::Table(self.table.clone()))
    }

    /// The parameters in use, validated (gains as arrays, one per coordinate or angle):
    /// ``law``, ``outer`` (PID) or ``adaptive``, ``inner``, filters,
    /// ``min_vertical_thrust``, ``q_min``, ``q_max`` and, for the two-drone controller,
    /// ``lateral``.
    #[getter]
    fn params(&self, py: Python<'_>) -> PyResult<Py<PyDict>> {
        let d = PyDict::new(py);
        let any = self.law.as_any();
        if let Some(c) = any.downcast_ref::<Cascade>() {
            let p = &c.params;
            {
                outer_into(py, &d, &p.outer)?;
                d.set_item("inner", inner_dict(py, &p.inner)?)?;
                d.set_item("filter", filter_dict(py, &p.filter)?)?;
                d.set_item("min_vertical_thrust", p.min_vertical_thrust)?;
                d.set_item("q_min", crate::convert::slice_to_py(py, &p.q_min)?)?;
                d.set_item("q_max", crate::convert::slice_to_py(py, &p.q_max)?)?;
            }
        } else if let Some(c) = any.downcast_ref::<TwoDrone>() {
            let p = &c.params;
            {
                outer_into(py, &d, &p.outer)?;
                d.set_item("inner", inner_dict(py, &p.inner)?)?;
                d.set_item("filter_theta", filter_dict(py, &p.filter_theta)?)?;
                d.set_item("filter_phi", filter_dict(py, &p.filter_phi)?)?;
                let l = &p.lateral;
                let lat = PyDict::new(py);
                for (k, v) in [
                    ("kp_x", l.kp_x),
                    ("kd_x", l.kd_x),
                    ("kp_psi", l.kp_psi),
                    ("kd_psi", l.kd_psi),
                    ("handover_close", l.handover_close),
                    ("handover_far", l.handover_far),
                ] {
                    lat.set_item(k, v)?;
                }
                d.set_item("lateral", lat)?;
                d.set_item("min_vertical_thrust", p.min_vertical_thrust)?;
                d.set_item("q_min", crate::convert::slice_to_py(py, &p.q_min)?)?;
                d.set_item("q_max", crate::convert::slice_to_py(py, &p.q_max)?)?;
            }
        }
        Ok(d.unbind())
    }

    /// One control tick: ``(omega, status)`` with ``omega`` the rotor speeds, rad/s,
    /// ``(n, 4)`` (within the rotor limits), and ``status`` the controller's signals
    /// (a :class:`Status` mapping of numpy arrays, floats and bools).
    /// ``dt`` (s) defaults to the controller's.
    #[pyo3(signature = (estimate, setpoint, dt = None))]
    fn step(
        &mut self,
        py: Python<'_>,
        estimate: &Bound<'_, PyAny>,
        setpoint: &Bound<'_, PyAny>,
        dt: Option<f64>,
    ) -> PyResult<(Py<PyAny>, Status)> {
        let dt = self.tick_dt(dt)?;
        let inp = read_inputs(&self.model, &self.law, estimate, setpoint, false)?;
        tick(&self.model, &mut self.law, &inp, 0, dt);
        let mut omega_buf = Buf::new(None, &[self.model.n_drones(), 4]);
        omega(&*self.law, &mut omega_buf);
        let omega = omega_buf;
        let status = Status {
            data: StatusData::of(&*self.law),
            dict: pyo3::sync::PyOnceLock::new(),
        };
        Ok((omega.into_py(py)?, status))
    }

    /// The inner loop alone, for a caller that computes the outer loop's output itself
    /// (an agent, another outer law): ``forces`` are the joint forces ``ν_J`` (N) —
    /// ``(3 n,)`` world ``[x, y, z]`` at each joint point ``O_i`` for the chapter-2
    /// cascade, ``(4,)`` ``[y1, z1, y2, z2]`` in the robot plane at ``O_1``, ``O_3`` for the
    /// two-drone controller (:attr:`inner_forces` gives the length) — turned into each
    /// drone's thrust and attitude setpoint, filtered, flown by the sliding-mode attitude
    /// loop and allocated to rotor speeds, exactly as :meth:`step` does after its outer
    /// loop. ``headings``: optional mapping of ``psi``, ``psi_d``, ``psi_dd`` (per drone
    /// for the cascade, scalars for two drones) and ``x_g`` (two drones: the lateral laws'
    /// reference, m). Returns ``(omega, status)`` as :meth:`step`; the outer loop's
    /// integrators are left as they are.
    #[pyo3(signature = (estimate, forces, headings = None, dt = None))]
    fn step_inner(
        &mut self,
        py: Python<'_>,
        estimate: &Bound<'_, PyAny>,
        forces: crate::convert::ArrayArg<'_>,
        headings: Option<&Bound<'_, PyAny>>,
        dt: Option<f64>,
    ) -> PyResult<(Py<PyAny>, Status)> {
        let dt = self.tick_dt(dt)?;
        let model = &*self.model;
        let n = self.law.inner_forces(model);
        if n == 0 {
            return Err(Error::parameter(
                "controller",
                Some(self.law.name().to_string()),
                "this law has no inner loop of its own",
            )
            .into());
        }
        let forces = crate::convert::vector(&forces, "forces", n)?;
        let empty = PyDict::new(py);
        let headings = headings.unwrap_or(empty.as_any());
        let nd = model.n_drones();
        let two = self.law.reference_space() == ReferenceSpace::TwoDroneJoints;
        let spec = if two {
            vec![
                e("x_g", Shape::Scalar, false),
                e("psi", Shape::Scalar, false),
                e("psi_d", Shape::Scalar, false),
                e("psi_dd", Shape::Scalar, false),
            ]
        } else {
            vec![
                e("psi", Shape::Vec(nd), false),
                e("psi_d", Shape::Vec(nd), false),
                e("psi_dd", Shape::Vec(nd), false),
            ]
        };
        let (_, h) = read_mapping(headings, "headings", &spec, false, None)?;
        let est = if two {
            read_mapping(estimate, "estimate", &two_drone_spec(model).0, false, None)?.1
        } else {
            read_mapping(estimate, "estimate", &cascade_spec(model).0, false, None)?.1
        };
        let (reference, estimate) = if two {
            (
                Reference {
                    x_g: h[0][0],
                    psi: &h[1],
                    psi_d: &h[2],
                    psi_dd: &h[3],
                    ..Reference::default()
                },
                Estimate {
                    q: &est[0],
                    qd: &est[1],
                    eta: &[],
                    eta_dot: &[],
                },
            )
        } else {
            (
                Reference {
                    psi: &h[0],
                    psi_d: &h[1],
                    psi_dd: &h[2],
                    ..Reference::default()
                },
                Estimate {
                    q: &est[0],
                    qd: &est[1],
                    eta: &est[2],
                    eta_dot: &est[3],
                },
            )
        };
        if self.law.step_inner(model, &forces, &reference, &estimate, dt).is_none() {
            return Err(Error::parameter(
                "controller",
                Some(self.law.name().to_string()),
                "this law has no inner loop of its own",
            )
            .into());
        }
        let mut omega_buf = Buf::new(None, &[nd, 4]);
        omega(&*self.law, &mut omega_buf);
        let status = Status {
            data: StatusData::of(&*self.law),
            dict: pyo3::sync::PyOnceLock::new(),
        };
        Ok((omega_buf.into_py(py)?, status))
    }

    /// Length of the joint forces :meth:`step_inner` takes (``3 n`` for the cascade, 4
    /// for the two-drone controller; 0: no inner loop of its own).
    #[getter]
    fn inner_forces(&self) -> usize {
        self.law.inner_forces(&self.model)
    }

    /// ``N`` consecutive ticks in one call (e.g. replaying a log), the GIL released:
    /// every entry of ``estimates`` and ``setpoints`` gets a leading axis ``N``
    /// (scalars become ``(N,)``). Returns ``omega`` ``(N, n, 4)`` and the status dict
    /// with a leading axis ``N`` on every entry (flags as bool arrays).
    #[pyo3(signature = (estimates, setpoints, dt = None))]
    fn step_batch(
        &mut self,
        py: Python<'_>,
        estimates: &Bound<'_, PyAny>,
        setpoints: &Bound<'_, PyAny>,
        dt: Option<f64>,
    ) -> PyResult<(Py<PyAny>, Py<PyDict>)> {
        let dt = self.tick_dt(dt)?;
        let inp = read_inputs(&self.model, &self.law, estimates, setpoints, true)?;
        let n = inp.rows;
        let model = Arc::clone(&self.model);
        let mut law = self.law.clone();
        let (law, omega, rec) = py.detach(move || {
            let mut omega = Buf::new(Some(n), &[model.n_drones(), 4]);
            let mut rec = Record::new(Some(n));
            for r in 0..n {
                tick(&model, &mut law, &inp, r, dt);
                self::omega(&*law, &mut omega);
                rec.begin();
                record_status(&mut rec, &*law);
            }
            (law, omega, rec)
        });
        self.law = law;
        Ok((omega.into_py(py)?, rec.into_dict(py)?))
    }

    /// Clears integrators, filters and estimates (α̂ = 1); the next tick starts afresh.
    /// The last rotor command is kept (it is held on an invalid input).
    fn reset(&mut self) {
        self.law.reset();
    }

    fn __repr__(&self) -> String {
        format!(
            "Controller(robot='{}', kind='{}', law='{}', dt={})",
            self.model.name,
            self.kind(),
            self.law(),
            self.dt
        )
    }
}

impl Controller {
    fn tick_dt(&self, dt: Option<f64>) -> Result<f64> {
        let dt = dt.unwrap_or(self.dt);
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::parameter(
                "dt",
                Some(dt.to_string()),
                "expected a positive number of seconds",
            ));
        }
        Ok(dt)
    }
}

/// A TOML value as a Python object.
pub(crate) fn toml_to_py(py: Python<'_>, v: &toml::Value) -> PyResult<Py<PyAny>> {
    use pyo3::IntoPyObjectExt;
    Ok(match v {
        toml::Value::String(s) => s.into_py_any(py)?,
        toml::Value::Integer(i) => i.into_py_any(py)?,
        toml::Value::Float(f) => f.into_py_any(py)?,
        toml::Value::Boolean(b) => b.into_py_any(py)?,
        toml::Value::Datetime(d) => d.to_string().into_py_any(py)?,
        toml::Value::Array(a) => {
            let items: PyResult<Vec<Py<PyAny>>> = a.iter().map(|x| toml_to_py(py, x)).collect();
            items?.into_py_any(py)?
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, toml_to_py(py, x)?)?;
            }
            d.into_any().unbind()
        }
    })
}
