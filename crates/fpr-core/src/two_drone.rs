//! Closed-form kinematics of the two-drone (Biglide-like) robot of §3.2:
//! chain D1 –① B1 –② B2 –③ D2 with three parallel revolute joints,
//! `q = [y, x, z, ψ, θ, φ, q_2, q_3, φ_1]`, rotations `R = R_z(ψ)R_y(θ)R_x(φ)` (E3.16).
//!
//! The drone frames `F_1`, `F_2` of the thesis have their origins on the joints
//! `O_1`, `O_3`, `x_i` along the joint axis and `y_i` towards the drone centre `D_i`;
//! constraints E3.17: `ψ_1 = ψ_2 = ψ`, `θ_1 = θ_2 = θ`, `φ_2 = φ + q_2 + q_3`.

use crate::data::Data;
use crate::description::JointKind;
use crate::fmath::{atan2, sin_cos, sqrt};
use crate::kinematics::point_jacobian;
use crate::linalg::{cholesky, cholesky_solve_vec};
use crate::model::Model;
use crate::rotation::zyx;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Arm lengths of the robot, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// `ℓ_1 = |O_1 O_2|` (arm B1), m.
    pub l1: f64,
    /// `ℓ_2 = |O_2 O_3|` (arm B2), m.
    pub l2: f64,
}

impl Geometry {
    /// Reads `ℓ_1`, `ℓ_2` from a model: the DHKK `d` of the bodies moved by the
    /// coordinates named `q2` and `q3` (T3.3). `None` if the model has no such joints.
    pub fn from_model(model: &Model) -> Option<Self> {
        let d_of = |name: &str| {
            let c = model.coordinate_index(name)?;
            model
                .bodies
                .iter()
                .find(|b| b.coordinate == Some(c) && b.joint == JointKind::Revolute)
                .map(|b| b.dhkk[3])
        };
        Some(Self {
            l1: d_of("q2")?,
            l2: d_of("q3")?,
        })
    }
}

/// Assembly mode (sign of `q_2`; the two solutions of E3.20).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AssemblyMode {
    /// `q_2 > 0`.
    Positive,
    /// `q_2 < 0`.
    Negative,
}

/// Measured drone poses: joint points and `F_1`, `F_2` angles (ZYX, E3.16).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DronePoses {
    /// `O_1` (joint ①) in `F_o`, m.
    pub r1: Vector3<f64>,
    /// `[ψ_1, θ_1, φ_1]` of `F_1`, rad.
    pub angles1: Vector3<f64>,
    /// `O_3` (joint ③) in `F_o`, m.
    pub r2: Vector3<f64>,
    /// `φ_2` of `F_2`, rad (`ψ_2`, `θ_2` equal `ψ_1`, `θ_1` by E3.17).
    pub phi2: f64,
}

/// Why the geometric model has no solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GeometryError {
    /// `|O_1 O_3|` (projected on the plane `P_p`) is outside `[|ℓ_1 − ℓ_2|, ℓ_1 + ℓ_2]`:
    /// the circles of E3.20 do not intersect (`Δ < 0`). Holds the distance, m.
    Unreachable(f64),
    /// A pose component is not finite.
    NonFinite,
}

impl core::fmt::Display for GeometryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Unreachable(d) => write!(
                f,
                "drones {d} m apart (in the robot plane): no assembly reaches that"
            ),
            Self::NonFinite => f.write_str("drone pose is not finite"),
        }
    }
}

impl core::error::Error for GeometryError {}

fn wrap(a: f64) -> f64 {
    atan2(sin_cos(a).0, sin_cos(a).1)
}

/// Direct geometric model (E3.18–E3.22): `q = [y, x, z, ψ, θ, φ, q_2, q_3, φ_1]`
/// from the drone poses, in the requested assembly mode.
///
/// `O_2` is the intersection of the circles `(O_1, ℓ_1)` and `(O_3, ℓ_2)` in the plane
/// `P_p`. We solve it in the symmetric form `O_1O_2 = (a/δ²) δ ± h δ^⊥` rather than
/// E3.20's, which divides by `δ_y` and fails when the drones are vertically aligned;
/// both give the same points (E3.20 also misprints `D = (−B ± √Δ)/(2A)`).
/// At `δ = 0` or `h = 0` (arms aligned, `q_2 = kπ`, the parallel singularity) the two
/// modes coincide.
pub fn geometric_model(
    g: &Geometry,
    poses: &DronePoses,
    mode: AssemblyMode,
) -> Result<[f64; 9], GeometryError> {
    let finite = poses
        .r1
        .iter()
        .chain(poses.r2.iter())
        .chain(poses.angles1.iter())
        .all(|x| x.is_finite());
    if !finite || !poses.phi2.is_finite() {
        return Err(GeometryError::NonFinite);
    }
    let (psi, theta, phi1) = (poses.angles1[0], poses.angles1[1], poses.angles1[2]);
    let rp: Matrix3<f64> = zyx(psi, theta, 0.0); // E3.18
    let p = rp.transpose() * (poses.r2 - poses.r1); // E3.19
    let (dy, dz) = (p[1], p[2]);
    let dd = dy * dy + dz * dz;
    let dist = sqrt(dd);
    let tol = 1e-12 * (g.l1 + g.l2);
    if dist > g.l1 + g.l2 + tol || dist < (g.l1 - g.l2).abs() - tol || dd == 0.0 {
        return Err(GeometryError::Unreachable(dist));
    }
    let a = (g.l1 * g.l1 - g.l2 * g.l2 + dd) / 2.0;
    let h = sqrt((g.l1 * g.l1 - a * a / dd).max(0.0));
    let (ey, ez) = (dy / dist, dz / dist);
    let base = (a / dist, 0.0);
    let mut best = None;
    for s in [1.0, -1.0] {
        let y2 = base.0 * ey - s * h * ez;
        let z2 = base.0 * ez + s * h * ey;
        let phi = atan2(z2, y2); // E3.21
        let q2 = wrap(atan2(dz - z2, dy - y2) - phi);
        let ok = match mode {
            AssemblyMode::Positive => q2 >= 0.0,
            AssemblyMode::Negative => q2 <= 0.0,
        };
        if ok && best.is_none() {
            best = Some((phi, q2));
        }
    }
    let (phi, q2) = best.unwrap_or((atan2(dz, dy), 0.0));
    let q3 = wrap(poses.phi2 - phi - q2); // E3.22
    Ok([
        poses.r1[1],
        poses.r1[0],
        poses.r1[2],
        psi,
        theta,
        phi,
        q2,
        q3,
        phi1,
    ])
}

/// Joint frame `F_i` of a drone chain root body (T3.3 frames permuted): origin the
/// DHKK origin (on the joint), `x_i = z_k` (joint axis), `y_i = x_k`, `z_i = y_k`.
/// Returns `(⁰R_i, ⁰O_i)`. Needs forward kinematics.
pub fn joint_frame(data: &Data, body: usize) -> (Matrix3<f64>, Vector3<f64>) {
    let r = data.rotations[body];
    (
        Matrix3::from_columns(&[r.column(2), r.column(0), r.column(1)]),
        data.positions[body],
    )
}

/// Writes the `6 × n_q` Jacobian of the twist of joint frame `F_i` (of `body`),
/// expressed in `F_i` at its origin (E3.23), into `out`. Needs forward kinematics.
pub fn joint_frame_jacobian(model: &Model, data: &Data, body: usize, out: &mut DMatrix<f64>) {
    let (r, o) = joint_frame(data, body);
    point_jacobian(model, data, body, &o, out);
    for c in 0..out.ncols() {
        let l = r.transpose() * Vector3::new(out[(0, c)], out[(1, c)], out[(2, c)]);
        let a = r.transpose() * Vector3::new(out[(3, c)], out[(4, c)], out[(5, c)]);
        for k in 0..3 {
            out[(k, c)] = l[k];
            out[(3 + k, c)] = a[k];
        }
    }
}

/// Joint rates from the drone twists (E3.24–E3.25): `q̇ = J⁺ [¹t_1; ²t_2]` with
/// `J⁺ = (JᵀJ)⁻¹Jᵀ`, `J` stacking [`joint_frame_jacobian`] of `bodies` (the chain root
/// bodies of the drones) and `twists` their measured twists `[v; ω]` in `F_i` (6 each).
/// Returns `None` at a singularity (`JᵀJ` not positive definite) or on a size mismatch.
/// Allocates (estimation helper).
pub fn joint_rates(
    model: &Model,
    data: &Data,
    bodies: &[usize],
    twists: &[f64],
) -> Option<DVector<f64>> {
    let nq = model.nq();
    if twists.len() != 6 * bodies.len() {
        return None;
    }
    let mut j = DMatrix::zeros(6 * bodies.len(), nq);
    let mut blk = DMatrix::zeros(6, nq);
    for (i, &b) in bodies.iter().enumerate() {
        joint_frame_jacobian(model, data, b, &mut blk);
        j.view_mut((6 * i, 0), (6, nq)).copy_from(&blk);
    }
    let jtj = j.transpose() * &j;
    let mut l = DMatrix::zeros(nq, nq);
    cholesky(&jtj, &mut l).ok()?;
    let mut x = j.transpose() * DVector::from_column_slice(twists);
    cholesky_solve_vec(&l, &mut x);
    Some(x)
}
