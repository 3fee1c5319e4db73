//! Daemon configuration (`--config file.toml`; every field optional, defaults below).
//!
//! ```toml
//! [loop]
//! period = 0.001        # s, control period (1 kHz)
//! grace = 0.0008        # s a tick waits past its nominal instant for the IMU samples
//! wake_margin = 0.0004  # s the loop wakes before the nominal instant and polls
//!                       # (measured here: 0.4 ms halves the p99 latency of 0.2 ms;
//!                       # up to 0.00095 busy-polls almost the whole period: the lowest
//!                       # latency, for a dedicated CPU; with --fifo keep it ≤ 0.0009,
//!                       # inside the kernel's 95 % real-time budget)
//! lockstep = false      # SITL lock-step: tick only on IMU samples (waits up to driver_timeout)
//!
//! [failsafe]
//! mocap_timeout = 0.2     # s (sensor clock) without an accepted pose of a drone → hold, land
//! driver_timeout = 0.05   # s (wall clock) without any IMU sample → driver lost → hold, land
//! setpoint_timeout = 0.2  # s (daemon time) without a streamed setpoint → hold position
//! hold_time = 1.0         # s of hold after a failsafe before landing
//! max_distance = 20.0     # m: an estimate farther from the origin is a divergence
//! max_speed = 20.0        # m/s: an estimated speed above is a divergence
//! max_tilt = 1.0          # rad: a drone's estimated tilt beyond this (the angle of its
//! tilt_time = 0.3         # thrust axis from the vertical) for tilt_time s → disarm
//!
//! [flight]
//! assembly = "low"        # "low" (q2 > 0) or "high": the assembly mode at start
//! assembly_tracking = "inertia"  # the mode follows the robot through q2 = 0, carried
//!                         # on its rate (fpr_core::estimation::assembly; no jump in q), or
//!                         # "continuity" (q jumps at the switch), or "fixed"
//! takeoff_speed = 0.3     # m/s, peak climb rate of the take-off ramp
//! takeoff_min_time = 1.0  # s
//! landing_speed = 0.3     # m/s, peak descent rate
//! landing_min_time = 1.0  # s
//! landing_creep_speed = 0.2  # m/s: the reference goes on down below ground_z after the ramp
//! landing_creep_depth = 0.3  # m below ground_z at most
//! land_contact_thrust = 0.9  # ground contact: commanded thrust below this × the weight,
//! land_vertical_speed = 0.1  # m/s: every drone's estimated |v_z| below this,
//! land_contact_time = 0.3    # s: both held this long (then no horizontal correction)
//! land_landed_thrust = 0.8   # maybe landed: thrust below this × the weight,
//! land_horizontal_speed = 0.3  # m/s: every drone's horizontal speed below this, for
//!                            # land_contact_time more
//! touchdown_time = 0.5       # s maybe-landed before landed: disarm (crate::land)
//! landing_timeout = 10.0     # s after the ramp reached ground_z: disarm anyway
//! # ground_z = 0.45       # m, joint-point height at touch-down (default: height at take-off)
//! # trajectory = "../trajectories/experiment_54s.toml"  # relative to this file
//!
//! [limits]                 # sample plausibility (crate::validate::Limits)
//! gyro_max = 35.0          # rad/s per axis
//! accel_max = 160.0        # m/s² per axis
//! position_max = 50.0      # m from the origin
//! quaternion_tolerance = 0.05
//! mocap_max_age = 0.1      # s a pose may be older than the newest IMU sample
//! max_ahead = 0.02         # s a pose may be ahead of the newest IMU sample
//! imu_max_jump = 0.05      # s an IMU sample may jump ahead of the drone's last one
//!                          # (more: stale, unless 5 consecutive samples confirm it)
//! imu_max_ahead = 0.0005   # s an IMU sample or a pose may be stamped ahead of the daemon's
//!                          # CLOCK_MONOTONIC at reception (real time only: lock-step
//!                          # SITL stamps with simulated time); more: stale, so that a
//!                          # forged future stamp cannot lock out the genuine stream
//!
//! [log]
//! queue = 8192            # records; a full queue drops (and counts) records
//! flush_period = 0.2      # s between flushes: at most that much is lost on a kill
//!
//! [observer]              # external-wrench observer (fpr_core::estimation::wrench_observer),
//!                         # run after the commands are out; its estimate in DaemonStatus.v3
//! model = "full"          # "full" (the whole tree: rigid drones off their pivots, the
//!                         # two-drone robots), "decoupled" (M_t, c_t on q_p) or "off"
//! gain = 15.0             # 1/s, K_o: a step of force shows as 1 − e^(−K_o t)
//! # body = "arm2"         # the wrench at a point of this body (a robot file's body name)
//! # point = [0.0, 0.0, 0.0]  # m, the point in that body's frame
//! ```

use crate::validate::Limits;
use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// Why a configuration was refused ([`DaemonConfig::load`], [`DaemonConfig::parse`],
/// [`DaemonConfig::validate`]). Every variant names the file; [`fmt::Display`] also
/// names the field and the value.
#[derive(Debug)]
pub enum ConfigError {
    /// The file could not be read.
    Read {
        /// File, as given.
        file: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Not TOML, an unknown field, or a value of the wrong type (toml's diagnosis).
    Parse {
        /// File (or the name given to [`DaemonConfig::parse`]).
        file: String,
        /// Dotted path of the table or field toml was reading (`failsafe`,
        /// `loop.period`), if any.
        field: Option<String>,
        /// The text toml points at, as written (the unknown key, the mistyped value, the
        /// offending token), if any.
        value: Option<String>,
        /// 1-based line and column of that text, if known.
        position: Option<(usize, usize)>,
        /// toml's message (one line).
        message: String,
    },
    /// A value of the right type out of its range, or inconsistent with another one.
    Value {
        /// File (or `<defaults>`).
        file: String,
        /// Dotted path of the field, e.g. `loop.period`.
        field: String,
        /// The value as written in the file (the effective value if the file does not
        /// set it, e.g. a default in conflict with a written field).
        value: String,
        /// What the field must be, e.g. `positive and finite`.
        expected: String,
    },
}

impl ConfigError {
    /// The file the error is about.
    pub fn file(&self) -> &str {
        match self {
            Self::Read { file, .. } | Self::Parse { file, .. } | Self::Value { file, .. } => file,
        }
    }

    fn from_toml(file: &str, text: &str, e: &toml::de::Error) -> Self {
        // toml's key path is only printed without the input attached.
        let mut bare = e.clone();
        bare.set_input(None);
        let field = bare.to_string().lines().find_map(|l| {
            l.strip_prefix("in `")
                .and_then(|l| l.strip_suffix('`'))
                .map(String::from)
        });
        let span = e.span().filter(|s| s.start <= s.end && s.end <= text.len());
        let value = span
            .clone()
            .and_then(|s| text.get(s))
            .map(|v| v.trim().to_string())
            .filter(|v| !v.is_empty());
        let position = span.and_then(|s| {
            let before = text.get(..s.start)?;
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            Some((line, column))
        });
        Self::Parse {
            file: file.into(),
            field,
            value,
            position,
            message: e.message().trim_end().replace('\n', " "),
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Read { file, source } => write!(f, "{file}: cannot read: {source}"),
            Self::Parse {
                file,
                field,
                value,
                position,
                message,
            } => {
                write!(f, "{file}")?;
                if let Some((l, c)) = position {
                    write!(f, ":{l}:{c}")?;
                }
                write!(f, ":")?;
                if let Some(k) = field {
                    write!(f, " in `{k}`")?;
                }
                if let Some(v) = value {
                    write!(f, " at `{v}`")?;
                }
                write!(f, ": {message}")
            }
            Self::Value {
                file,
                field,
                value,
                expected,
            } => write!(f, "{file}: field `{field}` = {value}: must be {expected}"),
        }
    }
}

impl std::error::Error for ConfigError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Read { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// The text of the value at dotted `path` in `table` (parsed from `text`), as written
/// (`None` if the file does not set it).
fn written(text: &str, table: &toml::de::DeTable<'_>, path: &str) -> Option<String> {
    let (head, rest) = match path.split_once('.') {
        Some((h, r)) => (h, Some(r)),
        None => (path, None),
    };
    let (_, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == head)?;
    match rest {
        Some(r) => written(text, v.get_ref().as_table()?, r),
        None => text.get(v.span()).map(|t| t.trim().to_string()),
    }
}

/// `[loop]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    /// Control period, s.
    pub period: f64,
    /// Wait past the nominal instant for the IMU samples, s.
    pub grace: f64,
    /// Wake-up margin before the nominal instant, s.
    pub wake_margin: f64,
    /// Tick only on IMU samples (SITL lock-step).
    pub lockstep: bool,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            period: 0.001,
            grace: 0.0008,
            wake_margin: 0.0004,
            lockstep: false,
        }
    }
}

/// `[failsafe]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FailsafeConfig {
    /// Motion-capture timeout, s (sensor clock).
    pub mocap_timeout: f64,
    /// Driver timeout, s (wall clock).
    pub driver_timeout: f64,
    /// Setpoint-stream timeout, s.
    pub setpoint_timeout: f64,
    /// Hold before landing after a failsafe, s.
    pub hold_time: f64,
    /// Divergence: largest plausible distance of an estimate from the origin, m.
    pub max_distance: f64,
    /// Divergence: largest plausible estimated speed, m/s.
    pub max_speed: f64,
    /// Crash: the largest tilt of a drone's thrust axis from the vertical, rad, before the
    /// tilt failsafe ([`crate::messages::failsafe::TILTED`]) disarms (PX4's attitude
    /// failure detector: 60° for 0.3 s; the experiment's drones stay within 0.3 rad).
    pub max_tilt: f64,
    /// Crash: how long the tilt must stay beyond [`FailsafeConfig::max_tilt`], s.
    pub tilt_time: f64,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            mocap_timeout: 0.2,
            driver_timeout: 0.05,
            setpoint_timeout: 0.2,
            hold_time: 1.0,
            max_distance: 20.0,
            max_speed: 20.0,
            max_tilt: 1.0,
            tilt_time: 0.3,
        }
    }
}

/// `[flight]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlightConfig {
    /// `"low"` or `"high"` assembly mode (at start).
    pub assembly: String,
    /// How the estimator's assembly mode follows the robot: `"inertia"` (default, as the
    /// simulator's; [`fpr_core::estimation::ModeTracking::Inertia`]: the mode carried on
    /// `q̇_2` through the zone around `q_2 = 0`, `q`, `q̇` continuous through the switch;
    /// on the crossing plant the daemon's flight core steps `q_2` by 0.0007 rad at the
    /// switch against 0.254 with continuity), `"continuity"`
    /// ([`fpr_core::estimation::ModeTracking::Continuity`], its zone from the EKF's
    /// motion-capture figures: the switch after the crossing, `q` jumps by the branch gap
    /// there) or `"fixed"` (the declared mode for the whole flight). Tracking is the
    /// default because it is the fixed mode wherever the robot stays away from the
    /// singularity (outside the zone, `|q_2|` ≳ 0.2–0.3 rad for the robot files, the mode
    /// cannot change), while a fixed mode after a crossing is the mirrored `q` — a
    /// controller acting on it pushes the robot the wrong way. Inertia became the default
    /// on 2026-12-18 after the real-time SITL flight of tests/sitl.rs passed with it 3 times
    /// of 3 on a quiet machine (a drone had flipped twice with it in an earlier session;
    /// under heavy load the continuity tracking's flight fails too).
    pub assembly_tracking: String,
    /// Take-off peak climb rate, m/s.
    pub takeoff_speed: f64,
    /// Shortest take-off, s.
    pub takeoff_min_time: f64,
    /// Landing peak descent rate, m/s.
    pub landing_speed: f64,
    /// Shortest landing, s.
    pub landing_min_time: f64,
    /// Time maybe-landed must hold before the landing is landed and the robot disarmed,
    /// s ([`crate::land::LandParams::landed_time`]).
    pub touchdown_time: f64,
    /// See [`crate::land::LandParams::creep_speed`], m/s.
    pub landing_creep_speed: f64,
    /// See [`crate::land::LandParams::creep_depth`], m.
    pub landing_creep_depth: f64,
    /// See [`crate::land::LandParams::contact_thrust`] (fraction of the weight).
    pub land_contact_thrust: f64,
    /// See [`crate::land::LandParams::landed_thrust`] (fraction of the weight).
    pub land_landed_thrust: f64,
    /// See [`crate::land::LandParams::vertical_speed`], m/s.
    pub land_vertical_speed: f64,
    /// See [`crate::land::LandParams::horizontal_speed`], m/s.
    pub land_horizontal_speed: f64,
    /// See [`crate::land::LandParams::contact_time`], s.
    pub land_contact_time: f64,
    /// See [`crate::land::LandParams::timeout`], s.
    pub landing_timeout: f64,
    /// Joint-point height at touch-down, m (`None`: the height at take-off).
    pub ground_z: Option<f64>,
    /// Trajectory file (relative to the configuration file).
    pub trajectory: Option<PathBuf>,
}

impl Default for FlightConfig {
    fn default() -> Self {
        Self {
            assembly: "low".into(),
            assembly_tracking: "inertia".into(),
            takeoff_speed: 0.3,
            takeoff_min_time: 1.0,
            landing_speed: 0.3,
            landing_min_time: 1.0,
            touchdown_time: 0.5,
            landing_creep_speed: 0.2,
            landing_creep_depth: 0.3,
            land_contact_thrust: 0.9,
            land_landed_thrust: 0.8,
            land_vertical_speed: 0.1,
            land_horizontal_speed: 0.3,
            land_contact_time: 0.3,
            landing_timeout: 10.0,
            ground_z: None,
            trajectory: None,
        }
    }
}

impl FlightConfig {
    /// The land detector's constants of these fields.
    pub fn land_params(&self) -> crate::land::LandParams {
        crate::land::LandParams {
            creep_speed: self.landing_creep_speed,
            creep_depth: self.landing_creep_depth,
            contact_thrust: self.land_contact_thrust,
            landed_thrust: self.land_landed_thrust,
            vertical_speed: self.land_vertical_speed,
            horizontal_speed: self.land_horizontal_speed,
            contact_time: self.land_contact_time,
            landed_time: self.touchdown_time,
            timeout: self.landing_timeout,
        }
    }
}

/// `[limits]` as written in the file.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// See [`Limits::gyro_max`].
    pub gyro_max: f64,
    /// See [`Limits::accel_max`].
    pub accel_max: f64,
    /// See [`Limits::position_max`].
    pub position_max: f64,
    /// See [`Limits::quaternion_tolerance`].
    pub quaternion_tolerance: f64,
    /// See [`Limits::mocap_max_age`].
    pub mocap_max_age: f64,
    /// See [`Limits::max_ahead`].
    pub max_ahead: f64,
    /// See [`Limits::imu_max_jump`].
    pub imu_max_jump: f64,
    /// See [`Limits::imu_max_ahead`].
    pub imu_max_ahead: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        let l = Limits::default();
        Self {
            gyro_max: l.gyro_max,
            accel_max: l.accel_max,
            position_max: l.position_max,
            quaternion_tolerance: l.quaternion_tolerance,
            mocap_max_age: l.mocap_max_age,
            max_ahead: l.max_ahead,
            imu_max_jump: l.imu_max_jump,
            imu_max_ahead: l.imu_max_ahead,
        }
    }
}

impl LimitsConfig {
    /// As [`Limits`].
    pub fn limits(&self) -> Limits {
        Limits {
            gyro_max: self.gyro_max,
            accel_max: self.accel_max,
            position_max: self.position_max,
            quaternion_tolerance: self.quaternion_tolerance,
            mocap_max_age: self.mocap_max_age,
            max_ahead: self.max_ahead,
            imu_max_jump: self.imu_max_jump,
            imu_max_ahead: self.imu_max_ahead,
        }
    }
}

/// `[log]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Queue capacity, records.
    pub queue: usize,
    /// Flush period, s.
    pub flush_period: f64,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            queue: 8192,
            flush_period: 0.2,
        }
    }
}

/// `[observer]`: the external-wrench observer.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObserverConfig {
    /// `"full"` ([`fpr_core::estimation::wrench_observer::ObserverModel::Full`], the
    /// default: the daemon's two-drone robots have rigid drones 25 cm off their pivots,
    /// whose inertia the decoupled model lacks — 1.6 N of phantom force in free flight on
    /// the prototype), `"decoupled"` or `"off"`.
    pub model: String,
    /// Gain `K_o`, 1/s (the core's default, 15: 95 % of a step within 0.2 s).
    pub gain: f64,
    /// Name of the body (robot file) whose point's wrench is reported; `None`: none.
    pub body: Option<String>,
    /// The point in that body's DHKK frame, m.
    pub point: [f64; 3],
}

impl Default for ObserverConfig {
    fn default() -> Self {
        Self {
            model: "full".into(),
            gain: fpr_core::estimation::wrench_observer::WrenchObserverParams::DEFAULT.gain,
            body: None,
            point: [0.0; 3],
        }
    }
}

impl ObserverConfig {
    /// The observer's parameters; `None` for `"off"`. The model name is checked by
    /// [`DaemonConfig::validate`].
    pub fn params(&self) -> Option<fpr_core::estimation::wrench_observer::WrenchObserverParams> {
        use fpr_core::estimation::wrench_observer::{ObserverModel, WrenchObserverParams};
        let model = match self.model.as_str() {
            "full" => ObserverModel::Full,
            "decoupled" => ObserverModel::Decoupled,
            _ => return None,
        };
        Some(WrenchObserverParams { gain: self.gain, model })
    }
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// `[loop]`.
    #[serde(rename = "loop")]
    pub schedule: LoopConfig,
    /// `[failsafe]`.
    pub failsafe: FailsafeConfig,
    /// `[flight]`.
    pub flight: FlightConfig,
    /// `[limits]`.
    pub limits: LimitsConfig,
    /// `[log]`.
    pub log: LogConfig,
    /// `[observer]`.
    pub observer: ObserverConfig,
}

impl DaemonConfig {
    /// Parses `text` (named `file` in errors); a relative `flight.trajectory` is resolved
    /// against `base`. Values out of range are reported as written in `text`.
    pub fn parse(text: &str, file: &str, base: Option<&Path>) -> Result<Self, ConfigError> {
        let mut c: Self = toml::from_str(text).map_err(|e| ConfigError::from_toml(file, text, &e))?;
        if let (Some(t), Some(b)) = (&c.flight.trajectory, base)
            && t.is_relative()
        {
            c.flight.trajectory = Some(b.join(t));
        }
        c.validate(file).map_err(|e| match e {
            ConfigError::Value {
                file,
                field,
                value,
                expected,
            } => {
                // `text` parsed above, so it parses again.
                let value = toml::de::DeTable::parse(text)
                    .ok()
                    .and_then(|t| written(text, t.get_ref(), &field))
                    .unwrap_or(value);
                ConfigError::Value {
                    file,
                    field,
                    value,
                    expected,
                }
            }
            e => e,
        })?;
        Ok(c)
    }

    /// Reads and parses a file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: name.clone(),
            source,
        })?;
        Self::parse(&text, &name, path.parent())
    }

    /// Checks every value (positive, finite, consistent); the first bad one is a
    /// [`ConfigError::Value`] (its value formatted from `self`).
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |field: &str, value: String, expected: String| ConfigError::Value {
            file: file.into(),
            field: field.into(),
            value,
            expected,
        };
        let s = &self.schedule;
        let f = &self.failsafe;
        let fl = &self.flight;
        let l = &self.limits;
        for (name, v) in [
            ("loop.period", s.period),
            ("failsafe.mocap_timeout", f.mocap_timeout),
            ("failsafe.driver_timeout", f.driver_timeout),
            ("failsafe.setpoint_timeout", f.setpoint_timeout),
            ("failsafe.max_distance", f.max_distance),
            ("failsafe.max_speed", f.max_speed),
            ("failsafe.max_tilt", f.max_tilt),
            ("flight.takeoff_speed", fl.takeoff_speed),
            ("flight.landing_speed", fl.landing_speed),
            ("flight.landing_creep_speed", fl.landing_creep_speed),
            ("flight.land_contact_thrust", fl.land_contact_thrust),
            ("flight.land_landed_thrust", fl.land_landed_thrust),
            ("flight.land_vertical_speed", fl.land_vertical_speed),
            ("flight.land_horizontal_speed", fl.land_horizontal_speed),
            ("flight.landing_timeout", fl.landing_timeout),
            ("limits.gyro_max", l.gyro_max),
            ("limits.accel_max", l.accel_max),
            ("limits.position_max", l.position_max),
            ("limits.quaternion_tolerance", l.quaternion_tolerance),
            ("limits.mocap_max_age", l.mocap_max_age),
            ("limits.max_ahead", l.max_ahead),
            ("limits.imu_max_jump", l.imu_max_jump),
            ("log.flush_period", self.log.flush_period),
            ("observer.gain", self.observer.gain),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, format!("{v:?}"), "positive and finite".into()));
            }
        }
        for (name, v) in [
            ("loop.grace", s.grace),
            ("loop.wake_margin", s.wake_margin),
            ("failsafe.hold_time", f.hold_time),
            ("failsafe.tilt_time", f.tilt_time),
            ("flight.takeoff_min_time", fl.takeoff_min_time),
            ("flight.landing_min_time", fl.landing_min_time),
            ("flight.touchdown_time", fl.touchdown_time),
            ("flight.landing_creep_depth", fl.landing_creep_depth),
            ("flight.land_contact_time", fl.land_contact_time),
            ("limits.imu_max_ahead", l.imu_max_ahead),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(name, format!("{v:?}"), "non-negative and finite".into()));
            }
        }
        if s.period > 0.1 {
            return Err(bad("loop.period", format!("{:?}", s.period), "at most 0.1 s".into()));
        }
        if s.wake_margin > s.period {
            return Err(bad(
                "loop.wake_margin",
                format!("{:?}", s.wake_margin),
                format!("at most loop.period ({:?} s)", s.period),
            ));
        }
        if fl.land_contact_thrust > 1.0 {
            return Err(bad(
                "flight.land_contact_thrust",
                format!("{:?}", fl.land_contact_thrust),
                "at most 1 (a fraction of the weight: above it the robot climbs)".into(),
            ));
        }
        if fl.land_landed_thrust > fl.land_contact_thrust {
            return Err(bad(
                "flight.land_landed_thrust",
                format!("{:?}", fl.land_landed_thrust),
                format!("at most flight.land_contact_thrust ({:?})", fl.land_contact_thrust),
            ));
        }
        if let Some(z) = fl.ground_z
            && !z.is_finite()
        {
            return Err(bad("flight.ground_z", format!("{z:?}"), "finite".into()));
        }
        if !["low", "high"].contains(&fl.assembly.as_str()) {
            return Err(bad(
                "flight.assembly",
                format!("{:?}", fl.assembly),
                "\"low\" or \"high\"".into(),
            ));
        }
        if !["inertia", "continuity", "fixed"].contains(&fl.assembly_tracking.as_str()) {
            return Err(bad(
                "flight.assembly_tracking",
                format!("{:?}", fl.assembly_tracking),
                "\"inertia\", \"continuity\" or \"fixed\"".into(),
            ));
        }
        if !["full", "decoupled", "off"].contains(&self.observer.model.as_str()) {
            return Err(bad(
                "observer.model",
                format!("{:?}", self.observer.model),
                "\"full\", \"decoupled\" or \"off\"".into(),
            ));
        }
        if !self.observer.point.iter().all(|v| v.is_finite()) {
            return Err(bad(
                "observer.point",
                format!("{:?}", self.observer.point),
                "finite coordinates, m".into(),
            ));
        }
        if self.log.queue == 0 {
            return Err(bad("log.queue", "0".into(), "at least 1".into()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_gives_the_defaults() {
        let c = DaemonConfig::parse("", "c.toml", None).unwrap();
        assert_eq!(c, DaemonConfig::default());
        assert_eq!(c.schedule.period, 0.001);
        assert_eq!(c.failsafe.hold_time, 1.0);
    }

    #[test]
    fn the_documented_example_is_the_defaults() {
        // The TOML block of the module documentation, read from the source: an
        // independent statement of the defaults.
        let src = include_str!("config.rs");
        let block: String = src
            .lines()
            .skip_while(|l| *l != "//! ```toml")
            .skip(1)
            .take_while(|l| *l != "//! ```")
            .map(|l| format!("{}\n", l.strip_prefix("//!").unwrap_or(l).trim_start()))
            .collect();
        assert!(block.contains("imu_max_ahead = 0.0005"), "{block}");
        let c = DaemonConfig::parse(&block, "doc", None).unwrap();
        assert_eq!(c, DaemonConfig::default());
        assert_eq!(c.limits.limits(), Limits::default());
    }

    #[test]
    fn fields_are_read_and_paths_resolved() {
        let c = DaemonConfig::parse(
            "[loop]\nlockstep = true\n[failsafe]\nmocap_timeout = 0.3\n[flight]\ntrajectory = \"t.toml\"\nassembly = \"high\"\nassembly_tracking = \"fixed\"\n",
            "c.toml",
            Some(Path::new("/etc/fpr")),
        )
        .unwrap();
        assert!(c.schedule.lockstep);
        assert_eq!(c.failsafe.mocap_timeout, 0.3);
        assert_eq!(c.flight.trajectory.as_deref(), Some(Path::new("/etc/fpr/t.toml")));
        assert_eq!(c.flight.assembly, "high");
        assert_eq!(c.flight.assembly_tracking, "fixed");
        assert_eq!(DaemonConfig::default().flight.assembly_tracking, "inertia");
    }

    /// `e`'s message names `parts` (file, field, value…).
    fn names(e: &ConfigError, parts: &[&str]) {
        let m = e.to_string();
        for p in parts {
            assert!(m.contains(p), "`{p}` missing from: {m}");
        }
    }

    /// The configuration of the README's busy-poll latency row loads and changes only
    /// `loop.wake_margin`.
    #[test]
    fn the_busy_poll_example_configuration_loads() {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fpr-sim/examples/busy_poll.toml");
        let c = DaemonConfig::load(&p).unwrap_or_else(|e| panic!("{e}"));
        let mut want = DaemonConfig::default();
        want.schedule.wake_margin = 0.00095;
        assert_eq!(c.schedule.wake_margin, 0.00095);
        assert_eq!(format!("{c:?}"), format!("{want:?}"));
    }

    #[test]
    fn unreadable_file_is_a_read_error() {
        let p = std::env::temp_dir().join(format!("fpr-config-test-missing-{}/missing.toml", std::process::id()));
        let e = DaemonConfig::load(&p).unwrap_err();
        let file = p.display().to_string();
        match &e {
            ConfigError::Read { file: f, source } => {
                assert_eq!(f, &file);
                assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
            }
            other => panic!("not a read error: {other:?}"),
        }
        assert_eq!(e.file(), file);
        assert!(std::error::Error::source(&e).is_some());
        names(&e, &[&file, "cannot read"]);
    }

    #[test]
    fn unknown_field_is_a_parse_error_naming_table_key_and_line() {
        let e = DaemonConfig::parse("[failsafe]\nmocap_timeuot = 1.0\n", "c.toml", None).unwrap_err();
        match &e {
            ConfigError::Parse {
                file,
                field,
                value,
                position,
                message,
            } => {
                assert_eq!(file, "c.toml");
                assert_eq!(field.as_deref(), Some("failsafe"));
                assert_eq!(value.as_deref(), Some("mocap_timeuot"));
                assert_eq!(*position, Some((2, 1)));
                assert!(message.contains("unknown field"), "{message}");
            }
            other => panic!("not a parse error: {other:?}"),
        }
        names(&e, &["c.toml:2:1", "`failsafe`", "`mocap_timeuot`", "unknown field"]);
    }

    #[test]
    fn wrong_type_is_a_parse_error_naming_field_and_value() {
        let e = DaemonConfig::parse("[loop]\nperiod = \"fast\"\n", "c.toml", None).unwrap_err();
        match &e {
            ConfigError::Parse {
                file,
                field,
                value,
                position,
                ..
            } => {
                assert_eq!(file, "c.toml");
                assert_eq!(field.as_deref(), Some("loop.period"));
                assert_eq!(value.as_deref(), Some("\"fast\""));
                assert_eq!(*position, Some((2, 10)));
            }
            other => panic!("not a parse error: {other:?}"),
        }
        names(&e, &["c.toml", "loop.period", "\"fast\""]);
    }

    #[test]
    fn syntax_error_is_a_parse_error_with_its_position() {
        let e = DaemonConfig::parse("[loop]\nperiod = = 0.001\n", "c.toml", None).unwrap_err();
        match &e {
            ConfigError::Parse { file, position, .. } => {
                assert_eq!(file, "c.toml");
                assert_eq!(position.map(|p| p.0), Some(2), "{e}");
            }
            other => panic!("not a parse error: {other:?}"),
        }
        names(&e, &["c.toml:2:"]);
    }

    /// The [`ConfigError::Value`] of `text`: (field, value, expected).
    fn value_error(text: &str) -> (ConfigError, String, String, String) {
        let e = DaemonConfig::parse(text, "c.toml", None).unwrap_err();
        match &e {
            ConfigError::Value {
                file,
                field,
                value,
                expected,
            } => {
                assert_eq!(file, "c.toml");
                let t = (field.clone(), value.clone(), expected.clone());
                (e, t.0, t.1, t.2)
            }
            other => panic!("not a value error: {other:?}"),
        }
    }

    #[test]
    fn out_of_range_values_are_value_errors_naming_file_field_and_value_as_written() {
        // Written as `-1e0`: the message quotes the file, not a reformatted number.
        let (e, field, value, expected) = value_error("[failsafe]\nhold_time = -1e0\n");
        assert_eq!((field.as_str(), value.as_str()), ("failsafe.hold_time", "-1e0"));
        assert_eq!(expected, "non-negative and finite");
        names(&e, &["c.toml", "failsafe.hold_time", "-1e0"]);
        let (e, field, value, _) = value_error("[limits]\nimu_max_jump = nan\n");
        assert_eq!((field.as_str(), value.as_str()), ("limits.imu_max_jump", "nan"));
        names(&e, &["c.toml", "limits.imu_max_jump", "nan"]);
        let (e, field, value, _) = value_error("[flight]\nassembly = \"middle\"\n");
        assert_eq!((field.as_str(), value.as_str()), ("flight.assembly", "\"middle\""));
        names(&e, &["c.toml", "flight.assembly", "middle", "\"low\" or \"high\""]);
        let (e, field, value, _) = value_error("[flight]\nassembly_tracking = \"sign_sensor\"\n");
        assert_eq!(
            (field.as_str(), value.as_str()),
            ("flight.assembly_tracking", "\"sign_sensor\"")
        );
        names(
            &e,
            &[
                "c.toml",
                "flight.assembly_tracking",
                "sign_sensor",
                "\"inertia\", \"continuity\" or \"fixed\"",
            ],
        );
        // The land detector's thresholds: fractions of the weight, the landed one the lower.
        let (e, field, value, _) = value_error("[flight]\nland_contact_thrust = 1.2\n");
        assert_eq!((field.as_str(), value.as_str()), ("flight.land_contact_thrust", "1.2"));
        names(&e, &["c.toml", "flight.land_contact_thrust", "1.2", "at most 1"]);
        let (e, field, value, expected) = value_error("[flight]\nland_landed_thrust = 0.95\n");
        assert_eq!((field.as_str(), value.as_str()), ("flight.land_landed_thrust", "0.95"));
        assert!(
            expected.contains("flight.land_contact_thrust") && expected.contains("0.9"),
            "{expected}"
        );
        names(&e, &["c.toml", "flight.land_landed_thrust", "0.95"]);
        let (_, field, value, _) = value_error("[flight]\nlanding_creep_speed = 0\n");
        assert_eq!((field.as_str(), value.as_str()), ("flight.landing_creep_speed", "0"));
        let (_, field, value, _) = value_error("[flight]\nlanding_creep_depth = -0.1\n");
        assert_eq!((field.as_str(), value.as_str()), ("flight.landing_creep_depth", "-0.1"));
        let (e, field, value, _) = value_error("[log]\nqueue = 0\n");
        assert_eq!((field.as_str(), value.as_str()), ("log.queue", "0"));
        names(&e, &["c.toml", "log.queue", "= 0"]);
        let (_, field, value, _) = value_error("[loop]\nperiod = 0.5\n");
        assert_eq!((field.as_str(), value.as_str()), ("loop.period", "0.5"));
        // Inconsistent with a default: the written value, and the default it conflicts with.
        let (e, field, value, expected) = value_error("[loop]\nwake_margin = 0.01\n");
        assert_eq!((field.as_str(), value.as_str()), ("loop.wake_margin", "0.01"));
        assert!(
            expected.contains("loop.period") && expected.contains("0.001"),
            "{expected}"
        );
        names(&e, &["c.toml", "loop.wake_margin", "0.01", "loop.period"]);
        // The observer's table.
        let (e, field, value, _) = value_error("[observer]\nmodel = \"kalman\"\n");
        assert_eq!((field.as_str(), value.as_str()), ("observer.model", "\"kalman\""));
        names(&e, &["c.toml", "observer.model", "\"full\", \"decoupled\" or \"off\""]);
        let (_, field, value, _) = value_error("[observer]\ngain = -15\n");
        assert_eq!((field.as_str(), value.as_str()), ("observer.gain", "-15"));
        let (_, field, value, _) = value_error("[observer]\npoint = [0.0, inf, 0.0]\n");
        assert_eq!((field.as_str(), value.as_str()), ("observer.point", "[0.0, inf, 0.0]"));
        let c = DaemonConfig::parse("[observer]\nmodel = \"off\"\n", "c.toml", None).unwrap();
        assert_eq!(c.observer.params(), None);
        let c = DaemonConfig::parse("[observer]\nmodel = \"decoupled\"\ngain = 5\n", "c.toml", None).unwrap();
        let p = c.observer.params().unwrap();
        assert_eq!(
            (p.model, p.gain),
            (fpr_core::estimation::wrench_observer::ObserverModel::Decoupled, 5.0)
        );
    }

    #[test]
    fn validate_reports_the_effective_value() {
        let mut c = DaemonConfig::default();
        c.failsafe.max_speed = -3.5;
        let e = c.validate("<defaults>").unwrap_err();
        assert!(
            matches!(&e, ConfigError::Value { field, value, .. } if field == "failsafe.max_speed" && value == "-3.5"),
            "{e:?}"
        );
        names(&e, &["<defaults>", "failsafe.max_speed", "-3.5"]);
    }

    #[test]
    fn a_file_on_disk_names_its_path() {
        let dir = std::env::temp_dir().join(format!("fpr-config-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("daemon.toml");
        std::fs::write(&p, "[failsafe]\nmocap_timeout = 0.0\n").unwrap();
        let e = DaemonConfig::load(&p).unwrap_err();
        let _ = std::fs::remove_dir_all(&dir);
        assert!(matches!(e, ConfigError::Value { .. }), "{e:?}");
        names(&e, &[&p.display().to_string(), "failsafe.mocap_timeout", "0.0"]);
    }
}
