//! Physically consistent least squares: `min ‖A x − b‖²` subject to every body's
//! pseudo-inertia matrix being positive semidefinite (the LMI `J(χ) ⪰ 0` of Wensing,
//! Kim & Slotine 2017, [`super::rigid_body::pseudo_inertia`]).
//!
//! Solver: ADMM on the splitting `J_k(x) = Z_k`, `Z_k ⪰ 0` (Boyd et al. 2011, §5):
//! `x ← argmin ½‖Ax − b‖² + ρ/2 Σ‖J_k(x) − Z_k + U_k‖²_F` (one Cholesky of
//! `AᵀA + ρ Σ L_kᵀL_k`, factorised once), `Z_k ← Π_⪰0(J_k(x) + U_k)` (eigenvalues of a
//! 4 × 4 clipped at 0), `U_k ← U_k + J_k(x) − Z_k`. The problem is convex, so ADMM
//! converges to its solution; the iteration stops when the primal and dual residuals
//! are below `tolerance` (relative). Pure `no_std` math; the same problem is solved by
//! clarabel in `consistent_clarabel` (`std` feature), the reference of this solver.
//! The returned set satisfies the LMI to the ADMM tolerance (checked; otherwise
//! [`ConsistentError::NotConverged`]).

use super::rigid_body::{N_STANDARD, pseudo_inertia};
use crate::linalg::{cholesky, cholesky_solve_vec};
use alloc::vec;
use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector, Matrix4};

/// Where a body's ten standard parameters (`[XX XY XZ YY YZ ZZ MX MY MZ M]`) come from:
/// `Some(j)`: unknown `x_j`; `None`: the fixed value in `fixed` (e.g. a measured mass).
#[derive(Debug, Clone, PartialEq)]
pub struct BodyMap {
    /// Unknown index of each standard parameter, or `None`.
    pub columns: [Option<usize>; N_STANDARD],
    /// Values of the parameters that are not unknowns.
    pub fixed: [f64; N_STANDARD],
}

impl BodyMap {
    /// The body's standard parameters at `x`.
    pub fn parameters(&self, x: &DVector<f64>) -> [f64; N_STANDARD] {
        let mut p = self.fixed;
        for (k, c) in self.columns.iter().enumerate() {
            if let Some(j) = c {
                p[k] = x[*j];
            }
        }
        p
    }
}

/// Why the consistent estimate failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConsistentError {
    /// Sizes of `a`, `b` or a body map do not match (`got` = offending value).
    Dimension {
        /// Expected.
        expected: usize,
        /// Got.
        got: usize,
    },
    /// A value is not finite (row of `a`/`b`, or `usize::MAX` for a body map).
    NonFinite {
        /// Row.
        row: usize,
    },
    /// `AᵀA + ρ ΣLᵀL` is singular: some unknown is neither excited nor constrained.
    Singular,
    /// No convergence within `max_iterations`.
    NotConverged {
        /// Primal residual reached (ADMM), or the worst LMI violation relative to the
        /// size of `J` (clarabel's cutting planes).
        primal: f64,
    },
    /// The interior-point solver (clarabel) stopped without a solution.
    Solver {
        /// Its status (`PrimalInfeasible`, `NumericalError`, …).
        status: &'static str,
    },
}

impl core::fmt::Display for ConsistentError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Dimension { expected, got } => write!(f, "size {got}, expected {expected}"),
            Self::NonFinite { row } => write!(f, "row {row} is not finite"),
            Self::Singular => f.write_str("an unknown is neither excited nor constrained"),
            Self::NotConverged { primal } => write!(f, "the solver did not converge (primal residual {primal:e})"),
            Self::Solver { status } => write!(f, "clarabel stopped with status {status}"),
        }
    }
}

impl core::error::Error for ConsistentError {}

/// Settings of [`consistent_ls`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsistentSettings {
    /// ADMM penalty `ρ`, relative to the geometric mean of `(AᵀA)_jj / (ΣLᵀL)_jj` over the
    /// constrained unknowns (default 1).
    pub rho: f64,
    /// Relative stopping tolerance (default 1e-9).
    pub tolerance: f64,
    /// Iteration limit (default 20 000).
    pub max_iterations: usize,
}

impl Default for ConsistentSettings {
    fn default() -> Self {
        Self {
            rho: 1.0,
            tolerance: 1e-9,
            max_iterations: 20_000,
        }
    }
}

/// The result of [`consistent_ls`].
#[derive(Debug, Clone, PartialEq)]
pub struct ConsistentEstimate {
    /// Unknowns.
    pub x: DVector<f64>,
    /// `‖A x − b‖`.
    pub residual_norm: f64,
    /// Smallest eigenvalue of each body's pseudo-inertia at `x` (≥ 0 up to `1e3 ×
    /// tolerance` relative to the entries of `J`).
    pub margins: Vec<f64>,
    /// ADMM iterations used.
    pub iterations: usize,
}

/// The 10 unique entries of a symmetric 4 × 4 matrix (off-diagonal × √2, so the
/// Euclidean norm is the Frobenius norm).
pub(crate) fn svec(m: &Matrix4<f64>) -> [f64; 10] {
    let s = core::f64::consts::SQRT_2;
    let mut v = [0.0; 10];
    let mut k = 0;
    for i in 0..4 {
        for j in i..4 {
            v[k] = if i == j { m[(i, j)] } else { s * m[(i, j)] };
            k += 1;
        }
    }
    v
}

pub(crate) fn smat(v: &[f64; 10]) -> Matrix4<f64> {
    let s = core::f64::consts::SQRT_2;
    let mut m = Matrix4::zeros();
    let mut k = 0;
    for i in 0..4 {
        for j in i..4 {
            let x = if i == j { v[k] } else { v[k] / s };
            m[(i, j)] = x;
            m[(j, i)] = x;
            k += 1;
        }
    }
    m
}

fn project_psd(v: &[f64; 10]) -> [f64; 10] {
    let e = smat(v).symmetric_eigen();
    let d = e.eigenvalues.map(|l| l.max(0.0));
    let m = e.eigenvectors * Matrix4::from_diagonal(&d) * e.eigenvectors.transpose();
    svec(&m)
}

/// `J_k(x) = smat(c_k + L_k x)` for every body (svec form, [`svec`]): the offsets
/// `c_k = svec(J(fixed))` and the 10 × n maps `L_k` (column j = svec of `J(e_j)`, the
/// pseudo-inertia being linear in the standard parameters).
pub(crate) fn linear_maps(bodies: &[BodyMap], n: usize) -> (Vec<[f64; 10]>, Vec<DMatrix<f64>>) {
    let nb = bodies.len();
    let mut offs = vec![[0.0; 10]; nb];
    let mut lin = vec![DMatrix::zeros(10, n); nb];
    for (k, bm) in bodies.iter().enumerate() {
        let zero = DVector::zeros(n);
        offs[k] = svec(&pseudo_inertia(&bm.parameters(&zero)));
        for (p, c) in bm.columns.iter().enumerate() {
            if let Some(j) = c {
                let mut unit = [0.0; N_STANDARD];
                unit[p] = 1.0;
                // pseudo_inertia is linear: J(p) = Σ p_k J(e_k).
                let d = svec(&pseudo_inertia(&unit));
                for (i, v) in d.iter().enumerate() {
                    lin[k][(i, *j)] += *v;
                }
            }
        }
    }
    (offs, lin)
}

/// Checks of [`consistent_ls`] and [`super::consistent_clarabel::consistent_ls_clarabel`].
pub(crate) fn check_problem(a: &DMatrix<f64>, b: &DVector<f64>, bodies: &[BodyMap]) -> Result<(), ConsistentError> {
    let (r, n) = a.shape();
    if b.len() != r {
        return Err(ConsistentError::Dimension {
            expected: r,
            got: b.len(),
        });
    }
    for row in 0..r {
        if !b[row].is_finite() || (0..n).any(|c| !a[(row, c)].is_finite()) {
            return Err(ConsistentError::NonFinite { row });
        }
    }
    for bm in bodies {
        if let Some(j) = bm.columns.iter().flatten().find(|j| **j >= n) {
            return Err(ConsistentError::Dimension { expected: n, got: *j });
        }
        if bm.fixed.iter().any(|v| !v.is_finite()) {
            return Err(ConsistentError::NonFinite { row: usize::MAX });
        }
    }
    Ok(())
}

/// The estimate at `x`: residual and margins; `NotConverged` when a body's LMI is
/// violated by more than `slack` relative to the size of its `J`.
pub(crate) fn finish(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    bodies: &[BodyMap],
    x: DVector<f64>,
    iterations: usize,
    slack: f64,
    primal: f64,
) -> Result<ConsistentEstimate, ConsistentError> {
    let margins: Vec<f64> = bodies
        .iter()
        .map(|bm| super::rigid_body::consistency_margin(&bm.parameters(&x)))
        .collect();
    let infeasible = bodies.iter().zip(&margins).any(|(bm, m)| {
        let size = pseudo_inertia(&bm.parameters(&x)).abs().max();
        *m < -slack * size
    });
    if infeasible {
        return Err(ConsistentError::NotConverged { primal });
    }
    Ok(ConsistentEstimate {
        residual_norm: (a * &x - b).norm(),
        x,
        margins,
        iterations,
    })
}

/// Physically consistent least squares of `A x ≈ b` (see the module documentation);
/// `bodies` maps the unknowns to each constrained body's standard parameters. Allocates.
pub fn consistent_ls(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    bodies: &[BodyMap],
    settings: &ConsistentSettings,
) -> Result<ConsistentEstimate, ConsistentError> {
    check_problem(a, b, bodies)?;
    let n = a.ncols();
    let (offs, lin) = linear_maps(bodies, n);
    let nb = bodies.len();
    let ata = a.transpose() * a;
    let atb = a.transpose() * b;
    // ρ scaled to the data: geometric mean over the constrained unknowns of
    // (AᵀA)_jj / (ΣLᵀL)_jj, so that neither term dominates the x-step.
    let mut ltl = DMatrix::zeros(n, n);
    for l in &lin {
        ltl += l.transpose() * l;
    }
    let (mut lsum, mut cnt) = (0.0, 0usize);
    for j in 0..n {
        if ltl[(j, j)] > 0.0 && ata[(j, j)] > 0.0 {
            lsum += <f64 as nalgebra::ComplexField>::ln(ata[(j, j)] / ltl[(j, j)]);
            cnt += 1;
        }
    }
    let scale = if cnt > 0 {
        <f64 as nalgebra::ComplexField>::exp(lsum / cnt as f64)
    } else {
        1.0
    };
    let rho = settings.rho * scale;
    let h = &ata + &ltl * rho;
    let mut chol = DMatrix::zeros(n, n);
    cholesky(&h, &mut chol).map_err(|_| ConsistentError::Singular)?;
    let mut z = offs.clone();
    let mut u = vec![[0.0; 10]; nb];
    let mut x = DVector::zeros(n);
    let mut jx = vec![[0.0; 10]; nb];
    let mut iterations = 0;
    let mut primal = f64::INFINITY;
    for it in 0..settings.max_iterations {
        iterations = it + 1;
        let mut rhs = atb.clone();
        for k in 0..nb {
            let t = DVector::from_iterator(10, (0..10).map(|i| z[k][i] - u[k][i] - offs[k][i]));
            rhs += lin[k].transpose() * t * rho;
        }
        cholesky_solve_vec(&chol, &mut rhs);
        x = rhs;
        let (mut p2, mut d2, mut zn) = (0.0, 0.0, 0.0f64);
        for k in 0..nb {
            let lx = &lin[k] * &x;
            for i in 0..10 {
                jx[k][i] = offs[k][i] + lx[i];
            }
            let mut v = [0.0; 10];
            for i in 0..10 {
                v[i] = jx[k][i] + u[k][i];
            }
            let znew = project_psd(&v);
            for i in 0..10 {
                let dz = znew[i] - z[k][i];
                d2 += dz * dz;
                z[k][i] = znew[i];
                u[k][i] += jx[k][i] - z[k][i];
                let dp = jx[k][i] - z[k][i];
                p2 += dp * dp;
                zn = zn.max(z[k][i].abs()).max(jx[k][i].abs());
            }
        }
        primal = crate::fmath::sqrt(p2);
        let dual = crate::fmath::sqrt(d2);
        if primal <= settings.tolerance * zn.max(1e-300) && dual <= settings.tolerance * zn.max(1e-300) {
            break;
        }
    }
    // Feasibility to the ADMM tolerance, relative to the size of each J.
    finish(a, b, bodies, x, iterations, 1e3 * settings.tolerance, primal)
}
