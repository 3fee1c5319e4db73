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
//! # The inertia rule ([`ModeTracking::Inertia`], the default of the simulator and the daemon)
//! The rule above switches after the crossing, and `q` jumps by the branch gap there
//! (0.18–0.45 rad on `q_2`, analytic crossings; 0.25–0.34 rad in the simulated one).
//! [`InertiaTracker`] instead carries a signed `q_2` (and `q̇_2`) through the singularity
//! on its rate — a constant-rate filter observed through `y` and the least-squares `q̇_2`,
//! prediction only in the blind band `|q_2| < zone/2` — switches the mode when its `q_2`
//! crosses 0, and the estimator blends `q_2`, `q̇_2`, `φ`, `q_3` from the filter to the
//! measured branch over `[zone, 1.5 zone]`: no jump at the switch. Figures (judged on the
//! truth): analytic crossings at 0.3–1.5 rad/s with the mocap noise — switch within
//! 0.12 s of the truth, largest per-tick `|Δq̂_2|` 0.035–0.054 rad (the measured branch's
//! own noise; 0.003–0.004 without noise), `|q̂_2 − q_2|` ≤ 0.061 rad through the crossing;
//! `singularity_two_drones` with experiment sensing: switch 0.001 s before the plant's
//! crossing, jump at the switch 0.0007 rad (0.335 with the rule above), `|q̂_2 − q_2|`
//! ≤ 0.05 rad near the crossing (0.33). When the robot outruns the prediction (the
//! crossing law's snap, other seeds) a fallback steps `q̂_2` once. See [`InertiaTracker`]
//! for the rules, turn-backs and limits.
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
    /// The mode follows the robot by continuity of the fold measure: one switch per zone
    /// visit, after the crossing, when the measure has risen again ([module
    /// documentation](self), [`ModeTracker`]). `q` jumps by the branch gap at the switch.
    Continuity(ContinuityParams),
    /// The signed `q_2` is carried through the zone by inertia ([`InertiaTracker`]): a
    /// constant-rate filter on `q_2` observed through the fold measure; the mode switches
    /// when the filtered `q_2` crosses 0, and `q`, `q̇` blend from the filter to the measured
    /// branch outside the zone — no jump at the switch. The simulator's and the daemon's default.
    Inertia(ContinuityParams),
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

/// Spectral density of the white angular acceleration that drives the constant-rate
/// model of [`InertiaTracker`], rad²/s³ (ours). It sets how fast the filter's rate follows
/// the measured `|q_2|` (its bandwidth, `(S/R_q)^{1/4}` with `R_q` the variance of one
/// tick's `q_2`) against how far the rate is trusted through the blind part of the zone.
/// Tuned on the analytic crossings (tests/assembly_tracking.rs, 0.3–1.5 rad/s, `q̈_2` up to
/// 4.5 rad/s²) and the simulated one (`singularity_two_drones`, the law's snap: `q̈_2` of
/// 3–7 rad/s² in the zone); 0.05 followed the analytic crossings as well but lagged the
/// snap's rate by 0.5–0.7 rad/s at the blind band.
pub const INERTIA_ACCEL_DENSITY: f64 = 1.0;

/// Correlation time of the drone estimates' errors, s (ours: one motion-capture period at
/// 250 Hz): the filter's measurements (the fold measure and the least-squares rate, one
/// per update) are not independent from tick to tick — a pose is 4 ticks at 1 kHz, and
/// the EKFs smooth it — so their variances are scaled by `max(1, T_c/Δt)`. Unscaled, in
/// the simulated crossing the filter's `σ_q` came out at 2–5 mrad and it followed the
/// fold measure's floor (before the blind band existed); 20 ms made it lag the crossing
/// law's snap (|q̂_2 − q_2| up to 0.11–0.13 rad against 0.05–0.09 with 4 ms).
pub const INERTIA_CORRELATION_TIME: f64 = 0.004;

/// Standard deviation of each component of the drones' estimated twists (m/s, rad/s)
/// assumed for the variance of the least-squares `q̇_2` (ours: an EKF-level figure, the
/// one of tests/assembly_tracking.rs).
pub const INERTIA_TWIST_STD: f64 = 0.01;

/// Initial standard deviation of the rate of [`InertiaTracker`], rad/s (ours: the
/// crossings of chapter 5 pass `q_2 = 0` at 0.3–1.7 rad/s).
pub const INERTIA_RATE_STD0: f64 = 1.0;

/// [`ModeTracking::Inertia`]: a two-state filter (`q_2`, `q̇_2`, signed) with a
/// constant-rate prediction ([`INERTIA_ACCEL_DENSITY`]) corrected by the fold measure
/// `y = 4 sin²(q_2/2)` (noise `σ_y` from the zone, `4 sin²(zone/2) = K σ_y`) and by the
/// estimator's least-squares `q̇_2` ([`InertiaTracker::correct_rate`]), both variances
/// scaled by the correlation of the drone estimates ([`INERTIA_CORRELATION_TIME`]).
///
/// * The measurement is even in `q_2`: its slope `∂y/∂q_2 = 2 sin q_2` vanishes at the
///   singularity, and below `|q_2| = zone/2` (`y < σ_y`, [`InertiaTracker::blind_edge`])
///   the fold measure does not tell `q_2` from 0 — worse, the smoothed drone estimates put
///   a floor under it there (`y` ≈ 0.004–0.008 in the simulated crossing), which a filter
///   reading it takes for a turn-back. In that *blind band* the filter runs on its
///   prediction alone: the motion through the singularity is carried by inertia (E5.5:
///   the drones' forces do no work along the kernel direction there), and the sign of
///   `q_2` is the sign of the filter's state.
/// * A correction by `y` may at most halve `|q_2|` (a noisy `y < 0` would otherwise throw
///   the linearised correction across the singularity): the sign changes only through
///   the prediction, `q_2 + q̇_2 Δt`, continuously. (Clamping `y ≥ 0` instead biases
///   `|q_2|` up near the singularity.)
/// * The rate measurement's variance `σ_t² [(JᵀJ)⁻¹]_{q_2 q_2}` ([`INERTIA_TWIST_STD`])
///   grows without bound towards the singularity (`J` loses rank there): away from it the
///   rate follows the drones' velocities, near it the filter keeps the rate it had.
/// * The mode switches when the filter's `q_2` changes sign inside the zone (entered below
///   `zone`, left above [`HYSTERESIS`]` · zone` on the measured `|q_2|`), if the filter
///   entered the blind band heading for the singularity, once per visit — re-armed when the
///   filter is out of the blind band on the mode's side with the measured `|q_2|` beyond
///   the zone (a robot that crosses and comes back that far switches twice). Any other sign
///   change (a dwell, a second crossing deep inside the zone) mirrors the filter back onto
///   the mode's side (`q_2`, `q̇_2` negated): no chatter, `|q_2|` continuous.
/// * A robot that turns back before the singularity, above the blind band: the measured
///   `y` stops falling, the correction turns the rate round before the prediction reaches
///   0 — no switch.
/// * Fallback, a prediction too slow ([`InertiaTracker::resyncs`]): the filter still in the
///   blind band heading for the singularity while the measured `|q_2|` is beyond the zone
///   (4σ_y): the robot went through faster than the filter's rate said (the crossing law's
///   snap: 0.3 → 1.1 rad/s within the zone); the filter is put onto the measured `|q_2|` on
///   the far side and the mode switches (once per visit) — `q̂_2` steps there, by at most
///   `zone/2 + zone` and the noise: a jump, smaller than the continuity rule's.
/// * Limits (the sign is not observable from the poses): a robot that stops in the blind
///   band (a dwell) or turns back within it is not carried — the sign after it is a guess,
///   and leaving may step `q̂_2` (the fallback); a second crossing within one visit deep in
///   the zone is not followed.
/// * Weight of the filter in the estimate, [`InertiaTracker::weight`]: 1 where the
///   measured `|q_2|` is below `zone`, 0 above `HYSTERESIS · zone`, linear between; the
///   estimator blends `q_2`, `q̇_2` (and `φ`, `q_3`, interpolated between the two branches
///   at the blended `q_2`) with that weight: continuous at the zone's edges as well.
///
/// Nothing allocates or panics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertiaTracker {
    params: ContinuityParams,
    initialized: bool,
    inside: bool,
    time: f64,
    q: f64,
    qd: f64,
    /// Covariance `[P_qq, P_qq̇, P_q̇q̇]`.
    p: [f64; 3],
    /// Variance scale of the last update's measurements, `max(1, T_c/Δt)`.
    corr: f64,
    /// The last rate measurement and its variance (before the scaling).
    rate_measurement: (f64, f64),
    /// The filter's `|q_2|` is below the blind band's edge ([`InertiaTracker::blind`]).
    blind: bool,
    /// The filter entered the blind band towards the singularity on a significant rate
    /// (a crossing may switch the mode).
    armed: bool,
    /// The mode was switched in the current zone visit.
    switched: bool,
    /// Fallback resynchronisations (see [`InertiaTracker::resyncs`]).
    resyncs: u64,
    weight: f64,
}

impl InertiaTracker {
    /// A tracker with `params` (checked by the caller, [`ContinuityParams::is_valid`]).
    pub fn new(params: ContinuityParams) -> Self {
        Self {
            params,
            initialized: false,
            inside: false,
            time: 0.0,
            q: 0.0,
            qd: 0.0,
            p: [0.0; 3],
            corr: 1.0,
            rate_measurement: (f64::NAN, f64::NAN),
            blind: false,
            armed: false,
            switched: false,
            resyncs: 0,
            weight: 0.0,
        }
    }

    /// Figures.
    pub fn params(&self) -> &ContinuityParams {
        &self.params
    }

    /// Times the measured `|q_2|` left the zone while the filter's prediction was still in
    /// the blind band heading for the singularity (the robot went through faster than the
    /// filter's rate said): the filter was put onto the measured `|q_2|` on the far side,
    /// `q̂_2` stepped there. Counted since construction or the last reset.
    pub fn resyncs(&self) -> u64 {
        self.resyncs
    }

    /// Forgets the motion: the next update starts from the measured `|q_2|` with the
    /// current mode's sign and no rate.
    pub fn reset(&mut self) {
        *self = Self::new(self.params);
    }

    /// The zone's edge on the fold measure, `4 sin²(zone/2)`.
    pub fn zone_edge(&self) -> f64 {
        self.params.y_edge(1.0)
    }

    /// Whether the last update was inside the zone.
    pub fn inside(&self) -> bool {
        self.inside
    }

    /// The filter's signed `q_2` (rad) and `q̇_2` (rad/s).
    pub fn state(&self) -> (f64, f64) {
        (self.q, self.qd)
    }

    /// Standard deviations of the filter's `q_2` (rad) and `q̇_2` (rad/s).
    pub fn std(&self) -> (f64, f64) {
        (
            crate::fmath::sqrt(self.p[0].max(0.0)),
            crate::fmath::sqrt(self.p[2].max(0.0)),
        )
    }

    /// The last rate measurement given to [`InertiaTracker::correct_rate`] (rad/s) and its
    /// variance (rad²/s², before the correlation scaling); NaN before the first.
    pub fn rate_measurement(&self) -> (f64, f64) {
        self.rate_measurement
    }

    /// Weight of the filter in the estimate (see the type's documentation), in `[0, 1]`.
    pub fn weight(&self) -> f64 {
        self.weight
    }

    /// Correction of the rate by a measured `q̇_2` (rad/s, of the current mode's branch)
    /// of variance `var` (rad²/s²); ignored unless both are finite and `var > 0`, or
    /// before the first [`InertiaTracker::select`].
    pub fn correct_rate(&mut self, qd2: f64, var: f64) {
        self.rate_measurement = (qd2, var);
        if self.blind || !(self.initialized && qd2.is_finite() && var.is_finite() && var > 0.0) {
            return;
        }
        let [p11, p12, p22] = self.p;
        let s = p22 + var * self.corr;
        let (k1, k2) = (p12 / s, p22 / s);
        let innov = qd2 - self.qd;
        let q = self.q + k1 * innov;
        // Same sign rule as the fold measure's correction.
        if q * self.q >= 0.0 || self.q == 0.0 {
            self.q = q;
        }
        self.qd += k2 * innov;
        self.p = [p11 - k1 * p12, p12 - k1 * p22, p22 - k2 * p22];
    }

    /// Half-width of the blind band on the filter's `|q_2|`, rad: `zone/2`, where
    /// `4 sin²(q_2/2) = σ_y` (the zone is `K` = 4 σ_y wide on `y`): below it the fold
    /// measure does not tell `q_2` from 0.
    pub fn blind_edge(&self) -> f64 {
        0.5 * self.params.zone
    }

    /// Whether the filter's `|q_2|` is inside the blind band (prediction only).
    pub fn blind(&self) -> bool {
        self.blind
    }

    /// Enters or leaves the blind band after a prediction; arms a switch when it is
    /// entered towards the singularity. (A rate-significance test, `|q̇_2| > 2–3σ`, refused
    /// real crossings — 0.29 rad/s analytic, 0.58 rad/s simulated, σ ≈ 0.2 — and does not
    /// protect a dwell, whose decelerating approach enters the band at 0.36 rad/s: the
    /// one switch per visit does.)
    fn update_blind(&mut self) {
        let blind = self.q.abs() < self.blind_edge();
        if blind && !self.blind {
            self.armed = self.q * self.qd < 0.0;
        }
        self.blind = blind;
    }

    /// Measured `|q_2|` from the fold measure: `2 asin(√(y/4))`, `y` clamped to `[0, 4]`.
    fn magnitude(y: f64) -> f64 {
        2.0 * crate::fmath::asin(crate::fmath::sqrt(y.clamp(0.0, 4.0) / 4.0))
    }

    /// The mode for fold measure `y` ([`fold_measure`]; `None` if unavailable: the filter
    /// only predicts) at estimator time `time` (s), the current mode being `current`.
    pub fn select(&mut self, time: f64, y: Option<f64>, current: AssemblyMode) -> AssemblyMode {
        let y = y.filter(|y| y.is_finite());
        let sign = match current {
            AssemblyMode::Positive => 1.0,
            AssemblyMode::Negative => -1.0,
        };
        let dt = time - self.time;
        let corr = if self.initialized && dt > 0.0 {
            (INERTIA_CORRELATION_TIME / dt).max(1.0)
        } else {
            1.0
        };
        self.corr = corr;
        let r = {
            let s = self.params.y_edge(1.0) / ZONE_SIGMAS;
            s * s * corr
        };
        if !self.initialized {
            let Some(y) = y else {
                self.weight = 0.0;
                return current;
            };
            let a = Self::magnitude(y);
            let h = 2.0 * crate::fmath::sin(a);
            self.q = sign * a;
            self.qd = 0.0;
            // One tick's variance of |q_2| (capped at the zone: at the singularity y says
            // nothing more precise).
            let var = (r / (h * h).max(1e-300)).min(self.params.zone * self.params.zone);
            self.p = [var, 0.0, INERTIA_RATE_STD0 * INERTIA_RATE_STD0];
            self.time = time;
            self.initialized = true;
        } else {
            if dt > 0.0 {
                // Constant-rate prediction, white acceleration of density S.
                let s = INERTIA_ACCEL_DENSITY;
                let [p11, p12, p22] = self.p;
                self.q += self.qd * dt;
                self.p = [
                    p11 + 2.0 * dt * p12 + dt * dt * p22 + s * dt * dt * dt / 3.0,
                    p12 + dt * p22 + s * dt * dt / 2.0,
                    p22 + s * dt,
                ];
                self.time = time;
            }
            self.update_blind();
            if let Some(y) = y.filter(|_| !self.blind) {
                let (sq, cq) = crate::fmath::sin_cos(self.q);
                let h = 2.0 * sq;
                let innov = y - 2.0 * (1.0 - cq);
                let [p11, p12, p22] = self.p;
                let s = h * h * p11 + r;
                let (k1, k2) = (p11 * h / s, p12 * h / s);
                // The correction may at most halve |q_2| (type documentation): the sign
                // changes only through the prediction.
                let dq = k1 * innov;
                let f = if dq * self.q < -0.5 * self.q * self.q {
                    -0.5 * self.q / dq
                } else {
                    1.0
                };
                self.q += f * dq;
                self.qd += f * k2 * innov;
                self.p = [p11 - k1 * h * p11, p12 - k1 * h * p12, p22 - k2 * h * p12];
            }
        }
        let mut mode = current;
        if let Some(y) = y {
            if self.inside {
                if y > self.params.y_edge(HYSTERESIS) {
                    self.inside = false;
                }
            } else if y < self.params.y_edge(1.0) {
                self.inside = true;
                self.switched = false;
            }
            let a = Self::magnitude(y);
            let (z0, z1) = (self.params.zone, HYSTERESIS * self.params.zone);
            self.weight = ((z1 - a) / (z1 - z0)).clamp(0.0, 1.0);
            if self.switched && !self.blind && y > self.params.y_edge(1.0) && self.q * sign > 0.0 {
                // Out of the blind band on the mode's side and measured beyond the zone
                // (4σ_y from the singularity): a later crossing in the same visit (the
                // robot comes back) may switch again. A dwell never gets here (y ≈ 0).
                self.switched = false;
            }
            if self.blind && self.inside && y > self.params.y_edge(1.0) && self.q * self.qd < 0.0 {
                // The robot is out of the blind band by 4σ_y while the prediction is still
                // in it, heading for the singularity: it went through faster than predicted
                // (a fallback: q̂2 steps here). Onto the measured |q2| on the far side, the
                // rate kept (once per visit; after a switch, onto the mode's side, the rate
                // turned outwards).
                self.resyncs += 1;
                if self.switched {
                    self.q = sign * a;
                    self.qd = -self.qd;
                    self.p[1] = -self.p[1];
                } else {
                    self.switched = true;
                    self.q = -sign * a;
                    mode = match current {
                        AssemblyMode::Positive => AssemblyMode::Negative,
                        AssemblyMode::Negative => AssemblyMode::Positive,
                    };
                }
                let h = 2.0 * crate::fmath::sin(a);
                self.p[0] = r / (h * h);
                self.p[1] = 0.0;
                self.blind = false;
                self.armed = false;
                return mode;
            }
        }
        if self.q * sign < 0.0 {
            if self.inside && self.armed && !self.switched {
                self.armed = false;
                self.switched = true;
                mode = match current {
                    AssemblyMode::Positive => AssemblyMode::Negative,
                    AssemblyMode::Negative => AssemblyMode::Positive,
                };
            } else {
                // A crossing on a rate the filter is not sure of (a dwell), or outside
                // the zone: mirrored back.
                self.q = -self.q;
                self.qd = -self.qd;
                self.p[1] = -self.p[1];
            }
        }
        mode
    }
}
