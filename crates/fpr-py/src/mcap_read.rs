//! `fpr.read_mcap`: an MCAP log (as the simulator writes it) back as numpy arrays.
//!
//! JSON channels (one named number per field, `null` for a non-finite value) become
//! one `(N,)` array per field; `foxglove.FrameTransforms` protobuf channels (`/tf`)
//! become per-frame translation and rotation arrays; other channels keep their raw
//! message bytes. Every channel has `t`, the log time in seconds.

use crate::errors::{Error, Result};
use foxglove::messages::FrameTransforms;
use numpy::IntoPyArray;
use numpy::ndarray::{Array1, Array3};
use prost::Message as _;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use std::collections::BTreeMap;
use std::path::PathBuf;

enum Channel {
    /// Field names (order of first appearance) and their values (NaN when absent).
    Json {
        fields: Vec<String>,
        values: Vec<Vec<f64>>,
    },
    /// Child frames (order of first appearance), their parents, and per message
    /// `[x y z]`, `[x y z w]` per frame (NaN when the frame is absent).
    Tf {
        frames: Vec<String>,
        parents: Vec<String>,
        translation: Vec<Vec<[f64; 3]>>,
        rotation: Vec<Vec<[f64; 4]>>,
    },
    Raw(Vec<Vec<u8>>),
}

struct Topic {
    name: String,
    encoding: String,
    schema: String,
    t: Vec<f64>,
    data: Channel,
}

struct Log {
    topics: Vec<Topic>,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    damage: Option<String>,
}

/// Reads `path`. A damaged file (truncated, corrupted, concatenated: located by
/// [`fpr_sim::log_scan::first_damage`] before any length in it is trusted) is an error
/// naming the byte offset, or with `partial`, its readable prefix: the records before
/// the damage, and the damage in [`Log::damage`].
fn read(path: &PathBuf, partial: bool) -> Result<Log> {
    let file = path.display().to_string();
    let err = |m: String| Error::Log {
        message: format!("{file}: {m}"),
        file: file.clone(),
    };
    let all = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
    let damage = fpr_sim::log_scan::first_damage(&all);
    let bytes = match &damage {
        None => &all[..],
        Some(d) if partial && d.offset >= mcap::MAGIC.len() => &all[..d.offset],
        Some(d) => {
            return Err(err(format!(
                "damaged MCAP file at {d}{}",
                if partial {
                    ""
                } else {
                    " (read_mcap(..., partial=True) reads the records before it)"
                }
            )));
        }
    };
    let options = if damage.is_some() {
        mcap::read::Options::IgnoreEndMagic.into()
    } else {
        Default::default()
    };
    let mut topics: Vec<Topic> = Vec::new();
    let mut by_id: BTreeMap<u16, usize> = BTreeMap::new();
    let stream =
        mcap::MessageStream::new_with_options(bytes, options).map_err(|e| err(format!("not an MCAP file: {e}")))?;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            // The prefix ends without a footer: the stream's error at its end is expected.
            Err(_) if damage.is_some() => break,
            Err(e) => return Err(err(format!("corrupt MCAP file: {e}"))),
        };
        let k = *by_id.entry(m.channel.id).or_insert_with(|| {
            let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
            let data = if m.channel.message_encoding == "json" {
                Channel::Json {
                    fields: Vec::new(),
                    values: Vec::new(),
                }
            } else if m.channel.message_encoding == "protobuf" && schema == "foxglove.FrameTransforms" {
                Channel::Tf {
                    frames: Vec::new(),
                    parents: Vec::new(),
                    translation: Vec::new(),
                    rotation: Vec::new(),
                }
            } else {
                Channel::Raw(Vec::new())
            };
            topics.push(Topic {
                name: m.channel.topic.clone(),
                encoding: m.channel.message_encoding.clone(),
                schema,
                t: Vec::new(),
                data,
            });
            topics.len() - 1
        });
        let topic = &mut topics[k];
        let row = topic.t.len();
        topic.t.push(m.log_time as f64 * 1e-9);
        let at = |what: &str| format!("topic {} message {} (sequence {}): {what}", topic.name, row, m.sequence);
        match &mut topic.data {
            Channel::Json { fields, values } => {
                let Ordered(obj) =
                    serde_json::from_slice(&m.data).map_err(|e| err(at(&format!("invalid JSON object: {e}"))))?;
                for (key, v) in obj {
                    let x = match v {
                        serde_json::Value::Number(n) => n.as_f64().unwrap_or(f64::NAN),
                        serde_json::Value::Null => f64::NAN,
                        serde_json::Value::Bool(b) => f64::from(u8::from(b)),
                        other => return Err(err(at(&format!("field `{key}` = {other}: not a number")))),
                    };
                    let c = match fields.iter().position(|f| *f == key) {
                        Some(c) => c,
                        None => {
                            fields.push(key);
                            values.push(vec![f64::NAN; row]);
                            fields.len() - 1
                        }
                    };
                    values[c].resize(row, f64::NAN);
                    values[c].push(x);
                }
                for v in values.iter_mut() {
                    v.resize(row + 1, f64::NAN);
                }
            }
            Channel::Tf {
                frames,
                parents,
                translation,
                rotation,
            } => {
                let msg = FrameTransforms::decode(&m.data[..])
                    .map_err(|e| err(at(&format!("invalid foxglove.FrameTransforms: {e}"))))?;
                let nan3 = [f64::NAN; 3];
                let nan4 = [f64::NAN; 4];
                for tr in v_iter(&msg) {
                    if !frames.contains(&tr.child_frame_id) {
                        frames.push(tr.child_frame_id.clone());
                        parents.push(tr.parent_frame_id.clone());
                    }
                }
                let mut tl = vec![nan3; frames.len()];
                let mut rt = vec![nan4; frames.len()];
                for tr in v_iter(&msg) {
                    let c = frames.iter().position(|f| *f == tr.child_frame_id).unwrap_or(0);
                    if let Some(p) = &tr.translation {
                        tl[c] = [p.x, p.y, p.z];
                    }
                    if let Some(q) = &tr.rotation {
                        rt[c] = [q.x, q.y, q.z, q.w];
                    }
                }
                translation.push(tl);
                rotation.push(rt);
            }
            Channel::Raw(v) => v.push(m.data.to_vec()),
        }
    }
    let mut metadata = Vec::new();
    if damage.is_none()
        && let Ok(Some(summary)) = mcap::Summary::read(bytes)
    {
        for idx in &summary.metadata_indexes {
            let md = mcap::read::metadata(bytes, idx).map_err(|e| err(format!("corrupt metadata record: {e}")))?;
            metadata.push((md.name, md.metadata));
        }
    }
    Ok(Log {
        topics,
        metadata,
        damage: damage.map(|d| d.to_string()),
    })
}

fn v_iter(m: &FrameTransforms) -> impl Iterator<Item = &foxglove::messages::FrameTransform> {
    m.transforms.iter()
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

/// A JSON object's fields in the order they are written (the log's column order).
/// Written here rather than with serde_json's `preserve_order` feature: that feature
/// changes serde_json for every crate of the build, so the Python extension's release
/// build could not reuse the artefacts of `fpr`'s (everything downstream of serde_json,
/// rapier3d included, built twice: ~5 min of the test command).
struct Ordered(Vec<(String, serde_json::Value)>);

impl<'de> serde::Deserialize<'de> for Ordered {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Ordered;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut a: A) -> Result<Ordered, A::Error> {
                let mut v = Vec::with_capacity(a.size_hint().unwrap_or(0));
                while let Some(e) = a.next_entry()? {
                    v.push(e);
                }
                Ok(Ordered(v))
            }
        }
        d.deserialize_map(V)
    }
}
