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
//! * [`consistent`]: least squares under the physical-consistency LMI of every body
//!   (ADMM, `no_std`), and `consistent_clarabel` (`std` feature): the same problem by
//!   clarabel's interior point on the LMI's supporting half-spaces (cutting planes);
//! * [`decimation`]: zero-phase low-pass filtering and decimation of every column;
//! * [`rng`]: a seeded generator (no `std` randomness);
//! * [`ahrs`]: the attitude filter of annex B.1 (Mahony's complementary filter with gyro
//!   bias estimation, gyro + accelerometer, optional magnetometer);
//! * [`flight_data`]: the two data sources of §4.2.2 turned into identification samples —
//!   motion capture (zero-phase Butterworth + central differences, twice) and IMU
//!   (specific force, bias-corrected gyro from the AHRS, filtered derivative of `ω`),
//!   for one drone ([`drone::DroneSample`]) or the whole robot (`x, ẋ, ẍ`), with the
//!   same filter on the rotor inputs, and the block-wise parallel decimation of a
//!   stacked system ([`flight_data::decimate_system`]);
//! * [`windowed`]: one drone identified on sliding windows (the battery's `k_t` drift).
//!
//! Typical use (the data pipeline builds the samples from logs):
//! * one drone: [`flight_data::drone_from_mocap`] or [`flight_data::drone_from_imu`]
//!   (time-stamped rows → [`drone::DroneSample`]s) → [`drone::drone_system`]
//!   (`A = [−D_k D]`, `b = −m_d d_m`, E4.10) → [`flight_data::decimate_system`] (every
//!   column, block by block) →
//!   [`estimation::essential_parameters`], [`estimation::tls`] or [`estimation::wtls`]
//!   with the direction blocks;
//! * whole robot: [`robot::RobotRegressor::stack_random`] → [`base::base_parameters`]
//!   (report: [`base::BaseParameters::report`]); per log, [`flight_data::robot_from_mocap`]
//!   (`x` rows → `x, ẋ, ẍ`, filtered `Ω`) →
//!   [`robot::RobotRegressor::stack_observations`] (`[W  −W_k]`), keep the base columns,
//!   fix the known scale with [`estimation::split_known`] (e.g. the total mass, the base
//!   parameter led by the first massive body's `M`), then the estimators.
//!
//! Physical consistency: [`rigid_body::pseudo_inertia`] / [`rigid_body::consistency_margin`]
//! (the LMI `J ⪰ 0` of Wensing–Kim–Slotine 2017) and [`consistent::consistent_ls`]
//! (the least-squares residual under that LMI; [`drone::drone_body_map`] maps a drone
//! system's unknowns to its body).
//!
//! ## Misprints and departures found in §4.2 (each checked by a test)
//! * E4.3: `ms × ᵈξ_d` is `ms × ᵈξ̈` (the acceleration of `O_d`).
//! * E4.9, `D_k`: the roll and pitch rows need the lever arm `d/2` (E1.3), not `d`.
//! * E4.9, `D`: printed as a garbled 12 × 6 array; re-derived as 6 × 9 ([`drone`]).
//! * §4.2.1 cites `T_d` of E2.19 (Bryant x-y-z angles) for `R = R_z(ψ)R_y(θ)R_x(φ)`:
//!   [`drone::zyx_body_rates`] gives the `T`, `Ṫ` of that convention.
//! * E4.24 as printed gives `s_min = 0` (infinite weight) for every direction block of a
//!   drone (structurally zero or cancelling columns): [`estimation::wtls`] takes the
//!   smallest structurally non-zero singular value and the block's rank.
//! * §4.2.4 removes "the parameter with the largest standard deviation": we remove the
//!   largest *relative* one (E4.23), consistent with the stopping criterion.
//! * §4.2.1 says the IMU measures `ᵈξ̈ + R_d⁻¹ ᵒg`; with `ᵒg = [0 0 −g]` the specific
//!   force is `ᵈξ̈ − R_d⁻¹ ᵒg` (as §4.2.2 and E2.6 of annex B.2 write it). §4.2.2 item 1
//!   calls the angular acceleration `ᵒω̂`, obtained from `ᵒω`: it is `ᵈω̇` from `ᵈω`
//!   (body frame, E4.2–E4.3). Annex B.1's misprints: see [`ahrs`].
//! * The thesis's §4.2.4 says `j = 1, …, 11`: with `n_t = 12` (11 unknowns + the
//!   mass column) — consistent with E4.14, where `n_t` counts the known column too.

pub mod ahrs;
pub mod base;
pub mod consistent;
#[cfg(feature = "std")]
pub mod consistent_clarabel;
pub mod decimation;
pub mod drone;
pub mod estimation;
pub mod flight_data;
pub mod rigid_body;
pub mod rng;
pub mod robot;
pub mod windowed;
