//! `fpr-sim`: simulator of flying parallel robots.
//!
//! * [`plant`] — the robot as an independent rapier3d (f64) multibody built from any
//!   [`fpr_core::Model`]: free-floating first body, revolute/spherical joints, rotor
//!   thrusts and drag moments as external forces, state read back in the model's
//!   generalized coordinates.
//! * [`trim`] — rotor speeds and drone attitudes that hold a robot still (static hover).
//! * [`sensors`] — IMU (1 kHz) and motion capture (250 Hz, latency, dropouts) per drone,
//!   seeded, from the plant's ground truth (for [`fpr_core::estimation`]).
//!
//! Sensors, closed-loop scenarios, logs and the `fpr` command arrive with their own issues.
//! The core model is re-exported as [`core`].

pub use fpr_core as core;

mod convert;
pub mod plant;
pub mod sensors;
pub mod trim;

pub use plant::{Plant, PlantError, PlantOptions, PlantState};
