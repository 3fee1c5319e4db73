//! Rigid-body dynamics of the DHKK tree: `M(q)` by the composite-rigid-body
//! algorithm (CRBA: R. Featherstone, *Rigid Body Dynamics Algorithms*, Springer 2008,
//! ch. 6) and generalized forces `τ` by recursive Newton–Euler (RNEA: same book,
//! ch. 5), in `F_o` (the thesis used SYMORO+'s recursive Newton–Euler; annex A.2
//! gives the Lagrange form `M q̈ + c = τ` these algorithms evaluate).
//!
//! Both work in the world frame `F_o` and need [`crate::kinematics::update`]
//! (or at least forward kinematics for [`mass_matrix`]) first.

use crate::data::Data;
use crate::description::JointKind;
use crate::model::{InertiaSet, Model};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector6};

/// World-frame first moments and inertias (about each body origin) of `set`,
/// cached per forward-kinematics call.
fn world_inertias(model: &Model, data: &mut Data, set: InertiaSet) {
    if data.inertia_cache == Some((data.generation, set)) {
        return;
    }
    for (k, bi) in model.inertias(set).iter().enumerate() {
        if bi.mass > 0.0 {
            let r = data.rotations[k];
            data.world_ms[k] = r * bi.ms;
            data.world_inertia[k] = r * bi.i_o * r.transpose();
        } else {
            data.world_ms[k] = Vector3::zeros();
            data.world_inertia[k] = Matrix3::zeros();
        }
    }
    data.inertia_cache = Some((data.generation, set));
}

/// Composite inertia about the world origin: mass `m`, first moment `h = m c` and
/// rotational inertia `I_O` (the spatial inertia `[[I_O, [h]×], [[h]×ᵀ, m]]` in 13 numbers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Composite {
    pub(crate) mass: f64,
    pub(crate) h: Vector3<f64>,
    pub(crate) i_o: Matrix3<f64>,
}

impl Composite {
    pub(crate) const ZERO: Self = Self {
        mass: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        i_o: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// Spatial force (momentum) `[I_O ω + h × v; m v − h × ω]` of motion `s = [ω; v]`.
    #[inline]
    fn apply(&self, s: &Vector6<f64>) -> Vector6<f64> {
        let w = Vector3::new(s[0], s[1], s[2]);
        let v = Vector3::new(s[3], s[4], s[5]);
        let n = self.i_o * w + self.h.cross(&v);
        let f = v * self.mass - self.h.cross(&w);
        Vector6::new(n[0], n[1], n[2], f[0], f[1], f[2])
    }
}

/// Generalized inertia matrix `M(q)` (`n_q × n_q`) of the bodies of `set`, into
/// `data.mass_matrix` (CRBA, Featherstone 2008, §6.2). Needs forward kinematics at `q`.
pub fn mass_matrix(model: &Model, data: &mut Data, set: InertiaSet) {
    world_inertias(model, data, set);
    let inertias = model.inertias(set);
    let nb = model.bodies.len();
    for k in 0..nb {
        let mass = inertias[k].mass;
        if mass <= 0.0 {
            data.composite[k] = Composite::ZERO;
            continue;
        }
        let p = data.positions[k];
        let ms = data.world_ms[k];
        let h = p * mass + ms;
        // I_O = I_B + m([c−p]×² − [c]×²) with m(c−p) = ms, m c = h (Huygens twice);
        // [a]×² = a aᵀ − |a|² 1.
        let i_o = data.world_inertia[k]
            + (ms * ms.transpose() - h * h.transpose()) / mass
            + Matrix3::identity() * ((h.norm_squared() - ms.norm_squared()) / mass);
        data.composite[k] = Composite { mass, h, i_o };
    }
    for k in (0..nb).rev() {
        if let Some(a) = model.bodies[k].parent {
            let ck = data.composite[k];
            let ca = &mut data.composite[a];
            ca.mass += ck.mass;
            ca.h += ck.h;
            ca.i_o += ck.i_o;
        }
    }
    data.mass_matrix.as_mut_slice().fill(0.0);
    for k in 0..nb {
        let Some(ck) = model.bodies[k].coordinate else { continue };
        let f = data.composite[k].apply(&data.subspace[k]);
        for &j in model.chain(k) {
            let Some(cj) = model.bodies[j].coordinate else { continue };
            let v = data.subspace[j].dot(&f);
            data.mass_matrix[(cj, ck)] = v;
            data.mass_matrix[(ck, cj)] = v;
        }
    }
}

/// Recursive Newton–Euler (RNEA, Featherstone 2008, §5.3): generalized forces `τ = M(q) q̈ + c(q, q̇)` of the bodies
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
    world_inertias(model, data, set);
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
        let mass = inertias[k].mass;
        if mass > 0.0 {
            let w = data.omega[k];
            let ms = data.world_ms[k];
            let iw = data.world_inertia[k];
            data.force[k] = acc * mass + dw.cross(&ms) + w.cross(&w.cross(&ms));
            data.moment[k] = iw * dw + w.cross(&(iw * w)) + ms.cross(&acc);
        } else {
            data.force[k] = Vector3::zeros();
            data.moment[k] = Vector3::zeros();
        }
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
