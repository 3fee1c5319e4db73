//! The decoupled model of the passive architecture (E2.17, E2.24–E2.25) and its
//! planar restriction for the two-drone robot (E3.29–E3.37, E3.50):
//!
//! `M_t(q_p) q̈_p + c_t(q_p, q̇_p) = J_pᵀ R_r f_z`, with
//! `M_t = M_p + Σ m_i J_{v,i}ᵀ J_{v,i}` and `c_t = c_p + Σ m_i J_{v,i}ᵀ (J̇_{v,i} q̇_p − g)`
//! (the definition printed after E2.17 shows `J_{v,i} q̇_p`: a misprint, see E2.15).
//!
//! `M_t`, `c_t` are computed as the dynamics of the passive tree with each drone's
//! mass moved to its joint point `O_i` (the equivalence the thesis states after
//! E2.17); [`explicit_lumping`] evaluates the sum form instead, for checks.
//!
//! Thrusts `f_z ≥ 0` act along each drone's rotor axis `z_d` (for the two-drone robot
//! the thesis writes drone 1's thrust as `f_z,1 < 0` along its joint frame's
//! `z_1 = −z_d`; the column of `R_r` here is `z_d`, so both conventions give the same force).
//!
//! Coordinates outside `q_p` are frozen: the model is the `q_p` block of the
//! tree's dynamics at the given `(q, q̇)`.

use crate::attitude;
use crate::data::Data;
use crate::dynamics::{mass_matrix, rnea, sub_block, sub_vector};
use crate::error::{DimensionError, check_len};
use crate::kinematics::{forward_kinematics, joint_jacobians, update};
use crate::model::{Attachment, InertiaSet, Model};
use crate::rotation::bryant_xyz;
use nalgebra::Vector3;

/// `M_p`, `c_p` (E2.10) of the passive architecture alone into `data.m_p`, `data.c_p`.
/// Needs [`update`] at `(q, q̇)`.
pub fn passive_dynamics(model: &Model, data: &mut Data, qd: &[f64]) {
    mass_matrix(model, data, InertiaSet::Passive);
    let mut m_p = core::mem::take(&mut data.m_p);
    sub_block(&data.mass_matrix, &model.passive_coordinates, &mut m_p);
    data.m_p = m_p;
    let mut tau = core::mem::take(&mut data.tau_scratch);
    rnea(model, data, InertiaSet::Passive, qd, None, true, &mut tau);
    let mut c_p = core::mem::take(&mut data.c_p);
    sub_vector(&tau, &model.passive_coordinates, &mut c_p);
    data.c_p = c_p;
    data.tau_scratch = tau;
}

/// `M_t`, `c_t` (E2.17) into `data.m_t`, `data.c_t`. Needs [`update`] at `(q, q̇)`.
pub fn lumped_dynamics(model: &Model, data: &mut Data, qd: &[f64]) {
    lumped_mass_matrix(model, data);
    lumped_bias(model, data, qd);
}

/// `M_t` (E2.17) alone into `data.m_t` (kg, kg·m, kg·m² by the units of `q_p`).
/// Needs forward kinematics at `q` (no velocity).
pub fn lumped_mass_matrix(model: &Model, data: &mut Data) {
    mass_matrix(model, data, InertiaSet::Lumped);
    let mut m_t = core::mem::take(&mut data.m_t);
    sub_block(&data.mass_matrix, &model.passive_coordinates, &mut m_t);
    data.m_t = m_t;
}

/// `c_t` (E2.17) alone into `data.c_t` (N, N·m): for a new `q̇` at a configuration
/// whose `M_t` is known. Needs [`update`] (or [`crate::kinematics::velocities`]) at `(q, q̇)`.
pub fn lumped_bias(model: &Model, data: &mut Data, qd: &[f64]) {
    let mut tau = core::mem::take(&mut data.tau_scratch);
    rnea(model, data, InertiaSet::Lumped, qd, None, true, &mut tau);
    let mut c_t = core::mem::take(&mut data.c_t);
    sub_vector(&tau, &model.passive_coordinates, &mut c_t);
    data.c_t = c_t;
    data.tau_scratch = tau;
}

/// `J_p` (E2.17 / E3.29): the force-axis rows of each `J_{v,i}` on the `q_p` columns,
/// into `data.j_p`. Needs [`joint_jacobians`].
pub fn passive_jacobian(model: &Model, data: &mut Data) {
    let na = model.force_axes.len();
    let nf = data.j_p.nrows();
    // Column-major slices: J_p column `col` is q_p's coordinate `c`, column `c` of J_i.
    let jp = data.j_p.as_mut_slice();
    for (i, ji) in data.joint_jacobians.iter().enumerate().take(model.n_drones()) {
        let ji = ji.as_slice();
        for (col, &c) in model.passive_coordinates.iter().enumerate() {
            let src = &ji[6 * c..6 * c + 6];
            let dst = &mut jp[col * nf + i * na..col * nf + (i + 1) * na];
            for (o, &axis) in dst.iter_mut().zip(&model.force_axes) {
                *o = src[axis];
            }
        }
    }
}

/// `J_p` straight from the motion subspaces, with the joint points `O_i` and `J̇_i q̇`
/// (into `data.j_p`, `data.joint_points`, `data.joint_jdot_qdot`), without the full
/// `6 × n_q` joint Jacobians (`data.joint_jacobians` is left as it was): the entries of
/// [`crate::kinematics::joint_jacobians`] + [`passive_jacobian`], computed by the same
/// formula (`v = v_O + ω × p` of each ancestor's subspace), bit for bit. For a caller that
/// needs `J_p` alone (the crossing law's reference). Needs [`update`].
pub fn passive_jacobian_direct(model: &Model, data: &mut Data) {
    passive_jacobian_points(model, data);
    crate::kinematics::joint_jdot_qdots(model, data);
}

/// The configuration part of [`passive_jacobian_direct`]: `J_p` and the joint points
/// `O_i` (into `data.j_p`, `data.joint_points`), neither the full joint Jacobians nor
/// `J̇_i q̇` (both left as they were). Needs forward kinematics only.
pub fn passive_jacobian_points(model: &Model, data: &mut Data) {
    let na = model.force_axes.len();
    let nf = data.j_p.nrows();
    data.j_p.as_mut_slice().fill(0.0);
    for (i, d) in model.drones.iter().enumerate() {
        let p = crate::kinematics::body_point(data, d.joint_body, &d.joint_point);
        data.joint_points[i] = p;
        for &j in model.chain(d.joint_body) {
            let Some(c) = model.bodies[j].coordinate else { continue };
            let Some(col) = model.passive_coordinates.iter().position(|&x| x == c) else {
                continue;
            };
            let s = &data.subspace[j];
            let w = Vector3::new(s[0], s[1], s[2]);
            let v = Vector3::new(s[3], s[4], s[5]) + w.cross(&p);
            let out = &mut data.j_p.as_mut_slice()[col * nf..(col + 1) * nf];
            for (ai, &axis) in model.force_axes.iter().enumerate() {
                out[i * na + ai] = v[axis];
            }
        }
    }
}

/// Drone rotations `R_i` and `R_r` (E2.25): spherical drones take Bryant angles
/// `η_i = [φ_i, θ_i, ψ_i]` from `eta` (3 per spherical drone, in drone order,
/// `R_i = R_x(φ)R_y(θ)R_z(ψ)`); rigid drones take their rotor frame from the tree.
/// `R_r` column `i` holds the force-axis components of drone `i`'s thrust axis `z_i`.
/// Needs forward kinematics.
pub fn drone_rotations(model: &Model, data: &mut Data, eta: &[f64]) -> Result<(), DimensionError> {
    check_len("eta", 3 * model.n_spherical(), eta.len())?;
    let na = model.force_axes.len();
    let mut s = 0;
    data.r_r.as_mut_slice().fill(0.0);
    for (i, d) in model.drones.iter().enumerate() {
        let r = match &d.attachment {
            Attachment::Spherical { .. } => {
                let e = Vector3::new(eta[3 * s], eta[3 * s + 1], eta[3 * s + 2]);
                s += 1;
                bryant_xyz(&e)
            }
            Attachment::Rigid { body, rotation, .. } => data.rotations[*body] * rotation,
        };
        data.drone_rotations[i] = r;
        for (ai, &axis) in model.force_axes.iter().enumerate() {
            data.r_r[(i * na + ai, i)] = r[(axis, 2)];
        }
    }
    Ok(())
}

/// Evaluates the whole decoupled model at `(q, q̇)` and drone attitudes
/// `(η, η̇)` (Bryant angles of the spherical drones, 3 each): forward kinematics,
/// `J_i`, `J̇_i q̇`, `M_t`, `c_t`, `J_p`, `R_i`, `R_r`, `M_a`, `c_a`. No allocation.
pub fn evaluate(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    qd: &[f64],
    eta: &[f64],
    eta_dot: &[f64],
) -> Result<(), DimensionError> {
    check_len("eta", 3 * model.n_spherical(), eta.len())?;
    check_len("eta_dot", 3 * model.n_spherical(), eta_dot.len())?;
    update(model, data, q, qd)?;
    joint_jacobians(model, data);
    lumped_dynamics(model, data, qd);
    passive_jacobian(model, data);
    drone_rotations(model, data, eta)?;
    attitude::attitude_dynamics(model, data, eta, eta_dot)?;
    Ok(())
}

/// The velocity-independent part of [`evaluate`] at `q` and drone attitudes `(η, η̇)`:
/// forward kinematics, `O_i`, `M_t`, `J_p` (by [`passive_jacobian_points`]), `R_i`,
/// `R_r`, `M_a`, `c_a` — the same numbers, without the velocity pass, `J̇_i q̇`, `c_t`
/// and the full `6 × n_q` `J_i` (left as they were), for a caller that evaluates the
/// velocity terms at another `q̇` (the crossing law at its blended `q̇_p`, with
/// [`crate::kinematics::velocities`], [`crate::kinematics::joint_jdot_qdots`] and
/// [`lumped_bias`]) and needs `J_p` alone. No allocation.
pub fn evaluate_configuration(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    eta: &[f64],
    eta_dot: &[f64],
) -> Result<(), DimensionError> {
    check_len("eta", 3 * model.n_spherical(), eta.len())?;
    check_len("eta_dot", 3 * model.n_spherical(), eta_dot.len())?;
    forward_kinematics(model, data, q)?;
    passive_jacobian_points(model, data);
    lumped_mass_matrix(model, data);
    drone_rotations(model, data, eta)?;
    attitude::attitude_dynamics(model, data, eta, eta_dot)?;
    Ok(())
}

/// `M_t`, `c_t` by the explicit sums of E2.15–E2.17 from `M_p`, `c_p` and the joint
/// Jacobians: returns `(M_t, c_t)` on `q_p`. Allocates; meant for verification.
/// Needs [`update`], [`joint_jacobians`] and [`passive_dynamics`].
pub fn explicit_lumping(model: &Model, data: &Data) -> (nalgebra::DMatrix<f64>, nalgebra::DVector<f64>) {
    let np = model.np();
    let mut mt = data.m_p.clone();
    let mut ct = data.c_p.clone();
    for (i, d) in model.drones.iter().enumerate() {
        let mut jv = nalgebra::DMatrix::zeros(3, np);
        for r in 0..3 {
            for (col, &c) in model.passive_coordinates.iter().enumerate() {
                jv[(r, col)] = data.joint_jacobians[i][(r, c)];
            }
        }
        let jdqd = data.joint_jdot_qdot[i].fixed_rows::<3>(0).into_owned();
        mt += jv.transpose() * &jv * d.mass;
        ct += jv.transpose() * ((jdqd - model.gravity) * d.mass);
    }
    (mt, ct)
}
