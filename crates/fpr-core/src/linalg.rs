//! Small dense linear algebra that works in place on preallocated storage
//! (nalgebra's decompositions of dynamic matrices allocate).

use crate::fmath::{abs, sqrt};
use nalgebra::{DMatrix, DVector};

/// Why a factorisation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinalgError {
    /// The matrix is not (numerically) symmetric positive definite.
    NotPositiveDefinite,
    /// Sizes do not match.
    Dimension,
}

impl core::fmt::Display for LinalgError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotPositiveDefinite => f.write_str("matrix is not symmetric positive definite"),
            Self::Dimension => f.write_str("matrix sizes do not match"),
        }
    }
}

impl core::error::Error for LinalgError {}

/// The Gram matrix `AᵀA` of `a` (`m × n`) into `out` (`n × n`): the upper triangle as
/// dot products of the contiguous columns, mirrored (exactly symmetric; half the
/// multiply-adds of the dense product). Same units as `a` squared.
pub fn gram(a: &DMatrix<f64>, out: &mut DMatrix<f64>) -> Result<(), LinalgError> {
    let (m, n) = a.shape();
    if out.shape() != (n, n) {
        return Err(LinalgError::Dimension);
    }
    let av = a.as_slice();
    for j in 0..n {
        let cj = &av[j * m..(j + 1) * m];
        for i in 0..=j {
            let ci = &av[i * m..(i + 1) * m];
            let mut acc = 0.0;
            for (x, y) in ci.iter().zip(cj) {
                acc += x * y;
            }
            out[(i, j)] = acc;
            out[(j, i)] = acc;
        }
    }
    Ok(())
}

/// Cholesky factorisation `A = L Lᵀ` of the symmetric positive-definite `a` into the
/// lower triangle of `l` (same size; upper triangle zeroed). For the orders of the
/// shipped robots' models (4, 9, 10) with the size known at compile time
/// (`cholesky_fixed`: the same operations, bit-identical, unit test below).
pub fn cholesky(a: &DMatrix<f64>, l: &mut DMatrix<f64>) -> Result<(), LinalgError> {
    let n = a.nrows();
    if a.ncols() != n || l.shape() != (n, n) {
        return Err(LinalgError::Dimension);
    }
    match n {
        4 => cholesky_fixed::<4>(a.as_slice(), l.as_mut_slice()),
        9 => cholesky_fixed::<9>(a.as_slice(), l.as_mut_slice()),
        10 => cholesky_fixed::<10>(a.as_slice(), l.as_mut_slice()),
        _ => cholesky_dynamic(a, l),
    }
}

/// [`cholesky_dynamic`] of the column-major `N × N` `av` into `lv` (both length `N²`):
/// the same loops with `N` a constant (no bounds checks, unrolled).
fn cholesky_fixed<const N: usize>(av: &[f64], lv: &mut [f64]) -> Result<(), LinalgError> {
    let (Some(av), Some(lv)) = (av.get(..N * N), lv.get_mut(..N * N)) else {
        return Err(LinalgError::Dimension);
    };
    // On stack columns (copied out at the end, also on failure: the dynamic version
    // leaves the columns it reached in `l`).
    let mut lc = [[0.0; N]; N];
    let r = cholesky_columns::<N>(av, &mut lc);
    let written = match r {
        Ok(()) => N,
        Err(j) => j + 1,
    };
    for (dst, src) in lv.chunks_exact_mut(N).zip(&lc).take(written) {
        dst.copy_from_slice(src);
    }
    r.map_err(|_| LinalgError::NotPositiveDefinite)
}

/// The loops of [`cholesky_fixed`] on stack columns `lc[j]`; `Err(j)`: the pivot of
/// column `j` is not positive.
fn cholesky_columns<const N: usize>(av: &[f64], lc: &mut [[f64; N]; N]) -> Result<(), usize> {
    for j in 0..N {
        let (done, rest) = lc.split_at_mut(j);
        let col = &mut rest[0];
        col[..j].fill(0.0);
        col[j..].copy_from_slice(&av[j * N + j..(j + 1) * N]);
        for ck in done.iter() {
            let ljk = ck[j];
            if ljk != 0.0 {
                for (ci, lk) in col[j..].iter_mut().zip(&ck[j..]) {
                    *ci -= ljk * lk;
                }
            }
        }
        let d = col[j];
        if d.is_nan() || d <= 0.0 {
            return Err(j);
        }
        let d = sqrt(d);
        col[j] = d;
        let inv = 1.0 / d;
        for c in col[j + 1..].iter_mut() {
            *c *= inv;
        }
    }
    Ok(())
}

/// [`cholesky`] for any order (sizes checked by the caller).
fn cholesky_dynamic(a: &DMatrix<f64>, l: &mut DMatrix<f64>) -> Result<(), LinalgError> {
    let n = a.nrows();
    // Left-looking, column by column: every inner loop is an axpy on contiguous
    // columns of the column-major factor.
    let av = a.as_slice();
    let lv = l.as_mut_slice();
    for j in 0..n {
        let (done, rest) = lv.split_at_mut(j * n);
        let col = &mut rest[..n];
        col[..j].fill(0.0);
        col[j..].copy_from_slice(&av[j * n + j..(j + 1) * n]);
        for k in 0..j {
            let ck = &done[k * n..(k + 1) * n];
            let ljk = ck[j];
            if ljk != 0.0 {
                for (ci, lk) in col[j..].iter_mut().zip(&ck[j..]) {
                    *ci -= ljk * lk;
                }
            }
        }
        let d = col[j];
        if d.is_nan() || d <= 0.0 {
            return Err(LinalgError::NotPositiveDefinite);
        }
        let d = sqrt(d);
        col[j] = d;
        let inv = 1.0 / d;
        for i in (j + 1)..n {
            col[i] *= inv;
        }
    }
    Ok(())
}

/// Largest order solved with reciprocals on the stack (larger factors divide).
const RECIPROCALS: usize = 32;

/// Solves `L Lᵀ X = B` in place on the contiguous column-major `x` (`n` rows, any
/// number of columns). Column-oriented: every inner loop walks a column of the
/// column-major factor, applied to every right-hand side before the next (one pass
/// over `L` for all columns, independent chains for the pipeline). The diagonal's
/// reciprocals are computed once: the divisions leave the dependency chains.
#[inline]
fn llt_solve_columns(l: &[f64], n: usize, x: &mut [f64]) {
    match n {
        4 => llt_solve_columns_fixed::<4>(l, x),
        9 => llt_solve_columns_fixed::<9>(l, x),
        10 => llt_solve_columns_fixed::<10>(l, x),
        _ => llt_solve_columns_dynamic(l, n, x),
    }
}

/// [`llt_solve_columns_dynamic`] with the order `N ≤ 32` a constant: the same
/// operations in the same order (bit-identical, unit test below).
fn llt_solve_columns_fixed<const N: usize>(l: &[f64], x: &mut [f64]) {
    let Some(l) = l.get(..N * N) else {
        return;
    };
    let mut inv = [0.0; N];
    for k in 0..N {
        inv[k] = 1.0 / l[k * N + k];
    }
    // Column by column on a stack copy: each entry receives the operations of the
    // dynamic version in the same order (the columns are independent).
    for c in x.chunks_exact_mut(N) {
        let mut y = [0.0; N];
        y.copy_from_slice(c);
        for k in 0..N {
            let col = &l[k * N + k + 1..(k + 1) * N];
            let xk = y[k] * inv[k];
            y[k] = xk;
            for (xi, li) in y[k + 1..].iter_mut().zip(col) {
                *xi -= li * xk;
            }
        }
        for i in (0..N).rev() {
            let col = &l[i * N + i + 1..(i + 1) * N];
            let dot: f64 = col.iter().zip(&y[i + 1..]).map(|(a, b)| a * b).sum();
            y[i] = (y[i] - dot) * inv[i];
        }
        c.copy_from_slice(&y);
    }
}

/// [`llt_solve_columns`] for any order.
fn llt_solve_columns_dynamic(l: &[f64], n: usize, x: &mut [f64]) {
    if n == 0 {
        return;
    }
    let cols = x.len() / n;
    let x = &mut x[..cols * n];
    if n > RECIPROCALS {
        for c in x.chunks_exact_mut(n) {
            llt_solve_divide(l, n, c);
        }
        return;
    }
    let mut inv = [0.0; RECIPROCALS];
    for k in 0..n {
        inv[k] = 1.0 / l[k * n + k];
    }
    // L Y = B (forward, by columns of L).
    for k in 0..n {
        let col = &l[k * n + k + 1..(k + 1) * n];
        for c in x.chunks_exact_mut(n) {
            let xk = c[k] * inv[k];
            c[k] = xk;
            for (xi, li) in c[k + 1..].iter_mut().zip(col) {
                *xi -= li * xk;
            }
        }
    }
    // Lᵀ X = Y (backward, dot products with columns of L).
    for i in (0..n).rev() {
        let col = &l[i * n + i + 1..(i + 1) * n];
        for c in x.chunks_exact_mut(n) {
            let dot: f64 = col.iter().zip(&c[i + 1..]).map(|(a, b)| a * b).sum();
            c[i] = (c[i] - dot) * inv[i];
        }
    }
}

/// [`llt_solve_columns`] for one column of a factor too large for the stack buffer.
fn llt_solve_divide(l: &[f64], n: usize, x: &mut [f64]) {
    for k in 0..n {
        let col = &l[k * n..(k + 1) * n];
        let xk = x[k] / col[k];
        x[k] = xk;
        for (xi, li) in x[k + 1..].iter_mut().zip(&col[k + 1..]) {
            *xi -= li * xk;
        }
    }
    for i in (0..n).rev() {
        let col = &l[i * n..(i + 1) * n];
        let dot: f64 = col[i + 1..].iter().zip(&x[i + 1..]).map(|(a, b)| a * b).sum();
        x[i] = (x[i] - dot) / col[i];
    }
}

/// Solves `L Lᵀ x = b` in place on `b` (a vector) with a factor from [`cholesky`].
pub fn cholesky_solve_vec(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = l.nrows();
    llt_solve_columns(l.as_slice(), n, &mut b.as_mut_slice()[..n]);
}

/// Solves `L Lᵀ X = B` in place on every column of `b`.
pub fn cholesky_solve_mat(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let n = l.nrows();
    llt_solve_columns(l.as_slice(), n, b.as_mut_slice());
}

/// One-sided Jacobi SVD (Hestenes) of the `m × n` matrix held in `u`, in place:
/// on return `u` holds `U Σ` normalised to `U` (columns of zero singular value are
/// left zero), `s` the singular values (length `n`, descending) and `v` the `n × n`
/// right singular vectors, so that `A = U diag(s) Vᵀ`. Accurate to working precision
/// even for nearly rank-deficient matrices (the reason to prefer it here).
/// Returns the number of sweeps used.
pub fn svd_jacobi(u: &mut DMatrix<f64>, s: &mut DVector<f64>, v: &mut DMatrix<f64>) -> Result<usize, LinalgError> {
    let (m, n) = u.shape();
    if s.len() != n || v.shape() != (n, n) {
        return Err(LinalgError::Dimension);
    }
    v.fill_with_identity();
    let mut sweeps = 0;
    for sweep in 0..60 {
        sweeps = sweep + 1;
        let mut rotated = false;
        for p in 0..n {
            for q in (p + 1)..n {
                let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
                for i in 0..m {
                    let (a, b) = (u[(i, p)], u[(i, q)]);
                    alpha += a * a;
                    beta += b * b;
                    gamma += a * b;
                }
                if gamma == 0.0 || abs(gamma) <= 1e-15 * sqrt(alpha * beta) {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (abs(zeta) + sqrt(1.0 + zeta * zeta));
                let t = if zeta == 0.0 { 1.0 } else { t };
                let c = 1.0 / sqrt(1.0 + t * t);
                let sn = c * t;
                for i in 0..m {
                    let (a, b) = (u[(i, p)], u[(i, q)]);
                    u[(i, p)] = c * a - sn * b;
                    u[(i, q)] = sn * a + c * b;
                }
                for i in 0..n {
                    let (a, b) = (v[(i, p)], v[(i, q)]);
                    v[(i, p)] = c * a - sn * b;
                    v[(i, q)] = sn * a + c * b;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    for j in 0..n {
        let mut nrm = 0.0;
        for i in 0..m {
            nrm += u[(i, j)] * u[(i, j)];
        }
        s[j] = sqrt(nrm);
    }
    // Sort descending (selection sort: n is small), swapping columns of U and V.
    for j in 0..n {
        let mut best = j;
        for k in (j + 1)..n {
            if s[k] > s[best] {
                best = k;
            }
        }
        if best != j {
            s.swap_rows(j, best);
            u.swap_columns(j, best);
            v.swap_columns(j, best);
        }
    }
    let tiny = s.get(0).copied().unwrap_or(0.0) * 1e-14;
    for j in 0..n {
        if s[j] > tiny && s[j] > 0.0 {
            let inv = 1.0 / s[j];
            for i in 0..m {
                u[(i, j)] *= inv;
            }
        } else {
            for i in 0..m {
                u[(i, j)] = 0.0;
            }
        }
    }
    Ok(sweeps)
}

/// How the last [`PseudoInverse::solve_transpose`] was computed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PinvReport {
    /// The Gram matrix was ill-conditioned: the SVD path was used.
    pub via_svd: bool,
    /// Smallest singular value (exact on the SVD path; on the Cholesky path a lower
    /// bound-style estimate `√(min pivot)` of the Gram matrix factor).
    pub sigma_min: f64,
    /// Largest singular value estimate (`√(max Gram diagonal)` on the Cholesky path).
    pub sigma_max: f64,
    /// Singular values below the damping threshold were damped.
    pub damped: bool,
}

/// Preallocated minimum-norm solver of `Aᵀ x = b` for a tall `m × n` matrix `A`
/// (`x = (Aᵀ)⁺ b`, E2.29), robust near rank loss.
///
/// Regular case: `x = A (AᵀA)⁻¹ b` by Cholesky (exact Moore–Penrose solution, cheap).
/// When the Cholesky pivots reveal `cond(A) ≳ 1/√switch_ratio` it switches to the
/// one-sided Jacobi SVD `A = U S Vᵀ`, `x = U S⁺ Vᵀ b` with `s⁺ = 1/s` for
/// `s ≥ λ = damping·s_max` and `s⁺ = s/λ²` below (continuous, bounded by `1/λ`):
/// near a singularity the solution stays bounded instead of diverging.
#[derive(Debug, Clone)]
pub struct PseudoInverse {
    gram: DMatrix<f64>,
    chol: DMatrix<f64>,
    y: DVector<f64>,
    u: DMatrix<f64>,
    s: DVector<f64>,
    v: DMatrix<f64>,
    /// Pivot ratio `min/max` of the Cholesky factor of `AᵀA` below which the SVD path is
    /// used (default `1e-6`, i.e. `cond(A)` above ~1e3).
    pub switch_ratio: f64,
    /// Relative damping `λ/s_max` of the SVD path (default `1e-3`).
    pub damping: f64,
}

impl PseudoInverse {
    /// Workspace for `m × n` matrices.
    pub fn new(m: usize, n: usize) -> Self {
        Self {
            gram: DMatrix::zeros(n, n),
            chol: DMatrix::zeros(n, n),
            y: DVector::zeros(n),
            u: DMatrix::zeros(m, n),
            s: DVector::zeros(n),
            v: DMatrix::zeros(n, n),
            switch_ratio: 1e-6,
            damping: 1e-3,
        }
    }

    /// `x = (Aᵀ)⁺ b` into `out` (length `m`). Sizes must match the workspace
    /// (checked in debug builds). No allocation.
    pub fn solve_transpose(&mut self, a: &DMatrix<f64>, b: &DVector<f64>, out: &mut DVector<f64>) -> PinvReport {
        let (m, n) = a.shape();
        debug_assert_eq!(self.u.shape(), (m, n));
        debug_assert_eq!(b.len(), n);
        debug_assert_eq!(out.len(), m);
        let sized = gram(a, &mut self.gram).is_ok();
        debug_assert!(sized);
        let mut max_diag: f64 = 0.0;
        for j in 0..n {
            max_diag = max_diag.max(self.gram[(j, j)]);
        }
        if cholesky(&self.gram, &mut self.chol).is_ok() {
            let (mut pmin, mut pmax) = (f64::INFINITY, 0.0f64);
            for j in 0..n {
                let d = self.chol[(j, j)] * self.chol[(j, j)];
                pmin = pmin.min(d);
                pmax = pmax.max(d);
            }
            if pmax > 0.0 && pmin >= self.switch_ratio * pmax {
                self.y.copy_from(b);
                cholesky_solve_vec(&self.chol, &mut self.y);
                out.gemv(1.0, a, &self.y, 0.0);
                return PinvReport {
                    via_svd: false,
                    sigma_min: sqrt(pmin),
                    sigma_max: sqrt(max_diag),
                    damped: false,
                };
            }
        }
        self.u.copy_from(a);
        if svd_jacobi(&mut self.u, &mut self.s, &mut self.v).is_err() {
            out.fill(0.0);
            return PinvReport {
                via_svd: true,
                sigma_min: 0.0,
                sigma_max: 0.0,
                damped: true,
            };
        }
        let smax = if n > 0 { self.s[0] } else { 0.0 };
        let lam = self.damping * smax;
        let mut damped = false;
        // y = S⁺ Vᵀ b, then x = U y.
        for j in 0..n {
            let mut vb = 0.0;
            for i in 0..n {
                vb += self.v[(i, j)] * b[i];
            }
            let sj = self.s[j];
            let inv = if sj >= lam && sj > 0.0 {
                1.0 / sj
            } else if lam > 0.0 {
                damped = true;
                sj / (lam * lam)
            } else {
                0.0
            };
            self.y[j] = inv * vb;
        }
        out.gemv(1.0, &self.u, &self.y, 0.0);
        PinvReport {
            via_svd: true,
            sigma_min: if n > 0 { self.s[n - 1] } else { 0.0 },
            sigma_max: smax,
            damped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `gram` equals the dense `AᵀA` (pseudo-random 12 × 10 and 6 × 4, as in the
    /// estimator's normal equations and the controller's pseudo-inverses); a wrong size
    /// is refused.
    #[test]
    fn gram_matches_the_dense_product() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut r = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for (m, n) in [(12, 10), (6, 4), (3, 5)] {
            let a = DMatrix::from_fn(m, n, |_, _| r());
            let want = a.transpose() * &a;
            let mut got = DMatrix::from_element(n, n, f64::NAN);
            gram(&a, &mut got).unwrap();
            assert!((&got - &want).norm() < 1e-12 * want.norm(), "{}", (&got - &want).norm());
            assert_eq!(got, got.transpose());
        }
        let mut wrong = DMatrix::zeros(3, 3);
        assert_eq!(gram(&DMatrix::zeros(2, 4), &mut wrong), Err(LinalgError::Dimension));
    }

    #[test]
    fn svd_reconstructs_and_orders() {
        let a = DMatrix::from_row_slice(4, 3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.5, -1.0, 0.5, 2.0]);
        let mut u = a.clone();
        let mut s = DVector::zeros(3);
        let mut v = DMatrix::zeros(3, 3);
        svd_jacobi(&mut u, &mut s, &mut v).unwrap();
        let rec = &u * DMatrix::from_diagonal(&s) * v.transpose();
        assert!((rec - &a).norm() < 1e-12);
        assert!(s[0] >= s[1] && s[1] >= s[2]);
        // Independent reference: eigenvalues of AᵀA.
        let mut ev: alloc::vec::Vec<f64> = (a.transpose() * &a)
            .symmetric_eigen()
            .eigenvalues
            .iter()
            .map(|x| x.sqrt())
            .collect();
        ev.sort_by(|x, y| y.total_cmp(x));
        for k in 0..3 {
            assert!((ev[k] - s[k]).abs() < 1e-10 * ev[0]);
        }
    }

    #[test]
    fn pseudo_inverse_is_moore_penrose_and_bounded_near_rank_loss() {
        let a = DMatrix::from_row_slice(4, 3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.5, -1.0, 0.5, 2.0]);
        let b = DVector::from_row_slice(&[0.3, -1.0, 2.0]);
        let mut p = PseudoInverse::new(4, 3);
        let mut x = DVector::zeros(4);
        let r = p.solve_transpose(&a, &b, &mut x);
        assert!(!r.via_svd);
        let reference = a.transpose().pseudo_inverse(1e-14).unwrap() * &b;
        assert!(
            (&x - &reference).norm() < 1e-10 * reference.norm(),
            "{x} vs {reference}"
        );
        // Forced SVD path gives the same answer on a regular matrix.
        p.switch_ratio = 2.0;
        let r = p.solve_transpose(&a, &b, &mut x);
        assert!(r.via_svd && !r.damped);
        assert!(
            (&x - &reference).norm() < 1e-10 * reference.norm(),
            "{x} vs {reference}"
        );
        // Rank-deficient: third column = first + second.
        let mut s = a.clone();
        for i in 0..4 {
            s[(i, 2)] = s[(i, 0)] + s[(i, 1)];
        }
        let mut p = PseudoInverse::new(4, 3);
        let r = p.solve_transpose(&s, &b, &mut x);
        assert!(r.via_svd && r.damped && x.iter().all(|v| v.is_finite()));
        assert!(x.norm() < 1e4 * b.norm());
    }

    #[test]
    fn cholesky_solves() {
        let a = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
        let mut l = DMatrix::zeros(3, 3);
        cholesky(&a, &mut l).unwrap();
        let b = DVector::from_row_slice(&[1.0, -2.0, 0.5]);
        let mut x = b.clone();
        cholesky_solve_vec(&l, &mut x);
        assert!((&a * x - b).norm() < 1e-13);
        let bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let mut l2 = DMatrix::zeros(2, 2);
        assert_eq!(cholesky(&bad, &mut l2), Err(LinalgError::NotPositiveDefinite));
    }

    #[test]
    fn fixed_size_cholesky_and_solves_are_the_dynamic_ones_to_the_bit() {
        let mut seed = 0x2026_u64;
        let mut r = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for n in [4usize, 9, 10] {
            for _ in 0..50 {
                let g = DMatrix::from_fn(n, n, |_, _| r());
                let mut a = &g * g.transpose() + DMatrix::identity(n, n) * 0.1;
                a[(n - 1, 0)] = 0.0; // an exact zero in the factor's first column
                a[(0, n - 1)] = 0.0;
                let (mut l1, mut l2) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
                let r1 = cholesky_dynamic(&a, &mut l1);
                let r2 = cholesky(&a, &mut l2);
                assert_eq!(r1, r2);
                if r1.is_err() {
                    continue;
                }
                assert_eq!(l1, l2, "n = {n}");
                // Independent check: L Lᵀ = A to rounding.
                assert!((&l2 * l2.transpose() - &a).norm() <= 1e-12 * a.norm());
                let b = DMatrix::from_fn(n, 5, |_, _| r());
                let (mut x1, mut x2) = (b.clone(), b.clone());
                llt_solve_columns_dynamic(l1.as_slice(), n, x1.as_mut_slice());
                cholesky_solve_mat(&l2, &mut x2);
                assert_eq!(x1, x2, "n = {n}");
            }
            // Not positive definite (at a middle column): the same refusal, the same
            // columns written.
            let mut bad = DMatrix::<f64>::identity(n, n) * 2.0;
            bad[(n / 2, n / 2)] = -1.0;
            bad[(n / 2, 0)] = 0.5;
            bad[(0, n / 2)] = 0.5;
            let (mut l1, mut l2) = (DMatrix::from_element(n, n, 7.0), DMatrix::from_element(n, n, 7.0));
            assert_eq!(cholesky(&bad, &mut l2), Err(LinalgError::NotPositiveDefinite));
            assert_eq!(cholesky_dynamic(&bad, &mut l1), Err(LinalgError::NotPositiveDefinite));
            assert_eq!(l1, l2, "n = {n}, refused");
        }
    }

    #[test]
    fn multi_column_solves_match_the_residual_on_both_paths() {
        // Orders below and above the stack buffer of reciprocals (32), several columns.
        for n in [1usize, 5, 10, 32, 33, 40] {
            let mut seed = 0x9e37_79b9_u64 + n as u64;
            let mut r = || {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            let g = DMatrix::from_fn(n, n, |_, _| r());
            let a = &g * g.transpose() + DMatrix::identity(n, n) * 0.5;
            let mut l = DMatrix::zeros(n, n);
            cholesky(&a, &mut l).unwrap();
            let b = DMatrix::from_fn(n, 7, |_, _| r());
            let mut x = b.clone();
            cholesky_solve_mat(&l, &mut x);
            assert!((&a * &x - &b).norm() < 1e-11 * b.norm(), "n = {n}");
            for c in 0..7 {
                let mut v = b.column(c).into_owned();
                cholesky_solve_vec(&l, &mut v);
                assert!((v - x.column(c)).norm() < 1e-12, "n = {n}, column {c}");
            }
        }
    }
}
