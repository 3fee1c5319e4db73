//! Closed-form kinematics of the two-drone (Biglide-like) robot of §3.2:
//! chain D1 –① B1 –② B2 –③ D2 with three parallel revolute joints,
//! `q = [y, x, z, ψ, θ, φ, q_2, q_3, φ_1]`, rotations `R = R_z(ψ)R_y(θ)R_x(φ)` (E3.16).
//!
//! The drone frames `F_1`, `F_2` of the thesis have their origins on the joints
//! `O_1`, `O_3`, `x_i` along the joint axis and `y_i` towards the drone centre `D_i`;
//! constraints E3.17: `ψ_1 = ψ_2 = ψ`, `θ_1 = θ_2 = θ`, `φ_2 = φ + q_2 + q_3`.

use crate::data::Data;
use crate::description::JointKind;
use crate::fmath::{atan2, sqrt, wrap_angle};
use crate::full_model::rotor_frame;
use crate::kinematics::point_jacobian;
use crate::linalg::{cholesky, cholesky_solve_vec};
use crate::model::{Attachment, Model};
use crate::rotation::{zyx, zyx_angles};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Names of the two-drone robot's reference coordinates `q_x = [y_1, z_1, y_2, z_2]`:
/// the joint points `O_1`, `O_3` in the robot plane (E3.58), m — the coordinates of
/// its trajectory files, of the two-drone controller and of the daemon's messages.
pub const Q_X: [&str; 4] = ["y1", "z1", "y2", "z2"];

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

/// Measured drone poses at the joints: `F_1` at `O_1` and drone 2's frame at `O_3`
/// (`F_2 R_y(q_4)` when drone 2 has the extra pivot of §3.2.6, else `F_2`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DronePoses {
    /// `O_1` (joint ①) in `F_o`, m.
    pub r1: Vector3<f64>,
    /// `⁰R` of `F_1`.
    pub rotation1: Matrix3<f64>,
    /// `O_3` (joint ③) in `F_o`, m.
    pub r2: Vector3<f64>,
    /// `⁰R` of `F_2 R_y(q_4)`.
    pub rotation2: Matrix3<f64>,
}

/// Output of [`geometric_model`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    /// `q = [y, x, z, ψ, θ, φ, q_2, q_3, φ_1]`.
    pub q: [f64; 9],
    /// Extra-pivot angle `q_4` of drone 2 (≈ 0 for robots without the pivot), rad.
    pub pivot: f64,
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
            Self::Unreachable(d) => write!(f, "drones {d} m apart (in the robot plane): no assembly reaches that"),
            Self::NonFinite => f.write_str("drone pose is not finite"),
        }
    }
}

impl core::error::Error for GeometryError {}

/// Direct geometric model (E3.18–E3.22): `q = [y, x, z, ψ, θ, φ, q_2, q_3, φ_1]` and
/// the pivot angle from the drone poses, in the requested assembly mode.
/// `ψ, θ, φ_1` are the ZYX angles of `F_1` (E3.16; E3.17 makes drone 2 share `ψ, θ`),
/// and `R_y(θ)ᵀR_z(ψ)ᵀ ⁰R_2 = R_x(φ_2) R_y(q_4)` gives `φ_2` and `q_4`.
///
/// `O_2` is the intersection of the circles `(O_1, ℓ_1)` and `(O_3, ℓ_2)` in the plane
/// `P_p`. We solve it in the symmetric form `O_1O_2 = (a/δ²) δ ± h δ^⊥` rather than
/// E3.20's, which divides by `δ_y` and fails when the drones are vertically aligned;
/// both give the same points (E3.20 also misprints `D = (−B ± √Δ)/(2A)`).
/// At `δ = 0` or `h = 0` (arms aligned, `q_2 = kπ`, the parallel singularity) the two
/// modes coincide.
pub fn geometric_model(g: &Geometry, poses: &DronePoses, mode: AssemblyMode) -> Result<Solution, GeometryError> {
    let finite = poses
        .r1
        .iter()
        .chain(poses.r2.iter())
        .chain(poses.rotation1.iter())
        .chain(poses.rotation2.iter())
        .all(|x| x.is_finite());
    if !finite {
        return Err(GeometryError::NonFinite);
    }
    let a1 = zyx_angles(&poses.rotation1);
    let (psi, theta, phi1) = (a1[0], a1[1], a1[2]);
    let rp: Matrix3<f64> = zyx(psi, theta, 0.0); // E3.18
    let n = rp.transpose() * poses.rotation2;
    let phi2 = atan2(n[(2, 1)], n[(1, 1)]);
    let pivot = atan2(n[(0, 2)], n[(0, 0)]);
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
    let along = a / dist;
    let mut best = None;
    for s in [1.0, -1.0] {
        let y2 = along * ey - s * h * ez;
        let z2 = along * ez + s * h * ey;
        let phi = atan2(z2, y2); // E3.21
        let q2 = wrap_angle(atan2(dz - z2, dy - y2) - phi);
        let ok = match mode {
            AssemblyMode::Positive => q2 >= 0.0,
            AssemblyMode::Negative => q2 <= 0.0,
        };
        if ok && best.is_none() {
            best = Some((phi, q2));
        }
    }
    let (phi, q2) = best.unwrap_or((atan2(dz, dy), 0.0));
    let q3 = wrap_angle(phi2 - phi - q2); // E3.22
    Ok(Solution {
        q: [poses.r1[1], poses.r1[0], poses.r1[2], psi, theta, phi, q2, q3, phi1],
        pivot,
    })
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

/// How the measured rotor frames `F_d1`, `F_d2` of a two-drone robot relate to the
/// thesis's joint frames `F_1`, `F_2` (read from the model at `q = 0`):
/// `R_{F_i} = R_{d,i} C_i` and `O_i = D_i + R_{d,i} o_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// Arm lengths.
    pub geometry: Geometry,
    /// `C_1`, `C_2`: joint-frame axes expressed in the rotor frame.
    pub c: [Matrix3<f64>; 2],
    /// `o_1`, `o_2`: joint origin in the rotor frame, m.
    pub o: [Vector3<f64>; 2],
}

impl Layout {
    /// Reads the layout from a two-drone model (two rigid drones, coordinates `q2`,
    /// `q3`). Drone 2 may carry the extra pivot of §3.2.6 about `y_2`; `C_2` is then taken
    /// at pivot angle 0. `None` if the model is not of this family.
    pub fn from_model(model: &Model) -> Option<Self> {
        let geometry = Geometry::from_model(model)?;
        if model.n_drones() != 2 {
            return None;
        }
        let mut data = Data::new(model);
        let q = alloc::vec![0.0; model.nq()];
        crate::kinematics::forward_kinematics(model, &mut data, &q).ok()?;
        let mut c = [Matrix3::identity(); 2];
        let mut o = [Vector3::zeros(); 2];
        for i in 0..2 {
            let Attachment::Rigid { root, .. } = model.drones[i].attachment else {
                return None;
            };
            let (rd, d) = rotor_frame(model, &data, i)?;
            let (rf, of) = joint_frame(&data, root);
            c[i] = rd.transpose() * rf;
            o[i] = rd.transpose() * (of - d);
        }
        Some(Self { geometry, c, o })
    }

    /// Drone poses for [`geometric_model`] from the measured rotor frames
    /// `(R_{d,i}, D_i)` of both drones (world frame; what motion capture gives).
    pub fn poses_from_rotor_frames(
        &self,
        r_d1: &Matrix3<f64>,
        d1: &Vector3<f64>,
        r_d2: &Matrix3<f64>,
        d2: &Vector3<f64>,
    ) -> DronePoses {
        DronePoses {
            r1: d1 + r_d1 * self.o[0],
            rotation1: r_d1 * self.c[0],
            r2: d2 + r_d2 * self.o[1],
            rotation2: r_d2 * self.c[1],
        }
    }
}

/// Joint rates from the drone twists (E3.24–E3.25): `q̇ = J⁺ t` with
/// `J⁺ = (JᵀJ)⁻¹Jᵀ`, `J` the rotor-frame Jacobian of the full model (twists `[v(D_i); ω_i]`
/// in `F_{d,i}`, 6 per drone, as measured) — the thesis writes the same relation at
/// the joint frames. Needs [`crate::full_model::evaluate`] (for `data.j`) at `q`.
/// Returns `None` at a singularity (`JᵀJ` not positive definite: `q_2 = kπ` or
/// `θ = ±π/2`) or on a size mismatch. Allocates (estimation helper).
pub fn joint_rates(model: &Model, data: &Data, twists: &[f64]) -> Option<DVector<f64>> {
    let nq = model.nq();
    if twists.len() != 6 * model.n_drones() || data.j.shape() != (6 * model.n_drones(), nq) {
        return None;
    }
    let j = &data.j;
    let jtj = j.transpose() * j;
    let mut l = DMatrix::zeros(nq, nq);
    cholesky(&jtj, &mut l).ok()?;
    let mut x = j.transpose() * DVector::from_column_slice(twists);
    cholesky_solve_vec(&l, &mut x);
    Some(x)
}
