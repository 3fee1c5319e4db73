//! `fpr.read_mcap`: an MCAP log (as the simulator writes it) back as numpy arrays.
//!
//! JSON channels (one named number per field, `null` for a non-finite value) become
//! one `(N,)` array per field; `foxglove.FrameTransforms` protobuf channels (`/tf`)
//! become per-frame translation and rotation arrays; other channels keep their raw
//! message bytes. Every channel has `t`, the log time in seconds.

use crate::errors::{Error, Result};
use numpy::IntoPyArray;
use numpy::ndarray::{Array1, Array3};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use std::path::PathBuf;

use fpr_sim::log_read::{Channel, LogRead as Log};

/// Reads `path` ([`fpr_sim::log_read::read`]), its errors as [`Error::Log`].
fn read(path: &std::path::Path, partial: bool) -> Result<Log> {
    fpr_sim::log_read::read(
        path,
        partial,
        " (read_mcap(..., partial=True) reads the records before it)",
    )
    .map_err(|e| Error::Log {
        message: e.to_string(),
        file: e.file,
    })
}

/// An MCAP log read back: ``log[topic]`` is a dict of numpy arrays.
///
/// JSON channels (``/reference``, ``/measurement``, ``/truth``, ``/error``,
/// ``/status``, ``/rotors`` of the simulator): ``{"t": (N,), <field>: (N,), …}``
/// (float64; NaN for ``null`` or a field absent from a message). ``foxglove.FrameTransforms``
/// channels (``/tf``): ``{"t": (N,), "frames": [child frame names], "parents": [...],
/// "translation": (N, F, 3) m, "rotation": (N, F, 4) quaternions [x, y, z, w]}``.
/// Other channels: ``{"t": (N,), "data": [bytes, …]}``. ``t`` is the log time, s.
#[pyclass(frozen, module = "fpr._fpr")]
pub struct McapLog {
    /// The file read.
    #[pyo3(get)]
    path: PathBuf,
    /// Topics, in the order of their first message.
    #[pyo3(get)]
    topics: Vec<String>,
    /// Channel message encodings by topic (``"json"``, ``"protobuf"``…).
    #[pyo3(get)]
    encodings: Py<PyDict>,
    /// Schema names by topic.
    #[pyo3(get)]
    schemas: Py<PyDict>,
    /// Metadata records: ``{name: {key: value}}`` (the simulator writes ``fpr``:
    /// scenario, robot, seed).
    #[pyo3(get)]
    metadata: Py<PyDict>,
    /// ``{topic: {field: array}}``.
    #[pyo3(get)]
    channels: Py<PyDict>,
    /// ``None`` for an intact file; with ``read_mcap(..., partial=True)`` on a damaged
    /// one, where and what the damage is (``"byte N: …"``): the arrays hold the records
    /// before it (no metadata: it is in the lost summary).
    #[pyo3(get)]
    damage: Option<String>,
}

#[pymethods]
impl McapLog {
    fn __getitem__<'py>(&self, py: Python<'py>, topic: &str) -> PyResult<Bound<'py, PyAny>> {
        match self.channels.bind(py).get_item(topic)? {
            Some(v) => Ok(v),
            None => Err(pyo3::exceptions::PyKeyError::new_err(format!(
                "no topic {topic:?} in {} (topics: {})",
                self.path.display(),
                self.topics.join(", ")
            ))),
        }
    }

    fn __contains__(&self, topic: &str) -> bool {
        self.topics.iter().any(|t| t == topic)
    }

    fn __len__(&self) -> usize {
        self.topics.len()
    }

    /// The topics (as ``dict.keys``).
    fn keys(&self) -> Vec<String> {
        self.topics.clone()
    }

    fn __repr__(&self) -> String {
        format!("McapLog(path='{}', topics={:?})", self.path.display(), self.topics)
    }
}

/// Reads an MCAP log (e.g. written by :func:`simulate` with ``out=``) into an
/// :class:`McapLog` of numpy arrays. The file is decoded with the GIL released.
/// Raises :class:`fpr.LogError` (unreadable, not MCAP, undecodable message, or a
/// damaged file: truncated, corrupted or two logs concatenated, named by its byte
/// offset). With ``partial=True`` a damaged file gives its readable prefix instead, the
/// damage in :attr:`McapLog.damage`.
#[pyfunction]
#[pyo3(signature = (path, partial = false))]
pub(crate) fn read_mcap(py: Python<'_>, path: PathBuf, partial: bool) -> PyResult<McapLog> {
    let p = path.clone();
    let log = py.detach(move || read(&p, partial))?;
    let channels = PyDict::new(py);
    let encodings = PyDict::new(py);
    let schemas = PyDict::new(py);
    let mut names = Vec::new();
    for topic in log.topics {
        let d = PyDict::new(py);
        let n = topic.t.len();
        d.set_item("t", Array1::from_vec(topic.t).into_pyarray(py))?;
        match topic.data {
            Channel::Json { fields, values } => {
                for (f, v) in fields.into_iter().zip(values) {
                    d.set_item(f, Array1::from_vec(v).into_pyarray(py))?;
                }
            }
            Channel::Tf {
                frames,
                parents,
                translation,
                rotation,
            } => {
                let nf = frames.len();
                let mut tl = Array3::<f64>::from_elem((n, nf, 3), f64::NAN);
                let mut rt = Array3::<f64>::from_elem((n, nf, 4), f64::NAN);
                for (r, (a, b)) in translation.iter().zip(&rotation).enumerate() {
                    for c in 0..a.len().min(nf) {
                        for k in 0..3 {
                            tl[[r, c, k]] = a[c][k];
                        }
                        for k in 0..4 {
                            rt[[r, c, k]] = b[c][k];
                        }
                    }
                }
                d.set_item("frames", PyList::new(py, frames)?)?;
                d.set_item("parents", PyList::new(py, parents)?)?;
                d.set_item("translation", tl.into_pyarray(py))?;
                d.set_item("rotation", rt.into_pyarray(py))?;
            }
            Channel::Raw(v) => {
                let items: Vec<Bound<'_, PyBytes>> = v.iter().map(|b| PyBytes::new(py, b)).collect();
                d.set_item("data", PyList::new(py, items)?)?;
            }
        }
        channels.set_item(&topic.name, d)?;
        encodings.set_item(&topic.name, &topic.encoding)?;
        schemas.set_item(&topic.name, &topic.schema)?;
        names.push(topic.name);
    }
    let metadata = PyDict::new(py);
    for (name, kv) in log.metadata {
        let d = PyDict::new(py);
        for (k, v) in kv {
            d.set_item(k, v)?;
        }
        metadata.set_item(name, d)?;
    }
    Ok(McapLog {
        path,
        topics: names,
        encodings: encodings.unbind(),
        schemas: schemas.unbind(),
        metadata: metadata.unbind(),
        channels: channels.unbind(),
        damage: log.damage,
    })
}
