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
use crate::config::{ConfigError, DaemonConfig};
use crate::flight::{Flight, FlightError, N};
use crate::log::{Estimate, Log, LogError, ModeChange, Record};
use crate::messages::ImuSample;
use crate::messages::{MotorCommand, Request};
use crate::mode::Mode;
use crate::realtime::{self, RealtimeError, RealtimeOptions};
use crate::schedule::{Schedule, Trigger};
use crate::services::{self, DaemonPorts, IpcError, recv, recv_from, send};
use fpr_core::parse::{self, LoadError};
use iceoryx2_bb_posix::signal::SignalHandler;
use std::fmt;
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
    /// Live view: a Foxglove WebSocket server on PORT streaming the log's topics during
    /// the flight (from the log thread: the control loop only queues records, as for the
    /// file; records dropped on a full queue are counted in the status' `log_dropped`).
    /// Open "Foxglove WebSocket", ws://localhost:PORT.
    #[arg(long, value_name = "PORT")]
    pub foxglove: Option<u16>,
    /// Address of the --foxglove server (0.0.0.0: every interface).
    #[arg(long, value_name = "HOST", requires = "foxglove", default_value = "127.0.0.1")]
    pub foxglove_host: String,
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

/// Why [`setup`] refused the options: each variant carries the error of the file it
/// read, which names the file, the field and the value.
#[derive(Debug)]
pub enum SetupError {
    /// The configuration file (`--config`).
    Config(ConfigError),
    /// The robot file (`--robot`): unreadable, malformed, or its `[controller]`.
    Robot(LoadError),
    /// The trajectory file (`--trajectory` or `flight.trajectory`).
    Trajectory(LoadError),
    /// The files are valid but the flight core refuses them together (not a two-drone
    /// robot, a trajectory not over `q_x`, a controller on other coordinates, …).
    Flight(FlightError),
}

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Config(e) => e.fmt(f),
            Self::Robot(e) | Self::Trajectory(e) => e.fmt(f),
            Self::Flight(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for SetupError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Config(e) => Some(e),
            Self::Robot(e) | Self::Trajectory(e) => Some(e),
            Self::Flight(e) => Some(e),
        }
    }
}

impl From<ConfigError> for SetupError {
    fn from(e: ConfigError) -> Self {
        Self::Config(e)
    }
}

impl From<FlightError> for SetupError {
    fn from(e: FlightError) -> Self {
        Self::Flight(e)
    }
}

/// Why [`run`] stopped with an error (a clean exit on SIGINT/SIGTERM or at the end of an
/// `--auto` flight is `Ok`).
#[derive(Debug)]
pub enum RunError {
    /// The options were refused before anything was opened.
    Setup(SetupError),
    /// iceoryx2: the configuration, a node, a service or a port.
    Ipc(IpcError),
    /// The MCAP log could not be opened or closed.
    Log(LogError),
    /// The dead-node monitor thread could not be spawned.
    Monitor(std::io::Error),
    /// A real-time setting (`--fifo`, `--cpu`, `--lock-memory`) could not be applied.
    Realtime(RealtimeError),
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Setup(e) => e.fmt(f),
            Self::Ipc(e) => write!(f, "iceoryx2: {e}"),
            Self::Log(e) => write!(f, "log: {e}"),
            Self::Monitor(e) => write!(f, "cannot spawn the node monitor thread: {e}"),
            Self::Realtime(e) => write!(f, "real time: {e}"),
        }
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Setup(e) => Some(e),
            Self::Ipc(e) => Some(e),
            Self::Log(e) => Some(e),
            Self::Monitor(e) => Some(e),
            Self::Realtime(e) => Some(e),
        }
    }
}

impl From<SetupError> for RunError {
    fn from(e: SetupError) -> Self {
        Self::Setup(e)
    }
}

impl From<IpcError> for RunError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

impl From<LogError> for RunError {
    fn from(e: LogError) -> Self {
        Self::Log(e)
    }
}

impl From<RealtimeError> for RunError {
    fn from(e: RealtimeError) -> Self {
        Self::Realtime(e)
    }
}

/// Builds the flight core from the options.
pub fn setup(o: &Options) -> Result<(Flight, DaemonConfig), SetupError> {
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
    let (model, file) = parse::load(&o.robot).map_err(SetupError::Robot)?;
    let name = o.robot.display().to_string();
    let controller = parse::controller(&file, &model, cfg.schedule.period, &name).map_err(SetupError::Robot)?;
    let trajectory = match &cfg.flight.trajectory {
        Some(p) => {
            let t = parse::load_trajectory(p).map_err(SetupError::Trajectory)?;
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
pub fn run(o: &Options) -> Result<RunSummary, RunError> {
    let mut d = Daemon::new(o)?;
    while d.tick() {}
    d.finish()
}

/// The dead-node monitor thread: lists the iceoryx2 nodes every 100 ms and counts the
/// dead driver nodes (removing their stale resources).
struct Monitor {
    /// Set to stop the thread.
    stop: Arc<AtomicBool>,
    /// Dead driver nodes found so far (only ever increases).
    dead: Arc<AtomicU64>,
    thread: std::thread::JoinHandle<()>,
}

impl Monitor {
    fn spawn(ipc: &iceoryx2::config::Config) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let dead = Arc::new(AtomicU64::new(0));
        let thread = {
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
        Ok(Self { stop, dead, thread })
    }

    /// Stops the thread and waits for it.
    fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.thread.join();
    }
}

/// What `--auto` has done so far: arm once the estimator has been ready for 1 s, take
/// off 1.5 s after it became ready, once.
#[derive(Debug, Clone, Copy, Default)]
struct Auto {
    /// Daemon time since which the estimator has been ready while disarmed, s.
    ready_since: Option<f64>,
    /// The take-off request has been sent.
    flown: bool,
}

/// The control loop: its ports, the flight core and the loop state kept between ticks
/// (as a PX4 module keeps members and runs one `Run()` per cycle). Everything is
/// allocated by [`Daemon::new`]; a [`Daemon::tick`] allocates nothing itself.
struct Daemon {
    /// `--auto`.
    auto: bool,
    /// `--exit-when-landed`.
    exit_when_landed: bool,
    /// `--quiet`.
    quiet: bool,
    flight: Flight,
    ports: DaemonPorts,
    log: Option<Log>,
    monitor: Monitor,
    /// Lock-step: ticks wait for the driver's samples (up to the driver timeout).
    lockstep: bool,
    /// Loop period, ns.
    period: u64,
    /// `failsafe.driver_timeout`, ns.
    driver_timeout: u64,
    /// The schedule of the loop (in lock-step, while the driver is there).
    sched: Schedule,
    /// Lock-step once the driver is lost: the real-time schedule's deadlines.
    lost_sched: Schedule,
    /// The driver was lost at the last tick.
    driver_lost: bool,
    /// Wall-clock instant of the last accepted IMU sample, ns (`None` before the first).
    last_imu_wall: Option<u64>,
    /// The monitor's dead-node count already acted on.
    dead_seen: u64,
    /// The monitor found a driver node dead, and no sample was accepted since.
    lost_by_monitor: bool,
    /// SIGINT/SIGTERM received, or `--exit-when-landed` and landed: the flight lands.
    shutdown: bool,
    /// Longest critical path (tick start → commands out), ns.
    loop_max: u64,
    /// Start of the previous tick, ns.
    prev_start: Option<u64>,
    /// Largest `|tick start interval − period|`, ns.
    jitter_max: u64,
    auto_state: Auto,
    /// The robot has flown (for `--exit-when-landed`).
    flown: bool,
    /// Records of the critical path's IMU samples (receive instant, sample, accepted),
    /// logged after the commands are out; beyond its length they are logged at once.
    imu_rec: [(u64, ImuSample, bool); 2 * N + 6],
}

impl Daemon {
    /// Builds the flight core ([`setup`]), opens the ports and the log, starts the
    /// monitor, then makes this thread real time (the log and monitor threads exist
    /// already and keep normal priority).
    fn new(o: &Options) -> Result<Self, RunError> {
        let (flight, cfg) = setup(o)?;
        // Install the SIGINT/SIGTERM handlers now (they only set a flag).
        let _ = SignalHandler::termination_requested();
        let ipc = services::config(o.root.as_deref())?;
        let ports = DaemonPorts::open(&ipc)?;
        let live = match o.foxglove {
            #[cfg(feature = "live")]
            Some(port) => {
                let l = crate::live::Live::start(&o.foxglove_host, port, cfg.log.queue)
                    .map_err(|e| RunError::Log(LogError::Live(e.to_string())))?;
                if !o.quiet {
                    eprintln!("fpr-daemon: live view on ws://{}:{}", o.foxglove_host, l.port());
                }
                Some(l)
            }
            #[cfg(not(feature = "live"))]
            Some(_) => {
                return Err(RunError::Log(LogError::Live(
                    "--foxglove: this fpr-daemon was built without the `live` feature".into(),
                )));
            }
            None => None,
        };
        let log = if o.log.is_some() || live.is_some() {
            Some(Log::start_with(
                o.log.as_deref(),
                live,
                cfg.log.queue,
                cfg.log.flush_period,
            )?)
        } else {
            None
        };
        let monitor = Monitor::spawn(&ipc).map_err(RunError::Monitor)?;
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
        // Lock-step waits for the driver up to its timeout; once it is lost, ticks run on
        // the deadlines of the real-time schedule.
        let wait_driver = if lockstep {
            ns(cfg.failsafe.driver_timeout)
        } else {
            ns(cfg.schedule.grace)
        };
        let sched = Schedule::new(period, wait_driver, ns(cfg.schedule.wake_margin), monotonic_ns());
        let lost_sched = Schedule::new(
            period,
            ns(cfg.schedule.grace),
            ns(cfg.schedule.wake_margin),
            monotonic_ns(),
        );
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
        Ok(Self {
            auto: o.auto,
            exit_when_landed: o.exit_when_landed,
            quiet: o.quiet,
            flight,
            ports,
            log,
            monitor,
            lockstep,
            period,
            driver_timeout: ns(cfg.failsafe.driver_timeout),
            sched,
            lost_sched,
            driver_lost: false,
            last_imu_wall: None,
            dead_seen: 0,
            lost_by_monitor: false,
            shutdown: false,
            loop_max: 0,
            prev_start: None,
            jitter_max: 0,
            auto_state: Auto::default(),
            flown: false,
            imu_rec: [(0u64, ImuSample::default(), false); 2 * N + 6],
        })
    }

    /// Hands a record to the log thread (if logging).
    fn lg(&self, t: u64, r: Record) {
        if let Some(l) = &self.log {
            l.log(t, r);
        }
    }

    /// The schedule in force: lock-step's own, or the real-time one once the driver is
    /// lost (`lost`).
    fn schedule(&mut self, lost: bool) -> &mut Schedule {
        if lost { &mut self.lost_sched } else { &mut self.sched }
    }

    /// One cycle of the loop (see the [module documentation](self)): wait for the IMU,
    /// the critical path, then the deferred work. Returns `false` once the flight asked
    /// to exit (landed and disarmed after a shutdown).
    fn tick(&mut self) -> bool {
        // Lock-step waits for the driver's samples; before the first and once it is lost,
        // the loop runs on the real-time schedule.
        let paced = !self.lockstep || self.driver_lost || self.last_imu_wall.is_none();
        let lost = self.lockstep && self.driver_lost;
        if paced {
            sleep_until(self.schedule(lost).wake_at());
        }
        let (trigger, n_imu) = self.wait_for_imu(lost, paced);
        let start = monotonic_ns();
        let jitter = self.prev_start.map_or(0, |p: u64| {
            (start.saturating_sub(p) as i64 - self.period as i64).unsigned_abs()
        });
        self.prev_start = Some(start);
        self.jitter_max = self.jitter_max.max(jitter);
        let (sent, tick, commands_out) = self.critical_path(start);
        // Deferred work: acts on the next tick.
        self.flight.observe();
        self.flown |= self.flight.mode().flying();
        for &(t, s, ok) in &self.imu_rec[..n_imu] {
            self.lg(t, Record::Imu(s, ok));
        }
        for c in sent {
            self.lg(c.timestamp_ns, Record::Command(c));
        }
        self.receive_deferred(start);
        if self.auto {
            self.auto_pilot();
        }
        if self.exit_when_landed && self.flight.mode() == Mode::Disarmed && self.flown {
            self.shutdown = true;
        }
        let end = monotonic_ns();
        self.schedule(lost).complete(trigger, start, end);
        self.publish_status(tick, start, end, commands_out, jitter)
    }

    /// Polls the IMU service until every drone's sample is in, the deadline passes or
    /// the monitor finds a driver node dead; the filters predict on each sample
    /// ([`Flight::on_imu_at`]). Returns the trigger and how many samples `imu_rec` holds.
    fn wait_for_imu(&mut self, lost: bool, paced: bool) -> (Trigger, usize) {
        let mut first = true;
        let mut n_imu = 0;
        loop {
            while let Some(s) = recv(&self.ports.imu) {
                let ok = self.flight.on_imu_at(&s, (!self.lockstep).then(monotonic_ns));
                let t = monotonic_ns();
                if ok {
                    self.last_imu_wall = Some(t);
                    self.lost_by_monitor = false;
                }
                if n_imu == self.imu_rec.len() {
                    // A late tick with more samples than the buffer: the buffered ones are
                    // written first, so the log keeps the order of reception.
                    for k in 0..n_imu {
                        let (t0, s0, ok0) = self.imu_rec[k];
                        self.lg(t0, Record::Imu(s0, ok0));
                    }
                    n_imu = 0;
                }
                self.imu_rec[n_imu] = (t, s, ok);
                n_imu += 1;
            }
            if self.flight.imu_complete() {
                return (Trigger::Sensor { early: first }, n_imu);
            }
            // A driver node found dead ends the wait at once (lock-step waits long).
            if monotonic_ns() >= self.schedule(lost).deadline()
                || self.monitor.dead.load(Ordering::Relaxed) != self.dead_seen
            {
                return (Trigger::Deadline, n_imu);
            }
            first = false;
            if self.driver_lost || self.last_imu_wall.is_none() {
                // No driver: no need to poll hard.
                std::thread::sleep(Duration::from_micros(100));
            } else if !paced {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
    }

    /// The critical path: driver loss, [`Flight::tick`] on the fresh IMU samples, the
    /// motor commands published. Returns the commands sent, the tick's sequence number
    /// and when the commands were out, ns.
    fn critical_path(&mut self, start: u64) -> ([MotorCommand; N], u64, u64) {
        let d = self.monitor.dead.load(Ordering::Relaxed);
        if d != self.dead_seen {
            self.dead_seen = d;
            self.lost_by_monitor = true;
        }
        self.driver_lost = self.lost_by_monitor
            || self
                .last_imu_wall
                .is_some_and(|t| start.saturating_sub(t) > self.driver_timeout);
        self.shutdown |= SignalHandler::termination_requested();
        if !self.lockstep {
            // The driver stamps with this clock: an IMU gap is bridged on motion capture.
            self.flight.bridge_imu_gap(start);
        }
        self.flight.tick(self.driver_lost, self.shutdown);
        let (sample_seq, sample_ts) = self.flight.imu_latest().unwrap_or((0, 0));
        let mode = self.flight.mode() as u32;
        let tick = self.flight.status.seq;
        let mut sent = [MotorCommand::default(); N];
        for (i, c) in sent.iter_mut().enumerate() {
            *c = MotorCommand {
                timestamp_ns: monotonic_ns(),
                seq: tick,
                sample_seq,
                sample_timestamp_ns: sample_ts,
                drone: i as u32,
                mode,
                rotor_rad_s: self.flight.commands()[i],
            };
            let _ = send(&self.ports.command, *c);
        }
        (sent, tick, monotonic_ns())
    }

    /// Deferred input: motion capture (the EKFs' delayed-measurement corrections), pilot
    /// requests, setpoints, each logged at the tick's `start`.
    fn receive_deferred(&mut self, start: u64) {
        while let Some(m) = recv(&self.ports.mocap) {
            let ok = self.flight.on_mocap_at(&m, (!self.lockstep).then(monotonic_ns));
            self.lg(start, Record::Mocap(m, ok));
        }
        while let Some(r) = recv(&self.ports.request) {
            let ok = self.flight.on_request(&r);
            self.lg(start, Record::Request(r, ok));
        }
        while let Some((s, source)) = recv_from(&self.ports.setpoint) {
            let ok = self.flight.on_setpoint_from(&s, source);
            self.lg(start, Record::Setpoint(s, ok));
        }
    }

    /// `--auto`: arms once the estimator has been ready (all three bits) for 1 s, takes
    /// off 1.5 s after it became ready — once.
    fn auto_pilot(&mut self) {
        let now = self.flight.time();
        let a = &mut self.auto_state;
        match self.flight.mode() {
            Mode::Disarmed if !a.flown => {
                if self.flight.status.estimator & 0b111 == 0b111 {
                    let since = *a.ready_since.get_or_insert(now);
                    if now - since >= 1.0 {
                        self.flight.on_request(&crate::messages::ModeRequest {
                            request: Request::Arm as u32,
                            ..Default::default()
                        });
                    }
                } else {
                    a.ready_since = None;
                }
            }
            Mode::Armed if !a.flown && now - a.ready_since.unwrap_or(now) >= 1.5 => {
                a.flown = true;
                self.flight.on_request(&crate::messages::ModeRequest {
                    request: Request::TakeOff as u32,
                    ..Default::default()
                });
            }
            _ => {}
        }
    }

    /// The tick's loop figures into the status, the status published, then the mode
    /// changes, the estimate and (every 10th tick) the status logged at `end`. Returns
    /// `false` once the flight asked to exit.
    fn publish_status(&mut self, tick: u64, start: u64, end: u64, commands_out: u64, jitter: u64) -> bool {
        let overruns = self.sched.overruns + self.lost_sched.overruns;
        let dt_loop = commands_out - start;
        self.loop_max = self.loop_max.max(dt_loop);
        {
            let s = &mut self.flight.status;
            s.timestamp_ns = end;
            s.loop_last_ns = dt_loop;
            s.loop_max_ns = self.loop_max;
            s.jitter_last_ns = jitter;
            s.jitter_max_ns = self.jitter_max;
            s.overruns = overruns;
            s.log_dropped = self.log.as_ref().map_or(0, |l| l.dropped());
        }
        // The poses received after the tick (deferred input) counted too.
        self.flight.sync_counters();
        let status = self.flight.status;
        let _ = send(&self.ports.status, status);
        for c in self.flight.changes().iter() {
            self.lg(
                end,
                Record::Mode(ModeChange {
                    time_s: self.flight.time(),
                    from: c.from,
                    to: c.to,
                    failsafe: c.failsafe,
                }),
            );
            if !self.quiet {
                eprintln!(
                    "fpr-daemon: t = {:.3} s: {} → {} (failsafe {:#x})",
                    self.flight.time(),
                    c.from,
                    c.to,
                    c.failsafe
                );
            }
        }
        self.flight.clear_changes();
        if self.log.is_some() {
            let (q, qd) = self.flight.q();
            let mut e = Estimate {
                time_s: self.flight.time(),
                n: q.len(),
                q_x: self.flight.q_x(),
                reference_q_x: self.flight.reference().q,
                assembly: match self.flight.estimator().mode() {
                    fpr_core::two_drone::AssemblyMode::Positive => 1,
                    fpr_core::two_drone::AssemblyMode::Negative => -1,
                },
                mode_switches: self.flight.estimator().health().mode_switches,
                ..Default::default()
            };
            e.q[..q.len()].copy_from_slice(q);
            e.qd[..qd.len()].copy_from_slice(qd);
            self.lg(end, Record::Estimate(e));
            if tick.is_multiple_of(10) {
                self.lg(end, Record::Status(status));
            }
        }
        if self.flight.exit_requested() {
            self.lg(end, Record::Status(status));
            return false;
        }
        true
    }

    /// Stops the monitor, closes the log and reports the run.
    fn finish(self) -> Result<RunSummary, RunError> {
        self.monitor.stop();
        let mut summary = RunSummary {
            ticks: self.flight.status.seq,
            overruns: self.sched.overruns + self.lost_sched.overruns,
            ..Default::default()
        };
        if let Some(l) = self.log {
            let s = l.finish()?;
            summary.log_written = s.written;
            summary.log_dropped = s.dropped;
        }
        if !self.quiet {
            let st = &self.flight.status;
            eprintln!(
                "fpr-daemon: exit after {} ticks, {} overruns, loop max {:.1} µs, IMU rejected {:?}, mocap rejected {:?}, log {} written / {} dropped",
                summary.ticks,
                summary.overruns,
                self.loop_max as f64 * 1e-3,
                st.rejected_imu,
                st.rejected_mocap,
                summary.log_written,
                summary.log_dropped
            );
        }
        Ok(summary)
    }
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
        let SetupError::Flight(f) = &e else {
            panic!("not a flight error: {e:?}")
        };
        assert_eq!(
            f,
            &FlightError::TrajectoryCoordinates {
                file: file.clone(),
                coordinates: ["y", "z", "phi", "q2"].map(String::from).to_vec(),
            },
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
