//! Estimators of §4.2.3–§4.2.4 on a linear system `A x ≈ b` (pure matrix math,
//! independent of where the data come from):
//!
//! * [`tls`]: total least squares by SVD (E4.14–E4.18) with the thesis's standard
//!   deviations (E4.19–E4.23);
//! * [`ols`]: ordinary least squares (E4.13) with `σ² (AᵀA)⁻¹`, the reference;
//! * [`wtls`]: rows weighted per block (direction) by the inverse of the block's
//!   σ estimate (E4.24), then TLS;
//! * [`essential_parameters`]: iterative removal of the worst-determined parameter until
//!   `max %σ / min %σ < r_σ`.
//!
//! Formulation. The thesis writes `W χ_k = m_d w_m + ρ` (E4.12): the unknowns `χ_k`
//! (rotor coefficients and inertial parameters) and one known parameter, the mass,
//! that fixes the scale of the otherwise homogeneous problem `[W  −m_d w_m] χ_t = ρ`,
//! `χ_t = [χ_k; 1]` (E4.14). Here `A = W`, `b = m_d w_m`, `W_t = [A  −b]`. In the noise-free
//! case `W_t` is rank-deficient and `χ_t` spans its kernel; with noise the TLS solution is
//! the last right singular vector `V_{n_t}` of `W_t` (E4.16–E4.18), scaled so that its last
//! component is 1. The SVD is that of the `n_t × n_t` triangular factor of a Householder
//! QR of `W_t` (same singular values and right vectors, no `r × r` matrix).
//!
//! Standard deviations (E4.19–E4.22): `σ̂_W = s_{n_t} / √(r − n_t)`,
//! `C = σ̂_W² (1 + ‖x̂‖²) (W̄ᵀW̄)⁻¹` over the first `n_t − 1` columns of the rank-reduced
//! `W̄ = W_t − s_{n_t} U_{n_t} V_{n_t}ᵀ`, computed without `U` as
//! `W̄ᵀW̄ = W_tᵀW_t − s_{n_t}² V_{n_t} V_{n_t}ᵀ`. The model behind it is i.i.d. errors of
//! equal variance on every entry of `W_t` — TLS is not scale-invariant: scale the columns
//! (units) so that this holds approximately.

use super::base::householder_step;
use crate::fmath::{abs, sqrt};
use crate::linalg::{cholesky, svd_jacobi};
use alloc::vec;
use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector};

/// Why an estimate could not be computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimationError {
    /// `a` and `b` (or the block labels) have inconsistent sizes; for the held values of
    /// [`essential_parameters_held`], `rows` is the number of columns of `a`.
    Dimension {
        /// Rows of `a` (columns, for the held values).
        rows: usize,
        /// Length of `b` (or of the labels).
        got: usize,
    },
    /// A known column of [`split_known`] is out of range or listed twice.
    KnownColumn {
        /// Column.
        col: usize,
    },
    /// Not enough rows: the estimators need `rows > columns + 1` (TLS) / `> columns` (LS).
    TooFewRows {
        /// Rows.
        rows: usize,
        /// Unknowns.
        unknowns: usize,
    },
    /// `a[(row, col)]` (or `b[row]` when `col` is `None`) is not finite.
    NonFinite {
        /// Row.
        row: usize,
        /// Column (`None`: `b`).
        col: Option<usize>,
    },
    /// The held value of column `col` ([`essential_parameters_held`]) is not finite.
    HeldValue {
        /// Column.
        col: usize,
    },
    /// No unknown (zero columns).
    NoUnknown,
    /// Column `col` of `a` is zero: that parameter has no effect on these data (not
    /// excited); remove it (see [`essential_parameters`]).
    ZeroColumn {
        /// Column.
        col: usize,
    },
    /// The regressor is rank-deficient: the (reduced) normal matrix is singular, e.g.
    /// an unexcited parameter (remove it, or see [`essential_parameters`]).
    RankDeficient,
    /// The smallest right singular vector has a zero last component: the known side
    /// `b` is not explained by the unknowns (TLS solution at infinity).
    Unexplained,
    /// A block of rows has too few rows for E4.24 (`rows ≤ n_t`).
    BlockTooSmall {
        /// Block label.
        block: usize,
        /// Rows in it.
        rows: usize,
    },
    /// A block's smallest singular value is zero (exact data or an all-zero block):
    /// its weight `1/σ̂` is infinite.
    ExactBlock {
        /// Block label.
        block: usize,
    },
    /// `r_σ` must be finite and above 1.
    Ratio(f64),
    /// The SVD did not converge.
    Svd,
}

impl core::fmt::Display for EstimationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Dimension { rows, got } => write!(f, "the regressor has {rows} rows but {got} were given"),
            Self::KnownColumn { col } => write!(f, "known column {col} is out of range or listed twice"),
            Self::TooFewRows { rows, unknowns } => write!(f, "{rows} rows are too few for {unknowns} unknowns"),
            Self::NonFinite { row, col: Some(c) } => write!(f, "regressor entry ({row}, {c}) is not finite"),
            Self::NonFinite { row, col: None } => write!(f, "known side entry {row} is not finite"),
            Self::HeldValue { col } => write!(f, "the value column {col} is held at is not finite"),
            Self::NoUnknown => f.write_str("no unknown parameter"),
            Self::ZeroColumn { col } => write!(f, "column {col} is zero: its parameter is not excited by the data"),
            Self::RankDeficient => f.write_str("the regressor is rank-deficient (an unexcited or dependent parameter)"),
            Self::Unexplained => f.write_str("the known column is not explained by the unknowns (TLS at infinity)"),
            Self::BlockTooSmall { block, rows } => write!(f, "row block {block} has only {rows} rows"),
            Self::ExactBlock { block } => write!(f, "row block {block} has a zero smallest singular value"),
            Self::Ratio(r) => write!(f, "r_sigma = {r} must be finite and > 1"),
            Self::Svd => f.write_str("the SVD did not converge"),
        }
    }
}

impl core::error::Error for EstimationError {}

/// An estimate with its statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Estimated unknowns `x̂` (length `n`).
    pub x: DVector<f64>,
    /// Standard deviations `σ_x̂j` (E4.22 for TLS, `√(σ² (AᵀA)⁻¹)_jj` for LS).
    pub sigma: DVector<f64>,
    /// Relative standard deviations `%σ = 100 σ / |x̂|` (E4.23); infinite if `x̂_j = 0`.
    pub sigma_pct: DVector<f64>,
    /// Noise level: `σ̂_W` of E4.20 (TLS), or the residual σ `‖A x̂ − b‖/√(r − n)` (LS).
    pub sigma_noise: f64,
    /// Singular values of `W_t = [A  −b]` (TLS) or of `A` (LS), descending.
    pub singular_values: DVector<f64>,
    /// `‖A x̂ − b‖₂`.
    pub residual_norm: f64,
}

fn check_system(a: &DMatrix<f64>, b: &DVector<f64>) -> Result<(), EstimationError> {
    check_values(a, b)?;
    let n = a.ncols();
    if let Some(col) = (0..n).find(|&c| a.column(c).iter().all(|v| *v == 0.0)) {
        return Err(EstimationError::ZeroColumn { col });
    }
    Ok(())
}

fn check_values(a: &DMatrix<f64>, b: &DVector<f64>) -> Result<(), EstimationError> {
    let (r, n) = a.shape();
    if b.len() != r {
        return Err(EstimationError::Dimension { rows: r, got: b.len() });
    }
    if n == 0 {
        return Err(EstimationError::NoUnknown);
    }
    for c in 0..n {
        for row in 0..r {
            if !a[(row, c)].is_finite() {
                return Err(EstimationError::NonFinite { row, col: Some(c) });
            }
        }
    }
    if let Some(row) = b.iter().position(|v| !v.is_finite()) {
        return Err(EstimationError::NonFinite { row, col: None });
    }
    Ok(())
}

/// Upper-triangular factor `R` (`n × n`) of the Householder QR of `m` (`r × n`, `r ≥ n`).
fn r_factor(mut m: DMatrix<f64>) -> DMatrix<f64> {
    let (r, n) = m.shape();
    let mut hv = DVector::zeros(r);
    for k in 0..n.min(r) {
        householder_step(&mut m, k, &mut hv);
    }
    m.rows(0, n).upper_triangle()
}

/// Singular values (descending) and right singular vectors of the `r × n` matrix `m`.
fn svd_right(m: DMatrix<f64>) -> Result<(DVector<f64>, DMatrix<f64>), EstimationError> {
    let n = m.ncols();
    let mut u = r_factor(m);
    let mut s = DVector::zeros(n);
    let mut v = DMatrix::zeros(n, n);
    svd_jacobi(&mut u, &mut s, &mut v).map_err(|_| EstimationError::Svd)?;
    Ok((s, v))
}

/// Inverse of a symmetric positive-definite matrix by Cholesky.
fn spd_inverse(g: &DMatrix<f64>) -> Result<DMatrix<f64>, EstimationError> {
    let n = g.nrows();
    let mut l = DMatrix::zeros(n, n);
    cholesky(g, &mut l).map_err(|_| EstimationError::RankDeficient)?;
    let mut inv = DMatrix::identity(n, n);
    crate::linalg::cholesky_solve_mat(&l, &mut inv);
    Ok(inv)
}

fn relative(x: &DVector<f64>, sigma: &DVector<f64>) -> DVector<f64> {
    DVector::from_iterator(
        x.len(),
        x.iter()
            .zip(sigma.iter())
            .map(|(x, s)| if *x == 0.0 { f64::INFINITY } else { 100.0 * s / abs(*x) }),
    )
}

/// Total least squares (E4.14–E4.23) of `A x ≈ b`, errors on both `A` and `b`.
/// `a`: `r × n`, `b`: `r`; needs `r > n + 1`. Allocates.
pub fn tls(a: &DMatrix<f64>, b: &DVector<f64>) -> Result<Estimate, EstimationError> {
    check_system(a, b)?;
    let (r, n) = a.shape();
    let nt = n + 1;
    if r <= nt {
        return Err(EstimationError::TooFewRows { rows: r, unknowns: n });
    }
    let mut wt = DMatrix::zeros(r, nt);
    wt.view_mut((0, 0), (r, n)).copy_from(a);
    wt.set_column(n, &(-b));
    let (s, v) = svd_right(wt)?;
    let vn = v.column(nt - 1);
    let last = vn[n];
    if abs(last) <= 1e-12 * vn.norm() {
        return Err(EstimationError::Unexplained);
    }
    let x = DVector::from_iterator(n, (0..n).map(|i| vn[i] / last));
    let sn = s[nt - 1];
    let sigma_w = sn / sqrt((r - nt) as f64);
    // W̄ᵀW̄ on the first n columns = Σ_{k < n_t−1} s_k² V[0..n,k] V[0..n,k]ᵀ.
    let mut g = DMatrix::zeros(n, n);
    for k in 0..nt - 1 {
        let vk: DVector<f64> = v.view((0, k), (n, 1)).column(0).into_owned();
        g.ger(s[k] * s[k], &vk, &vk, 1.0);
    }
    let cinv = spd_inverse(&g)?;
    let scale = sigma_w * sigma_w * (1.0 + x.norm_squared());
    let sigma = DVector::from_iterator(n, (0..n).map(|j| sqrt(scale * cinv[(j, j)].max(0.0))));
    let residual_norm = (a * &x - b).norm();
    Ok(Estimate {
        sigma_pct: relative(&x, &sigma),
        x,
        sigma,
        sigma_noise: sigma_w,
        singular_values: s,
        residual_norm,
    })
}

/// Ordinary least squares (E4.13) of `A x ≈ b` (errors on `b` only), with
/// `σ̂² = ‖A x̂ − b‖² / (r − n)` and `C = σ̂² (AᵀA)⁻¹`. Needs `r > n`. Allocates.
pub fn ols(a: &DMatrix<f64>, b: &DVector<f64>) -> Result<Estimate, EstimationError> {
    check_system(a, b)?;
    let (r, n) = a.shape();
    if r <= n {
        return Err(EstimationError::TooFewRows { rows: r, unknowns: n });
    }
    let mut ab = DMatrix::zeros(r, n + 1);
    ab.view_mut((0, 0), (r, n)).copy_from(a);
    ab.set_column(n, b);
    let rf = r_factor(ab);
    let r11 = rf.view((0, 0), (n, n)).into_owned();
    let diag_max = (0..n).fold(0.0f64, |m, i| m.max(abs(r11[(i, i)])));
    if (0..n).any(|i| abs(r11[(i, i)]) <= 1e-13 * diag_max) || diag_max == 0.0 {
        return Err(EstimationError::RankDeficient);
    }
    let mut x = DVector::from_iterator(n, (0..n).map(|i| rf[(i, n)]));
    for i in (0..n).rev() {
        let mut s = x[i];
        for j in (i + 1)..n {
            s -= r11[(i, j)] * x[j];
        }
        x[i] = s / r11[(i, i)];
    }
    let residual_norm = abs(rf[(n, n)]);
    let sigma2 = residual_norm * residual_norm / (r - n) as f64;
    // (AᵀA)⁻¹ = R⁻¹R⁻ᵀ: σ_j² = σ² ‖row j of R⁻¹‖².
    let mut rinv: DMatrix<f64> = DMatrix::identity(n, n);
    for c in 0..n {
        for i in (0..n).rev() {
            let mut s = rinv[(i, c)];
            for j in (i + 1)..n {
                s -= r11[(i, j)] * rinv[(j, c)];
            }
            rinv[(i, c)] = s / r11[(i, i)];
        }
    }
    let sigma = DVector::from_iterator(n, (0..n).map(|j| sqrt(sigma2 * rinv.row(j).norm_squared())));
    let (s, _) = svd_right(a.clone())?;
    Ok(Estimate {
        sigma_pct: relative(&x, &sigma),
        x,
        sigma,
        sigma_noise: sqrt(sigma2),
        singular_values: s,
        residual_norm,
    })
}

/// Which estimator [`essential_parameters`] iterates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// [`tls`].
    Tls,
    /// [`ols`].
    Ols,
}

/// A weighted TLS estimate (E4.24).
#[derive(Debug, Clone, PartialEq)]
pub struct WeightedEstimate {
    /// The TLS estimate on the weighted rows (σ of the weighted problem).
    pub estimate: Estimate,
    /// `σ̂_{W_i} = s_min(W_{t,i}) / √(r_i − n_t)` of each block (E4.24).
    pub block_sigma: Vec<f64>,
}

/// Weighted TLS (§4.2.4, E4.24): the rows with label `blocks[row] = i` (e.g. the six
/// directions F_x … m_z of a drone) form `W_{t,i} = [A_i  −b_i]`; each is weighted by
/// `1/σ̂_{W_i}`, `σ̂_{W_i} = s_min(W_{t,i}) / √(r_i − n_{t,i})` (the thesis writes `r/6` for
/// `r_i`, six equal blocks), then [`tls`] runs on the weighted system. Allocates.
///
/// Departure from E4.24 as printed: `s_min` is the smallest *structurally non-zero*
/// singular value of the block (those below `1e-10 s_max` are dropped) and `n_{t,i}` the
/// block's rank, over the columns not identically zero on its rows. Taken literally,
/// E4.24 gives `s_min = 0` for every block of a drone — its force rows do not involve
/// the six inertias nor `k_d`, its moment rows not the mass, and its roll row sees `YY`,
/// `ZZ` only as `ZZ − YY` — hence an infinite weight.
pub fn wtls(a: &DMatrix<f64>, b: &DVector<f64>, blocks: &[usize]) -> Result<WeightedEstimate, EstimationError> {
    check_system(a, b)?;
    let (r, n) = a.shape();
    if blocks.len() != r {
        return Err(EstimationError::Dimension {
            rows: r,
            got: blocks.len(),
        });
    }
    let nt = n + 1;
    let nblocks = blocks.iter().max().map_or(0, |m| m + 1);
    let mut block_sigma = vec![0.0; nblocks];
    for (blk, sig) in block_sigma.iter_mut().enumerate() {
        let rows: Vec<usize> = (0..r).filter(|&i| blocks[i] == blk).collect();
        if rows.is_empty() {
            *sig = f64::NAN;
            continue;
        }
        // The block's own columns: those not identically zero on its rows (e.g. the
        // force rows of a drone do not involve the inertias nor k_d).
        let col_norm = |c: usize| -> f64 {
            rows.iter()
                .map(|&i| if c < n { a[(i, c)] * a[(i, c)] } else { b[i] * b[i] })
                .sum::<f64>()
        };
        let norms: Vec<f64> = (0..nt).map(col_norm).collect();
        let nmax = norms.iter().cloned().fold(0.0, f64::max);
        let cols: Vec<usize> = (0..nt).filter(|&c| norms[c] > 1e-28 * nmax && norms[c] > 0.0).collect();
        let nti = cols.len();
        if nti == 0 {
            return Err(EstimationError::ExactBlock { block: blk });
        }
        if rows.len() <= nti {
            return Err(EstimationError::BlockTooSmall {
                block: blk,
                rows: rows.len(),
            });
        }
        let mut wi = DMatrix::zeros(rows.len(), nti);
        for (k, &i) in rows.iter().enumerate() {
            for (j, &c) in cols.iter().enumerate() {
                wi[(k, j)] = if c < n { a[(i, c)] } else { -b[i] };
            }
        }
        let (s, _) = svd_right(wi)?;
        // Structural rank of the block: singular values that are exactly zero up to
        // rounding come from combinations of columns that cancel on these rows for any
        // data (e.g. `YY` and `ZZ` enter a drone's roll row only as `ZZ − YY`).
        let rank = s.iter().filter(|v| **v > 1e-10 * s[0]).count();
        if rank == 0 {
            return Err(EstimationError::ExactBlock { block: blk });
        }
        let smin = s[rank - 1];
        *sig = smin / sqrt((rows.len() - rank) as f64);
    }
    let mut aw = a.clone();
    let mut bw = b.clone();
    for i in 0..r {
        let w = 1.0 / block_sigma[blocks[i]];
        aw.row_mut(i).scale_mut(w);
        bw[i] *= w;
    }
    Ok(WeightedEstimate {
        estimate: tls(&aw, &bw)?,
        block_sigma,
    })
}

/// The result of [`essential_parameters`].
#[derive(Debug, Clone, PartialEq)]
pub struct Essential {
    /// Columns of `a` kept (the essential parameters), ascending.
    pub kept: Vec<usize>,
    /// Columns removed, in removal order, with their `%σ` when removed (`∞` for a zero column).
    pub removed: Vec<(usize, f64)>,
    /// The final estimate on the kept columns (`x[i]` belongs to `kept[i]`).
    pub estimate: Estimate,
}

/// Essential parameters (§4.2.4): estimate, and while `max %σ / min %σ ≥ r_σ` remove the
/// parameter with the largest relative standard deviation and estimate again. Columns
/// that are exactly zero (not excited at all) are removed first. `r_sigma`: the thesis
/// advises 10–30 (default [`DEFAULT_R_SIGMA`]).
///
/// Departure: the thesis's text says "the parameter with the largest standard deviation";
/// we remove the largest *relative* one (`%σ`, E4.23), the quantity of its stopping
/// criterion — absolute σ of parameters in different units cannot be compared.
pub fn essential_parameters(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    r_sigma: f64,
    method: Method,
) -> Result<Essential, EstimationError> {
    essential_parameters_held(a, b, r_sigma, method, None)
}

/// [`essential_parameters`] with the removed parameters *held at prior values* instead
/// of set to zero: when column `c` is removed its contribution `a[:, c]·held[c]` moves to
/// the known side (`b ← b − a[:, c] held[c]`) before the next estimate. `held = None` is
/// the thesis's rule (§4.2.4: a non-essential parameter is dropped, i.e. zero).
///
/// Ours, for the whole robot (`fpr identify --whole`): there the robot file gives every
/// standard parameter (from CAD or weighing), and a poorly determined parameter is not
/// negligible — on `two_drones_prototype_identification` the 22 dropped base parameters
/// include `B1.XX + D1.YY + B2.YY` = 0.204 kg·m² and `D1.MY` = 3.4e-3 kg·m; set to zero
/// they bias the parameters kept (`B1.MX` −4…−8 % over 6 seeds). Zero columns (not
/// excited) are held as well; their value does not change `b`.
///
/// `held` must have one finite value per column of `a`.
pub fn essential_parameters_held(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    r_sigma: f64,
    method: Method,
    held: Option<&DVector<f64>>,
) -> Result<Essential, EstimationError> {
    if !(r_sigma.is_finite() && r_sigma > 1.0) {
        return Err(EstimationError::Ratio(r_sigma));
    }
    check_values(a, b)?;
    let (r, n) = a.shape();
    if let Some(h) = held {
        if h.len() != n {
            return Err(EstimationError::Dimension { rows: n, got: h.len() });
        }
        if let Some(c) = h.iter().position(|v| !v.is_finite()) {
            return Err(EstimationError::HeldValue { col: c });
        }
    }
    let mut b = b.clone();
    let max_norm = (0..n).fold(0.0f64, |m, c| m.max(a.column(c).norm()));
    let mut kept: Vec<usize> = Vec::new();
    let mut removed = Vec::new();
    for c in 0..n {
        if a.column(c).norm() <= 1e-14 * max_norm {
            removed.push((c, f64::INFINITY));
        } else {
            kept.push(c);
        }
    }
    loop {
        if kept.is_empty() {
            return Err(EstimationError::NoUnknown);
        }
        let mut sub = DMatrix::zeros(r, kept.len());
        for (i, &c) in kept.iter().enumerate() {
            sub.set_column(i, &a.column(c));
        }
        let est = match method {
            Method::Tls => tls(&sub, &b)?,
            Method::Ols => ols(&sub, &b)?,
        };
        let (mut imax, mut pmax, mut pmin) = (0, f64::NEG_INFINITY, f64::INFINITY);
        for (i, p) in est.sigma_pct.iter().enumerate() {
            if *p > pmax {
                pmax = *p;
                imax = i;
            }
            pmin = pmin.min(*p);
        }
        if kept.len() == 1 || pmax / pmin < r_sigma {
            return Ok(Essential {
                kept,
                removed,
                estimate: est,
            });
        }
        let c = kept.remove(imax);
        if let Some(h) = held {
            b.axpy(-h[c], &a.column(c), 1.0);
        }
        removed.push((c, pmax));
    }
}

/// Default `r_σ` of [`essential_parameters`] (the thesis advises 10–30).
pub const DEFAULT_R_SIGMA: f64 = 20.0;

/// The result of [`split_known`].
#[derive(Debug, Clone, PartialEq)]
pub struct KnownSplit {
    /// Columns of the unknowns, `r × (n − n_known)`.
    pub a: DMatrix<f64>,
    /// Known side `b = −Σ value·M[:, column]`, `r`.
    pub b: DVector<f64>,
    /// Original column of each column of `a`.
    pub unknown: Vec<usize>,
}

/// Turns a homogeneous system `M θ ≈ 0` into `A x ≈ b` by fixing the known parameters
/// (the scale of §4.2.3: a measured mass): `known` lists `(column, value)`; then
/// `A` = the other columns (in order, listed in `unknown`), `b = −Σ value·M[:, column]`.
/// This is E4.10–E4.12 for any set of known parameters. Allocates.
pub fn split_known(m: &DMatrix<f64>, known: &[(usize, f64)]) -> Result<KnownSplit, EstimationError> {
    let (r, n) = m.shape();
    for (i, &(c, v)) in known.iter().enumerate() {
        if c >= n || known[..i].iter().any(|(o, _)| *o == c) {
            return Err(EstimationError::KnownColumn { col: c });
        }
        if !v.is_finite() {
            return Err(EstimationError::HeldValue { col: c });
        }
    }
    let unknown: Vec<usize> = (0..n).filter(|c| !known.iter().any(|(k, _)| k == c)).collect();
    let mut a = DMatrix::zeros(r, unknown.len());
    for (i, &c) in unknown.iter().enumerate() {
        a.set_column(i, &m.column(c));
    }
    let mut b = DVector::zeros(r);
    for &(c, v) in known {
        b.axpy(-v, &m.column(c), 1.0);
    }
    Ok(KnownSplit { a, b, unknown })
}

/// Residual statistics of one block of rows (a direction), as in T4.1–T4.4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockResidual {
    /// Rows in the block.
    pub rows: usize,
    /// RMS of the residual `A x − b` over the block (unit of the rows: N, N·m).
    pub rms: f64,
    /// RMS of the effort (the known-input side, see [`block_residuals`]) over the block.
    pub effort_rms: f64,
    /// `100 · rms / effort_rms` (the "erreur résiduelle relative" of T4.1; infinite when
    /// the effort is zero, e.g. the lateral forces of a drone, which T4.1 leaves blank).
    pub relative_pct: f64,
}

/// Residuals of `A x − b` per block of rows (`blocks[row]`), with the effort of each row
/// `−Σ_{c ∈ effort_columns} A[row, c] x_c` — for a drone system ([`super::drone::drone_system`],
/// `A = [−D_k D]`) `effort_columns = [0, 1]` gives the rotor wrench `D_k k`. Evaluated on
/// the identification data this gives T4.1–T4.3's residual rows; on another flight, the
/// cross-validation of T4.4. Allocates.
pub fn block_residuals(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    x: &DVector<f64>,
    blocks: &[usize],
    effort_columns: &[usize],
) -> Result<Vec<BlockResidual>, EstimationError> {
    check_values(a, b)?;
    let (r, n) = a.shape();
    if x.len() != n {
        return Err(EstimationError::Dimension { rows: n, got: x.len() });
    }
    if blocks.len() != r {
        return Err(EstimationError::Dimension {
            rows: r,
            got: blocks.len(),
        });
    }
    if let Some(&c) = effort_columns.iter().find(|&&c| c >= n) {
        return Err(EstimationError::KnownColumn { col: c });
    }
    let nblocks = blocks.iter().max().map_or(0, |m| m + 1);
    let mut acc = vec![(0usize, 0.0f64, 0.0f64); nblocks];
    let res = a * x - b;
    for i in 0..r {
        let e: f64 = -effort_columns.iter().map(|&c| a[(i, c)] * x[c]).sum::<f64>();
        let s = &mut acc[blocks[i]];
        s.0 += 1;
        s.1 += res[i] * res[i];
        s.2 += e * e;
    }
    Ok(acc
        .iter()
        .map(|&(rows, r2, e2)| {
            let k = rows.max(1) as f64;
            let (rms, effort_rms) = (sqrt(r2 / k), sqrt(e2 / k));
            BlockResidual {
                rows,
                rms,
                effort_rms,
                relative_pct: if effort_rms > 0.0 {
                    100.0 * rms / effort_rms
                } else {
                    f64::INFINITY
                },
            }
        })
        .collect())
}
