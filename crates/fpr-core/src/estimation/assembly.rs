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
//! * Inside it (entered below `zone`, left above [`HYSTERESIS`]` · zone`), `y(t)` is fitted
//!   by least squares with a parabola `a_0 + a_1τ + a_2τ²` over the visit (`τ` the time
//!   since entry). A crossing at rate `w` gives `y ≈ w²(τ − τ*)²`, a minimum `≈ 0` at the
//!   crossing time `τ*`; a robot that turns back at `|q_2| = c` gives a minimum `≈ c²`. The
//!   mode switches, once per visit, when the fitted vertex is passed (`a_2 > 0`,
//!   `τ > τ* = −a_1/(2a_2)`), the fitted minimum is below the noise (`μ = a_0 − a_1²/(4a_2)
//!   < σ_y`) and the fitted rise since the vertex exceeds a quarter of the noise
//!   (`a_2(τ − τ*)² > σ_y/4`, so a parabola fitted on noise alone does not trigger). The
//!   noise is taken from the zone: `σ_y = 4 sin²(zone/2)/K` with `K` = [`ZONE_SIGMAS`], the
//!   zone being `K` standard deviations of `y` wide ([`ContinuityParams::from_noise`]).
//!
//! The jump of `q` at a switch is the branch gap at that tick: at most `2|q_2|` on every
//! angle, with `|q_2| < HYSTERESIS · zone` (inside the zone); at the vertex the measured
//! `|q_2|` is at the noise floor, so in practice the jump is about twice the floor.
//!
//! Limits (the sign is not observable from the poses): a robot that touches `q_2 = 0`
//! and turns back is indistinguishable from one that crosses (it switches); a robot that
//! turns back at `|q_2| < √σ_y` inside the noise likewise; a dwell at the singularity may
//! switch once (one visit, one switch: no chatter), and its sign after the dwell is a guess.
//!
//! Nothing here allocates or panics.

use crate::two_drone::{AssemblyMode, DronePoses, Geometry, Layout};

/// The zone is left when the measured `|q_2|` exceeds this multiple of
/// [`ContinuityParams::zone`] (hysteresis: the noise at the zone's edge does not make the
/// tracker enter and leave it at every tick). 1.5 in `|q_2|` is 2.25 in `y`.
pub const HYSTERESIS: f64 = 1.5;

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

/// The state of [`ModeTracking::Continuity`] (the least-squares sums of a zone visit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeTracker {
    params: ContinuityParams,
    inside: bool,
    switched: bool,
    entered: f64,
    /// `Σ τ^k`, k = 0..4.
    st: [f64; 5],
    /// `Σ τ^k y`, k = 0..2.
    sy: [f64; 3],
    /// Last fit `[a0, a1, a2]` (zeros before a fit).
    fit: [f64; 3],
    started: bool,
}

impl ModeTracker {
    /// A tracker with `params` (checked by the caller, [`ContinuityParams::is_valid`]).
    pub fn new(params: ContinuityParams) -> Self {
        Self {
            params,
            inside: false,
            switched: false,
            entered: 0.0,
            st: [0.0; 5],
            sy: [0.0; 3],
            fit: [0.0; 3],
            started: false,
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

    /// Whether the last update was inside the ambiguous zone.
    pub fn inside(&self) -> bool {
        self.inside
    }

    /// The parabola `[a_0, a_1, a_2]` fitted to `y(τ)` in the current (or last) zone visit
    /// (`τ` in s since the entry), zeros before the first fit.
    pub fn fit(&self) -> [f64; 3] {
        self.fit
    }

    /// The mode for fold measure `y` ([`fold_measure`]; `None` if unavailable: the tick
    /// is skipped) at estimator time `time` (s), the current mode being `current`.
    pub fn select(&mut self, time: f64, y: Option<f64>, current: AssemblyMode) -> AssemblyMode {
        let Some(y) = y.filter(|y| y.is_finite()) else {
            return current;
        };
        let enter = self.params.y_edge(1.0);
        let leave = self.params.y_edge(HYSTERESIS);
        if !self.started {
            self.started = true;
            self.inside = false;
        }
        if self.inside {
            if y > leave {
                self.inside = false;
                return current;
            }
        } else if y < enter {
            self.inside = true;
            self.switched = false;
            self.entered = time;
            self.st = [0.0; 5];
            self.sy = [0.0; 3];
            self.fit = [0.0; 3];
        } else {
            // Outside: the branch nearer the prediction is the current one.
            return current;
        }
        let tau = time - self.entered;
        let mut p = 1.0;
        for k in 0..5 {
            self.st[k] += p;
            if k < 3 {
                self.sy[k] += p * y;
            }
            p *= tau;
        }
        if self.switched || self.st[0] < 10.0 {
            return current;
        }
        let Some(a) = solve3(&self.st, &self.sy) else {
            return current;
        };
        self.fit = a;
        let sigma_y = enter / ZONE_SIGMAS;
        if !(a[2] > 0.0) {
            return current;
        }
        let vertex = -a[1] / (2.0 * a[2]);
        let minimum = a[0] - a[1] * a[1] / (4.0 * a[2]);
        let rise = a[2] * (tau - vertex) * (tau - vertex);
        if tau > vertex && minimum < sigma_y && rise > 0.25 * sigma_y {
            self.switched = true;
            return match current {
                AssemblyMode::Positive => AssemblyMode::Negative,
                AssemblyMode::Negative => AssemblyMode::Positive,
            };
        }
        current
    }
}

/// Least squares of `y ≈ a_0 + a_1τ + a_2τ²` from the sums: the normal equations
/// `[[S0 S1 S2] [S1 S2 S3] [S2 S3 S4]] a = [Y0 Y1 Y2]` by Cramer's rule; `None` if
/// (nearly) singular.
fn solve3(st: &[f64; 5], sy: &[f64; 3]) -> Option<[f64; 3]> {
    let m = nalgebra::Matrix3::new(st[0], st[1], st[2], st[1], st[2], st[3], st[2], st[3], st[4]);
    let det = m.determinant();
    let scale = st[0] * st[2] * st[4];
    if !(det.abs() > 1e-12 * scale.abs()) || !det.is_finite() {
        return None;
    }
    let mut a = [0.0; 3];
    for (c, out) in a.iter_mut().enumerate() {
        let mut mc = m;
        for r in 0..3 {
            mc[(r, c)] = sy[r];
        }
        *out = mc.determinant() / det;
    }
    a.iter().all(|v| v.is_finite()).then_some(a)
}
