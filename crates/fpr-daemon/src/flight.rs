//! The flight core: sensor samples in, one tick, motor commands out — everything the
//! daemon does between reading and writing shared memory, without I/O (so that it can
//! be driven by the iceoryx2 loop of the `fpr-daemon` binary, or by tests directly).
//!
//! Per accepted IMU sample, the drone's EKF predicts over the time since its previous
//! sample; per accepted motion-capture pose, it corrects (latency compensated by the
//! filter's history). A [`Flight::tick`] then updates the robot coordinates `(q, q̇)`
//! ([`ExperimentEstimator`], its assembly mode following the robot through `q_2 = 0`:
//! `"inertia"` (default), `"continuity"` or `"fixed"` per `flight.assembly_tracking`),
//! runs the mode machine, builds the reference of the mode
//! and runs the two-drone controller of `fpr-core` (no control law here), clamping
//! every command to the rotor limits. Nothing allocates after [`Flight::new`].
//!
//! Time: the daemon time is `tick × period`; sensor time is the IMU clock
//! (seconds since the first IMU sample after start or re-attachment), the estimator's
//! clock.

use crate::config::DaemonConfig;
use crate::land::{LandDetector, LandInput, LandParams, LandState};
use crate::messages::{
    self, DaemonStatus, ImuSample, MAX_DRONES, MocapPose, ModeRequest, Request, Setpoint, SetpointKind,
};
use crate::mode::{Mode, ModeMachine, ModeParams, Observations, Transition};
use crate::reference::{Ramp, RefPoint};
use crate::validate::{Accepted, Validator};
use fpr_core::control::rotor_command::RotorCommand;
use fpr_core::control::trajectory::Trajectory;
use fpr_core::control::two_drone::{TwoDrone, TwoDroneParams, TwoDroneParamsError};
use fpr_core::control::{Controller, Estimate, Reference, ReferenceSpace};
use fpr_core::estimation::experiment::{ExperimentEstimator, ExperimentEstimatorError, HealthLimits};
use fpr_core::estimation::wrench_observer::CommandedObserver;
use fpr_core::estimation::{self as est, ContinuityParams, EkfParams, ModeTracking};
use fpr_core::two_drone::{AssemblyMode, Q_X};
use fpr_core::{Data, Model, kinematics};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::fmt;

/// Number of drones of the two-drone robot.
pub const N: usize = 2;

/// A drone's IMU stream has a gap when its newest sample is this many periods old
/// ([`Flight::bridge_imu_gap`]): a sample arrives within one period of its stamp; three
/// leave room for scheduling jitter without bridging a stream that is only late.
pub const BRIDGE_AFTER: u64 = 3;

/// At most this many periods are bridged per tick ([`Flight::bridge_imu_gap`]), so a
/// tick after a stall of the daemon itself stays short; the rest follow on later ticks.
pub const BRIDGE_MAX_STEPS: u32 = 20;

/// Why the flight core could not be set up ([`Flight::new`], and the files refused by
/// [`crate::daemon::setup`]).
#[derive(Debug, Clone, PartialEq)]
pub enum FlightError {
    /// The robot does not have two drones (its name, its number of drones).
    DroneCount(String, usize),
    /// The robot has more coordinates than the flight core holds (its name, `n_q`).
    TooManyCoordinates(String, usize),
    /// The trajectory is not over `q_x = [y1 z1 y2 z2]` (its number of coordinates).
    TrajectoryDimension(usize),
    /// The trajectory file's field `coordinates` is not `q_x` ([`Q_X`], in that order).
    TrajectoryCoordinates {
        /// The trajectory file, as given.
        file: String,
        /// Its field `coordinates`, as written.
        coordinates: Vec<String>,
    },
    /// The estimator refused the robot or its limits.
    Estimator(ExperimentEstimatorError),
    /// The two-drone controller's parameters do not fit the robot.
    Controller(TwoDroneParamsError),
    /// The controller does not track `q_x = [y1 z1 y2 z2]` (its name).
    ReferenceSpace(&'static str),
    /// The `[observer]` table does not fit the robot: the field, its value, why.
    Observer {
        /// Dotted field, e.g. `observer.body`.
        field: &'static str,
        /// The value, as configured.
        value: String,
        /// Why it was refused.
        why: String,
    },
}

impl fmt::Display for FlightError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::DroneCount(r, n) => write!(f, "robot {r}: {n} drones, the daemon flies two-drone robots"),
            Self::TooManyCoordinates(r, n) => write!(f, "robot {r}: n_q = {n} > 12"),
            Self::TrajectoryDimension(n) => {
                write!(f, "trajectory: {n} coordinates, the daemon needs q_x = [y1 z1 y2 z2]")
            }
            Self::TrajectoryCoordinates { file, coordinates } => write!(
                f,
                "{file}: field `coordinates` = {coordinates:?}: the daemon needs q_x = {Q_X:?}"
            ),
            Self::Estimator(e) => write!(f, "estimator: {e}"),
            Self::Controller(e) => write!(f, "controller: {e}"),
            Self::ReferenceSpace(name) => write!(
                f,
                "controller `{name}` does not track q_x = [y1 z1 y2 z2], the daemon's reference"
            ),
            Self::Observer { field, value, why } => write!(f, "field `{field}` = {value}: {why}"),
        }
    }
}

impl std::error::Error for FlightError {}

/// Mode changes of one tick (requests and automatic), at most a few.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Changes {
    items: [Option<Transition>; 4],
    n: usize,
}

impl Changes {
    fn push(&mut self, t: Transition) {
        if self.n < self.items.len() {
            self.items[self.n] = Some(t);
            self.n += 1;
        }
    }
    /// The changes, in order.
    pub fn iter(&self) -> impl Iterator<Item = Transition> + '_ {
        self.items[..self.n].iter().flatten().copied()
    }
}

/// The flight core (see the [module documentation](self)).
pub struct Flight {
    model: Model,
    ctrl: Box<dyn Controller>,
    est: ExperimentEstimator,
    machine: ModeMachine,
    /// IMU validation and counters.
    pub imu_check: Validator,
    /// Motion-capture validation and counters.
    pub mocap_check: Validator,
    cfg: DaemonConfig,
    trajectory: Option<Trajectory>,
    traj_buf: [[f64; 6]; 4],
    dt: f64,
    tick: u64,
    data: Data,
    epoch_ns: Option<u64>,
    imu_prev_ns: [Option<u64>; N],
    imu_new: [bool; N],
    imu_latest: Option<(u64, u64)>,
    /// IMU gaps were bridged since the driver was lost (the sensor clock is continuous).
    bridged: bool,
    /// The newest stamp the filters were bridged to, ns (motion capture is checked
    /// against it as against an IMU stamp).
    bridged_to: Option<u64>,
    ramp: Option<Ramp>,
    hold: RefPoint,
    track_t0: f64,
    stream: Option<(RefPoint, f64)>,
    use_stream: bool,
    /// The publisher and sequence number of the last accepted setpoint.
    stream_seq: Option<(u128, u64)>,
    ground_z: [f64; 2],
    /// Since when a drone's estimated tilt has been beyond `failsafe.max_tilt`, s.
    tilted_since: Option<f64>,
    /// When the landing is over ([`crate::land`]).
    land: LandDetector,
    land_params: LandParams,
    /// The robot's weight `g Σ m_b` over its bodies (the drones included), N: the land
    /// detector's thrust scale.
    weight: f64,
    reference: RefPoint,
    reference_time: f64,
    q_x: [f64; 4],
    q_ok: bool,
    q: [f64; 12],
    qd: [f64; 12],
    commands: [[f64; 4]; N],
    limits: [(f64, f64); N],
    idle: [[f64; 4]; N],
    driver_lost: bool,
    obs: Observations,
    /// The external-wrench observer (`[observer]`; `None`: off).
    observer: Option<CommandedObserver>,
    changes: Changes,
    /// The status of the last tick.
    pub status: DaemonStatus,
}

impl fmt::Debug for Flight {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Flight")
            .field("tick", &self.tick)
            .field("mode", &self.machine.mode())
            .finish_non_exhaustive()
    }
}

fn quat_rotation(q: &[f64; 4]) -> nalgebra::Matrix3<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
        .to_rotation_matrix()
        .into_inner()
}

/// The observer of `[observer]` on `model` (`None` for `"off"`).
fn observer(model: &Model, o: &crate::config::ObserverConfig) -> Result<Option<CommandedObserver>, FlightError> {
    let Some(params) = o.params() else {
        return Ok(None);
    };
    let point = match &o.body {
        None => None,
        Some(name) => {
            let b = model.body_index(name).ok_or_else(|| FlightError::Observer {
                field: "observer.body",
                value: format!("{name:?}"),
                why: format!(
                    "robot {} has no body of that name (bodies: {})",
                    model.name,
                    model
                        .bodies
                        .iter()
                        .map(|b| b.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })?;
            Some((b, Vector3::from(o.point)))
        }
    };
    CommandedObserver::new(model, params, point)
        .map(Some)
        .map_err(|e| FlightError::Observer {
            field: "observer.model",
            value: format!("{:?}", o.model),
            why: format!("robot {}: {e}", model.name),
        })
}

/// What the flight core needs of the robot and the trajectory.
fn check(model: &Model, trajectory: Option<&Trajectory>) -> Result<(), FlightError> {
    if model.n_drones() != N {
        return Err(FlightError::DroneCount(model.name.clone(), model.n_drones()));
    }
    if model.nq() > 12 {
        return Err(FlightError::TooManyCoordinates(model.name.clone(), model.nq()));
    }
    if let Some(t) = trajectory
        && t.dim() != 4
    {
        return Err(FlightError::TrajectoryDimension(t.dim()));
    }
    Ok(())
}

impl Flight {
    /// The flight core for the two-drone robot `model` with the two-drone controller of
    /// `params`, optional `trajectory` (over `q_x`) and configuration `cfg`. Allocates
    /// everything.
    pub fn new(
        model: Model,
        params: TwoDroneParams,
        trajectory: Option<Trajectory>,
        cfg: DaemonConfig,
    ) -> Result<Self, FlightError> {
        check(&model, trajectory.as_ref())?;
        let ctrl = TwoDrone::new(params, &model).map_err(FlightError::Controller)?;
        Self::with_controller(model, Box::new(ctrl), trajectory, cfg)
    }

    /// Like [`Flight::new`] with any controller tracking `q_x`
    /// ([`ReferenceSpace::TwoDroneJoints`]), e.g. the robot file's from
    /// `fpr_core::parse::controller`.
    pub fn with_controller(
        model: Model,
        ctrl: Box<dyn Controller>,
        trajectory: Option<Trajectory>,
        cfg: DaemonConfig,
    ) -> Result<Self, FlightError> {
        if ctrl.reference_space() != ReferenceSpace::TwoDroneJoints {
            return Err(FlightError::ReferenceSpace(ctrl.name()));
        }
        check(&model, trajectory.as_ref())?;
        let mode = if cfg.flight.assembly == "high" {
            AssemblyMode::Negative
        } else {
            AssemblyMode::Positive
        };
        // The EKF figures of the experiment set-up (EkfParams::default: §4.1.2's sensors).
        let ekf = EkfParams {
            gravity: model.gravity,
            ..EkfParams::default()
        };
        let (sigma_p, sigma_a) = (ekf.mocap_position_noise, ekf.mocap_attitude_noise);
        let mut estimator = ExperimentEstimator::new(&model, mode, ekf, 0.0).map_err(FlightError::Estimator)?;
        if cfg.flight.assembly_tracking != "fixed" {
            // The zone from the motion-capture figures the filters assume (conservative:
            // the filtered poses are less noisy than one sample).
            let zone = ContinuityParams::for_layout(estimator.robot().layout(), sigma_p, sigma_a);
            let tracking = if cfg.flight.assembly_tracking == "continuity" {
                ModeTracking::Continuity(zone)
            } else {
                ModeTracking::Inertia(zone)
            };
            estimator.set_tracking(tracking).map_err(FlightError::Estimator)?;
        }
        estimator
            .set_limits(HealthLimits {
                mocap_timeout: cfg.failsafe.mocap_timeout,
                ..HealthLimits::default()
            })
            .map_err(FlightError::Estimator)?;
        let limits: [(f64, f64); N] = core::array::from_fn(|i| {
            let r = &model.drones[i].rotors.params;
            (r.speed_min, r.speed_max)
        });
        let idle = core::array::from_fn(|i| RotorCommand::idle(&model.drones[i].rotors).omega);
        let observer = observer(&model, &cfg.observer)?;
        let l = cfg.limits.limits();
        Ok(Self {
            ctrl,
            data: Data::new(&model),
            est: estimator,
            machine: ModeMachine::new(ModeParams {
                hold_time: cfg.failsafe.hold_time,
            }),
            imu_check: Validator::new(l, N),
            mocap_check: Validator::new(l, N),
            dt: cfg.schedule.period,
            trajectory,
            traj_buf: [[0.0; 6]; 4],
            tick: 0,
            epoch_ns: None,
            imu_prev_ns: [None; N],
            imu_new: [false; N],
            imu_latest: None,
            bridged: false,
            bridged_to: None,
            ramp: None,
            hold: RefPoint::default(),
            track_t0: 0.0,
            stream: None,
            use_stream: false,
            stream_seq: None,
            ground_z: [0.0; 2],
            tilted_since: None,
            land: LandDetector::default(),
            land_params: cfg.flight.land_params(),
            weight: model.gravity.norm() * model.bodies.iter().map(|b| b.inertia.mass).sum::<f64>(),
            reference: RefPoint::default(),
            reference_time: 0.0,
            q_x: [f64::NAN; 4],
            q_ok: false,
            q: [0.0; 12],
            qd: [0.0; 12],
            commands: [[0.0; 4]; N],
            limits,
            idle,
            driver_lost: false,
            obs: Observations::default(),
            observer,
            changes: Changes::default(),
            status: DaemonStatus::default(),
            model,
            cfg,
        })
    }

    /// The robot model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Current mode.
    pub fn mode(&self) -> Mode {
        self.machine.mode()
    }

    /// Whether the daemon should exit (shutdown requested and disarmed).
    pub fn exit_requested(&self) -> bool {
        self.machine.exit_requested()
    }

    /// Daemon time, s.
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// Rotor commands of the last tick, rad/s.
    pub fn commands(&self) -> &[[f64; 4]; N] {
        &self.commands
    }

    /// `(seq, timestamp_ns)` of the newest accepted IMU sample.
    pub fn imu_latest(&self) -> Option<(u64, u64)> {
        self.imu_latest
    }

    /// The estimator.
    pub fn estimator(&self) -> &ExperimentEstimator {
        &self.est
    }

    /// Estimated `q`, `q̇` of the last tick (model order).
    pub fn q(&self) -> (&[f64], &[f64]) {
        let n = self.model.nq();
        (&self.q[..n], &self.qd[..n])
    }

    /// Reference of the last tick.
    pub fn reference(&self) -> &RefPoint {
        &self.reference
    }

    /// Estimated `q_x` of the last tick (NaN before the estimator is ready).
    pub fn q_x(&self) -> [f64; 4] {
        self.q_x
    }

    /// Mode changes since the last [`Flight::clear_changes`] (requests and ticks).
    pub fn changes(&self) -> &Changes {
        &self.changes
    }

    /// Forgets the mode changes (once they are logged).
    pub fn clear_changes(&mut self) {
        self.changes = Changes::default();
    }

    /// Whether every drone has an IMU sample newer than the last tick.
    pub fn imu_complete(&self) -> bool {
        self.imu_new.iter().all(|&b| b)
    }

    /// Forgets the sensor clock (a driver came back, maybe with a new clock): timestamps,
    /// estimator state. The next IMU sample starts the new clock.
    pub fn reattach(&mut self) {
        self.imu_check.reset();
        self.mocap_check.reset();
        self.epoch_ns = None;
        self.imu_prev_ns = [None; N];
        self.imu_new = [false; N];
        self.imu_latest = None;
        self.bridged = false;
        self.bridged_to = None;
        self.est.reset(0.0);
        self.status.driver_reattached += 1;
        self.driver_lost = false;
    }

    fn sensor_time(&self, ts: u64) -> f64 {
        match self.epoch_ns {
            Some(e) if ts >= e => (ts - e) as f64 * 1e-9,
            Some(e) => -((e - ts) as f64 * 1e-9),
            None => 0.0,
        }
    }

    /// An IMU sample stamped with a clock other than the daemon's (lock-step, simulated
    /// time): [`Flight::on_imu_at`] without the daemon clock.
    pub fn on_imu(&mut self, s: &ImuSample) -> bool {
        self.on_imu_at(s, None)
    }

    /// An IMU sample: validated, then the drone's filter predicts. Returns whether it was
    /// accepted. `now_ns`: the daemon's `CLOCK_MONOTONIC` at reception, ns, in real time
    /// (the driver stamps with that clock); `None` in lock-step ([`Validator::imu`]).
    pub fn on_imu_at(&mut self, s: &ImuSample, now_ns: Option<u64>) -> bool {
        // A driver back after a loss: in real time, once the gap was bridged (same
        // clock, the filters kept running on motion capture), the filters go on; else
        // its clock may be new, and everything restarts from it.
        if self.driver_lost && !(now_ns.is_some() && self.bridged) {
            self.reattach();
        }
        let Ok(accepted) = self.imu_check.imu(s, now_ns) else {
            return false;
        };
        let i = s.drone as usize;
        let epoch = *self.epoch_ns.get_or_insert(s.timestamp_ns);
        let prev = self.imu_prev_ns[i].unwrap_or(epoch);
        // A sample stamped inside a bridged span ([`Flight::bridge_imu_gap`]) does not
        // move the filter's clock back (its span was predicted already); a confirmed
        // clock jump does.
        self.imu_prev_ns[i] = Some(if accepted == Accepted::Resync {
            s.timestamp_ns
        } else {
            s.timestamp_ns.max(prev)
        });
        if s.timestamp_ns > prev {
            let dt = (s.timestamp_ns - prev) as f64 * 1e-9;
            let sample = est::ImuSample {
                gyro: Vector3::from(s.gyro_rad_s),
                accel: Vector3::from(s.accel_m_s2),
            };
            self.est.predict(i, &sample, dt);
        }
        self.imu_new[i] = true;
        if accepted == Accepted::Resync || self.imu_latest.is_none_or(|(_, t)| s.timestamp_ns > t) {
            self.imu_latest = Some((s.seq, s.timestamp_ns));
        }
        true
    }

    /// A motion-capture pose stamped with a clock other than the daemon's (lock-step):
    /// [`Flight::on_mocap_at`] without the daemon clock.
    pub fn on_mocap(&mut self, m: &MocapPose) -> bool {
        self.on_mocap_at(m, None)
    }

    /// A motion-capture pose: validated (against the IMU clock and, in real time, the
    /// daemon's `CLOCK_MONOTONIC` at reception `now_ns`), then the drone's filter
    /// corrects at the pose's time. Returns whether it was accepted.
    pub fn on_mocap_at(&mut self, m: &MocapPose, now_ns: Option<u64>) -> bool {
        let Some((_, now)) = self.imu_latest else {
            // No sensor clock yet: nothing to place the pose on.
            self.mocap_check.counters.rejected[messages::reject::STALE] += 1;
            return false;
        };
        let now = now.max(self.bridged_to.unwrap_or(0));
        if self.mocap_check.mocap(m, Some(now), now_ns).is_err() {
            return false;
        }
        let pose = est::PoseMeasurement {
            time: self.sensor_time(m.timestamp_ns),
            position: Vector3::from(m.position_m),
            rotation: quat_rotation(&m.orientation_xyzw),
        };
        if !self.est.correct(m.body as usize, &pose) {
            self.status.estimator_rejections += 1;
        }
        true
    }

    /// A pilot's request (applied at once). Returns whether it was accepted.
    pub fn on_request(&mut self, r: &ModeRequest) -> bool {
        let Some(req) = Request::from_u32(r.request).filter(|_| r.reserved == 0) else {
            self.status.rejected_requests += 1;
            return false;
        };
        let now = self.time();
        match self.machine.request(req, now, &self.obs) {
            Ok(Some(t)) => {
                self.enter(t, now);
                self.changes.push(t);
                true
            }
            Ok(None) => true,
            Err(_) => {
                self.status.rejected_requests += 1;
                false
            }
        }
    }

    /// A setpoint or trajectory selection from one publisher (source 0). Returns whether
    /// it was accepted.
    pub fn on_setpoint(&mut self, s: &Setpoint) -> bool {
        self.on_setpoint_from(s, 0)
    }

    /// A setpoint or trajectory selection from the publisher `source` (an iceoryx2
    /// publisher id). Its `seq` must exceed that of the last accepted setpoint if that one
    /// came from the same publisher; a setpoint from another publisher (a restarted pilot)
    /// starts a new sequence, so one forged `seq = u64::MAX` cannot lock a pilot out.
    /// Returns whether it was accepted.
    pub fn on_setpoint_from(&mut self, s: &Setpoint, source: u128) -> bool {
        let fresh = self.stream_seq.is_none_or(|(src, q)| src != source || s.seq > q);
        let ok = match SetpointKind::from_u32(s.kind) {
            _ if !fresh || s.reserved != 0 => false,
            Some(SetpointKind::Stream) => {
                let vals = s.q_x_m.iter().chain(&s.qd_x_m_s).chain(&s.qdd_x_m_s2);
                // Plausible references only: positions within the divergence distance,
                // velocities within the divergence speed, accelerations within the IMU's
                // plausibility bound (a 1e300 m/s² feed-forward is garbage, not a command).
                if vals.clone().all(|v| v.is_finite())
                    && s.q_x_m.iter().all(|v| v.abs() < self.cfg.failsafe.max_distance)
                    && s.qd_x_m_s.iter().all(|v| v.abs() <= self.cfg.failsafe.max_speed)
                    && s.qdd_x_m_s2.iter().all(|v| v.abs() <= self.cfg.limits.accel_max)
                {
                    self.stream = Some((
                        RefPoint {
                            q: s.q_x_m,
                            qd: s.qd_x_m_s,
                            qdd: s.qdd_x_m_s2,
                        },
                        self.time(),
                    ));
                    self.use_stream = true;
                    true
                } else {
                    false
                }
            }
            // Selecting the trajectory is allowed before tracking starts.
            Some(SetpointKind::Trajectory)
                if self.trajectory.is_some() && matches!(self.mode(), Mode::Disarmed | Mode::Armed | Mode::TakeOff) =>
            {
                self.use_stream = false;
                self.stream = None;
                true
            }
            Some(SetpointKind::Trajectory) => false,
            None => false,
        };
        if ok {
            self.stream_seq = Some((source, s.seq));
        } else {
            self.status.rejected_requests += 1;
        }
        ok
    }

    fn traj_point(&mut self, t: f64) -> Option<RefPoint> {
        let tr = self.trajectory.as_ref()?;
        tr.eval(t, &mut self.traj_buf);
        let mut p = RefPoint::default();
        for k in 0..4 {
            p.q[k] = self.traj_buf[k][0];
            p.qd[k] = self.traj_buf[k][1];
            p.qdd[k] = self.traj_buf[k][2];
        }
        Some(p)
    }

    fn start_target(&mut self) -> [f64; 4] {
        if self.use_stream
            && let Some((p, _)) = self.stream
        {
            return p.q;
        }
        if let Some(p) = self.traj_point(0.0) {
            return p.q;
        }
        let mut t = self.q_x;
        t[1] += 0.5;
        t[3] += 0.5;
        t
    }

    /// Sets up the reference of a mode being entered at `now`.
    fn enter(&mut self, t: Transition, now: f64) {
        let f = &self.cfg.flight;
        match t.to {
            Mode::TakeOff => {
                let from = self.q_x;
                self.ground_z = [f.ground_z.unwrap_or(from[1]), f.ground_z.unwrap_or(from[3])];
                let (speed, min) = (f.takeoff_speed, f.takeoff_min_time);
                let to = self.start_target();
                self.ramp = Some(Ramp::new(from, to, now, speed, min));
                self.ctrl.reset();
            }
            Mode::Tracking => {
                if t.from == Mode::TakeOff {
                    self.track_t0 = now;
                }
            }
            Mode::Hold => {
                self.hold = RefPoint::still(self.reference.q);
            }
            Mode::Landing => {
                let from = self.reference.q;
                let to = [from[0], self.ground_z[0], from[2], self.ground_z[1]];
                self.ramp = Some(Ramp::new(from, to, now, f.landing_speed, f.landing_min_time));
                self.land.reset();
            }
            Mode::Disarmed | Mode::Armed => {
                self.ramp = None;
            }
        }
    }

    /// Whether a drone's estimated tilt (the angle of its thrust axis `z_d` from the
    /// vertical, from its EKF's attitude) has been beyond `failsafe.max_tilt` for
    /// `failsafe.tilt_time` at `now`. A non-finite attitude counts as not tilted (the
    /// divergence failsafe owns it).
    fn tilted(&mut self, now: f64, initialized: bool) -> bool {
        let f = &self.cfg.failsafe;
        let beyond = initialized
            && (0..N).any(|i| {
                let c = self.est.ekf(i).rotation()[(2, 2)];
                c.is_finite() && c.clamp(-1.0, 1.0).acos() > f.max_tilt
            });
        if !beyond {
            self.tilted_since = None;
            return false;
        }
        let since = *self.tilted_since.get_or_insert(now);
        now - since >= f.tilt_time
    }

    /// The landing's reference at `now`: the ramp down to the ground height, then on down
    /// at the creep rate ([`LandDetector::creep`]); from ground contact on, the horizontal
    /// coordinates follow the estimate (no horizontal correction on the stands).
    fn landing_reference(&self, now: f64) -> RefPoint {
        let Some(r) = self.ramp else {
            return self.reference;
        };
        let mut p = r.eval(now);
        if now >= r.end() {
            let (d, rate, acc) = LandDetector::creep(&self.land_params, r.end(), now);
            for k in [1, 3] {
                p.q[k] -= d;
                p.qd[k] = -rate;
                p.qdd[k] = -acc;
            }
        }
        if self.land.state() != LandState::Airborne && self.q_x.iter().all(|v| v.is_finite()) {
            for k in [0, 2] {
                p.q[k] = self.q_x[k];
                p.qd[k] = 0.0;
                p.qdd[k] = 0.0;
            }
        }
        p
    }

    /// One tick of the land detector on this tick's estimate and the thrust commanded at
    /// the previous tick; whether the landing is over (landed, or timed out).
    fn land_update(&mut self, now: f64, ramp_end: Option<f64>) -> bool {
        let (mut vz, mut vh, mut finite) = (0.0f64, 0.0f64, self.q_ok);
        for i in 0..N {
            let v = self.est.ekf(i).velocity();
            finite &= v.iter().all(|x| x.is_finite());
            vz = vz.max(v[2].abs());
            vh = vh.max(v.xy().norm());
        }
        if !finite {
            // A non-finite or missing estimate fails every condition of the detector.
            (vz, vh) = (f64::NAN, f64::NAN);
        }
        let thrust: f64 = (0..N)
            .map(|i| {
                let k_t = self.model.drones[i].rotors.params.k_t;
                self.commands[i].iter().map(|w| k_t * w * w).sum::<f64>()
            })
            .sum();
        let input = LandInput {
            t: now,
            descended: ramp_end.is_some_and(|e| now >= e),
            descended_at: ramp_end.unwrap_or(now),
            vertical_speed: vz,
            horizontal_speed: vh,
            thrust_ratio: thrust / self.weight,
        };
        self.land.update(&self.land_params, &input);
        self.land.done()
    }

    /// The land detector of the current (or last) landing.
    pub fn land_detector(&self) -> &LandDetector {
        &self.land
    }

    fn joint_points(&mut self) -> Option<[f64; 4]> {
        let n = self.model.nq();
        kinematics::forward_kinematics(&self.model, &mut self.data, &self.q[..n]).ok()?;
        let mut out = [0.0; 4];
        for i in 0..N {
            let d = &self.model.drones[i];
            let o = kinematics::body_point(&self.data, d.joint_body, &d.joint_point);
            out[2 * i] = o[1];
            out[2 * i + 1] = o[2];
        }
        out.iter().all(|v| v.is_finite()).then_some(out)
    }

    /// Real time only: bridges a gap in a drone's IMU stream. When the newest sample of a
    /// drone is more than [`BRIDGE_AFTER`] periods older than `now_ns` (the daemon's
    /// `CLOCK_MONOTONIC`, the clock the driver stamps with), its filter predicts one
    /// period at a time without a sample (`Ekf::predict_held`: the recent samples' average
    /// held, its error estimated in the bias states), up to [`BRIDGE_AFTER`] − 1 periods
    /// behind `now_ns`, and the clock that motion capture is checked against moves with
    /// it (not [`Flight::imu_latest`], the newest genuine sample):
    /// the poses keep correcting the filter (a motion-capture filter with a random-walk
    /// input), so the estimate stays on the robot while the driver-lost failsafe holds
    /// and lands. Without it, a lost IMU froze the estimate: after a 0.5 s gap the
    /// landing flipped the robot (2.9 rad, 9 m/s). Samples that arrive later stamped
    /// inside the bridged span are accepted but not re-integrated (their span was
    /// predicted with the held sample). At most [`BRIDGE_MAX_STEPS`] periods per call,
    /// to bound the tick; each bridged tick is counted in
    /// [`DaemonStatus::imu_missed_ticks`] as before. Lock-step has no gaps (it waits for
    /// the samples): do not call it there.
    pub fn bridge_imu_gap(&mut self, now_ns: u64) {
        let period = (self.dt * 1e9).round() as u64;
        if period == 0 {
            return;
        }
        let mut newest = None;
        for i in 0..N {
            let Some(mut prev) = self.imu_prev_ns[i] else {
                continue;
            };
            if now_ns <= prev + BRIDGE_AFTER * period {
                continue;
            }
            let target = now_ns - (BRIDGE_AFTER - 1) * period;
            let mut steps = 0;
            while prev + period <= target && steps < BRIDGE_MAX_STEPS {
                self.est.predict_held(i, self.dt);
                prev += period;
                steps += 1;
            }
            self.imu_prev_ns[i] = Some(prev);
            newest = newest.max(Some(prev));
            self.bridged = true;
        }
        self.bridged_to = self.bridged_to.max(newest);
    }

    /// One tick. `driver_lost`: the driver is gone (node dead or no IMU within the
    /// timeout); `shutdown`: SIGINT/SIGTERM received. Commands in [`Flight::commands`],
    /// status in [`Flight::status`], mode changes in [`Flight::changes`].
    pub fn tick(&mut self, driver_lost: bool, shutdown: bool) {
        self.tick += 1;
        let now = self.time();
        if driver_lost && !self.driver_lost {
            // Samples from before the loss must not block the returning driver.
            self.imu_check.reset();
            self.mocap_check.reset();
        }
        if !driver_lost {
            self.bridged = false;
        }
        self.driver_lost = driver_lost;
        let had_imu = self.imu_complete();
        self.imu_new = [false; N];
        if !had_imu {
            self.status.imu_missed_ticks += 1;
        }
        // Estimate.
        let n = self.model.nq();
        let initialized = (0..N).all(|i| self.est.ekf(i).status().initialized);
        self.q_ok = false;
        if initialized && let Ok((q, qd)) = self.est.update(&self.model) {
            self.q[..n].copy_from_slice(q);
            self.qd[..n].copy_from_slice(qd);
            self.q_ok = true;
        }
        let h = *self.est.health();
        let mut diverged = initialized && (h.diverged || h.geometry_failed || !self.q_ok);
        if self.q_ok {
            let far = (0..N).any(|i| {
                let e = self.est.ekf(i);
                e.position().norm() > self.cfg.failsafe.max_distance
                    || e.velocity().norm() > self.cfg.failsafe.max_speed
            });
            diverged |= far || self.q[..n].iter().chain(&self.qd[..n]).any(|v| !v.is_finite());
            match self.joint_points() {
                Some(qx) => self.q_x = qx,
                None => diverged = true,
            }
        }
        let ramp_end = self.ramp.map(|r| r.end());
        let tilted = self.tilted(now, initialized);
        self.obs = Observations {
            tilted,
            estimator_ready: initialized && self.q_ok && h.ok(),
            estimator_diverged: diverged,
            mocap_stale: !initialized || h.stale,
            driver_lost,
            shutdown,
            setpoint_lost: self.use_stream
                && self
                    .stream
                    .is_none_or(|(_, t)| now - t > self.cfg.failsafe.setpoint_timeout),
            takeoff_done: self.mode() == Mode::TakeOff && ramp_end.is_some_and(|e| now >= e),
            trajectory_done: self.mode() == Mode::Tracking
                && !self.use_stream
                && self
                    .trajectory
                    .as_ref()
                    .is_some_and(|t| now - self.track_t0 >= t.span().1),
            landing_done: self.mode() == Mode::Landing && self.land_update(now, ramp_end),
        };
        if let Some(t) = self.machine.update(now, &self.obs) {
            self.enter(t, now);
            self.changes.push(t);
        }
        // Reference of the mode.
        let mode = self.mode();
        self.reference = match mode {
            Mode::TakeOff => {
                self.reference_time = now - self.machine.entered();
                self.ramp.map(|r| r.eval(now)).unwrap_or(self.reference)
            }
            Mode::Landing => {
                self.reference_time = now - self.machine.entered();
                self.landing_reference(now)
            }
            Mode::Tracking => {
                if self.use_stream {
                    self.reference_time = now - self.track_t0;
                    self.stream.map(|(p, _)| p).unwrap_or(self.hold)
                } else {
                    let t = now - self.track_t0;
                    self.reference_time = t;
                    match self.traj_point(t) {
                        Some(p) => p,
                        None => RefPoint::still(self.ramp.map(|r| r.target()).unwrap_or(self.reference.q)),
                    }
                }
            }
            Mode::Hold => self.hold,
            Mode::Disarmed | Mode::Armed => {
                self.reference_time = 0.0;
                RefPoint::still(self.q_x)
            }
        };
        // Control.
        let mut flags = 0u32;
        match mode {
            Mode::Disarmed => self.commands = [[0.0; 4]; N],
            Mode::Armed => self.commands = self.idle,
            _ => {
                let reference = Reference::new(&self.reference.q, &self.reference.qd, &self.reference.qdd);
                let estimate = Estimate {
                    q: &self.q[..n],
                    qd: &self.qd[..n],
                    eta: &[],
                    eta_dot: &[],
                };
                let fl = self.ctrl.step(&self.model, &reference, &estimate, self.dt);
                for (bit, b) in [
                    fl.invalid_input,
                    fl.setpoint_clamped,
                    fl.vertical_thrust_clamped,
                    fl.rotor_saturated,
                    fl.near_singular,
                ]
                .into_iter()
                .enumerate()
                {
                    if b {
                        flags |= 1 << bit;
                    }
                }
                for i in 0..N {
                    let (lo, hi) = self.limits[i];
                    for j in 0..4 {
                        let w = self.ctrl.rotors().get(i).map_or(f64::NAN, |r| r.omega[j]);
                        self.commands[i][j] = if w.is_finite() { w.clamp(lo, hi) } else { lo };
                    }
                }
            }
        }
        // Status.
        let sensor_now = self.imu_latest.map_or(0.0, |(_, t)| self.sensor_time(t));
        let s = &mut self.status;
        s.seq = self.tick;
        s.time_s = now;
        s.sensor_time_s = sensor_now;
        s.mode = mode as u32;
        s.failsafe = self.machine.failsafe();
        s.estimator = u32::from(initialized)
            | (u32::from(self.q_ok) << 1)
            | (u32::from(!self.obs.mocap_stale) << 2)
            | (u32::from(!driver_lost) << 3);
        s.controller = flags;
        s.reference_time_s = self.reference_time;
        s.q_x_m = self.q_x;
        s.reference_q_x_m = self.reference.q;
        s.assembly = match self.est.mode() {
            AssemblyMode::Positive => 1,
            AssemblyMode::Negative => -1,
        };
        s.mode_switches = self.est.health().mode_switches;
        self.sync_counters();
    }

    /// The external-wrench observer's tick (`[observer]`; nothing when off), after
    /// [`Flight::tick`]: the estimate of this tick with the wrenches commanded at the last
    /// one, then this tick's commands for the next. The daemon runs it with the deferred
    /// work, after the commands are out (off the critical path). Its figures go into
    /// [`Flight::status`] (`external_*`, `observer*`). While the robot's coordinates are
    /// not estimated the observer is reset (it initialises again on the next estimate). No
    /// allocation, no panic.
    pub fn observe(&mut self) {
        use messages::observer as bit;
        let Some(o) = &mut self.observer else {
            return;
        };
        let n = self.model.nq();
        let s = &mut self.status;
        s.observer = bit::RUNNING;
        s.external_len = o.params.coordinates(&self.model) as u32;
        if !self.q_ok {
            o.reset();
            s.external_tau = [0.0; 12];
            s.external_force_n = [0.0; 3];
            s.external_moment_nm = [0.0; 3];
            return;
        }
        let accepted = o.step(&self.model, &self.q[..n], &self.qd[..n], &[], &self.commands, self.dt);
        s.observer_refused = o.refused;
        let tau = o.external();
        s.external_tau = [0.0; 12];
        s.external_tau[..tau.len()].copy_from_slice(tau);
        if accepted {
            s.observer |= bit::VALID;
        }
        match o.at_point {
            Some(w) => {
                s.observer |= bit::POINT;
                s.external_force_n = w.force.into();
                s.external_moment_nm = w.moment.into();
            }
            None => {
                s.external_force_n = [0.0; 3];
                s.external_moment_nm = [0.0; 3];
            }
        }
    }

    /// Copies the validators' sample counters into [`Flight::status`] (`accepted_*`,
    /// `rejected_*`). [`Flight::tick`] does it; the daemon calls it again just before it
    /// publishes the status, after the tick's deferred input (motion capture, requests,
    /// setpoints), so the published status counts every sample received up to then.
    pub fn sync_counters(&mut self) {
        let s = &mut self.status;
        s.accepted_imu = self.imu_check.counters.accepted;
        s.accepted_mocap = self.mocap_check.counters.accepted;
        s.rejected_imu = self.imu_check.counters.rejected;
        s.rejected_mocap = self.mocap_check.counters.rejected;
    }
}

/// Sizes of the fixed arrays, for checks.
pub const _ASSERT: () = assert!(N <= MAX_DRONES);
