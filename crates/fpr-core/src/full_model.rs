//! Full-system model with the drones as bodies of the tree (§3.2.4, E3.38–E3.48),
//! for robots whose drones are not attached at their centre of mass:
//!
//! `M q̈ + c = Jᵀ w = J_vᵀ f + J_ωᵀ m` (E3.40, E3.42), `q̇_a = Ψ q̇` (E3.44),
//! `A_m = Ψ M⁻¹ J_ωᵀ` (E3.45), and the moments solving the attitude inverse model
//! `m = A_m⁺ (q̈_a − Ψ M⁻¹ J_vᵀ f + Ψ M⁻¹ c)` (E3.48).
//!
//! Here `J` is the Jacobian of each drone's rotor frame `F_d` (origin `D` at the
//! centre of the rotor cross, `z_d` the thrust axis), twists `[v(D); ω]` expressed
//! in `F_d`, so the rotor wrench `Q Ω` of E1.4 applies directly. The thesis writes
//! `J` at the joint frames `F_i` instead; [`crate::allocation::wrench_map_at`] gives the
//! matching `Q_i` (E3.49) — `Jᵀ w` is the same in both.

use crate::data::Data;
use crate::dynamics::{bias_forces, mass_matrix};
use crate::error::{DimensionError, check_len};
use crate::kinematics::{body_point, forward_kinematics, point_jacobian, update};
use crate::linalg::{LinalgError, cholesky, cholesky_solve_mat, cholesky_solve_vec};
use crate::model::{Attachment, InertiaSet, Model};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// Why the full model could not be evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FullModelError {
    /// An argument has the wrong length.
    Dimension(DimensionError),
    /// A drone is attached by a spherical joint (not a body of the tree).
    SphericalDrone,
    /// `M` is not positive definite at this configuration.
    Singular(LinalgError),
}

impl core::fmt::Display for FullModelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Dimension(e) => e.fmt(f),
            Self::SphericalDrone => f.write_str("the full model needs every drone to be a body of the tree"),
            Self::Singular(e) => write!(f, "generalized inertia matrix: {e}"),
        }
    }
}

impl core::error::Error for FullModelError {}

impl From<DimensionError> for FullModelError {
    fn from(e: DimensionError) -> Self {
        Self::Dimension(e)
    }
}

/// Rotor frame of drone `i` in the world: `(R_d, D)`. Needs forward kinematics.
#[inline]
pub fn rotor_frame(model: &Model, data: &Data, i: usize) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    match &model.drones[i].attachment {
        Attachment::Rigid {
            body, rotation, origin, ..
        } => Some((data.rotations[*body] * rotation, body_point(data, *body, origin))),
        Attachment::Spherical { .. } => None,
    }
}

/// Evaluates `M`, `c`, `J`, `J_v`, `J_ω`, `M⁻¹J_ωᵀ`, `M⁻¹J_vᵀ`, `M⁻¹c`, `M⁻¹Ψᵀ` and
/// `A_m` at `(q, q̇)` into `data`. No allocation.
pub fn evaluate(model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<(), FullModelError> {
    evaluate_with(model, data, q, qd, true)
}

/// Solves `M x = b` in place with the factor of the last [`evaluate`].
pub fn solve_mass(data: &Data, b: &mut nalgebra::DVector<f64>) {
    cholesky_solve_vec(&data.chol, b);
}

/// [`evaluate`], optionally skipping `M⁻¹J_ωᵀ`, `M⁻¹J_vᵀ` and `M⁻¹c` (`with_minv =
/// false`: those fields are then stale). `M⁻¹Ψᵀ` and `A_m` are always computed: a
/// controller needs only them (`n_a` solves instead of `6n + 1`).
pub fn evaluate_with(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    qd: &[f64],
    with_minv: bool,
) -> Result<(), FullModelError> {
    if model.n_spherical() > 0 {
        return Err(FullModelError::SphericalDrone);
    }
    check_len("q", model.nq(), q.len())?;
    update(model, data, q, qd)?;
    mass_matrix(model, data, InertiaSet::Full);
    // Slice copies (memcpy): nalgebra's `copy_from` copies entry by entry.
    data.m.as_mut_slice().copy_from_slice(data.mass_matrix.as_slice());
    bias_forces(model, data, InertiaSet::Full, qd);
    data.c.as_mut_slice().copy_from_slice(data.tau.as_slice());
    fill_rotor_jacobians(model, data);
    let nq = model.nq();
    cholesky(&data.m, &mut data.chol).map_err(FullModelError::Singular)?;
    // M⁻¹ Ψᵀ (n_a solves), then A_m = (M⁻¹Ψᵀ)ᵀ J_ωᵀ.
    data.minv_psit.tr_copy_from(&model.psi);
    cholesky_solve_mat(&data.chol, &mut data.minv_psit);
    let (na, n3) = data.a_m.shape();
    // Column-major slices: (M⁻¹Ψᵀ)(k, r) at r·n_q + k, J_ω(c, k) at k·3n + c.
    let (mp, jw, am) = (data.minv_psit.as_slice(), data.j_w.as_slice(), data.a_m.as_mut_slice());
    for r in 0..na {
        let col = &mp[r * nq..(r + 1) * nq];
        for c in 0..n3 {
            let mut acc = 0.0;
            for (k, x) in col.iter().enumerate() {
                acc += x * jw[k * n3 + c];
            }
            am[c * na + r] = acc;
        }
    }
    if with_minv {
        data.minv_jwt.tr_copy_from(&data.j_w);
        cholesky_solve_mat(&data.chol, &mut data.minv_jwt);
        data.minv_jvt.tr_copy_from(&data.j_v);
        cholesky_solve_mat(&data.chol, &mut data.minv_jvt);
        data.minv_c.copy_from(&data.c);
        cholesky_solve_vec(&data.chol, &mut data.minv_c);
    }
    Ok(())
}

/// Rotor-frame Jacobians only: `J`, `J_v`, `J_ω` at `(q, q̇)` (kinematics, no dynamics) —
/// what an estimator needs to turn drone twists into `q̇` (E3.24–E3.25). Same
/// requirements and errors as [`evaluate`]; `M`, `c` and the `M⁻¹` products are left
/// as they were. No allocation.
pub fn rotor_jacobians(model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<(), FullModelError> {
    if model.n_spherical() > 0 {
        return Err(FullModelError::SphericalDrone);
    }
    check_len("q", model.nq(), q.len())?;
    update(model, data, q, qd)?;
    fill_rotor_jacobians(model, data);
    Ok(())
}

/// [`rotor_jacobians`] at `q` alone (`J`, `J_v`, `J_ω` depend on `q` only): forward
/// kinematics without the velocity pass, for a caller that does not need the body
/// velocities in `data` (they are left as they were). The Jacobians are the same, bit
/// for bit. No allocation.
pub(crate) fn rotor_jacobians_at(model: &Model, data: &mut Data, q: &[f64]) -> Result<(), FullModelError> {
    if model.n_spherical() > 0 {
        return Err(FullModelError::SphericalDrone);
    }
    forward_kinematics(model, data, q)?;
    fill_rotor_jacobians(model, data);
    Ok(())
}

/// `J`, `J_v`, `J_ω` from the kinematics of the last [`update`].
fn fill_rotor_jacobians(model: &Model, data: &mut Data) {
    let nq = model.nq();
    for i in 0..model.n_drones() {
        let Some((r, d)) = rotor_frame(model, data, i) else {
            continue;
        };
        let Attachment::Rigid { body, .. } = model.drones[i].attachment else {
            continue;
        };
        // World twist Jacobian at D, then rotate both halves into F_d.
        let mut jw = core::mem::take(&mut data.joint_jacobians[i]);
        point_jacobian(model, data, body, &d, &mut jw);
        let (n6, n3) = (data.j.nrows(), data.j_v.nrows());
        for c in 0..nq {
            let s = &jw.as_slice()[6 * c..6 * c + 6];
            let lin = Vector3::new(s[0], s[1], s[2]);
            let ang = Vector3::new(s[3], s[4], s[5]);
            let (l, a) = (r.transpose() * lin, r.transpose() * ang);
            // Column-major slices: (row, c) at c·rows + row.
            let jc = &mut data.j.as_mut_slice()[c * n6 + 6 * i..c * n6 + 6 * i + 6];
            jc[..3].copy_from_slice(l.as_slice());
            jc[3..].copy_from_slice(a.as_slice());
            data.j_v.as_mut_slice()[c * n3 + 3 * i..c * n3 + 3 * i + 3].copy_from_slice(l.as_slice());
            data.j_w.as_mut_slice()[c * n3 + 3 * i..c * n3 + 3 * i + 3].copy_from_slice(a.as_slice());
        }
        data.joint_jacobians[i] = jw;
    }
}

/// Lever-arm force `p_i` of drone `i` (E3.34–E3.37) in the world frame, N:
/// `m_i (ω̇ × r + ω × (ω × r))` with `r` from the joint point `O_i` to the drone's
/// centre of mass, `ω` the drone's angular velocity (from the last
/// [`update`]) and `omega_dot` its angular acceleration (rad/s², world frame).
/// In the vertical plane (`ω = φ̇ x`, `r = ℓ_G y_i`) it reduces to
/// `R_i [−m ℓ_G φ̇², m ℓ_G φ̈]` of E3.35. Returns `None` for spherical drones (`p = 0`).
pub fn lever_arm_force(model: &Model, data: &Data, i: usize, omega_dot: &Vector3<f64>) -> Option<Vector3<f64>> {
    let d = &model.drones[i];
    let Attachment::Rigid { body, .. } = d.attachment else {
        return None;
    };
    let bi = &model.bodies[body].inertia;
    let com = body_point(data, body, &(bi.ms / bi.mass));
    let o = body_point(data, d.joint_body, &d.joint_point);
    let r = com - o;
    let w = data.omega[body];
    Some((omega_dot.cross(&r) + w.cross(&w.cross(&r))) * bi.mass)
}

/// Moments solving E3.48 with the minimum-norm pseudo-inverse
/// `A_m⁺ = A_mᵀ (A_m A_mᵀ)⁻¹`: `m = A_m⁺ (q̈_a − Ψ M⁻¹ J_vᵀ f + Ψ M⁻¹ c)`.
/// `qdd_a` (length `n_a`) and thrust forces `f` (3 per drone, in `F_d`).
/// Allocates (verification helper; the controller issue provides the per-tick form).
pub fn attitude_inverse_dynamics(
    model: &Model,
    data: &Data,
    qdd_a: &[f64],
    f: &[f64],
) -> Option<nalgebra::DVector<f64>> {
    let na = model.psi.nrows();
    let n3 = 3 * model.n_drones();
    if qdd_a.len() != na || f.len() != n3 {
        return None;
    }
    let fv = nalgebra::DVector::from_column_slice(f);
    let rhs =
        nalgebra::DVector::from_column_slice(qdd_a) - &model.psi * (&data.minv_jvt * fv) + &model.psi * &data.minv_c;
    let aat: DMatrix<f64> = &data.a_m * data.a_m.transpose();
    let y = aat.cholesky()?.solve(&rhs);
    Some(data.a_m.transpose() * y)
}

/// Total mass (kg), centre of mass (m, `F_o`) and its velocity (m/s) of every body of
/// the tree (the full model's bodies, drones included). Needs [`update`].
pub fn center_of_mass(model: &Model, data: &Data) -> (f64, Vector3<f64>, Vector3<f64>) {
    let mut m = 0.0;
    let mut p = Vector3::zeros();
    let mut v = Vector3::zeros();
    for (k, bi) in model.inertias(InertiaSet::Full).iter().enumerate() {
        if bi.mass > 0.0 {
            let r = data.rotations[k] * (bi.ms / bi.mass);
            m += bi.mass;
            p += (data.positions[k] + r) * bi.mass;
            v += (data.velocity[k] + data.omega[k].cross(&r)) * bi.mass;
        }
    }
    if m > 0.0 { (m, p / m, v / m) } else { (0.0, p, v) }
}

/// Centre of mass (m, `F_o`) of drone `i`'s body (rigid drones), or its joint point
/// `O_i` for spherical drones. Needs forward kinematics.
pub fn drone_center_of_mass(model: &Model, data: &Data, i: usize) -> Vector3<f64> {
    let d = &model.drones[i];
    match d.attachment {
        Attachment::Rigid { body, .. } => {
            let bi = &model.bodies[body].inertia;
            body_point(data, body, &(bi.ms / bi.mass))
        }
        Attachment::Spherical { .. } => body_point(data, d.joint_body, &d.joint_point),
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;

    /// The rotor Jacobians without the velocity pass are those of [`rotor_jacobians`],
    /// bit for bit, at pseudo-random `(q, q̇)` of the two-drone prototype (the velocity
    /// pass does not enter `J`).
    #[test]
    fn rotor_jacobians_at_q_alone_are_the_full_ones() {
        let text = include_str!("../../../robots/two_drones_prototype.toml");
        let (model, _) = crate::parse::load_str(text, "two_drones_prototype.toml").unwrap();
        let nq = model.nq();
        let (mut a, mut b) = (Data::new(&model), Data::new(&model));
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut r = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..5 {
            let q: alloc::vec::Vec<f64> = (0..nq).map(|_| r()).collect();
            let qd: alloc::vec::Vec<f64> = (0..nq).map(|_| 3.0 * r()).collect();
            rotor_jacobians(&model, &mut a, &q, &qd).unwrap();
            rotor_jacobians_at(&model, &mut b, &q).unwrap();
            assert_eq!(a.j, b.j);
            assert_eq!(a.j_v, b.j_v);
            assert_eq!(a.j_w, b.j_w);
            assert!(a.j.norm() > 1.0);
        }
    }
}
