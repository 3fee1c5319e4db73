//! `fpr identify`: one drone's dynamic parameters from a flight log (thesis §4.2,
//! E4.9–E4.25, tables T4.1–T4.4).
//!
//! The log is an MCAP file written by `fpr fly` with `[log] sensors = true`
//! ([`crate::log`]): [`COMMANDS_TOPIC`] (rotor commands at every tick),
//! [`MOCAP_TOPIC`] (motion-capture poses, 250 Hz) and [`IMU_TOPIC`] (1 kHz).
//!
//! # Pipeline
//! 1. **Rotor speeds.** By default the speeds the rotors turned at (`<drone>_omega_j`,
//!    what the Pelican's motor controllers report, §4.2.5), after the actuators' delay
//!    and lag; `--rotors command` uses the commands instead: measured on
//!    pelican_identification, the 50 ms lag and the commands' chattering then bias
//!    `k_t` by −8.7 % (E[ω_c²] > E[ω²] once the lag has smoothed the chatter).
//! 2. **Alignment.** Each motion sample at time `τ` takes the rotor speeds of one row of
//!    the commands (a zero-order hold: the commands are stamped at their tick and act
//!    until the next, [`HoldAt`]): an IMU sample (stamped at the end of the step it
//!    measures) the row stamped `< τ`; a pose (stamped at the instant it was true, its
//!    acceleration by central differences at `τ`) the row in force at `τ`, stamped `≤ τ`.
//!    Samples before the first command are dropped.
//!    Rows are checked as read: a non-finite value or a timestamp out of order is an
//!    error naming the topic, the row and the field.
//! 3. **Samples** by [`flight_data::drone_from_mocap`] (zero-phase Butterworth at
//!    [`MOCAP_CUTOFF_HZ`] + central differences, twice) or
//!    [`flight_data::drone_from_imu`] (specific force, gyro with the bias measured over
//!    the first [`IdentifyOptions::rest`] seconds — the hover before the excitation:
//!    these logs have no ground phase — filtered derivative of `ω`), then E4.10
//!    ([`drone::drone_system`], mass from the robot file). The filtered `ω²` ring below
//!    zero after a command drops to the idle speed: clamped to 0.
//!    **Accelerometer bias** (IMU route, ours: E4.9 has no bias term, and the hover
//!    that starts these logs cannot calibrate it — at rest in hover `b_z` and `k_t` are
//!    one unknown): by default ([`AccelBias::Estimate`]) the constant bias `b` (`F_d`)
//!    is estimated from the three force rows with three more unknowns
//!    ([`accel_bias_estimate`]: OLS on `k_t, MX, MY, MZ, b`, decimated as step 4) and
//!    subtracted from the specific force before E4.10 — which corrects the moment rows
//!    too, where it enters as `ms × b`. Measured on pelican_identification (seed 41,
//!    the log's sensors draw `b = [−0.138, 0.077, −0.615]` m/s²), errors `v / truth − 1`
//!    of k_t, MY, MZ, XX, YY (MX not identified without the correction): without it (`--accel-bias
//!    none`) −5.60, +7.70, +1.06, −2.34, −0.76 % — `b_z` read as thrust (k_t ≈
//!    `b_z / g` low) and `MZ b_y` in the roll moment read as `MY g`; with the true `b`
//!    subtracted +0.09, +0.64, −0.19, −0.04, +0.02 % (MX +2.83 %); with `b` estimated
//!    (`[−0.135, 0.075, −0.627] ± [0.004, 0.004, 0.020]`) +0.20, +0.68, −0.18, −0.01,
//!    +0.09 % (MX +1.86 %). The σ of the parameters (step 7) include the estimated
//!    bias's uncertainty, propagated to first order: `b_z` is separated from `k_t` by
//!    the variation of the total thrust only, σ(b_z) / g ≈ 0.2 % on `k_t` (k_t's σ
//!    0.06 % → 0.18 %; the error +0.20 % was 3.3 σ, now 1.1 σ).
//! 4. **Parallel decimation** of every column, direction block by block
//!    ([`flight_data::decimate_system`]): zero-phase 4th-order low-pass at 4 Hz,
//!    decimated to 10 Hz (the settings of the identification tests of fpr-core: rows
//!    nearly uncorrelated, as TLS's σ assume).
//! 5. **Structure** of the data regressor: columns that are zero (not excited) or
//!    linear combinations of others ([`base::base_parameters`] on the column-normalised
//!    regressor, relative tolerance 1e-6) are reported "not excited" / "grouped".
//! 6. **Essential parameters** (§4.2.4, [`estimation::essential_parameters`], TLS,
//!    `r_σ` = [`IdentifyOptions::r_sigma`], default [`R_SIGMA`]) among the independent
//!    columns; the removed ones are "not identifiable" (T4.1's "-"), and so is any parameter left
//!    with `%σ` above [`MAX_SIGMA_PCT`] (worst first). Excitation check: `k_t` and at
//!    least one inertia must be kept (a still hover gives `k_t` and the static first
//!    moments only), and the condition number of the kept columns weighted by their
//!    estimates (each parameter's term in the wrench) must stay below
//!    [`IdentifyOptions::max_condition`], or the log is refused
//!    ([`IdentifyError::TooLittleExcitation`]).
//! 7. **Estimate** on the kept columns, the unknowns not kept at the robot file's
//!    values (departure from §4.2.4, which zeroes them: with ZZ = 0 the gyroscopic
//!    terms of the roll and pitch rows biased MY by +5.75 %, at the file's ZZ +1.7 %):
//!    TLS (E4.14–E4.22), WTLS (E4.24) or the physically consistent least squares (the
//!    pseudo-inertia LMI; clarabel, [`consistent_ls_clarabel`], by default, or ADMM,
//!    [`consistent::consistent_ls`], `--solver admm`; σ are then TLS's on the same
//!    columns). Every method reports the smallest eigenvalue of the pseudo-inertia of
//!    the TLS set and of its own.
//! 8. **Residuals** per direction F_x … m_z (RMS of `A x − b` and its ratio to the RMS
//!    rotor effort `D_k k`, T4.1), the same on a second log (`--validate`, T4.4), and
//!    the sliding-window `k_t` (`--window`, [`windowed::windowed`] with TLS on all
//!    eleven unknowns), and the rows themselves ([`Series`]: per direction, the rotor
//!    wrench measured and the model's prediction, for the figure of Fig. 4.11–4.14).
//!
//! # Stages
//! [`identify`] = [`load_drone`] (the robot file) → [`read_log`] (one pass over the
//! MCAP file: its damage check and the records of the three topics, kept undecoded) →
//! [`prepare`] (steps 1–4; the JSON fields needed are decoded there) → [`estimate`]
//! (steps 5–8); `benches/identify.rs` times each on a 60 s log.

use crate::log::{COMMANDS_TOPIC, IMU_TOPIC, MOCAP_TOPIC, TRUTH_METADATA};
use fpr_core::Model;
use fpr_core::control::butterworth::Butterworth;
use fpr_core::identification::ahrs::AhrsParams;
use fpr_core::identification::base::{Pivoting, base_parameters};
use fpr_core::identification::consistent::{ConsistentSettings, consistent_ls};
use fpr_core::identification::consistent_clarabel::consistent_ls_clarabel;
use fpr_core::identification::drone::{DIRECTIONS, DRONE_PARAMETERS, DroneSample, drone_body_map, drone_system};
use fpr_core::identification::estimation::{BlockResidual, Method, block_residuals, essential_parameters, tls, wtls};
use fpr_core::identification::flight_data::{
    self, DerivativeParams, FlightDataError, ImuReading, MocapPose, decimate_system,
};
use fpr_core::identification::windowed::{self, WindowError};
use fpr_core::identification::{consistent, drone};
use fpr_core::model::Attachment;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// Where the motion comes from (§4.2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DataSource {
    /// Motion capture (positions and angles, differentiated twice).
    Mocap,
    /// IMU (specific force and gyro).
    Imu,
}

/// The estimator (§4.2.3–§4.2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum IdentMethod {
    /// Total least squares (E4.14–E4.18).
    Tls,
    /// Weighted TLS, one weight per direction (E4.24).
    Wtls,
    /// Least squares under the physical-consistency LMI (pseudo-inertia ⪰ 0).
    Consistent,
}

/// The solver of [`IdentMethod::Consistent`] (both solve the same convex problem).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ConsistentSolver {
    /// clarabel's interior point on the LMI's supporting half-spaces
    /// ([`fpr_core::identification::consistent_clarabel`]; the default).
    Clarabel,
    /// ADMM with projections on the PSD cone ([`consistent::consistent_ls`], `no_std`).
    Admm,
}

/// The IMU route's accelerometer bias (a constant in `F_d`, m/s²): what is subtracted
/// from the specific force before E4.10 (see [`identify`], step 3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AccelBias {
    /// None: the readings as they are (the thesis's E4.9, which has no bias term).
    None,
    /// Estimated from the log (ours, the default): the three force rows of E4.10 with
    /// three more unknowns, the bias, by ordinary least squares ([`accel_bias_estimate`]).
    Estimate,
    /// Known otherwise (m/s², `F_d`; e.g. from a bench calibration of the IMU).
    Known(Vector3<f64>),
}

/// `--accel-bias` of `fpr identify` (the [`AccelBias`] the command line can express).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AccelBiasArg {
    /// [`AccelBias::None`].
    None,
    /// [`AccelBias::Estimate`].
    Estimate,
}

/// What the estimate does with the parameters it cannot identify on a flight (removed
/// by the essential-parameter rule, or not excited / grouped on it) — `--unidentified`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Unidentified {
    /// Set to zero: the thesis's rule (§4.2.4, the non-essential parameters are dropped).
    Zero,
    /// Held at the robot file's values (ours): their contribution is moved to the known
    /// side ([`fpr_core::identification::estimation::essential_parameters_held`]). The
    /// default of `--whole`, where the dropped parameters are not negligible.
    File,
}

/// Which rotor speeds the model is fed with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RotorSignal {
    /// The commanded speeds (`<drone>_cmd_j`), as the controller sent them.
    Command,
    /// The speeds the rotors had (`<drone>_omega_j`: after the motor delay and lag).
    Measured,
}

/// Our default `r_σ` of the essential parameters: 100. Departure from §4.2.4 (10–30):
/// the criterion compares every `%σ` with the smallest, `k_t`'s, which is 0.02–0.05 % on
/// our flights (T4.1: 0.03 %, and T4.1's own ratio is 0.88/0.03 = 29); with 30 the
/// inertias at 1–3 % are dropped although they are within a few % of the plant's.
pub const R_SIGMA: f64 = 100.0;

/// Cut-off of the motion-capture route's derivative filter, Hz (ours; fpr-core's
/// [`DerivativeParams::mocap`] has 10 Hz). The kinematic terms of E4.9 (`Rᵀ(ξ̈ − g)`,
/// `ω = T η̇`, `ω̇`, `ω × (ω × ms)`) are nonlinear in the filtered signals, so the filter
/// distorts them where the flight has content (the attitude loop's, up to ~10 Hz on
/// pelican_identification); the noise it would pass is removed by the 4 Hz parallel
/// decimation that follows (linear in the columns, exact for `A x = b`). Measured on
/// pelican_identification (seed 41), error of MX, MY, MZ, XX, YY: at 10 Hz +1.3, +1.7,
/// +0.8 (5 σ), −0.6, −0.1 %; at 20 Hz −0.4, −0.3, +0.4 (2 σ), −0.2, −0.1 %; at 6 Hz MZ
/// +3.3 %; at 30 Hz MX +3.6 % (noise).
pub const MOCAP_CUTOFF_HZ: f64 = 20.0;

/// Largest relative standard deviation of an identified parameter, % (ours): above,
/// the parameter is reported not identifiable whatever the ratio criterion of the
/// essential parameters says (see [`identify`], step 6).
pub const MAX_SIGMA_PCT: f64 = 50.0;

/// Largest standard deviation of the estimated accelerometer bias, m/s² (ours): 0.05,
/// i.e. 0.5 % of `g` on `k_t` (the tolerance on `k_t`); above, the log is refused
/// ([`IdentifyError::BiasNotSeparable`]). Measured on the 60 s pelican_identification
/// flights: σ ≈ [0.004, 0.004, 0.020] m/s².
pub const ACCEL_BIAS_SIGMA_MAX: f64 = 0.05;

/// Options of [`identify`] (the `fpr identify` arguments).
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyOptions {
    /// The identification log.
    pub log: PathBuf,
    /// Robot file (path or embedded name): rotor geometry, the known mass, the values kept.
    pub robot: String,
    /// The drone (`None`: the robot's only drone).
    pub drone: Option<String>,
    /// Motion source.
    pub source: DataSource,
    /// Estimator.
    pub method: IdentMethod,
    /// Solver of [`IdentMethod::Consistent`].
    pub solver: ConsistentSolver,
    /// Rotor speeds used.
    pub rotors: RotorSignal,
    /// Sliding-window length for the `k_t` drift, s.
    pub window: Option<f64>,
    /// Cross-validation log (T4.4).
    pub validate: Option<PathBuf>,
    /// `r_σ` of the essential parameters (thesis: 10–30).
    pub r_sigma: f64,
    /// Largest condition number of the kept, column-normalised regressor.
    pub max_condition: f64,
    /// IMU route: the gyro bias is the mean reading over the log's first `rest` seconds.
    pub rest: f64,
    /// IMU route: the accelerometer bias.
    pub accel_bias: AccelBias,
    /// Identify the whole robot ([`crate::identify_whole`]) instead of one drone.
    pub whole: bool,
    /// `--whole`: the assembly mode of the flight (the sign of q2, §3.2.7), for the
    /// geometric model that turns the drones' poses into `q`.
    pub assembly: fpr_core::two_drone::AssemblyMode,
    /// `--whole`: the parameters this flight does not identify.
    pub unidentified: Unidentified,
}

impl IdentifyOptions {
    /// Defaults for `log` and `robot`: mocap, TLS (clarabel for `consistent`), the rotors'
    /// speeds ([`RotorSignal::Measured`]),
    /// `r_σ` = [`R_SIGMA`], condition limit 1e3, 1 s of rest, accelerometer bias
    /// estimated ([`AccelBias::Estimate`]).
    pub fn new(log: impl Into<PathBuf>, robot: impl Into<String>) -> Self {
        Self {
            log: log.into(),
            robot: robot.into(),
            drone: None,
            source: DataSource::Mocap,
            method: IdentMethod::Tls,
            solver: ConsistentSolver::Clarabel,
            rotors: RotorSignal::Measured,
            window: None,
            validate: None,
            r_sigma: R_SIGMA,
            max_condition: 1e3,
            rest: 1.0,
            accel_bias: AccelBias::Estimate,
            whole: false,
            assembly: fpr_core::two_drone::AssemblyMode::Positive,
            unidentified: Unidentified::File,
        }
    }
}

/// Why the identification failed (each names the file and, for data, the topic and row).
#[derive(Debug, Clone, PartialEq)]
pub enum IdentifyError {
    /// The robot file could not be loaded.
    Robot {
        /// The robot given.
        robot: String,
        /// Why (file, field, value).
        message: String,
    },
    /// `--drone` names no drone of the robot.
    NoSuchDrone {
        /// Robot.
        robot: String,
        /// Name given.
        drone: String,
        /// The robot's drones.
        available: Vec<String>,
    },
    /// The robot has several drones and `--drone` was not given.
    DroneRequired {
        /// Robot.
        robot: String,
        /// Its drones.
        available: Vec<String>,
    },
    /// The log cannot be read or is not a valid MCAP file.
    Log {
        /// File.
        file: String,
        /// Why.
        message: String,
    },
    /// A channel identification needs is not in the log.
    MissingChannel {
        /// File.
        file: String,
        /// The topic.
        topic: &'static str,
        /// The topics the log has.
        present: Vec<String>,
    },
    /// A record is not a JSON object or lacks a field.
    BadRecord {
        /// File.
        file: String,
        /// Topic.
        topic: &'static str,
        /// 0-based row of the topic.
        row: usize,
        /// What is wrong.
        message: String,
    },
    /// A value needed is NaN or infinite (`null` in the JSON).
    NonFinite {
        /// File.
        file: String,
        /// Topic.
        topic: &'static str,
        /// 0-based row of the topic.
        row: usize,
        /// Field.
        field: String,
    },
    /// A row's time is not after the previous row's.
    OutOfOrder {
        /// File.
        file: String,
        /// Topic.
        topic: &'static str,
        /// 0-based row of the topic.
        row: usize,
        /// Its time, s.
        time: f64,
        /// The previous row's, s.
        previous: f64,
    },
    /// The log does not carry the drone (robot and log do not match).
    DroneNotInLog {
        /// File.
        file: String,
        /// The drone.
        drone: String,
        /// The drones the log carries.
        log_drones: Vec<String>,
        /// The robot the log was flown with (its metadata), if recorded.
        log_robot: Option<String>,
    },
    /// The samples could not be built (too short, dropped frames, …).
    Data {
        /// File.
        file: String,
        /// Why (channel and row).
        error: FlightDataError,
    },
    /// The trajectory does not excite the parameters enough: `k_t` or every inertia is
    /// not identifiable, or the kept columns weighted by their estimates have a condition
    /// number above the limit.
    TooLittleExcitation {
        /// File.
        file: String,
        /// Condition number of the kept columns weighted by their estimates.
        condition: f64,
        /// The limit.
        limit: f64,
        /// The parameters kept.
        kept: Vec<&'static str>,
    },
    /// IMU route, [`AccelBias::Estimate`]: the force rows do not fix the accelerometer
    /// bias (a standard deviation above the limit; `b_z` is told from `k_t` by the
    /// variation of the total thrust only, which a hover lacks).
    BiasNotSeparable {
        /// File.
        file: String,
        /// The bias's standard deviations, m/s² (`F_d`).
        sigma: [f64; 3],
        /// The limit, m/s² ([`ACCEL_BIAS_SIGMA_MAX`]).
        limit: f64,
    },
    /// The estimator failed.
    Estimation {
        /// File.
        file: String,
        /// Why.
        message: String,
    },
    /// The windowed estimate failed.
    Window {
        /// File.
        file: String,
        /// Why.
        error: WindowError,
    },
    /// The identified robot file could not be written.
    Write {
        /// File.
        file: String,
        /// Why.
        message: String,
    },
}

impl fmt::Display for IdentifyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Robot { robot, message } => write!(f, "robot {robot}: {message}"),
            Self::NoSuchDrone {
                robot,
                drone,
                available,
            } => write!(
                f,
                "robot {robot}: --drone {drone}: no such drone ({})",
                available.join(", ")
            ),
            Self::DroneRequired { robot, available } => write!(
                f,
                "robot {robot} has {} drones ({}): choose one with --drone",
                available.len(),
                available.join(", ")
            ),
            Self::Log { file, message } => write!(f, "{file}: {message}"),
            Self::MissingChannel { file, topic, present } => write!(
                f,
                "{file}: no channel {topic} (the log has {}); fly a scenario with `[log] sensors = true`, e.g. pelican_identification",
                present.join(", ")
            ),
            Self::BadRecord {
                file,
                topic,
                row,
                message,
            } => write!(f, "{file}: {topic}, row {row}: {message}"),
            Self::NonFinite {
                file,
                topic,
                row,
                field,
            } => {
                write!(f, "{file}: {topic}, row {row}: `{field}` is not finite")
            }
            Self::OutOfOrder {
                file,
                topic,
                row,
                time,
                previous,
            } => write!(
                f,
                "{file}: {topic}, row {row}: time {time} s is not after the previous row's {previous} s"
            ),
            Self::DroneNotInLog {
                file,
                drone,
                log_drones,
                log_robot,
            } => write!(
                f,
                "{file}: the log has no drone {drone} (it has {}{}): robot file and log do not match",
                if log_drones.is_empty() {
                    "none".to_owned()
                } else {
                    log_drones.join(", ")
                },
                log_robot
                    .as_ref()
                    .map(|r| format!("; flown with robot {r}"))
                    .unwrap_or_default()
            ),
            Self::Data { file, error } => write!(f, "{file}: {error}"),
            Self::BiasNotSeparable { file, sigma, limit } => write!(
                f,
                "{file}: too little excitation for the accelerometer bias: its standard deviations [{:.3e}, {:.3e}, {:.3e}] m/s^2 exceed {limit:.2e} m/s^2 (the total thrust must vary along the flight to tell b_z from k_t); fly a more exciting trajectory, or give --accel-bias none",
                sigma[0], sigma[1], sigma[2]
            ),
            Self::TooLittleExcitation {
                file,
                condition,
                limit,
                kept,
            } => write!(
                f,
                "{file}: too little excitation ({}): condition number {condition:.3e} (limit {limit:.1e}); fly a more exciting trajectory",
                if !kept.contains(&"k_t") {
                    format!("k_t is not identifiable; kept [{}]", kept.join(", "))
                } else if !kept.iter().any(|k| ["XX", "YY", "ZZ"].contains(k)) {
                    format!(
                        "no inertia is identifiable, the rotation is not excited; kept [{}]; the condition number is that of the normalised regressor of [k_t, MX, MY, MZ, XX, YY]",
                        kept.join(", ")
                    )
                } else {
                    format!(
                        "the regressor of [{}], columns weighted by the estimates",
                        kept.join(", ")
                    )
                }
            ),
            Self::Estimation { file, message } => write!(f, "{file}: estimation: {message}"),
            Self::Window { file, error } => write!(f, "{file}: --window: {error}"),
            Self::Write { file, message } => write!(f, "{file}: {message}"),
        }
    }
}

impl std::error::Error for IdentifyError {}

/// A drone's parameters as a robot file gives them: mass, and the unknowns of E4.10
/// ([`DRONE_PARAMETERS`]: `k_t, k_d, MX, MY, MZ` at the rotor-frame origin `D`, `XX …
/// YZ` about `D`, all in `F_d`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroneParameters {
    /// Mass, kg (the drone body for a rigid drone, the drone for a spherical one).
    pub mass: f64,
    /// `[k_t, k_d, MX, MY, MZ, XX, YY, ZZ, XY, XZ, YZ]` (N·s², N·m·s², kg·m, kg·m²).
    pub chi: [f64; 11],
}

/// The parameters of drone `i` of `model` (see [`DroneParameters`]): for a rigid drone,
/// the drone body's inertia moved to `D` and turned into `F_d`.
pub fn drone_parameters(model: &Model, i: usize) -> DroneParameters {
    let d = &model.drones[i];
    let (mass, ms, j) = match d.attachment {
        Attachment::Rigid {
            body, rotation, origin, ..
        } => {
            let bi = model.bodies[body].inertia;
            let c = bi.ms / bi.mass;
            let dc = c - origin;
            (
                bi.mass,
                rotation.transpose() * dc * bi.mass,
                rotation.transpose() * (bi.i_o - steiner(bi.mass, &c) + steiner(bi.mass, &dc)) * rotation,
            )
        }
        Attachment::Spherical { inertia } => (d.mass, Vector3::zeros(), inertia),
    };
    DroneParameters {
        mass,
        chi: [
            d.rotors.params.k_t,
            d.rotors.params.k_d,
            ms[0],
            ms[1],
            ms[2],
            j[(0, 0)],
            j[(1, 1)],
            j[(2, 2)],
            j[(0, 1)],
            j[(0, 2)],
            j[(1, 2)],
        ],
    }
}

/// `m (|r|² I − r rᵀ)`: the parallel-axis term, kg·m².
fn steiner(m: f64, r: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * m
}

/// How a parameter came out.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// An essential parameter: identified.
    Identified,
    /// Removed by the essential-parameter procedure (its `%σ` when removed).
    NotIdentifiable(f64),
    /// Its column is zero in this flight.
    NotExcited,
    /// Its column is a combination of others in this flight (the leading ones named).
    Grouped(Vec<&'static str>),
}

/// One row of the parameter table.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterRow {
    /// Name ([`DRONE_PARAMETERS`]).
    pub name: &'static str,
    /// The robot file's value.
    pub file_value: f64,
    /// Identified value, σ and %σ (when identified).
    pub estimate: Option<(f64, f64, f64)>,
    /// Status.
    pub status: Status,
}

/// The plant's true value of the log (`fpr_truth` metadata), when it has one.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// `[k_t, k_d, MX, …, YZ]`, with `k_t` the true value averaged over the samples used.
    pub chi: [f64; 11],
    /// `(k_t, s₀, r, T)`: the true `k_t` at time `t` (s) is `k_t s₀ (1 + r t)`, `t` held in
    /// `[0, T]` (`r` per second; [`crate::actuator::ActuatorOptions::kt_drift_rate`]).
    pub kt_at: (f64, f64, f64, f64),
}

impl Truth {
    /// True `k_t` at time `t`, N·s².
    pub fn k_t(&self, t: f64) -> f64 {
        let (k, s0, rate, dur) = self.kt_at;
        k * s0 * (1.0 + rate * t.clamp(0.0, dur))
    }
}

/// One window of `--window`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowRow {
    /// Window centre, s.
    pub t_mid: f64,
    /// `k_t`, N·s².
    pub k_t: f64,
    /// Its σ, N·s².
    pub sigma: f64,
    /// The true `k_t` at `t_mid` (when the log has the truth).
    pub truth: Option<f64>,
}

/// The result of [`identify`].
#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    /// Drone name.
    pub drone: String,
    /// Its known mass, kg.
    pub mass: f64,
    /// Options used.
    pub options: IdentifyOptions,
    /// One row per unknown ([`DRONE_PARAMETERS`] order).
    pub parameters: Vec<ParameterRow>,
    /// Residuals per direction ([`DIRECTIONS`]) on the identification log.
    pub residuals: Vec<BlockResidual>,
    /// Residuals on the `--validate` log.
    pub validation: Option<Vec<BlockResidual>>,
    /// Sliding-window `k_t`.
    pub windows: Option<Vec<WindowRow>>,
    /// Excitation: condition number of the kept columns weighted by their estimates.
    pub condition: f64,
    /// Samples before decimation, rows after.
    pub samples: (usize, usize),
    /// The log's truth.
    pub truth: Option<Truth>,
    /// IMU route: the accelerometer bias subtracted (`None`: none).
    pub accel_bias: Option<AccelBiasRow>,
    /// Estimate of the kept columns (in the order of `kept`).
    pub kept: Vec<usize>,
    /// Identified unknowns, full vector (file values where not identified).
    pub chi: [f64; 11],
    /// Smallest eigenvalue of the drone's pseudo-inertia `J` (kg·m², at `D` in `F_d`;
    /// `≥ 0` iff physically consistent), parameters not identified at the file's values:
    /// `(TLS set, this estimate)`.
    pub consistency: (f64, f64),
    /// The rows of the fit ([`Series::evaluate`] with [`Self::chi`]: measured and
    /// predicted wrench per direction).
    pub series: Series,
    /// The same rows of the `--validate` log.
    pub validation_series: Option<Series>,
}

/// The JSON rows of one topic: `(log time, values of the requested fields)`.
pub(crate) struct Rows {
    pub(crate) t: Vec<f64>,
    pub(crate) v: Vec<Vec<f64>>,
}

/// The truth of one drone: the unknowns and `(k_t, kt_scale, kt_drift_rate, duration)`.
type DroneTruth = ([f64; 11], (f64, f64, f64, f64));

/// A read log ([`read_log`]): the raw JSON records of the topics identification needs
/// (decoded field by field when asked, [`LogData::rows`]) and the metadata.
pub struct LogData {
    pub(crate) file: String,
    /// The payloads of the kept records, end to end.
    bytes: Vec<u8>,
    /// Per kept topic: `(log time in s, byte range in `bytes`)` of each record.
    topics: BTreeMap<String, Vec<(f64, std::ops::Range<usize>)>>,
    present: Vec<String>,
    pub(crate) metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// One field of a record as [`LogData::rows`] finds it.
#[derive(Debug, Clone, PartialEq)]
enum Slot {
    Missing,
    Number(f64),
    Null,
    /// Anything else (kept for the error message).
    Other(serde_json::Value),
}

/// Deserializes one JSON object keeping only the fields named in `names` (their values
/// into `slots`, the others skipped without allocation): what `serde_json::Value`
/// would give for them, without building the whole object.
struct Pick<'a> {
    names: &'a [&'a str],
    slots: &'a mut [Slot],
}

struct SlotSeed;

/// A key of the object → its index in the names (no allocation for the key).
struct KeySeed<'a>(&'a [&'a str]);

impl<'de> serde::de::DeserializeSeed<'de> for KeySeed<'_> {
    type Value = Option<usize>;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Option<usize>, D::Error> {
        d.deserialize_str(self)
    }
}

impl<'de> serde::de::Visitor<'de> for KeySeed<'_> {
    type Value = Option<usize>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a field name")
    }
    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Option<usize>, E> {
        Ok(self.0.iter().position(|n| *n == v))
    }
}

impl<'de> serde::de::DeserializeSeed<'de> for SlotSeed {
    type Value = Slot;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Slot, D::Error> {
        // Numbers the way `serde_json::Value` reads them (`Number::as_f64`).
        let v: serde_json::Value = match serde::Deserialize::deserialize(d)? {
            serde_json::Value::Number(n) => return Ok(n.as_f64().map_or(Slot::Null, Slot::Number)),
            serde_json::Value::Null => return Ok(Slot::Null),
            v => v,
        };
        Ok(Slot::Other(v))
    }
}

impl<'de> serde::de::Visitor<'de> for Pick<'_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON object")
    }
    fn visit_map<M: serde::de::MapAccess<'de>>(self, mut map: M) -> Result<(), M::Error> {
        while let Some(found) = map.next_key_seed(KeySeed(self.names))? {
            match found {
                Some(i) => self.slots[i] = map.next_value_seed(SlotSeed)?,
                None => {
                    map.next_value::<serde::de::IgnoredAny>()?;
                }
            }
        }
        Ok(())
    }
}

impl<'de> serde::de::DeserializeSeed<'de> for Pick<'_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

/// Stage (a) of [`identify`]: reads an MCAP log (the records of [`COMMANDS_TOPIC`],
/// [`MOCAP_TOPIC`], [`IMU_TOPIC`], undecoded, and the metadata).
pub fn read_log(path: &Path) -> Result<LogData, IdentifyError> {
    let file = path.display().to_string();
    let err = |m: String| IdentifyError::Log {
        file: file.clone(),
        message: m,
    };
    let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read: {e}")))?;
    // Truncated, corrupted or concatenated: named by its offset, before a reader trusts
    // a length in it ([`crate::log_scan`]); the messages come from the same pass (one
    // decompression of each chunk).
    let wanted = [IMU_TOPIC, MOCAP_TOPIC, COMMANDS_TOPIC];
    let mut topics: BTreeMap<String, Vec<_>> = BTreeMap::new();
    let mut present: Vec<String> = Vec::new();
    let mut kept = Vec::new();
    let mut orphan = None;
    let damage = crate::log_scan::first_damage_with(&bytes, &mut |m, data| {
        let Some(topic) = m.topic else {
            orphan.get_or_insert(m.channel_id);
            return;
        };
        if !present.iter().any(|p| p == topic) {
            present.push(topic.to_owned());
        }
        if !wanted.contains(&topic) {
            return;
        }
        let start = kept.len();
        kept.extend_from_slice(data);
        topics
            .entry(topic.to_owned())
            .or_default()
            .push((m.log_time as f64 * 1e-9, start..kept.len()));
    });
    if let Some(d) = damage {
        return Err(err(format!("damaged MCAP file at {d}")));
    }
    if let Some(id) = orphan {
        return Err(err(format!(
            "corrupt MCAP file: a message on channel {id}, which no channel record defines"
        )));
    }
    let mut metadata = BTreeMap::new();
    if let Ok(Some(summary)) = mcap::Summary::read(&bytes) {
        for idx in &summary.metadata_indexes {
            let md = mcap::read::metadata(&bytes, idx).map_err(|e| err(format!("corrupt metadata record: {e}")))?;
            metadata.insert(md.name, md.metadata);
        }
    }
    Ok(LogData {
        file,
        bytes: kept,
        topics,
        present,
        metadata,
    })
}

impl LogData {
    pub(crate) fn topic(&self, topic: &'static str) -> Result<&[(f64, std::ops::Range<usize>)], IdentifyError> {
        self.topics
            .get(topic)
            .map(|v| v.as_slice())
            .ok_or_else(|| IdentifyError::MissingChannel {
                file: self.file.clone(),
                topic,
                present: self.present.clone(),
            })
    }

    /// Decodes `names` of record `row` of `topic` into `slots`.
    fn pick(
        &self,
        topic: &'static str,
        row: usize,
        range: &std::ops::Range<usize>,
        names: &[&str],
        slots: &mut [Slot],
    ) -> Result<(), IdentifyError> {
        slots.iter_mut().for_each(|s| *s = Slot::Missing);
        let data = &self.bytes[range.clone()];
        let bad = |message: String| IdentifyError::BadRecord {
            file: self.file.clone(),
            topic,
            row,
            message,
        };
        let mut de = serde_json::Deserializer::from_slice(data);
        match serde::de::DeserializeSeed::deserialize(Pick { names, slots }, &mut de).and_then(|()| de.end()) {
            Ok(()) => Ok(()),
            // What `serde_json::from_slice::<Value>` says, as before: not JSON at all, or
            // valid JSON that is not an object.
            Err(_) => match serde_json::from_slice::<serde_json::Value>(data) {
                Ok(_) => Err(bad("not a JSON object".into())),
                Err(e) => Err(bad(format!("not JSON: {e}"))),
            },
        }
    }

    /// `fields` of every row of `topic` (time: the log time, or the field `time_field`),
    /// keeping the rows whose field `only.0` is the number `only.1` when given; checks
    /// finiteness and order.
    pub(crate) fn rows(
        &self,
        topic: &'static str,
        fields: &[String],
        time_field: Option<&str>,
        only: Option<(&str, f64)>,
    ) -> Result<Rows, IdentifyError> {
        let all = self.topic(topic)?;
        let mut out = Rows {
            t: Vec::with_capacity(all.len()),
            v: Vec::with_capacity(all.len()),
        };
        // Slots: the fields, then the time field, then the selecting field.
        let mut names: Vec<&str> = fields.iter().map(|f| f.as_str()).collect();
        let time_slot = time_field.map(|f| {
            names.push(f);
            names.len() - 1
        });
        let only_slot = only.map(|(f, _)| {
            names.push(f);
            names.len() - 1
        });
        let mut slots = vec![Slot::Missing; names.len()];
        let num = |row: usize, slot: &Slot, f: &str| match slot {
            Slot::Number(x) => Ok(*x),
            Slot::Null => Err(IdentifyError::NonFinite {
                file: self.file.clone(),
                topic,
                row,
                field: f.to_owned(),
            }),
            Slot::Other(v) => Err(IdentifyError::BadRecord {
                file: self.file.clone(),
                topic,
                row,
                message: format!("field `{f}` = {v}: expected a number"),
            }),
            Slot::Missing => Err(IdentifyError::BadRecord {
                file: self.file.clone(),
                topic,
                row,
                message: format!("no field `{f}`"),
            }),
        };
        for (row, (lt, range)) in all.iter().enumerate() {
            self.pick(topic, row, range, &names, &mut slots)?;
            if let (Some(k), Some((_, want))) = (only_slot, only)
                && slots[k] != Slot::Number(want)
            {
                continue;
            }
            let t = match (time_field, time_slot) {
                (Some(f), Some(k)) => num(row, &slots[k], f)?,
                _ => *lt,
            };
            if let Some(&prev) = out.t.last()
                && !(t > prev)
            {
                return Err(IdentifyError::OutOfOrder {
                    file: self.file.clone(),
                    topic,
                    row,
                    time: t,
                    previous: prev,
                });
            }
            let mut v = Vec::with_capacity(fields.len());
            for (f, slot) in fields.iter().zip(&slots) {
                let x = num(row, slot, f)?;
                if !x.is_finite() {
                    return Err(IdentifyError::NonFinite {
                        file: self.file.clone(),
                        topic,
                        row,
                        field: f.clone(),
                    });
                }
                v.push(x);
            }
            out.t.push(t);
            out.v.push(v);
        }
        Ok(out)
    }

    /// The drones the log carries (from the command channel's fields).
    pub(crate) fn drones(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        if let Some(rows) = self.topics.get(COMMANDS_TOPIC)
            && let Some((_, range)) = rows.first()
            && let Ok(obj) =
                serde_json::from_slice::<serde_json::Map<String, serde_json::Value>>(&self.bytes[range.clone()])
        {
            for k in obj.keys() {
                if let Some(n) = k.strip_suffix("_cmd_1") {
                    v.push(n.to_owned());
                }
            }
        }
        v
    }

    fn truth(&self, drone: &str) -> Option<DroneTruth> {
        let md = self.metadata.get(TRUTH_METADATA)?;
        let get = |k: &str| md.get(&format!("{drone}.{k}")).and_then(|s| s.parse::<f64>().ok());
        let mut chi = [0.0; 11];
        for (k, n) in DRONE_PARAMETERS.iter().enumerate() {
            chi[k] = get(n)?;
        }
        let dur = md.get("duration").and_then(|s| s.parse::<f64>().ok())?;
        // Logs written before the rate: `kt_drift`, the change over the whole flight.
        let rate = get("kt_drift_rate").or_else(|| get("kt_drift").map(|d| d / dur.max(1e-9)))?;
        Some((chi, (chi[0], get("kt_scale")?, rate, dur)))
    }
}

/// The system of one log ([`prepare`]): decimated `A x ≈ b` (E4.10) and the samples.
#[derive(Debug, Clone)]
pub struct Flight {
    sys: drone::LinearSystem,
    /// Time of each decimated row (of every direction block), s.
    row_times: Vec<f64>,
    times: Vec<f64>,
    samples: Vec<DroneSample>,
    dt: f64,
    n_samples: usize,
    accel_bias: Option<AccelBiasRow>,
}

/// The accelerometer bias subtracted on the IMU route (m/s², `F_d`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelBiasRow {
    /// The bias.
    pub value: Vector3<f64>,
    /// Its standard deviation when estimated ([`AccelBias::Estimate`]; OLS's, E4.19 with
    /// the residual of the force rows), `None` when given.
    pub sigma: Option<Vector3<f64>>,
}

/// The accelerometer bias of IMU samples (ours; E4.9 has no bias term). With a reading
/// `a_m = f + b` (`f` the specific force of `O_d`, `b` constant in `F_d`), the three
/// force rows of E4.10 are `−D_k k + D χ − m_d b = −m_d a_m`: linear in `k_t`, `MX`,
/// `MY`, `MZ` (the only columns of `D` in those rows, independent of `f`) and `b`. They
/// are stacked over `samples`, decimated as the main system (`filter`, `factor`) and
/// solved by ordinary least squares; returns `(b, σ_b)`, m/s². `b_x`, `b_y` are fixed by
/// the lateral force rows (no rotor force there), `b_z` against `k_t` by the variation of
/// the total thrust along the flight (a hover alone cannot separate them). The moment
/// rows are not used: they hold the bias as `ms × b` (bilinear); subtracting `b` from
/// the readings corrects them too.
pub fn accel_bias_estimate(
    rotors: &fpr_core::model::Rotors,
    mass: f64,
    samples: &[DroneSample],
    filter: &Butterworth,
    factor: usize,
) -> Result<(Vector3<f64>, Vector3<f64>), String> {
    let sys = drone_system(rotors, mass, samples).map_err(|e| e.to_string())?;
    let n = samples.len();
    // Unknowns: k_t, MX, MY, MZ (columns 0, 2, 3, 4 of E4.10), b_x, b_y, b_z.
    let cols = [0usize, 2, 3, 4];
    let mut a = DMatrix::zeros(3 * n, 7);
    let mut blocks = Vec::with_capacity(3 * n);
    for dir in 0..3 {
        for i in 0..n {
            let row = dir * n + i;
            for (c, &k) in cols.iter().enumerate() {
                a[(row, c)] = sys.a[(row, k)];
            }
            a[(row, 4 + dir)] = -mass;
            blocks.push(dir);
        }
    }
    let forces = drone::LinearSystem {
        a,
        b: sys.b.rows(0, 3 * n).into_owned(),
        blocks,
    };
    let dec = decimate_system(&forces, filter, factor).map_err(|e| e.to_string())?;
    let e = fpr_core::identification::estimation::ols(&dec.a, &dec.b).map_err(|e| e.to_string())?;
    Ok((
        Vector3::new(e.x[4], e.x[5], e.x[6]),
        Vector3::new(e.sigma[4], e.sigma[5], e.sigma[6]),
    ))
}

/// Which row of a zero-order-hold signal (the rotor speeds: a row stamped `t_k` acts over
/// `[t_k, t_k + dt)`) goes with a sample at `t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum HoldAt {
    /// The row in force just before `t` (stamp `< t`): an IMU sample stamped `t` measures
    /// the step that ends at `t`.
    Before,
    /// The row in force at `t` (stamp `≤ t`): motion-capture accelerations by central
    /// differences at `t`. (In the plant's symplectic Euler the second difference of
    /// positions at `t_k` is exactly the acceleration of the row stamped `t_k`; with the
    /// row before, the forces lag the motion by one tick — measured on the whole robot:
    /// drone 2's pitch inertia −1.6 % on average over 3 seeds, −0.4 % with this row.)
    InForce,
}

/// Rotor speeds held ([`HoldAt`]) at each of `times`; `None` before the first command.
pub(crate) fn hold<'a>(cmd: &'a Rows, times: &[f64], at: HoldAt) -> Vec<Option<&'a [f64]>> {
    let eps = match at {
        HoldAt::Before => -1e-9,
        HoldAt::InForce => 1e-9,
    };
    times
        .iter()
        .map(|&t| {
            let k = cmd.t.partition_point(|&c| c < t + eps);
            (k > 0).then(|| cmd.v[k - 1].as_slice())
        })
        .collect()
}

/// Decimation of the identification tests: 4th order, 4 Hz, rows at 10 Hz.
pub(crate) fn decimation(dt: f64, file: &str) -> Result<(Butterworth, usize), IdentifyError> {
    let f = Butterworth::new(4, 4.0, dt).map_err(|e| IdentifyError::Data {
        file: file.to_owned(),
        error: FlightDataError::Filter(e),
    })?;
    Ok((f, ((0.1 / dt).round() as usize).max(1)))
}

fn flight(
    log: &LogData,
    drone_name: &str,
    drone_index_in_log: usize,
    rotors: &fpr_core::model::Rotors,
    mass: f64,
    opts: &IdentifyOptions,
) -> Result<Flight, IdentifyError> {
    let file = log.file.clone();
    log.topic(COMMANDS_TOPIC)?;
    let log_drones = log.drones();
    if !log_drones.iter().any(|d| d == drone_name) {
        return Err(IdentifyError::DroneNotInLog {
            file,
            drone: drone_name.to_owned(),
            log_drones,
            log_robot: log.metadata.get("fpr").and_then(|m| m.get("robot").cloned()),
        });
    }
    let key = match opts.rotors {
        RotorSignal::Command => "cmd",
        RotorSignal::Measured => "omega",
    };
    let cmd_fields: Vec<String> = (1..=4).map(|j| format!("{drone_name}_{key}_{j}")).collect();
    let cmd = log.rows(COMMANDS_TOPIC, &cmd_fields, None, None)?;
    let data_err = |error| IdentifyError::Data {
        file: log.file.clone(),
        error,
    };
    let out = match opts.source {
        DataSource::Mocap => {
            let idx = drone_index_in_log as f64;
            let fields: Vec<String> = ["x", "y", "z", "psi", "theta", "phi"]
                .iter()
                .map(|s| s.to_string())
                .collect();
            let rows = log.rows(MOCAP_TOPIC, &fields, Some("stamp"), Some(("drone", idx)))?;
            let held = hold(&cmd, &rows.t, HoldAt::InForce);
            let mut poses = Vec::new();
            let mut speeds = Vec::new();
            for ((t, v), w) in rows.t.iter().zip(&rows.v).zip(held) {
                if let Some(w) = w {
                    poses.push(MocapPose {
                        time: *t,
                        position: Vector3::new(v[0], v[1], v[2]),
                        angles: Vector3::new(v[3], v[4], v[5]),
                    });
                    speeds.push([w[0], w[1], w[2], w[3]]); // the 4 fields asked
                }
            }
            flight_data::drone_from_mocap(
                &poses,
                &speeds,
                &DerivativeParams {
                    cutoff_hz: MOCAP_CUTOFF_HZ,
                    ..DerivativeParams::mocap()
                },
            )
            .map_err(data_err)?
        }
        DataSource::Imu => {
            let fields: Vec<String> = ["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"]
                .iter()
                .map(|s| format!("{drone_name}_{s}"))
                .collect();
            let rows = log.rows(IMU_TOPIC, &fields, None, None)?;
            let held = hold(&cmd, &rows.t, HoldAt::Before);
            let mut imu = Vec::new();
            let mut speeds = Vec::new();
            for ((t, v), w) in rows.t.iter().zip(&rows.v).zip(held) {
                if let Some(w) = w {
                    imu.push(ImuReading {
                        time: *t,
                        gyro: Vector3::new(v[0], v[1], v[2]),
                        accel: Vector3::new(v[3], v[4], v[5]),
                        mag: None,
                    });
                    speeds.push([w[0], w[1], w[2], w[3]]); // the 4 fields asked
                }
            }
            let t0 = imu.first().map_or(0.0, |r| r.time);
            let rest: Vec<&ImuReading> = imu.iter().take_while(|r| r.time < t0 + opts.rest).collect();
            let bias =
                (!rest.is_empty()).then(|| rest.iter().map(|r| r.gyro).sum::<Vector3<f64>>() / rest.len() as f64);
            flight_data::drone_from_imu(&imu, &speeds, &AhrsParams::default(), bias, &DerivativeParams::imu())
                .map_err(data_err)?
        }
    };
    // The zero-phase filter rings below zero after a command drops to the idle speed:
    // a filtered ω² < 0 is clamped to 0 (no rotor pushes backwards).
    let mut out = out;
    for smp in &mut out.samples {
        for w in &mut smp.omega_sq {
            *w = w.max(0.0);
        }
    }
    let (filt, factor) = decimation(out.dt, &log.file)?;
    let accel_bias = match (opts.source, opts.accel_bias) {
        (DataSource::Mocap, _) | (_, AccelBias::None) => None,
        (DataSource::Imu, AccelBias::Known(value)) => Some(AccelBiasRow { value, sigma: None }),
        (DataSource::Imu, AccelBias::Estimate) => {
            let (value, sigma) = accel_bias_estimate(rotors, mass, &out.samples, &filt, factor).map_err(|message| {
                IdentifyError::Estimation {
                    file: log.file.clone(),
                    message: format!("accelerometer bias: {message}"),
                }
            })?;
            if sigma.iter().any(|s| !(*s <= ACCEL_BIAS_SIGMA_MAX)) {
                return Err(IdentifyError::BiasNotSeparable {
                    file: log.file.clone(),
                    sigma: sigma.into(),
                    limit: ACCEL_BIAS_SIGMA_MAX,
                });
            }
            Some(AccelBiasRow {
                value,
                sigma: Some(sigma),
            })
        }
    };
    if let Some(b) = &accel_bias {
        for smp in &mut out.samples {
            smp.specific_force -= b.value;
        }
    }
    let sys = drone_system(rotors, mass, &out.samples).map_err(|e| IdentifyError::Estimation {
        file: log.file.clone(),
        message: e.to_string(),
    })?;
    let dec = decimate_system(&sys, &filt, factor).map_err(data_err)?;
    Ok(Flight {
        n_samples: out.samples.len(),
        accel_bias,
        row_times: out.times.iter().step_by(factor).copied().collect(),
        sys: dec,
        times: out.times,
        samples: out.samples,
        dt: out.dt,
    })
}

pub(crate) fn columns(a: &DMatrix<f64>, cols: &[usize]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(a.nrows(), cols.len());
    for (i, &c) in cols.iter().enumerate() {
        m.set_column(i, &a.column(c));
    }
    m
}

/// Condition number of `a`.
fn condition_raw(a: &DMatrix<f64>) -> f64 {
    let s = a.clone().svd(false, false).singular_values;
    let (lo, hi) = (s.min(), s.max());
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// Condition number of `a` with its columns scaled to unit norm.
pub(crate) fn condition(a: &DMatrix<f64>) -> f64 {
    let mut m = a.clone();
    for mut c in m.column_iter_mut() {
        let n = c.norm();
        if n > 0.0 {
            c /= n;
        }
    }
    let s = m.svd(false, false).singular_values;
    let (lo, hi) = (s.min(), s.max());
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// The drone of a robot file that [`identify`] works on: stage 0, before the log is read.
#[derive(Debug, Clone)]
pub struct DroneSetup {
    di: usize,
    drone_name: String,
    rotors: fpr_core::model::Rotors,
    file_p: DroneParameters,
    mass: f64,
}

/// Loads `opts.robot` and picks `opts.drone` (its rotors, mass and file values).
pub fn load_drone(opts: &IdentifyOptions) -> Result<DroneSetup, IdentifyError> {
    let src = crate::scenario::robot_source(&opts.robot).map_err(|e| IdentifyError::Robot {
        robot: opts.robot.clone(),
        message: e.to_string(),
    })?;
    let (model, _) = fpr_core::parse::load_str(&src.text, &src.name).map_err(|e| IdentifyError::Robot {
        robot: opts.robot.clone(),
        message: e.to_string(),
    })?;
    let names: Vec<String> = model.drones.iter().map(|d| d.name.clone()).collect();
    let di = match &opts.drone {
        Some(n) => names
            .iter()
            .position(|d| d == n)
            .ok_or_else(|| IdentifyError::NoSuchDrone {
                robot: model.name.clone(),
                drone: n.clone(),
                available: names.clone(),
            })?,
        None if names.len() == 1 => 0,
        None => {
            return Err(IdentifyError::DroneRequired {
                robot: model.name.clone(),
                available: names,
            });
        }
    };
    let file_p = drone_parameters(&model, di);
    Ok(DroneSetup {
        di,
        drone_name: names[di].clone(),
        rotors: model.drones[di].rotors.clone(),
        file_p,
        mass: file_p.mass,
    })
}

/// Stage (b) of [`identify`]: the data pipeline of one log (steps 1–4 of the
/// [module documentation](self): rotor speeds, alignment, samples, E4.10, decimation).
pub fn prepare(setup: &DroneSetup, log: &LogData, opts: &IdentifyOptions) -> Result<Flight, IdentifyError> {
    let log_index = log
        .drones()
        .iter()
        .position(|d| *d == setup.drone_name)
        .unwrap_or(setup.di);
    flight(log, &setup.drone_name, log_index, &setup.rotors, setup.mass, opts)
}

/// Runs the identification (see the [module documentation](self)): [`load_drone`],
/// [`read_log`], [`prepare`], [`estimate`].
pub fn identify(opts: &IdentifyOptions) -> Result<Identification, IdentifyError> {
    let setup = load_drone(opts)?;
    let log = read_log(&opts.log)?;
    let fl = prepare(&setup, &log, opts)?;
    estimate(&setup, &log, &fl, opts)
}

/// Steps 5–8 of [`identify`] on a prepared flight of `log` (`opts.method`; the
/// `--validate` log and the windows included).
pub fn estimate(
    setup: &DroneSetup,
    log: &LogData,
    fl: &Flight,
    opts: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    let DroneSetup {
        di,
        drone_name,
        rotors,
        file_p,
        mass,
    } = setup.clone();
    let file = log.file.clone();
    let est_err = |e: &dyn fmt::Display| IdentifyError::Estimation {
        file: file.clone(),
        message: e.to_string(),
    };
    let a = &fl.sys.a;
    let b = &fl.sys.b;
    // Structure of this flight's regressor.
    let mut scaled = a.clone();
    for mut c in scaled.column_iter_mut() {
        let n = c.norm();
        if n > 0.0 {
            c /= n;
        }
    }
    let bp = base_parameters(&scaled, Pivoting::Ordered, 1e-6).map_err(|e| est_err(&e))?;
    let mut status: Vec<Status> = vec![Status::Identified; 11];
    for &z in &bp.zero {
        status[z] = Status::NotExcited;
    }
    for (j, &dcol) in bp.dependent.iter().enumerate() {
        let with: Vec<&'static str> = (0..bp.independent.len())
            .filter(|&i| bp.beta[(i, j)] != 0.0)
            .map(|i| DRONE_PARAMETERS[bp.independent[i]])
            .collect();
        status[dcol] = Status::Grouped(with);
    }
    let independent: Vec<usize> = {
        let mut v = bp.independent.clone();
        v.sort_unstable();
        v
    };
    let sub = columns(a, &independent);
    let ess = essential_parameters(&sub, b, opts.r_sigma, Method::Tls).map_err(|e| est_err(&e))?;
    let mut kept: Vec<usize> = ess.kept.iter().map(|&i| independent[i]).collect();
    for &(i, pct) in &ess.removed {
        status[independent[i]] = Status::NotIdentifiable(pct);
    }
    // The ratio criterion is relative: when every parameter is poorly determined (a
    // hover's noise-driven motion) it keeps them all. A parameter whose σ exceeds
    // MAX_SIGMA_PCT % of its value is not determined by the data: removed too, worst
    // first (ours; on exciting flights the kept ones are at 0.02–3 %).
    let mut est = ess.estimate.clone();
    while kept.len() > 1 {
        let (imax, pmax) = est
            .sigma_pct
            .iter()
            .enumerate()
            .fold((0, f64::NEG_INFINITY), |m, (i, p)| if *p > m.1 { (i, *p) } else { m });
        if pmax <= MAX_SIGMA_PCT {
            break;
        }
        status[kept[imax]] = Status::NotIdentifiable(pmax);
        kept.remove(imax);
        est = tls(&columns(a, &kept), b).map_err(|e| est_err(&e))?;
    }
    let a_k = columns(a, &kept);
    let kept_names: Vec<&'static str> = kept.iter().map(|&k| DRONE_PARAMETERS[k]).collect();
    // Excitation: the condition number of the kept columns weighted by the estimates
    // (each parameter's contribution `A_j x_j` to the wrench): a parameter whose term
    // stays tiny against the thrust's is poorly excited even if its column is
    // independent (a hover's noise-driven motion).
    // The unknowns not kept keep the robot file's values (their terms move to b), for
    // every method. Departure from §4.2.4, which sets them to zero: measured on
    // pelican_identification, ZZ = 0 (not identifiable) biased MY by +5.75 % (6 σ)
    // through the gyroscopic terms (ZZ − YY) ω_y ω_z, (XX − ZZ) ω_x ω_z of the roll and
    // pitch rows; at the file's 7.339e-3, +1.7 %. The consistent estimate needs them too
    // (the LMI involves every inertia). A file value that is wrong propagates in
    // proportion, as the zero did.
    let fixed: Vec<usize> = (0..11).filter(|u| !kept.contains(u)).collect();
    let with_fixed = |a: &DMatrix<f64>, b: &DVector<f64>| -> DVector<f64> {
        let mut b = b.clone();
        for &u in &fixed {
            b.axpy(-file_p.chi[u], &a.column(u), 1.0);
        }
        b
    };
    let b_fit = with_fixed(a, b);
    let t0 = tls(&a_k, &b_fit).map_err(|e| est_err(&e))?;
    let mut contrib = a_k.clone();
    for (j, mut c) in contrib.column_iter_mut().enumerate() {
        c *= t0.x[j];
    }
    let cond = condition_raw(&contrib);
    // A flight must at least give k_t and one inertia (a still hover gives k_t and the
    // static first moments only).
    let inertia = kept.iter().any(|k| (5..8).contains(k));
    if !(cond <= opts.max_condition) || !kept.contains(&0) || !inertia {
        return Err(IdentifyError::TooLittleExcitation {
            file: file.clone(),
            condition: if inertia {
                cond
            } else {
                condition(&columns(a, &[0, 2, 3, 4, 5, 6]))
            },
            limit: opts.max_condition,
            kept: kept_names,
        });
    }
    let t = t0;
    let (x, sigma, sigma_pct) = match opts.method {
        IdentMethod::Tls => (t.x.clone(), t.sigma.clone(), t.sigma_pct.clone()),
        IdentMethod::Wtls => {
            let w = wtls(&a_k, &b_fit, &fl.sys.blocks).map_err(|e| est_err(&e))?;
            (w.estimate.x, w.estimate.sigma, w.estimate.sigma_pct)
        }
        IdentMethod::Consistent => {
            let map = drone_body_map(mass);
            let mut bm = consistent::BodyMap {
                columns: [None; 10],
                fixed: map.fixed,
            };
            for (k, c) in map.columns.iter().enumerate() {
                let Some(u) = *c else { continue };
                match kept.iter().position(|&q| q == u) {
                    Some(p) => bm.columns[k] = Some(p),
                    None => bm.fixed[k] = file_p.chi[u],
                }
            }
            let settings = ConsistentSettings::default();
            let c = match opts.solver {
                ConsistentSolver::Clarabel => consistent_ls_clarabel(&a_k, &b_fit, &[bm], &settings),
                ConsistentSolver::Admm => consistent_ls(&a_k, &b_fit, &[bm], &settings),
            }
            .map_err(|e| est_err(&e))?;
            // σ: TLS's on the same columns (the LMI is inactive unless the data push
            // the estimate out of the physical set).
            let pct = DVector::from_iterator(
                c.x.len(),
                c.x.iter().zip(t.sigma.iter()).map(|(x, s)| 100.0 * s / x.abs()),
            );
            (c.x, t.sigma.clone(), pct)
        }
    };
    // The estimated accelerometer bias's uncertainty, propagated to first order (ours):
    // the bias was subtracted from the specific force, so the σ of the fit above does
    // not contain it (measured before: on the IMU route k_t came out +0.20 % at σ 0.06 %).
    // The system is affine in the bias: for each axis, the kept columns' TLS on the
    // samples with the bias moved by one σ gives the change of the estimate, added in
    // quadrature (the three axes taken as independent).
    let (sigma, sigma_pct) = match fl.accel_bias.and_then(|ab| ab.sigma) {
        None => (sigma, sigma_pct),
        Some(sb) => {
            let (filt, factor) = decimation(fl.dt, &file)?;
            let mut var = sigma.map(|s| s * s);
            for axis in 0..3 {
                let mut moved = fl.samples.clone();
                for smp in &mut moved {
                    smp.specific_force[axis] -= sb[axis];
                }
                let sys = drone_system(&rotors, mass, &moved).map_err(|e| est_err(&e))?;
                let dec = decimate_system(&sys, &filt, factor).map_err(|error| IdentifyError::Data {
                    file: file.clone(),
                    error,
                })?;
                let x_moved = tls(&columns(&dec.a, &kept), &with_fixed(&dec.a, &dec.b)).map_err(|e| est_err(&e))?;
                for k in 0..var.len() {
                    var[k] += (x_moved.x[k] - t.x[k]).powi(2);
                }
            }
            let sigma = var.map(f64::sqrt);
            let pct = DVector::from_iterator(
                sigma.len(),
                sigma.iter().zip(x.iter()).map(|(s, v)| 100.0 * s / v.abs()),
            );
            (sigma, pct)
        }
    };
    // Physical consistency (λ_min of the pseudo-inertia, parameters not kept at the
    // file's values) of the TLS set and of this estimate.
    let margin_of = |xk: &DVector<f64>| -> f64 {
        let mut full = DVector::from_column_slice(&file_p.chi);
        for (p, &k) in kept.iter().enumerate() {
            full[k] = xk[p];
        }
        fpr_core::identification::rigid_body::consistency_margin(&drone_body_map(mass).parameters(&full))
    };
    let consistency = (margin_of(&t.x), margin_of(&x));
    let mut chi = file_p.chi;
    let mut parameters = Vec::with_capacity(11);
    for (k, name) in DRONE_PARAMETERS.iter().enumerate() {
        let est = kept
            .iter()
            .position(|&q| q == k)
            .map(|p| (x[p], sigma[p], sigma_pct[p]));
        if let Some((v, _, _)) = est {
            chi[k] = v;
        }
        parameters.push(ParameterRow {
            name,
            file_value: file_p.chi[k],
            estimate: est,
            status: status[k].clone(),
        });
    }
    let effort: Vec<usize> = kept
        .iter()
        .enumerate()
        .filter(|(_, k)| **k < 2)
        .map(|(i, _)| i)
        .collect();
    let residuals = block_residuals(&a_k, &b_fit, &x, &fl.sys.blocks, &effort).map_err(|e| est_err(&e))?;
    let mut validation_series = None;
    let validation = match &opts.validate {
        None => None,
        Some(p) => {
            let vlog = read_log(p)?;
            let vi = vlog.drones().iter().position(|d| *d == drone_name).unwrap_or(di);
            let vf = flight(&vlog, &drone_name, vi, &rotors, mass, opts)?;
            // The model identified: the kept parameters, the others at the file's values.
            let vb = with_fixed(&vf.sys.a, &vf.sys.b);
            let va = columns(&vf.sys.a, &kept);
            validation_series = Some(Series::new(&vf));
            Some(
                block_residuals(&va, &vb, &x, &vf.sys.blocks, &effort).map_err(|e| IdentifyError::Estimation {
                    file: vlog.file.clone(),
                    message: e.to_string(),
                })?,
            )
        }
    };
    let truth = log.truth(&drone_name).map(|(mut chi_t, kt)| {
        let tr = Truth { chi: chi_t, kt_at: kt };
        let mean = fl.times.iter().map(|&t| tr.k_t(t)).sum::<f64>() / fl.times.len().max(1) as f64;
        chi_t[0] = mean;
        Truth { chi: chi_t, kt_at: kt }
    });
    let windows = match opts.window {
        None => None,
        Some(w) => {
            let (filt, factor) = decimation(fl.dt, &file)?;
            let est = windowed::windowed(
                &rotors,
                mass,
                &fl.times,
                &fl.samples,
                w,
                w / 2.0,
                Some((&filt, factor)),
                Method::Tls,
            )
            .map_err(|error| IdentifyError::Window {
                file: file.clone(),
                error,
            })?;
            Some(
                est.iter()
                    .map(|e| WindowRow {
                        t_mid: e.t_mid,
                        k_t: e.estimate.x[0],
                        sigma: e.estimate.sigma[0],
                        truth: truth.as_ref().map(|t| t.k_t(e.t_mid)),
                    })
                    .collect(),
            )
        }
    };
    Ok(Identification {
        drone: drone_name,
        mass,
        options: opts.clone(),
        parameters,
        residuals,
        validation,
        windows,
        condition: cond,
        samples: (fl.n_samples, fl.sys.a.nrows()),
        truth,
        accel_bias: fl.accel_bias,
        kept,
        chi,
        consistency,
        series: Series::new(fl),
        validation_series,
    })
}

/// The rows of one log's fit, per direction ([`DIRECTIONS`]): the decimated system
/// `A χ_k ≈ b` of E4.10 (`A = [−D_k  D]`, `b = −m_d d_m`) with the time of each row, to
/// compare what the rotors gave with what the model says the measured motion needed.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Time of each row (log time of the decimated sample), s.
    pub time: Vec<f64>,
    sys: drone::LinearSystem,
}

impl Series {
    fn new(fl: &Flight) -> Self {
        Self {
            time: fl.row_times.clone(),
            sys: fl.sys.clone(),
        }
    }

    /// Rows per direction.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// No row.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// `(measured, predicted)` for the unknowns `chi` ([`DRONE_PARAMETERS`] order, SI),
    /// each `len × 6` (columns [`DIRECTIONS`]: N for `F_x…F_z`, N·m for `m_x…m_z`, in
    /// `F_d` at `D`): *measured* is the rotor wrench `D_k k` (the measured rotor speeds
    /// through `k_t`, `k_d`: the table's "effort"); *predicted* is `m_d d_m + D χ`, the
    /// wrench the model needs for the measured motion — gravity is in it, through the
    /// specific force `d_m` (E4.9). `predicted − measured = A χ_k − b`, the residual of
    /// [`Identification::residuals`] (its RMS per direction). Allocates.
    pub fn evaluate(&self, chi: &[f64; 11]) -> (DMatrix<f64>, DMatrix<f64>) {
        let n = self.len();
        let (a, b) = (&self.sys.a, &self.sys.b);
        let mut measured = DMatrix::zeros(n, 6);
        let mut predicted = DMatrix::zeros(n, 6);
        for dir in 0..6 {
            for i in 0..n {
                let row = dir * n + i;
                measured[(i, dir)] = -(a[(row, 0)] * chi[0] + a[(row, 1)] * chi[1]);
                predicted[(i, dir)] = (2..11).map(|c| a[(row, c)] * chi[c]).sum::<f64>() - b[row];
            }
        }
        (measured, predicted)
    }
}

const UNITS: [&str; 11] = [
    "N.s^2", "N.m.s^2", "kg.m", "kg.m", "kg.m", "kg.m^2", "kg.m^2", "kg.m^2", "kg.m^2", "kg.m^2", "kg.m^2",
];
const DIRECTION_UNITS: [&str; 6] = ["N", "N", "N", "N.m", "N.m", "N.m"];

pub(crate) fn pct(v: f64) -> String {
    if v.is_finite() { format!("{v:.2}") } else { "-".into() }
}

impl Identification {
    /// The tables (T4.1–T4.3 layout; T4.4 with `--validate`; the windows with `--window`).
    pub fn tables(&self) -> String {
        let o = &self.options;
        let name = |v: &dyn fmt::Debug| format!("{v:?}").to_lowercase();
        let mut s = format!(
            "drone {} (mass {} kg, known), source {}, method {}, rotor speeds {}: {} samples, {} rows after decimation, excitation condition number {:.1}\n\n",
            self.drone,
            self.mass,
            name(&o.source),
            name(&o.method),
            name(&o.rotors),
            self.samples.0,
            self.samples.1,
            self.condition
        );
        let truth = self.truth.as_ref();
        s.push_str(&format!(
            "{:<6} {:<8} {:>12} {:>10} {:>7}  {:<34} {:>12}{}\n",
            "param",
            "unit",
            "value",
            "sigma",
            "sigma%",
            "status",
            "file",
            if truth.is_some() { "        truth  error%" } else { "" }
        ));
        s.push_str(&format!("{}\n", "-".repeat(if truth.is_some() { 119 } else { 97 })));
        for (k, p) in self.parameters.iter().enumerate() {
            let (v, sg, sp) = match p.estimate {
                Some((v, sg, sp)) => (format!("{v:.4e}"), format!("{sg:.2e}"), pct(sp)),
                None => ("-".into(), "-".into(), "-".into()),
            };
            let st = match &p.status {
                Status::Identified => "identifiable".to_owned(),
                Status::NotIdentifiable(pc) => format!("not identifiable (%sigma {})", pct(*pc)),
                Status::NotExcited => "not identifiable (not excited)".to_owned(),
                Status::Grouped(w) => format!("grouped with {}", w.join(", ")),
            };
            s.push_str(&format!(
                "{:<6} {:<8} {:>12} {:>10} {:>7}  {:<34} {:>12.4e}",
                p.name, UNITS[k], v, sg, sp, st, p.file_value
            ));
            if let Some(t) = truth {
                let e = p
                    .estimate
                    .map(|(v, _, _)| pct(100.0 * (v - t.chi[k]) / t.chi[k].abs()))
                    .unwrap_or_else(|| "-".into());
                s.push_str(&format!(" {:>12.4e} {:>7}", t.chi[k], e));
            }
            s.push('\n');
        }
        s.push('\n');
        if let Some(b) = &self.accel_bias {
            let v = b.value;
            match b.sigma {
                Some(sg) => s.push_str(&format!(
                    "accelerometer bias (estimated, subtracted): [{:.4}, {:.4}, {:.4}] m/s^2, sigma [{:.1e}, {:.1e}, {:.1e}] (in the parameters' sigma)\n\n",
                    v[0], v[1], v[2], sg[0], sg[1], sg[2]
                )),
                None => s.push_str(&format!(
                    "accelerometer bias (given, subtracted): [{:.4}, {:.4}, {:.4}] m/s^2\n\n",
                    v[0], v[1], v[2]
                )),
            }
        }
        let table = |s: &mut String, title: &str, r: &[BlockResidual]| {
            s.push_str(&format!(
                "{title}\n{:<6} {:>12} {:>12} {:>10}\n{}\n",
                "effort",
                "residual",
                "effort rms",
                "relative%",
                "-".repeat(43)
            ));
            for (k, b) in r.iter().enumerate() {
                // The lateral forces have no rotor effort (T4.1 leaves their % blank).
                let rel = if k < 2 { "-".to_owned() } else { pct(b.relative_pct) };
                s.push_str(&format!(
                    "{:<6} {:>8.3} {:<3} {:>8.3} {:<3} {:>10}\n",
                    DIRECTIONS[k], b.rms, DIRECTION_UNITS[k], b.effort_rms, DIRECTION_UNITS[k], rel
                ));
            }
        };
        s.push_str(&format!(
            "physical consistency, smallest eigenvalue of the pseudo-inertia (>= 0: physical): TLS set {:.3e} kg.m^2, this estimate {:.3e} kg.m^2{}\n\n",
            self.consistency.0,
            self.consistency.1,
            if o.method == IdentMethod::Consistent {
                format!(" (solver {}; not identified: the file's values)", name(&o.solver))
            } else {
                String::new()
            }
        ));
        table(&mut s, "residuals on the identification flight (T4.1)", &self.residuals);
        if let Some(v) = &self.validation {
            s.push('\n');
            table(&mut s, "cross-validation residuals (T4.4)", v);
        }
        if let Some(w) = &self.windows {
            s.push_str(&format!(
                "\nk_t on sliding windows of {} s (TLS, all eleven unknowns)\n{:>8} {:>12} {:>8}{}\n",
                o.window.unwrap_or(0.0),
                "t (s)",
                "k_t",
                "sigma%",
                if truth.is_some() { "        truth  error%" } else { "" }
            ));
            for r in w {
                s.push_str(&format!(
                    "{:>8.2} {:>12.5e} {:>8.3}",
                    r.t_mid,
                    r.k_t,
                    100.0 * r.sigma / r.k_t.abs()
                ));
                if let Some(t) = r.truth {
                    s.push_str(&format!(" {:>12.5e} {:>7.3}", t, 100.0 * (r.k_t - t) / t));
                }
                s.push('\n');
            }
        }
        s
    }

    /// The robot file (`robot_text`, named `robot_name`) with this drone's identified
    /// values: the drone body's `first_moment` and `inertia` (Khalil, at the body frame's
    /// origin, body axes; any `com`/`inertia_com` lines replaced) and the rotors' `k_t`,
    /// `k_d`, each with a comment giving σ or saying the value was kept from the input.
    pub fn robot_file(&self, robot_text: &str, model: &Model) -> Result<String, String> {
        let di = model
            .drones
            .iter()
            .position(|d| d.name == self.drone)
            .ok_or_else(|| format!("no drone {}", self.drone))?;
        let d = &model.drones[di];
        let Attachment::Rigid {
            body, rotation, origin, ..
        } = d.attachment
        else {
            return Err("--out: only rigid drones (a drone body with [body.inertia]) are written".into());
        };
        let body_name = model.bodies[body].name.clone();
        let m = self.mass;
        let c = &self.chi;
        // F_d at D → body frame at its origin.
        let ms_d = Vector3::new(c[2], c[3], c[4]);
        let j_d = Matrix3::new(c[5], c[8], c[9], c[8], c[6], c[10], c[9], c[10], c[7]);
        let c_d = ms_d / m;
        let i_g_body = rotation * (j_d - steiner(m, &c_d)) * rotation.transpose();
        let c_body = origin + rotation * c_d;
        let i_o = i_g_body + steiner(m, &c_body);
        let ms_b = c_body * m;
        let note = |k: usize| -> String {
            match self.parameters[k].estimate {
                Some((_, sg, sp)) => format!("{} identified, sigma {:.2e} ({:.2} %)", DRONE_PARAMETERS[k], sg, sp),
                None => format!("{} kept from the input file", DRONE_PARAMETERS[k]),
            }
        };
        let header = format!(
            "# Identified by `fpr identify` from {} ({:?}, {:?}; mass {} kg known). In F_d at D:\n# {}.\n",
            self.options.log.display(),
            self.options.source,
            self.options.method,
            m,
            (2..11).map(&note).collect::<Vec<_>>().join("; ")
        );
        let inertia_lines = format!(
            "{header}first_moment = [{:e}, {:e}, {:e}]\ninertia = [{:e}, {:e}, {:e}, {:e}, {:e}, {:e}]\n",
            ms_b[0],
            ms_b[1],
            ms_b[2],
            i_o[(0, 0)],
            i_o[(1, 1)],
            i_o[(2, 2)],
            i_o[(0, 1)],
            i_o[(0, 2)],
            i_o[(1, 2)]
        );
        let edits = FileEdits {
            inertia: vec![(body_name.clone(), inertia_lines)],
            rotors: vec![(
                self.drone.clone(),
                Some(format!("k_t = {:e}  # {}\n", c[0], note(0))),
                Some(format!("k_d = {:e}  # {}\n", c[1], note(1))),
            )],
        };
        let out = edits.apply(robot_text)?;
        Ok(out)
    }
}

/// Edits of a robot file's text (`--out`), line-based so that every comment and key the
/// edits do not touch stays as written (a TOML serializer would drop the comments, which
/// carry the sources of the numbers: convention 9).
pub(crate) struct FileEdits {
    /// Per body name: the lines that replace its `[body.inertia]` keys `first_moment`,
    /// `inertia`, `com`, `inertia_com` (the `mass` line stays).
    pub inertia: Vec<(String, String)>,
    /// Per drone name: the lines that replace its `[drone.rotors]` `k_t` and `k_d` (None:
    /// kept).
    pub rotors: Vec<(String, Option<String>, Option<String>)>,
}

impl FileEdits {
    /// The edited text; an error naming what was not found.
    pub(crate) fn apply(&self, robot_text: &str) -> Result<String, String> {
        let mut out = String::with_capacity(robot_text.len() + 1024);
        // Track the current [[body]]/[[drone]] block's name and sub-table.
        let mut section = String::new();
        let mut block_name = String::new();
        let mut done_inertia = vec![false; self.inertia.len()];
        let mut done_rotor = vec![[false; 2]; self.rotors.len()];
        for line in robot_text.lines() {
            let tl = line.trim();
            if tl.starts_with('[') {
                section = tl.to_owned();
                if tl == "[[body]]" || tl == "[[drone]]" {
                    block_name.clear();
                }
            } else if let Some(v) = tl.strip_prefix("name") {
                let v = v.trim_start();
                if let Some(v) = v.strip_prefix('=') {
                    block_name = v.trim().trim_matches('"').to_owned();
                }
            }
            let key = tl.split('=').next().unwrap_or("").trim();
            if section == "[body.inertia]"
                && ["first_moment", "inertia", "com", "inertia_com"].contains(&key)
                && let Some(i) = self.inertia.iter().position(|(b, _)| *b == block_name)
            {
                if !done_inertia[i] {
                    out.push_str(&self.inertia[i].1);
                    done_inertia[i] = true;
                }
                continue;
            }
            if section == "[drone.rotors]"
                && let Some(i) = self.rotors.iter().position(|(d, _, _)| *d == block_name)
            {
                let (_, kt, kd) = &self.rotors[i];
                let slot = match key {
                    "k_t" => Some((0, kt)),
                    "k_d" => Some((1, kd)),
                    _ => None,
                };
                if let Some((j, Some(text))) = slot {
                    out.push_str(text);
                    done_rotor[i][j] = true;
                    continue;
                }
            }
            out.push_str(line);
            out.push('\n');
        }
        for (i, (b, _)) in self.inertia.iter().enumerate() {
            if !done_inertia[i] {
                return Err(format!(
                    "--out: could not find the inertia of body {b} in the robot file"
                ));
            }
        }
        for (i, (d, kt, kd)) in self.rotors.iter().enumerate() {
            if (kt.is_some() && !done_rotor[i][0]) || (kd.is_some() && !done_rotor[i][1]) {
                return Err(format!(
                    "--out: could not find the rotors (k_t, k_d) of drone {d} in the robot file"
                ));
            }
        }
        Ok(out)
    }
}

/// `fpr identify`: runs [`identify`], prints the tables, writes `--out`. Returns the
/// process exit code (0, or 1 with the error on stderr).
pub fn run(opts: &IdentifyOptions, out: Option<&Path>) -> Result<Identification, IdentifyError> {
    let start = std::time::Instant::now();
    let id = identify(opts)?;
    print!("{}", id.tables());
    println!("\nidentify: {:.2} s", start.elapsed().as_secs_f64());
    if let Some(path) = out {
        let src = crate::scenario::robot_source(&opts.robot).map_err(|e| IdentifyError::Robot {
            robot: opts.robot.clone(),
            message: e.to_string(),
        })?;
        let (model, _) = fpr_core::parse::load_str(&src.text, &src.name).map_err(|e| IdentifyError::Robot {
            robot: opts.robot.clone(),
            message: e.to_string(),
        })?;
        let file = path.display().to_string();
        let text = id
            .robot_file(&src.text, &model)
            .map_err(|message| IdentifyError::Write {
                file: file.clone(),
                message,
            })?;
        fpr_core::parse::load_str(&text, &file).map_err(|e| IdentifyError::Write {
            file: file.clone(),
            message: format!("the identified robot does not load: {e}"),
        })?;
        std::fs::write(path, text).map_err(|e| IdentifyError::Write {
            file: file.clone(),
            message: format!("cannot write: {e}"),
        })?;
        println!("identified robot written to {file}");
    }
    Ok(id)
}
