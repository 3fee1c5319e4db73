//! The daemon process: the iceoryx2 I/O loop around [`Flight`] (the `fpr-daemon`
//! binary calls [`run`]).
//!
//! Each tick: sleep until shortly before the nominal instant ([`Schedule`]), poll the
//! IMU service until every drone's sample is in (or the deadline passes), then the
//! *critical path*: [`Flight::tick`] on the fresh samples (the filters have predicted in
//! [`Flight::on_imu`]) and the motor commands published — nothing else stands between
//! a sample and its command. Then the deferred work, which acts on the next tick:
//! motion capture (the delayed-measurement corrections of the EKFs, the most expensive
//! part of the estimator; poses are 8 ms old on arrival, so one more millisecond changes
//! nothing but the latency of every command), requests, setpoints, the status, and every
//! record handed to the log thread. The control thread can run with `SCHED_FIFO`,
//! pinned to a CPU and with locked memory ([`realtime`]; the log and monitor threads,
//! spawned before, keep normal priority). A monitor thread lists the
//! iceoryx2 nodes every 100 ms: a dead driver node is a lost driver (and its stale
//! resources are removed). SIGINT/SIGTERM: the flight lands, disarms, the log is
//! flushed and closed, exit status 0.

use crate::clock::{monotonic_ns, sleep_until};
use crate::config::DaemonConfig;
use crate::flight::{Flight, FlightError, N};
use crate::log::{Estimate, Log, ModeChange, Record};
use crate::messages::ImuSample;
use crate::messages::{MotorCommand, Request};
use crate::mode::Mode;
use crate::realtime::{self, RealtimeOptions};
use crate::schedule::{Schedule, Trigger};
use crate::services::{self, DaemonPorts, recv, send};
use fpr_core::parse;
use iceoryx2_bb_posix::signal::SignalHandler;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// Command-line options of the daemon (`fpr-daemon --help`).
#[derive(Debug, Clone, Default, PartialEq, clap::Parser)]
#[command(
    name = "fpr-daemon",
    version,
    about = "The 1 kHz flight process of a two-drone flying parallel robot over iceoryx2 shared memory"
)]
pub struct Options {
    /// Robot file (two-drone robot with its [controller] table).
    #[arg(long, value_name = "ROBOT.toml")]
    pub robot: PathBuf,
    /// Configuration file (failsafes, limits, loop). [default: the built-in defaults of
    /// crates/fpr-daemon/src/config.rs]
    #[arg(long, value_name = "DAEMON.toml")]
    pub config: Option<PathBuf>,
    /// Trajectory file (overrides `flight.trajectory`). [default: the configuration's]
    #[arg(long, value_name = "T.toml")]
    pub trajectory: Option<PathBuf>,
    /// iceoryx2 root: a name (files under /tmp/iceoryx2/fpr/<root>/, shared memory
    /// /dev/shm/<root>_*). [default: iceoryx2's default root]
    #[arg(long, value_name = "NAME")]
    pub root: Option<String>,
    /// MCAP log file. [default: no log]
    #[arg(long, value_name = "out.mcap")]
    pub log: Option<PathBuf>,
    /// Lock-step (overrides `loop.lockstep`; the driver timeout becomes at least 3 s of
    /// wall clock — a dead driver is still detected within 0.1 s by its node).
    #[arg(long)]
    pub lockstep: bool,
    /// Arm and take off by itself (once) when the estimator is ready.
    #[arg(long)]
    pub auto: bool,
    /// Exit once disarmed after a flight.
    #[arg(long)]
    pub exit_when_landed: bool,
    /// Print nothing but errors.
    #[arg(short, long)]
    pub quiet: bool,
    /// Real-time settings of the control thread (`--fifo N`, `--cpu N`, `--lock-memory`).
    #[command(flatten)]
    pub realtime: RealtimeOptions,
}

impl Options {
    /// Parses the arguments (without the program name); the error is clap's message
    /// (`--help` and `--version` come back as errors too: `fpr-daemon` itself uses
    /// [`clap::Parser::parse`]).
    pub fn parse(args: &[String]) -> Result<Self, String> {
        <Self as clap::Parser>::try_parse_from(std::iter::once("fpr-daemon").chain(args.iter().map(String::as_str)))
            .map_err(|e| e.to_string())
    }
}

/// What a run did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunSummary {
    /// Ticks run.
    pub ticks: u64,
    /// Overruns.
    pub overruns: u64,
    /// Log records written and dropped.
    pub log_written: u64,
    /// Log records dropped.
    pub log_dropped: u64,
}

/// Builds the flight core from the options.
pub fn setup(o: &Options) -> Result<(Flight, DaemonConfig), Box<dyn std::error::Error>> {
    let mut cfg = match &o.config {
        Some(p) => DaemonConfig::load(p)?,
        None => DaemonConfig::default(),
    };
    if o.lockstep {
        cfg.schedule.lockstep = true;
    }
    if cfg.schedule.lockstep {
        cfg.failsafe.driver_timeout = cfg.failsafe.driver_timeout.max(3.0);
    }
    if let Some(t) = &o.trajectory {
        cfg.flight.trajectory = Some(t.clone());
    }
    let (model, file) = parse::load(&o.robot)?;
    let name = o.robot.display().to_string();
    let controller = parse::controller(&file, &model, cfg.schedule.period, &name)?;
    let trajectory = match &cfg.flight.trajectory {
        Some(p) => {
            let t = parse::load_trajectory(p)?;
            if t.coordinates.iter().map(String::as_str).ne(fpr_core::two_drone::Q_X) {
                return Err(FlightError::TrajectoryCoordinates {
                    file: p.display().to_string(),
                    coordinates: t.coordinates,
                }
                .into());
            }
            Some(t.trajectory)
        }
        None => None,
    };
    Ok((
        Flight::with_controller(model, controller, trajectory, cfg.clone())?,
        cfg,
    ))
}

fn ns(s: f64) -> u64 {
    (s * 1e9) as u64
}

/// Runs the daemon until SIGINT/SIGTERM (or, with `--auto`, the end of the flight).
pub fn run(o: &Options) -> Result<RunSummary, Box<dyn std::error::Error>> {
    let (mut flight, cfg) = setup(o)?;
    // Install the SIGINT/SIGTERM handlers now (they only set a flag).
    let _ = SignalHandler::termination_requested();
    let ipc = services::config(o.root.as_deref())?;
    let ports = DaemonPorts::open(&ipc)?;
    let log = match &o.log {
        Some(p) => Some(Log::start(p, cfg.log.queue, cfg.log.flush_period)?),
        None => None,
    };
    // Dead-node monitor.
    let stop = Arc::new(AtomicBool::new(false));
    let dead = Arc::new(AtomicU64::new(0));
    let monitor = {
        let (stop, dead, ipc) = (stop.clone(), dead.clone(), ipc.clone());
        std::thread::Builder::new().name("fpr-monitor".into()).spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let s = services::scan_drivers(&ipc);
                if s.dead > 0 {
                    dead.fetch_add(s.dead as u64, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        })?
    };
    if !o.quiet {
        eprintln!(
            "fpr-daemon: robot {}, {} Hz, {}, iceoryx2 root {}",
            flight.model().name,
            (1.0 / cfg.schedule.period).round(),
            if cfg.schedule.lockstep {
                "lock-step"
            } else {
                "real time"
            },
            o.root.as_deref().unwrap_or("(default)")
        );
    }
    let lockstep = cfg.schedule.lockstep;
    let period = ns(cfg.schedule.period);
    // Lock-step waits for the driver up to its timeout; once it is lost, ticks run on the
    // deadlines of the real-time schedule.
    let wait_driver = if lockstep {
        ns(cfg.failsafe.driver_timeout)
    } else {
        ns(cfg.schedule.grace)
    };
    let mut sched = Schedule::new(period, wait_driver, ns(cfg.schedule.wake_margin), monotonic_ns());
    let mut lost_sched = Schedule::new(
        period,
        ns(cfg.schedule.grace),
        ns(cfg.schedule.wake_margin),
        monotonic_ns(),
    );
    let mut driver_lost = false;
    let driver_timeout = ns(cfg.failsafe.driver_timeout);
    let mut last_imu_wall: Option<u64> = None;
    let mut dead_seen = 0u64;
    let mut lost_by_monitor = false;
    let mut shutdown = false;
    let mut loop_max = 0u64;
    let mut prev_start: Option<u64> = None;
    let mut jitter_max = 0u64;
    let mut auto_ready_since: Option<f64> = None;
    let mut auto_flown = false;
    let mut flown = false;
    // Only this thread becomes real time (the log and monitor threads exist already).
    realtime::apply(&o.realtime)?;
    if !o.quiet && o.realtime != RealtimeOptions::default() {
        let (pol, prio) = realtime::current_policy();
        eprintln!(
            "fpr-daemon: control thread {} priority {prio}, CPUs {:?}, memory {}",
            if pol == libc::SCHED_FIFO {
                "SCHED_FIFO"
            } else {
                "normal"
            },
            realtime::current_cpus(),
            if o.realtime.lock_memory { "locked" } else { "not locked" }
        );
    }
    // Records of the critical path, logged after the commands are out.
    let mut imu_rec = [(0u64, ImuSample::default(), false); 2 * N + 6];
    let lg = |t: u64, r: Record| {
        if let Some(l) = &log {
            l.log(t, r);
        }
    };
    loop {
        // Lock-step waits for the driver's samples; before the first and once it is lost,
        // the loop runs on the real-time schedule.
        let paced = !lockstep || driver_lost || last_imu_wall.is_none();
        let sch = if lockstep && driver_lost {
            &mut lost_sched
        } else {
            &mut sched
        };
        if paced {
            sleep_until(sch.wake_at());
        }
        let mut first = true;
        let mut n_imu = 0;
        let trigger = loop {
            while let Some(s) = recv(&ports.imu) {
                let ok = flight.on_imu_at(&s, (!lockstep).then(monotonic_ns));
                let t = monotonic_ns();
                if ok {
                    last_imu_wall = Some(t);
                    lost_by_monitor = false;
                }
                if n_imu < imu_rec.len() {
                    imu_rec[n_imu] = (t, s, ok);
                    n_imu += 1;
                } else {
                    lg(t, Record::Imu(s, ok));
                }
            }
            if flight.imu_complete() {
                break Trigger::Sensor { early: first };
            }
            // A driver node found dead ends the wait at once (lock-step waits long).
            if monotonic_ns() >= sch.deadline() || dead.load(Ordering::Relaxed) != dead_seen {
                break Trigger::Deadline;
            }
            first = false;
            if driver_lost || last_imu_wall.is_none() {
                // No driver: no need to poll hard.
                std::thread::sleep(Duration::from_micros(100));
            } else if !paced {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        };
        let start = monotonic_ns();
        let jitter = prev_start.map_or(0, |p: u64| {
            (start.saturating_sub(p) as i64 - period as i64).unsigned_abs()
        });
        prev_start = Some(start);
        jitter_max = jitter_max.max(jitter);
        // Critical path: the tick on the fresh IMU samples, the commands out.
        let d = dead.load(Ordering::Relaxed);
        if d != dead_seen {
            dead_seen = d;
            lost_by_monitor = true;
        }
        driver_lost = lost_by_monitor || last_imu_wall.is_some_and(|t| start.saturating_sub(t) > driver_timeout);
        shutdown |= SignalHandler::termination_requested();
        flight.tick(driver_lost, shutdown);
        let (sample_seq, sample_ts) = flight.imu_latest().unwrap_or((0, 0));
        let mode = flight.mode() as u32;
        let tick = flight.status.seq;
        let mut sent = [MotorCommand::default(); N];
        for (i, c) in sent.iter_mut().enumerate() {
            *c = MotorCommand {
                timestamp_ns: monotonic_ns(),
                seq: tick,
                sample_seq,
                sample_timestamp_ns: sample_ts,
                drone: i as u32,
                mode,
                rotor_rad_s: flight.commands()[i],
            };
            let _ = send(&ports.command, *c);
        }
        let commands_out = monotonic_ns();
        // Deferred work: acts on the next tick.
        flown |= flight.mode().flying();
        for &(t, s, ok) in &imu_rec[..n_imu] {
            lg(t, Record::Imu(s, ok));
        }
        for c in sent {
            lg(c.timestamp_ns, Record::Command(c));
        }
        while let Some(m) = recv(&ports.mocap) {
            let ok = flight.on_mocap_at(&m, (!lockstep).then(monotonic_ns));
            lg(start, Record::Mocap(m, ok));
        }
        while let Some(r) = recv(&ports.request) {
            let ok = flight.on_request(&r);
            lg(start, Record::Request(r, ok));
        }
        while let Some(s) = recv(&ports.setpoint) {
            let ok = flight.on_setpoint(&s);
            lg(start, Record::Setpoint(s, ok));
        }
        if o.auto {
            let now = flight.time();
            match flight.mode() {
                Mode::Disarmed if !auto_flown => {
                    if flight.status.estimator & 0b111 == 0b111 {
                        let since = *auto_ready_since.get_or_insert(now);
                        if now - since >= 1.0 {
                            flight.on_request(&crate::messages::ModeRequest {
                                request: Request::Arm as u32,
                                ..Default::default()
                            });
                        }
                    } else {
                        auto_ready_since = None;
                    }
                }
                Mode::Armed if !auto_flown && now - auto_ready_since.unwrap_or(now) >= 1.5 => {
                    auto_flown = true;
                    flight.on_request(&crate::messages::ModeRequest {
                        request: Request::TakeOff as u32,
                        ..Default::default()
                    });
                }
                _ => {}
            }
        }
        if o.exit_when_landed && flight.mode() == Mode::Disarmed && flown {
            shutdown = true;
        }
        let end = monotonic_ns();
        sch.complete(trigger, start, end);
        let overruns = sched.overruns + lost_sched.overruns;
        let dt_loop = commands_out - start;
        loop_max = loop_max.max(dt_loop);
        {
            let s = &mut flight.status;
            s.timestamp_ns = end;
            s.loop_last_ns = dt_loop;
            s.loop_max_ns = loop_max;
            s.jitter_last_ns = jitter;
            s.jitter_max_ns = jitter_max;
            s.overruns = overruns;
            s.log_dropped = log.as_ref().map_or(0, |l| l.dropped());
        }
        let status = flight.status;
        let _ = send(&ports.status, status);
        for c in flight.changes().iter() {
            lg(
                end,
                Record::Mode(ModeChange {
                    time_s: flight.time(),
                    from: c.from,
                    to: c.to,
                    failsafe: c.failsafe,
                }),
            );
            if !o.quiet {
                eprintln!(
                    "fpr-daemon: t = {:.3} s: {} → {} (failsafe {:#x})",
                    flight.time(),
                    c.from,
                    c.to,
                    c.failsafe
                );
            }
        }
        flight.clear_changes();
        if log.is_some() {
            let (q, qd) = flight.q();
            let mut e = Estimate {
                time_s: flight.time(),
                n: q.len(),
                q_x: flight.q_x(),
                reference_q_x: flight.reference().q,
                ..Default::default()
            };
            e.q[..q.len()].copy_from_slice(q);
            e.qd[..qd.len()].copy_from_slice(qd);
            lg(end, Record::Estimate(e));
            if tick.is_multiple_of(10) {
                lg(end, Record::Status(status));
            }
        }
        if flight.exit_requested() {
            lg(end, Record::Status(status));
            break;
        }
    }
    stop.store(true, Ordering::Relaxed);
    let _ = monitor.join();
    let mut summary = RunSummary {
        ticks: flight.status.seq,
        overruns: sched.overruns + lost_sched.overruns,
        ..Default::default()
    };
    if let Some(l) = log {
        let s = l.finish()?;
        summary.log_written = s.written;
        summary.log_dropped = s.dropped;
    }
    if !o.quiet {
        let st = &flight.status;
        eprintln!(
            "fpr-daemon: exit after {} ticks, {} overruns, loop max {:.1} µs, IMU rejected {:?}, mocap rejected {:?}, log {} written / {} dropped",
            summary.ticks,
            summary.overruns,
            loop_max as f64 * 1e-3,
            st.rejected_imu,
            st.rejected_mocap,
            summary.log_written,
            summary.log_dropped
        );
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn options_parse_with_realtime_settings() {
        let o = Options::parse(&args(&[
            "--robot",
            "r.toml",
            "--fifo",
            "70",
            "--cpu",
            "1",
            "--lock-memory",
            "--auto",
        ]))
        .unwrap();
        assert_eq!(o.robot, PathBuf::from("r.toml"));
        assert!(o.auto);
        assert_eq!(
            o.realtime,
            RealtimeOptions {
                fifo_priority: Some(70),
                cpu: Some(1),
                lock_memory: true
            }
        );
        let e = Options::parse(&args(&["--robot", "r.toml", "--fifo", "0"])).unwrap_err();
        assert!(e.contains("'0'") && e.contains("--fifo"), "{e}");
        let e = Options::parse(&args(&["--robot", "r.toml", "--cpu"])).unwrap_err();
        assert!(e.contains("--cpu") && e.contains("value is required"), "{e}");
        let e = Options::parse(&args(&["--fifo", "5"])).unwrap_err();
        assert!(e.contains("--robot") && e.contains("required"), "{e}");
        let e = Options::parse(&args(&["--robot", "r.toml", "--turbo"])).unwrap_err();
        assert!(e.contains("--turbo"), "{e}");
        <Options as clap::CommandFactory>::command().debug_assert();
    }

    /// A trajectory over four coordinates that are not `q_x` (the singularity crossing's
    /// `[y z phi q2]`) is refused by name, with its file and its coordinates; one over
    /// `q_x` is accepted.
    #[test]
    fn setup_refuses_a_trajectory_not_over_q_x() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let file = dir.join("trajectories/singularity_two_drones_44s.toml");
        let mut o = Options {
            robot: dir.join("robots/two_drones_prototype.toml"),
            trajectory: Some(file.clone()),
            ..Default::default()
        };
        let e = setup(&o).expect_err("a trajectory over [y z phi q2] was accepted");
        let file = file.display().to_string();
        assert_eq!(
            e.downcast_ref::<FlightError>(),
            Some(&FlightError::TrajectoryCoordinates {
                file: file.clone(),
                coordinates: ["y", "z", "phi", "q2"].map(String::from).to_vec(),
            }),
            "{e}"
        );
        let m = e.to_string();
        assert!(
            m.starts_with(&file) && m.contains("field `coordinates`") && m.contains(r#"["y", "z", "phi", "q2"]"#),
            "{m}"
        );
        o.trajectory = Some(dir.join("trajectories/experiment_54s.toml"));
        let (flight, _) = setup(&o).unwrap();
        assert_eq!(flight.mode(), Mode::Disarmed);
    }
}
