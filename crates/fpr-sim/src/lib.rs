//! `fpr-sim`: simulator of flying parallel robots.
//!
//! * [`plant`] — the robot as an independent rapier3d (f64) multibody built from any
//!   [`fpr_core::Model`]: free-floating first body, revolute/spherical joints, rotor
//!   thrusts and drag moments as external forces, state read back in the model's
//!   generalized coordinates.
//! * [`trim`] — rotor speeds and drone attitudes that hold a robot still (static hover).
//!
//! Sensors, closed-loop scenarios, logs and the `fpr` command arrive with their own issues.
//! The core model is re-exported as [`core`].

pub use fpr_core as core;

mod convert;
pub mod plant;
pub mod trim;

pub use plant::{Plant, PlantError, PlantOptions, PlantState};
