//! The experiment's estimation pipeline (§4.1.2, annex B.2) for the two-drone robot:
//! one [`Ekf`] per drone (IMU prediction at 1 kHz, motion-capture correction at 250 Hz)
//! and the robot's joint coordinates `q`, `q̇` from the two drone estimates
//! ([`TwoDroneEstimator`]), with the health figures a flight process needs to decide on
//! a failsafe.
//!
//! A tick, in this order: [`ExperimentEstimator::predict`] for each drone with its IMU
//! sample, [`ExperimentEstimator::correct`] with each motion-capture pose delivered
//! since the last tick (in time order, stamped with the time the pose was true, on the
//! filters' clock), then [`ExperimentEstimator::update`] → `(q, q̇)` for the controller.
//!
//! Clock: every filter's clock starts at the `time` given to [`ExperimentEstimator::new`]
//! (or [`ExperimentEstimator::reset`]) and advances by the `dt` of each prediction; the
//! poses' time stamps must be on that clock.
//!
//! Nothing here allocates or panics after [`ExperimentEstimator::new`].

use super::assembly::ModeTracking;
use super::ekf::{Ekf, EkfParams, EkfParamsError, ImuSample, PoseMeasurement};
use super::two_drone::{DroneEstimate, TwoDroneEstimateError, TwoDroneEstimator};
use crate::model::Model;
use crate::two_drone::AssemblyMode;
use nalgebra::{Matrix3, Vector3};

/// Why the pipeline could not be built.
#[derive(Debug, Clone, PartialEq)]
pub enum ExperimentEstimatorError {
    /// The filter parameters were refused.
    Params(EkfParamsError),
    /// The robot is not a two-drone robot of §3.2 (see [`TwoDroneEstimator::new`]).
    Robot(TwoDroneEstimateError),
    /// A health threshold is not positive and finite (names which).
    BadThreshold(&'static str),
    /// The [`ModeTracking::Continuity`] or [`ModeTracking::Inertia`] zone (rad) is not in `(0, π/2)`.
    BadTrackingZone(f64),
}

impl core::fmt::Display for ExperimentEstimatorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Params(e) => write!(f, "EKF parameters: {e}"),
            Self::Robot(e) => write!(f, "robot: {e}"),
            Self::BadThreshold(n) => write!(f, "health threshold `{n}` must be positive and finite"),
            Self::BadTrackingZone(z) => write!(f, "assembly-mode tracking: zone = {z} rad, expected in (0, π/2)"),
        }
    }
}

impl core::error::Error for ExperimentEstimatorError {}

/// Health thresholds of [`ExperimentEstimator::health`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthLimits {
    /// A drone whose last applied motion-capture pose is older than this is *stale*, s
    /// (default 0.1: 25 periods at 250 Hz).
    pub mocap_timeout: f64,
    /// A filter whose position standard deviation (square root of the largest diagonal
    /// entry of the position block of `P`) exceeds this has *diverged*, m (default 0.05).
    pub max_position_std: f64,
}

impl Default for HealthLimits {
    fn default() -> Self {
        Self {
            mocap_timeout: 0.1,
            max_position_std: 0.05,
        }
    }
}

/// Health of the pipeline after the last [`ExperimentEstimator::update`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorHealth {
    /// Both filters have a state.
    pub initialized: bool,
    /// Age of each drone's last applied pose (filter clock minus the pose's time), s;
    /// infinite before the first.
    pub mocap_age: [f64; 2],
    /// Some drone's motion capture is older than [`HealthLimits::mocap_timeout`].
    pub stale: bool,
    /// Position standard deviation of each filter, m.
    pub position_std: [f64; 2],
    /// Some filter is non-finite or beyond [`HealthLimits::max_position_std`].
    pub diverged: bool,
    /// `q` could not be computed (no geometric solution, e.g. inconsistent drone poses).
    pub geometry_failed: bool,
    /// `q̇` could not be computed (parallel singularity): the last `q̇` was kept.
    pub rates_singular: bool,
    /// Number of [`ExperimentEstimator::update`] calls that failed to give `q`.
    pub geometry_failures: u64,
    /// Assembly-mode changes made by the tracking ([`ExperimentEstimator::set_tracking`]).
    pub mode_switches: u64,
}

impl EstimatorHealth {
    /// Whether the estimate can be flown on: initialised, fresh, converged, `q` valid.
    pub fn ok(&self) -> bool {
        self.initialized && !self.stale && !self.diverged && !self.geometry_failed
    }
}

/// Two EKFs and the robot-coordinate estimator (see the [module documentation](self)).
#[derive(Debug, Clone)]
pub struct ExperimentEstimator {
    ekf: [Ekf; 2],
    robot: TwoDroneEstimator,
    limits: HealthLimits,
    last_pose_time: [f64; 2],
    health: EstimatorHealth,
}

impl ExperimentEstimator {
    /// For the two-drone `model` in assembly `mode`, both filters with `params`, clocks
    /// starting at `time` (s), default [`HealthLimits`]. Allocates every workspace.
    pub fn new(
        model: &Model,
        mode: AssemblyMode,
        params: EkfParams,
        time: f64,
    ) -> Result<Self, ExperimentEstimatorError> {
        let robot = TwoDroneEstimator::new(model, mode).map_err(ExperimentEstimatorError::Robot)?;
        let mut a = Ekf::new(params.clone()).map_err(ExperimentEstimatorError::Params)?;
        let mut b = Ekf::new(params).map_err(ExperimentEstimatorError::Params)?;
        a.reset(time);
        b.reset(time);
        Ok(Self {
            ekf: [a, b],
            robot,
            limits: HealthLimits::default(),
            last_pose_time: [f64::NEG_INFINITY; 2],
            health: EstimatorHealth {
                mocap_age: [f64::INFINITY; 2],
                ..Default::default()
            },
        })
    }

    /// Replaces the health thresholds (each positive and finite).
    pub fn set_limits(&mut self, limits: HealthLimits) -> Result<(), ExperimentEstimatorError> {
        if !(limits.mocap_timeout.is_finite() && limits.mocap_timeout > 0.0) {
            return Err(ExperimentEstimatorError::BadThreshold("mocap_timeout"));
        }
        if !(limits.max_position_std.is_finite() && limits.max_position_std > 0.0) {
            return Err(ExperimentEstimatorError::BadThreshold("max_position_std"));
        }
        self.limits = limits;
        Ok(())
    }

    /// How the assembly mode is chosen at each [`ExperimentEstimator::update`]
    /// ([`ModeTracking::Fixed`] unless set; see [`super::assembly`]). Refuses
    /// a continuity zone outside `(0, π/2)` rad.
    pub fn set_tracking(&mut self, tracking: ModeTracking) -> Result<(), ExperimentEstimatorError> {
        if let ModeTracking::Continuity(p) | ModeTracking::Inertia(p) = tracking
            && !p.is_valid()
        {
            return Err(ExperimentEstimatorError::BadTrackingZone(p.zone));
        }
        self.robot.set_tracking(tracking);
        Ok(())
    }

    /// How the assembly mode is chosen.
    pub fn tracking(&self) -> ModeTracking {
        self.robot.tracking()
    }

    /// The assembly mode in use.
    pub fn mode(&self) -> AssemblyMode {
        self.robot.mode()
    }

    /// Health thresholds.
    pub fn limits(&self) -> &HealthLimits {
        &self.limits
    }

    /// Forgets both filters' states; clocks restart at `time` (s).
    pub fn reset(&mut self, time: f64) {
        for e in &mut self.ekf {
            e.reset(time);
        }
        self.last_pose_time = [f64::NEG_INFINITY; 2];
        self.robot.reset_tracking();
        self.health = EstimatorHealth {
            mocap_age: [f64::INFINITY; 2],
            mode_switches: self.robot.switches(),
            ..Default::default()
        };
    }

    /// Sets drone `i`'s filter state (rotor-frame origin m `F_o`, `ᵒR_d`, velocity m/s
    /// `F_o`) at the current filter time. Out-of-range `i` is ignored (debug assertion).
    pub fn initialize(&mut self, i: usize, position: &Vector3<f64>, rotation: &Matrix3<f64>, velocity: &Vector3<f64>) {
        debug_assert!(i < 2, "drone index {i}");
        if let Some(e) = self.ekf.get_mut(i) {
            e.initialize(position, rotation, velocity);
            self.last_pose_time[i] = e.time();
        }
    }

    /// Prediction of drone `i`'s filter over `dt` seconds with its IMU sample (`F_d`).
    pub fn predict(&mut self, i: usize, imu: &ImuSample, dt: f64) {
        debug_assert!(i < 2, "drone index {i}");
        if let Some(e) = self.ekf.get_mut(i) {
            e.predict(imu, dt);
        }
    }

    /// Prediction of drone `i`'s filter over `dt` seconds without an IMU sample (the
    /// sample missed; [`Ekf::predict_held`]).
    pub fn predict_held(&mut self, i: usize, dt: f64) {
        debug_assert!(i < 2, "drone index {i}");
        if let Some(e) = self.ekf.get_mut(i) {
            e.predict_held(dt);
        }
    }

    /// Correction of drone `i`'s filter with a motion-capture pose of its rotor frame.
    /// Returns whether it was applied (see [`Ekf::correct`] for the refusals).
    pub fn correct(&mut self, i: usize, pose: &PoseMeasurement) -> bool {
        debug_assert!(i < 2, "drone index {i}");
        let Some(e) = self.ekf.get_mut(i) else {
            return false;
        };
        let applied = e.correct(pose);
        if applied && pose.time > self.last_pose_time[i] {
            self.last_pose_time[i] = pose.time;
        }
        applied
    }

    /// The robot's coordinates from the current drone estimates: `(q, q̇)` in the model's
    /// order (m, rad; m/s, rad/s), in the assembly mode the tracking selects
    /// ([`ExperimentEstimator::set_tracking`]), and the [`ExperimentEstimator::health`] updated. On a
    /// geometric failure the error is returned and the last `q`, `q̇` stay available
    /// through [`ExperimentEstimator::q`] and [`ExperimentEstimator::qd`]. A singular `q̇`
    /// (parallel singularity) is not an error: `q` is new, `q̇` the last one, and
    /// [`EstimatorHealth::rates_singular`] is set.
    pub fn update(&mut self, model: &Model) -> Result<(&[f64], &[f64]), TwoDroneEstimateError> {
        let h = &mut self.health;
        h.initialized = self.ekf.iter().all(|e| e.status().initialized);
        h.stale = false;
        h.diverged = false;
        for (i, e) in self.ekf.iter().enumerate() {
            h.mocap_age[i] = e.time() - self.last_pose_time[i];
            h.stale |= !(h.mocap_age[i] <= self.limits.mocap_timeout);
            let p = e.covariance();
            let var = p[(0, 0)].max(p[(1, 1)]).max(p[(2, 2)]);
            h.position_std[i] = crate::fmath::sqrt(var);
            let finite = e.position().iter().chain(e.velocity().iter()).all(|v| v.is_finite());
            h.diverged |= !finite || !(h.position_std[i] <= self.limits.max_position_std);
        }
        let d1 = DroneEstimate::from_ekf(&self.ekf[0]);
        let d2 = DroneEstimate::from_ekf(&self.ekf[1]);
        h.geometry_failed = false;
        h.rates_singular = false;
        let time = self.ekf[0].time();
        let r = self.robot.update_at(model, time, &d1, &d2).map(|_| ());
        h.mode_switches = self.robot.switches();
        match r {
            Ok(()) => {}
            Err(TwoDroneEstimateError::Singular) => h.rates_singular = true,
            Err(e) => {
                h.geometry_failed = true;
                h.geometry_failures += 1;
                return Err(e);
            }
        }
        Ok((self.robot.q(), self.robot.qd()))
    }

    /// Last `q` (model order), m and rad.
    pub fn q(&self) -> &[f64] {
        self.robot.q()
    }
    /// Last `q̇` (model order), m/s and rad/s.
    pub fn qd(&self) -> &[f64] {
        self.robot.qd()
    }
    /// Drone `i`'s filter (`i` < 2; panics otherwise — not for the control tick).
    pub fn ekf(&self, i: usize) -> &Ekf {
        &self.ekf[i]
    }
    /// The robot-coordinate estimator (assembly mode, layout).
    pub fn robot(&self) -> &TwoDroneEstimator {
        &self.robot
    }
    /// Changes the assembly mode (after a planned singularity crossing).
    pub fn set_mode(&mut self, mode: AssemblyMode) {
        self.robot.set_mode(mode);
    }
    /// Health after the last [`ExperimentEstimator::update`].
    pub fn health(&self) -> &EstimatorHealth {
        &self.health
    }
}
