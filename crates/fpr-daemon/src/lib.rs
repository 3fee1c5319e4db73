//! `fpr-daemon`: the real-time flight process beside the hardware drivers.
//!
//! It subscribes to the sensor services (motion capture, IMUs) over iceoryx2 shared
//! memory, runs the estimator and the controller of `fpr-core` at 1 kHz and publishes
//! the motor commands; a mode machine with failsafes decides what the controller
//! tracks. No control law lives here: it only wires `fpr-core` to shared memory.
//!
//! * [`daemon`] — the process: the iceoryx2 loop around [`flight::Flight`];
//! * [`flight`] — sensor samples in, one tick, motor commands out (no I/O);
//! * [`messages`] — every message type (shared with drivers, simulator and Python);
//! * [`services`] — service names and how every process opens them;
//! * [`mode`] — the mode machine and failsafes (pure);
//! * [`land`] — when a landing has landed (pure);
//! * [`validate`] — sensor sample rejection and counters (pure);
//! * [`schedule`] — the loop's deadline arithmetic (pure);
//! * [`reference`] — take-off, landing and hold references (pure);
//! * [`config`] — the configuration file;
//! * [`log`] — the MCAP log thread;
//! * `live` (feature `live`, default) — the log streamed to Foxglove (`--foxglove`);
//! * [`clock`] — `CLOCK_MONOTONIC`;
//! * [`realtime`] — `SCHED_FIFO`, CPU affinity, locked memory, timer slack.

pub use fpr_core as core;

pub mod clock;
pub mod config;
pub mod daemon;
pub mod flight;
pub mod land;
#[cfg(feature = "live")]
pub mod live;
pub mod log;
/// The messages (defined in `fpr_msg`, the message contract).
pub use fpr_msg::messages;
pub mod mode;
pub mod realtime;
pub mod reference;
pub mod schedule;
/// The services and their settings (defined in `fpr_msg`).
pub use fpr_msg::services;
pub mod validate;
