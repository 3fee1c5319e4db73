//! Rotation matrices and angle conventions of the thesis.
//!
//! * Chapter 2 (three-drone robot, spherical drones): Bryant angles
//!   `η = [φ, θ, ψ]`, `R = R_x(φ) R_y(θ) R_z(ψ)` (E2.1–E2.2), body angular
//!   velocity `ᶦω = T(η) η̇` with `T` of E2.20.
//! * §3.2 (two-drone robot): `R = R_z(ψ) R_y(θ) R_x(φ)` (E3.16).
//!
//! All rotations map vectors of the rotated frame to the reference frame:
//! `ᵒv = R ⁱv`.

use crate::fmath::{asin, atan2, sin_cos};
use nalgebra::{Matrix3, Vector3};

/// Elementary rotation about `x` by `a` radians.
pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos(a);
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}
/// Elementary rotation about `y` by `a` radians.
pub fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos(a);
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}
/// Elementary rotation about `z` by `a` radians.
pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos(a);
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Bryant angles (chapter 2): `R = R_x(φ) R_y(θ) R_z(ψ)` for `η = [φ, θ, ψ]` (E2.2).
pub fn bryant_xyz(eta: &Vector3<f64>) -> Matrix3<f64> {
    let (sf, cf) = sin_cos(eta[0]);
    let (st, ct) = sin_cos(eta[1]);
    let (sp, cp) = sin_cos(eta[2]);
    Matrix3::new(
        ct * cp,
        -ct * sp,
        st,
        cf * sp + cp * sf * st,
        cf * cp - sf * st * sp,
        -ct * sf,
        sf * sp - cf * cp * st,
        cp * sf + cf * st * sp,
        cf * ct,
    )
}

/// Inverse of [`bryant_xyz`]: `η = [φ, θ, ψ]` with `θ ∈ [−π/2, π/2]`.
/// Singular (representation singularity) at `θ = ±π/2`.
pub fn bryant_xyz_angles(r: &Matrix3<f64>) -> Vector3<f64> {
    // R[0,2] = sθ, R[1,2] = −sφ cθ, R[2,2] = cφ cθ, R[0,0] = cθ cψ, R[0,1] = −cθ sψ.
    let theta = asin(r[(0, 2)]);
    let phi = atan2(-r[(1, 2)], r[(2, 2)]);
    let psi = atan2(-r[(0, 1)], r[(0, 0)]);
    Vector3::new(phi, theta, psi)
}

/// `T(η)` of E2.20 for Bryant angles: body angular velocity `ᶦω = T(η) η̇`.
pub fn bryant_t(eta: &Vector3<f64>) -> Matrix3<f64> {
    let (st, ct) = sin_cos(eta[1]);
    let (sp, cp) = sin_cos(eta[2]);
    Matrix3::new(ct * cp, sp, 0.0, -ct * sp, cp, 0.0, st, 0.0, 1.0)
}

/// Time derivative `Ṫ(η, η̇)` of [`bryant_t`].
pub fn bryant_t_dot(eta: &Vector3<f64>, eta_dot: &Vector3<f64>) -> Matrix3<f64> {
    let (st, ct) = sin_cos(eta[1]);
    let (sp, cp) = sin_cos(eta[2]);
    let (td, pd) = (eta_dot[1], eta_dot[2]);
    Matrix3::new(
        -st * td * cp - ct * sp * pd,
        cp * pd,
        0.0,
        st * td * sp - ct * cp * pd,
        -sp * pd,
        0.0,
        ct * td,
        0.0,
        0.0,
    )
}

/// §3.2 convention: `R = R_z(ψ) R_y(θ) R_x(φ)` for angles given as `[ψ, θ, φ]` (E3.16).
pub fn zyx(psi: f64, theta: f64, phi: f64) -> Matrix3<f64> {
    rot_z(psi) * rot_y(theta) * rot_x(phi)
}

/// Inverse of [`zyx`]: `[ψ, θ, φ]` with `θ ∈ [−π/2, π/2]` (singular at `θ = ±π/2`).
pub fn zyx_angles(r: &Matrix3<f64>) -> Vector3<f64> {
    // R[2,0] = −sθ, R[2,1] = cθ sφ, R[2,2] = cθ cφ, R[1,0] = cθ sψ, R[0,0] = cθ cψ.
    let theta = asin(-r[(2, 0)]);
    let phi = atan2(r[(2, 1)], r[(2, 2)]);
    let psi = atan2(r[(1, 0)], r[(0, 0)]);
    Vector3::new(psi, theta, phi)
}

/// Skew-symmetric matrix `[v]×` such that `[v]× u = v × u`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn e2_2_closed_form_is_the_product_of_elementary_rotations() {
        let eta = Vector3::new(0.7, -1.1, 2.3);
        let prod = rot_x(eta[0]) * rot_y(eta[1]) * rot_z(eta[2]);
        assert!((bryant_xyz(&eta) - prod).norm() < 1e-15);
    }

    #[test]
    fn e2_2_third_column_matches_e2_25() {
        let eta = Vector3::new(0.3, -0.2, 1.1);
        let r = bryant_xyz(&eta);
        let (sf, cf) = sin_cos(eta[0]);
        let (st, ct) = sin_cos(eta[1]);
        assert!((r[(0, 2)] - st).abs() < 1e-15);
        assert!((r[(1, 2)] + sf * ct).abs() < 1e-15);
        assert!((r[(2, 2)] - cf * ct).abs() < 1e-15);
        let back = bryant_xyz_angles(&r);
        assert!((back - eta).norm() < 1e-12);
        let z = zyx(0.4, -0.3, 2.0);
        let a = zyx_angles(&z);
        assert!((a - Vector3::new(0.4, -0.3, 2.0)).norm() < 1e-12);
    }

    #[test]
    fn t_matrix_gives_body_angular_velocity() {
        // ᶦω from finite differences of R: [ω]× ≈ Rᵀ Ṙ.
        let eta = Vector3::new(0.3, -0.5, 0.8);
        let rate = Vector3::new(0.7, -1.3, 0.4);
        let h = 1e-6;
        let rp = bryant_xyz(&(eta + rate * h));
        let rm = bryant_xyz(&(eta - rate * h));
        let r = bryant_xyz(&eta);
        let w = r.transpose() * (rp - rm) / (2.0 * h);
        let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
        assert!((omega - bryant_t(&eta) * rate).norm() < 1e-8);
        // Ṫ against finite differences of T.
        let td = (bryant_t(&(eta + rate * h)) - bryant_t(&(eta - rate * h))) / (2.0 * h);
        assert!((td - bryant_t_dot(&eta, &rate)).norm() < 1e-8);
    }
}
