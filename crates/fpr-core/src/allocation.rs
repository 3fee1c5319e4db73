//! Quadrotor wrench allocation (E1.3–E1.5, E2.23, E3.49).
//!
//! `ᵈw = [f; m] = Q Ω` with `Ω = [ω_1², …, ω_4²]` (rad²/s²), wrench at the rotor-cross
//! centre `D` in the rotor frame `F_d`. Rows 1–2 of `Q` are zero (no lateral thrust).

use crate::model::Rotors;
use crate::rotation::skew;
use nalgebra::{Matrix3, Matrix6x4, Vector3, Vector4, Vector6};

/// Wrench `[f; m]` (N, N·m; at `D`, in `F_d`) produced by squared rotor speeds `omega_sq`.
pub fn wrench(rotors: &Rotors, omega_sq: &Vector4<f64>) -> Vector6<f64> {
    rotors.allocation * omega_sq
}

/// Squared rotor speeds realising thrust `f_z` (N, along `z_d`) and moments `m`
/// (N·m, at `D`, in `F_d`): `Ω = Q_r⁻¹ [f_z; m]` (E1.5). Entries may be negative
/// when the request is not feasible; saturation belongs to the controller.
pub fn omega_squared(rotors: &Rotors, f_z: f64, m: &Vector3<f64>) -> Vector4<f64> {
    rotors.allocation_inverse * Vector4::new(f_z, m[0], m[1], m[2])
}

/// `Q` expressed in another frame `F` (E3.49's `Q_i` at the joint frames): `rotation`
/// has the axes of `F_d` as columns expressed in `F`, `origin` is `D` in `F` (m).
/// Force `R f`, moment about `F`'s origin `R m + D × R f`.
pub fn wrench_map_at(rotors: &Rotors, rotation: &Matrix3<f64>, origin: &Vector3<f64>) -> Matrix6x4<f64> {
    let q = &rotors.allocation;
    let mut out = Matrix6x4::zeros();
    let s = skew(origin);
    for j in 0..4 {
        let f = rotation * q.fixed_view::<3, 1>(0, j);
        let m = rotation * q.fixed_view::<3, 1>(3, j) + s * f;
        out.fixed_view_mut::<3, 1>(0, j).copy_from(&f);
        out.fixed_view_mut::<3, 1>(3, j).copy_from(&m);
    }
    out
}
