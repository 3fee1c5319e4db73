//! `fpr-sim`: simulator of flying parallel robots.
//!
//! * [`plant`] — the robot as an independent rapier3d (f64) multibody built from any
//!   [`fpr_core::Model`]: free-floating first body, revolute/spherical joints, rotor
//!   thrusts and drag moments as external forces, state read back in the model's
//!   generalized coordinates.
//! * [`trim`] — rotor speeds and drone attitudes that hold a robot still (static hover).
//! * [`sensors`] — IMU (1 kHz) and motion capture (250 Hz, latency, dropouts) per drone,
//!   seeded, from the plant's ground truth (for [`fpr_core::estimation`]).
//! * [`actuator`] — motor lag and delay, rotor limits, thrust drift, aerodynamic drag.
//! * [`sensing`] — what the controller sees ([`sensing::Sensing`] modes).
//! * [`scenario`] — scenarios as data (`scenarios/*.toml`), embedded defaults.
//! * [`sim`] — the 1 kHz lock-step closed loop and the T4.6 error table.
//! * [`log`] — MCAP logs for Foxglove.
//! * [`run`] — a whole flight (progress, logging), as the `fpr fly` command runs it.
//! * `live` (feature `live`, default) — the flight streamed to Foxglove while it runs
//!   (`fpr fly --live`).
//! * [`dispersion`], [`campaign`] — Monte Carlo campaigns: dispersions of the plant,
//!   actuators, sensing and start, one row per flight (`fpr campaign`).
//! * [`sitl`] — the simulator as the hardware driver of `fpr-daemon` (`fpr-sitl`).
//! * [`rig`] — the daemon's flight core in process against the plant (no IPC).
//! * [`export_rust`], [`export_replay`] — a robot file as Rust and a recorded flight, for
//!   the firmware of `crates/fpr-firmware` (`fpr export rust`, `fpr export replay`).
//!
//! The core model is re-exported as [`core`].

pub use fpr_core as core;

pub mod actuator;
pub mod campaign;
pub mod cli;
mod convert;
pub mod dispersion;
pub mod export_replay;
pub mod export_rust;
pub mod identify;
pub mod identify_whole;
#[cfg(feature = "live")]
pub mod live;
pub mod log;
pub mod log_read;
pub mod log_scan;
pub mod plant;
pub mod report;
#[cfg(feature = "sitl")]
pub mod rig;
pub mod rng;
pub mod run;
pub mod scenario;
pub mod sensing;
pub mod sensors;
pub mod sim;
#[cfg(feature = "sitl")]
pub mod sitl;
pub mod trim;
pub mod wrench;

pub use plant::{Floor, Plant, PlantError, PlantOptions, PlantState, PushError};
