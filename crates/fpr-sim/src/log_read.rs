//! An MCAP log (as the simulator writes it) read back into columns: the reader behind
//! `fpr.read_mcap` (Python) and `fpr report`.
//!
//! JSON channels (one named number per field, `null` for a non-finite value) become one
//! column per field; `foxglove.FrameTransforms` protobuf channels (`/tf`) become per-frame
//! translation and rotation rows; other channels keep their raw message bytes. Every
//! channel has `t`, the log time in seconds.

use foxglove::messages::FrameTransforms;
use std::collections::BTreeMap;
use std::path::Path;

/// The data of one channel.
#[derive(Debug, Clone, PartialEq)]
pub enum Channel {
    /// Field names (order of first appearance) and their values (NaN when absent).
    Json {
        /// Field names.
        fields: Vec<String>,
        /// One column per field, one row per message.
        values: Vec<Vec<f64>>,
    },
    /// Child frames (order of first appearance), their parents, and per message
    /// `[x y z]` (m), `[x y z w]` (quaternion) per frame (NaN when the frame is absent).
    Tf {
        /// Child frame names.
        frames: Vec<String>,
        /// Their parents.
        parents: Vec<String>,
        /// Per message, per frame.
        translation: Vec<Vec<[f64; 3]>>,
        /// Per message, per frame.
        rotation: Vec<Vec<[f64; 4]>>,
    },
    /// Other channels: the messages' bytes.
    Raw(Vec<Vec<u8>>),
}

/// One topic of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct Topic {
    /// Topic name, e.g. `/error`.
    pub name: String,
    /// Message encoding (`json`, `protobuf`…).
    pub encoding: String,
    /// Schema name.
    pub schema: String,
    /// Log time of each message, s.
    pub t: Vec<f64>,
    /// The messages.
    pub data: Channel,
}

impl Topic {
    /// A JSON field's column, if this is a JSON topic with that field.
    pub fn field(&self, name: &str) -> Option<&[f64]> {
        match &self.data {
            Channel::Json { fields, values } => fields.iter().position(|f| f == name).map(|k| &values[k][..]),
            _ => None,
        }
    }

    /// The JSON fields (empty for other topics).
    pub fn fields(&self) -> &[String] {
        match &self.data {
            Channel::Json { fields, .. } => fields,
            _ => &[],
        }
    }
}

/// A log read back.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRead {
    /// Topics, in the order of their first message.
    pub topics: Vec<Topic>,
    /// Metadata records `(name, key → value)` (the simulator writes `fpr`: scenario,
    /// robot, seed, …). Empty for a damaged file read partially (they are in its lost
    /// summary).
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// `None` for an intact file; for a damaged one read partially, where and what the
    /// damage is (`"byte N: …"`).
    pub damage: Option<String>,
}

impl LogRead {
    /// The topic named `name`.
    pub fn topic(&self, name: &str) -> Option<&Topic> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// The metadata record named `name`.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata.iter().find(|(n, _)| n == name).map(|(_, m)| m)
    }
}

/// Why a log could not be read: the file and what is wrong, with the byte offset of a
/// damage or the topic and message of an undecodable one.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    /// The file.
    pub file: String,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.file, self.message)
    }
}

impl std::error::Error for ReadError {}

/// Reads `path`. A damaged file (truncated, corrupted, concatenated: located by
/// [`crate::log_scan::first_damage`] before any length in it is trusted) is an error
/// naming the byte offset, or with `partial`, its readable prefix: the records before
/// the damage, and the damage in [`LogRead::damage`]. `partial_hint` is appended to the
/// damage error (how the caller's user asks for the prefix).
pub fn read(path: &Path, partial: bool, partial_hint: &str) -> Result<LogRead, ReadError> {
    let file = path.display().to_string();
    let err = |m: String| ReadError {
        message: m,
        file: file.clone(),
    };
    let all = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
    let damage = crate::log_scan::first_damage(&all);
    let bytes = match &damage {
        None => &all[..],
        Some(d) if partial && d.offset >= mcap::MAGIC.len() => &all[..d.offset],
        Some(d) => {
            return Err(err(format!(
                "damaged MCAP file at {d}{}",
                if partial { "" } else { partial_hint }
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
                let msg = <FrameTransforms as foxglove::Decode>::decode(&m.data[..])
                    .map_err(|e| err(at(&format!("invalid foxglove.FrameTransforms: {e}"))))?;
                let nan3 = [f64::NAN; 3];
                let nan4 = [f64::NAN; 4];
                for tr in &msg.transforms {
                    if !frames.contains(&tr.child_frame_id) {
                        frames.push(tr.child_frame_id.clone());
                        parents.push(tr.parent_frame_id.clone());
                    }
                }
                let mut tl = vec![nan3; frames.len()];
                let mut rt = vec![nan4; frames.len()];
                for tr in &msg.transforms {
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
    Ok(LogRead {
        topics,
        metadata,
        damage: damage.map(|d| d.to_string()),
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
