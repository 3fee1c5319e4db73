//! Daemon configuration (`--config file.toml`; every field optional, defaults below).
//!
//! ```toml
//! [loop]
//! period = 0.001        # s, control period (1 kHz)
//! grace = 0.0008        # s a tick waits past its nominal instant for the IMU samples
//! wake_margin = 0.0004  # s the loop wakes before the nominal instant and polls
//!                       # (measured here: 0.4 ms halves the p99 latency of 0.2 ms)
//! lockstep = false      # SITL lock-step: tick only on IMU samples (waits up to driver_timeout)
//!
//! [failsafe]
//! mocap_timeout = 0.2     # s (sensor clock) without an accepted pose of a drone → hold, land
//! driver_timeout = 0.05   # s (wall clock) without any IMU sample → driver lost → hold, land
//! setpoint_timeout = 0.2  # s (daemon time) without a streamed setpoint → hold position
//! hold_time = 1.0         # s of hold after a failsafe before landing
//! max_distance = 20.0     # m: an estimate farther from the origin is a divergence
//! max_speed = 20.0        # m/s: an estimated speed above is a divergence
//!
//! [flight]
//! assembly = "low"        # "low" (q2 > 0) or "high"
//! takeoff_speed = 0.3     # m/s, peak climb rate of the take-off ramp
//! takeoff_min_time = 1.0  # s
//! landing_speed = 0.3     # m/s, peak descent rate
//! landing_min_time = 1.0  # s
//! touchdown_time = 0.5    # s at ground height before disarming
//! # ground_z = 0.45       # m, joint-point height at touch-down (default: height at take-off)
//! # trajectory = "../trajectories/experiment_54s.toml"  # relative to this file
//!
//! [limits]                 # sample plausibility (crate::validate::Limits)
//! gyro_max = 35.0
//! accel_max = 160.0
//! position_max = 50.0
//! quaternion_tolerance = 0.05
//! mocap_max_age = 0.1
//! max_ahead = 0.02
//! imu_max_jump = 0.05
//!
//! [log]
//! queue = 8192            # records; a full queue drops (and counts) records
//! flush_period = 0.2      # s between flushes: at most that much is lost on a kill
//! ```

use crate::validate::Limits;
use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};

/// Why a configuration was refused (names the file, the field and the value).
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// File (or `<defaults>`).
    pub file: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.file, self.message)
    }
}

impl std::error::Error for ConfigError {}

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
        }
    }
}

/// `[flight]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlightConfig {
    /// `"low"` or `"high"` assembly mode.
    pub assembly: String,
    /// Take-off peak climb rate, m/s.
    pub takeoff_speed: f64,
    /// Shortest take-off, s.
    pub takeoff_min_time: f64,
    /// Landing peak descent rate, m/s.
    pub landing_speed: f64,
    /// Shortest landing, s.
    pub landing_min_time: f64,
    /// Time at ground height before disarming, s.
    pub touchdown_time: f64,
    /// Joint-point height at touch-down, m (`None`: the height at take-off).
    pub ground_z: Option<f64>,
    /// Trajectory file (relative to the configuration file).
    pub trajectory: Option<PathBuf>,
}

impl Default for FlightConfig {
    fn default() -> Self {
        Self {
            assembly: "low".into(),
            takeoff_speed: 0.3,
            takeoff_min_time: 1.0,
            landing_speed: 0.3,
            landing_min_time: 1.0,
            touchdown_time: 0.5,
            ground_z: None,
            trajectory: None,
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
}

impl DaemonConfig {
    /// Parses `text` (named `file` in errors); a relative `flight.trajectory` is resolved
    /// against `base`.
    pub fn parse(text: &str, file: &str, base: Option<&Path>) -> Result<Self, ConfigError> {
        let mut c: Self = toml::from_str(text).map_err(|e| ConfigError {
            file: file.into(),
            message: e.to_string().trim_end().replace('\n', " "),
        })?;
        if let (Some(t), Some(b)) = (&c.flight.trajectory, base)
            && t.is_relative()
        {
            c.flight.trajectory = Some(b.join(t));
        }
        c.validate(file)?;
        Ok(c)
    }

    /// Reads and parses a file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: name.clone(),
            message: e.to_string(),
        })?;
        Self::parse(&text, &name, path.parent())
    }

    /// Checks every value (positive, finite, consistent).
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |field: &str, v: f64, why: &str| ConfigError {
            file: file.into(),
            message: format!("field `{field}` = {v}: {why}"),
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
            ("flight.takeoff_speed", fl.takeoff_speed),
            ("flight.landing_speed", fl.landing_speed),
            ("limits.gyro_max", l.gyro_max),
            ("limits.accel_max", l.accel_max),
            ("limits.position_max", l.position_max),
            ("limits.quaternion_tolerance", l.quaternion_tolerance),
            ("limits.mocap_max_age", l.mocap_max_age),
            ("limits.max_ahead", l.max_ahead),
            ("limits.imu_max_jump", l.imu_max_jump),
            ("log.flush_period", self.log.flush_period),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(name, v, "must be positive and finite"));
            }
        }
        for (name, v) in [
            ("loop.grace", s.grace),
            ("loop.wake_margin", s.wake_margin),
            ("failsafe.hold_time", f.hold_time),
            ("flight.takeoff_min_time", fl.takeoff_min_time),
            ("flight.landing_min_time", fl.landing_min_time),
            ("flight.touchdown_time", fl.touchdown_time),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(name, v, "must be non-negative and finite"));
            }
        }
        if s.period > 0.1 {
            return Err(bad("loop.period", s.period, "longer than 0.1 s"));
        }
        if s.wake_margin > s.period {
            return Err(bad("loop.wake_margin", s.wake_margin, "longer than loop.period"));
        }
        if let Some(z) = fl.ground_z
            && !z.is_finite()
        {
            return Err(bad("flight.ground_z", z, "must be finite"));
        }
        if !["low", "high"].contains(&fl.assembly.as_str()) {
            return Err(ConfigError {
                file: file.into(),
                message: format!(
                    "field `flight.assembly` = {:?}: must be \"low\" or \"high\"",
                    fl.assembly
                ),
            });
        }
        if self.log.queue == 0 {
            return Err(bad("log.queue", 0.0, "must be at least 1"));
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
    fn fields_are_read_and_paths_resolved() {
        let c = DaemonConfig::parse(
            "[loop]\nlockstep = true\n[failsafe]\nmocap_timeout = 0.3\n[flight]\ntrajectory = \"t.toml\"\nassembly = \"high\"\n",
            "c.toml",
            Some(Path::new("/etc/fpr")),
        )
        .unwrap();
        assert!(c.schedule.lockstep);
        assert_eq!(c.failsafe.mocap_timeout, 0.3);
        assert_eq!(c.flight.trajectory.as_deref(), Some(Path::new("/etc/fpr/t.toml")));
        assert_eq!(c.flight.assembly, "high");
    }

    #[test]
    fn bad_values_name_file_field_and_value() {
        let e = DaemonConfig::parse("[failsafe]\nhold_time = -1.0\n", "c.toml", None).unwrap_err();
        assert_eq!(e.file, "c.toml");
        assert!(
            e.message.contains("failsafe.hold_time") && e.message.contains("-1"),
            "{e}"
        );
        let e = DaemonConfig::parse("[flight]\nassembly = \"middle\"\n", "c.toml", None).unwrap_err();
        assert!(
            e.message.contains("flight.assembly") && e.message.contains("middle"),
            "{e}"
        );
        let e = DaemonConfig::parse("[failsafe]\nmocap_timeuot = 1.0\n", "c.toml", None).unwrap_err();
        assert!(e.message.contains("mocap_timeuot"), "{e}");
        let e = DaemonConfig::parse("[loop]\nperiod = 0.001\nwake_margin = 0.01\n", "c.toml", None).unwrap_err();
        assert!(e.message.contains("loop.wake_margin"), "{e}");
    }
}
