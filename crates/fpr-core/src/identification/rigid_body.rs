//! Newton–Euler equations of one rigid body about its frame origin, linear in
//! Khalil's standard parameters (Khalil & Dombre 2002, §9.3 and ch. 12; thesis E4.2–E4.3).
//!
//! Frame: a body frame `F_b` of origin `O` (not necessarily the centre of mass `G`).
//! Everything is expressed in `F_b`: `a` is the acceleration of `O` **minus gravity**
//! (`a = ᵇR_o (ᵒξ̈_O − ᵒg)`, the specific force an accelerometer at `O` would read),
//! `ω`, `ω̇` the body's angular velocity and acceleration. With `ms = m·OG` and `I_O`
//! the inertia about `O`, the wrench the rest of the world must apply to the body,
//! force `f` and moment `n` about `O`, is (derivation: `ξ̈_G = ξ̈_O + ω̇ × OG + ω × (ω × OG)`,
//! `f = m(ξ̈_G − g)`, `n_O = I_G ω̇ + ω × I_G ω + OG × f` and Huygens `I_O = I_G − m[OG]×²`):
//!
//! * `f = m a + ω̇ × ms + ω × (ω × ms)` (E4.2, gravity moved into `a`),
//! * `n = I_O ω̇ + ω × (I_O ω) + ms × a` (E4.3; the thesis prints `ms × ᵈξ_d` where it
//!   means the acceleration `ms × ᵈξ̈`).
//!
//! Both are linear in the ten standard parameters, in Khalil's order
//! [`STANDARD_PARAMETERS`] = `[XX, XY, XZ, YY, YZ, ZZ, MX, MY, MZ, M]`:
//! `[f; n] = Y(a, ω, ω̇) χ_b`, `Y` of size 6 × 10.

use nalgebra::{Matrix3, SMatrix, Vector3};

/// Number of standard parameters of one body.
pub const N_STANDARD: usize = 10;

/// Names of the standard parameters of a body, in the order used by every regressor
/// of this module (Khalil & Dombre's order): inertia about the frame origin
/// `XX, XY, XZ, YY, YZ, ZZ` (kg·m²), first moments `MX, MY, MZ = m·OG` (kg·m), mass `M` (kg).
pub const STANDARD_PARAMETERS: [&str; N_STANDARD] = ["XX", "XY", "XZ", "YY", "YZ", "ZZ", "MX", "MY", "MZ", "M"];

/// The 6 × 10 body regressor `Y`: rows `[f_x, f_y, f_z, n_x, n_y, n_z]` (N, N·m, body
/// frame, moment about the frame origin), columns [`STANDARD_PARAMETERS`].
pub type BodyRegressor = SMatrix<f64, 6, N_STANDARD>;

/// Unit inertia tensor of standard parameter `k` (0..6 = XX, XY, XZ, YY, YZ, ZZ).
#[inline]
fn unit_inertia(k: usize) -> Matrix3<f64> {
    let mut e = Matrix3::zeros();
    let (i, j) = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)][k];
    e[(i, j)] = 1.0;
    e[(j, i)] = 1.0;
    e
}

/// Fills `y` with `Y(a, ω, ω̇)` (see the module documentation). `a`: acceleration of
/// the origin minus gravity, m/s²; `w`: angular velocity, rad/s; `dw`: angular
/// acceleration, rad/s²; all in the body frame. No allocation.
pub fn body_regressor_into(a: &Vector3<f64>, w: &Vector3<f64>, dw: &Vector3<f64>, y: &mut BodyRegressor) {
    y.fill(0.0);
    for k in 0..6 {
        let e = unit_inertia(k);
        let n = e * dw + w.cross(&(e * w));
        y.fixed_view_mut::<3, 1>(3, k).copy_from(&n);
    }
    for i in 0..3 {
        let mut s = Vector3::zeros();
        s[i] = 1.0;
        let f = dw.cross(&s) + w.cross(&w.cross(&s));
        let n = s.cross(a);
        y.fixed_view_mut::<3, 1>(0, 6 + i).copy_from(&f);
        y.fixed_view_mut::<3, 1>(3, 6 + i).copy_from(&n);
    }
    y.fixed_view_mut::<3, 1>(0, 9).copy_from(a);
}

/// `Y(a, ω, ω̇)` by value; see [`body_regressor_into`].
pub fn body_regressor(a: &Vector3<f64>, w: &Vector3<f64>, dw: &Vector3<f64>) -> BodyRegressor {
    let mut y = BodyRegressor::zeros();
    body_regressor_into(a, w, dw, &mut y);
    y
}

/// Standard parameters `[XX, XY, XZ, YY, YZ, ZZ, MX, MY, MZ, M]` of a
/// [`crate::spatial::BodyInertia`] (inertia about the origin, body frame).
pub fn standard_parameters(b: &crate::spatial::BodyInertia) -> [f64; N_STANDARD] {
    let i = &b.i_o;
    [
        i[(0, 0)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 1)],
        i[(1, 2)],
        i[(2, 2)],
        b.ms[0],
        b.ms[1],
        b.ms[2],
        b.mass,
    ]
}

/// Pseudo-inertia matrix of a body (Wensing, Kim & Slotine 2017), from its standard
/// parameters `[XX, XY, XZ, YY, YZ, ZZ, MX, MY, MZ, M]` about the frame origin:
/// `J = [[Σ, h], [hᵀ, m]]` with `Σ = ½ tr(I_O) 1 − I_O` (the second moments `∫ r rᵀ dm`),
/// `h = ms`. A parameter set is physically consistent (a non-negative mass density can
/// realise it) iff `J ⪰ 0`; this implies `m ≥ 0`, `I_G ⪰ 0` and the triangle inequalities
/// of the principal moments. The LMI of the physically consistent estimator (issue 12 §2).
pub fn pseudo_inertia(p: &[f64; N_STANDARD]) -> nalgebra::Matrix4<f64> {
    let [xx, xy, xz, yy, yz, zz, mx, my, mz, m] = *p;
    let io = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    let sigma = Matrix3::identity() * (0.5 * io.trace()) - io;
    let mut j = nalgebra::Matrix4::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&sigma);
    let h = Vector3::new(mx, my, mz);
    j.fixed_view_mut::<3, 1>(0, 3).copy_from(&h);
    j.fixed_view_mut::<1, 3>(3, 0).copy_from(&h.transpose());
    j[(3, 3)] = m;
    j
}

/// Smallest eigenvalue of [`pseudo_inertia`]: `≥ 0` iff the parameters are physically
/// consistent (kg·m² for bodies of size ~1 m; compare with a tolerance scaled to the body).
pub fn consistency_margin(p: &[f64; N_STANDARD]) -> f64 {
    let e = pseudo_inertia(p).symmetric_eigen().eigenvalues;
    e.iter().cloned().fold(f64::INFINITY, f64::min)
}
