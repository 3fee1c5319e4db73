//! Rotor speeds from a thrust and moments (E1.5) with saturation to the rotor
//! limits.
//!
//! Priorities when the request is not feasible, documented and flagged:
//! 1. **total thrust** is kept (clamped only to `[4 k_t ω_min², 4 k_t ω_max²]`);
//! 2. then the **roll/pitch moments** `m_x, m_y` are kept as far as possible, scaled
//!    together (their direction, i.e. the tilt axis, is preserved);
//! 3. the **yaw moment** `m_z` gets what is left (scaled down, sign preserved).
//!
//! Each step takes the largest scale in `[0, 1]` that keeps every `ω_j²` in
//! `[ω_min², ω_max²]`; the allocation is linear in each scale, so the scales are
//! computed exactly rotor by rotor.

use crate::allocation::omega_squared;
use crate::fmath::sqrt;
use crate::model::Rotors;
use nalgebra::{Vector3, Vector4};

/// Rotor speeds and what saturation did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RotorCommand {
    /// Rotor speeds `ω_1..ω_4`, rad/s, within the rotor limits.
    pub omega: [f64; 4],
    /// Thrust actually produced `k_t Σ ω²`, N.
    pub thrust: f64,
    /// Moments actually produced `[m_x, m_y, m_z]` at `D` in `F_d`, N·m.
    pub moment: [f64; 3],
    /// The requested thrust was outside the feasible range and was clamped.
    pub thrust_clamped: bool,
    /// Scale applied to `(m_x, m_y)` (1 = as requested).
    pub tilt_scale: f64,
    /// Scale applied to `m_z` (1 = as requested).
    pub yaw_scale: f64,
}

impl RotorCommand {
    /// Every rotor at its idle speed `ω_min` (the command before any valid tick).
    pub fn idle(rotors: &Rotors) -> Self {
        let p = &rotors.params;
        Self {
            omega: [p.speed_min; 4],
            thrust: 4.0 * p.k_t * p.speed_min * p.speed_min,
            tilt_scale: 1.0,
            yaw_scale: 1.0,
            ..Default::default()
        }
    }

    /// Whether any limit was active.
    pub fn saturated(&self) -> bool {
        self.thrust_clamped || self.tilt_scale < 1.0 || self.yaw_scale < 1.0
    }
}

/// Largest `λ ∈ [0, 1]` with `lo ≤ base + λ d ≤ hi` component-wise (`base` feasible).
fn max_scale(base: &Vector4<f64>, d: &Vector4<f64>, lo: f64, hi: f64) -> f64 {
    let mut lam: f64 = 1.0;
    for j in 0..4 {
        if d[j] > 0.0 {
            lam = lam.min(((hi - base[j]) / d[j]).max(0.0));
        } else if d[j] < 0.0 {
            lam = lam.min(((lo - base[j]) / d[j]).max(0.0));
        }
    }
    lam
}

/// Rotor speeds realising thrust `f_z` (N, along `z_d`) and moments `m` (N·m, at `D`,
/// in `F_d`) as closely as the rotor limits allow (priorities in the module docs).
/// Non-finite requests give the idle command `ω_min` on every rotor with both scales 0.
pub fn rotor_speeds(rotors: &Rotors, f_z: f64, m: &Vector3<f64>) -> RotorCommand {
    let p = &rotors.params;
    let (lo, hi) = (p.speed_min * p.speed_min, p.speed_max * p.speed_max);
    let (f_min, f_max) = (4.0 * p.k_t * lo, 4.0 * p.k_t * hi);
    if !(f_z.is_finite() && m.iter().all(|x| x.is_finite())) {
        let omega = [p.speed_min; 4];
        return RotorCommand {
            omega,
            thrust: f_min,
            moment: [0.0; 3],
            thrust_clamped: true,
            tilt_scale: 0.0,
            yaw_scale: 0.0,
        };
    }
    let f = f_z.clamp(f_min, f_max);
    let base = omega_squared(rotors, f, &Vector3::zeros());
    let d_tilt = omega_squared(rotors, 0.0, &Vector3::new(m[0], m[1], 0.0));
    let tilt = max_scale(&base, &d_tilt, lo, hi);
    let mid = base + d_tilt * tilt;
    let d_yaw = omega_squared(rotors, 0.0, &Vector3::new(0.0, 0.0, m[2]));
    let yaw = max_scale(&mid, &d_yaw, lo, hi);
    let om2 = mid + d_yaw * yaw;
    let mut omega = [0.0; 4];
    for j in 0..4 {
        omega[j] = sqrt(om2[j].clamp(lo, hi));
    }
    RotorCommand {
        omega,
        thrust: f,
        moment: [m[0] * tilt, m[1] * tilt, m[2] * yaw],
        thrust_clamped: f != f_z,
        tilt_scale: tilt,
        yaw_scale: yaw,
    }
}
