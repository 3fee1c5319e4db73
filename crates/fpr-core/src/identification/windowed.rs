//! Identification over sliding windows (issue 12 §4, `--window T`): one drone's
//! parameters estimated on each window of a log, to follow a slow drift — the thrust
//! coefficient `k_t` falls as the battery discharges (§4.4, Fig. 4.20: the adaptive
//! coefficient of drone 1 decreases during the flight).
//!
//! Window `i` holds the samples with `t_0 + i·step ≤ t < t_0 + i·step + window`; each
//! is stacked by [`drone_system`] (E4.10), optionally decimated block-wise
//! ([`decimate_system`]), and estimated by TLS ([`tls`], E4.14–E4.22) or OLS. With a
//! parameter drifting linearly, a window's estimate is (to first order) its value at the
//! window's centre, reported as [`WindowEstimate::t_mid`].

use super::drone::{DroneSample, DroneSystemError, drone_system};
use super::estimation::{Estimate, EstimationError, Method, ols, tls};
use super::flight_data::{FlightDataError, decimate_system};
use crate::control::butterworth::Butterworth;
use crate::model::Rotors;
use alloc::vec::Vec;

/// One window's estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowEstimate {
    /// First sample time of the window, s.
    pub t_start: f64,
    /// End of the window (`t_start + window`), s.
    pub t_end: f64,
    /// Centre of the window, s: where a linearly drifting parameter equals the estimate.
    pub t_mid: f64,
    /// Number of samples in the window (before decimation).
    pub samples: usize,
    /// The estimate (unknowns [`super::drone::DRONE_PARAMETERS`]).
    pub estimate: Estimate,
}

/// Why a windowed identification failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WindowError {
    /// `window` or `step` not positive and finite, s.
    Params {
        /// Field.
        field: &'static str,
        /// Value.
        value: f64,
    },
    /// `times` and `samples` differ in length.
    Length {
        /// `times.len()`.
        times: usize,
        /// `samples.len()`.
        samples: usize,
    },
    /// A timestamp is not finite or not increasing (row).
    Times {
        /// Row.
        row: usize,
    },
    /// The log is shorter than one window.
    TooShort,
    /// A window's system could not be built.
    System {
        /// Window index.
        window: usize,
        /// The error.
        error: DroneSystemError,
    },
    /// A window's decimation failed.
    Decimation {
        /// Window index.
        window: usize,
        /// The error.
        error: FlightDataError,
    },
    /// A window's estimate failed (e.g. too little excitation).
    Estimation {
        /// Window index.
        window: usize,
        /// The error.
        error: EstimationError,
    },
}

impl core::fmt::Display for WindowError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Params { field, value } => write!(f, "window parameter `{field}` = {value} s is invalid"),
            Self::Length { times, samples } => write!(f, "{times} timestamps for {samples} samples"),
            Self::Times { row } => write!(f, "row {row}: timestamp not finite or not increasing"),
            Self::TooShort => f.write_str("the log is shorter than one window"),
            Self::System { window, error } => write!(f, "window {window}: {error}"),
            Self::Decimation { window, error } => write!(f, "window {window}: {error}"),
            Self::Estimation { window, error } => write!(f, "window {window}: {error}"),
        }
    }
}

impl core::error::Error for WindowError {}

/// Estimates one drone's parameters on sliding windows of `window` seconds every `step`
/// seconds over `samples` (timestamps `times`, s, strictly increasing), mass `mass`
/// (kg); `decimation`: an optional zero-phase filter (designed for the samples' `dt`) and
/// factor applied to each window's system. Only full windows are estimated (the log
/// reaches the window's end within one mean sample step). Allocates.
#[allow(clippy::too_many_arguments)]
pub fn windowed(
    rotors: &Rotors,
    mass: f64,
    times: &[f64],
    samples: &[DroneSample],
    window: f64,
    step: f64,
    decimation: Option<(&Butterworth, usize)>,
    method: Method,
) -> Result<Vec<WindowEstimate>, WindowError> {
    for (field, value) in [("window", window), ("step", step)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(WindowError::Params { field, value });
        }
    }
    if times.len() != samples.len() {
        return Err(WindowError::Length {
            times: times.len(),
            samples: samples.len(),
        });
    }
    for (row, t) in times.iter().enumerate() {
        if !t.is_finite() || (row > 0 && *t <= times[row - 1]) {
            return Err(WindowError::Times { row });
        }
    }
    let (t0, t_last) = match (times.first(), times.last()) {
        (Some(a), Some(b)) => (*a, *b),
        _ => return Err(WindowError::TooShort),
    };
    // A window `[ts, te)` is full when the log reaches `te` within one mean step.
    let mean_step = if times.len() > 1 {
        (t_last - t0) / (times.len() - 1) as f64
    } else {
        0.0
    };
    let mut out = Vec::new();
    let mut i = 0usize;
    loop {
        let ts = t0 + i as f64 * step;
        let te = ts + window;
        if te > t_last + mean_step * (1.0 + 1e-9) {
            break;
        }
        let a = times.partition_point(|t| *t < ts);
        let b = times.partition_point(|t| *t < te);
        let sys =
            drone_system(rotors, mass, &samples[a..b]).map_err(|error| WindowError::System { window: i, error })?;
        let sys = match decimation {
            Some((f, k)) => {
                decimate_system(&sys, f, k).map_err(|error| WindowError::Decimation { window: i, error })?
            }
            None => sys,
        };
        let estimate = match method {
            Method::Tls => tls(&sys.a, &sys.b),
            Method::Ols => ols(&sys.a, &sys.b),
        }
        .map_err(|error| WindowError::Estimation { window: i, error })?;
        out.push(WindowEstimate {
            t_start: ts,
            t_end: te,
            t_mid: ts + window / 2.0,
            samples: b - a,
            estimate,
        });
        i += 1;
    }
    if out.is_empty() {
        return Err(WindowError::TooShort);
    }
    Ok(out)
}
