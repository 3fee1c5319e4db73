//! Preallocated workspace for one [`Model`]: every algorithm writes its
//! results here and never allocates.

use crate::model::{Attachment, Model};
use alloc::vec;
use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector6};

/// Workspace and results of the model algorithms. Create it once per model with
/// [`Data::new`]; fields are public so callers can read results without copies.
///
/// Frames: unless said otherwise, vectors are expressed in the world frame `F_o`.
#[derive(Debug, Clone)]
pub struct Data {
    /// Number of generalized coordinates this workspace was sized for.
    pub nq: usize,
    /// `⁰R_k` of every body (columns: body axes in `F_o`). Set by [`crate::kinematics::forward_kinematics`].
    pub rotations: Vec<Matrix3<f64>>,
    /// Origin of every body frame in `F_o`, m.
    pub positions: Vec<Vector3<f64>>,
    /// Angular velocity of every body, rad/s (set by [`crate::kinematics::update`]).
    pub omega: Vec<Vector3<f64>>,
    /// Linear velocity of every body-frame origin, m/s.
    pub velocity: Vec<Vector3<f64>>,
    /// Angular acceleration of every body with `q̈ = 0` (velocity-product terms), rad/s².
    pub omega_dot_bias: Vec<Vector3<f64>>,
    /// Acceleration of every body-frame origin with `q̈ = 0`, no gravity, m/s².
    pub acceleration_bias: Vec<Vector3<f64>>,

    /// Generalized inertia matrix of the last [`crate::dynamics::mass_matrix`] call, `n_q × n_q`.
    pub mass_matrix: DMatrix<f64>,
    /// Generalized forces of the last [`crate::dynamics::rnea`]-based call, `n_q`.
    pub tau: DVector<f64>,

    /// Position of each drone's joint point `O_i` in `F_o`, m.
    pub joint_points: Vec<Vector3<f64>>,
    /// `J_i` (E2.3, A.1): twist `[v(O_i); ω]` of the body carrying `O_i`, `6 × n_q`, `F_o`.
    pub joint_jacobians: Vec<DMatrix<f64>>,
    /// `J̇_i q̇` for each `O_i` (`[a; ω̇]` with `q̈ = 0`), `F_o`.
    pub joint_jdot_qdot: Vec<Vector6<f64>>,

    /// `M_p` (E2.10) on `q_p`, `n_p × n_p`.
    pub m_p: DMatrix<f64>,
    /// `c_p` (E2.10) on `q_p` (gravity, centrifugal, Coriolis), `n_p`.
    pub c_p: DVector<f64>,
    /// `M_t` (E2.17) on `q_p`, `n_p × n_p`.
    pub m_t: DMatrix<f64>,
    /// `c_t` (E2.17) on `q_p`, `n_p`.
    pub c_t: DVector<f64>,
    /// `J_p` (E2.17): stacked force-axis rows of `J_{v,i}` on `q_p`, `(n·n_axes) × n_p`.
    pub j_p: DMatrix<f64>,
    /// `R_i` of each drone (`F_i` → `F_o`; Bryant angles for spherical drones, rotor
    /// frame `F_d` for rigid ones). `R_t` is their block diagonal.
    pub drone_rotations: Vec<Matrix3<f64>>,
    /// `R_r` (E2.25): force-axis components of each drone's thrust axis, `(n·n_axes) × n`.
    pub r_r: DMatrix<f64>,

    /// `M_a` (E2.22) = blockdiag(`Σ_i T_i`), `3n_s × 3n_s` (spherical drones).
    pub m_a: DMatrix<f64>,
    /// `c_a` (E2.22), `3n_s`.
    pub c_a: DVector<f64>,

    /// Full-model `M` (E3.40), `n_q × n_q`.
    pub m: DMatrix<f64>,
    /// Full-model `c` (E3.40), `n_q`.
    pub c: DVector<f64>,
    /// Full-model `J` (E3.24): twist of each rotor frame `F_d` at `D`, in `F_d`, `6n × n_q`.
    pub j: DMatrix<f64>,
    /// `J_v` rows of `J` (linear part), `3n × n_q`.
    pub j_v: DMatrix<f64>,
    /// `J_ω` rows of `J` (angular part), `3n × n_q`.
    pub j_w: DMatrix<f64>,
    /// `A_m = Ψ M⁻¹ J_ωᵀ` (E3.45), `n_a × 3n`.
    pub a_m: DMatrix<f64>,
    /// `M⁻¹ J_ωᵀ` (scratch kept for callers), `n_q × 3n`.
    pub minv_jwt: DMatrix<f64>,
    /// `M⁻¹ J_vᵀ` (scratch kept for callers), `n_q × 3n`.
    pub minv_jvt: DMatrix<f64>,
    /// `M⁻¹ c`, `n_q`.
    pub minv_c: DVector<f64>,
    /// `M⁻¹ Ψᵀ` (`n_q × n_a`; `Ψ M⁻¹` is its transpose since `M` is symmetric): with it
    /// `A_m = (M⁻¹Ψᵀ)ᵀ J_ωᵀ` and every `Ψ M⁻¹ x` of E3.48 costs a product, not a solve.
    pub minv_psit: DMatrix<f64>,
    /// Cholesky factor of the last factorised matrix (scratch), `n_q × n_q`.
    pub(crate) chol: DMatrix<f64>,

    /// Motion subspace of every body's joint in `F_o` at the world origin, `[ω; v_O]`
    /// (set by forward kinematics).
    pub(crate) subspace: Vec<Vector6<f64>>,
    /// Incremented by every forward-kinematics call (cache key).
    pub(crate) generation: u64,
    /// `(generation, set)` the world inertias below were computed for.
    pub(crate) inertia_cache: Option<(u64, crate::model::InertiaSet)>,
    /// First moment `⁰R ms` of every body in `F_o`, kg·m.
    pub(crate) world_ms: Vec<Vector3<f64>>,
    /// Inertia about the body origin in `F_o` axes, kg·m².
    pub(crate) world_inertia: Vec<Matrix3<f64>>,
    pub(crate) composite: Vec<crate::dynamics::Composite>,
    pub(crate) force: Vec<Vector3<f64>>,
    pub(crate) moment: Vec<Vector3<f64>>,
    pub(crate) acc: Vec<Vector3<f64>>,
    pub(crate) acc_w: Vec<Vector3<f64>>,
    pub(crate) tau_scratch: DVector<f64>,
}

impl Data {
    /// Allocates a workspace sized for `model`.
    pub fn new(model: &Model) -> Self {
        let nb = model.bodies.len();
        let nq = model.nq();
        let np = model.np();
        let n = model.n_drones();
        let nf = model.n_force_rows();
        let ns = model
            .drones
            .iter()
            .filter(|d| matches!(d.attachment, Attachment::Spherical { .. }))
            .count();
        let na = model.psi.nrows();
        Self {
            nq,
            rotations: vec![Matrix3::identity(); nb],
            positions: vec![Vector3::zeros(); nb],
            omega: vec![Vector3::zeros(); nb],
            velocity: vec![Vector3::zeros(); nb],
            omega_dot_bias: vec![Vector3::zeros(); nb],
            acceleration_bias: vec![Vector3::zeros(); nb],
            mass_matrix: DMatrix::zeros(nq, nq),
            tau: DVector::zeros(nq),
            joint_points: vec![Vector3::zeros(); n],
            joint_jacobians: vec![DMatrix::zeros(6, nq); n],
            joint_jdot_qdot: vec![Vector6::zeros(); n],
            m_p: DMatrix::zeros(np, np),
            c_p: DVector::zeros(np),
            m_t: DMatrix::zeros(np, np),
            c_t: DVector::zeros(np),
            j_p: DMatrix::zeros(nf, np),
            drone_rotations: vec![Matrix3::identity(); n],
            r_r: DMatrix::zeros(nf, n),
            m_a: DMatrix::zeros(3 * ns, 3 * ns),
            c_a: DVector::zeros(3 * ns),
            m: DMatrix::zeros(nq, nq),
            c: DVector::zeros(nq),
            j: DMatrix::zeros(6 * n, nq),
            j_v: DMatrix::zeros(3 * n, nq),
            j_w: DMatrix::zeros(3 * n, nq),
            a_m: DMatrix::zeros(na, 3 * n),
            minv_jwt: DMatrix::zeros(nq, 3 * n),
            minv_jvt: DMatrix::zeros(nq, 3 * n),
            minv_c: DVector::zeros(nq),
            minv_psit: DMatrix::zeros(nq, na),
            chol: DMatrix::zeros(nq, nq),
            subspace: vec![Vector6::zeros(); nb],
            generation: 0,
            inertia_cache: None,
            world_ms: vec![Vector3::zeros(); nb],
            world_inertia: vec![Matrix3::zeros(); nb],
            composite: vec![crate::dynamics::Composite::ZERO; nb],
            force: vec![Vector3::zeros(); nb],
            moment: vec![Vector3::zeros(); nb],
            acc: vec![Vector3::zeros(); nb],
            acc_w: vec![Vector3::zeros(); nb],
            tau_scratch: DVector::zeros(nq),
        }
    }

    /// Copies from `src` (same model) what depends on the configuration only: the
    /// forward kinematics (rotations, positions, motion subspaces, world inertias of the
    /// inertia set last cached), the joint points and Jacobians `J_i`, `J_p` and `M_t`.
    /// As if [`crate::kinematics::forward_kinematics`], [`crate::kinematics::joint_jacobians`],
    /// [`crate::decoupled::passive_jacobian`] and [`crate::decoupled::lumped_mass_matrix`]
    /// had been run on `self` at `src`'s configuration (bit for bit: the same numbers),
    /// at a fraction of their cost; velocity terms (`J̇_i q̇`, `c_t`, …) are not copied.
    /// `false` (nothing copied) if the sizes differ. No allocation.
    pub(crate) fn copy_configuration_from(&mut self, src: &Data) -> bool {
        let same = self.nq == src.nq
            && self.rotations.len() == src.rotations.len()
            && self.joint_jacobians.len() == src.joint_jacobians.len()
            && self.j_p.shape() == src.j_p.shape()
            && self.m_t.shape() == src.m_t.shape()
            && self
                .joint_jacobians
                .iter()
                .zip(&src.joint_jacobians)
                .all(|(a, b)| a.shape() == b.shape());
        if !same {
            return false;
        }
        self.rotations.copy_from_slice(&src.rotations);
        self.positions.copy_from_slice(&src.positions);
        self.subspace.copy_from_slice(&src.subspace);
        self.generation = self.generation.wrapping_add(1);
        self.inertia_cache = match src.inertia_cache {
            Some((g, set)) if g == src.generation => {
                self.world_ms.copy_from_slice(&src.world_ms);
                self.world_inertia.copy_from_slice(&src.world_inertia);
                Some((self.generation, set))
            }
            _ => None,
        };
        self.joint_points.copy_from_slice(&src.joint_points);
        // Slice copies (memcpy): nalgebra's `copy_from` copies entry by entry.
        for (a, b) in self.joint_jacobians.iter_mut().zip(&src.joint_jacobians) {
            a.as_mut_slice().copy_from_slice(b.as_slice());
        }
        self.j_p.as_mut_slice().copy_from_slice(src.j_p.as_slice());
        self.m_t.as_mut_slice().copy_from_slice(src.m_t.as_slice());
        true
    }
}
