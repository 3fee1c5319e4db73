//! Parallel decimation (§4.2.3 step 3; Gautier & Poignet 2001): the same zero-phase
//! low-pass filter applied to every column of the regressor and of the known side,
//! then one row kept in `factor`. Filtering every column identically keeps the linear
//! relation `A x = b` between the filtered columns (the filter is linear and
//! time-invariant), while it removes what the model does not describe above the
//! cut-off (unmodelled motor dynamics, noise).
//!
//! Zero phase: the [`Butterworth`] filter of [`crate::control::butterworth`] run forward,
//! then backward on the reversed output (forward–backward filtering: squared magnitude,
//! zero phase). Each pass starts at rest on its first sample (no start-up step).

use crate::control::butterworth::Butterworth;
use alloc::vec::Vec;
use nalgebra::DMatrix;

/// Why a decimation was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DecimationError {
    /// The factor is zero.
    Factor,
    /// The filter's cut-off (Hz) is at or above the Nyquist frequency of the decimated
    /// rate `1/(2·factor·dt)` (Hz): the decimated signal would alias.
    Aliasing {
        /// Cut-off, Hz.
        cutoff_hz: f64,
        /// Nyquist frequency after decimation, Hz.
        nyquist_hz: f64,
    },
    /// `m[(row, col)]` is not finite.
    NonFinite {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
}

impl core::fmt::Display for DecimationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Factor => f.write_str("decimation factor must be at least 1"),
            Self::Aliasing { cutoff_hz, nyquist_hz } => write!(
                f,
                "cut-off {cutoff_hz} Hz is not below the decimated Nyquist frequency {nyquist_hz} Hz"
            ),
            Self::NonFinite { row, col } => write!(f, "entry ({row}, {col}) is not finite"),
        }
    }
}

impl core::error::Error for DecimationError {}

/// Zero-phase (forward–backward) filtering of `x` in place: [`Butterworth::step`]'s
/// values forward, then backward on the reversed output, each pass from rest on its
/// first sample ([`Butterworth::filtfilt_lanes`], the same arithmetic).
pub fn filtfilt(filter: &Butterworth, x: &mut [f64]) {
    filter.filtfilt_lanes(&mut [x]);
}

/// Channels filtered together by [`decimate`] (their recurrences overlap).
const LANES: usize = 4;

/// Filters every column of `m` (samples in rows, at the filter's sample time) with
/// [`filtfilt`] and keeps rows `0, factor, 2·factor, …`. Allocates the result.
pub fn decimate(m: &DMatrix<f64>, filter: &Butterworth, factor: usize) -> Result<DMatrix<f64>, DecimationError> {
    decimate_in_place(m.clone(), filter, factor)
}

/// [`decimate`] filtering `m` itself (no copy of the input). Allocates the result.
pub(crate) fn decimate_in_place(
    m: DMatrix<f64>,
    filter: &Butterworth,
    factor: usize,
) -> Result<DMatrix<f64>, DecimationError> {
    if factor == 0 {
        return Err(DecimationError::Factor);
    }
    let nyquist_hz = 0.5 / (factor as f64 * filter.dt());
    if filter.cutoff_hz() >= nyquist_hz {
        return Err(DecimationError::Aliasing {
            cutoff_hz: filter.cutoff_hz(),
            nyquist_hz,
        });
    }
    let (r, n) = m.shape();
    for c in 0..n {
        for row in 0..r {
            if !m[(row, c)].is_finite() {
                return Err(DecimationError::NonFinite { row, col: c });
            }
        }
    }
    let out_rows = r.div_ceil(factor);
    let mut out = DMatrix::zeros(out_rows, n);
    // Column-major: column c is `work[c r .. (c + 1) r]`.
    let mut work = m;
    let mut cols: Vec<&mut [f64]> = work.as_mut_slice().chunks_mut(r.max(1)).collect();
    let mut groups = cols.chunks_exact_mut(LANES);
    for g in &mut groups {
        if let [a, b, c, d] = g {
            filter.filtfilt_lanes(&mut [&mut **a, &mut **b, &mut **c, &mut **d]);
        }
    }
    for c in groups.into_remainder() {
        filter.filtfilt_lanes(&mut [&mut **c]);
    }
    for (c, col) in cols.iter().enumerate() {
        for (k, row) in (0..r).step_by(factor).enumerate() {
            out[(k, c)] = col[row];
        }
    }
    Ok(out)
}
