//! Rigid-body dynamics of the DHKK tree: the generalized inertia matrix by the
//! composite-rigid-body algorithm and generalized forces by recursive
//! Newton–Euler (the thesis used SYMORO+'s recursive Newton–Euler; annex A.2
//! gives the Lagrange form `M q̈ + c = τ` these algorithms evaluate).
//!
//! Both work in the world frame `F_o` and need [`crate::kinematics::update`]
//! (or at least forward kinematics for [`mass_matrix`]) first.

use crate::data::Data;
use crate::description::JointKind;
use crate::model::{InertiaSet, Model};
use crate::rotation::skew;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

/// Motion subspace of body `k`'s joint in `F_o` at the world origin, ordered `[ω; v_O]`.
#[inline]
fn motion_subspace(model: &Model, data: &Data, k: usize) -> Vector6<f64> {
    let z: Vector3<f64> = data.rotations[k].column(2).into_owned();
    match model.bodies[k].joint {
        JointKind::Revolute => {
            let v = data.positions[k].cross(&z);
            Vector6::new(z[0], z[1], z[2], v[0], v[1], v[2])
        }
        JointKind::Prismatic => Vector6::new(0.0, 0.0, 0.0, z[0], z[1], z[2]),
        JointKind::Fixed => Vector6::zeros(),
    }
}

/// Generalized inertia matrix `M(q)` (`n_q × n_q`) of the bodies of `set`, into
/// `data.mass_matrix` (CRBA). Needs forward kinematics at `q`.
pub fn mass_matrix(model: &Model, data: &mut Data, set: InertiaSet) {
    let inertias = model.inertias(set);
    let nb = model.bodies.len();
    // Spatial inertia of each body about the world origin, ordering [ω; v].
    for k in 0..nb {
        let bi = &inertias[k];
        let r = data.rotations[k];
        let p = data.positions[k];
        let ms = r * bi.ms;
        let i_body = r * bi.i_o * r.transpose();
        let h = p * bi.mass + ms;
        // I_G = I_B + m[c−p]×², I_O = I_G − m[c]×², with m(c−p) = ms, m c = h.
        let i_o = if bi.mass > 0.0 {
            let cp = ms / bi.mass;
            let c = h / bi.mass;
            let scp = skew(&cp);
            let sc = skew(&c);
            i_body + (scp * scp - sc * sc) * bi.mass
        } else {
            Matrix3::zeros()
        };
        let sh = skew(&h);
        let mut s = Matrix6::zeros();
        s.fixed_view_mut::<3, 3>(0, 0).copy_from(&i_o);
        s.fixed_view_mut::<3, 3>(0, 3).copy_from(&sh);
        s.fixed_view_mut::<3, 3>(3, 0).copy_from(&sh.transpose());
        s.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * bi.mass));
        data.composite[k] = s;
    }
    for k in (0..nb).rev() {
        if let Some(a) = model.bodies[k].parent {
            let ck = data.composite[k];
            data.composite[a] += ck;
        }
    }
    data.mass_matrix.fill(0.0);
    for k in 0..nb {
        let Some(ck) = model.bodies[k].coordinate else {
            continue;
        };
        let sk = motion_subspace(model, data, k);
        let f = data.composite[k] * sk;
        for &j in model.chain(k) {
            let Some(cj) = model.bodies[j].coordinate else {
                continue;
            };
            let sj = motion_subspace(model, data, j);
            let v = sj.dot(&f);
            data.mass_matrix[(cj, ck)] = v;
            data.mass_matrix[(ck, cj)] = v;
        }
    }
}

/// Recursive Newton–Euler: generalized forces `τ = M(q) q̈ + c(q, q̇)` of the bodies
/// of `set`, with gravity if `gravity` is true, written into `out` (length `n_q`).
/// Needs [`crate::kinematics::update`] at `(q, q̇)` with the same `qd`.
pub fn rnea(
    model: &Model,
    data: &mut Data,
    set: InertiaSet,
    qd: &[f64],
    qdd: Option<&[f64]>,
    gravity: bool,
    out: &mut DVector<f64>,
) {
    debug_assert_eq!(qd.len(), model.nq());
    debug_assert_eq!(out.len(), model.nq());
    let inertias = model.inertias(set);
    let g0 = if gravity { -model.gravity } else { Vector3::zeros() };
    let nb = model.bodies.len();
    for k in 0..nb {
        let b = &model.bodies[k];
        let z: Vector3<f64> = data.rotations[k].column(2).into_owned();
        let (w_a, dw_a, a_a, p_a) = match b.parent {
            None => (Vector3::zeros(), Vector3::zeros(), g0, Vector3::zeros()),
            Some(a) => (data.omega[a], data.acc_w[a], data.acc[a], data.positions[a]),
        };
        let r = data.positions[k] - p_a;
        let (qdk, qddk) = match b.coordinate {
            Some(c) => (qd[c], qdd.map_or(0.0, |x| x[c])),
            None => (0.0, 0.0),
        };
        let mut dw = dw_a;
        let mut acc = a_a + dw_a.cross(&r) + w_a.cross(&w_a.cross(&r));
        match b.joint {
            JointKind::Revolute => dw += z * qddk + w_a.cross(&z) * qdk,
            JointKind::Prismatic => acc += z * qddk + w_a.cross(&z) * (2.0 * qdk),
            JointKind::Fixed => {}
        }
        data.acc_w[k] = dw;
        data.acc[k] = acc;
        let bi = &inertias[k];
        let rot = data.rotations[k];
        let w = data.omega[k];
        let ms = rot * bi.ms;
        let iw = rot * bi.i_o * rot.transpose();
        data.force[k] = acc * bi.mass + dw.cross(&ms) + w.cross(&w.cross(&ms));
        data.moment[k] = iw * dw + w.cross(&(iw * w)) + ms.cross(&acc);
    }
    for k in (0..nb).rev() {
        let b = &model.bodies[k];
        let z: Vector3<f64> = data.rotations[k].column(2).into_owned();
        if let Some(c) = b.coordinate {
            out[c] = match b.joint {
                JointKind::Revolute => z.dot(&data.moment[k]),
                JointKind::Prismatic => z.dot(&data.force[k]),
                JointKind::Fixed => 0.0,
            };
        }
        if let Some(a) = b.parent {
            let fk = data.force[k];
            let arm = data.positions[k] - data.positions[a];
            data.force[a] += fk;
            let mk = data.moment[k] + arm.cross(&fk);
            data.moment[a] += mk;
        }
    }
}

/// `c(q, q̇)` (gravity, centrifugal and Coriolis terms) of the bodies of `set` into
/// `data.tau`. Needs [`crate::kinematics::update`] at `(q, q̇)`.
pub fn bias_forces(model: &Model, data: &mut Data, set: InertiaSet, qd: &[f64]) {
    let mut out = core::mem::take(&mut data.tau);
    rnea(model, data, set, qd, None, true, &mut out);
    data.tau = out;
}

/// Copies the `idx × idx` block of `src` into `dst`.
pub(crate) fn sub_block(src: &DMatrix<f64>, idx: &[usize], dst: &mut DMatrix<f64>) {
    for (i, &a) in idx.iter().enumerate() {
        for (j, &b) in idx.iter().enumerate() {
            dst[(i, j)] = src[(a, b)];
        }
    }
}

/// Copies the `idx` entries of `src` into `dst`.
pub(crate) fn sub_vector(src: &DVector<f64>, idx: &[usize], dst: &mut DVector<f64>) {
    for (i, &a) in idx.iter().enumerate() {
        dst[i] = src[a];
    }
}
