//! Identification of the dynamic parameters (thesis §4.2, E4.1–E4.25), generalised to the
//! whole robot.
//!
//! * [`rigid_body`]: Newton–Euler of one body about its frame origin, linear in Khalil's
//!   ten standard parameters (E4.2–E4.3);
//! * [`drone`]: the model of one quadrotor flying alone, `m_d d_m + D χ = D_k k` (E4.9),
//!   stacked as E4.10–E4.11;
//! * [`robot`]: the regressor `W(x, ẋ, ẍ)` of any robot file, `W χ = M q̈ + c` (gravity in
//!   `c`), and the rotor side `W_k(x, Ω)` linear in each drone's `k_t`, `k_d`;
//! * [`base`]: base parameters (rank-revealing QR on random samples), with the report of
//!   which parameters are identifiable alone, in groups, or not at all;
//! * [`estimation`]: TLS (E4.14–E4.18), its standard deviations (E4.19–E4.23), ordinary
//!   LS, weighted TLS (E4.24) and essential parameters;
//! * [`decimation`]: zero-phase low-pass filtering and decimation of every column;
//! * [`rng`]: a seeded generator (no `std` randomness).
//!
//! Typical use (the data pipeline builds `A`, `b` from logs; here from the regressors):
//! for a drone, [`drone::drone_system`] → [`decimation::decimate`] the columns →
//! [`estimation::essential_parameters`] or [`estimation::wtls`] with the direction blocks.

pub mod base;
pub mod decimation;
pub mod drone;
pub mod estimation;
pub mod rigid_body;
pub mod rng;
pub mod robot;
