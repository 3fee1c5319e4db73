//! The thesis's controllers (§2.4, §3.2.5–§3.2.6) and their building blocks.
//!
//! Every controller follows the same pattern: `Params` (gains and limits,
//! validated), `State` (integrators, filters, estimates; `reset()`), `Status`
//! (internal signals for logging) and a `step(&Params, &mut State, setpoint,
//! estimate, dt)` that neither allocates nor panics.

pub mod adaptive;
pub mod butterworth;
pub mod cascade;
pub mod pid;
pub mod rotor_command;
pub mod sliding_mode;
pub mod thrust_direction;
pub mod trajectory;
pub mod two_drone;
