//! The exception hierarchy of the `fpr` package and the conversion of Rust errors into it.
//!
//! ```text
//! FprError(Exception)
//! ├── LoadError                      robot file unreadable / invalid: .file .field .value
//! ├── DimensionError(…, ValueError)  an array has the wrong shape: .argument .expected .got
//! ├── ModelError                     the operation is not defined for this robot or configuration
//! ├── GeometryError(…, ValueError)   no assembly reaches the given drone poses: .distance
//! ├── ParameterError(…, ValueError)  a controller gain / option / input is invalid: .field .value
//! ├── ScenarioError                  a scenario cannot be loaded or set up: .file
//! ├── LogError                       an MCAP log cannot be read or written: .file
//! ├── IdentificationError            identification refused its data: .file .kind
//! └── DaemonError                    shared memory with fpr-daemon failed (iceoryx2, closed client)
//!     └── DaemonTimeout(…, TimeoutError)  no status / awaited state within the timeout: .status
//! ```
//!
//! The classes are made at module initialisation with `type(name, bases, dict)` so that
//! `DimensionError` can also be a `ValueError` (one base only with `create_exception!`).
//! Errors raised while the GIL is released are kept as [`Error`] and converted afterwards.

use fpr_core::parse::{LoadError as CoreLoadError, LoadErrorKind};
use pyo3::exceptions::{PyException, PyRuntimeError, PyTimeoutError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// The exception classes, created once per interpreter.
pub(crate) struct Exceptions {
    pub(crate) fpr: Py<PyType>,
    pub(crate) load: Py<PyType>,
    pub(crate) dimension: Py<PyType>,
    pub(crate) model: Py<PyType>,
    pub(crate) geometry: Py<PyType>,
    pub(crate) parameter: Py<PyType>,
    pub(crate) scenario: Py<PyType>,
    pub(crate) log: Py<PyType>,
    pub(crate) identification: Py<PyType>,
    pub(crate) daemon: Py<PyType>,
    pub(crate) timeout: Py<PyType>,
}

static EXCEPTIONS: PyOnceLock<Exceptions> = PyOnceLock::new();

fn make_type(py: Python<'_>, name: &str, bases: &[Bound<'_, PyType>], doc: &str) -> PyResult<Py<PyType>> {
    let dict = PyDict::new(py);
    dict.set_item("__module__", "fpr")?;
    dict.set_item("__doc__", doc)?;
    let bases = PyTuple::new(py, bases)?;
    let ty = py.get_type::<PyType>().call1((name, bases, dict))?;
    Ok(ty.cast_into::<PyType>()?.unbind())
}

fn build(py: Python<'_>) -> PyResult<Exceptions> {
    let fpr = make_type(
        py,
        "FprError",
        &[py.get_type::<PyException>()],
        "Base class of every error raised by fpr.",
    )?;
    let base = fpr.bind(py).clone();
    let load = make_type(
        py,
        "LoadError",
        std::slice::from_ref(&base),
        "A robot file could not be read, parsed or validated.\n\n\
         Attributes: ``file`` (str), ``field`` (str or None: the field path such as\n\
         ``body.B1.inertia.mass``), ``value`` (str or None: the offending value as written).",
    )?;
    let dimension = make_type(
        py,
        "DimensionError",
        &[base.clone(), py.get_type::<PyValueError>()],
        "An array argument has the wrong shape.\n\n\
         Attributes: ``argument`` (str), ``expected`` (tuple; None stands for any length),\n\
         ``got`` (tuple).",
    )?;
    let model = make_type(
        py,
        "ModelError",
        std::slice::from_ref(&base),
        "The operation is not defined for this robot (e.g. the full model of a robot with\n\
         spherical drones) or at this configuration (e.g. a singular inertia matrix).",
    )?;
    let geometry = make_type(
        py,
        "GeometryError",
        &[base.clone(), py.get_type::<PyValueError>()],
        "The two-drone geometric model has no solution for the given drone poses.\n\n\
         Attribute: ``distance`` (float or None: the joint distance in the robot plane, m).",
    )?;
    let parameter = make_type(
        py,
        "ParameterError",
        &[base.clone(), py.get_type::<PyValueError>()],
        "A controller parameter (from the robot file's ``[controller]`` table or a keyword\n\
         override), a simulation option or a controller input is invalid.\n\n\
         Attributes: ``field`` (str: e.g. ``controller.outer.kp``), ``value`` (str or None:\n\
         the offending value as written).",
    )?;
    let scenario = make_type(
        py,
        "ScenarioError",
        std::slice::from_ref(&base),
        "A scenario could not be found, parsed or set up (robot, trajectory, start).\n\n\
         Attribute: ``file`` (str or None: the scenario, robot or trajectory file).",
    )?;
    let log = make_type(
        py,
        "LogError",
        std::slice::from_ref(&base),
        "An MCAP log could not be written or read (I/O error, not an MCAP file, corrupt\n\
         record, undecodable message).\n\n\
         Attribute: ``file`` (str).",
    )?;
    let identification = make_type(
        py,
        "IdentificationError",
        std::slice::from_ref(&base),
        "Identification (:func:`fpr.identify`) refused its input: the robot file, the drone,\n\
         a log missing a channel identification needs, a bad row (NaN, out of order: named by\n\
         topic, row and field), too little excitation (the condition number), a robot that\n\
         does not match the log.\n\n\
         Attributes: ``file`` (str or None: the log or robot concerned), ``kind`` (str: the\n\
         error's name, e.g. ``\"MissingChannel\"``, ``\"TooLittleExcitation\"``).",
    )?;
    let daemon = make_type(
        py,
        "DaemonError",
        std::slice::from_ref(&base),
        "Talking to fpr-daemon over iceoryx2 shared memory failed: a node, service or port\n\
         could not be created (bad or foreign root, incompatible message version), a sample\n\
         could not be sent, or the client is closed.",
    )?;
    let timeout = make_type(
        py,
        "DaemonTimeout",
        &[daemon.bind(py).clone(), py.get_type::<PyTimeoutError>()],
        "No daemon status, or not the awaited one, arrived within the timeout (is fpr-daemon\n\
         running with the same root?).\n\n\
         Attribute: ``status`` (the last DaemonStatus record received, or None).",
    )?;
    Ok(Exceptions {
        fpr,
        daemon,
        timeout,
        load,
        dimension,
        model,
        geometry,
        parameter,
        scenario,
        log,
        identification,
    })
}

/// The exception classes (created on first use).
pub(crate) fn exceptions(py: Python<'_>) -> PyResult<&'static Exceptions> {
    EXCEPTIONS.get_or_try_init(py, || build(py))
}

/// Adds the exception classes to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let e = exceptions(py)?;
    m.add("FprError", e.fpr.clone_ref(py))?;
    m.add("LoadError", e.load.clone_ref(py))?;
    m.add("DimensionError", e.dimension.clone_ref(py))?;
    m.add("ModelError", e.model.clone_ref(py))?;
    m.add("GeometryError", e.geometry.clone_ref(py))?;
    m.add("ParameterError", e.parameter.clone_ref(py))?;
    m.add("ScenarioError", e.scenario.clone_ref(py))?;
    m.add("LogError", e.log.clone_ref(py))?;
    m.add("IdentificationError", e.identification.clone_ref(py))?;
    m.add("DaemonError", e.daemon.clone_ref(py))?;
    m.add("DaemonTimeout", e.timeout.clone_ref(py))?;
    Ok(())
}

/// A dimension in an expected shape: a fixed length or any length (a batch size).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Len {
    Any,
    Is(usize),
}

/// An error of the binding layer, convertible to a Python exception without the GIL held
/// until the conversion.
#[derive(Debug)]
pub(crate) enum Error {
    /// An array argument has the wrong shape.
    Dimension {
        argument: String,
        expected: Vec<Len>,
        got: Vec<usize>,
        /// Extra context (e.g. the batch row), appended to the message.
        context: String,
    },
    /// A robot file was refused.
    Load(CoreLoadError),
    /// The operation is not defined for this robot or configuration.
    Model(String),
    /// The geometric model has no solution.
    Geometry { message: String, distance: Option<f64> },
    /// A plain `ValueError` (bad option string, out-of-range index).
    Value(String),
    /// An invalid controller parameter, option or input (`field`, `value` as written).
    Parameter {
        message: String,
        field: String,
        value: Option<String>,
    },
    /// A scenario could not be loaded or set up.
    Scenario { message: String, file: Option<String> },
    /// An MCAP log could not be read or written.
    Log { message: String, file: String },
    /// A shared-memory operation with the daemon failed.
    Daemon(String),
    /// Identification refused its input (`kind`: the variant's name).
    Identification {
        message: String,
        file: Option<String>,
        kind: String,
    },
}

pub(crate) type Result<T, E = Error> = std::result::Result<T, E>;

fn shape_str(dims: impl Iterator<Item = String>) -> String {
    let v: Vec<String> = dims.collect();
    if v.len() == 1 {
        format!("({},)", v[0])
    } else {
        format!("({})", v.join(", "))
    }
}

impl Error {
    /// Wrong shape of `argument`.
    pub(crate) fn dimension(argument: &str, expected: Vec<Len>, got: &[usize]) -> Self {
        Self::Dimension {
            argument: argument.to_owned(),
            expected,
            got: got.to_vec(),
            context: String::new(),
        }
    }

    /// The same error, mentioning batch row `row`.
    pub(crate) fn at_row(self, row: usize) -> Self {
        match self {
            Self::Dimension {
                argument,
                expected,
                got,
                context,
            } => Self::Dimension {
                argument,
                expected,
                got,
                context: format!("{context} (batch row {row})"),
            },
            Self::Model(m) => Self::Model(format!("{m} (batch row {row})")),
            Self::Geometry { message, distance } => Self::Geometry {
                message: format!("{message} (batch row {row})"),
                distance,
            },
            other => other,
        }
    }

    fn message(&self) -> String {
        match self {
            Self::Dimension {
                argument,
                expected,
                got,
                context,
            } => {
                let exp = shape_str(expected.iter().map(|l| match l {
                    Len::Any => "N".to_owned(),
                    Len::Is(n) => n.to_string(),
                }));
                let got = shape_str(got.iter().map(|n| n.to_string()));
                format!("argument `{argument}` has shape {got}, the robot expects {exp}{context}")
            }
            Self::Load(e) => e.to_string(),
            Self::Model(m) | Self::Value(m) | Self::Daemon(m) => m.clone(),
            Self::Geometry { message, .. } => message.clone(),
            Self::Parameter { message, .. }
            | Self::Scenario { message, .. }
            | Self::Log { message, .. }
            | Self::Identification { message, .. } => message.clone(),
        }
    }

    fn to_pyerr(&self, py: Python<'_>) -> PyResult<PyErr> {
        let exc = exceptions(py)?;
        let msg = self.message();
        let err = match self {
            Self::Dimension {
                argument,
                expected,
                got,
                ..
            } => {
                let err = PyErr::from_type(exc.dimension.bind(py).clone(), msg);
                let v = err.value(py);
                v.setattr("argument", argument)?;
                let exp: Vec<Option<usize>> = expected
                    .iter()
                    .map(|l| match l {
                        Len::Any => None,
                        Len::Is(n) => Some(*n),
                    })
                    .collect();
                v.setattr("expected", PyTuple::new(py, exp)?)?;
                v.setattr("got", PyTuple::new(py, got)?)?;
                err
            }
            Self::Load(e) => {
                let err = PyErr::from_type(exc.load.bind(py).clone(), msg);
                let v = err.value(py);
                v.setattr("file", &e.file)?;
                let (field, value) = match &e.kind {
                    LoadErrorKind::Field { field, value, .. } => (Some(field.clone()), Some(value.clone())),
                    LoadErrorKind::Model(m) => (Some(m.field.clone()), Some(m.value.clone())),
                    _ => (None, None),
                };
                v.setattr("field", field)?;
                v.setattr("value", value)?;
                err
            }
            Self::Model(_) => PyErr::from_type(exc.model.bind(py).clone(), msg),
            Self::Daemon(_) => PyErr::from_type(exc.daemon.bind(py).clone(), msg),
            Self::Geometry { distance, .. } => {
                let err = PyErr::from_type(exc.geometry.bind(py).clone(), msg);
                err.value(py).setattr("distance", *distance)?;
                err
            }
            Self::Value(_) => PyValueError::new_err(msg),
            Self::Parameter { field, value, .. } => {
                let err = PyErr::from_type(exc.parameter.bind(py).clone(), msg);
                let v = err.value(py);
                v.setattr("field", field)?;
                v.setattr("value", value)?;
                err
            }
            Self::Scenario { file, .. } => {
                let err = PyErr::from_type(exc.scenario.bind(py).clone(), msg);
                err.value(py).setattr("file", file)?;
                err
            }
            Self::Log { file, .. } => {
                let err = PyErr::from_type(exc.log.bind(py).clone(), msg);
                err.value(py).setattr("file", file)?;
                err
            }
            Self::Identification { file, kind, .. } => {
                let err = PyErr::from_type(exc.identification.bind(py).clone(), msg);
                let v = err.value(py);
                v.setattr("file", file)?;
                v.setattr("kind", kind)?;
                err
            }
        };
        Ok(err)
    }
}

impl From<Error> for PyErr {
    fn from(e: Error) -> Self {
        Python::attach(|py| {
            e.to_pyerr(py)
                .unwrap_or_else(|inner| PyRuntimeError::new_err(format!("{}: {inner}", e.message())))
        })
    }
}

impl Error {
    /// An invalid parameter `field` (= `value`): `message` says why.
    pub(crate) fn parameter(field: impl Into<String>, value: Option<String>, why: &str) -> Self {
        let field = field.into();
        let message = match &value {
            Some(v) => format!("`{field}` = {v}: {why}"),
            None => format!("`{field}`: {why}"),
        };
        Self::Parameter { message, field, value }
    }

    /// A controller-table error of the core loader (`controller.…` field) as a
    /// [`Error::Parameter`]; any other load error stays a load error.
    pub(crate) fn from_controller(e: CoreLoadError) -> Self {
        match &e.kind {
            LoadErrorKind::Field { field, value, .. } => Self::Parameter {
                message: e.to_string(),
                field: field.clone(),
                value: Some(value.clone()),
            },
            _ => Self::Load(e),
        }
    }
}

impl From<CoreLoadError> for Error {
    fn from(e: CoreLoadError) -> Self {
        Self::Load(e)
    }
}

impl From<fpr_core::DimensionError> for Error {
    fn from(e: fpr_core::DimensionError) -> Self {
        Self::Dimension {
            argument: e.argument.to_owned(),
            expected: vec![Len::Is(e.expected)],
            got: vec![e.got],
            context: String::new(),
        }
    }
}

impl From<fpr_core::full_model::FullModelError> for Error {
    fn from(e: fpr_core::full_model::FullModelError) -> Self {
        use fpr_core::full_model::FullModelError as F;
        match e {
            F::Dimension(d) => d.into(),
            F::SphericalDrone => Self::Model(
                "the full model needs every drone to be a body of the tree (attachment = \"rigid\"); \
                 this robot has spherical drones: use dynamics() (the decoupled model) instead"
                    .to_owned(),
            ),
            F::Singular(_) => Self::Model(format!("full model: {e}")),
        }
    }
}

impl From<fpr_core::two_drone::GeometryError> for Error {
    fn from(e: fpr_core::two_drone::GeometryError) -> Self {
        use fpr_core::two_drone::GeometryError as G;
        let distance = match e {
            G::Unreachable(d) => Some(d),
            G::NonFinite => None,
        };
        Self::Geometry {
            message: format!("geometric model: {e}"),
            distance,
        }
    }
}
