//! Raw-byte fuzzing of the daemon's shared-memory inputs (issue 18, "Fuzzing every input",
//! message bytes): the real `fpr-daemon` binary, disarmed, in real time and in lock-step
//! (sensor clock = simulated time, the daemon's own clock unused), receives on every
//! service it subscribes to (`fpr/imu`, `fpr/mocap`, `fpr/mode_request`, `fpr/setpoint`,
//! [`services`]) payloads of random bytes written over the loaned sample's memory and
//! mutations of valid messages (bit flips, stamps far ahead and behind, NaN and
//! infinities, huge values, unknown drone indices, reserved fields), interleaved with a
//! genuine sensor stream of the robot at rest (the simulator's sensor models on the
//! experiment replica's plant, not stepped; stamped with `CLOCK_MONOTONIC` in real time,
//! as a hardware driver does). Deterministic seed, about 8 s per mode.
//!
//! # What it judges
//! * the daemon never panics nor exits (it is alive at the end and exits 0 on SIGTERM);
//! * nothing is lost: the daemon's log (`--log`) holds every sample sent, in the order
//!   sent (one publisher per service, the test's), each marked accepted or not, and
//!   its counters (the last `DaemonStatus`) agree: per service,
//!   `sent = accepted + rejected`;
//! * every injected sample whose fate the message contract decides alone is treated
//!   so: non-finite, out of range, unknown index, stamped far ahead of the daemon's
//!   clock or far behind — rejected, per reason where the reason is certain (the genuine
//!   stream at rest is never non-finite nor out of range, so those two counters equal
//!   the injected ones exactly); requests and setpoints are decided entirely by the
//!   contract (predicted for each one, accepted ones included); the others (timestamps
//!   near the stream's) may go either way and are counted;
//! * no motor command from them: while the fuzz runs, every motor command the daemon
//!   sends (all of them are in the log) is 0 rad/s in mode disarmed. A valid arming
//!   before the fuzz shows that the check sees a non-zero command (idle speed), and one
//!   after it that the daemon still arms on valid input (real time; in lock-step forged
//!   poses the validator cannot refuse without the daemon clock may have dragged an
//!   estimate off, and the refusal is printed, not judged).
//!
//! # Bit patterns
//! Every field of the messages is an integer or a float (`u64`, `u32`, `f64`; the enums
//! travel as `u32` and are read with `from_u32`, which returns `None` for unknown
//! values; no `bool`, no Rust enum, no padding — `fpr_msg::messages`'s layout test):
//! every bit pattern is a valid value of the type, so writing arbitrary bytes over a
//! `MaybeUninit<T>` and then `assume_init` is sound, and so is the daemon's reading
//! them.
//!
//! # Deliberate bugs it catches (each tried on 2026-12-18, then reverted)
//! * IMU finiteness check removed (`validate.rs`, `check_imu`): a NaN sample accepted;
//! * IMU index check removed (`Validator::imu`): the daemon panics (index out of bounds)
//!   and exits 101;
//! * rule 1 off (`ahead = false`): the chain of stamps 1 h ahead confirms a jump, the
//!   genuine stream is locked out;
//! * mocap quaternion-norm check loosened: a zero quaternion accepted;
//! * unknown requests read as `Arm` (`Flight::on_request`): the daemon arms;
//! * the setpoint speed bound removed (`Flight::on_setpoint`): a 4.9 km/s rate accepted.
//!
//! # Headers
//! The services carry no iceoryx2 user header (`()`): the "header" of a message is its
//! leading `timestamp_ns`, `seq`, index and `reserved` fields, fuzzed with the rest. The
//! version lives in the type name (`fpr::ImuSample.v1`): a publisher of another version
//! or layout is refused by iceoryx2 when it opens the service (checked below), so it
//! never reaches the daemon.

// Writing arbitrary bytes over a loaned sample is the point of this test ("Bit patterns").
#![allow(unsafe_code)]

use fpr_daemon::clock::{monotonic_ns, sleep_until};
use fpr_daemon::config::DaemonConfig;
use fpr_daemon::messages::{DaemonStatus, ImuSample, MocapPose, ModeRequest, Request, Setpoint, SetpointKind, reject};
use fpr_daemon::mode::Mode;
use fpr_daemon::services::{self, Pub, Sub, recv, send};
use fpr_daemon::validate::{JUMP_CONFIRMATIONS, Limits};
use fpr_sim::scenario::Scenario;
use fpr_sim::sensors::{SensorParams, Sensors};
use fpr_sim::sim::Simulation;
use fpr_testkit::Rng;
use iceoryx2::prelude::ZeroCopySend;
use std::collections::BTreeMap;
use std::fmt::Debug;
use std::mem::{MaybeUninit, size_of};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

const MS: u64 = 1_000_000;
const S: u64 = 1_000_000_000;
/// Length of the fuzz, ms (one injected sample per service per millisecond).
const FUZZ_MS: u64 = 6_000;
/// Far: no scheduling delay of a test explains a stamp this far from the clock, ns.
const FAR: u64 = 5 * S;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The `fpr-daemon` binary of this profile (built if missing or stale, as sitl.rs does).
fn daemon_exe() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_BIN_EXE_fpr-sitl"))
        .parent()
        .unwrap()
        .to_path_buf();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let release = dir.ends_with("release");
    let st = Command::new(cargo)
        .args([
            "build",
            "-q",
            "-j2",
            "-p",
            "fpr-daemon",
            "--bin",
            "fpr-daemon",
            "--profile",
        ])
        .arg(if release { "release" } else { "test" })
        .current_dir(workspace())
        .status()
        .expect("cargo build fpr-daemon");
    assert!(st.success(), "building fpr-daemon failed");
    dir.join("fpr-daemon")
}

/// The daemon process, killed if the test fails.
struct Daemon(Option<Child>);

impl Daemon {
    /// Panics if the daemon has exited (a panic, an error): it must run through the fuzz.
    fn assert_alive(&mut self, when: &str) {
        if let Some(st) = self.0.as_mut().unwrap().try_wait().unwrap() {
            panic!("fpr-daemon exited {when}: {st}");
        }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The test's iceoryx2 root, removed at the end.
struct Root(String);

impl Drop for Root {
    fn drop(&mut self) {
        services::cleanup(&self.0);
    }
}

/// The bytes of a message (no padding: every byte is a field's).
fn bytes_of<T: Copy>(v: &T) -> Vec<u8> {
    // SAFETY: `T` is one of the `#[repr(C)]` messages, whose bytes are all initialised
    // (integers and floats, no padding).
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }.to_vec()
}

/// Publishes `bytes` as a `T`, written over the loaned sample's uninitialised memory;
/// returns the value sent.
fn send_raw<T: Copy + Debug + ZeroCopySend + 'static>(p: &Pub<T>, bytes: &[u8]) -> T {
    assert_eq!(bytes.len(), size_of::<T>());
    let mut s = p.loan_uninit().expect("loan");
    let m: &mut MaybeUninit<T> = s.payload_mut();
    // SAFETY: `bytes` covers the payload exactly; every bit pattern is a valid `T` (module
    // documentation, "Bit patterns").
    let s = unsafe {
        std::ptr::copy_nonoverlapping(bytes.as_ptr(), m.as_mut_ptr().cast::<u8>(), bytes.len());
        s.assume_init()
    };
    let v = *s.payload();
    s.send().expect("send");
    v
}

/// What the contract says of an injected sample.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// Accepted (requests and setpoints the contract allows now).
    Accept,
    /// Rejected; for the sensors, with this [`reject`] reason when it is certain.
    Reject(Option<usize>),
    /// Either: a stamp near the stream's, whose fate depends on the order and timing of
    /// the genuine samples around it.
    Either,
}

/// One sample sent on a service: the value, what it is (`"genuine"` or the kind of
/// injection), what the contract says.
struct Sent<T> {
    v: T,
    kind: &'static str,
    expect: Expect,
}

/// Per service: everything sent, in order.
struct Book<T>(Vec<Sent<T>>);

impl<T: Copy + Debug + ZeroCopySend + 'static> Book<T> {
    fn genuine(&mut self, p: &Pub<T>, v: T) {
        send(p, v).expect("send");
        self.0.push(Sent {
            v,
            kind: "genuine",
            expect: Expect::Accept,
        });
    }
    fn inject(&mut self, p: &Pub<T>, bytes: &[u8], kind: &'static str, expect: impl FnOnce(&T) -> Expect) {
        let v = send_raw(p, bytes);
        let expect = expect(&v);
        self.0.push(Sent { v, kind, expect });
    }
}

/// A random `u64` (all 64 bits).
fn bits(r: &mut Rng) -> u64 {
    r.next();
    r.0
}

fn pick<T: Copy>(r: &mut Rng, v: &[T]) -> T {
    v[(bits(r) % v.len() as u64) as usize]
}

fn random_bytes(r: &mut Rng, n: usize) -> Vec<u8> {
    (0..n).map(|_| bits(r) as u8).collect()
}

/// Flips `n` random bits of `b`, outside `keep` (byte range).
fn flip(r: &mut Rng, b: &mut [u8], n: u64, keep: std::ops::Range<usize>) {
    let mut k = 0;
    while k < n {
        let bit = (bits(r) % (8 * b.len() as u64)) as usize;
        if !keep.contains(&(bit / 8)) {
            b[bit / 8] ^= 1 << (bit % 8);
            k += 1;
        }
    }
}

/// A value that breaks a limit `max` (or any): huge, just above, the largest float.
fn huge(r: &mut Rng, max: f64) -> f64 {
    let v = pick(r, &[1e300, f64::MAX, max * 1.01 + 1e-9, 1e9, max + 1.0]);
    if bits(r) & 1 == 0 { v } else { -v }
}

fn non_finite(r: &mut Rng) -> f64 {
    pick(r, &[f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN])
}

/// The contract's verdict on an IMU sample sent at `now` (daemon clock; the daemon
/// receives it later), when it decides alone: index, finiteness, range (checked in this
/// order, `fpr_daemon::validate`), a stamp far ahead of the clock (rule 1) — and far
/// behind the stream (out of order; not after a re-attachment, which restarts the
/// stream's clock: counted apart).
fn expect_imu(s: &ImuSample, now: u64, l: &Limits) -> Expect {
    let vals = s.gyro_rad_s.iter().chain(&s.accel_m_s2);
    if s.drone >= 2 {
        Expect::Reject(Some(reject::OUT_OF_RANGE))
    } else if !vals.clone().all(|v| v.is_finite()) {
        Expect::Reject(Some(reject::NON_FINITE))
    } else if s.gyro_rad_s.iter().any(|v| v.abs() > l.gyro_max)
        || s.accel_m_s2.iter().any(|v| v.abs() > l.accel_max)
        || s.reserved != 0
    {
        Expect::Reject(Some(reject::OUT_OF_RANGE))
    } else if s.timestamp_ns > now.saturating_add(FAR) {
        Expect::Reject(Some(reject::STALE))
    } else if s.timestamp_ns.saturating_add(FAR) < now {
        Expect::Reject(None)
    } else {
        Expect::Either
    }
}

/// The contract's verdict on a pose sent at `now`: index, finiteness, range, far ahead of
/// the clock; far behind is stale or out of order (older than `mocap_max_age` against
/// the IMU clock whatever the stream did).
fn expect_mocap(s: &MocapPose, now: u64, l: &Limits) -> Expect {
    let vals = s.position_m.iter().chain(&s.orientation_xyzw);
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if s.body >= 2 {
        Expect::Reject(Some(reject::OUT_OF_RANGE))
    } else if !vals.clone().all(|v| v.is_finite()) {
        Expect::Reject(Some(reject::NON_FINITE))
    } else if norm(&s.position_m) > l.position_max
        || (norm(&s.orientation_xyzw) - 1.0).abs() > l.quaternion_tolerance
        || s.reserved != 0
    {
        Expect::Reject(Some(reject::OUT_OF_RANGE))
    } else if s.timestamp_ns > now.saturating_add(FAR) {
        Expect::Reject(Some(reject::STALE))
    } else if s.timestamp_ns.saturating_add(FAR) < now {
        Expect::Reject(None)
    } else {
        Expect::Either
    }
}

/// The contract's verdict on a request to a disarmed daemon (`fpr_msg::messages::Request`,
/// the mode machine of the README): a disarm is accepted (nothing to do), the rest refused.
fn expect_request(r: &ModeRequest) -> Expect {
    match Request::from_u32(r.request) {
        Some(Request::Disarm) if r.reserved == 0 => Expect::Accept,
        _ => Expect::Reject(None),
    }
}

/// The contract's verdict on a setpoint to a disarmed daemon with a trajectory
/// (`fpr_msg::messages::Setpoint`): `seq` must increase over the last accepted one; a
/// stream must be finite, positions within `failsafe.max_distance`, rates within
/// `failsafe.max_speed`, accelerations within `limits.accel_max`; selecting the
/// trajectory is allowed before tracking. Updates `last_seq` when accepted.
fn expect_setpoint(s: &Setpoint, last_seq: &mut Option<u64>, cfg: &DaemonConfig) -> Expect {
    let fresh = last_seq.is_none_or(|q| s.seq > q);
    let ok = fresh
        && s.reserved == 0
        && match SetpointKind::from_u32(s.kind) {
            Some(SetpointKind::Stream) => {
                s.q_x_m
                    .iter()
                    .chain(&s.qd_x_m_s)
                    .chain(&s.qdd_x_m_s2)
                    .all(|v| v.is_finite())
                    && s.q_x_m.iter().all(|v| v.abs() < cfg.failsafe.max_distance)
                    && s.qd_x_m_s.iter().all(|v| v.abs() <= cfg.failsafe.max_speed)
                    && s.qdd_x_m_s2.iter().all(|v| v.abs() <= cfg.limits.accel_max)
            }
            Some(SetpointKind::Trajectory) => true,
            None => false,
        };
    if ok {
        *last_seq = Some(s.seq);
        Expect::Accept
    } else {
        Expect::Reject(None)
    }
}

/// The test's ports: the driver (genuine sensor stream) and the injector share the
/// publishers, so that the daemon receives the samples in the order sent.
struct Ports {
    _node: services::IpcNode,
    status: Sub<DaemonStatus>,
    imu: Pub<ImuSample>,
    mocap: Pub<MocapPose>,
    request: Pub<ModeRequest>,
    setpoint: Pub<Setpoint>,
    command: Sub<fpr_daemon::messages::MotorCommand>,
}

/// An `fpr::ImuSample` of another version, same layout.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("fpr::ImuSample.v2")]
struct ImuSampleV2 {
    timestamp_ns: u64,
    seq: u64,
    drone: u32,
    reserved: u32,
    gyro_rad_s: [f64; 3],
    accel_m_s2: [f64; 3],
}

/// The v1 name with another layout (a field added without bumping the version).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("fpr::ImuSample.v1")]
struct ImuSampleGrown {
    timestamp_ns: u64,
    seq: u64,
    drone: u32,
    reserved: u32,
    gyro_rad_s: [f64; 3],
    accel_m_s2: [f64; 3],
    temperature: f64,
}

/// Outcomes read back from the daemon's log, per topic: `(key, accepted, log time)`.
type Outcomes = Vec<((u64, u64, u64), bool, u64)>;

fn outcomes(log: &BTreeMap<String, Vec<(u64, String)>>, topic: &str, index: &str) -> Outcomes {
    log.get(topic)
        .map(|v| {
            // In the order received: the log time of a sample is its reception instant, and
            // the daemon writes each topic in that order (also on a late tick, when more
            // IMU samples arrive than it buffers).
            assert!(
                v.windows(2).all(|w| w[0].0 <= w[1].0),
                "{topic}: the daemon's log is not in the order of reception"
            );
            v.iter()
                .map(|(t, j)| {
                    let j: serde_json::Value = serde_json::from_str(j).expect("log JSON");
                    let u = |k: &str| j[k].as_u64().unwrap_or_else(|| panic!("{topic}: {k} in {j}"));
                    (
                        (u("timestamp_ns"), u("seq"), u(index)),
                        j["accepted"].as_bool().expect("accepted"),
                        *t,
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Per kind of sample: (sent, accepted, rejected).
type Tally = BTreeMap<&'static str, (u64, u64, u64)>;

/// Checks one service: the log holds what was sent, in order — every sample up to
/// `mark`, then some of the genuine samples sent after it (while the daemon exits:
/// unread, or lost to its queue once it stops reading); every verdict the contract decides is the daemon's, and so is every
/// rejection `late(sample, log time)` claims (the log time of an IMU sample is just
/// after its reception). Returns the tally per kind, the rejections per certain reason
/// of the injected samples, the number accepted and the number read.
fn judge<T: Debug>(
    service: &str,
    book: &Book<T>,
    mark: usize,
    got: &Outcomes,
    key: impl Fn(&T) -> (u64, u64, u64),
    late: impl Fn(&T, u64) -> bool,
    reattached: bool,
) -> (Tally, [u64; reject::COUNT], u64, u64) {
    assert!(
        got.len() >= mark && got.len() <= book.0.len(),
        "{service}: the daemon logged {} samples, {} were sent ({mark} before its last ticks): lost or duplicated",
        got.len(),
        book.0.len()
    );
    let mut tally = Tally::new();
    let mut reasons = [0; reject::COUNT];
    let mut accepted = 0;
    let mut late_n = 0;
    // The book's index of each logged sample: one to one up to `mark`, then the next
    // genuine sample of the same key.
    let mut next = 0;
    for (i, (kg, ok, t_log)) in got.iter().enumerate() {
        if i >= mark {
            while next < book.0.len() && key(&book.0[next].v) != *kg {
                assert_eq!(
                    book.0[next].kind, "genuine",
                    "{service}: an injected sample after the mark"
                );
                next += 1;
            }
        }
        let k = next.min(book.0.len() - 1);
        next += 1;
        let s = &book.0[k];
        if late(&s.v, *t_log) {
            late_n += 1;
            assert!(
                !ok,
                "{service}: sample {k} ({}) stamped after its reception: {:?}",
                s.kind, s.v
            );
        }
        assert_eq!(key(&s.v), *kg, "{service}: sample {k} ({}) logged out of order", s.kind);
        let t = tally.entry(s.kind).or_default();
        t.0 += 1;
        if *ok {
            t.1 += 1;
            accepted += 1;
        } else {
            t.2 += 1;
        }
        let certain = !(reattached && s.expect == Expect::Reject(None));
        match s.expect {
            Expect::Accept if s.kind != "genuine" => {
                assert!(ok, "{service}: sample {k} ({}) must be accepted: {:?}", s.kind, s.v);
            }
            Expect::Reject(r) if certain => {
                assert!(!ok, "{service}: sample {k} ({}) must be rejected: {:?}", s.kind, s.v);
                if let Some(r) = r {
                    reasons[r] += 1;
                }
            }
            _ => {}
        }
    }
    if late_n > 0 {
        eprintln!(
            "{service}: {late_n} samples stamped ahead of their reception by more than the tolerance, all rejected"
        );
    }
    (tally, reasons, accepted, got.len() as u64)
}

fn print_tally(service: &str, t: &Tally) {
    eprintln!("{service}: kind — sent / accepted / rejected");
    for (k, (n, a, r)) in t {
        eprintln!("  {k:<24} {n:>6} {a:>6} {r:>6}");
    }
}

/// One test at a time (each runs a daemon and a 1 kHz stream on the 2-core machine).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn real_time_fuzzed_message_bytes_are_counted_and_never_command_the_motors() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    fuzz(false);
}

/// Lock-step (SITL): no daemon clock, so rule 1 of `fpr_daemon::validate` is off; the
/// chain of stamps ahead is not sent (without the daemon clock a forger publishing ahead
/// of the stream cannot be told from it — the documented limit of lock-step).
#[test]
fn lockstep_fuzzed_message_bytes_are_counted_and_never_command_the_motors() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    fuzz(true);
}

fn fuzz(lockstep: bool) {
    let tag = if lockstep { "ls" } else { "rt" };
    let root = Root(format!("t{}_fuzz{tag}", std::process::id()));
    services::cleanup(&root.0);
    let dir = std::env::temp_dir().join(format!("fpr-fuzz-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log_path = dir.join("daemon.mcap");
    let cfg = DaemonConfig::default();
    let limits = cfg.limits.limits();

    // The test's node first, its services open (the daemon opens the same).
    let ipc = services::config(Some(&root.0)).unwrap();
    let node = services::node(&ipc, &format!("{}-fuzz", services::DRIVER_NODE_PREFIX)).unwrap();
    let p = Ports {
        status: services::subscriber(&node, services::STATUS).unwrap(),
        imu: services::publisher(&node, services::IMU).unwrap(),
        mocap: services::publisher(&node, services::MOCAP).unwrap(),
        request: services::publisher(&node, services::MODE_REQUEST).unwrap(),
        setpoint: services::publisher(&node, services::SETPOINT).unwrap(),
        command: services::subscriber(&node, services::MOTOR_COMMAND).unwrap(),
        _node: node,
    };
    // Another version, or another layout under the same name, on the open service:
    // refused by iceoryx2.
    assert!(
        services::publisher::<ImuSampleV2>(&p._node, services::IMU).is_err(),
        "a v2 publisher opened the v1 service"
    );
    assert!(
        services::publisher::<ImuSampleGrown>(&p._node, services::IMU).is_err(),
        "a publisher of another layout opened the service"
    );

    // The default configuration with a log queue deep enough that no record is dropped
    // on a loaded machine (the test reads every sample back from the log).
    let config = dir.join("daemon.toml");
    std::fs::write(&config, "[log]\nqueue = 65536\n").unwrap();
    let mut daemon = Daemon(Some(
        Command::new(daemon_exe())
            .arg("--config")
            .arg(&config)
            .arg("--robot")
            .arg(workspace().join("robots/two_drones_prototype.toml"))
            .arg("--trajectory")
            .arg(workspace().join("trajectories/experiment_54s.toml"))
            .args(lockstep.then_some("--lockstep"))
            .args(["--root", &root.0, "--quiet", "--log"])
            .arg(&log_path)
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn fpr-daemon"),
    ));

    // The genuine sensor stream: the experiment replica at rest (plant not stepped).
    let sim = Simulation::new(Scenario::load("experiment_54s_low").unwrap()).unwrap();
    let mut sensors = Sensors::new(
        2,
        SensorParams {
            seed: 11,
            ..Default::default()
        },
        0.0,
    )
    .unwrap();

    let mut imu = Book::<ImuSample>(Vec::new());
    let mut mocap = Book::<MocapPose>(Vec::new());
    let mut requests = Book::<ModeRequest>(Vec::new());
    let mut setpoints = Book::<Setpoint>(Vec::new());
    let mut last_status = DaemonStatus::default();
    let mut last_advance = monotonic_ns();
    let mut last_imu = [None::<ImuSample>; 2];
    let mut last_pose = [None::<MocapPose>; 2];
    let mut sp_seq: Option<u64> = None;
    let mut rng = Rng(0x5eed_f022_2026_0018);
    let mut skipped_arms = 0u64;
    let mut paused = 0u64;

    // Phases, in ms from the start of the stream.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Phase {
        WarmUp,
        Armed,
        Disarming,
        Fuzz,
        After,
        Drain,
        Exit,
    }
    let mut phase = Phase::WarmUp;
    let mut phase_at = 0u64;
    let mut fuzz_ticks = (0u64, 0u64);
    let mut seen_nonzero_armed = false;
    // Book lengths once every injected sample is in: everything up to them is judged (the
    // genuine samples sent after may or may not be read before the daemon exits).
    let mut mark = [0usize; 4];
    let mut mark_seq = 0;
    let exit;
    // The daemon's ports are open once it publishes a status (its subscribers first): a
    // sample sent before would never reach it.
    let wait = monotonic_ns();
    while last_status.seq == 0 {
        assert!(monotonic_ns() - wait < 30 * S, "no status from fpr-daemon");
        daemon.assert_alive("at start");
        std::thread::sleep(std::time::Duration::from_millis(1));
        while let Some(s) = recv(&p.status) {
            last_status = s;
        }
    }
    let t0 = monotonic_ns();
    let mut k = 0u64;
    loop {
        let stamp = t0 + k * MS;
        sleep_until(stamp);
        let now = monotonic_ns();
        // The daemon's status: mode, counters, progress (it drains every queue each tick).
        while let Some(s) = recv(&p.status) {
            if s.seq != last_status.seq {
                last_advance = now;
            }
            last_status = s;
        }
        while let Some(c) = recv(&p.command) {
            if c.mode == Mode::Armed as u32 && c.rotor_rad_s.iter().all(|&w| w > 0.0) {
                seen_nonzero_armed = true;
            }
        }
        let mode = Mode::from_u32(last_status.mode);
        // Flow control: at most 96 IMU samples or poses not yet read by the daemon (its
        // queues hold 256; a sample lost to an overflow would fail the test), whether the
        // daemon stalls or this loop catches up after a stall of its own. Read: counted
        // in the last status (poses a tick later: conservative).
        let read_imu = last_status.accepted_imu + last_status.rejected_imu.iter().sum::<u64>();
        let read_mocap = last_status.accepted_mocap + last_status.rejected_mocap.iter().sum::<u64>();
        let go =
            (imu.0.len() as u64) < read_imu + 96 && (mocap.0.len() as u64) < read_mocap + 96 || phase == Phase::Exit;
        if !go {
            paused += 1;
        }
        // Genuine samples of this millisecond.
        sensors.sample_at(&sim.plant, if k == 0 { 0.0 } else { 0.001 }, k as f64 * 0.001);
        let m = fpr_sim::rig::messages(&sensors, k);
        // Real time: `CLOCK_MONOTONIC`, as a hardware driver stamps; lock-step: the
        // simulated time (1 s + k ms).
        let restamp = |ts: u64| if lockstep { ts } else { ts - S + t0 };
        // The sensor clock now.
        let clock = if lockstep { S + k * MS } else { now };
        if go {
            for mut s in m.imu {
                s.timestamp_ns = restamp(s.timestamp_ns);
                imu.genuine(&p.imu, s);
                last_imu[s.drone as usize] = Some(s);
            }
            // Motion capture stops once every injected sample is in, so that the last
            // status read here is sure to follow every pose's reception (the daemon counts
            // a pose in the status it publishes after reading it, `Flight::sync_counters`;
            // the stream's last poses may still be in flight when this loop stops).
            for mut s in m
                .mocap
                .into_iter()
                .filter(|_| !matches!(phase, Phase::Drain | Phase::Exit))
            {
                s.timestamp_ns = restamp(s.timestamp_ns);
                mocap.genuine(&p.mocap, s);
                last_pose[s.body as usize] = Some(s);
            }
        }
        let ms = k - phase_at;
        match phase {
            Phase::WarmUp => {
                if last_status.estimator & 0b1111 == 0b1111 && ms > 1000 {
                    // A valid arming: the commands become idle speed (the check below can see a command).
                    let r = ModeRequest {
                        timestamp_ns: now,
                        seq: 1,
                        request: Request::Arm as u32,
                        reserved: 0,
                    };
                    requests.genuine(&p.request, r);
                    (phase, phase_at) = (Phase::Armed, k);
                }
                assert!(ms < 10_000, "the estimator was not ready within 10 s: {last_status:?}");
            }
            Phase::Armed => {
                if mode == Some(Mode::Armed) && seen_nonzero_armed {
                    let r = ModeRequest {
                        timestamp_ns: now,
                        seq: 2,
                        request: Request::Disarm as u32,
                        reserved: 0,
                    };
                    requests.genuine(&p.request, r);
                    (phase, phase_at) = (Phase::Disarming, k);
                }
                assert!(ms < 2_000, "no idle command after a valid arming: {last_status:?}");
            }
            Phase::Disarming => {
                if mode == Some(Mode::Disarmed) {
                    fuzz_ticks.0 = last_status.seq;
                    (phase, phase_at) = (Phase::Fuzz, k);
                }
                assert!(ms < 2_000, "not disarmed: {last_status:?}");
            }
            Phase::Fuzz if ms >= FUZZ_MS => {
                // Every injected sample is in (the daemon drained its queues since).
                if now - last_advance < 5 * MS && ms >= FUZZ_MS + 50 {
                    fuzz_ticks.1 = last_status.seq;
                    let r = ModeRequest {
                        timestamp_ns: now,
                        seq: 3,
                        request: Request::Arm as u32,
                        reserved: 0,
                    };
                    requests.genuine(&p.request, r);
                    (phase, phase_at) = (Phase::After, k);
                }
            }
            Phase::Fuzz => {
                assert_eq!(mode, Some(Mode::Disarmed), "the fuzz moved the daemon: {last_status:?}");
                if go {
                    inject_imu(&mut rng, &p, &mut imu, &last_imu, clock, &limits, lockstep);
                    inject_mocap(&mut rng, &p, &mut mocap, &last_pose, clock, &limits);
                    skipped_arms += inject_request(&mut rng, &p, &mut requests);
                    inject_setpoint(&mut rng, &p, &mut setpoints, &mut sp_seq, &cfg, now);
                }
                if ms.is_multiple_of(500) {
                    daemon.assert_alive("during the fuzz");
                }
            }
            Phase::After => {
                // Lock-step: forged poses stamped a little ahead pass the validator (no
                // daemon clock) and can drag a drone's estimate off the genuine poses,
                // which its gate then refuses (motion capture stale): arming is refused
                // (safe), said loudly, not judged.
                let refused = ms >= 2_000;
                if refused {
                    assert!(lockstep, "a valid arming after the fuzz was refused: {last_status:?}");
                    eprintln!(
                        "NOTE: lock-step: a valid arming after the fuzz was refused (estimator bits {:#b}, {} poses refused by the estimator's gate): not judged",
                        last_status.estimator, last_status.estimator_rejections
                    );
                }
                if mode == Some(Mode::Armed) || refused {
                    daemon.assert_alive("after the fuzz");
                    mark = [imu.0.len(), mocap.0.len(), requests.0.len(), setpoints.0.len()];
                    mark_seq = last_status.seq;
                    (phase, phase_at) = (Phase::Drain, k);
                }
            }
            Phase::Drain => {
                // Once the daemon has ticked on (its queues drained), SIGTERM: it
                // disarms, closes the log and exits; the stream goes on meanwhile.
                if last_status.seq >= mark_seq + 5 {
                    let pid = daemon.0.as_ref().unwrap().id().to_string();
                    let _ = Command::new("kill").args(["-TERM", &pid]).status();
                    (phase, phase_at) = (Phase::Exit, k);
                }
                assert!(ms < 2_000, "the daemon stopped ticking: {last_status:?}");
            }
            Phase::Exit => {
                if let Some(st) = daemon.0.as_mut().unwrap().try_wait().unwrap() {
                    daemon.0 = None;
                    exit = st;
                    break;
                }
                assert!(ms < 10_000, "fpr-daemon did not exit on SIGTERM");
            }
        }
        k += 1;
    }
    assert!(exit.success(), "fpr-daemon exit status after SIGTERM: {exit}");
    eprintln!(
        "stream: {:.1} s, fuzz over daemon ticks {}..{}, {paused} ms paused (flow control), {skipped_arms} generated arm requests not sent",
        k as f64 * 1e-3,
        fuzz_ticks.0,
        fuzz_ticks.1
    );

    // The log: every sample received, in order, with its fate; the last status.
    let t_read = std::time::Instant::now();
    let bytes = std::fs::read(&log_path).expect("daemon log");
    let log = fpr_daemon::log::read(&bytes);
    let status: serde_json::Value = serde_json::from_str(&log["/status"].last().expect("a status").1).unwrap();
    let su = |k: &str| status[k].as_u64().unwrap();
    let sa = |k: &str| -> Vec<u64> {
        status[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect()
    };
    assert_eq!(su("log_dropped"), 0, "the log dropped records: the test cannot judge");
    let reattached = su("driver_reattached") > 0;
    if reattached {
        eprintln!(
            "NOTE: the daemon lost and re-attached the driver {} times (machine stall): stamps far behind are not judged",
            su("driver_reattached")
        );
    }

    let (ti, ri, ai, ni) = judge(
        "imu",
        &imu,
        mark[0],
        &outcomes(&log, "/imu", "drone"),
        |s| (s.timestamp_ns, s.seq, s.drone as u64),
        // Real time, rule 1: stamped more than `imu_max_ahead` after the daemon's clock at
        // reception (before the log time).
        |s, t| !lockstep && s.timestamp_ns > t + (limits.imu_max_ahead * 1e9) as u64,
        reattached,
    );
    let (tm, rm, am, nm) = judge(
        "mocap",
        &mocap,
        mark[1],
        &outcomes(&log, "/mocap", "body"),
        |s| (s.timestamp_ns, s.seq, s.body as u64),
        |_, _| false,
        reattached,
    );
    let (tr, _, ar, nr) = judge(
        "mode_request",
        &requests,
        mark[2],
        &outcomes(&log, "/request", "request"),
        |s| (s.timestamp_ns, s.seq, s.request as u64),
        |_, _| false,
        reattached,
    );
    let (ts, _, as_, ns) = judge(
        "setpoint",
        &setpoints,
        mark[3],
        &outcomes(&log, "/setpoint", "kind"),
        |s| (s.timestamp_ns, s.seq, s.kind as u64),
        |_, _| false,
        reattached,
    );
    eprintln!("log read and judged in {:?}", t_read.elapsed());
    print_tally("fpr/imu", &ti);
    print_tally("fpr/mocap", &tm);
    print_tally("fpr/mode_request", &tr);
    print_tally("fpr/setpoint", &ts);
    let (rej_imu, rej_mocap) = (sa("rejected_imu"), sa("rejected_mocap"));
    eprintln!(
        "daemon counters: IMU accepted {} rejected {rej_imu:?}; mocap accepted {} rejected {rej_mocap:?}; requests+setpoints rejected {}; estimator gate rejections {}",
        su("accepted_imu"),
        su("accepted_mocap"),
        su("rejected_requests"),
        su("estimator_rejections")
    );

    // The counters close the arithmetic: read = accepted + rejected, per service.
    assert_eq!(su("accepted_imu"), ai);
    assert_eq!(su("accepted_imu") + rej_imu.iter().sum::<u64>(), ni);
    assert_eq!(su("accepted_mocap"), am);
    assert_eq!(su("accepted_mocap") + rej_mocap.iter().sum::<u64>(), nm);
    assert_eq!(
        su("rejected_requests"),
        nr - ar + ns - as_,
        "requests and setpoints rejected"
    );
    // Reasons: the genuine stream at rest is never non-finite nor out of range.
    for r in [reject::NON_FINITE, reject::OUT_OF_RANGE] {
        assert_eq!(rej_imu[r], ri[r], "IMU rejections of reason {r}");
        assert_eq!(rej_mocap[r], rm[r], "mocap rejections of reason {r}");
    }
    assert!(rej_imu[reject::STALE] >= ri[reject::STALE], "IMU stamps far ahead");
    assert!(rej_mocap[reject::STALE] >= rm[reject::STALE], "poses far ahead");
    let injected = |t: &Tally| {
        t.iter()
            .filter(|(k, _)| **k != "genuine")
            .map(|(_, v)| v.0)
            .sum::<u64>()
    };
    for (name, t) in [("imu", &ti), ("mocap", &tm), ("mode_request", &tr), ("setpoint", &ts)] {
        assert!(injected(t) >= FUZZ_MS / 2, "{name}: only {} injected", injected(t));
    }

    // No motor command from the fuzz: every command of its ticks is 0 rad/s, disarmed.
    let mut fuzz_commands = 0;
    let mut armed_idle = 0;
    for (_, j) in &log["/command"] {
        let c: serde_json::Value = serde_json::from_str(j).unwrap();
        let seq = c["seq"].as_u64().unwrap();
        let w: Vec<f64> = c["rotor_rad_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        if seq > fuzz_ticks.0 && seq <= fuzz_ticks.1 {
            fuzz_commands += 1;
            assert!(
                c["mode"].as_u64() == Some(Mode::Disarmed as u64) && w.iter().all(|&w| w == 0.0),
                "a motor command during the fuzz: {c}"
            );
        } else if c["mode"].as_u64() == Some(Mode::Armed as u64) && w.iter().all(|&w| w > 0.0) {
            armed_idle += 1;
        }
    }
    eprintln!(
        "{fuzz_commands} motor commands during the fuzz, all 0 rad/s; {armed_idle} idle commands when validly armed"
    );
    assert!(
        fuzz_commands as u64 >= 2 * (fuzz_ticks.1 - fuzz_ticks.0),
        "commands missing from the log"
    );
    assert!(armed_idle > 0, "the valid arming left no idle command in the log");
    let _ = std::fs::remove_dir_all(dir);
}

fn inject_imu(
    r: &mut Rng,
    p: &Ports,
    book: &mut Book<ImuSample>,
    last: &[Option<ImuSample>; 2],
    now: u64,
    l: &Limits,
    lockstep: bool,
) {
    let Some(g) = last[(bits(r) % 2) as usize] else { return };
    let e = |s: &ImuSample| expect_imu(s, now, l);
    let n = size_of::<ImuSample>();
    let float = |r: &mut Rng, s: &mut ImuSample, v: f64| {
        let i = (bits(r) % 6) as usize;
        if i < 3 {
            s.gyro_rad_s[i] = v
        } else {
            s.accel_m_s2[i - 3] = v
        }
    };
    let mut s = g;
    s.timestamp_ns += 1;
    let mut c = bits(r) % 13;
    if lockstep && c == 11 {
        c = 12;
    }
    match c {
        0 => book.inject(&p.imu, &random_bytes(r, n), "random bytes", e),
        1 => {
            let mut b = random_bytes(r, n);
            b[16..24].copy_from_slice(&bytes_of(&g)[16..24]);
            book.inject(&p.imu, &b, "random bytes, index kept", e)
        }
        2 | 3 => {
            let mut b = bytes_of(&g);
            let k = 1 + bits(r) % 8;
            flip(r, &mut b, k, 0..0);
            book.inject(&p.imu, &b, "bit flips", e)
        }
        4 => {
            let v = non_finite(r);
            float(r, &mut s, v);
            book.inject(&p.imu, &bytes_of(&s), "NaN / inf", e)
        }
        5 => {
            let i = (bits(r) % 6) as usize;
            if i < 3 {
                s.gyro_rad_s[i] = huge(r, l.gyro_max)
            } else {
                s.accel_m_s2[i - 3] = huge(r, l.accel_max)
            }
            book.inject(&p.imu, &bytes_of(&s), "huge value", e)
        }
        6 => {
            s.drone = pick(r, &[2, 3, 4, 1 << 31, u32::MAX]);
            book.inject(&p.imu, &bytes_of(&s), "unknown drone", e)
        }
        7 => {
            s.timestamp_ns = pick(
                r,
                &[g.timestamp_ns + 10 * S, g.timestamp_ns + 3600 * S, 1 << 62, u64::MAX],
            );
            book.inject(&p.imu, &bytes_of(&s), "stamp far ahead", e)
        }
        8 => {
            s.timestamp_ns = pick(r, &[g.timestamp_ns.saturating_sub(10 * S), 0, 1, g.timestamp_ns / 2]);
            book.inject(&p.imu, &bytes_of(&s), "stamp far behind", e)
        }
        9 => book.inject(&p.imu, &bytes_of(&g), "replay", e),
        10 => {
            s.reserved = 1 + (bits(r) as u32 >> 1);
            book.inject(&p.imu, &bytes_of(&s), "reserved not 0", e)
        }
        11 => {
            // A chain that would confirm a time jump (rule 2 of `fpr_daemon::validate`)
            // but for the daemon clock (rule 1).
            for i in 0..=JUMP_CONFIRMATIONS as u64 {
                s.timestamp_ns = g.timestamp_ns + 3600 * S + i * MS;
                book.inject(&p.imu, &bytes_of(&s), "chain of stamps 1 h ahead", e)
            }
        }
        _ => {
            s.timestamp_ns = g.timestamp_ns + bits(r) % (2 * MS);
            book.inject(&p.imu, &bytes_of(&s), "stamp 0-2 ms ahead", e)
        }
    }
}

fn inject_mocap(
    r: &mut Rng,
    p: &Ports,
    book: &mut Book<MocapPose>,
    last: &[Option<MocapPose>; 2],
    now: u64,
    l: &Limits,
) {
    let Some(g) = last[(bits(r) % 2) as usize] else { return };
    let e = |s: &MocapPose| expect_mocap(s, now, l);
    let n = size_of::<MocapPose>();
    let mut s = g;
    s.timestamp_ns += 1;
    match bits(r) % 12 {
        0 => book.inject(&p.mocap, &random_bytes(r, n), "random bytes", e),
        1 => {
            let mut b = random_bytes(r, n);
            b[16..24].copy_from_slice(&bytes_of(&g)[16..24]);
            book.inject(&p.mocap, &b, "random bytes, index kept", e)
        }
        2 | 3 => {
            let mut b = bytes_of(&g);
            let k = 1 + bits(r) % 8;
            flip(r, &mut b, k, 0..0);
            book.inject(&p.mocap, &b, "bit flips", e)
        }
        4 => {
            let i = (bits(r) % 7) as usize;
            let v = non_finite(r);
            if i < 3 {
                s.position_m[i] = v
            } else {
                s.orientation_xyzw[i - 3] = v
            }
            book.inject(&p.mocap, &bytes_of(&s), "NaN / inf", e)
        }
        5 => {
            let i = (bits(r) % 3) as usize;
            s.position_m[i] = huge(r, l.position_max);
            book.inject(&p.mocap, &bytes_of(&s), "huge value", e)
        }
        6 => {
            let f = pick(r, &[0.0, 0.9, 1.1, 1e10, -1.2]);
            s.orientation_xyzw = s.orientation_xyzw.map(|q| q * f);
            book.inject(&p.mocap, &bytes_of(&s), "quaternion not unit", e)
        }
        7 => {
            s.body = pick(r, &[2, 3, 4, 1 << 31, u32::MAX]);
            book.inject(&p.mocap, &bytes_of(&s), "unknown body", e)
        }
        8 => {
            s.timestamp_ns = pick(
                r,
                &[g.timestamp_ns + 10 * S, g.timestamp_ns + 3600 * S, 1 << 62, u64::MAX],
            );
            book.inject(&p.mocap, &bytes_of(&s), "stamp far ahead", e)
        }
        9 => {
            s.timestamp_ns = pick(r, &[g.timestamp_ns.saturating_sub(10 * S), 0, 1, g.timestamp_ns / 2]);
            book.inject(&p.mocap, &bytes_of(&s), "stamp far behind", e)
        }
        10 => book.inject(&p.mocap, &bytes_of(&g), "replay", e),
        _ => {
            s.timestamp_ns = g.timestamp_ns + bits(r) % (12 * MS);
            book.inject(&p.mocap, &bytes_of(&s), "stamp 0-12 ms ahead", e)
        }
    }
}

/// Injects one mode request; a valid arming (the only request that would move a
/// disarmed daemon, and a pilot's valid input) is not sent: returns 1 then.
fn inject_request(r: &mut Rng, p: &Ports, book: &mut Book<ModeRequest>) -> u64 {
    let n = size_of::<ModeRequest>();
    let valid = ModeRequest {
        timestamp_ns: monotonic_ns(),
        seq: bits(r) % 1000,
        request: pick(r, &[Request::Disarm, Request::TakeOff, Request::Land]) as u32,
        reserved: 0,
    };
    let (b, kind) = match bits(r) % 4 {
        0 => (random_bytes(r, n), "random bytes"),
        1 => {
            let mut b = bytes_of(&valid);
            let k = 1 + bits(r) % 4;
            flip(r, &mut b, k, 0..0);
            (b, "bit flips")
        }
        2 => {
            let mut s = valid;
            let any = bits(r) as u32;
            s.request = pick(r, &[0, 5, 6, 1 << 31, u32::MAX, any]);
            (bytes_of(&s), "unknown request")
        }
        _ => {
            let mut s = valid;
            s.timestamp_ns = bits(r);
            s.seq = bits(r);
            s.reserved = bits(r) as u32;
            (bytes_of(&s), "valid, other fields random")
        }
    };
    let would_be = u32::from_ne_bytes(b[16..20].try_into().unwrap());
    if Request::from_u32(would_be) == Some(Request::Arm) {
        return 1;
    }
    book.inject(&p.request, &b, kind, expect_request);
    0
}

fn inject_setpoint(
    r: &mut Rng,
    p: &Ports,
    book: &mut Book<Setpoint>,
    seq: &mut Option<u64>,
    cfg: &DaemonConfig,
    now: u64,
) {
    let n = size_of::<Setpoint>();
    let (dmax, vmax, amax) = (cfg.failsafe.max_distance, cfg.failsafe.max_speed, cfg.limits.accel_max);
    let u = |r: &mut Rng, m: f64| r.next() * m;
    let mut valid = Setpoint {
        timestamp_ns: now,
        seq: seq.map_or(1, |q| q.saturating_add(1)),
        kind: SetpointKind::Stream as u32,
        reserved: 0,
        q_x_m: [0.0; 4],
        qd_x_m_s: [0.0; 4],
        qdd_x_m_s2: [0.0; 4],
    };
    for i in 0..4 {
        valid.q_x_m[i] = u(r, 0.99 * dmax);
        valid.qd_x_m_s[i] = u(r, vmax);
        valid.qdd_x_m_s2[i] = u(r, amax);
    }
    let mut s = valid;
    // The sequence number is fuzzed apart (last kind): one accepted forged `seq` far
    // ahead refuses every later setpoint, and the value checks would go untested.
    let (b, kind) = match bits(r) % 9 {
        0 => (random_bytes(r, n), "random bytes"),
        1 => (bytes_of(&valid), "valid stream"),
        2 | 3 => {
            let mut b = bytes_of(&valid);
            let k = 1 + bits(r) % 4;
            flip(r, &mut b, k, 8..16);
            (b, "bit flips (seq kept)")
        }
        4 => {
            let i = (bits(r) % 12) as usize;
            let v = non_finite(r);
            [&mut s.q_x_m, &mut s.qd_x_m_s, &mut s.qdd_x_m_s2][i / 4][i % 4] = v;
            (bytes_of(&s), "NaN / inf")
        }
        5 => {
            let i = (bits(r) % 12) as usize;
            let m = [dmax, vmax, amax][i / 4];
            [&mut s.q_x_m, &mut s.qd_x_m_s, &mut s.qdd_x_m_s2][i / 4][i % 4] = huge(r, m);
            (bytes_of(&s), "huge value")
        }
        6 => {
            let any = bits(r) as u32;
            s.kind = pick(r, &[0, 1, 3, 1 << 31, u32::MAX, any]);
            (bytes_of(&s), "kind other than stream")
        }
        7 => {
            s.seq = seq.map_or(0, |q| q - bits(r) % q.saturating_add(1));
            (bytes_of(&s), "seq not increasing")
        }
        _ => {
            s.reserved = 1 + (bits(r) as u32 >> 1);
            (bytes_of(&s), "reserved not 0")
        }
    };
    book.inject(&p.setpoint, &b, kind, |s| expect_setpoint(s, seq, cfg));
}
