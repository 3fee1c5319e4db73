//! Every message exchanged over shared memory by the daemon, the hardware (or
//! simulator) drivers, pilots and Python tools — the one place they are defined.
//!
//! Each payload is `#[repr(C)]`, `Copy` and [`ZeroCopySend`] with a versioned type
//! name (`fpr::<Name>.v<N>`: a layout change bumps the version, and iceoryx2 refuses
//! to connect ports of different versions). The first field is always `timestamp_ns`.
//!
//! # Clocks
//! Sensor timestamps (`timestamp_ns` of [`MocapPose`] and [`ImuSample`]) are in the
//! *sensor clock* of the driver: `CLOCK_MONOTONIC` of this machine for hardware and
//! real-time SITL, the simulated time for lock-step SITL. The daemon compares sensor
//! timestamps with each other (ordering, staleness of motion capture against the IMU
//! clock) and, in real time only (not lock-step), an IMU stamp with its own clock: a
//! sample stamped more than `limits.imu_max_ahead` ahead of the daemon's
//! `CLOCK_MONOTONIC` at reception is refused as stale (`fpr_daemon::validate`). Other
//! messages are stamped with the sender's `CLOCK_MONOTONIC`
//! ([`crate::clock::monotonic_ns`]) and are informative.
//!
//! # Frames
//! `F_o`: world frame, `z` up (gravity `[0, 0, −g]`). `F_d`: rotor frame of a drone
//! (origin `D`, `z_d` along the thrust), the frame the IMU is mounted in and the
//! frame motion capture tracks (as the EKF of annex B.2 assumes).

use iceoryx2::prelude::ZeroCopySend;

/// Largest number of drones (tracked bodies) a message can address.
pub const MAX_DRONES: usize = 4;

/// Pose of one tracked body (a drone's rotor frame) from motion capture (250 Hz on the
/// prototype, §4.1.2).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("fpr::MocapPose.v1")]
pub struct MocapPose {
    /// Instant the pose was true, ns, sensor clock (not the delivery time: latency is
    /// compensated by the estimator).
    pub timestamp_ns: u64,
    /// Sequence number of the publisher, per body, +1 per sample.
    pub seq: u64,
    /// Tracked body = drone index (0-based, `< MAX_DRONES`).
    pub body: u32,
    /// Reserved, 0 (the daemon rejects another value: a message it cannot read).
    pub reserved: u32,
    /// Position of the rotor-frame origin `D`, m, in `F_o`.
    pub position_m: [f64; 3],
    /// Attitude `ᵒR_d` as a unit quaternion `[x, y, z, w]` (rotates `F_d` vectors into
    /// `F_o`), dimensionless.
    pub orientation_xyzw: [f64; 4],
}

/// One IMU sample of a drone (1 kHz), axes of `F_d`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("fpr::ImuSample.v1")]
pub struct ImuSample {
    /// Instant of the sample, ns, sensor clock.
    pub timestamp_ns: u64,
    /// Sequence number of the publisher, per drone, +1 per sample.
    pub seq: u64,
    /// Drone index (0-based, `< MAX_DRONES`).
    pub drone: u32,
    /// Reserved, 0 (the daemon rejects another value: a message it cannot read).
    pub reserved: u32,
    /// Angular velocity of `F_d` relative to `F_o`, rad/s, in `F_d` (gyroscope).
    pub gyro_rad_s: [f64; 3],
    /// Specific force `R_dᵀ(a − g)`, m/s², in `F_d` (accelerometer; at rest ≈ `[0, 0, +g]`
    /// for a level drone).
    pub accel_m_s2: [f64; 3],
}

/// Rotor speed command of one drone, published by the daemon once per tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("fpr::MotorCommand.v1")]
pub struct MotorCommand {
    /// Publication instant, ns, the daemon's `CLOCK_MONOTONIC`.
    pub timestamp_ns: u64,
    /// Daemon tick number (the same for the commands of every drone of one tick).
    pub seq: u64,
    /// `seq` of the newest IMU sample this command was computed from (0: none yet); a
    /// lock-step driver waits for the command answering its sample.
    pub sample_seq: u64,
    /// `timestamp_ns` of that IMU sample, ns, sensor clock (for latency measurements).
    pub sample_timestamp_ns: u64,
    /// Drone index (0-based).
    pub drone: u32,
    /// [`crate::Mode`] of the daemon when the command was computed (as `u32`).
    pub mode: u32,
    /// Commanded speed of each rotor, rad/s, ≥ 0, within the rotor limits of the robot
    /// file (0 when disarmed).
    pub rotor_rad_s: [f64; 4],
}

/// What a [`ModeRequest`] asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Request {
    /// Disarmed → armed: rotors at idle speed (refused unless the estimator is healthy).
    Arm = 1,
    /// Armed → disarmed (refused in flight: land first).
    Disarm = 2,
    /// Armed → take-off.
    TakeOff = 3,
    /// Any flight mode → landing.
    Land = 4,
}

impl Request {
    /// From the wire value.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            1 => Self::Arm,
            2 => Self::Disarm,
            3 => Self::TakeOff,
            4 => Self::Land,
            _ => return None,
        })
    }
}

/// A pilot's arming / mode request.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("fpr::ModeRequest.v1")]
pub struct ModeRequest {
    /// Sending instant, ns, the sender's `CLOCK_MONOTONIC` (informative).
    pub timestamp_ns: u64,
    /// Sequence number of the sender (informative).
    pub seq: u64,
    /// [`Request`] as `u32`.
    pub request: u32,
    /// Reserved, 0 (the daemon rejects another value: a message it cannot read).
    pub reserved: u32,
}

/// Kind of a [`Setpoint`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum SetpointKind {
    /// Fly the daemon's configured trajectory (restarting it at time 0 if the robot is
    /// tracking); the other fields are ignored.
    Trajectory = 1,
    /// Streamed reference: `q_x`, its rates and accelerations. A stream must keep coming
    /// (see the `setpoint_timeout` failsafe: the robot holds position when it stops).
    Stream = 2,
}

impl SetpointKind {
    /// From the wire value.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            1 => Self::Trajectory,
            2 => Self::Stream,
            _ => return None,
        })
    }
}

/// Setpoint or trajectory selection for the tracking mode.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("fpr::Setpoint.v1")]
pub struct Setpoint {
    /// Sending instant, ns, the sender's `CLOCK_MONOTONIC` (informative).
    pub timestamp_ns: u64,
    /// Sequence number of the sender; must increase from one sample of the same
    /// publisher (iceoryx2 port) to the next (duplicates and older ones are rejected); a
    /// new publisher — a restarted pilot — starts its own sequence.
    pub seq: u64,
    /// [`SetpointKind`] as `u32`.
    pub kind: u32,
    /// Reserved, 0 (the daemon rejects another value: a message it cannot read).
    pub reserved: u32,
    /// Reference `q_x = [y_1 z_1 y_2 z_2]` of the joint points `O_1`, `O_3`, m, in the
    /// vertical plane `x = 0` of `F_o`.
    pub q_x_m: [f64; 4],
    /// `q̇_x`, m/s, `F_o` (the daemon refuses a setpoint with a component above its
    /// `failsafe.max_speed`).
    pub qd_x_m_s: [f64; 4],
    /// `q̈_x`, m/s², `F_o` (refused above the daemon's `limits.accel_max`).
    pub qdd_x_m_s2: [f64; 4],
}

/// Failsafe reasons, bits of [`DaemonStatus::failsafe`].
pub mod failsafe {
    /// Motion capture stale beyond `mocap_timeout`.
    pub const MOCAP_STALE: u32 = 1;
    /// Estimator diverged (non-finite or implausible estimate, coordinates not computable).
    pub const ESTIMATOR_DIVERGED: u32 = 1 << 1;
    /// Sensor driver lost (its node died, or no IMU sample within `driver_timeout`).
    pub const DRIVER_LOST: u32 = 1 << 2;
    /// SIGINT/SIGTERM received: landing before exit.
    pub const SHUTDOWN: u32 = 1 << 3;
    /// Setpoint stream lost (holding position; not latched).
    pub const SETPOINT_LOST: u32 = 1 << 4;
    /// A drone's estimated tilt stayed beyond `failsafe.max_tilt` for
    /// `failsafe.tilt_time`: the robot crashed or is flipping; disarmed at once, in any
    /// mode (latched).
    pub const TILTED: u32 = 1 << 5;
}

/// Bits of [`DaemonStatus::observer`] (the external-wrench observer). (v3)
pub mod observer {
    /// The observer runs (`[observer] model` is not `"off"`).
    pub const RUNNING: u32 = 1;
    /// [`super::DaemonStatus::external_tau`] is this tick's estimate (the robot's
    /// coordinates were estimated and the observer is initialised).
    pub const VALID: u32 = 1 << 1;
    /// [`super::DaemonStatus::external_force_n`] and `external_moment_nm` are this tick's
    /// wrench at `[observer] point`.
    pub const POINT: u32 = 1 << 2;
}

/// Index of each rejection reason in [`DaemonStatus::rejected_imu`] and
/// [`DaemonStatus::rejected_mocap`].
pub mod reject {
    /// A value is NaN or infinite.
    pub const NON_FINITE: usize = 0;
    /// A value is beyond the plausible range (config `limits`) or the index is unknown.
    pub const OUT_OF_RANGE: usize = 1;
    /// Older than the last accepted sample of the stream.
    pub const OUT_OF_ORDER: usize = 2;
    /// Same timestamp as the last accepted sample (a repeat).
    pub const DUPLICATE: usize = 3;
    /// Too old (mocap) or too far ahead (both) of the IMU clock.
    pub const STALE: usize = 4;
    /// Number of reasons.
    pub const COUNT: usize = 5;
}

/// Daemon status / heartbeat, published every tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("fpr::DaemonStatus.v3")]
pub struct DaemonStatus {
    /// Publication instant, ns, the daemon's `CLOCK_MONOTONIC`.
    pub timestamp_ns: u64,
    /// Tick number.
    pub seq: u64,
    /// Daemon time, s: ticks × period since start.
    pub time_s: f64,
    /// Sensor clock, s: newest accepted IMU timestamp since the first one after start or
    /// re-attachment (the estimator's clock; the simulated time in lock-step SITL).
    pub sensor_time_s: f64,
    /// [`crate::Mode`] as `u32`.
    pub mode: u32,
    /// Latched failsafe reasons ([`failsafe`] bits; 0: none).
    pub failsafe: u32,
    /// Estimator health: bit 0 every EKF initialized, bit 1 coordinates computed this
    /// tick, bit 2 motion capture fresh, bit 3 driver connected.
    pub estimator: u32,
    /// Controller flags of the last tick: bit 0 invalid input, 1 setpoint clamped,
    /// 2 vertical thrust clamped, 3 rotor saturated, 4 near singular.
    pub controller: u32,
    /// Time along the tracked reference, s (trajectory time while tracking).
    pub reference_time_s: f64,
    /// Estimated `q_x = [y_1 z_1 y_2 z_2]`, m, `F_o`.
    pub q_x_m: [f64; 4],
    /// Reference `q_x`, m, `F_o`.
    pub reference_q_x_m: [f64; 4],
    /// Compute time of the last tick (sensor read to command sent), ns.
    pub loop_last_ns: u64,
    /// Largest compute time so far, ns.
    pub loop_max_ns: u64,
    /// Loop jitter of the last tick: `|start − previous start − period|`, ns (tick starts
    /// follow the IMU samples, so this includes the driver's own jitter).
    pub jitter_last_ns: u64,
    /// Largest loop jitter so far, ns.
    pub jitter_max_ns: u64,
    /// Ticks whose compute time exceeded the period (each counted once, never
    /// accumulated into later deadlines).
    pub overruns: u64,
    /// Ticks run without a fresh IMU sample set (deadline fallback).
    pub imu_missed_ticks: u64,
    /// IMU samples accepted.
    pub accepted_imu: u64,
    /// Motion-capture samples accepted.
    pub accepted_mocap: u64,
    /// IMU samples rejected, per [`reject`] reason.
    pub rejected_imu: [u64; reject::COUNT],
    /// Motion-capture samples rejected, per [`reject`] reason.
    pub rejected_mocap: [u64; reject::COUNT],
    /// Setpoints and mode requests rejected (malformed, duplicate, not allowed now).
    pub rejected_requests: u64,
    /// Log records dropped because the log queue was full.
    pub log_dropped: u64,
    /// Times the sensor driver came back after being lost.
    pub driver_reattached: u64,
    /// Motion-capture corrections rejected by the estimator's gate.
    pub estimator_rejections: u64,
    /// Assembly mode of the estimator's geometric model: +1 the branch `q_2 > 0`
    /// ("low"), −1 the branch `q_2 < 0` ("high"); 0 before the first tick. (v2)
    pub assembly: i32,
    /// Reserved, 0 (explicit padding to 8 bytes). (v2)
    pub reserved: u32,
    /// Assembly-mode switches the estimator's tracking made since start (each crossing of
    /// `q_2 = 0` it followed; `flight.assembly_tracking`). (v2)
    pub mode_switches: u64,
    /// External generalized forces the daemon's wrench observer estimates (config
    /// `[observer]`, `fpr_core::estimation::wrench_observer`), N for prismatic and N·m
    /// for revolute coordinates: model `"full"` one per coordinate of `q` in the robot
    /// file's order, `"decoupled"` one per passive coordinate; the first
    /// [`DaemonStatus::external_len`] entries are used, the rest 0. Everything the
    /// controller's model does not explain counts (contact, pushes, payload, and the
    /// actuators' errors: motor lag, thrust coefficient). (v3)
    pub external_tau: [f64; 12],
    /// Entries of [`DaemonStatus::external_tau`] in use (0: observer off). (v3)
    pub external_len: u32,
    /// Observer flags ([`observer`] bits): running, estimate valid this tick, the wrench
    /// at `[observer] point` valid. (v3)
    pub observer: u32,
    /// The estimate as one force at `[observer] point`, N, world frame `F_o` (least
    /// squares; 0 without a point). (v3)
    pub external_force_n: [f64; 3],
    /// The estimate's moment about `[observer] point`, N·m, world frame `F_o` (0 without
    /// a point). (v3)
    pub external_moment_nm: [f64; 3],
    /// Ticks the observer refused (non-finite estimate; it holds its last value). (v3)
    pub observer_refused: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{offset_of, size_of};

    #[test]
    fn layouts_are_fixed_and_timestamp_first() {
        // The wire layout other languages mirror (`#[repr(C)]`, no implicit padding).
        assert_eq!(size_of::<MocapPose>(), 8 + 8 + 4 + 4 + 3 * 8 + 4 * 8);
        assert_eq!(size_of::<ImuSample>(), 8 + 8 + 4 + 4 + 3 * 8 + 3 * 8);
        assert_eq!(size_of::<MotorCommand>(), 4 * 8 + 4 + 4 + 4 * 8);
        assert_eq!(size_of::<ModeRequest>(), 8 + 8 + 4 + 4);
        assert_eq!(size_of::<Setpoint>(), 8 + 8 + 4 + 4 + 3 * 4 * 8);
        assert_eq!(offset_of!(MocapPose, timestamp_ns), 0);
        assert_eq!(offset_of!(ImuSample, timestamp_ns), 0);
        assert_eq!(offset_of!(MotorCommand, timestamp_ns), 0);
        assert_eq!(offset_of!(ModeRequest, timestamp_ns), 0);
        assert_eq!(offset_of!(Setpoint, timestamp_ns), 0);
        assert_eq!(offset_of!(DaemonStatus, timestamp_ns), 0);
        assert_eq!(offset_of!(MocapPose, position_m), 24);
        assert_eq!(offset_of!(ImuSample, gyro_rad_s), 24);
        assert_eq!(offset_of!(MotorCommand, rotor_rad_s), 40);
        // v1's 296 bytes, then v2's assembly (i32), reserved (u32), mode_switches (u64).
        assert_eq!(offset_of!(DaemonStatus, mode_switches) + 8, 296 + 4 + 4 + 8);
        assert_eq!(offset_of!(DaemonStatus, estimator_rejections), 288);
        assert_eq!(offset_of!(DaemonStatus, assembly), 296);
        assert_eq!(offset_of!(DaemonStatus, mode_switches), 304);
        // v3: external_tau (12 f64), external_len, observer (u32), force, moment, refused.
        assert_eq!(size_of::<DaemonStatus>(), 312 + 96 + 4 + 4 + 24 + 24 + 8);
        assert_eq!(offset_of!(DaemonStatus, external_tau), 312);
        assert_eq!(offset_of!(DaemonStatus, external_len), 408);
        assert_eq!(offset_of!(DaemonStatus, external_force_n), 416);
        assert_eq!(offset_of!(DaemonStatus, observer_refused), 464);
    }

    #[test]
    fn wire_enums_round_trip() {
        for r in [Request::Arm, Request::Disarm, Request::TakeOff, Request::Land] {
            assert_eq!(Request::from_u32(r as u32), Some(r));
        }
        assert_eq!(Request::from_u32(0), None);
        assert_eq!(Request::from_u32(5), None);
        for k in [SetpointKind::Trajectory, SetpointKind::Stream] {
            assert_eq!(SetpointKind::from_u32(k as u32), Some(k));
        }
        assert_eq!(SetpointKind::from_u32(3), None);
    }
}
