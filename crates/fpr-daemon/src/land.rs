//! When a landing has landed (pure logic, no I/O, no clock: time is the daemon time in
//! seconds): the stages of PX4's multicopter land detector, on what the flight core
//! knows — its estimate and the thrust it commands.
//!
//! A landing ends on the robot's state, not on time alone. Before this detector the
//! daemon disarmed 0.5 s after its landing ramp reached the take-off height, wherever the
//! robot was: in lock-step SITL the robot still hovered 4–6 mm above its stands at that
//! instant (on full hover thrust: the estimate read 8 mm high), and on a loaded machine,
//! where the robot lagged its ramp, it was disarmed 3.6 cm up and dropped. So the landing
//! reference now continues below the ground height at a creep rate
//! ([`LandParams::creep_speed`], down to [`LandParams::creep_depth`]); once the stands
//! carry the robot it stops while its reference goes on down, and the controller's
//! thrust falls: contact shows as *low thrust with no vertical motion*, which is what
//! PX4 detects. The stages, each a condition that must hold for its time, any failed
//! condition dropping back to [`LandState::Airborne`]:
//!
//! 1. [`LandState::GroundContact`]: the reference has reached the ground height, every
//!    drone's estimated vertical speed is below [`LandParams::vertical_speed`] and the
//!    commanded thrust below [`LandParams::contact_thrust`] × the robot's weight, for
//!    [`LandParams::contact_time`]. From then on the flight core stops correcting the
//!    robot horizontally (its horizontal reference follows the estimate), as PX4's
//!    position controller stops commanding horizontal thrust at ground contact: a robot
//!    resting on its stands that is pushed sideways tips over.
//! 2. [`LandState::MaybeLanded`]: in contact, the thrust below
//!    [`LandParams::landed_thrust`] × the weight and every drone's horizontal speed below
//!    [`LandParams::horizontal_speed`] (the stands carry most of the robot: it cannot be
//!    flying), for [`LandParams::contact_time`] more.
//! 3. [`LandState::Landed`]: maybe-landed held for [`LandParams::landed_time`]. The flight
//!    core disarms.
//!
//! A time-out ([`LandParams::timeout`] after the reference reached the ground height)
//! ends a landing that never detects its touch-down (a robot that cannot descend, an
//! estimate that drifts), flagged as such ([`LandDetector::timed_out`]).
//!
//! Thresholds relative to the weight (the model's: the sum of its bodies' masses × g)
//! rather than to a hover-thrust estimate: the flight core's controllers integrate their
//! errors, so a robot lighter than its model hovers below 1 × the weight — the
//! [`LandParams::contact_thrust`] default (0.9) leaves it some room, and the robot on its
//! stands goes far below it (measured in the tests of `fpr-sim/tests/flight.rs`).

/// The detector's constants (`[flight]` of the daemon configuration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandParams {
    /// Rate at which the landing reference continues down below the ground height once
    /// its ramp has reached it, m/s (`flight.landing_creep_speed`, > 0).
    pub creep_speed: f64,
    /// How far below the ground height the reference goes at most, m
    /// (`flight.landing_creep_depth`, ≥ 0).
    pub creep_depth: f64,
    /// Ground contact: commanded thrust below this fraction of the weight
    /// (`flight.land_contact_thrust`, in (0, 1]).
    pub contact_thrust: f64,
    /// Maybe landed: commanded thrust below this fraction of the weight
    /// (`flight.land_landed_thrust`, in (0, contact_thrust]).
    pub landed_thrust: f64,
    /// Ground contact: largest vertical speed of a drone's estimate, m/s
    /// (`flight.land_vertical_speed`, > 0).
    pub vertical_speed: f64,
    /// Maybe landed: largest horizontal speed of a drone's estimate, m/s
    /// (`flight.land_horizontal_speed`, > 0).
    pub horizontal_speed: f64,
    /// Time each of the first two conditions must hold, s
    /// (`flight.land_contact_time`, ≥ 0).
    pub contact_time: f64,
    /// Time maybe-landed must hold before landed, s (`flight.touchdown_time`, ≥ 0).
    pub landed_time: f64,
    /// Longest landing after the reference reached the ground height, s
    /// (`flight.landing_timeout`, > 0): then the flight core disarms anyway.
    pub timeout: f64,
}

impl Default for LandParams {
    fn default() -> Self {
        Self {
            creep_speed: 0.2,
            creep_depth: 0.3,
            contact_thrust: 0.9,
            landed_thrust: 0.8,
            vertical_speed: 0.1,
            horizontal_speed: 0.3,
            contact_time: 0.3,
            landed_time: 0.5,
            timeout: 10.0,
        }
    }
}

/// What the detector reads at a tick of the landing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LandInput {
    /// Daemon time, s.
    pub t: f64,
    /// The landing reference has reached the ground height (its ramp ended) at
    /// [`LandInput::descended_at`].
    pub descended: bool,
    /// When it did, s (daemon time; read only when `descended`).
    pub descended_at: f64,
    /// Largest `|v_z|` of the drones' estimated velocities, m/s (`F_o`).
    pub vertical_speed: f64,
    /// Largest horizontal speed `√(v_x² + v_y²)` of the drones' estimates, m/s (`F_o`).
    pub horizontal_speed: f64,
    /// Commanded thrust `Σ k_t ω²` over every rotor ÷ the robot's weight (1 = hover of
    /// the model), dimensionless.
    pub thrust_ratio: f64,
}

/// The detector's stage (see the [module documentation](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LandState {
    /// Not (yet) on the ground.
    #[default]
    Airborne,
    /// The stands touch the ground: horizontal correction stops.
    GroundContact,
    /// The stands carry most of the robot.
    MaybeLanded,
    /// Landed: disarm.
    Landed,
}

/// Time constant of the first-order low-pass on the thrust ratio the conditions read, s:
/// the commanded thrust of a sliding-mode inner loop varies by a few % from tick to tick,
/// which made the stage flicker across a threshold (seen in the flight tests); 0.1 s is
/// short beside the condition times.
pub const THRUST_FILTER_TIME: f64 = 0.1;

/// The detector (see the [module documentation](self)). [`LandDetector::reset`] at each
/// landing's start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LandDetector {
    state: LandState,
    /// The thrust ratio low-passed over [`THRUST_FILTER_TIME`], and the time of its last
    /// sample (`None` before the first).
    thrust: Option<(f64, f64)>,
    /// Since when the next stage's condition has held, s.
    since: Option<f64>,
    timed_out: bool,
}

impl LandDetector {
    /// Airborne, no condition pending.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Stage after the last [`LandDetector::update`].
    pub fn state(&self) -> LandState {
        self.state
    }

    /// The landing ended on [`LandParams::timeout`], not on a detected touch-down.
    pub fn timed_out(&self) -> bool {
        self.timed_out
    }

    /// Whether the landing is over (landed, or timed out): the flight core disarms.
    pub fn done(&self) -> bool {
        self.state == LandState::Landed || self.timed_out
    }

    /// The low-passed thrust ratio the conditions read (NaN before the first update).
    pub fn thrust_ratio(&self) -> f64 {
        self.thrust.map_or(f64::NAN, |(f, _)| f)
    }

    /// One tick of the landing. Non-finite inputs fail every condition (a NaN speed
    /// never lands the robot, a NaN thrust restarts its filter; the time-out still ends
    /// the landing).
    pub fn update(&mut self, p: &LandParams, u: &LandInput) -> LandState {
        if self.done() {
            return self.state;
        }
        self.thrust = match self.thrust {
            _ if !u.thrust_ratio.is_finite() => None,
            Some((f, t)) if f.is_finite() && u.t > t => {
                let a = 1.0 - (-(u.t - t) / THRUST_FILTER_TIME).exp();
                Some((f + a * (u.thrust_ratio - f), u.t))
            }
            Some(s) => Some(s),
            None => Some((u.thrust_ratio, u.t)),
        };
        let thrust = self.thrust_ratio();
        self.step(p, u, thrust)
    }

    fn step(&mut self, p: &LandParams, u: &LandInput, thrust: f64) -> LandState {
        let contact = u.descended && u.vertical_speed < p.vertical_speed && thrust < p.contact_thrust;
        let carried = contact && thrust < p.landed_thrust && u.horizontal_speed < p.horizontal_speed;
        let (next, condition, hold) = match self.state {
            LandState::Airborne => (LandState::GroundContact, contact, p.contact_time),
            LandState::GroundContact => (LandState::MaybeLanded, carried, p.contact_time),
            LandState::MaybeLanded | LandState::Landed => (LandState::Landed, carried, p.landed_time),
        };
        let keep = match self.state {
            LandState::Airborne => true,
            LandState::GroundContact => contact,
            LandState::MaybeLanded | LandState::Landed => carried,
        };
        if !keep {
            // The stage's own condition failed: back to the start (PX4's hysteresis).
            self.state = LandState::Airborne;
            self.since = None;
            return self.step(p, u, thrust);
        }
        if condition {
            let since = *self.since.get_or_insert(u.t);
            if u.t - since >= hold {
                self.state = next;
                self.since = None;
            }
        } else {
            self.since = None;
        }
        if u.descended && u.t - u.descended_at >= p.timeout && self.state != LandState::Landed {
            self.timed_out = true;
        }
        self.state
    }

    /// The landing reference's depth below the ground height at `t`, m (≥ 0), its rate
    /// and acceleration (downwards positive), once the ramp reached the ground height at
    /// `t0`: [`LandParams::creep_speed`] reached with a constant acceleration over 0.5 s
    /// (no step in the reference's velocity), then constant, and at rest at
    /// [`LandParams::creep_depth`] (a step in velocity there: the robot is on its stands
    /// long before, or the time-out ends the landing).
    pub fn creep(p: &LandParams, t0: f64, t: f64) -> (f64, f64, f64) {
        const RISE: f64 = 0.5;
        let tau = (t - t0).max(0.0);
        let v = p.creep_speed;
        let (d, rate, acc) = if tau < RISE {
            (0.5 * v * tau * tau / RISE, v * tau / RISE, v / RISE)
        } else {
            (v * (tau - 0.5 * RISE), v, 0.0)
        };
        if d >= p.creep_depth {
            (p.creep_depth, 0.0, 0.0)
        } else {
            (d, rate, acc)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(t: f64, vz: f64, vh: f64, thrust: f64) -> LandInput {
        LandInput {
            t,
            descended: true,
            descended_at: 0.0,
            vertical_speed: vz,
            horizontal_speed: vh,
            thrust_ratio: thrust,
        }
    }

    /// Runs the detector at 1 kHz from `t0` to `t1` on constant inputs; the time at which
    /// each stage was first entered.
    fn run(
        d: &mut LandDetector,
        p: &LandParams,
        t0: f64,
        t1: f64,
        vz: f64,
        vh: f64,
        thrust: f64,
    ) -> Vec<(LandState, f64)> {
        let mut out = Vec::new();
        let mut last = d.state();
        let n = ((t1 - t0) * 1000.0).round() as usize;
        for k in 0..=n {
            let t = t0 + k as f64 * 1e-3;
            let s = d.update(p, &input(t, vz, vh, thrust));
            if s != last {
                out.push((s, t));
                last = s;
            }
        }
        out
    }

    #[test]
    fn each_stage_waits_for_its_condition_to_hold() {
        let p = LandParams::default();
        let mut d = LandDetector::default();
        // On the stands at once: contact after 0.3 s, maybe 0.3 s later, landed 0.5 s later.
        let s = run(&mut d, &p, 0.0, 2.0, 0.0, 0.0, 0.2);
        let at = |st| s.iter().find(|(x, _)| *x == st).map(|(_, t)| *t).unwrap();
        assert!((at(LandState::GroundContact) - 0.3).abs() < 1.5e-3, "{s:?}");
        assert!((at(LandState::MaybeLanded) - 0.6).abs() < 2.5e-3, "{s:?}");
        assert!((at(LandState::Landed) - 1.1).abs() < 3.5e-3, "{s:?}");
        assert!(d.done() && !d.timed_out());
    }

    #[test]
    fn hovering_near_the_ground_never_lands() {
        let p = LandParams::default();
        // Hover thrust, still: the robot hovers above its stands (today's old disarm).
        let mut d = LandDetector::default();
        assert!(run(&mut d, &p, 0.0, 5.0, 0.0, 0.0, 1.0).is_empty());
        // A light robot hovering at 0.92 × the model's weight: no contact either.
        assert!(run(&mut d, &p, 5.0, 9.0, 0.02, 0.0, 0.92).is_empty());
        // Descending (lagging its ramp) on low thrust: not in contact.
        assert!(run(&mut d, &p, 9.0, 9.9, 0.2, 0.0, 0.6).is_empty());
        // Before the reference reached the ground height nothing counts.
        let mut d = LandDetector::default();
        for k in 0..3000 {
            let mut u = input(k as f64 * 1e-3, 0.0, 0.0, 0.1);
            u.descended = false;
            assert_eq!(d.update(&p, &u), LandState::Airborne);
        }
        // Sliding sideways on the ground: contact, never maybe-landed.
        let mut d = LandDetector::default();
        let s = run(&mut d, &p, 0.0, 3.0, 0.0, 0.5, 0.2);
        assert_eq!(s.len(), 1, "{s:?}");
        assert_eq!(d.state(), LandState::GroundContact);
        // Non-finite inputs: nothing.
        let mut d = LandDetector::default();
        assert!(run(&mut d, &p, 0.0, 3.0, f64::NAN, 0.0, 0.2).is_empty());
        assert!(run(&mut d, &p, 3.0, 6.0, 0.0, 0.0, f64::NAN).is_empty());
    }

    #[test]
    fn a_failed_condition_drops_back_and_restarts_the_clocks() {
        let p = LandParams::default();
        let mut d = LandDetector::default();
        run(&mut d, &p, 0.0, 0.8, 0.0, 0.0, 0.2);
        assert_eq!(d.state(), LandState::MaybeLanded);
        // One tick of hover thrust is filtered out (0.1 s low-pass)…
        d.update(&p, &input(0.801, 0.0, 0.0, 1.0));
        assert_eq!(d.state(), LandState::MaybeLanded);
        assert!((d.thrust_ratio() - (0.2 + 0.8 * (1.0 - (-0.01f64).exp()))).abs() < 1e-12);
        // … a bounce (vertical motion) is not.
        d.update(&p, &input(0.8015, 0.15, 0.0, 0.2));
        assert_eq!(d.state(), LandState::Airborne);
        // Back down: the whole sequence again (1.1 s), not the remaining 0.3 s.
        let s = run(&mut d, &p, 0.802, 3.0, 0.0, 0.0, 0.2);
        let landed = s.iter().find(|(x, _)| *x == LandState::Landed).unwrap().1;
        assert!((landed - 0.802 - 1.1).abs() < 4e-3, "{s:?}");
        // Contact, not carried (0.8 < 0.85 < 0.9), then lost when the thrust comes back:
        // after the filter's delay (0.85 → 0.9 on a step to 1.0: 0.1 ln 1.5 = 41 ms).
        let mut d = LandDetector::default();
        run(&mut d, &p, 0.0, 0.4, 0.0, 0.0, 0.85);
        assert_eq!(d.state(), LandState::GroundContact);
        let s = run(&mut d, &p, 0.401, 1.0, 0.0, 0.0, 1.0);
        let lost = s.iter().find(|(x, _)| *x == LandState::Airborne).unwrap().1;
        assert!((lost - 0.401 - 0.1 * 1.5f64.ln()).abs() < 2e-3, "{s:?}");
    }

    #[test]
    fn the_time_out_ends_a_landing_that_never_touches_down() {
        let p = LandParams::default();
        let mut d = LandDetector::default();
        let s = run(&mut d, &p, 0.0, 9.99, 0.0, 0.0, 1.0);
        assert!(s.is_empty() && !d.done());
        d.update(&p, &input(10.0, 0.0, 0.0, 1.0));
        assert!(d.done() && d.timed_out());
        assert_eq!(d.state(), LandState::Airborne);
    }

    #[test]
    fn the_creep_is_continuous_in_depth_and_rate_and_stops_at_its_depth() {
        let p = LandParams::default();
        let (t0, h) = (2.0, 1e-6);
        let mut prev = LandDetector::creep(&p, t0, t0);
        assert_eq!(prev, (0.0, 0.0, p.creep_speed / 0.5));
        for k in 1..5000 {
            let t = t0 + k as f64 * 1e-3;
            let c = LandDetector::creep(&p, t0, t);
            assert!(c.0 >= prev.0 && c.0 <= p.creep_depth, "monotonic, bounded");
            if c.0 < p.creep_depth && t - t0 > 1e-3 {
                // Rate and acceleration are the derivatives (central differences).
                let num = (LandDetector::creep(&p, t0, t + h).0 - LandDetector::creep(&p, t0, t - h).0) / (2.0 * h);
                assert!((num - c.1).abs() < 1e-6, "rate at {t}: {num} vs {}", c.1);
                if (t - t0 - 0.5).abs() > 2e-3 {
                    let numa =
                        (LandDetector::creep(&p, t0, t + h).1 - LandDetector::creep(&p, t0, t - h).1) / (2.0 * h);
                    assert!((numa - c.2).abs() < 1e-4, "acceleration at {t}");
                }
            }
            assert!((c.1 - prev.1).abs() <= p.creep_speed / 0.5 * 1e-3 + 1e-12 || c.0 == p.creep_depth);
            prev = c;
        }
        // The depth, reached at 0.25 + 0.3 / 0.2 = 1.75 s.
        assert_eq!(LandDetector::creep(&p, t0, t0 + 1.76), (p.creep_depth, 0.0, 0.0));
        assert!(LandDetector::creep(&p, t0, t0 + 1.74).0 < p.creep_depth);
    }
}
