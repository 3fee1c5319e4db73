//! Which assembly mode (sign of `q_2`, the two branches of E3.20) the two-drone
//! estimator uses, when the robot may cross the parallel singularity `q_2 = 0` in flight
//! (chapter 5).
//!
//! The drone poses do not measure the sign of `q_2`: the geometric model gives two
//! solutions, mirror images about the line `O_1 O_3`, which differ by `2|q_2|` in `q_2`
//! and by at most `2|q_2|` in `φ` and `q_3` (the arm angles `β_1`, `β_2` to the line
//! `O_1O_3` add up to `|q_2|`; mirroring changes `φ` by `2β_1` and the direction of arm 2,
//! `φ + q_2`, by `2β_2`, hence `q_3 = φ_2 − φ − q_2` by `2β_2`). The thesis "measures" the
//! sign (§3.2.7) without saying how. A real robot has no such sensor, so
//! [`ModeTracking::Continuity`] follows the mode by continuity of the motion.
//!
//! # What the poses do measure: the fold depth
//! With `δ = |O_1O_3|` (in the robot plane), `δ² = ℓ_1² + ℓ_2² + 2ℓ_1ℓ_2 cos q_2`, so
//! `y = ((ℓ_1+ℓ_2)² − δ²)/(ℓ_1ℓ_2) = 4 sin²(q_2/2) ≈ q_2²` ([`fold_measure`]). `y` is even in
//! `q_2` and, unlike `|q_2|`, linear in the distance noise: a noise `σ_δ` gives
//! `σ_y ≈ 2(ℓ_1+ℓ_2)σ_δ/(ℓ_1ℓ_2)`, and `y` goes negative with the noise at the singularity
//! (where the geometric model has no solution). `|q_2| = √y` has a floor `√σ_y`
//! (0.03–0.1 rad for the thesis's robot with 0.1–1 mm), so one-tick continuity — keep
//! the branch nearer the prediction `q_2 + q̇_2 Δt`, which moves 1 mrad per tick at
//! 1 rad/s — never sees the crossing: the prediction never reaches the other branch.
//!
//! # The rule
//! * Outside the *zone* `y > 4 sin²(zone/2)` ([`ContinuityParams::zone`], a few noise
//!   floors) the branch gap `2|q_2|` is far larger than the motion of one tick and the
//!   noise: the branch nearer the prediction is the current one, the mode does not change.
//! * Inside it (entered below `zone`, left above [`HYSTERESIS`]` · zone`), `y` is low-passed
//!   (`ȳ`, time constant [`Y_TIME_CONSTANT`]) and its running minimum `ȳ_min` over the visit
//!   kept. A crossing at rate `w` makes `y ≈ w²(t − t*)²` fall to ≈ 0 and rise again; a
//!   robot that turns back at `|q_2| = c` makes it fall to `c²` only. The mode switches, once
//!   per visit, when `ȳ_min < σ_y` (the fold reached the noise level: `|q_2| ≲ √σ_y`) and
//!   `ȳ − ȳ_min > RISE · σ_y` ([`RISE`]: `y` has risen again, beyond what the low-passed
//!   noise's extremes give). `σ_y = 4 sin²(zone/2)/K`, `K` = [`ZONE_SIGMAS`] (the zone is
//!   `K` standard deviations of `y` wide, [`ContinuityParams::from_noise`]). A robot that
//!   slows down towards the singularity does not switch (no rise); a parabola fitted over
//!   the visit did (its vertex falls inside a decelerating approach), which is why the rule
//!   reads the rise itself.
//! * The switch comes after the crossing, when `w²(t − t*)² ≈ RISE · σ_y`: `|q_2| ≈ √(RISE σ_y)`
//!   plus the low-pass lag `w T`, which is the jump below.
//!
//! The jump of `q` at a switch is the branch gap at that tick: at most `2|q_2|` on every
//! angle, with `|q_2| < HYSTERESIS · zone` (inside the zone) — in practice
//! `2√(RISE σ_y + (wT)²)`-ish, the `|q_2|` at which the rise is seen. Between the crossing
//! and the switch (`≈ √(RISE σ_y)/w + T`) the estimate is the mirror image, off by `2|q_2|`.
//!
//! Limits (the sign is not observable from the poses): a robot that reaches
//! `|q_2| ≲ √σ_y` and turns back is indistinguishable from one that crosses (it switches);
//! a dwell at the singularity switches once when the robot leaves it, whichever side
//! it leaves to (one visit, one switch: no chatter; the sign after a dwell is a guess).
//!
//! Nothing here allocates or panics.

use crate::two_drone::{AssemblyMode, DronePoses, Geometry, Layout};

/// The zone is left when the measured `|q_2|` exceeds this multiple of
/// [`ContinuityParams::zone`] (hysteresis: the noise at the zone's edge does not make the
/// tracker enter and leave it at every tick). 1.5 in `|q_2|` is 2.25 in `y`.
pub const HYSTERESIS: f64 = 1.5;

/// Time constant of the low-pass on `y` inside the zone, s (ours: 20 ms averages 20 ticks
/// at 1 kHz, 5 motion-capture samples at 250 Hz, and lags a 1 rad/s crossing by 0.02 rad).
pub const Y_TIME_CONSTANT: f64 = 0.02;

/// Rise of `ȳ` above its minimum, in `σ_y`, that makes a crossing (ours): the low-passed
/// noise has `σ ≈ σ_y √(Δt/(2T))` (0.16 σ_y for white noise at 1 kHz), its range over a
/// few seconds of dwell 5–6 of those (≈ 0.9 σ_y); 1.5 σ_y leaves a margin.
pub const RISE: f64 = 1.5;

/// Width of the zone in standard deviations of `y` ([`ContinuityParams::from_noise`]):
/// outside it, `y` is more than 4σ from 0 (a sign error there needs a 4σ distance
/// error; leaving the zone from `q_2 = 0` on noise alone needs 9σ).
pub const ZONE_SIGMAS: f64 = 4.0;

/// The fold measure `y = ((ℓ_1+ℓ_2)² − δ²)/(ℓ_1ℓ_2)` of drone poses (dimensionless;
/// `= 4 sin²(q_2/2)` when the geometric model has a solution, negative when the drones
/// are farther apart than `ℓ_1 + ℓ_2`), `δ` the distance `O_1O_3` in the robot plane
/// `P_p` (as [`crate::two_drone::geometric_model`] projects it). `None` if a pose is not finite.
pub fn fold_measure(g: &Geometry, poses: &DronePoses) -> Option<f64> {
    let a = crate::rotation::zyx_angles(&poses.rotation1);
    let rp = crate::rotation::zyx(a[0], a[1], 0.0);
    let p = rp.transpose() * (poses.r2 - poses.r1);
    let dd = p[1] * p[1] + p[2] * p[2];
    let s = g.l1 + g.l2;
    let y = (s * s - dd) / (g.l1 * g.l2);
    y.is_finite().then_some(y)
}

/// How the assembly mode is chosen at each estimator update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModeTracking {
    /// The declared mode, never changed except by [`super::ExperimentEstimator::set_mode`]
    /// (a robot that does not cross the singularity, or a planned switch).
    Fixed,
    /// The mode follows the robot by continuity ([module documentation](self)).
    Continuity(ContinuityParams),
}

/// Figures of [`ModeTracking::Continuity`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuityParams {
    /// Half-width of the ambiguous zone on `|q_2|`, rad: [`ZONE_SIGMAS`] standard
    /// deviations of the fold measure ([`ContinuityParams::from_noise`]).
    pub zone: f64,
}

impl ContinuityParams {
    /// The zone for arms `g` and a standard deviation `sigma_d` (m) of the measured
    /// distance `|O_1O_3|`: `σ_y = 2(ℓ_1+ℓ_2)σ_d/(ℓ_1ℓ_2)`, `4 sin²(zone/2) = K σ_y`,
    /// `K` = [`ZONE_SIGMAS`].
    pub fn from_noise(g: &Geometry, sigma_d: f64) -> Self {
        let sigma_y = 2.0 * (g.l1 + g.l2) * sigma_d.abs() / (g.l1 * g.l2);
        let s = crate::fmath::sqrt((ZONE_SIGMAS * sigma_y / 4.0).min(1.0));
        Self {
            zone: 2.0 * crate::fmath::asin(s),
        }
    }

    /// [`ContinuityParams::from_noise`] for a robot's layout and motion-capture figures:
    /// position noise `sigma_p` (m, one sigma per axis) and attitude noise `sigma_a` (rad),
    /// `σ_d = √(2σ_p² + (|o_1|² + |o_2|²)σ_a²)` with `o_i` the joint offsets of the layout.
    /// The raw motion-capture figures bound the filtered estimate's noise from above (the
    /// EKF averages them), so the zone they give is conservative.
    pub fn for_layout(layout: &Layout, sigma_p: f64, sigma_a: f64) -> Self {
        let o2 = layout.o[0].norm_squared() + layout.o[1].norm_squared();
        let sigma_d = crate::fmath::sqrt(2.0 * sigma_p * sigma_p + o2 * sigma_a * sigma_a);
        Self::from_noise(&layout.geometry, sigma_d)
    }

    /// Whether the zone is positive, finite and below π/2.
    pub fn is_valid(&self) -> bool {
        self.zone.is_finite() && self.zone > 0.0 && self.zone < core::f64::consts::FRAC_PI_2
    }

    /// `4 sin²(zone/2)`: the zone's edge on `y`.
    fn y_edge(&self, scale: f64) -> f64 {
        let s = crate::fmath::sin(0.5 * scale * self.zone);
        4.0 * s * s
    }
}

/// The state of [`ModeTracking::Continuity`] (the low-passed fold measure of a zone visit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeTracker {
    params: ContinuityParams,
    inside: bool,
    switched: bool,
    time: f64,
    /// Low-passed `y` and its minimum over the visit.
    y: f64,
    y_min: f64,
}

impl ModeTracker {
    /// A tracker with `params` (checked by the caller, [`ContinuityParams::is_valid`]).
    pub fn new(params: ContinuityParams) -> Self {
        Self {
            params,
            inside: false,
            switched: false,
            time: 0.0,
            y: 0.0,
            y_min: 0.0,
        }
    }

    /// Figures.
    pub fn params(&self) -> &ContinuityParams {
        &self.params
    }

    /// Forgets the motion (after an estimator reset or a declared mode): the next update
    /// starts from the current mode.
    pub fn reset(&mut self) {
        *self = Self::new(self.params);
    }

    /// The zone's edge on the fold measure, `4 sin²(zone/2)`.
    pub fn zone_edge(&self) -> f64 {
        self.params.y_edge(1.0)
    }

    /// Whether the last update was inside the ambiguous zone.
    pub fn inside(&self) -> bool {
        self.inside
    }

    /// Low-passed fold measure `ȳ` and its minimum over the current (or last) zone visit.
    pub fn fold(&self) -> (f64, f64) {
        (self.y, self.y_min)
    }

    /// The mode for fold measure `y` ([`fold_measure`]; `None` if unavailable: the tick
    /// is skipped) at estimator time `time` (s), the current mode being `current`.
    pub fn select(&mut self, time: f64, y: Option<f64>, current: AssemblyMode) -> AssemblyMode {
        let Some(y) = y.filter(|y| y.is_finite()) else {
            return current;
        };
        let enter = self.params.y_edge(1.0);
        let leave = self.params.y_edge(HYSTERESIS);
        if self.inside {
            if y > leave {
                self.inside = false;
                return current;
            }
            let dt = time - self.time;
            let a = if dt > 0.0 { (dt / Y_TIME_CONSTANT).min(1.0) } else { 0.0 };
            self.y += a * (y - self.y);
        } else if y < enter {
            self.inside = true;
            self.switched = false;
            self.y = y;
            self.y_min = y;
        } else {
            // Outside: the branch nearer the prediction is the current one.
            return current;
        }
        self.time = time;
        self.y_min = self.y_min.min(self.y);
        let sigma_y = enter / ZONE_SIGMAS;
        if !self.switched && self.y_min < sigma_y && self.y - self.y_min > RISE * sigma_y {
            self.switched = true;
            return match current {
                AssemblyMode::Positive => AssemblyMode::Negative,
                AssemblyMode::Negative => AssemblyMode::Positive,
            };
        }
        current
    }
}
