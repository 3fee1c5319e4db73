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
