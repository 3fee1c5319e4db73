//! Thrust and tilt angles that realise a desired world-frame force (E2.31–E2.32),
//! for drones whose orientation is given by Bryant angles `R = R_x(φ)R_y(θ)R_z(ψ)`
//! (third column `[sθ, −sφ cθ, cφ cθ]`, E2.25).

use crate::fmath::{asin, atan2, sqrt};

/// Thrust magnitude and tilt angles for one drone.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThrustDirection {
    /// `f_z = ‖ν_{J,i}‖`, N (≥ 0).
    pub thrust: f64,
    /// `φ^d = −atan2(ν_y, ν_z)`, rad.
    pub phi: f64,
    /// `θ^d = asin(ν_x / f_z)`, rad.
    pub theta: f64,
    /// The vertical component was below `min_vertical` and was raised to it (the
    /// solution is singular for a horizontal force and flips for a downward one).
    pub vertical_clamped: bool,
}

/// E2.32 for the force `[ν_x, ν_y, ν_z]` (N, world frame). `min_vertical` (N, > 0)
/// is the smallest vertical component accepted; below it the force is tilted back
/// to it (flagged). `ψ` is free and does not enter.
pub fn thrust_direction(nu: [f64; 3], min_vertical: f64) -> ThrustDirection {
    let [x, y, mut z] = nu;
    let clamped = !(z >= min_vertical);
    if clamped {
        z = min_vertical;
    }
    let f = sqrt(x * x + y * y + z * z);
    ThrustDirection {
        thrust: f,
        phi: -atan2(y, z),
        theta: asin(x / f),
        vertical_clamped: clamped,
    }
}

/// Thrust and angles of a drone of the two-drone robot (§3.2, frames
/// `R = R_z(ψ)R_y(θ)R_x(φ)` at `ψ = 0`, third column `[sθ cφ, −sφ, cθ cφ]`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanarThrust {
    /// Thrust magnitude along the rotor axis, N (≥ 0).
    pub thrust: f64,
    /// `f_z` along the frame's `z` axis (negative for a reversed frame), N.
    pub f_z: f64,
    /// `φ^d`, rad.
    pub phi: f64,
    /// `θ^d`, rad.
    pub theta: f64,
    /// The vertical component was raised to the minimum (flag).
    pub vertical_clamped: bool,
}

/// E3.69–E3.70, re-derived: the thrust and angles giving the world force
/// `[f_x, ν_y, ν_z]` (N). `reversed`: the frame's `z` points against the thrust
/// (drone 1 of §3.2, `f_{z,1} < 0` along `z_1`). With `f_x = 0` this is E3.53–E3.54.
///
/// `φ = asin(−ν_y/|f|)`, `θ = atan2(f_x, ν_z)` for drone 2, and for the reversed drone
/// `φ = π − asin(ν_y/|f|)`, `θ = atan2(f_x, ν_z)`. (The thesis prints
/// `φ_1 = asin(−ν_{J,1}/f_{z,1}) + π` in E3.70 and `φ_2 = atan2(ν_{J,3}, ν_{J,4})` in E3.54;
/// both have a sign error: they do not reproduce the requested force, which the
/// tests check these formulas do.)
pub fn planar_thrust_direction(f_x: f64, nu_y: f64, nu_z: f64, reversed: bool, min_vertical: f64) -> PlanarThrust {
    let clamped = !(nu_z >= min_vertical);
    let z = if clamped { min_vertical } else { nu_z };
    let f = sqrt(f_x * f_x + nu_y * nu_y + z * z);
    let theta = atan2(f_x, z);
    if reversed {
        let phi = core::f64::consts::PI - asin(nu_y / f);
        let phi = atan2(crate::fmath::sin(phi), crate::fmath::cos(phi));
        PlanarThrust {
            thrust: f,
            f_z: -f,
            phi,
            theta,
            vertical_clamped: clamped,
        }
    } else {
        PlanarThrust {
            thrust: f,
            f_z: f,
            phi: asin(-nu_y / f),
            theta,
            vertical_clamped: clamped,
        }
    }
}
