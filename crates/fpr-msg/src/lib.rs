//! # fpr-msg — the message contract of fpr
//!
//! What every side of the shared-memory link agrees on — the daemon, the hardware or
//! simulator drivers (`fpr-sitl`), pilots, the Python package and the coming firmware —
//! without depending on the daemon (as PX4 keeps its `msg/` apart from the modules and
//! iceoryx2's examples keep their payloads in a library both sides import):
//!
//! * [`messages`] — every `#[repr(C)]`, `Copy` payload with its versioned type name;
//! * [`Mode`] — the flight modes, as the messages carry them (`u32`);
//! * [`services`] — the service names, their table and the iceoryx2 settings every
//!   process opens them with;
//! * [`clock`] — `CLOCK_MONOTONIC`, the clock of the messages' stamps.
//!
//! `fpr_daemon::{messages, services}` and `fpr_daemon::mode::Mode` re-export these.

pub mod clock;
pub mod messages;
pub mod services;

use core::fmt;

/// Flight mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum Mode {
    /// Motors stopped (0 rad/s).
    #[default]
    Disarmed = 0,
    /// On the ground, rotors at idle speed.
    Armed = 1,
    /// Climbing to the start of the reference.
    TakeOff = 2,
    /// Following the trajectory or the setpoint stream.
    Tracking = 3,
    /// Holding the reference still (failsafe or setpoint loss).
    Hold = 4,
    /// Descending to the ground, then disarming.
    Landing = 5,
}

impl Mode {
    /// From the wire value.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::Disarmed,
            1 => Self::Armed,
            2 => Self::TakeOff,
            3 => Self::Tracking,
            4 => Self::Hold,
            5 => Self::Landing,
            _ => return None,
        })
    }

    /// Whether the robot may be airborne (the controller runs).
    pub fn flying(self) -> bool {
        matches!(self, Self::TakeOff | Self::Tracking | Self::Hold | Self::Landing)
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Disarmed => "disarmed",
            Self::Armed => "armed",
            Self::TakeOff => "takeoff",
            Self::Tracking => "tracking",
            Self::Hold => "hold",
            Self::Landing => "landing",
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
