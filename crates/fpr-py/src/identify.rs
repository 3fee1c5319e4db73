//! `fpr.identify`: one drone's dynamic parameters from a flight log (thesis §4.2,
//! `fpr identify`), the same options and pipeline as the command line
//! ([`fpr_sim::identify`]), the result as numpy arrays; `fpr.identify_whole`: the whole
//! robot's base parameters (`fpr identify --whole`, [`fpr_sim::identify_whole`]).

use crate::errors::{Error, Result};
use fpr_core::identification::drone::{DIRECTIONS, DRONE_PARAMETERS};
use fpr_core::identification::estimation::BlockResidual;
use fpr_sim::identify::{
    self as ident, AccelBias, DataSource, IdentMethod, IdentifyError, IdentifyOptions, RotorSignal, Status,
};
use numpy::IntoPyArray;
use numpy::ndarray::{Array1, Array2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// Units of [`DRONE_PARAMETERS`], in order.
const UNITS: [&str; 11] = [
    "N.s^2", "N.m.s^2", "kg.m", "kg.m", "kg.m", "kg.m^2", "kg.m^2", "kg.m^2", "kg.m^2", "kg.m^2", "kg.m^2",
];

fn convert(e: IdentifyError) -> Error {
    use IdentifyError as E;
    let message = e.to_string();
    let (kind, file) = match &e {
        E::Log { file, message } => {
            return Error::Log {
                message: format!("{file}: {message}"),
                file: file.clone(),
            };
        }
        E::Robot { robot, .. } => ("Robot", robot),
        E::NoSuchDrone { robot, .. } => ("NoSuchDrone", robot),
        E::DroneRequired { robot, .. } => ("DroneRequired", robot),
        E::MissingChannel { file, .. } => ("MissingChannel", file),
        E::BadRecord { file, .. } => ("BadRecord", file),
        E::NonFinite { file, .. } => ("NonFinite", file),
        E::OutOfOrder { file, .. } => ("OutOfOrder", file),
        E::DroneNotInLog { file, .. } => ("DroneNotInLog", file),
        E::Data { file, .. } => ("Data", file),
        E::TooLittleExcitation { file, .. } => ("TooLittleExcitation", file),
        E::BiasNotSeparable { file, .. } => ("BiasNotSeparable", file),
        E::Estimation { file, .. } => ("Estimation", file),
        E::Window { file, .. } => ("Window", file),
        E::Write { file, .. } => ("Write", file),
    };
    Error::Identification {
        message,
        file: Some(file.clone()),
        kind: kind.into(),
    }
}

/// ``accel_bias`` of :func:`identify`: a name or the bias itself.
#[derive(FromPyObject)]
pub(crate) enum BiasArg {
    /// ``"estimate"`` or ``"none"``.
    Name(String),
    /// The bias, m/s², drone frame.
    Vector([f64; 3]),
}

fn choice<T: Copy>(field: &str, value: &str, options: &[(&str, T)]) -> Result<T> {
    options
        .iter()
        .find(|(n, _)| *n == value)
        .map(|(_, v)| *v)
        .ok_or_else(|| {
            let names: Vec<&str> = options.iter().map(|(n, _)| *n).collect();
            Error::parameter(
                field,
                Some(value.into()),
                &format!("expected one of {}", names.join(", ")),
            )
        })
}

/// Residual arrays of one log, one entry per direction (F_x … m_z).
fn residual_dict<'py>(py: Python<'py>, r: &[BlockResidual]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&BlockResidual) -> f64| Array1::from_iter(r.iter().map(f)).into_pyarray(py);
    d.set_item("rms", col(&|b| b.rms))?;
    d.set_item("effort_rms", col(&|b| b.effort_rms))?;
    d.set_item("relative_pct", col(&|b| b.relative_pct))?;
    d.set_item(
        "rows",
        Array1::from_iter(r.iter().map(|b| b.rows as u64)).into_pyarray(py),
    )?;
    Ok(d)
}

/// The rows of one log's fit (``time``, ``measured``, ``predicted``) at ``chi``.
fn series_dict<'py>(py: Python<'py>, s: &ident::Series, chi: &[f64; 11]) -> PyResult<Bound<'py, PyDict>> {
    let (measured, predicted) = s.evaluate(chi);
    let d = PyDict::new(py);
    let m2 = |m: &numpy::nalgebra::DMatrix<f64>| Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)]).into_pyarray(py);
    d.set_item("time", Array1::from_vec(s.time.clone()).into_pyarray(py))?;
    d.set_item("measured", m2(&measured))?;
    d.set_item("predicted", m2(&predicted))?;
    Ok(d)
}

/// The result of :func:`identify`: one drone's parameters ``χ = [k_t, k_d, MX, MY, MZ,
/// XX, YY, ZZ, XY, XZ, YZ]`` (E4.9; first moments and inertias of the drone body at the
/// rotor-cross centre ``D``, in ``F_d``, Khalil's convention), their σ and status, the
/// residuals (T4.1), the cross-validation (T4.4) and the sliding windows.
#[pyclass(frozen, module = "fpr._fpr")]
pub struct Identification {
    inner: ident::Identification,
    /// Parameter names, ``χ`` order.
    #[pyo3(get)]
    names: Vec<&'static str>,
    /// Their units (``N.s^2``, ``kg.m``, ``kg.m^2``…).
    #[pyo3(get)]
    units: Vec<&'static str>,
    /// Direction names of the residuals: ``F_x … m_z``.
    #[pyo3(get)]
    directions: Vec<&'static str>,
    /// The drone identified.
    #[pyo3(get)]
    drone: String,
    /// Its known mass (from the robot file), kg.
    #[pyo3(get)]
    mass: f64,
    /// Status per parameter: ``"identified"``, ``"not identifiable"`` (removed as
    /// non-essential, §4.2.4), ``"not excited"`` or ``"grouped with …"``.
    #[pyo3(get)]
    status: Vec<String>,
    /// Excitation: condition number of the kept columns weighted by their estimates.
    #[pyo3(get)]
    condition: f64,
    /// Samples before decimation, rows after.
    #[pyo3(get)]
    samples: (usize, usize),
}

impl Identification {
    /// One entry of each parameter's `(value, σ, %σ)`, NaN where not identified.
    fn estimates<'py>(&self, py: Python<'py>, f: fn(&(f64, f64, f64)) -> f64) -> Bound<'py, numpy::PyArray1<f64>> {
        let v = self
            .inner
            .parameters
            .iter()
            .map(|p| p.estimate.as_ref().map_or(f64::NAN, f));
        Array1::from_iter(v).into_pyarray(py)
    }
}

#[pymethods]
impl Identification {
    /// The robot file's values, ``(11,)``.
    #[getter]
    fn file_values<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        Array1::from_iter(self.inner.parameters.iter().map(|p| p.file_value)).into_pyarray(py)
    }

    /// Identified values, ``(11,)``: NaN where not identified.
    #[getter]
    fn values<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.estimates(py, |e| e.0)
    }

    /// Standard deviations (E4.19–E4.22), ``(11,)``, the parameters' units: NaN where not identified.
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.estimates(py, |e| e.1)
    }

    /// Relative standard deviations (E4.23), %, ``(11,)``: NaN where not identified.
    #[getter]
    fn sigma_percent<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.estimates(py, |e| e.2)
    }

    /// ``χ`` for flying: identified values, the file's elsewhere, ``(11,)``.
    #[getter]
    fn chi<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        Array1::from_vec(self.inner.chi.to_vec()).into_pyarray(py)
    }

    /// The plant's true ``χ`` when the log carries it (a simulated flight), else None.
    #[getter]
    fn truth<'py>(&self, py: Python<'py>) -> Option<Bound<'py, numpy::PyArray1<f64>>> {
        self.inner
            .truth
            .as_ref()
            .map(|t| Array1::from_vec(t.chi.to_vec()).into_pyarray(py))
    }

    /// Residuals on the identification log, per direction: ``{"rms", "effort_rms",
    /// "relative_pct", "rows"}`` arrays of ``(6,)`` (T4.1).
    #[getter]
    fn residuals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        residual_dict(py, &self.inner.residuals)
    }

    /// The same on the ``validate`` log (T4.4), or None.
    #[getter]
    fn validation<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.inner
            .validation
            .as_deref()
            .map(|r| residual_dict(py, r))
            .transpose()
    }

    /// Sliding windows (``window=``): ``{"t", "k_t", "sigma", "truth"}`` arrays (s, N·s²;
    /// ``truth`` NaN without the plant's truth), or None.
    #[getter]
    fn windows<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(w) = &self.inner.windows else { return Ok(None) };
        let d = PyDict::new(py);
        let col = |f: &dyn Fn(&ident::WindowRow) -> f64| Array1::from_iter(w.iter().map(f)).into_pyarray(py);
        d.set_item("t", col(&|r| r.t_mid))?;
        d.set_item("k_t", col(&|r| r.k_t))?;
        d.set_item("sigma", col(&|r| r.sigma))?;
        d.set_item("truth", col(&|r| r.truth.unwrap_or(f64::NAN)))?;
        Ok(Some(d))
    }

    /// The rows of the fit, per direction (``directions``: F_x, F_y, F_z in N, m_x, m_y,
    /// m_z in N·m, ``F_d`` at ``D``), at the identified ``chi``: ``{"time": (n,) s,
    /// "measured": (n, 6), "predicted": (n, 6)}`` (the decimated rows, 10 Hz).
    /// ``measured``: the rotor wrench ``D_k k`` (the measured rotor speeds through the
    /// identified ``k_t``, ``k_d``); ``predicted``: ``m d_m + D χ``, what the identified
    /// model needs for the measured motion (gravity enters through the specific force
    /// ``d_m``, E4.9). The RMS of ``predicted − measured`` per direction is
    /// ``residuals["rms"]``.
    #[getter]
    fn series<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        series_dict(py, &self.inner.series, &self.inner.chi)
    }

    /// The same rows on the ``validate`` log (cross-validation, Fig. 4.11–4.14), or None.
    #[getter]
    fn validation_series<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.inner
            .validation_series
            .as_ref()
            .map(|s| series_dict(py, s, &self.inner.chi))
            .transpose()
    }

    /// The rows of :attr:`series` (or of :attr:`validation_series` with
    /// ``validation=True``) evaluated for another parameter set ``chi`` (``(11,)``, the
    /// ``names`` order, SI), e.g. the plant's :attr:`truth`.
    #[pyo3(signature = (chi, *, validation = false))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        chi: crate::convert::ArrayArg<'py>,
        validation: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let v = crate::convert::vector(&chi, "chi", 11)?;
        let mut c = [0.0; 11];
        c.copy_from_slice(&v);
        let s = if validation {
            self.inner.validation_series.as_ref().ok_or_else(|| {
                Error::parameter(
                    "validation",
                    Some("True".into()),
                    "the identification has no validate log",
                )
            })?
        } else {
            &self.inner.series
        };
        series_dict(py, s, &c)
    }

    /// Measured vs predicted forces and moments (Fig. 4.11–4.14) with matplotlib: one
    /// axes per direction, the residual % of the table in each title; ``validation=True``
    /// plots the ``validate`` log. Returns the ``Figure``; keywords go to
    /// :func:`fpr.plot.plot_identification`.
    #[pyo3(signature = (**kwargs))]
    fn plot<'py>(slf: &Bound<'py, Self>, kwargs: Option<&Bound<'py, PyDict>>) -> PyResult<Bound<'py, PyAny>> {
        let f = slf.py().import("fpr.plot")?.getattr("plot_identification")?;
        f.call((slf,), kwargs)
    }

    /// The tables of ``fpr identify`` (T4.1–T4.3 layout; T4.4 with ``validate``; the windows).
    fn table(&self) -> String {
        self.inner.tables()
    }

    /// The robot file with the identified values (the drone body's first moments and
    /// inertia, the rotors' ``k_t``, ``k_d``), each commented with its σ or "kept from the
    /// input"; checked to load. Raises :class:`IdentificationError` for a drone that is not a
    /// rigid body of the file.
    fn to_toml(&self) -> PyResult<String> {
        let robot = &self.inner.options.robot;
        let err = |message: String| {
            convert(IdentifyError::Write {
                file: robot.clone(),
                message,
            })
        };
        let src = fpr_sim::scenario::robot_source(robot).map_err(|e| err(e.to_string()))?;
        let (model, _) = fpr_core::parse::load_str(&src.text, &src.name).map_err(|e| err(e.to_string()))?;
        let text = self.inner.robot_file(&src.text, &model).map_err(err)?;
        fpr_core::parse::load_str(&text, &src.name)
            .map_err(|e| err(format!("the identified robot does not load: {e}")))?;
        Ok(text)
    }

    fn __repr__(&self) -> String {
        let n = self.status.iter().filter(|s| *s == "identified").count();
        format!(
            "Identification(drone='{}', {n} of {} parameters identified, condition {:.3e})",
            self.drone,
            self.names.len(),
            self.condition
        )
    }
}

/// Identifies one drone's parameters from an MCAP flight log (``fpr identify``; thesis
/// §4.2, E4.9–E4.25). ``log``: written by :func:`simulate` or ``fpr fly`` with ``[log]
/// sensors = true`` (IMU, motion capture, rotor commands). ``robot``: robot file or
/// embedded name (rotor geometry, the known mass, the values kept). ``source``:
/// ``"mocap"`` or ``"imu"``; ``method``: ``"tls"``, ``"wtls"`` or ``"consistent"``;
/// ``rotors``: ``"measured"`` (the speeds the rotors turned at) or ``"command"``;
/// ``window``: sliding-window length for the ``k_t`` drift, s; ``validate``: a second
/// log for cross-validation (T4.4); ``r_sigma``: the essential-parameter ratio (§4.2.4);
/// ``max_condition``: the excitation limit; ``rest``: s of hover at the start (the IMU
/// route's gyro bias); ``accel_bias`` (IMU route): ``"estimate"`` (the default: a
/// constant bias in the drone frame, estimated from the force rows; ours, E4.9 has no
/// bias term), ``"none"`` (the readings as they are) or the bias itself, m/s² (3 floats,
/// drone frame, e.g. from a bench calibration). Runs with the GIL released. Raises :class:`IdentificationError`
/// (refused data, naming the channel, row or parameter), :class:`LogError` (unreadable
/// or damaged log) or :class:`ParameterError` (an option).
#[pyfunction]
#[pyo3(signature = (log, robot, *, drone = None, source = "mocap", method = "tls", rotors = "measured",
                    window = None, validate = None, r_sigma = ident::R_SIGMA, max_condition = 1e3, rest = 1.0,
                    accel_bias = None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn identify(
    py: Python<'_>,
    log: PathBuf,
    robot: PathBuf,
    drone: Option<String>,
    source: &str,
    method: &str,
    rotors: &str,
    window: Option<f64>,
    validate: Option<PathBuf>,
    r_sigma: f64,
    max_condition: f64,
    rest: f64,
    accel_bias: Option<BiasArg>,
) -> PyResult<Identification> {
    let mut o = IdentifyOptions::new(log, robot.to_string_lossy().into_owned());
    o.drone = drone;
    o.source = choice(
        "source",
        source,
        &[("mocap", DataSource::Mocap), ("imu", DataSource::Imu)],
    )?;
    o.method = choice(
        "method",
        method,
        &[
            ("tls", IdentMethod::Tls),
            ("wtls", IdentMethod::Wtls),
            ("consistent", IdentMethod::Consistent),
        ],
    )?;
    o.rotors = choice(
        "rotors",
        rotors,
        &[("measured", RotorSignal::Measured), ("command", RotorSignal::Command)],
    )?;
    for (field, v, ok) in [
        (
            "window",
            window.unwrap_or(1.0),
            window.is_none_or(|w| w.is_finite() && w > 0.0),
        ),
        ("r_sigma", r_sigma, r_sigma.is_finite() && r_sigma > 1.0),
        (
            "max_condition",
            max_condition,
            max_condition.is_finite() && max_condition > 1.0,
        ),
        ("rest", rest, rest.is_finite() && rest >= 0.0),
    ] {
        if !ok {
            return Err(Error::parameter(field, Some(format!("{v}")), "must be a finite number in range").into());
        }
    }
    o.window = window;
    o.validate = validate;
    o.r_sigma = r_sigma;
    o.max_condition = max_condition;
    o.rest = rest;
    o.accel_bias = match accel_bias {
        None => AccelBias::Estimate,
        Some(BiasArg::Name(n)) => choice(
            "accel_bias",
            &n,
            &[("estimate", AccelBias::Estimate), ("none", AccelBias::None)],
        )?,
        Some(BiasArg::Vector(b)) if b.iter().all(|x| x.is_finite()) => AccelBias::Known(b.into()),
        Some(BiasArg::Vector(b)) => {
            return Err(Error::parameter("accel_bias", Some(format!("{b:?}")), "must be finite (m/s^2)").into());
        }
    };
    let id = py.detach(move || ident::identify(&o)).map_err(convert)?;
    let status = id
        .parameters
        .iter()
        .map(|p| match &p.status {
            Status::Identified => "identified".to_owned(),
            Status::NotIdentifiable(_) => "not identifiable".to_owned(),
            Status::NotExcited => "not excited".to_owned(),
            Status::Grouped(with) => format!("grouped with {}", with.join(", ")),
        })
        .collect();
    Ok(Identification {
        names: DRONE_PARAMETERS.to_vec(),
        units: UNITS.to_vec(),
        directions: DIRECTIONS.to_vec(),
        drone: id.drone.clone(),
        mass: id.mass,
        status,
        condition: id.condition,
        samples: id.samples,
        inner: id,
    })
}

/// The result of :func:`identify_whole`: a two-drone robot's base parameters (each a
/// combination of the standard parameters of its massive bodies, Khalil's convention,
/// in each body's DHKK frame), every drone's ``k_t``, ``k_d``, and the known masses; the
/// residuals per generalized coordinate.
#[pyclass(frozen, module = "fpr._fpr")]
pub struct WholeIdentification {
    inner: fpr_sim::identify_whole::WholeIdentification,
    /// Row names: the base parameters' expressions (``"B1.MZ + 1.000000*B2.MZ + …"``),
    /// ``"<drone>.k_t"``, ``"<drone>.k_d"``, then the known masses (``"<body>.M"``).
    #[pyo3(get)]
    names: Vec<String>,
    /// Status per row: ``"identified"``, ``"not identifiable"`` (removed as
    /// non-essential, §4.2.4), ``"not excited"``, ``"dependent on this flight"`` or
    /// ``"known"`` (a weighed mass).
    #[pyo3(get)]
    status: Vec<String>,
    /// Generalized coordinate names (the residuals' and the series' columns).
    #[pyo3(get)]
    coordinates: Vec<String>,
    /// Whether each coordinate's rows were used in the fit (the others are the noise of
    /// ``q̈`` reconstructed from the drones' poses).
    #[pyo3(get)]
    rows_used: Vec<bool>,
    /// Condition number of the kept, column-normalised regressor.
    #[pyo3(get)]
    condition: f64,
    /// Poses used, rows after decimation.
    #[pyo3(get)]
    samples: (usize, usize),
    /// What the estimate did with the parameters it did not identify: ``"file"`` (held at
    /// the robot file's values) or ``"zero"``.
    #[pyo3(get)]
    unidentified: &'static str,
}

impl WholeIdentification {
    fn estimates<'py>(&self, py: Python<'py>, f: fn(&(f64, f64, f64)) -> f64) -> Bound<'py, numpy::PyArray1<f64>> {
        Array1::from_iter(self.inner.rows.iter().map(|r| r.estimate.as_ref().map_or(f64::NAN, f))).into_pyarray(py)
    }
}

#[pymethods]
impl WholeIdentification {
    /// The robot file's value of each row (its base values; its ``k_t``, ``k_d``; the masses).
    #[getter]
    fn file_values<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        Array1::from_iter(self.inner.rows.iter().map(|r| r.file_value)).into_pyarray(py)
    }

    /// Identified values (SI: kg·m, kg·m², N·s², N·m·s²; the masses as weighed): NaN where
    /// not identified.
    #[getter]
    fn values<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.estimates(py, |e| e.0)
    }

    /// Standard deviations (E4.19–E4.22), the rows' units: NaN where not identified, 0
    /// for the known masses.
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.estimates(py, |e| e.1)
    }

    /// Relative standard deviations (E4.23), %: NaN where not identified.
    #[getter]
    fn sigma_percent<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.estimates(py, |e| e.2)
    }

    /// The log's true ``k_t`` of each drone (a simulated flight: the file's × the
    /// scenario's ``kt_scale``), N·s², or None.
    #[getter]
    fn truth_kt<'py>(&self, py: Python<'py>) -> Option<Bound<'py, numpy::PyArray1<f64>>> {
        self.inner
            .truth_kt
            .as_ref()
            .map(|k| Array1::from_vec(k.clone()).into_pyarray(py))
    }

    /// Residuals per coordinate (generalized forces, N or N·m): ``{"rms", "effort_rms",
    /// "relative_pct", "rows"}`` arrays, one entry per :attr:`coordinates`.
    #[getter]
    fn residuals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        residual_dict(py, &self.inner.residuals)
    }

    /// The same for the robot file's own values on these data.
    #[getter]
    fn file_residuals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        residual_dict(py, &self.inner.file_residuals)
    }

    /// The rows of the fit: ``{"time": (n,) s, "measured": (n, nq), "predicted": (n,
    /// nq)}`` (decimated rows, 5 Hz; columns :attr:`coordinates`, N or N·m).
    /// ``measured``: the rotors' generalized force ``W_k k`` with the identified ``k_t``,
    /// ``k_d``; ``predicted``: what the identified model needs for the measured motion.
    /// The RMS of ``predicted − measured`` per coordinate is ``residuals["rms"]``.
    #[getter]
    fn series<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let m2 =
            |m: &numpy::nalgebra::DMatrix<f64>| Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)]).into_pyarray(py);
        d.set_item("time", Array1::from_vec(self.inner.time.clone()).into_pyarray(py))?;
        d.set_item("measured", m2(&self.inner.measured))?;
        d.set_item("predicted", m2(&self.inner.predicted))?;
        Ok(d)
    }

    /// The tables of ``fpr identify --whole``.
    fn table(&self) -> String {
        self.inner.tables()
    }

    /// The robot file with the identified values (``fpr identify --whole --out``): each
    /// identified base parameter on its leading standard parameter (the others of its group
    /// kept), written in Khalil's form with its σ in a comment, the identified ``k_t``;
    /// a value that would make its body physically inconsistent is moved only as far as
    /// consistency allows (said in the comment). Checked to load.
    fn to_toml(&self) -> PyResult<String> {
        let robot = &self.inner.options.robot;
        let err = |message: String| {
            convert(IdentifyError::Write {
                file: robot.clone(),
                message,
            })
        };
        let src = fpr_sim::scenario::robot_source(robot).map_err(|e| err(e.to_string()))?;
        let (model, _) = fpr_core::parse::load_str(&src.text, &src.name).map_err(|e| err(e.to_string()))?;
        let (text, _) = self.inner.robot_file(&src.text, &model).map_err(err)?;
        fpr_core::parse::load_str(&text, &src.name)
            .map_err(|e| err(format!("the identified robot does not load: {e}")))?;
        Ok(text)
    }

    fn __repr__(&self) -> String {
        let n = self.status.iter().filter(|s| *s == "identified").count();
        format!(
            "WholeIdentification(robot='{}', {n} of {} rows identified, condition {:.3e})",
            self.inner.robot,
            self.names.len(),
            self.condition
        )
    }
}

/// Identifies a two-drone robot's base parameters and every drone's rotor coefficients
/// from an MCAP flight log (``fpr identify --whole``; thesis §4.2 generalised to the
/// whole robot). ``q`` comes from both drones' motion capture by the geometric model of
/// §3.2 in the ``assembly`` mode flown (``"low"``: q2 > 0, or ``"high"``); the masses are
/// known (the robot file's). ``unidentified``: the parameters the flight does not
/// identify are held at the robot file's values (``"file"``, ours, the default) or set
/// to zero (``"zero"``, the thesis's §4.2.4). ``r_sigma``: the essential-parameter ratio.
/// Runs with the GIL released. Raises :class:`IdentificationError` (refused data or
/// robot, naming the channel, row or parameter), :class:`LogError` or
/// :class:`ParameterError`.
#[pyfunction]
#[pyo3(signature = (log, robot, *, assembly = "low", unidentified = "file", rotors = "measured",
                    r_sigma = ident::R_SIGMA))]
pub(crate) fn identify_whole(
    py: Python<'_>,
    log: PathBuf,
    robot: PathBuf,
    assembly: &str,
    unidentified: &str,
    rotors: &str,
    r_sigma: f64,
) -> PyResult<WholeIdentification> {
    use fpr_core::two_drone::AssemblyMode;
    let mut o = IdentifyOptions::new(log, robot.to_string_lossy().into_owned());
    o.whole = true;
    o.assembly = choice(
        "assembly",
        assembly,
        &[("low", AssemblyMode::Positive), ("high", AssemblyMode::Negative)],
    )?;
    o.unidentified = choice(
        "unidentified",
        unidentified,
        &[("file", ident::Unidentified::File), ("zero", ident::Unidentified::Zero)],
    )?;
    o.rotors = choice(
        "rotors",
        rotors,
        &[("measured", RotorSignal::Measured), ("command", RotorSignal::Command)],
    )?;
    if !(r_sigma.is_finite() && r_sigma > 1.0) {
        return Err(Error::parameter("r_sigma", Some(format!("{r_sigma}")), "must be a finite number > 1").into());
    }
    o.r_sigma = r_sigma;
    let id = py
        .detach(move || fpr_sim::identify_whole::identify_whole(&o))
        .map_err(convert)?;
    let status = id
        .rows
        .iter()
        .map(|r| {
            if r.known {
                return "known".to_owned();
            }
            match &r.status {
                Status::Identified => "identified".to_owned(),
                Status::NotIdentifiable(_) => "not identifiable".to_owned(),
                Status::NotExcited => "not excited".to_owned(),
                Status::Grouped(_) => "dependent on this flight".to_owned(),
            }
        })
        .collect();
    Ok(WholeIdentification {
        names: id.rows.iter().map(|r| r.name.clone()).collect(),
        status,
        coordinates: id.coordinates.clone(),
        rows_used: id.rows_used.clone(),
        condition: id.condition,
        samples: id.samples,
        unidentified: match id.options.unidentified {
            ident::Unidentified::File => "file",
            ident::Unidentified::Zero => "zero",
        },
        inner: id,
    })
}
