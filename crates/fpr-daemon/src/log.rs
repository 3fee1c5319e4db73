//! The flight log: every input, estimate, command, status and mode change goes to an
//! MCAP file written by a background thread.
//!
//! The control loop hands records to a bounded queue ([`std::sync::mpsc::sync_channel`],
//! preallocated) with `try_send`: it never blocks on the disk and never allocates; when
//! the queue is full the record is dropped and counted ([`Log::dropped`]). The writer
//! thread encodes the records as JSON (one channel per topic, JSON schema), writes them
//! in LZ4-compressed chunks: every [`crate::config::LogConfig::flush_period`] it closes the
//! current chunk and flushes the file, so after a crash or a kill everything up to the
//! last flush stays readable (read it with `mcap::MessageStream` and the
//! `IgnoreEndMagic` option; a cleanly closed log also has its summary).
//!
//! Topics: `/imu`, `/mocap`, `/command`, `/estimate`, `/status`, `/mode`, `/request`,
//! `/setpoint`. Log time: the daemon's `CLOCK_MONOTONIC` at logging, ns.
//!
//! With a live view (`--foxglove PORT`, [`Log::start_with`]) the writer thread also hands
//! each record's JSON to a Foxglove WebSocket server ([`crate::live`]) on the same
//! topics — from this thread, so the control loop's cost is the same `try_send` with or
//! without it; a client that cannot keep up loses messages in the server's own
//! per-client queue, the control loop never waits. The file is then optional.

use crate::messages::{DaemonStatus, ImuSample, MocapPose, ModeRequest, MotorCommand, Setpoint};
use crate::mode::Mode;
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Largest number of coordinates in an [`Estimate`] record.
pub const MAX_Q: usize = 12;

/// The estimator's output of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Daemon time, s.
    pub time_s: f64,
    /// Number of coordinates used in `q`, `qd`.
    pub n: usize,
    /// Robot coordinates `q` (model order), m and rad.
    pub q: [f64; MAX_Q],
    /// `q̇`, m/s and rad/s.
    pub qd: [f64; MAX_Q],
    /// Estimated `q_x`, m.
    pub q_x: [f64; 4],
    /// Reference `q_x`, m.
    pub reference_q_x: [f64; 4],
    /// Assembly mode of the estimator: +1 (`q_2 > 0`, "low") or −1 (`q_2 < 0`, "high";
    /// 0 in a default record), at every tick (`DaemonStatus` carries it too since v2, in the
    /// status records written every 10 ticks).
    pub assembly: i8,
    /// Assembly-mode switches made by the estimator's tracking since start.
    pub mode_switches: u64,
}

/// A mode change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeChange {
    /// Daemon time, s.
    pub time_s: f64,
    /// Mode before.
    pub from: Mode,
    /// Mode after.
    pub to: Mode,
    /// Failsafe bits.
    pub failsafe: u32,
}

/// One log record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    /// An IMU sample as received (accepted or not: `accepted`).
    Imu(ImuSample, bool),
    /// A motion-capture pose as received.
    Mocap(MocapPose, bool),
    /// A motor command sent.
    Command(MotorCommand),
    /// The estimate and reference of a tick.
    Estimate(Estimate),
    /// A status sent.
    Status(DaemonStatus),
    /// A mode change.
    Mode(ModeChange),
    /// A mode request received (`accepted`).
    Request(ModeRequest, bool),
    /// A setpoint received (`accepted`).
    Setpoint(Setpoint, bool),
}

/// Topics, in channel order.
pub const TOPICS: [&str; 8] = [
    "/imu",
    "/mocap",
    "/command",
    "/estimate",
    "/status",
    "/mode",
    "/request",
    "/setpoint",
];

/// Index of `/status` in [`TOPICS`] (its records carry the live view's clock).
const STATUS_TOPIC: usize = 4;

impl Record {
    fn topic(&self) -> usize {
        match self {
            Self::Imu(..) => 0,
            Self::Mocap(..) => 1,
            Self::Command(_) => 2,
            Self::Estimate(_) => 3,
            Self::Status(_) => 4,
            Self::Mode(_) => 5,
            Self::Request(..) => 6,
            Self::Setpoint(..) => 7,
        }
    }
}

fn num(s: &mut String, v: f64) {
    if v.is_finite() {
        let _ = write!(s, "{v}");
    } else {
        s.push_str("null");
    }
}

fn arr(s: &mut String, key: &str, v: &[f64]) {
    let _ = write!(s, "\"{key}\":[");
    for (k, x) in v.iter().enumerate() {
        if k > 0 {
            s.push(',');
        }
        num(s, *x);
    }
    s.push_str("],");
}

fn uarr(s: &mut String, key: &str, v: &[u64]) {
    let _ = write!(s, "\"{key}\":[");
    for (k, x) in v.iter().enumerate() {
        if k > 0 {
            s.push(',');
        }
        let _ = write!(s, "{x}");
    }
    s.push_str("],");
}

/// JSON encoding of a record (the writer thread's format).
pub fn to_json(r: &Record, s: &mut String) {
    s.clear();
    s.push('{');
    match r {
        Record::Imu(m, ok) => {
            let _ = write!(
                s,
                "\"timestamp_ns\":{},\"seq\":{},\"drone\":{},",
                m.timestamp_ns, m.seq, m.drone
            );
            arr(s, "gyro_rad_s", &m.gyro_rad_s);
            arr(s, "accel_m_s2", &m.accel_m_s2);
            let _ = write!(s, "\"accepted\":{ok}");
        }
        Record::Mocap(m, ok) => {
            let _ = write!(
                s,
                "\"timestamp_ns\":{},\"seq\":{},\"body\":{},",
                m.timestamp_ns, m.seq, m.body
            );
            arr(s, "position_m", &m.position_m);
            arr(s, "orientation_xyzw", &m.orientation_xyzw);
            let _ = write!(s, "\"accepted\":{ok}");
        }
        Record::Command(m) => {
            let _ = write!(
                s,
                "\"timestamp_ns\":{},\"seq\":{},\"sample_seq\":{},\"sample_timestamp_ns\":{},\"drone\":{},\"mode\":{},",
                m.timestamp_ns, m.seq, m.sample_seq, m.sample_timestamp_ns, m.drone, m.mode
            );
            arr(s, "rotor_rad_s", &m.rotor_rad_s);
            s.pop();
        }
        Record::Estimate(e) => {
            s.push_str("\"time_s\":");
            num(s, e.time_s);
            s.push(',');
            let n = e.n.min(MAX_Q);
            arr(s, "q", &e.q[..n]);
            arr(s, "qd", &e.qd[..n]);
            arr(s, "q_x", &e.q_x);
            arr(s, "reference_q_x", &e.reference_q_x);
            let _ = write!(s, "\"assembly\":{},\"mode_switches\":{}", e.assembly, e.mode_switches);
        }
        Record::Status(m) => {
            let _ = write!(
                s,
                "\"timestamp_ns\":{},\"seq\":{},\"time_s\":{},\"sensor_time_s\":{},\"mode\":{},\"failsafe\":{},\"estimator\":{},\"controller\":{},",
                m.timestamp_ns, m.seq, m.time_s, m.sensor_time_s, m.mode, m.failsafe, m.estimator, m.controller
            );
            s.push_str("\"reference_time_s\":");
            num(s, m.reference_time_s);
            s.push(',');
            arr(s, "q_x_m", &m.q_x_m);
            arr(s, "reference_q_x_m", &m.reference_q_x_m);
            let _ = write!(
                s,
                "\"loop_last_ns\":{},\"loop_max_ns\":{},\"jitter_last_ns\":{},\"jitter_max_ns\":{},\"overruns\":{},\"imu_missed_ticks\":{},\"accepted_imu\":{},\"accepted_mocap\":{},",
                m.loop_last_ns,
                m.loop_max_ns,
                m.jitter_last_ns,
                m.jitter_max_ns,
                m.overruns,
                m.imu_missed_ticks,
                m.accepted_imu,
                m.accepted_mocap
            );
            uarr(s, "rejected_imu", &m.rejected_imu);
            uarr(s, "rejected_mocap", &m.rejected_mocap);
            let _ = write!(
                s,
                "\"rejected_requests\":{},\"log_dropped\":{},\"driver_reattached\":{},\"estimator_rejections\":{},\"assembly\":{},\"mode_switches\":{},",
                m.rejected_requests,
                m.log_dropped,
                m.driver_reattached,
                m.estimator_rejections,
                m.assembly,
                m.mode_switches
            );
            let n = (m.external_len as usize).min(m.external_tau.len());
            arr(s, "external_tau", &m.external_tau[..n]);
            arr(s, "external_force_n", &m.external_force_n);
            arr(s, "external_moment_nm", &m.external_moment_nm);
            let _ = write!(
                s,
                "\"observer\":{},\"observer_refused\":{}",
                m.observer, m.observer_refused
            );
        }
        Record::Mode(m) => {
            s.push_str("\"time_s\":");
            num(s, m.time_s);
            let _ = write!(
                s,
                ",\"from\":\"{}\",\"to\":\"{}\",\"failsafe\":{}",
                m.from.name(),
                m.to.name(),
                m.failsafe
            );
        }
        Record::Request(m, ok) => {
            let _ = write!(
                s,
                "\"timestamp_ns\":{},\"seq\":{},\"request\":{},\"accepted\":{ok}",
                m.timestamp_ns, m.seq, m.request
            );
        }
        Record::Setpoint(m, ok) => {
            let _ = write!(
                s,
                "\"timestamp_ns\":{},\"seq\":{},\"kind\":{},",
                m.timestamp_ns, m.seq, m.kind
            );
            arr(s, "q_x_m", &m.q_x_m);
            arr(s, "qd_x_m_s", &m.qd_x_m_s);
            arr(s, "qdd_x_m_s2", &m.qdd_x_m_s2);
            let _ = write!(s, "\"accepted\":{ok}");
        }
    }
    s.push('}');
}

/// Why the log could not be opened or written.
#[derive(Debug)]
pub enum LogError {
    /// The file could not be created.
    Create(String, std::io::Error),
    /// MCAP writing failed.
    Mcap(String, mcap::McapError),
    /// The writer thread panicked.
    Thread,
    /// The live view's channels could not be created.
    Live(String),
}

impl std::fmt::Display for LogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Create(p, e) => write!(f, "log {p}: cannot create: {e}"),
            Self::Mcap(p, e) => write!(f, "log {p}: {e}"),
            Self::Thread => f.write_str("log writer thread panicked"),
            Self::Live(e) => write!(f, "live view: {e}"),
        }
    }
}

impl std::error::Error for LogError {}

/// What the writer did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LogSummary {
    /// Records written.
    pub written: u64,
    /// Records dropped (queue full).
    pub dropped: u64,
}

/// Handle of the log (see the [module documentation](self)).
#[derive(Debug)]
pub struct Log {
    tx: Option<SyncSender<(u64, Record)>>,
    dropped: Arc<AtomicU64>,
    thread: Option<JoinHandle<Result<u64, LogError>>>,
}

type McapWriter = mcap::Writer<BufWriter<File>>;

/// The JSON schema of every record (an object; the fields are the record's).
const RECORD_SCHEMA: &[u8] = br#"{"type":"object"}"#;

fn open(path: &Path) -> Result<(McapWriter, Vec<u16>), LogError> {
    let name = path.display().to_string();
    let f = File::create(path).map_err(|e| LogError::Create(name.clone(), e))?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile("")
        .create(BufWriter::new(f))
        .map_err(|e| LogError::Mcap(name.clone(), e))?;
    let schema = w
        .add_schema("fpr.daemon.Record", "jsonschema", RECORD_SCHEMA)
        .map_err(|e| LogError::Mcap(name.clone(), e))?;
    let mut ids = Vec::new();
    for t in TOPICS {
        ids.push(
            w.add_channel(schema, t, "json", &BTreeMap::new())
                .map_err(|e| LogError::Mcap(name.clone(), e))?,
        );
    }
    Ok((w, ids))
}

/// The live view the writer thread streams to (a unit type without the `live` feature).
#[cfg(feature = "live")]
pub type LiveView = crate::live::Live;
/// The live view the writer thread streams to (a unit type without the `live` feature).
#[cfg(not(feature = "live"))]
pub type LiveView = ();

fn writer(
    mut w: Option<McapWriter>,
    ids: Vec<u16>,
    rx: Receiver<(u64, Record)>,
    flush: Duration,
    name: String,
    live: Option<LiveView>,
) -> Result<u64, LogError> {
    let err = |e| LogError::Mcap(name.clone(), e);
    let mut text = String::with_capacity(1024);
    let mut seq = [0u32; TOPICS.len()];
    let mut written = 0u64;
    let mut last_flush = Instant::now();
    loop {
        let left = flush.saturating_sub(last_flush.elapsed());
        match rx.recv_timeout(left) {
            Ok((t, r)) => {
                to_json(&r, &mut text);
                let k = r.topic();
                #[cfg(feature = "live")]
                if let Some(l) = &live {
                    if k == STATUS_TOPIC {
                        l.time(t);
                    }
                    l.log(k as u16, text.as_bytes(), t);
                }
                if let Some(w) = w.as_mut() {
                    w.write_to_known_channel(
                        &MessageHeader {
                            channel_id: ids[k],
                            sequence: seq[k],
                            log_time: t,
                            publish_time: t,
                        },
                        text.as_bytes(),
                    )
                    .map_err(err)?;
                }
                seq[k] = seq[k].wrapping_add(1);
                written += 1;
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if last_flush.elapsed() >= flush {
            if let Some(w) = w.as_mut() {
                w.flush().map_err(err)?;
            }
            last_flush = Instant::now();
        }
    }
    if let Some(w) = w.as_mut() {
        w.finish().map_err(err)?;
    }
    #[cfg(not(feature = "live"))]
    let _ = live;
    // (The live view, dropped here, stops its server after the queued messages.)
    Ok(written)
}

impl Log {
    /// Creates the file and starts the writer thread; `queue` records of capacity.
    pub fn start(path: &Path, queue: usize, flush_period: f64) -> Result<Self, LogError> {
        Self::start_with(Some(path), None, queue, flush_period)
    }

    /// [`Log::start`] with an optional file and an optional live view (its channels, one
    /// per topic with the topic's index as id, advertised now; it stops when the log is
    /// finished). With neither, the records are only counted.
    pub fn start_with(
        path: Option<&Path>,
        live: Option<LiveView>,
        queue: usize,
        flush_period: f64,
    ) -> Result<Self, LogError> {
        let (w, ids) = match path {
            Some(p) => {
                let (w, ids) = open(p)?;
                (Some(w), ids)
            }
            None => (None, (0..TOPICS.len() as u16).collect()),
        };
        #[cfg(feature = "live")]
        let live = match live {
            Some(mut l) => {
                for (k, t) in TOPICS.iter().enumerate() {
                    l.add_channel(k as u16, t, "json", ("fpr.daemon.Record", "jsonschema", RECORD_SCHEMA))
                        .map_err(|e| LogError::Live(e.to_string()))?;
                }
                Some(l)
            }
            None => None,
        };
        let (tx, rx) = sync_channel(queue.max(1));
        let flush = Duration::from_secs_f64(flush_period.max(1e-3));
        let name = path.map_or_else(|| "(live view only)".into(), |p| p.display().to_string());
        let thread_name = name.clone();
        let thread = std::thread::Builder::new()
            .name("fpr-log".into())
            .spawn(move || writer(w, ids, rx, flush, thread_name, live))
            .map_err(|e| LogError::Create(name, e))?;
        Ok(Self {
            tx: Some(tx),
            dropped: Arc::new(AtomicU64::new(0)),
            thread: Some(thread),
        })
    }

    /// Queues a record logged at `t_ns`; never blocks (a full queue drops and counts).
    pub fn log(&self, t_ns: u64, r: Record) {
        if let Some(tx) = &self.tx {
            match tx.try_send((t_ns, r)) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Drains the queue, writes the summary and closes the file.
    pub fn finish(mut self) -> Result<LogSummary, LogError> {
        self.tx = None;
        let written = match self.thread.take() {
            Some(h) => h.join().map_err(|_| LogError::Thread)??,
            None => 0,
        };
        Ok(LogSummary {
            written,
            dropped: self.dropped(),
        })
    }
}

impl Drop for Log {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.thread.take() {
            let _ = h.join();
        }
    }
}

/// Reads a log (complete or cut short by a crash): the messages per topic, in order, as
/// `(log_time_ns, json)`. Stops quietly at a truncated end.
pub fn read(bytes: &[u8]) -> BTreeMap<String, Vec<(u64, String)>> {
    let mut out: BTreeMap<String, Vec<(u64, String)>> = BTreeMap::new();
    let opts = mcap::read::Options::IgnoreEndMagic.into();
    let Ok(stream) = mcap::MessageStream::new_with_options(bytes, opts) else {
        return out;
    };
    for m in stream {
        let Ok(m) = m else { break };
        out.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, String::from_utf8_lossy(&m.data).into_owned()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("fpr-daemon-log-{}-{name}.mcap", std::process::id()))
    }

    #[test]
    fn records_round_trip_through_the_file() {
        let p = tmp("rt");
        let log = Log::start(&p, 64, 0.05).unwrap();
        for k in 0..20u64 {
            log.log(
                k,
                Record::Imu(
                    ImuSample {
                        timestamp_ns: k,
                        seq: k,
                        gyro_rad_s: [0.5, f64::NAN, 0.0],
                        ..Default::default()
                    },
                    k % 2 == 0,
                ),
            );
            std::thread::sleep(Duration::from_micros(200));
        }
        log.log(
            30,
            Record::Mode(ModeChange {
                time_s: 1.5,
                from: Mode::Armed,
                to: Mode::TakeOff,
                failsafe: 0,
            }),
        );
        log.log(
            31,
            Record::Estimate(Estimate {
                time_s: 1.6,
                n: 2,
                assembly: -1,
                mode_switches: 3,
                ..Default::default()
            }),
        );
        let s = log.finish().unwrap();
        assert_eq!(
            s,
            LogSummary {
                written: 22,
                dropped: 0
            }
        );
        let bytes = std::fs::read(&p).unwrap();
        let _ = std::fs::remove_file(&p);
        let m = read(&bytes);
        assert_eq!(m["/imu"].len(), 20);
        assert!(
            m["/imu"][3].1.contains("\"gyro_rad_s\":[0.5,null,0]"),
            "{}",
            m["/imu"][3].1
        );
        assert!(m["/imu"][3].1.contains("\"accepted\":false"));
        assert_eq!(m["/mode"][0].0, 30);
        assert!(m["/mode"][0].1.contains("\"to\":\"takeoff\""));
        let e = &m["/estimate"][0].1;
        assert!(
            e.contains("\"reference_q_x\":[0,0,0,0],\"assembly\":-1,\"mode_switches\":3}"),
            "{e}"
        );
        assert!(
            mcap::Summary::read(&bytes).unwrap().is_some(),
            "a clean close writes the summary"
        );
    }

    #[test]
    fn a_full_queue_drops_and_counts_without_blocking() {
        let p = tmp("full");
        let log = Log::start(&p, 4, 10.0).unwrap();
        let t = Instant::now();
        for k in 0..100_000u64 {
            log.log(k, Record::Command(MotorCommand::default()));
        }
        assert!(t.elapsed() < Duration::from_secs(5));
        let s = log.finish().unwrap();
        let _ = std::fs::remove_file(&p);
        assert_eq!(s.written + s.dropped, 100_000);
        assert!(s.dropped > 0, "a 4-record queue cannot keep up with a tight loop");
    }

    #[test]
    fn a_log_cut_short_is_readable_up_to_the_last_flush() {
        let p = tmp("cut");
        let log = Log::start(&p, 64, 0.01).unwrap();
        for k in 0..10u64 {
            log.log(
                k,
                Record::Command(MotorCommand {
                    seq: k,
                    ..Default::default()
                }),
            );
        }
        std::thread::sleep(Duration::from_millis(100));
        // Simulated kill: the file as it is now, without the summary.
        let bytes = std::fs::read(&p).unwrap();
        drop(log);
        let _ = std::fs::remove_file(&p);
        let m = read(&bytes);
        assert_eq!(m["/command"].len(), 10);
        assert!(m["/command"][9].1.contains("\"seq\":9"));
    }
}
