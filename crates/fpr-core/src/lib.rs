//! # fpr-core — models of flying parallel robots
//!
//! A *flying parallel robot* is a passive articulated mechanism moved by the
//! quadrotors attached to it (D. Six, *Conception et commande de robots
//! parallèles volants*, ECN 2018 — "the thesis"; equation numbers such as
//! E2.17 are the thesis's own).
//!
//! This crate is `#![no_std]` (+ `alloc`): pure math, no clocks, no I/O.
//! It follows the Pinocchio split between constants and workspace:
//!
//! * [`Model`] — constants of one robot (DHKK tree, inertias, drones), built
//!   from a [`description::RobotDescription`] (parsed from `robots/*.toml` by
//!   [`parse`] behind the `std` feature);
//! * [`Data`] — a workspace preallocated for one model;
//! * free functions `f(&Model, &mut Data, …)` that check sizes first and never
//!   allocate: [`kinematics`], [`dynamics`], [`decoupled`], [`attitude`],
//!   [`full_model`].
//!
//! Plus [`allocation`] (rotor wrench maps), [`geometry`] (what to draw of a robot) and
//! [`urdf`] (export as a URDF file for ROS tools, Pinocchio, Foxglove), [`two_drone`] (closed-form
//! geometric model of the Biglide-like robot), [`singularity`], and [`control`]: the
//! thesis's controllers (chapter-2 cascade with PID or adaptive outer loop, the
//! two-drone controller with or without the extra pivot), Butterworth filters with
//! consistent derivatives and polynomial trajectories.
//!
//! ## Example
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use fpr_core::control::cascade::{self, CascadeEstimate, CascadeSetpoint, CascadeState};
//! let (model, file) = fpr_core::parse::load("../../robots/three_drones.toml")?;
//! let mut data = fpr_core::Data::new(&model); // preallocated workspace
//! let q = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.5, -0.5, -0.5]; // x y z φ θ ψ q1 q2 q3
//! let zero = [0.0; 9];
//! fpr_core::decoupled::evaluate(&model, &mut data, &q, &zero, &zero, &zero)?; // no allocation
//! assert_eq!(data.m_t.shape(), (9, 9));
//!
//! // One tick of the thesis's cascade controller (gains from the file's [controller]).
//! let params = fpr_core::parse::cascade_params(&file, &model, 1e-3, "three_drones.toml")?;
//! let mut state = CascadeState::new(&model);
//! let z3 = [0.0; 3];
//! let setpoint = CascadeSetpoint { q: &q, qd: &zero, qdd: &zero, psi: &z3, psi_d: &z3, psi_dd: &z3 };
//! let estimate = CascadeEstimate { q: &q, qd: &zero, eta: &zero, eta_dot: &zero };
//! let flags = cascade::step(&params, &model, &mut state, &setpoint, &estimate, 1e-3);
//! assert!(!flags.invalid_input);
//! let omega: Vec<[f64; 4]> = state.rotor_speeds().collect(); // rad/s per rotor
//! assert!(omega.iter().flatten().all(|w| (100.0..=1000.0).contains(w)));
//! # Ok(())
//! # }
//! ```
//!
//! ## Conventions
//! * World frame `F_o`, `z_o` up, gravity `[0, 0, −g]`; SI units, radians.
//! * Matrices are nalgebra column-major; vectors of generalized coordinates
//!   follow the order of the robot file's `coordinates` list.
//! * Body frames are Khalil–Kleinfinger modified Denavit–Hartenberg (DHKK)
//!   frames; body inertial parameters are Khalil's standard parameters
//!   (first moments `MS = m·OG` and inertia about the frame origin, in the
//!   body frame).
//! * Rotations: each function says which convention it uses
//!   ([`rotation::bryant_xyz`] for chapter 2, [`rotation::zyx`] for §3.2).

#![no_std]
#![warn(missing_docs)]

extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod allocation;
pub mod attitude;
pub mod control;
pub mod data;
pub mod decoupled;
pub mod description;
pub mod dynamics;
pub mod error;
pub mod estimation;
#[cfg(feature = "std")]
mod expr;
pub mod fmath;
pub mod full_model;
pub mod geometry;
pub mod identification;
pub mod kinematics;
pub mod linalg;
pub mod model;
#[cfg(feature = "std")]
pub mod parse;
pub mod rotation;
pub mod singularity;
pub mod spatial;
pub mod two_drone;
pub mod urdf;

pub use data::Data;
pub use error::{DimensionError, ModelError};
pub use model::Model;

/// Standard gravity used when a robot file does not give one, m/s².
pub const STANDARD_GRAVITY: f64 = 9.81;
