//! The mode machine a pilot expects, with the failsafes (pure logic, no I/O, no clock:
//! time is the daemon time in seconds).
//!
//! ```text
//! Disarmed ──Arm──▶ Armed ──TakeOff──▶ TakeOff ──(ramp done)──▶ Tracking ──(trajectory end | Land)──▶ Landing ──(landed)──▶ Disarmed
//!    ▲                 │Disarm                      any flight mode ──Land──▶ Landing
//!    └─────────────────┘
//! ```
//!
//! Failsafes (reasons are bits of [`failsafe`], latched until the next arming):
//! * motion capture stale, estimator diverged, driver lost, in flight → [`Mode::Hold`]
//!   for [`ModeParams::hold_time`], then [`Mode::Landing`]: the landing starts within
//!   `hold_time` of the fault (bounded); on the ground (armed) → [`Mode::Disarmed`];
//! * SIGINT/SIGTERM → landing (in flight) or disarm (on the ground); the daemon exits
//!   once disarmed ([`ModeMachine::exit_requested`]);
//! * setpoint stream lost while tracking → [`Mode::Hold`] (not latched), back to
//!   tracking when the stream resumes;
//! * a drone tilted beyond `failsafe.max_tilt` (a crash, a flip) → [`Mode::Disarmed`] at
//!   once, from any mode (latched): rotors that keep spinning on a robot lying on its
//!   side only do harm.

use crate::messages::{Request, failsafe};
use core::fmt;

/// Flight mode (defined with the messages, in `fpr_msg`).
pub use fpr_msg::Mode;

/// Constants of the mode machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeParams {
    /// Time spent holding after a failsafe before landing, s (default 1).
    pub hold_time: f64,
}

impl Default for ModeParams {
    fn default() -> Self {
        Self { hold_time: 1.0 }
    }
}

/// What the daemon observed this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Observations {
    /// Every estimator initialized and its last update succeeded (arming condition).
    pub estimator_ready: bool,
    /// The estimate is not usable (non-finite, implausible, coordinates failed).
    pub estimator_diverged: bool,
    /// Motion capture older than the timeout.
    pub mocap_stale: bool,
    /// The sensor driver is lost.
    pub driver_lost: bool,
    /// SIGINT or SIGTERM received.
    pub shutdown: bool,
    /// Tracking a setpoint stream that stopped.
    pub setpoint_lost: bool,
    /// The take-off ramp reached the start of the reference.
    pub takeoff_done: bool,
    /// The trajectory reached its end.
    pub trajectory_done: bool,
    /// A drone's estimated tilt has stayed beyond the crash limit (`failsafe.max_tilt`,
    /// `failsafe.tilt_time`).
    pub tilted: bool,
    /// The land detector says the landing is over: landed on the stands, or timed out
    /// (`crate::land`).
    pub landing_done: bool,
}

/// Why a request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestError {
    /// The request does not apply in this mode (e.g. take-off while disarmed).
    NotInThisMode(Request, Mode),
    /// Arming refused: estimator not ready, motion capture stale or driver lost.
    NotReady,
    /// Shutting down: only landing proceeds.
    ShuttingDown,
}

impl fmt::Display for RequestError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotInThisMode(r, m) => write!(f, "request {r:?} refused in mode {m}"),
            Self::NotReady => f.write_str("arming refused: estimator not ready, motion capture stale or driver lost"),
            Self::ShuttingDown => f.write_str("request refused: shutting down"),
        }
    }
}

impl core::error::Error for RequestError {}

/// A mode change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transition {
    /// Mode before.
    pub from: Mode,
    /// Mode after.
    pub to: Mode,
    /// Failsafe bits after the change.
    pub failsafe: u32,
}

/// The mode machine (see the [module documentation](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct ModeMachine {
    params: ModeParams,
    mode: Mode,
    failsafe: u32,
    entered: f64,
    shutdown: bool,
}

const LATCHED: u32 = failsafe::MOCAP_STALE | failsafe::ESTIMATOR_DIVERGED | failsafe::DRIVER_LOST | failsafe::TILTED;

impl ModeMachine {
    /// Disarmed at time 0.
    pub fn new(params: ModeParams) -> Self {
        Self {
            params,
            mode: Mode::Disarmed,
            failsafe: 0,
            entered: 0.0,
            shutdown: false,
        }
    }

    /// Current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Failsafe bits ([`failsafe`]).
    pub fn failsafe(&self) -> u32 {
        self.failsafe
    }

    /// Time the current mode was entered, s.
    pub fn entered(&self) -> f64 {
        self.entered
    }

    /// Whether the daemon should exit now (shutdown requested and disarmed).
    pub fn exit_requested(&self) -> bool {
        self.shutdown && self.mode == Mode::Disarmed
    }

    fn go(&mut self, to: Mode, now: f64) -> Option<Transition> {
        if to == self.mode {
            return None;
        }
        let from = self.mode;
        self.mode = to;
        self.entered = now;
        Some(Transition {
            from,
            to,
            failsafe: self.failsafe,
        })
    }

    /// A pilot's request at `now`; `obs` is the latest observation (arming conditions).
    pub fn request(&mut self, r: Request, now: f64, obs: &Observations) -> Result<Option<Transition>, RequestError> {
        if self.shutdown && r != Request::Land {
            return Err(RequestError::ShuttingDown);
        }
        let m = self.mode;
        match (r, m) {
            (Request::Arm, Mode::Disarmed) => {
                if !obs.estimator_ready || obs.estimator_diverged || obs.mocap_stale || obs.driver_lost {
                    return Err(RequestError::NotReady);
                }
                self.failsafe = 0;
                Ok(self.go(Mode::Armed, now))
            }
            (Request::Disarm, Mode::Armed | Mode::Disarmed) => Ok(self.go(Mode::Disarmed, now)),
            (Request::TakeOff, Mode::Armed) => {
                if obs.estimator_diverged || obs.mocap_stale || obs.driver_lost {
                    return Err(RequestError::NotReady);
                }
                Ok(self.go(Mode::TakeOff, now))
            }
            (Request::Land, Mode::TakeOff | Mode::Tracking | Mode::Hold) => Ok(self.go(Mode::Landing, now)),
            (Request::Land, Mode::Landing) => Ok(None),
            _ => Err(RequestError::NotInThisMode(r, m)),
        }
    }

    /// Automatic transitions and failsafes of one tick at `now`.
    pub fn update(&mut self, now: f64, obs: &Observations) -> Option<Transition> {
        let mut faults = 0;
        if obs.mocap_stale {
            faults |= failsafe::MOCAP_STALE;
        }
        if obs.estimator_diverged {
            faults |= failsafe::ESTIMATOR_DIVERGED;
        }
        if obs.driver_lost {
            faults |= failsafe::DRIVER_LOST;
        }
        if obs.shutdown && !self.shutdown {
            self.shutdown = true;
            self.failsafe |= failsafe::SHUTDOWN;
        }
        let m = self.mode;
        if m.flying() || m == Mode::Armed {
            self.failsafe |= faults;
        }
        if m.flying() && obs.setpoint_lost {
            self.failsafe |= failsafe::SETPOINT_LOST;
        } else {
            self.failsafe &= !failsafe::SETPOINT_LOST;
        }
        if obs.tilted && (m.flying() || m == Mode::Armed) {
            self.failsafe |= failsafe::TILTED;
            return self.go(Mode::Disarmed, now);
        }
        let latched = self.failsafe & LATCHED != 0;
        match m {
            Mode::Disarmed => None,
            Mode::Armed => {
                if latched || self.shutdown {
                    self.go(Mode::Disarmed, now)
                } else {
                    None
                }
            }
            Mode::TakeOff | Mode::Tracking => {
                if self.shutdown {
                    self.go(Mode::Landing, now)
                } else if latched || (m == Mode::Tracking && obs.setpoint_lost) {
                    self.go(Mode::Hold, now)
                } else if m == Mode::TakeOff && obs.takeoff_done {
                    self.go(Mode::Tracking, now)
                } else if m == Mode::Tracking && obs.trajectory_done {
                    self.go(Mode::Landing, now)
                } else {
                    None
                }
            }
            Mode::Hold => {
                if self.shutdown || (latched && now - self.entered >= self.params.hold_time) {
                    self.go(Mode::Landing, now)
                } else if !latched && !obs.setpoint_lost {
                    self.go(Mode::Tracking, now)
                } else {
                    None
                }
            }
            Mode::Landing => {
                if obs.landing_done {
                    self.go(Mode::Disarmed, now)
                } else {
                    None
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ready() -> Observations {
        Observations {
            estimator_ready: true,
            ..Default::default()
        }
    }

    fn flying(m: &mut ModeMachine) {
        m.request(Request::Arm, 0.0, &ready()).unwrap();
        m.request(Request::TakeOff, 0.1, &ready()).unwrap();
        let mut o = ready();
        o.takeoff_done = true;
        assert_eq!(m.update(1.0, &o).unwrap().to, Mode::Tracking);
    }

    #[test]
    fn nominal_flight_cycle() {
        let mut m = ModeMachine::new(ModeParams::default());
        assert_eq!(m.mode(), Mode::Disarmed);
        flying(&mut m);
        assert_eq!(m.update(2.0, &ready()), None);
        let mut o = ready();
        o.trajectory_done = true;
        assert_eq!(m.update(3.0, &o).unwrap().to, Mode::Landing);
        let mut o = ready();
        o.landing_done = true;
        let t = m.update(5.0, &o).unwrap();
        assert_eq!((t.from, t.to), (Mode::Landing, Mode::Disarmed));
        assert_eq!(m.failsafe(), 0);
    }

    #[test]
    fn arming_needs_a_ready_estimator() {
        let mut m = ModeMachine::new(ModeParams::default());
        assert_eq!(
            m.request(Request::Arm, 0.0, &Observations::default()),
            Err(RequestError::NotReady)
        );
        let mut o = ready();
        o.mocap_stale = true;
        assert_eq!(m.request(Request::Arm, 0.0, &o), Err(RequestError::NotReady));
        assert!(matches!(
            m.request(Request::TakeOff, 0.0, &ready()),
            Err(RequestError::NotInThisMode(Request::TakeOff, Mode::Disarmed))
        ));
        assert_eq!(m.mode(), Mode::Disarmed);
    }

    #[test]
    fn disarm_refused_in_flight() {
        let mut m = ModeMachine::new(ModeParams::default());
        flying(&mut m);
        assert!(m.request(Request::Disarm, 2.0, &ready()).is_err());
        assert_eq!(m.mode(), Mode::Tracking);
    }

    #[test]
    fn mocap_stale_holds_then_lands_within_hold_time() {
        let mut m = ModeMachine::new(ModeParams { hold_time: 1.0 });
        flying(&mut m);
        let mut o = ready();
        o.mocap_stale = true;
        assert_eq!(m.update(10.0, &o).unwrap().to, Mode::Hold);
        assert_ne!(m.failsafe() & failsafe::MOCAP_STALE, 0);
        // Motion capture comes back: the failsafe stays latched, still holding.
        assert_eq!(m.update(10.5, &ready()), None);
        assert_eq!(m.mode(), Mode::Hold);
        assert_eq!(m.update(10.999, &ready()), None);
        assert_eq!(m.update(11.0, &ready()).unwrap().to, Mode::Landing);
        let mut o = ready();
        o.landing_done = true;
        assert_eq!(m.update(12.0, &o).unwrap().to, Mode::Disarmed);
        // Latched until the next arming.
        assert_ne!(m.failsafe() & failsafe::MOCAP_STALE, 0);
        m.request(Request::Arm, 13.0, &ready()).unwrap();
        assert_eq!(m.failsafe(), 0);
    }

    #[test]
    fn driver_lost_on_the_ground_disarms() {
        let mut m = ModeMachine::new(ModeParams::default());
        m.request(Request::Arm, 0.0, &ready()).unwrap();
        let mut o = ready();
        o.driver_lost = true;
        assert_eq!(m.update(0.5, &o).unwrap().to, Mode::Disarmed);
        assert_ne!(m.failsafe() & failsafe::DRIVER_LOST, 0);
    }

    #[test]
    fn setpoint_loss_holds_and_resumes() {
        let mut m = ModeMachine::new(ModeParams::default());
        flying(&mut m);
        let mut o = ready();
        o.setpoint_lost = true;
        assert_eq!(m.update(5.0, &o).unwrap().to, Mode::Hold);
        assert_eq!(m.update(9.0, &o), None, "a setpoint loss never lands by itself");
        assert_eq!(m.update(9.5, &ready()).unwrap().to, Mode::Tracking);
        assert_eq!(m.failsafe() & failsafe::SETPOINT_LOST, 0);
    }

    #[test]
    fn shutdown_lands_then_exits() {
        let mut m = ModeMachine::new(ModeParams::default());
        flying(&mut m);
        let mut o = ready();
        o.shutdown = true;
        assert_eq!(m.update(5.0, &o).unwrap().to, Mode::Landing);
        assert!(!m.exit_requested());
        assert_eq!(m.request(Request::Arm, 5.1, &ready()), Err(RequestError::ShuttingDown));
        let mut o = ready();
        o.landing_done = true;
        m.update(7.0, &o);
        assert!(m.exit_requested());
    }

    #[test]
    fn shutdown_on_the_ground_disarms_at_once() {
        let mut m = ModeMachine::new(ModeParams::default());
        m.request(Request::Arm, 0.0, &ready()).unwrap();
        let mut o = ready();
        o.shutdown = true;
        assert_eq!(m.update(0.1, &o).unwrap().to, Mode::Disarmed);
        assert!(m.exit_requested());
    }

    #[test]
    fn a_tilted_drone_disarms_at_once_from_every_mode() {
        for target in [Mode::TakeOff, Mode::Tracking, Mode::Hold, Mode::Landing, Mode::Armed] {
            let mut m = ModeMachine::new(ModeParams::default());
            m.request(Request::Arm, 0.0, &ready()).unwrap();
            if target != Mode::Armed {
                m.request(Request::TakeOff, 0.1, &ready()).unwrap();
            }
            match target {
                Mode::Tracking => {
                    let mut o = ready();
                    o.takeoff_done = true;
                    m.update(0.2, &o);
                }
                Mode::Hold => {
                    let mut o = ready();
                    o.mocap_stale = true;
                    m.update(0.2, &o);
                }
                Mode::Landing => {
                    m.request(Request::Land, 0.2, &ready()).unwrap();
                }
                _ => {}
            }
            assert_eq!(m.mode(), target);
            let mut o = ready();
            o.tilted = true;
            let t = m.update(0.3, &o).unwrap();
            assert_eq!((t.from, t.to), (target, Mode::Disarmed));
            assert_ne!(m.failsafe() & failsafe::TILTED, 0);
            // Latched until the next arming; disarmed stays disarmed.
            assert_eq!(m.update(0.4, &ready()), None);
            assert_ne!(m.failsafe() & failsafe::TILTED, 0);
            m.request(Request::Arm, 0.5, &ready()).unwrap();
            assert_eq!(m.failsafe(), 0);
        }
        // Disarmed on the ground, a tilt (a robot lying on its side) changes nothing.
        let mut m = ModeMachine::new(ModeParams::default());
        let mut o = ready();
        o.tilted = true;
        assert_eq!(m.update(0.1, &o), None);
        assert_eq!(m.failsafe(), 0);
    }

    #[test]
    fn wire_values_round_trip() {
        for k in 0..6 {
            assert_eq!(Mode::from_u32(k).unwrap() as u32, k);
        }
        assert_eq!(Mode::from_u32(6), None);
    }
}
