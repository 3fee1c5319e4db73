//! The physically consistent least squares of [`super::consistent`] solved by clarabel
//! (interior point, `std` feature): `min ½‖A x − b‖²` subject to `J_k(x) ⪰ 0` for every
//! body `k` — the same problem as [`super::consistent::consistent_ls`] (ADMM), by an
//! independent method, so each is the other's reference.
//!
//! Formulation. The objective is clarabel's quadratic `½ yᵀ P y + qᵀ y` with
//! `P = (A D)ᵀ(A D)`, `q = −(A D)ᵀ b`, over the column-scaled unknowns `x = D y`
//! (`D = diag(1/‖A_j‖)`: the rotor coefficients and the inertias differ by 10 orders of
//! magnitude). The LMI enters as its supporting half-spaces `vᵀ J_k(x) v ≥ 0`
//! (`‖v‖ = 1`): clarabel's `NonnegativeConeT`, one row per cut, in a cutting-plane loop
//! (Kelley 1960): start with the cuts of the unit vectors and of `(e_i ± e_j)/√2`
//! (the diagonal of `J` and the 2 × 2 minors' directions), solve, add a cut along the
//! eigenvector of every negative eigenvalue of each `J_k(x)`, solve again, until every
//! `λ_min(J_k) ≥ −tolerance · max|J_k|`. The half-spaces are exactly the PSD cone's
//! (`J ⪰ 0 ⟺ vᵀJv ≥ 0 ∀v`); each iterate is an outer approximation, so its residual is
//! never above the consistent optimum's and the last one is feasible to the tolerance.
//!
//! Why not clarabel's `PSDTriangleConeT`: it needs clarabel's `sdp` feature, which links
//! a system BLAS/LAPACK (no pure-Rust provider), so `fpr-core`'s `std` would need one
//! on every machine and in the Python wheel. The 4 × 4 PSD cone is not second-order-cone
//! representable, hence the cuts.

use super::consistent::{
    BodyMap, ConsistentError, ConsistentEstimate, ConsistentSettings, check_problem, finish, linear_maps, smat, svec,
};
use alloc::vec::Vec;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector, Matrix4, Vector4};

/// Largest number of cutting-plane rounds (each one clarabel solve).
pub const MAX_ROUNDS: usize = 300;

/// One cut `vᵀ J_k(x) v ≥ 0`: body `k`, unit vector `v`.
type Cut = (usize, Vector4<f64>);

fn status_name(s: SolverStatus) -> &'static str {
    match s {
        SolverStatus::Unsolved => "Unsolved",
        SolverStatus::Solved => "Solved",
        SolverStatus::PrimalInfeasible => "PrimalInfeasible",
        SolverStatus::DualInfeasible => "DualInfeasible",
        SolverStatus::AlmostSolved => "AlmostSolved",
        SolverStatus::AlmostPrimalInfeasible => "AlmostPrimalInfeasible",
        SolverStatus::AlmostDualInfeasible => "AlmostDualInfeasible",
        SolverStatus::MaxIterations => "MaxIterations",
        SolverStatus::MaxTime => "MaxTime",
        SolverStatus::NumericalError => "NumericalError",
        SolverStatus::InsufficientProgress => "InsufficientProgress",
        SolverStatus::CallbackTerminated => "CallbackTerminated",
    }
}

/// Upper triangle of a dense symmetric matrix as a CSC matrix.
fn csc_upper(h: &DMatrix<f64>) -> CscMatrix<f64> {
    let n = h.nrows();
    let (mut colptr, mut rowval, mut nzval) = (Vec::with_capacity(n + 1), Vec::new(), Vec::new());
    colptr.push(0);
    for j in 0..n {
        for i in 0..=j {
            if h[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(h[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

/// A dense matrix as a CSC matrix (zeros dropped).
fn csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    let (r, c) = m.shape();
    let (mut colptr, mut rowval, mut nzval) = (Vec::with_capacity(c + 1), Vec::new(), Vec::new());
    colptr.push(0);
    for j in 0..c {
        for i in 0..r {
            if m[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(m[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(r, c, colptr, rowval, nzval)
}

/// Physically consistent least squares of `A x ≈ b` by clarabel (see the module
/// documentation): same arguments, result and meaning as
/// [`super::consistent::consistent_ls`]; `settings.tolerance` is the LMI tolerance
/// relative to `max|J_k|` (the ADMM's `rho` and `max_iterations` are not used;
/// [`ConsistentEstimate::iterations`] counts cutting-plane rounds). Allocates.
pub fn consistent_ls_clarabel(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    bodies: &[BodyMap],
    settings: &ConsistentSettings,
) -> Result<ConsistentEstimate, ConsistentError> {
    check_problem(a, b, bodies)?;
    let n = a.ncols();
    let (offs, lin) = linear_maps(bodies, n);
    // Scaling: `x_j = d_j y_j` with `d_j = ‖b‖/‖A_j‖` (by the LMI for an unknown the
    // data do not see), so that `A D` has columns of the norm of `b`, and the data are
    // divided by `‖b‖`: the objective is O(1) and clarabel's absolute tolerances are
    // relative ones.
    let bn = b.norm();
    let bs = if bn > 0.0 { bn } else { 1.0 };
    let d: Vec<f64> = (0..n)
        .map(|j| {
            let c = a.column(j).norm();
            let l: f64 = lin.iter().map(|l| l.column(j).norm_squared()).sum::<f64>();
            if c > 0.0 {
                bs / c
            } else if l > 0.0 {
                1.0 / l.sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let mut ad = a.clone() / bs;
    for (j, mut col) in ad.column_iter_mut().enumerate() {
        col *= d[j];
    }
    let h = ad.transpose() * &ad;
    let atb = ad.transpose() * (b / bs);
    // Shift to (nearly) the unconstrained optimum, `y = y₀ + z`: the objective is then
    // `½ zᵀ H z + (H y₀ − Aᵀb)ᵀ z` + const, small near the answer (clarabel's gap
    // tolerance then bounds the residual's excess over the unconstrained one). `y₀`
    // solves `(H + εI) y₀ = Aᵀb` (ε: an unknown the data do not see); the shift is
    // exact whatever `y₀`.
    let mut reg = h.clone();
    for j in 0..n {
        reg[(j, j)] += 1e-12;
    }
    let y0 = reg
        .cholesky()
        .map(|c| c.solve(&atb))
        .unwrap_or_else(|| DVector::zeros(n));
    let p = csc_upper(&h);
    let q: Vec<f64> = (&h * &y0 - &atb).iter().copied().collect();
    let mut cuts: Vec<Cut> = Vec::new();
    for k in 0..bodies.len() {
        for i in 0..4 {
            cuts.push((k, Vector4::from_fn(|r, _| if r == i { 1.0 } else { 0.0 })));
            for j in (i + 1)..4 {
                for s in [1.0, -1.0] {
                    let v = Vector4::from_fn(|r, _| {
                        if r == i {
                            1.0
                        } else if r == j {
                            s
                        } else {
                            0.0
                        }
                    });
                    cuts.push((k, v / core::f64::consts::SQRT_2));
                }
            }
        }
    }
    let cl = DefaultSettings::<f64> {
        verbose: false,
        tol_gap_abs: 1e-13,
        tol_gap_rel: 1e-10,
        tol_feas: 1e-12,
        max_iter: 500,
        ..Default::default()
    };
    let mut worst = f64::INFINITY;
    for round in 0..MAX_ROUNDS {
        // Rows `−ĝ z + s = ĉ₀ + ĝ·y₀`, `s ≥ 0`, i.e. `vᵀ J v = c₀ + g·x ≥ 0`, each row
        // normalised.
        let mut am = DMatrix::zeros(cuts.len(), n);
        let mut bm = Vec::with_capacity(cuts.len());
        for (row, (k, v)) in cuts.iter().enumerate() {
            let w = svec(&(v * v.transpose()));
            let c0: f64 = offs[*k].iter().zip(&w).map(|(o, w)| o * w).sum();
            let g = DVector::from_iterator(
                n,
                (0..n).map(|j| (0..10).map(|i| lin[*k][(i, j)] * w[i]).sum::<f64>() * d[j]),
            );
            let gn = g.norm();
            let scale = if gn > 0.0 { 1.0 / gn } else { 1.0 };
            for j in 0..n {
                am[(row, j)] = -g[j] * scale;
            }
            bm.push((c0 + g.dot(&y0)) * scale);
        }
        let cones = [SupportedConeT::NonnegativeConeT(cuts.len())];
        let mut solver = DefaultSolver::new(&p, &q, &csc(&am), &bm, &cones, cl.clone())
            .map_err(|_| ConsistentError::Solver { status: "SetupError" })?;
        solver.solve();
        let st = solver.solution.status;
        match st {
            SolverStatus::Solved => {}
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                // Unbounded below: an unknown is neither excited nor constrained.
                return Err(ConsistentError::Singular);
            }
            other => {
                return Err(ConsistentError::Solver {
                    status: status_name(other),
                });
            }
        }
        let x = DVector::from_iterator(
            n,
            solver
                .solution
                .x
                .iter()
                .zip(y0.iter())
                .zip(&d)
                .map(|((z, y0), d)| (y0 + z) * d),
        );
        worst = 0.0;
        let mut added = false;
        for k in 0..bodies.len() {
            let mut s = offs[k];
            let lx = &lin[k] * &x;
            for i in 0..10 {
                s[i] += lx[i];
            }
            let j: Matrix4<f64> = smat(&s);
            let size = j.abs().max().max(1e-300);
            let e = j.symmetric_eigen();
            for (i, l) in e.eigenvalues.iter().enumerate() {
                worst = worst.max(-l / size);
                if *l < -settings.tolerance * size {
                    cuts.push((k, e.eigenvectors.column(i).into_owned()));
                    added = true;
                }
            }
        }
        if !added {
            return finish(a, b, bodies, x, round + 1, 1e3 * settings.tolerance, worst);
        }
    }
    Err(ConsistentError::NotConverged { primal: worst })
}
