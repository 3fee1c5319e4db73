//! Flying through a singularity of `J_p` (thesis chapter 5, §5.1–§5.2; annexes C, D):
//! the mathematical core of the crossing controller, for any robot file.
//!
//! ## Why a criterion (E5.1–E5.5, re-derived)
//! The passive architecture obeys `M_t q̈_p + c_t = J_pᵀ f_J` (E5.1, `f_J = R_r f_z`,
//! `J_p` of size `n_f × n_p`, `n_f = n·(force axes) ≥ n_p`). If `J_p` loses rank there
//! is `q̇_{p,s} ≠ 0` with `J_p q̇_{p,s} = 0` (the drones' points `O_i` stay still while
//! the mechanism moves). Then `q̇_{p,s}ᵀ J_pᵀ f = (J_p q̇_{p,s})ᵀ f = 0` for *every* force
//! `f` (E5.4): the drones cannot produce any generalized force along `q̇_{p,s}`, so E5.1
//! has a solution only if `q̇_{p,s}ᵀ (M_t q̈_p + c_t) = 0` (E5.5). It is also sufficient:
//! `Im(J_pᵀ) = ker(J_p)^⊥`. [`CrossingWorkspace::criterion`] evaluates E5.5 with the
//! unit kernel vector of the SVD (mixed units: N for lengths, N·m for angles of `q_p`).
//!
//! ## Projection of the tracking law (§5.2.1, E5.9–E5.13)
//! With the SVD `J_p = U S Vᵀ` (thin: `U` `n_f × n_p`, `S`, `V` `n_p × n_p`),
//! E5.8 `J_pᵀ ν_J = ν` becomes `S Uᵀ ν_J = Vᵀ ν` (E5.10). The blended solution is
//! `ν_J = U (Sᵀ)⁺ Q Vᵀ ν = Σ_j u_j (Q_j / s_j) (v_jᵀ ν)` ([`CrossingWorkspace::project`]).
//! **Misprint:** E5.13 prints `U Sᵀ Q Vᵀ ν`; `Sᵀ` (`n_p × n_f`) does not even fit
//! between `U` (`n_f × n_f`) and `Q` (`n_p × n_p`) unless `n_f = n_p`, and without the
//! inverse it is not a solution of E5.8: it must be `(Sᵀ)⁺` (`1/s_j` on the diagonal),
//! with `Q_j/s_j := 0` when `Q_j = 0`. `Q_j = Q_s(σ_s(s_j/s_1))`: far from the singularity
//! `Q = I` and `ν_J = (J_pᵀ)⁺ ν` exactly; at it the kernel direction is dropped and
//! `J_pᵀ ν_J` is the orthogonal projection of `ν` onto `Im(J_pᵀ)`. The thesis blends
//! only the last singular value (rank loss 1, its footnote 2); we give every singular
//! value its own factor (ours), which is the same whenever a single one is small and
//! keeps `ν_J` bounded by `‖ν‖/(ε s_1)` for any rank loss.
//! `σ_s` (E5.11) uses the conditioning `κ = s_1/s_n` of `J_p` — the text says the ratio
//! of *eigenvalues*, annex C (eq. 39) says singular values, which is what is meant.
//! `κ` depends on the units of `q_p` (m and rad mixed): the thresholds are per robot.
//!
//! ## Drone Cartesian coordinates (§5.2.2, E5.14–E5.20; annex D)
//! When `n_f = n_p` the controller may work on `q_x` (the points `O_i`), `q̇_x = J_p q̇_p`
//! (E5.14), `q̈_x = J_p q̈_p + J̇_p q̇_p` (E5.15). Regular solution (E5.19):
//! `q̈_p = J_p⁻¹(q̈_x − J̇_p q̇_p)`. In singularity E5.15 leaves `q̈_p` free along the kernel;
//! the free dynamics E5.5 complete it: `J_e q̈_p = A_e q̈_x + b_e` with
//! `J_e = [J_p; q̇_{p,s}ᵀ M_t]`, `b_e = [−J̇_p q̇_p; −q̇_{p,s}ᵀ c_t]` (E5.17), and
//! `q̈_p = J_e⁺(A_e q̈_x + b_e)` (E5.18). Annex D: `q̇_{p,s}ᵀ M_t q̇_{p,s} > 0`, so the kernel
//! is not in the criterion's hyperplane and `J_e` has full column rank — the solution
//! is unique. We compute `J_e⁺ b` from the normal equations `(J_pᵀJ_p + w wᵀ) q̈ = J_pᵀ r +
//! w β` (`w = M_t q̇_{p,s}`, `β = −q̇_{p,s}ᵀ c_t`) by Cholesky: `J_e` is well conditioned
//! exactly where `J_p` is not (annex D), and the `n_p × n_p` factorisation is cheap.
//! Blend (E5.20): `q̈_p = Q·(E5.19) + (1 − Q)·(E5.18)`. **Misprint:** E5.20's left-hand
//! side is printed `q̈_x`; it is `q̈_p`. (Also E5.16: `I_n`, `β` are of size `n_p`; annex D
//! cites the criterion as "E1.22" and its hyperplane as "E4.1": both are E5.5.)
//!
//! Velocity (end of §5.2.2): `q̇_p = J_p⁻¹ q̇_x` is impossible in singularity; the thesis
//! takes the desired trajectory's velocity there. Ours, more precisely: only the kernel
//! component comes from the desired `q̇_p^d`, the rest from the measurement,
//! `q̇_p = Σ_{j<n} v_j (u_jᵀq̇_x)/s_j + v_n [Q (u_nᵀq̇_x)/s_n + (1 − Q) v_nᵀ q̇_p^d]`
//! ([`CrossingWorkspace::joint_velocity`]); far from the singularity it is `J_p⁻¹ q̇_x`.
//!
//! ## Implementation
//! No allocation per call: [`CrossingWorkspace`] is sized once for a model, sizes are
//! checked on every call, errors are [`CrossingError`]. The SVD is a one-sided Jacobi
//! (Hestenes) SVD written here, working on the workspace's matrices, because nalgebra's
//! SVD of a `DMatrix` allocates (measured: `tests/crossing.rs`,
//! `nalgebra_dynamic_svd_allocates`) and its fixed-size SVD needs the sizes at compile
//! time, which a robot file does not give. Ours is warm-started from the previous
//! tick's `V` (re-orthonormalised by Gram–Schmidt every 64 calls): `J_p` changes little in 1 ms, so
//! one or two sweeps suffice. For the shipped robots' sizes (4×4, 9×9) it runs on stack arrays
//! with the sizes known at compile time (the same operations, bit-identical: unit test). `U` is kept unnormalised (`J_p V = U S`), so no formula
//! divides by a vanishing `s_n` and the zero-singular-value column needs no special case.

use crate::data::Data;
use crate::decoupled;
use crate::fmath::{abs, sqrt};
use crate::kinematics;
use crate::linalg::{cholesky, cholesky_solve_vec};
use crate::model::Model;
use nalgebra::{DMatrix, DVector};

/// `Q_s(r) = 35r⁴ − 84r⁵ + 70r⁶ − 20r⁷` (E5.12), `r` clamped to `[0, 1]`: 0 at 0, 1 at 1,
/// first three derivatives zero at both ends (the degree-7 smooth step).
pub fn smoothstep(r: f64) -> f64 {
    let r = r.clamp(0.0, 1.0);
    let r4 = r * r * r * r;
    r4 * (35.0 + r * (-84.0 + r * (70.0 - 20.0 * r)))
}

/// The transition of E5.11–E5.12 for one threshold pair: `σ_s` on the inverse
/// conditioning `r = 1/κ = s_min/s_max ∈ [0, 1]`, composed with [`smoothstep`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blend {
    /// `ε` of E5.11 (dimensionless, on `1/κ`): below it `σ_s = 0` (singular law only).
    pub epsilon: f64,
    /// `n_s` of E5.11 (> 1): above `n_s ε` `σ_s = 1` (regular law only).
    pub n_s: f64,
}

impl Blend {
    /// `ε = 0.01`, `n_s = 3`: the values of the thesis's illustration (Fig. 5.5). The
    /// thesis does not print those of its two-drone simulation ("établies en simulation");
    /// for `two_drones_sim` at `φ = π/2` (`1/κ ≈ 0.12 |q_2|`) they put the singular law on
    /// `|q_2| < 0.082 rad`, the blend on `0.082–0.245 rad` and the regular law beyond
    /// (T5.1's crossing spans `|q_2| ≤ 0.3`; `tests/crossing.rs` checks these figures).
    /// Annex C's five-bar used `ε = 0.1`, `n_s = 2`.
    pub const THESIS_FIG_5_5: Self = Self {
        epsilon: 0.01,
        n_s: 3.0,
    };

    /// `σ_s` (E5.11) of the inverse conditioning `inv_kappa = 1/κ(J_p)`:
    /// 1 above `n_s ε`, 0 below `ε`, `(1 − κε)/((n_s − 1)κε) = (inv_kappa/ε − 1)/(n_s − 1)`
    /// in between (linear in `1/κ`, continuous at both ends).
    pub fn sigma(&self, inv_kappa: f64) -> f64 {
        if !(inv_kappa >= self.epsilon) {
            return 0.0; // NaN too: the safe side is the singular law
        }
        if inv_kappa > self.n_s * self.epsilon {
            return 1.0;
        }
        ((inv_kappa / self.epsilon - 1.0) / (self.n_s - 1.0)).clamp(0.0, 1.0)
    }

    /// `Q_s ∘ σ_s` (E5.12 after E5.11): 1 far from the singularity, 0 near it, C³.
    pub fn factor(&self, inv_kappa: f64) -> f64 {
        smoothstep(self.sigma(inv_kappa))
    }

    fn validate(&self) -> Result<(), CrossingError> {
        if !(self.epsilon > 0.0 && self.epsilon < 1.0) {
            return Err(CrossingError::Params("epsilon must be in (0, 1)"));
        }
        if !(self.n_s > 1.0 && self.n_s * self.epsilon <= 1.0) {
            return Err(CrossingError::Params("n_s must be > 1 with n_s·epsilon <= 1"));
        }
        Ok(())
    }
}

/// Thresholds of the crossing controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossingParams {
    /// Blend of the force projection (E5.13). Annex C calls its threshold `ε_s`.
    pub projection: Blend,
    /// Blend of the second-order kinematics and of the velocity (E5.20). Annex C: `ε`.
    pub kinematics: Blend,
    /// Jacobi SVD: sweeps allowed per call (ours: 30; a warm start needs 1–3).
    pub max_sweeps: usize,
}

impl Default for CrossingParams {
    /// Both blends at [`Blend::THESIS_FIG_5_5`] (chapter 5 uses one `σ_s` for both).
    fn default() -> Self {
        Self {
            projection: Blend::THESIS_FIG_5_5,
            kinematics: Blend::THESIS_FIG_5_5,
            max_sweeps: 30,
        }
    }
}

impl CrossingParams {
    /// Checks the thresholds.
    pub fn validate(&self) -> Result<(), CrossingError> {
        self.projection.validate()?;
        self.kinematics.validate()?;
        if self.max_sweeps == 0 {
            return Err(CrossingError::Params("max_sweeps must be positive"));
        }
        Ok(())
    }
}

/// Why a crossing computation was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CrossingError {
    /// A vector or matrix has the wrong size: `(name, expected, got)`.
    Dimension(&'static str, usize, usize),
    /// `J_p` has fewer rows than columns (§5.1.1 assumes `3n ≥ n_p`): `(rows, cols)`.
    NotTall(usize, usize),
    /// The drone-coordinate law (§5.2.2) needs a square `J_p` (`n_p = 3n`): `(rows, cols)`.
    NotSquare(usize, usize),
    /// An input is NaN or infinite (its name).
    NonFinite(&'static str),
    /// `J_p` is zero (no singular value to compare with).
    ZeroJacobian,
    /// The Jacobi SVD did not converge in `max_sweeps`.
    NoConvergence,
    /// `J_e` is rank deficient (annex D's hypothesis, `M_t` positive definite, fails).
    ExtendedSingular,
    /// [`CrossingWorkspace::analyse`] was not called on this configuration.
    NotAnalysed,
    /// A parameter is invalid.
    Params(&'static str),
}

impl core::fmt::Display for CrossingError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Dimension(n, e, g) => write!(f, "`{n}` has {g} entries, expected {e}"),
            Self::NotTall(r, c) => write!(f, "J_p is {r}×{c}: the crossing law needs rows >= columns"),
            Self::NotSquare(r, c) => write!(f, "J_p is {r}×{c}: drone coordinates need a square J_p"),
            Self::NonFinite(n) => write!(f, "`{n}` is not finite"),
            Self::ZeroJacobian => f.write_str("J_p is zero"),
            Self::NoConvergence => f.write_str("the Jacobi SVD of J_p did not converge"),
            Self::ExtendedSingular => f.write_str("the extended Jacobian J_e (E5.17) is rank deficient"),
            Self::NotAnalysed => f.write_str("analyse() was not called on this configuration"),
            Self::Params(w) => f.write_str(w),
        }
    }
}

impl core::error::Error for CrossingError {}

/// Singular-value analysis of the last [`CrossingWorkspace::analyse`] call.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Analysis {
    /// Largest singular value `s_1` of `J_p` (units of `J_p`: 1, or m/rad for angle columns).
    pub s_max: f64,
    /// Smallest singular value `s_n`.
    pub s_min: f64,
    /// `1/κ(J_p) = s_n/s_1 ∈ [0, 1]`.
    pub inv_kappa: f64,
    /// `σ_s` of the kinematics blend (E5.11).
    pub sigma_kinematics: f64,
    /// `Q_s ∘ σ_s` of the kinematics blend (weight of the regular law in E5.20).
    pub blend_kinematics: f64,
    /// `Q_s ∘ σ_s` of the projection for the smallest singular value (last entry of `Q`, E5.13).
    pub blend_projection: f64,
    /// Jacobi sweeps used.
    pub sweeps: usize,
}

/// Preallocated workspace of the crossing computations for one model (`J_p` of
/// size `n_f × n_p`). Results of the last calls are readable in the public fields.
#[derive(Debug, Clone)]
pub struct CrossingWorkspace {
    rows: usize,
    cols: usize,
    /// `J_p V = U S` (columns: `s_j u_j`), `n_f × n_p`.
    us: DMatrix<f64>,
    /// Right singular vectors `V` (columns, `s_j` descending), `n_p × n_p`.
    v: DMatrix<f64>,
    /// Singular values `s_j`, descending, `n_p`.
    s: DVector<f64>,
    /// Projection factors `Q_j = Q_s(σ_s(s_j/s_1))`, `n_p`.
    q_proj: DVector<f64>,
    warm: bool,
    /// Analyses since `V` was last re-orthonormalised.
    since_orthonormal: u32,
    analysed: bool,
    normal: DMatrix<f64>,
    chol: DMatrix<f64>,
    tmp_p: DVector<f64>,
    tmp_p2: DVector<f64>,
    tmp_f: DVector<f64>,
    qd_full: alloc::vec::Vec<f64>,
    /// Unit kernel direction `q̇_{p,s}` (last right singular vector), sign fixed so that
    /// its largest-magnitude entry is positive, `n_p` (mixed units of `q_p`).
    pub kernel: DVector<f64>,
    /// Results of the last [`CrossingWorkspace::analyse`].
    pub analysis: Analysis,
    /// `q̇_p` of the last [`drone_coordinate_step`] (m/s, rad/s), `n_p`.
    pub qp_dot: DVector<f64>,
    /// `q̈_p` of the last [`drone_coordinate_step`] (E5.20), `n_p`.
    pub qp_ddot: DVector<f64>,
    /// `ν = M_t q̈_p + c_t` of the last [`drone_coordinate_step`] (N, N·m), `n_p`.
    pub nu: DVector<f64>,
    /// `ν_J` of the last [`drone_coordinate_step`] (E5.13; world forces at `O_i`, N), `n_f`.
    pub nu_j: DVector<f64>,
}

impl CrossingWorkspace {
    /// Workspace for `model`'s `J_p` (`n_force_rows × n_p`). Refuses a wide `J_p`.
    pub fn new(model: &Model) -> Result<Self, CrossingError> {
        let (m, n) = (model.n_force_rows(), model.np());
        if m < n || n == 0 {
            return Err(CrossingError::NotTall(m, n));
        }
        Ok(Self {
            rows: m,
            cols: n,
            us: DMatrix::zeros(m, n),
            v: DMatrix::identity(n, n),
            s: DVector::zeros(n),
            q_proj: DVector::zeros(n),
            warm: false,
            since_orthonormal: 0,
            analysed: false,
            normal: DMatrix::zeros(n, n),
            chol: DMatrix::zeros(n, n),
            tmp_p: DVector::zeros(n),
            tmp_p2: DVector::zeros(n),
            tmp_f: DVector::zeros(m),
            qd_full: alloc::vec![0.0; model.nq()],
            kernel: DVector::zeros(n),
            analysis: Analysis::default(),
            qp_dot: DVector::zeros(n),
            qp_ddot: DVector::zeros(n),
            nu: DVector::zeros(n),
            nu_j: DVector::zeros(m),
        })
    }

    /// Forgets the warm start (next SVD starts from `V = I`) and the analysis.
    pub fn reset(&mut self) {
        self.warm = false;
        self.analysed = false;
        self.v.fill_with_identity();
    }

    /// Singular values of `J_p` from the last analysis, descending.
    pub fn singular_values(&self) -> &DVector<f64> {
        &self.s
    }

    /// Right singular vectors `V` (columns) from the last analysis.
    pub fn right_singular_vectors(&self) -> &DMatrix<f64> {
        &self.v
    }

    fn check_jp(&self, data: &Data) -> Result<(), CrossingError> {
        if data.j_p.shape() != (self.rows, self.cols) {
            return Err(CrossingError::Dimension("J_p", self.rows * self.cols, data.j_p.len()));
        }
        if data.m_t.shape() != (self.cols, self.cols) || data.c_t.len() != self.cols {
            return Err(CrossingError::Dimension("M_t", self.cols * self.cols, data.m_t.len()));
        }
        Ok(())
    }

    /// SVD of `data.j_p` (from the last decoupled evaluation), conditioning, blend
    /// factors and kernel direction. Must precede the other calls for each configuration.
    pub fn analyse(&mut self, params: &CrossingParams, data: &Data) -> Result<Analysis, CrossingError> {
        self.analysed = false;
        self.check_jp(data)?;
        if data.j_p.as_slice().iter().any(|x| !x.is_finite()) {
            return Err(CrossingError::NonFinite("J_p"));
        }
        // Rotations keep V orthogonal to rounding; the drift (a random walk of ~1e-16 per
        // call) is removed every REORTHONORMALISE calls.
        if !self.warm {
            self.v.fill_with_identity();
            self.since_orthonormal = 0;
        } else if self.since_orthonormal >= REORTHONORMALISE {
            if !orthonormalise(&mut self.v) {
                self.v.fill_with_identity();
            }
            self.since_orthonormal = 0;
        }
        self.since_orthonormal += 1;
        let sweeps = match jacobi_svd_sized(&data.j_p, &mut self.us, &mut self.s, &mut self.v, params.max_sweeps) {
            Some(k) => k,
            None => {
                self.warm = false;
                return Err(CrossingError::NoConvergence);
            }
        };
        self.warm = true;
        let n = self.cols;
        let (s_max, s_min) = (self.s[0], self.s[n - 1]);
        if !(s_max > 0.0) {
            self.warm = false;
            return Err(CrossingError::ZeroJacobian);
        }
        for j in 0..n {
            self.q_proj[j] = params.projection.factor(self.s[j] / s_max);
        }
        // Kernel direction, sign fixed by the largest-magnitude entry.
        let mut best = 0;
        for i in 0..n {
            self.kernel[i] = self.v[(i, n - 1)];
            if abs(self.kernel[i]) > abs(self.kernel[best]) {
                best = i;
            }
        }
        if self.kernel[best] < 0.0 {
            self.kernel.neg_mut();
        }
        let inv_kappa = s_min / s_max;
        self.analysis = Analysis {
            s_max,
            s_min,
            inv_kappa,
            sigma_kinematics: params.kinematics.sigma(inv_kappa),
            blend_kinematics: params.kinematics.factor(inv_kappa),
            blend_projection: self.q_proj[n - 1],
            sweeps,
        };
        self.analysed = true;
        Ok(self.analysis)
    }

    /// Column `j` of `V` (length `n_p`; column-major storage).
    fn v_col(&self, j: usize) -> &[f64] {
        &self.v.as_slice()[j * self.cols..(j + 1) * self.cols]
    }

    /// Column `j` of `U S` (length `n_f`).
    fn us_col(&self, j: usize) -> &[f64] {
        &self.us.as_slice()[j * self.rows..(j + 1) * self.rows]
    }

    fn ready(&self) -> Result<(), CrossingError> {
        if self.analysed {
            Ok(())
        } else {
            Err(CrossingError::NotAnalysed)
        }
    }

    /// The crossing criterion E5.5, `q̇_{p,s}ᵀ (M_t q̈_p + c_t)`, with the unit kernel
    /// vector [`CrossingWorkspace::kernel`] and `M_t`, `c_t` of `data` (evaluated at the
    /// configuration analysed and the velocity of interest). `qdd`: `q̈_p`, length `n_p`.
    /// Units: generalized force (N for length coordinates, N·m for angles) along the kernel.
    pub fn criterion(&self, data: &Data, qdd: &[f64]) -> Result<f64, CrossingError> {
        self.ready()?;
        self.check_jp(data)?;
        check("qdd", self.cols, qdd)?;
        let mut acc = 0.0;
        for i in 0..self.cols {
            let mut f = data.c_t[i];
            for j in 0..self.cols {
                f += data.m_t[(i, j)] * qdd[j];
            }
            acc += self.kernel[i] * f;
        }
        Ok(acc)
    }

    /// E5.13 (corrected, see the module header): `ν_J = Σ_j u_j (Q_j/s_j)(v_jᵀ ν)` into
    /// `nu_j` (length `n_f`, world forces at the `O_i`, N) from `nu` (length `n_p`).
    pub fn project(&self, nu: &[f64], nu_j: &mut [f64]) -> Result<(), CrossingError> {
        self.ready()?;
        check("nu", self.cols, nu)?;
        if nu_j.len() != self.rows {
            return Err(CrossingError::Dimension("nu_j", self.rows, nu_j.len()));
        }
        // The same body with the shipped robots' sizes as constants (unrolled, no bounds
        // checks; the same operations).
        match (self.rows, self.cols) {
            (4, 4) => self.project_sized(4, 4, nu, nu_j),
            (9, 9) => self.project_sized(9, 9, nu, nu_j),
            (m, n) => self.project_sized(m, n, nu, nu_j),
        }
        Ok(())
    }

    /// [`CrossingWorkspace::project`] after its checks, on `J_p` of size `m × n`.
    #[inline(always)]
    fn project_sized(&self, m: usize, n: usize, nu: &[f64], nu_j: &mut [f64]) {
        let (us, v, q, s) = (
            &self.us.as_slice()[..m * n],
            &self.v.as_slice()[..n * n],
            &self.q_proj.as_slice()[..n],
            &self.s.as_slice()[..n],
        );
        let (nu, nu_j) = (&nu[..n], &mut nu_j[..m]);
        nu_j.fill(0.0);
        for j in 0..n {
            let (qj, sj) = (q[j], s[j]);
            if qj == 0.0 || sj == 0.0 {
                continue;
            }
            let mut vt = 0.0;
            for (v, x) in v[j * n..(j + 1) * n].iter().zip(nu) {
                vt += v * x;
            }
            // u_j / s_j = (s_j u_j) / s_j².
            let c = qj * vt / (sj * sj);
            for (o, u) in nu_j.iter_mut().zip(&us[j * m..(j + 1) * m]) {
                *o += u * c;
            }
        }
    }

    /// The pseudo-inverse `ν_J = (J_pᵀ)⁺ ν = Σ_j u_j (v_jᵀ ν)/s_j` over the singular
    /// values above `1e-9 s_1` (an exact zero dropped, nothing blended) into `nu_j`
    /// (length `n_f`) from `nu` (length `n_p`): the feed-forward of a trajectory, exact
    /// through a crossing when E5.5 holds there. Planning use (no blend).
    pub fn pseudo_inverse_transpose(&self, nu: &[f64], nu_j: &mut [f64]) -> Result<(), CrossingError> {
        self.ready()?;
        check("nu", self.cols, nu)?;
        if nu_j.len() != self.rows {
            return Err(CrossingError::Dimension("nu_j", self.rows, nu_j.len()));
        }
        nu_j.fill(0.0);
        let floor = 1e-9 * self.s[0];
        for j in 0..self.cols {
            let sj = self.s[j];
            if !(sj > floor) {
                continue;
            }
            let mut vt = 0.0;
            for (v, x) in self.v_col(j).iter().zip(nu) {
                vt += v * x;
            }
            let c = vt / (sj * sj);
            for (o, u) in nu_j.iter_mut().zip(self.us_col(j)) {
                *o += u * c;
            }
        }
        Ok(())
    }

    /// Joint velocity near the singularity (end of §5.2.2, ours in detail, see the
    /// header): from the measured `q̇_x` (length `n_f`, m/s) and the desired `q̇_p^d`
    /// (length `n_p`) into `out` (length `n_p`). Far from it, `J_p⁺ q̇_x`.
    pub fn joint_velocity(&self, qx_dot: &[f64], qp_dot_desired: &[f64], out: &mut [f64]) -> Result<(), CrossingError> {
        self.ready()?;
        check("qx_dot", self.rows, qx_dot)?;
        check("qp_dot_desired", self.cols, qp_dot_desired)?;
        if out.len() != self.cols {
            return Err(CrossingError::Dimension("qp_dot", self.cols, out.len()));
        }
        match (self.rows, self.cols) {
            (4, 4) => self.joint_velocity_sized(4, 4, qx_dot, qp_dot_desired, out),
            (9, 9) => self.joint_velocity_sized(9, 9, qx_dot, qp_dot_desired, out),
            (m, n) => self.joint_velocity_sized(m, n, qx_dot, qp_dot_desired, out),
        }
        Ok(())
    }

    /// [`CrossingWorkspace::joint_velocity`] after its checks, on `J_p` of size `m × n`.
    #[inline(always)]
    fn joint_velocity_sized(&self, m: usize, n: usize, qx_dot: &[f64], qp_dot_desired: &[f64], out: &mut [f64]) {
        let (us, v, s) = (
            &self.us.as_slice()[..m * n],
            &self.v.as_slice()[..n * n],
            &self.s.as_slice()[..n],
        );
        let (qx_dot, qp_dot_desired, out) = (&qx_dot[..m], &qp_dot_desired[..n], &mut out[..n]);
        let b = self.analysis.blend_kinematics;
        out.fill(0.0);
        for j in 0..n {
            let sj = s[j];
            let vj = &v[j * n..(j + 1) * n];
            let mut coef = 0.0;
            let w = if j + 1 == n { b } else { 1.0 };
            if w > 0.0 && sj > 0.0 {
                let mut ut = 0.0;
                for (u, x) in us[j * m..(j + 1) * m].iter().zip(qx_dot) {
                    ut += u * x;
                }
                coef = w * ut / (sj * sj);
            }
            if j + 1 == n && b < 1.0 {
                let mut vd = 0.0;
                for (v, x) in vj.iter().zip(qp_dot_desired) {
                    vd += v * x;
                }
                coef += (1.0 - b) * vd;
            }
            for (o, v) in out.iter_mut().zip(vj) {
                *o += v * coef;
            }
        }
    }

    /// Second-order kinematics through the singularity (E5.20 with `q̈_p` on the left):
    /// `q̈_p = Q·J_p⁻¹(q̈_x − J̇_p q̇_p) + (1 − Q)·J_e⁺(A_e q̈_x + b_e)` into `out` (length
    /// `n_p`) from `qx_ddot` (length `n_f`, m/s²). `J̇_p q̇_p`, `M_t`, `c_t` come from `data`
    /// (the force-axis rows of `joint_jdot_qdot`: evaluate the model at the velocity
    /// chosen by [`CrossingWorkspace::joint_velocity`]). Needs a square `J_p`.
    pub fn joint_acceleration(
        &mut self,
        model: &Model,
        data: &Data,
        qx_ddot: &[f64],
        out: &mut [f64],
    ) -> Result<(), CrossingError> {
        self.ready()?;
        self.check_jp(data)?;
        let (m, n) = (self.rows, self.cols);
        if m != n {
            return Err(CrossingError::NotSquare(m, n));
        }
        check("qx_ddot", m, qx_ddot)?;
        if out.len() != n {
            return Err(CrossingError::Dimension("qp_ddot", n, out.len()));
        }
        // r = q̈_x − J̇_p q̇_p (force-axis rows of each O_i's J̇ q̇).
        let na = model.force_axes.len();
        if na * data.joint_jdot_qdot.len() != m || model.n_force_rows() != m {
            return Err(CrossingError::Dimension(
                "joint_jdot_qdot",
                m,
                na * data.joint_jdot_qdot.len(),
            ));
        }
        for (k, r) in self.tmp_f.iter_mut().enumerate() {
            let (i, a) = (k / na, k % na);
            *r = qx_ddot[k] - data.joint_jdot_qdot[i][model.force_axes[a]];
        }
        let b = self.analysis.blend_kinematics;
        out.fill(0.0);
        if b > 0.0 {
            match n {
                4 => self.regular_acceleration(4, b, out),
                9 => self.regular_acceleration(9, b, out),
                n => self.regular_acceleration(n, b, out),
            }
        }
        if b < 1.0 {
            // Singular: (J_pᵀJ_p + w wᵀ) q̈ = J_pᵀ r + w β, w = M_t q̇_s, β = −q̇_sᵀ c_t.
            self.tmp_p.gemv(1.0, &data.m_t, &self.kernel, 0.0);
            let beta = -self.kernel.dot(&data.c_t);
            let (jp, w, nm) = (data.j_p.as_slice(), self.tmp_p.as_slice(), self.normal.as_mut_slice());
            match n {
                4 => normal_matrix(4, jp, w, nm),
                9 => normal_matrix(9, jp, w, nm),
                n => normal_matrix(n, jp, w, nm),
            }
            if cholesky(&self.normal, &mut self.chol).is_err() {
                return Err(CrossingError::ExtendedSingular);
            }
            self.tmp_p2.gemv_tr(1.0, &data.j_p, &self.tmp_f, 0.0);
            self.tmp_p2.axpy(beta, &self.tmp_p, 1.0);
            cholesky_solve_vec(&self.chol, &mut self.tmp_p2);
            for i in 0..n {
                out[i] += (1.0 - b) * self.tmp_p2[i];
            }
        }
        Ok(())
    }
}

impl CrossingWorkspace {
    /// The regular part of [`CrossingWorkspace::joint_acceleration`] (square `J_p`,
    /// `n × n`): `out += b J_p⁻¹ r = Σ v_j b (s_j u_jᵀ r)/s_j²` with `r` in `tmp_f`.
    #[inline(always)]
    fn regular_acceleration(&self, n: usize, b: f64, out: &mut [f64]) {
        let (us, v, s, r) = (
            &self.us.as_slice()[..n * n],
            &self.v.as_slice()[..n * n],
            &self.s.as_slice()[..n],
            &self.tmp_f.as_slice()[..n],
        );
        let out = &mut out[..n];
        for j in 0..n {
            let sj = s[j];
            if sj == 0.0 {
                continue;
            }
            let mut ut = 0.0;
            for (u, x) in us[j * n..(j + 1) * n].iter().zip(r) {
                ut += u * x;
            }
            let c = b * ut / (sj * sj);
            for (o, v) in out.iter_mut().zip(&v[j * n..(j + 1) * n]) {
                *o += v * c;
            }
        }
    }
}

/// `J_pᵀJ_p + w wᵀ` of the square column-major `jp` (`n × n`) into `out` (`n × n`):
/// entry `(i, j)`, `i ≥ j`, is `w_i w_j + Σ_r J_p(r, i) J_p(r, j)` summed in `r` order,
/// mirrored (exactly symmetric).
#[inline(always)]
fn normal_matrix(n: usize, jp: &[f64], w: &[f64], out: &mut [f64]) {
    let (jp, w, out) = (&jp[..n * n], &w[..n], &mut out[..n * n]);
    for j in 0..n {
        let cj = &jp[j * n..(j + 1) * n];
        for i in j..n {
            let ci = &jp[i * n..(i + 1) * n];
            let mut acc = w[i] * w[j];
            for (a, b) in ci.iter().zip(cj) {
                acc += a * b;
            }
            out[j * n + i] = acc;
            out[i * n + j] = acc;
        }
    }
}

fn check(name: &'static str, n: usize, x: &[f64]) -> Result<(), CrossingError> {
    if x.len() != n {
        return Err(CrossingError::Dimension(name, n, x.len()));
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(CrossingError::NonFinite(name));
    }
    Ok(())
}

/// Warm-started analyses between two Gram–Schmidt passes on `V` (ours).
const REORTHONORMALISE: u32 = 64;

/// Modified Gram–Schmidt on the columns of `v` in place; `false` if a column collapses.
fn orthonormalise(v: &mut DMatrix<f64>) -> bool {
    let n = v.ncols();
    for j in 0..n {
        for k in 0..j {
            let mut d = 0.0;
            for i in 0..v.nrows() {
                d += v[(i, k)] * v[(i, j)];
            }
            for i in 0..v.nrows() {
                let x = v[(i, k)];
                v[(i, j)] -= d * x;
            }
        }
        let mut nrm = 0.0;
        for i in 0..v.nrows() {
            nrm += v[(i, j)] * v[(i, j)];
        }
        let nrm = sqrt(nrm);
        if !(nrm > 0.5) {
            return false; // far from orthonormal: restart cold
        }
        for i in 0..v.nrows() {
            v[(i, j)] /= nrm;
        }
    }
    true
}

/// [`jacobi_svd`] through a copy with the sizes known at compile time for the shipped
/// robots' square `J_p` (4×4: `two_drones_*`; 9×9: `three_drones`), [`jacobi_svd`] itself
/// otherwise. The same operations in the same order (the same result to the bit, checked
/// by the unit test below); the fixed sizes let the compiler unroll the length-`m` loops
/// and drop their bounds checks, which were most of the cost of the dynamic version.
fn jacobi_svd_sized(
    a: &DMatrix<f64>,
    us: &mut DMatrix<f64>,
    s: &mut DVector<f64>,
    v: &mut DMatrix<f64>,
    max_sweeps: usize,
) -> Option<usize> {
    match a.shape() {
        (4, 4) => jacobi_svd_fixed::<4, 4>(a, us, s, v, max_sweeps),
        (9, 9) => jacobi_svd_fixed::<9, 9>(a, us, s, v, max_sweeps),
        _ => jacobi_svd(a, us, s, v, max_sweeps),
    }
}

/// [`jacobi_svd`] for `a` of size `M × N` on stack arrays of columns (no allocation).
fn jacobi_svd_fixed<const M: usize, const N: usize>(
    a: &DMatrix<f64>,
    us: &mut DMatrix<f64>,
    s: &mut DVector<f64>,
    v: &mut DMatrix<f64>,
    max_sweeps: usize,
) -> Option<usize> {
    if a.shape() != (M, N) || us.shape() != (M, N) || v.shape() != (N, N) || s.len() != N {
        return None;
    }
    let mut ac = [[0.0; M]; N];
    let mut vc = [[0.0; N]; N];
    for (j, col) in ac.iter_mut().enumerate() {
        col.copy_from_slice(&a.as_slice()[j * M..(j + 1) * M]);
    }
    for (j, col) in vc.iter_mut().enumerate() {
        col.copy_from_slice(&v.as_slice()[j * N..(j + 1) * N]);
    }
    // us = a v by columns (as in jacobi_svd).
    let mut uc = [[0.0; M]; N];
    for (out, vj) in uc.iter_mut().zip(&vc) {
        for (k, &c) in vj.iter().enumerate() {
            if c != 0.0 {
                for (o, x) in out.iter_mut().zip(&ac[k]) {
                    *o += c * x;
                }
            }
        }
    }
    let frob2: f64 = uc.iter().flat_map(|c| c.iter()).map(|x| x * x).sum();
    let tiny = 1e-30 * frob2;
    let mut sq = [0.0; N];
    let mut sweeps = 0;
    let mut converged = false;
    while sweeps < max_sweeps {
        sweeps += 1;
        let mut rotated = false;
        for (sj, c) in sq.iter_mut().zip(&uc) {
            *sj = c.iter().map(|x| x * x).sum();
        }
        for q in 1..N {
            for p in 0..q {
                let gamma: f64 = uc[p].iter().zip(uc[q].iter()).map(|(x, y)| x * y).sum();
                let Some((c, sn)) = jacobi_rotation(&mut sq, p, q, gamma, tiny) else {
                    continue;
                };
                rotated = true;
                let (lo, hi) = uc.split_at_mut(q);
                rotate(&mut lo[p], &mut hi[0], c, sn);
                let (lo, hi) = vc.split_at_mut(q);
                rotate(&mut lo[p], &mut hi[0], c, sn);
            }
        }
        if !rotated {
            converged = true;
            break;
        }
    }
    if !converged {
        return None;
    }
    for (sj, c) in sq.iter_mut().zip(&uc) {
        *sj = sqrt(c.iter().map(|x| x * x).sum());
    }
    for j in 0..N {
        let mut best = j;
        for k in (j + 1)..N {
            if sq[k] > sq[best] {
                best = k;
            }
        }
        if best != j {
            sq.swap(j, best);
            uc.swap(j, best);
            vc.swap(j, best);
        }
    }
    for (j, col) in uc.iter().enumerate() {
        us.as_mut_slice()[j * M..(j + 1) * M].copy_from_slice(col);
    }
    for (j, col) in vc.iter().enumerate() {
        v.as_mut_slice()[j * N..(j + 1) * N].copy_from_slice(col);
    }
    s.as_mut_slice().copy_from_slice(&sq);
    Some(sweeps)
}

/// One-sided Jacobi SVD of `a` (`m × n`, `m ≥ n`) starting from the orthogonal `v`:
/// on return `us = a v` has orthogonal columns `s_j u_j`, `s` holds their norms
/// (descending, columns of `us` and `v` sorted alike). Returns the sweeps used, or
/// `None` without convergence. No allocation; works on contiguous column slices
/// (nalgebra matrices are column-major).
fn jacobi_svd(
    a: &DMatrix<f64>,
    us: &mut DMatrix<f64>,
    s: &mut DVector<f64>,
    v: &mut DMatrix<f64>,
    max_sweeps: usize,
) -> Option<usize> {
    let (m, n) = a.shape();
    // us = a v by columns: nalgebra's dynamic gemm packs through matrixmultiply, which
    // allocates for 9×9 operands (seen with the counting allocator).
    {
        let (av, vv, uv) = (a.as_slice(), v.as_slice(), us.as_mut_slice());
        for j in 0..n {
            let out = &mut uv[j * m..(j + 1) * m];
            out.fill(0.0);
            for k in 0..n {
                let c = vv[j * n + k];
                if c != 0.0 {
                    for (o, x) in out.iter_mut().zip(&av[k * m..(k + 1) * m]) {
                        *o += c * x;
                    }
                }
            }
        }
    }
    // Pairs are rotated while their cosine exceeds 1e-13 (ours: tighter only stirs the
    // rounding left by the re-orthonormalised warm start; singular values are affected
    // at second order, ~1e-26 relative). Columns below `tiny` are numerically zero (an
    // exact singularity): rotating them only stirs rounding noise and never converges.
    let frob2: f64 = us.as_slice().iter().map(|x| x * x).sum();
    let tiny = 1e-30 * frob2;
    let mut sweeps = 0;
    let mut converged = false;
    while sweeps < max_sweeps {
        sweeps += 1;
        let mut rotated = false;
        // Squared column norms, recomputed each sweep and updated exactly after each
        // rotation (one dot product per pair instead of three).
        for j in 0..n {
            s[j] = us.as_slice()[j * m..(j + 1) * m].iter().map(|x| x * x).sum();
        }
        for q in 1..n {
            for p in 0..q {
                let (up, uq) = two_columns(us.as_mut_slice(), m, p, q);
                let gamma: f64 = up.iter().zip(uq.iter()).map(|(x, y)| x * y).sum();
                let Some((c, sn)) = jacobi_rotation(s.as_mut_slice(), p, q, gamma, tiny) else {
                    continue;
                };
                rotated = true;
                rotate(up, uq, c, sn);
                let (vp, vq) = two_columns(v.as_mut_slice(), n, p, q);
                rotate(vp, vq, c, sn);
            }
        }
        if !rotated {
            converged = true;
            break;
        }
    }
    if !converged {
        return None;
    }
    for j in 0..n {
        s[j] = sqrt(us.as_slice()[j * m..(j + 1) * m].iter().map(|x| x * x).sum());
    }
    for j in 0..n {
        let mut best = j;
        for k in (j + 1)..n {
            if s[k] > s[best] {
                best = k;
            }
        }
        if best != j {
            s.swap_rows(j, best);
            us.swap_columns(j, best);
            v.swap_columns(j, best);
        }
    }
    Some(sweeps)
}

/// Columns `p < q` (length `m`) of a column-major slice, both mutable.
/// The Jacobi rotation of the column pair `(p, q)` of squared norms `sq[p]`, `sq[q]` and
/// inner product `gamma`, shared by [`jacobi_svd`] and [`jacobi_svd_fixed`]: `None` when
/// the pair is orthogonal enough (cosine ≤ 1e-13) or a column is numerically zero (below
/// `tiny`); else `(cos, sin)`, with `sq` updated exactly (the rotation zeroes γ:
/// ‖u_p‖² = α − tγ, ‖u_q‖² = β + tγ).
#[inline(always)]
fn jacobi_rotation(sq: &mut [f64], p: usize, q: usize, gamma: f64, tiny: f64) -> Option<(f64, f64)> {
    let (alpha, beta) = (sq[p], sq[q]);
    if gamma == 0.0 || abs(gamma) <= 1e-13 * sqrt(alpha * beta) || alpha.min(beta) <= tiny {
        return None;
    }
    let zeta = (beta - alpha) / (2.0 * gamma);
    let t = if zeta == 0.0 {
        1.0
    } else {
        zeta.signum() / (abs(zeta) + sqrt(1.0 + zeta * zeta))
    };
    let c = 1.0 / sqrt(1.0 + t * t);
    sq[p] = (alpha - t * gamma).max(0.0);
    sq[q] = beta + t * gamma;
    Some((c, c * t))
}

fn two_columns(x: &mut [f64], m: usize, p: usize, q: usize) -> (&mut [f64], &mut [f64]) {
    let (a, b) = x.split_at_mut(q * m);
    (&mut a[p * m..(p + 1) * m], &mut b[..m])
}

/// `(x, y) ← (c x − s y, s x + c y)` elementwise.
fn rotate(x: &mut [f64], y: &mut [f64], c: f64, s: f64) {
    for (a, b) in x.iter_mut().zip(y.iter_mut()) {
        let (u, w) = (*a, *b);
        *a = c * u - s * w;
        *b = s * u + c * w;
    }
}

/// Inputs of one [`drone_coordinate_step`].
#[derive(Debug, Clone, Copy)]
pub struct DroneCoordinateInput<'a> {
    /// Configuration `q` (length `n_q`).
    pub q: &'a [f64],
    /// Velocities of the coordinates outside `q_p` (length `n_q`; the `q_p` entries are
    /// ignored and replaced by the blended `q̇_p`).
    pub qd: &'a [f64],
    /// Bryant angles of the spherical drones (length `3 n_spherical`), rad. Checked
    /// (length, finite) but not used: the drone attitudes do not enter E5.13–E5.20.
    pub eta: &'a [f64],
    /// Their rates, rad/s (checked likewise).
    pub eta_dot: &'a [f64],
    /// Measured drone-point velocities `q̇_x` (length `n_f`), m/s, world frame.
    pub qx_dot: &'a [f64],
    /// Desired `q̇_p^d` (length `n_p`).
    pub qp_dot_desired: &'a [f64],
    /// Demanded drone-point accelerations `ν_x` (length `n_f`), m/s² (e.g. E3.59's PID).
    pub nu_x: &'a [f64],
}

/// One evaluation of the crossing outer loop in drone coordinates (Fig. 5.6): kinematics
/// and `J_p` at `q` → SVD of `J_p` → blended `q̇_p` → velocity terms and `M_t`, `c_t` at
/// `(q, q̇_p)` (`data` then holds the kinematics and lumped dynamics, not the drone
/// attitudes of [`decoupled::evaluate`]) → `q̈_p` (E5.20 with
/// `q̈_x = ν_x`) → `ν = M_t q̈_p + c_t` → `ν_J` (E5.13). Results in `ws.qp_dot`, `ws.qp_ddot`,
/// `ws.nu`, `ws.nu_j`, `ws.analysis`; returns E5.5's value for the demanded `q̈_p`
/// (`q̇_{p,s}ᵀ ν`, the part of `ν` the projection removes at the singularity).
/// No allocation, no panic.
pub fn drone_coordinate_step(
    model: &Model,
    data: &mut Data,
    ws: &mut CrossingWorkspace,
    params: &CrossingParams,
    input: &DroneCoordinateInput<'_>,
) -> Result<f64, CrossingError> {
    check_step(model, ws, input)?;
    kinematics::forward_kinematics(model, data, input.q)
        .map_err(|_| CrossingError::Dimension("q", model.nq(), input.q.len()))?;
    kinematics::joint_jacobians(model, data);
    decoupled::passive_jacobian(model, data);
    decoupled::lumped_mass_matrix(model, data);
    drone_coordinate_step_configured(model, data, ws, params, input)
}

fn check_step(model: &Model, ws: &CrossingWorkspace, input: &DroneCoordinateInput<'_>) -> Result<(), CrossingError> {
    let (nq, np, nf) = (model.nq(), model.np(), model.n_force_rows());
    if (ws.rows, ws.cols) != (nf, np) || ws.qd_full.len() != nq {
        return Err(CrossingError::Dimension("workspace", nf * np, ws.rows * ws.cols));
    }
    if nf != np {
        return Err(CrossingError::NotSquare(nf, np));
    }
    check("q", nq, input.q)?;
    check("qd", nq, input.qd)?;
    check("qx_dot", nf, input.qx_dot)?;
    check("qp_dot_desired", np, input.qp_dot_desired)?;
    check("nu_x", nf, input.nu_x)?;
    check("eta", 3 * model.n_spherical(), input.eta)?;
    check("eta_dot", 3 * model.n_spherical(), input.eta_dot)?;
    Ok(())
}

/// [`drone_coordinate_step`] with `data` already holding the forward kinematics, the
/// joint points `O_i`, `J_p` and `M_t` at `input.q` (e.g. copied from another workspace by
/// `Data::copy_configuration_from`, or from [`decoupled::evaluate_configuration`]; the
/// full joint Jacobians are not read): the same results without evaluating them again.
/// Writes the velocities, `J̇_i q̇` and `c_t` at the blended `q̇` into `data`.
pub(crate) fn drone_coordinate_step_configured(
    model: &Model,
    data: &mut Data,
    ws: &mut CrossingWorkspace,
    params: &CrossingParams,
    input: &DroneCoordinateInput<'_>,
) -> Result<f64, CrossingError> {
    check_step(model, ws, input)?;
    let nq = model.nq();
    ws.analyse(params, data)?;
    let mut qp_dot = core::mem::take(&mut ws.qp_dot);
    let r = ws.joint_velocity(input.qx_dot, input.qp_dot_desired, qp_dot.as_mut_slice());
    ws.qp_dot = qp_dot;
    r?;
    ws.qd_full.copy_from_slice(input.qd);
    for (k, &c) in model.passive_coordinates.iter().enumerate() {
        ws.qd_full[c] = ws.qp_dot[k];
    }
    // The velocity-dependent terms at the blended q̇ (J̇_p q̇_p, c_t): the configuration
    // is the one analysed, so no second forward pass, and J_i, J_p, M_t are unchanged.
    let qd_full = core::mem::take(&mut ws.qd_full);
    let r = kinematics::velocities(model, data, &qd_full);
    if r.is_ok() {
        kinematics::joint_jdot_qdots(model, data);
        decoupled::lumped_bias(model, data, &qd_full);
    }
    ws.qd_full = qd_full;
    r.map_err(|_| CrossingError::Dimension("qd", nq, input.qd.len()))?;
    let mut qdd = core::mem::take(&mut ws.qp_ddot);
    let r = ws.joint_acceleration(model, data, input.nu_x, qdd.as_mut_slice());
    ws.qp_ddot = qdd;
    r?;
    ws.nu.gemv(1.0, &data.m_t, &ws.qp_ddot, 0.0);
    ws.nu += &data.c_t;
    let criterion = ws.kernel.dot(&ws.nu);
    let nu = core::mem::take(&mut ws.nu);
    let mut nu_j = core::mem::take(&mut ws.nu_j);
    let r = ws.project(nu.as_slice(), nu_j.as_mut_slice());
    ws.nu = nu;
    ws.nu_j = nu_j;
    r?;
    Ok(criterion)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic entries in [−1, 1) (a linear congruential generator).
    fn entries(seed: &mut u64, n: usize) -> alloc::vec::Vec<f64> {
        (0..n)
            .map(|_| {
                *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            })
            .collect()
    }

    fn same<const N: usize>(seed: &mut u64, rank_deficient: bool) {
        let mut a = DMatrix::from_column_slice(N, N, &entries(seed, N * N));
        if rank_deficient {
            // Last column = a combination of the first two: s_n = 0 to rounding.
            for i in 0..N {
                a[(i, N - 1)] = 0.3 * a[(i, 0)] - 0.7 * a[(i, 1)];
            }
        }
        let (mut us1, mut s1, mut v1) = (DMatrix::zeros(N, N), DVector::zeros(N), DMatrix::identity(N, N));
        let (mut us2, mut s2, mut v2) = (us1.clone(), s1.clone(), v1.clone());
        // Cold, then warm from the previous V on a slightly moved matrix (as at 1 kHz).
        for step in 0..3 {
            let k1 = jacobi_svd(&a, &mut us1, &mut s1, &mut v1, 30);
            let k2 = jacobi_svd_fixed::<N, N>(&a, &mut us2, &mut s2, &mut v2, 30);
            assert_eq!(k1, k2, "sweeps, step {step}");
            assert!(k1.is_some());
            assert_eq!(s1, s2, "singular values, step {step}");
            assert_eq!(us1, us2, "U S, step {step}");
            assert_eq!(v1, v2, "V, step {step}");
            let d = entries(seed, N * N);
            for (x, e) in a.as_mut_slice().iter_mut().zip(d) {
                *x += 1e-3 * e;
            }
        }
    }

    #[test]
    fn normal_matrix_is_the_dense_product() {
        let mut seed = 7;
        for n in [1usize, 4, 9, 10] {
            for _ in 0..20 {
                let jp = DMatrix::from_column_slice(n, n, &entries(&mut seed, n * n));
                let w = DVector::from_column_slice(&entries(&mut seed, n));
                let dense = jp.transpose() * &jp + &w * w.transpose();
                let mut out = DMatrix::from_element(n, n, f64::NAN);
                match n {
                    4 => normal_matrix(4, jp.as_slice(), w.as_slice(), out.as_mut_slice()),
                    9 => normal_matrix(9, jp.as_slice(), w.as_slice(), out.as_mut_slice()),
                    n => normal_matrix(n, jp.as_slice(), w.as_slice(), out.as_mut_slice()),
                }
                assert!(
                    (&out - &dense).amax() <= 1e-12 * dense.amax(),
                    "n = {n}: {out} vs {dense}"
                );
                assert_eq!(out, out.transpose(), "n = {n}: exactly symmetric");
            }
        }
    }

    #[test]
    fn fixed_size_jacobi_is_the_dynamic_one_to_the_bit() {
        let mut seed = 2026;
        for _ in 0..20 {
            same::<4>(&mut seed, false);
            same::<4>(&mut seed, true);
            same::<9>(&mut seed, false);
            same::<9>(&mut seed, true);
        }
    }
}
