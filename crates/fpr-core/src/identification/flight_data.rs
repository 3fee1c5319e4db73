//! The two data sources of §4.2.2 turned into identification samples: motion capture
//! and IMU, for one drone ([`DroneSample`]) or the whole robot (`x, ẋ, ẍ` for
//! [`super::robot::RobotSample`]); then the parallel decimation of a stacked system
//! (§4.2.3 step 3), direction block by direction block.
//!
//! # Motion capture (§4.2.2, item 2)
//! Positions `ᵒξ` and angles `η = [ψ, θ, φ]` (`R = R_z(ψ)R_y(θ)R_x(φ)`) at the capture
//! rate (250 Hz in the experiment, §4.1.3). **Not resampled**: the timestamps must be
//! strictly increasing and uniform (each step within [`DerivativeParams::jitter`] of the
//! median step) — a dropped frame is an error naming the row, not a silent interpolation.
//! Angles are unwrapped (steps of more than π are taken as wraps of 2π). Each coordinate
//! `y` is differentiated twice, as the thesis does: `ẏ = Δ_c(F(y))`, `ÿ = Δ_c(F(ẏ))`,
//! with `F` the zero-phase (forward–backward) Butterworth of
//! [`super::decimation::filtfilt`] and `Δ_c` the central difference
//! `(y[i+1] − y[i−1]) / (2 dt)`. Then `ᵈξ̈`, `ω`, `ω̇` by E4.4, E4.1, E4.5
//! ([`super::drone::sample_from_mocap`]).
//!
//! # IMU (§4.2.2, item 1)
//! Gyro `ω_m` and accelerometer `a_m` (specific force, `F_d`) at the IMU rate (1 kHz).
//! The [`Ahrs`] of annex B.1 runs twice over the log: the first pass converges the gyro
//! bias, the second starts from that bias and gives the attitude and the bias-corrected
//! rates `ω = ω_m − b̂` (or a bias known from a rest period is used throughout — better,
//! see [`drone_from_imu`]). Then `ω` and `a_m` pass through `F` once, and `ω̇ = Δ_c(F(ω))`
//! (the "filtered derivative of ω" of Hollerbach et al. 2008).
//! Departure: E4.9's `d_m` and the moment rows need only the specific force
//! `ᵈξ̈ − Rᵀ g` (`[a_x − g sθ, a_y + g sφ cθ, a_z + g cφ cθ]` is one vector), which the
//! accelerometer reads directly; we use it as read rather than splitting it into an
//! acceleration and the AHRS's gravity projection (that would add the AHRS's error). The
//! AHRS contributes the bias correction of `ω` and the attitude (returned, e.g. for the
//! cross-checks of T4.4 and for logs without motion capture). An accelerometer away
//! from `O_d` is moved to it by [`imu_to_origin`].
//!
//! # Inputs (rotor speeds)
//! The squared rotor speeds `Ω = ω_j²` pass through the same filter as the outputs they
//! balance: twice `F` for the motion-capture route (the accelerations went through two
//! `F`), once for the IMU route (as the specific force) — §4.2.2's last paragraph. The
//! rotor speeds must be given at the motion's timestamps (one row per motion row; the
//! log reader holds or interpolates the commands).
//!
//! # Edges
//! `F` starts each pass at rest on its first sample, and the end differences are
//! one-sided: [`DerivativeParams::trim`] seconds are dropped at each end of the result.
//!
//! # Decimation
//! [`decimate_system`] filters every column of a stacked system ([`LinearSystem`] of
//! [`super::drone::drone_system`], or [`super::robot::RobotRegressor::stack_observations`])
//! **within each direction block** (the rows of one block are one time series; the
//! block boundaries are not filtered across) with [`super::decimation::decimate`].
//!
//! Parameters: the thesis gives no cut-off; ours are [`DerivativeParams::mocap`]
//! (4th order, 10 Hz) and [`DerivativeParams::imu`] (4th order, 20 Hz): well above the
//! drones' motion (a few Hz, §4.2.5's manual flights) and below the unmodelled motor
//! dynamics that the decimation filter then removes.

use super::ahrs::{Ahrs, AhrsParams, AhrsParamsError};
use super::decimation::{DecimationError, decimate_in_place, filtfilt};
use super::drone::{DroneSample, LinearSystem, sample_from_mocap};
use crate::control::butterworth::{Butterworth, FilterError};
use alloc::vec;
use alloc::vec::Vec;
use core::f64::consts::PI;
use nalgebra::{DMatrix, Vector3};

/// Why flight data could not be turned into samples. `channel` names the input
/// (`"mocap"`, `"imu"`, `"rotors"`, `"x"`, …) and `row` its 0-based row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FlightDataError {
    /// A value (`field`) of a row is NaN or infinite.
    NonFinite {
        /// Channel.
        channel: &'static str,
        /// Row.
        row: usize,
        /// Field of the row (`time`, `position`, `angles`, `gyro`, …).
        field: &'static str,
    },
    /// The row's timestamp equals the previous one, s.
    DuplicateTime {
        /// Channel.
        channel: &'static str,
        /// Row.
        row: usize,
        /// Timestamp, s.
        time: f64,
    },
    /// The row's timestamp is earlier than the previous one, s.
    OutOfOrder {
        /// Channel.
        channel: &'static str,
        /// Row.
        row: usize,
        /// Timestamp, s.
        time: f64,
        /// Previous timestamp, s.
        previous: f64,
    },
    /// The step ending at this row differs from the median step by more than the
    /// jitter tolerance (e.g. a dropped frame); the data are not resampled.
    NonUniform {
        /// Channel.
        channel: &'static str,
        /// Row.
        row: usize,
        /// Step, s.
        step: f64,
        /// Median step, s.
        expected: f64,
    },
    /// Too few rows for the filter and the trimmed edges.
    TooFewSamples {
        /// Channel.
        channel: &'static str,
        /// Rows given.
        got: usize,
        /// Rows needed.
        needed: usize,
    },
    /// Two channels that must have one row each per sample have different lengths (or a
    /// flat array is not a multiple of its row width).
    Length {
        /// The channel whose length is wrong.
        channel: &'static str,
        /// Expected length.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A [`DerivativeParams`] field is invalid.
    Params {
        /// Field.
        field: &'static str,
        /// Value.
        value: f64,
    },
    /// The Butterworth design was refused (cut-off vs. the sample rate of the data).
    Filter(FilterError),
    /// The AHRS parameters were refused.
    Ahrs(AhrsParamsError),
    /// The AHRS could not initialise on the first row (zero accelerometer reading).
    AhrsInit,
    /// [`decimate_system`]: the rows are not grouped in equal contiguous blocks
    /// `0, 0, …, 1, 1, …` (the layout of the stacking functions).
    Blocks,
    /// The decimation was refused.
    Decimation(DecimationError),
}

impl core::fmt::Display for FlightDataError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite { channel, row, field } => write!(f, "{channel}, row {row}: `{field}` is not finite"),
            Self::DuplicateTime { channel, row, time } => {
                write!(f, "{channel}, row {row}: timestamp {time} s repeats the previous row's")
            }
            Self::OutOfOrder {
                channel,
                row,
                time,
                previous,
            } => write!(
                f,
                "{channel}, row {row}: timestamp {time} s is earlier than the previous {previous} s"
            ),
            Self::NonUniform {
                channel,
                row,
                step,
                expected,
            } => write!(
                f,
                "{channel}, row {row}: step {step} s differs from the sample time {expected} s (dropped frame?)"
            ),
            Self::TooFewSamples { channel, got, needed } => {
                write!(f, "{channel}: {got} rows, the filter and edges need at least {needed}")
            }
            Self::Length { channel, expected, got } => {
                write!(f, "{channel}: length {got}, expected {expected}")
            }
            Self::Params { field, value } => write!(f, "derivative parameter `{field}` = {value} is invalid"),
            Self::Filter(e) => write!(f, "derivative filter: {e}"),
            Self::Ahrs(e) => write!(f, "{e}"),
            Self::AhrsInit => f.write_str("imu, row 0: the accelerometer reading cannot initialise the AHRS"),
            Self::Blocks => f.write_str("the system's rows are not in equal contiguous direction blocks"),
            Self::Decimation(e) => write!(f, "decimation: {e}"),
        }
    }
}

impl core::error::Error for FlightDataError {}

/// The differentiation filter and the edges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DerivativeParams {
    /// Butterworth order of `F` (each pass; the zero-phase filter has twice the order).
    pub order: usize,
    /// Cut-off of `F` (−3 dB of each pass, −6 dB of the zero-phase filter), Hz.
    pub cutoff_hz: f64,
    /// Dropped at each end of the result, s (start-up of `F`, one-sided end differences).
    pub trim: f64,
    /// Largest relative deviation of a time step from the median step (0.05).
    pub jitter: f64,
    /// Gravity `ᵒg`, m/s² (`[0, 0, −9.81]`).
    pub gravity: Vector3<f64>,
}

impl DerivativeParams {
    /// Ours for motion capture at 250 Hz: order 4, 10 Hz, 1 s trimmed.
    pub fn mocap() -> Self {
        Self {
            order: 4,
            cutoff_hz: 10.0,
            trim: 1.0,
            jitter: 0.05,
            gravity: Vector3::new(0.0, 0.0, -9.81),
        }
    }

    /// Ours for the IMU at 1 kHz: order 4, 20 Hz, 1 s trimmed.
    pub fn imu() -> Self {
        Self {
            cutoff_hz: 20.0,
            ..Self::mocap()
        }
    }

    fn validate(&self) -> Result<(), FlightDataError> {
        if !(self.trim.is_finite() && self.trim >= 0.0) {
            return Err(FlightDataError::Params {
                field: "trim",
                value: self.trim,
            });
        }
        if !(self.jitter.is_finite() && self.jitter >= 0.0 && self.jitter < 0.5) {
            return Err(FlightDataError::Params {
                field: "jitter",
                value: self.jitter,
            });
        }
        if !self.gravity.iter().all(|v| v.is_finite()) {
            return Err(FlightDataError::Params {
                field: "gravity",
                value: self.gravity.norm(),
            });
        }
        Ok(())
    }
}

/// One motion-capture pose of the drone frame `F_d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapPose {
    /// Timestamp, s.
    pub time: f64,
    /// `ᵒξ`, position of `O_d` in `F_o`, m.
    pub position: Vector3<f64>,
    /// `η = [ψ, θ, φ]` of `R = R_z(ψ)R_y(θ)R_x(φ)`, rad (wrapped or not).
    pub angles: Vector3<f64>,
}

/// One IMU reading, in `F_d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// Timestamp, s.
    pub time: f64,
    /// Gyro `ω_m`, rad/s.
    pub gyro: Vector3<f64>,
    /// Accelerometer, specific force `a_m = Rᵀ(ᵒξ̈ − ᵒg)`, m/s² (`≈ [0, 0, +g]` at rest).
    pub accel: Vector3<f64>,
    /// Magnetometer (any unit), if the IMU has one (annex B.1).
    pub mag: Option<Vector3<f64>>,
}

/// Identification samples of one drone, after trimming.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneFlight {
    /// Sample time `dt`, s (the median step of the input).
    pub dt: f64,
    /// Timestamps, s.
    pub times: Vec<f64>,
    /// Samples for [`super::drone::drone_system`].
    pub samples: Vec<DroneSample>,
    /// Attitude `[ψ, θ, φ]`, rad (`R_z R_y R_x`): the filtered (unwrapped) motion-capture
    /// angles, or the AHRS's.
    pub angles: Vec<Vector3<f64>>,
    /// The gyro bias used at the start (IMU route: the given one, or the AHRS's final
    /// estimate of the first pass), rad/s, `F_d`; zero for motion capture.
    pub gyro_bias: Vector3<f64>,
}

/// Positions, velocities, accelerations of a whole robot, after trimming, each row-major
/// `N × n_x` (`x = [q; η]`, m and rad), and the filtered squared rotor speeds `N × 4n_d`.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotFlight {
    /// Sample time, s.
    pub dt: f64,
    /// Number of coordinates `n_x`.
    pub nx: usize,
    /// Number of rotor columns (`4 n_d`).
    pub n_rotors: usize,
    /// Timestamps, s.
    pub times: Vec<f64>,
    /// `x` (filtered once, unwrapped), row-major.
    pub x: Vec<f64>,
    /// `ẋ`, row-major.
    pub xd: Vec<f64>,
    /// `ẍ`, row-major.
    pub xdd: Vec<f64>,
    /// `Ω = ω²` (rad²/s²), filtered like `ẍ`, row-major.
    pub omega_sq: Vec<f64>,
}

impl RobotFlight {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether there is no sample.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Sample `i` as the regressor's input. Panics if `i ≥ len()`.
    pub fn sample(&self, i: usize) -> super::robot::RobotSample<'_> {
        let (a, b) = (i * self.nx, (i + 1) * self.nx);
        super::robot::RobotSample {
            x: &self.x[a..b],
            xd: &self.xd[a..b],
            xdd: &self.xdd[a..b],
            omega_sq: &self.omega_sq[i * self.n_rotors..(i + 1) * self.n_rotors],
        }
    }

    /// Every sample, for [`super::robot::RobotRegressor::stack_observations`].
    pub fn samples(&self) -> Vec<super::robot::RobotSample<'_>> {
        (0..self.len()).map(|i| self.sample(i)).collect()
    }
}

/// Checks that `times` are finite, strictly increasing and uniform; returns the median step.
pub fn check_times(channel: &'static str, times: &[f64], jitter: f64) -> Result<f64, FlightDataError> {
    for (row, t) in times.iter().enumerate() {
        if !t.is_finite() {
            return Err(FlightDataError::NonFinite {
                channel,
                row,
                field: "time",
            });
        }
        if row > 0 {
            let previous = times[row - 1];
            if *t == previous {
                return Err(FlightDataError::DuplicateTime { channel, row, time: *t });
            }
            if *t < previous {
                return Err(FlightDataError::OutOfOrder {
                    channel,
                    row,
                    time: *t,
                    previous,
                });
            }
        }
    }
    if times.len() < 2 {
        return Err(FlightDataError::TooFewSamples {
            channel,
            got: times.len(),
            needed: 2,
        });
    }
    let mut steps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_unstable_by(f64::total_cmp);
    let expected = steps[steps.len() / 2];
    for row in 1..times.len() {
        let step = times[row] - times[row - 1];
        if (step - expected).abs() > jitter * expected {
            return Err(FlightDataError::NonUniform {
                channel,
                row,
                step,
                expected,
            });
        }
    }
    Ok(expected)
}

/// Removes the 2π jumps of an angle series in place (steps above π are wraps).
pub fn unwrap_angles(a: &mut [f64]) {
    let mut offset = 0.0;
    let mut prev = match a.first() {
        Some(v) => *v,
        None => return,
    };
    for v in a.iter_mut().skip(1) {
        let raw = *v;
        let mut d = raw - prev;
        while d > PI {
            offset -= 2.0 * PI;
            d -= 2.0 * PI;
        }
        while d < -PI {
            offset += 2.0 * PI;
            d += 2.0 * PI;
        }
        prev = raw;
        *v = raw + offset;
    }
}

/// Central difference `(y[i+1] − y[i−1]) / (2 dt)` into `out` (one-sided at the ends).
pub fn central_difference(y: &[f64], dt: f64, out: &mut [f64]) {
    let n = y.len();
    if n < 2 {
        out.iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    out[0] = (y[1] - y[0]) / dt;
    out[n - 1] = (y[n - 1] - y[n - 2]) / dt;
    for i in 1..n - 1 {
        out[i] = (y[i + 1] - y[i - 1]) / (2.0 * dt);
    }
}

/// The twice-filtered derivatives of one coordinate: on return `y` holds `F(y)`, `yd`
/// `Δ_c(F(y))`, `ydd` `Δ_c(F(ẏ))`. All three of the same length.
pub fn derivatives_twice(filter: &Butterworth, y: &mut [f64], yd: &mut [f64], ydd: &mut [f64]) {
    let dt = filter.dt();
    filtfilt(filter, y);
    central_difference(y, dt, yd);
    let mut tmp = yd.to_vec();
    filtfilt(filter, &mut tmp);
    central_difference(&tmp, dt, ydd);
}

fn design(p: &DerivativeParams, dt: f64) -> Result<Butterworth, FlightDataError> {
    p.validate()?;
    Butterworth::new(p.order, p.cutoff_hz, dt).map_err(FlightDataError::Filter)
}

/// Rows kept after trimming: `(first, count)`; errors if nothing meaningful remains.
fn trimmed(channel: &'static str, n: usize, dt: f64, p: &DerivativeParams) -> Result<(usize, usize), FlightDataError> {
    let x = p.trim / dt;
    let t = if (x as usize as f64) < x {
        x as usize + 1
    } else {
        x as usize
    }; // ⌈trim/dt⌉
    // At least 3 rows for the central differences, plus the trimmed edges.
    let needed = 2 * t + 3;
    if n < needed {
        return Err(FlightDataError::TooFewSamples {
            channel,
            got: n,
            needed,
        });
    }
    Ok((t, n - 2 * t))
}

fn check_rotors(rotor_speeds: &[[f64; 4]], n: usize) -> Result<(), FlightDataError> {
    if rotor_speeds.len() != n {
        return Err(FlightDataError::Length {
            channel: "rotors",
            expected: n,
            got: rotor_speeds.len(),
        });
    }
    if let Some(row) = rotor_speeds.iter().position(|w| !w.iter().all(|v| v.is_finite())) {
        return Err(FlightDataError::NonFinite {
            channel: "rotors",
            row,
            field: "omega",
        });
    }
    Ok(())
}

fn check_vectors(
    channel: &'static str,
    field: &'static str,
    v: impl Iterator<Item = Vector3<f64>>,
) -> Result<(), FlightDataError> {
    for (row, x) in v.enumerate() {
        if !x.iter().all(|c| c.is_finite()) {
            return Err(FlightDataError::NonFinite { channel, row, field });
        }
    }
    Ok(())
}

/// Motion-capture route (§4.2.2 item 2) for one drone: `poses` (uniform timestamps,
/// not resampled) and `rotor_speeds` (rad/s, one row per pose, thesis rotor numbering)
/// → samples of E4.9 (see the module doc). Allocates.
pub fn drone_from_mocap(
    poses: &[MocapPose],
    rotor_speeds: &[[f64; 4]],
    params: &DerivativeParams,
) -> Result<DroneFlight, FlightDataError> {
    let ch = "mocap";
    let times: Vec<f64> = poses.iter().map(|p| p.time).collect();
    let dt = check_times(ch, &times, params.jitter)?;
    check_vectors(ch, "position", poses.iter().map(|p| p.position))?;
    check_vectors(ch, "angles", poses.iter().map(|p| p.angles))?;
    let n = poses.len();
    check_rotors(rotor_speeds, n)?;
    let filter = design(params, dt)?;
    let (first, count) = trimmed(ch, n, dt, params)?;
    // Columns: ξx ξy ξz ψ θ φ.
    let mut y = vec![vec![0.0; n]; 6];
    for (i, p) in poses.iter().enumerate() {
        for k in 0..3 {
            y[k][i] = p.position[k];
            y[3 + k][i] = p.angles[k];
        }
    }
    for col in y.iter_mut().skip(3) {
        unwrap_angles(col);
    }
    let mut yd = vec![vec![0.0; n]; 6];
    let mut ydd = vec![vec![0.0; n]; 6];
    for k in 0..6 {
        derivatives_twice(&filter, &mut y[k], &mut yd[k], &mut ydd[k]);
    }
    let mut w2 = vec![vec![0.0; n]; 4];
    for (i, w) in rotor_speeds.iter().enumerate() {
        for j in 0..4 {
            w2[j][i] = w[j] * w[j];
        }
    }
    for col in w2.iter_mut() {
        filtfilt(&filter, col);
        filtfilt(&filter, col);
    }
    let mut out = DroneFlight {
        dt,
        times: times[first..first + count].to_vec(),
        samples: Vec::with_capacity(count),
        angles: Vec::with_capacity(count),
        gyro_bias: Vector3::zeros(),
    };
    for i in first..first + count {
        let v = |c: &[Vec<f64>], o: usize| Vector3::new(c[o][i], c[o + 1][i], c[o + 2][i]);
        let eta = v(&y, 3);
        out.samples.push(sample_from_mocap(
            &v(&ydd, 0),
            &params.gravity,
            &eta,
            &v(&yd, 3),
            &v(&ydd, 3),
            [w2[0][i], w2[1][i], w2[2][i], w2[3][i]],
        ));
        out.angles.push(eta);
    }
    Ok(out)
}

/// IMU route (§4.2.2 item 1) for one drone: `imu` readings (uniform timestamps) and
/// `rotor_speeds` (rad/s, one row per reading) → samples of E4.9, with the [`Ahrs`]
/// (`ahrs` parameters) for the attitude and, when `gyro_bias` is `None`, the gyro bias
/// (see the module doc). `Some(b)`: a bias known otherwise (rad/s, `F_d`; e.g. the mean
/// gyro reading at rest before take-off) is used instead of the AHRS's, and the AHRS
/// starts from it with `k_I = 0`. Prefer it: in flight the AHRS's bias estimate absorbs
/// the linear accelerations the accelerometer reads (a few mrad/s in our tests), which
/// biases the inertial parameters (measured: `MZ` by 0.3 %, 12 σ). Allocates.
pub fn drone_from_imu(
    imu: &[ImuReading],
    rotor_speeds: &[[f64; 4]],
    ahrs: &AhrsParams,
    gyro_bias: Option<Vector3<f64>>,
    params: &DerivativeParams,
) -> Result<DroneFlight, FlightDataError> {
    let ch = "imu";
    let times: Vec<f64> = imu.iter().map(|r| r.time).collect();
    let dt = check_times(ch, &times, params.jitter)?;
    check_vectors(ch, "gyro", imu.iter().map(|r| r.gyro))?;
    check_vectors(ch, "accel", imu.iter().map(|r| r.accel))?;
    if let Some(row) = imu
        .iter()
        .position(|r| r.mag.is_some_and(|m| !m.iter().all(|c| c.is_finite())))
    {
        return Err(FlightDataError::NonFinite {
            channel: ch,
            row,
            field: "mag",
        });
    }
    let n = imu.len();
    check_rotors(rotor_speeds, n)?;
    let filter = design(params, dt)?;
    let (first, count) = trimmed(ch, n, dt, params)?;
    if let Some(b) = gyro_bias
        && !b.iter().all(|v| v.is_finite())
    {
        return Err(FlightDataError::Params {
            field: "gyro_bias",
            value: b.norm(),
        });
    }
    let ahrs = AhrsParams {
        k_i: if gyro_bias.is_some() { 0.0 } else { ahrs.k_i },
        ..*ahrs
    };
    // Pass 1: converge the bias (or start from the given one).
    let mut f = Ahrs::new(ahrs).map_err(FlightDataError::Ahrs)?;
    let mut prev = imu[0].time;
    for r in imu {
        f.update(&r.gyro, &r.accel, r.mag.as_ref(), r.time - prev);
        prev = r.time;
    }
    if !f.is_initialized() {
        return Err(FlightDataError::AhrsInit);
    }
    let bias = gyro_bias.unwrap_or(f.bias());
    // Pass 2: from the first reading's attitude and the converged bias.
    let r0 = f
        .attitude_from_vectors(&imu[0].accel, imu[0].mag.as_ref())
        .ok_or(FlightDataError::AhrsInit)?;
    f.set_state(&r0, &bias);
    let mut w = vec![vec![0.0; n]; 3];
    let mut a = vec![vec![0.0; n]; 3];
    let mut angles = Vec::with_capacity(n);
    let mut prev = imu[0].time;
    for (i, r) in imu.iter().enumerate() {
        if i > 0 {
            f.update(&r.gyro, &r.accel, r.mag.as_ref(), r.time - prev);
        }
        prev = r.time;
        let rate = r.gyro - f.bias();
        debug_assert!(gyro_bias.is_none() || f.bias() == bias);
        for k in 0..3 {
            w[k][i] = rate[k];
            a[k][i] = r.accel[k];
        }
        angles.push(f.angles_zyx());
    }
    let mut wd = vec![vec![0.0; n]; 3];
    for k in 0..3 {
        filtfilt(&filter, &mut w[k]);
        central_difference(&w[k], dt, &mut wd[k]);
        filtfilt(&filter, &mut a[k]);
    }
    let mut w2 = vec![vec![0.0; n]; 4];
    for (i, s) in rotor_speeds.iter().enumerate() {
        for j in 0..4 {
            w2[j][i] = s[j] * s[j];
        }
    }
    for col in w2.iter_mut() {
        filtfilt(&filter, col);
    }
    let v = |c: &[Vec<f64>], i: usize| Vector3::new(c[0][i], c[1][i], c[2][i]);
    Ok(DroneFlight {
        dt,
        times: times[first..first + count].to_vec(),
        samples: (first..first + count)
            .map(|i| DroneSample {
                specific_force: v(&a, i),
                omega: v(&w, i),
                omega_dot: v(&wd, i),
                omega_sq: [w2[0][i], w2[1][i], w2[2][i], w2[3][i]],
            })
            .collect(),
        angles: angles[first..first + count].to_vec(),
        gyro_bias: bias,
    })
}

/// Moves the specific force of IMU samples from the accelerometer's point to `O_d`:
/// `f_O = f_I − ω̇ × r − ω × (ω × r)`, with `r` the position of the accelerometer
/// relative to `O_d` in `F_d` (m) — rigid body, `ω`, `ω̇` are the same at every point.
/// §4.2.5 attributes the gap between the MOCAP and IMU results (T4.1 vs T4.2) to the
/// different origins of the two frames; with this the IMU samples refer to `O_d`, the
/// origin of the motion-capture frame. No allocation.
pub fn imu_to_origin(samples: &mut [DroneSample], r: &Vector3<f64>) {
    for s in samples {
        s.specific_force -= s.omega_dot.cross(r) + s.omega.cross(&s.omega.cross(r));
    }
}

/// Motion-capture route for the whole robot: `times` (N, uniform), `x` row-major
/// `N × nx` (`x = [q; η]`, m and rad, e.g. reconstructed from the captured drone poses),
/// `angle_columns` the columns of `x` to unwrap, `rotor_speeds` row-major `N × n_rotors`
/// (rad/s, 4 per drone) → `x` (filtered), `ẋ`, `ẍ` and the twice-filtered `Ω`. Allocates.
pub fn robot_from_mocap(
    times: &[f64],
    x: &[f64],
    nx: usize,
    angle_columns: &[usize],
    rotor_speeds: &[f64],
    n_rotors: usize,
    params: &DerivativeParams,
) -> Result<RobotFlight, FlightDataError> {
    let ch = "x";
    let dt = check_times("times", times, params.jitter)?;
    let n = times.len();
    if x.len() != n * nx || nx == 0 {
        return Err(FlightDataError::Length {
            channel: ch,
            expected: n * nx,
            got: x.len(),
        });
    }
    if rotor_speeds.len() != n * n_rotors {
        return Err(FlightDataError::Length {
            channel: "rotors",
            expected: n * n_rotors,
            got: rotor_speeds.len(),
        });
    }
    if let Some(c) = angle_columns.iter().find(|c| **c >= nx) {
        return Err(FlightDataError::Params {
            field: "angle_columns",
            value: *c as f64,
        });
    }
    if let Some(k) = x.iter().position(|v| !v.is_finite()) {
        return Err(FlightDataError::NonFinite {
            channel: ch,
            row: k / nx,
            field: "x",
        });
    }
    if let Some(k) = rotor_speeds.iter().position(|v| !v.is_finite()) {
        return Err(FlightDataError::NonFinite {
            channel: "rotors",
            row: k / n_rotors.max(1),
            field: "omega",
        });
    }
    let filter = design(params, dt)?;
    let (first, count) = trimmed(ch, n, dt, params)?;
    let mut out = RobotFlight {
        dt,
        nx,
        n_rotors,
        times: times[first..first + count].to_vec(),
        x: vec![0.0; count * nx],
        xd: vec![0.0; count * nx],
        xdd: vec![0.0; count * nx],
        omega_sq: vec![0.0; count * n_rotors],
    };
    let mut y = vec![0.0; n];
    let mut yd = vec![0.0; n];
    let mut ydd = vec![0.0; n];
    for c in 0..nx {
        for i in 0..n {
            y[i] = x[i * nx + c];
        }
        if angle_columns.contains(&c) {
            unwrap_angles(&mut y);
        }
        derivatives_twice(&filter, &mut y, &mut yd, &mut ydd);
        for k in 0..count {
            out.x[k * nx + c] = y[first + k];
            out.xd[k * nx + c] = yd[first + k];
            out.xdd[k * nx + c] = ydd[first + k];
        }
    }
    for c in 0..n_rotors {
        for i in 0..n {
            let w = rotor_speeds[i * n_rotors + c];
            y[i] = w * w;
        }
        filtfilt(&filter, &mut y);
        filtfilt(&filter, &mut y);
        for k in 0..count {
            out.omega_sq[k * n_rotors + c] = y[first + k];
        }
    }
    Ok(out)
}

/// Parallel decimation (§4.2.3 step 3) of a stacked system whose rows come in equal
/// contiguous blocks (block `i` = rows `iN .. (i+1)N`, one time series per block, as
/// [`super::drone::drone_system`] and the robot stacking build them): every column of
/// `[A b]` is filtered by `filter` (zero phase) and decimated by `factor` within each
/// block. `filter` must be designed for the samples' `dt`. Choose `factor` so that the
/// decimated Nyquist frequency `1/(2·factor·dt)` is just above the filter's cut-off: the
/// kept rows are then nearly uncorrelated, as the standard deviations of TLS (E4.19–E4.22)
/// assume (measured: with rows 2.5× more frequent, the IMU route's errors reached 7 σ on
/// some seeds; at 4 Hz → 10 Hz, within 1.7 σ on 8 of 9 seeds, 4.6 σ on one). Allocates.
pub fn decimate_system(
    sys: &LinearSystem,
    filter: &Butterworth,
    factor: usize,
) -> Result<LinearSystem, FlightDataError> {
    let (r, n) = sys.a.shape();
    if sys.b.len() != r || sys.blocks.len() != r {
        return Err(FlightDataError::Blocks);
    }
    let nblocks = sys.blocks.iter().max().map_or(0, |m| m + 1);
    if nblocks == 0 || r % nblocks != 0 {
        return Err(FlightDataError::Blocks);
    }
    let len = r / nblocks;
    if sys.blocks.iter().enumerate().any(|(row, b)| *b != row / len) {
        return Err(FlightDataError::Blocks);
    }
    let out_len = len.div_ceil(factor.max(1));
    let mut a = DMatrix::zeros(out_len * nblocks, n);
    let mut b = nalgebra::DVector::zeros(out_len * nblocks);
    let mut blocks = vec![0; out_len * nblocks];
    for blk in 0..nblocks {
        let mut m = DMatrix::zeros(len, n + 1);
        m.view_mut((0, 0), (len, n))
            .copy_from(&sys.a.view((blk * len, 0), (len, n)));
        m.set_column(n, &sys.b.rows(blk * len, len));
        let d = decimate_in_place(m, filter, factor).map_err(FlightDataError::Decimation)?;
        a.view_mut((blk * out_len, 0), (out_len, n)).copy_from(&d.columns(0, n));
        b.rows_mut(blk * out_len, out_len).copy_from(&d.column(n));
        blocks[blk * out_len..(blk + 1) * out_len].fill(blk);
    }
    Ok(LinearSystem { a, b, blocks })
}
