//! Kinematics of the DHKK tree (annex A.1): forward kinematics of every frame,
//! velocities, the Jacobian of any body point and `J̇ q̇`.
//!
//! Everything is expressed in the world frame `F_o`. Twists are ordered
//! `[v; ω]` (linear velocity of the point, then angular velocity), as in E2.4.

use crate::data::Data;
use crate::description::JointKind;
use crate::error::{DimensionError, check_len};
use crate::model::Model;
use nalgebra::{DMatrix, Vector3, Vector6};

/// Forward kinematics: `⁰R_k`, `⁰p_k` of every body for configuration `q` (length `n_q`).
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<(), DimensionError> {
    check_len("q", model.nq(), q.len())?;
    check_len("data", model.nq(), data.nq)?;
    for (k, b) in model.bodies.iter().enumerate() {
        let qk = b.coordinate.map_or(0.0, |c| q[c]);
        let (r, p) = b.local_transform(qk);
        match b.parent {
            None => {
                data.rotations[k] = r;
                data.positions[k] = p;
            }
            Some(a) => {
                let ra = data.rotations[a];
                data.positions[k] = data.positions[a] + ra * p;
                data.rotations[k] = ra * r;
            }
        }
        let z: Vector3<f64> = data.rotations[k].column(2).into_owned();
        data.subspace[k] = match b.joint {
            JointKind::Revolute => {
                let v = data.positions[k].cross(&z);
                Vector6::new(z[0], z[1], z[2], v[0], v[1], v[2])
            }
            JointKind::Prismatic => Vector6::new(0.0, 0.0, 0.0, z[0], z[1], z[2]),
            JointKind::Fixed => Vector6::zeros(),
        };
    }
    data.generation = data.generation.wrapping_add(1);
    Ok(())
}

/// Forward kinematics plus velocities and velocity-product accelerations
/// (`q̈ = 0`, no gravity) of every body, for `(q, q̇)`.
pub fn update(model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<(), DimensionError> {
    check_len("qd", model.nq(), qd.len())?;
    forward_kinematics(model, data, q)?;
    velocities(model, data, qd)
}

/// The velocity part of [`update`]: velocities and velocity-product accelerations
/// (`q̈ = 0`, no gravity) of every body for `q̇` (length `n_q`), at the configuration of
/// the last [`forward_kinematics`] (not repeated: a new `q̇` at the same `q` costs no
/// forward pass, and the dynamics' cached world inertias stay valid).
pub fn velocities(model: &Model, data: &mut Data, qd: &[f64]) -> Result<(), DimensionError> {
    check_len("qd", model.nq(), qd.len())?;
    check_len("data", model.nq(), data.nq)?;
    for (k, b) in model.bodies.iter().enumerate() {
        let z: Vector3<f64> = data.rotations[k].column(2).into_owned();
        let (w_a, v_a, dw_a, a_a, p_a) = match b.parent {
            None => (
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
            ),
            Some(a) => (
                data.omega[a],
                data.velocity[a],
                data.omega_dot_bias[a],
                data.acceleration_bias[a],
                data.positions[a],
            ),
        };
        let r = data.positions[k] - p_a;
        let qdk = b.coordinate.map_or(0.0, |c| qd[c]);
        let war = w_a.cross(&r);
        let (mut w, mut v, mut dw, mut acc) = (w_a, v_a + war, dw_a, a_a + dw_a.cross(&r) + w_a.cross(&war));
        match b.joint {
            JointKind::Revolute => {
                w += z * qdk;
                dw += w_a.cross(&z) * qdk;
            }
            JointKind::Prismatic => {
                v += z * qdk;
                acc += w_a.cross(&z) * (2.0 * qdk);
            }
            JointKind::Fixed => {}
        }
        data.omega[k] = w;
        data.velocity[k] = v;
        data.omega_dot_bias[k] = dw;
        data.acceleration_bias[k] = acc;
    }
    Ok(())
}

/// World position of point `local` (body frame of `body`), m. Needs forward kinematics.
pub fn body_point(data: &Data, body: usize, local: &Vector3<f64>) -> Vector3<f64> {
    data.positions[body] + data.rotations[body] * local
}

/// Writes into `out` (`6 × n_q`) the Jacobian `J` of the twist `[v(p); ω]` of `body`
/// at world point `p` (E1.4–E1.9 of annex A): column `j` of a movable ancestor is
/// `[z_j × (p − o_j); z_j]` (revolute) or `[z_j; 0]` (prismatic); other columns are zero.
/// Needs forward kinematics.
pub fn point_jacobian(model: &Model, data: &Data, body: usize, p: &Vector3<f64>, out: &mut DMatrix<f64>) {
    debug_assert_eq!(out.shape(), (6, model.nq()));
    out.as_mut_slice().fill(0.0);
    let cols = out.as_mut_slice();
    for &j in model.chain(body) {
        let Some(c) = model.bodies[j].coordinate else { continue };
        // Motion subspace [ω; v_O] at the world origin, moved to p: v_p = v_O + ω × p.
        let s = &data.subspace[j];
        let w = Vector3::new(s[0], s[1], s[2]);
        let v = Vector3::new(s[3], s[4], s[5]) + w.cross(p);
        let col = &mut cols[6 * c..6 * c + 6];
        col[..3].copy_from_slice(v.as_slice());
        col[3..].copy_from_slice(w.as_slice());
    }
}

/// `J̇ q̇` of the twist of `body` at the body-fixed world point `p`: `[a(p); ω̇]`
/// with `q̈ = 0` and no gravity. Needs [`update`].
pub fn point_jdot_qdot(data: &Data, body: usize, p: &Vector3<f64>) -> Vector6<f64> {
    let r = p - data.positions[body];
    let w = data.omega[body];
    let dw = data.omega_dot_bias[body];
    let a = data.acceleration_bias[body] + dw.cross(&r) + w.cross(&w.cross(&r));
    Vector6::new(a[0], a[1], a[2], dw[0], dw[1], dw[2])
}

/// Jacobians `J_i` (E2.3) and `J̇_i q̇` of every drone's joint point `O_i`
/// (the leg-end points of chapter 2) into `data.joint_jacobians` / `data.joint_jdot_qdot`.
/// Needs [`update`].
pub fn joint_jacobians(model: &Model, data: &mut Data) {
    for (i, d) in model.drones.iter().enumerate() {
        let p = body_point(data, d.joint_body, &d.joint_point);
        data.joint_points[i] = p;
        let mut jac = core::mem::take(&mut data.joint_jacobians[i]);
        point_jacobian(model, data, d.joint_body, &p, &mut jac);
        data.joint_jacobians[i] = jac;
        data.joint_jdot_qdot[i] = point_jdot_qdot(data, d.joint_body, &p);
    }
}

/// `J̇_i q̇` of every drone's joint point `O_i` alone into `data.joint_jdot_qdot`, at the
/// joint points of the last [`joint_jacobians`] (same configuration, new `q̇`: the
/// Jacobians do not depend on `q̇`). Needs [`velocities`] at the new `q̇`.
pub fn joint_jdot_qdots(model: &Model, data: &mut Data) {
    for (i, d) in model.drones.iter().enumerate() {
        data.joint_jdot_qdot[i] = point_jdot_qdot(data, d.joint_body, &data.joint_points[i]);
    }
}
