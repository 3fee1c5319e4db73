//! Singularity measures: `det D` of the three-legged platform (§3.1.2,
//! E3.8–E3.9) and the singular values of `J_p` for any robot.

use crate::data::Data;
use crate::linalg::svd_jacobi;
use crate::model::{Attachment, Model};
use nalgebra::{DMatrix, DVector, Matrix4, Vector3};

/// `det D` (E3.8–E3.9) for a platform carried by three legs, each a revolute joint
/// followed by a spherical drone joint at `O_i`. Plane `P_i` passes through `O_i` and
/// contains the leg direction `R_i O_i` and the pivot axis `z` of the leg body;
/// `P_4` passes through `O_1, O_2, O_3`. Each plane row is `[n; −n·O]` with a *unit*
/// normal `n` (the thesis does not say how planes are scaled; unit normals make
/// `det D` dimension m and invariant under rigid motions of the robot).
/// Returns `None` unless the robot has exactly three spherical drones.
/// Needs forward kinematics.
pub fn platform_det_d(model: &Model, data: &Data) -> Option<f64> {
    if model.n_drones() != 3 || model.n_spherical() != 3 {
        return None;
    }
    let mut d = Matrix4::zeros();
    let mut o = [Vector3::zeros(); 3];
    for (i, dr) in model.drones.iter().enumerate() {
        if !matches!(dr.attachment, Attachment::Spherical { .. }) {
            return None;
        }
        let b = dr.joint_body;
        let oi = data.positions[b] + data.rotations[b] * dr.joint_point;
        let leg = oi - data.positions[b];
        let axis: Vector3<f64> = data.rotations[b].column(2).into_owned();
        let n = leg.cross(&axis).try_normalize(0.0)?;
        d.fixed_view_mut::<1, 3>(i, 0).copy_from(&n.transpose());
        d[(i, 3)] = -n.dot(&oi);
        o[i] = oi;
    }
    let n4 = (o[1] - o[0]).cross(&(o[2] - o[0])).try_normalize(0.0)?;
    d.fixed_view_mut::<1, 3>(3, 0).copy_from(&n4.transpose());
    d[(3, 3)] = -n4.dot(&o[0]);
    Some(d.determinant())
}

/// Preallocated workspace for [`jp_singular_values`].
#[derive(Debug, Clone)]
pub struct SvdWorkspace {
    /// Left factor (`rows × cols`).
    pub u: DMatrix<f64>,
    /// Singular values, descending.
    pub s: DVector<f64>,
    /// Right singular vectors (`cols × cols`); the last column spans the
    /// near-kernel direction `q̇_{p,s}` when `J_p` loses rank.
    pub v: DMatrix<f64>,
}

impl SvdWorkspace {
    /// Workspace for `J_p` of `model`.
    pub fn new(model: &Model) -> Self {
        let (m, n) = (model.n_force_rows(), model.np());
        Self {
            u: DMatrix::zeros(m, n),
            s: DVector::zeros(n),
            v: DMatrix::zeros(n, n),
        }
    }
}

/// Singular values of `J_p` (from the last decoupled evaluation) into `ws.s`
/// (descending) and the condition number `σ_max/σ_min` (∞ at rank loss).
pub fn jp_singular_values(data: &Data, ws: &mut SvdWorkspace) -> f64 {
    ws.u.copy_from(&data.j_p);
    if svd_jacobi(&mut ws.u, &mut ws.s, &mut ws.v).is_err() {
        return f64::INFINITY;
    }
    let n = ws.s.len();
    if n == 0 {
        return 1.0;
    }
    let (max, min) = (ws.s[0], ws.s[n - 1]);
    if min <= 0.0 { f64::INFINITY } else { max / min }
}
