//! The inverse dynamic identification model of one quadrotor flying alone (§4.2.1–§4.2.3):
//! `m_d d_m + D χ = D_k k` (E4.9), with
//! `χ = [MX MY MZ XX YY ZZ XY XZ YZ]` (the thesis's order, [`DRONE_PARAMETERS`]),
//! `k = [k_t k_d]`, and the mass `m_d` known.
//!
//! Frame and conventions: everything is in the drone frame `F_d` of origin `O_d` (the
//! point whose motion is measured; the centre of mass need not be there — that is what
//! `MX, MY, MZ` capture). The standard parameters are Khalil's: first moments
//! `ms = m·O_dG` and inertia about `O_d`, in `F_d`. E4.9 is the rigid-body
//! Newton–Euler equation of [`super::rigid_body`] (E4.2–E4.3) with the rotor wrench
//! `Q Ω` of E1.3–E1.4 on the right-hand side:
//!
//! * `d_m = [f_s; 0]`, `f_s = ᵈξ̈ − ᵈR_o g` the specific force (m/s², `F_d`); with
//!   `R = R_z(ψ)R_y(θ)R_x(φ)` and `g = [0 0 −g]` it is
//!   `[a_x − g sθ, a_y + g sφ cθ, a_z + g cφ cθ]`, as printed;
//! * `D` = the columns `MX … YZ` of the body regressor (6 × 9);
//! * `D_k` (6 × 2): `k_t` column `[0, 0, Σ Ω_j, Σ y_j Ω_j, −Σ x_j Ω_j, 0]`, `k_d` column
//!   `[0, 0, 0, 0, 0, −Σ s_j Ω_j]`, with `Ω_j = ω_j²` (rad²/s²), `(x_j, y_j)` the rotor
//!   positions ([`crate::model::Rotors::positions`], `±d/2`) and `s_j` the spins.
//!
//! Misprints found in §4.2 (checked by the tests of `tests/identification.rs`):
//! * E4.3 prints `ms × ᵈξ_d`; it is the acceleration `ms × ᵈξ̈`.
//! * E4.9's `D_k` prints `d(−ω₁² − ω₃² + ω₂² + ω₄²)` for the roll moment: with `d` the
//!   side of the rotor square (E1.3) the lever arm is `d/2` (E1.3 has `k_t d/2`).
//! * The printed `D` is garbled (a 12 × 6 array; the layout of the 6 × 9 matrix was
//!   lost); its readable entries agree with the regressor here.
//! * §4.2.1 refers to `T_d` of E2.19, a matrix of the Bryant (x-y-z) angles, while
//!   the drone's angles there are `R = R_z(ψ)R_y(θ)R_x(φ)`: [`zyx_body_rates`] gives the
//!   matching `T` and `Ṫ` (E4.1, E4.5).

use super::rigid_body::{BodyRegressor, body_regressor_into};
use crate::fmath::sin_cos;
use crate::model::Rotors;
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, Vector3, Vector6};

/// Names of the drone's unknown parameters `χ_k = [k_t, k_d, χ]` of E4.10, in order.
/// Units: N·s²/rad² (k_t), N·m·s²/rad² (k_d), kg·m (MX, MY, MZ), kg·m² (the inertias).
pub const DRONE_PARAMETERS: [&str; 11] = ["k_t", "k_d", "MX", "MY", "MZ", "XX", "YY", "ZZ", "XY", "XZ", "YZ"];

/// Column of the body regressor (Khalil order) for each entry of the thesis's `χ`.
const CHI_FROM_KHALIL: [usize; 9] = [6, 7, 8, 0, 3, 5, 1, 2, 4];

/// Names of the six rows (directions) of E4.9, for reports: force x, y, z (N), moment
/// x, y, z (N·m), in `F_d`.
pub const DIRECTIONS: [&str; 6] = ["F_x", "F_y", "F_z", "m_x", "m_y", "m_z"];

/// One sample of the motion of the drone and of its rotors, in `F_d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroneSample {
    /// Specific force `ᵈξ̈ − ᵈR_o g` of `O_d` (what an accelerometer at `O_d` reads), m/s².
    pub specific_force: Vector3<f64>,
    /// Angular velocity `ᵈω`, rad/s.
    pub omega: Vector3<f64>,
    /// Angular acceleration `ᵈω̇`, rad/s².
    pub omega_dot: Vector3<f64>,
    /// Squared rotor speeds `Ω = [ω₁², …, ω₄²]`, rad²/s², in the thesis's rotor numbering.
    pub omega_sq: [f64; 4],
}

/// The terms of E4.9 at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroneRows {
    /// `d_m` (6): multiplies the mass.
    pub d_m: Vector6<f64>,
    /// `D` (6 × 9): multiplies `χ = [MX MY MZ XX YY ZZ XY XZ YZ]`.
    pub d: SMatrix<f64, 6, 9>,
    /// `D_k` (6 × 2): multiplies `k = [k_t, k_d]`.
    pub d_k: SMatrix<f64, 6, 2>,
}

/// Why a drone identification system could not be built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DroneSystemError {
    /// A value of sample `sample` is NaN or infinite (`field` names it).
    NonFinite {
        /// Index of the sample.
        sample: usize,
        /// `specific_force`, `omega`, `omega_dot` or `omega_sq`.
        field: &'static str,
    },
    /// A squared rotor speed is negative.
    NegativeOmegaSquared {
        /// Index of the sample.
        sample: usize,
        /// Rotor (0-based, thesis numbering − 1).
        rotor: usize,
    },
    /// The mass is not positive and finite, kg.
    Mass(f64),
    /// No sample.
    Empty,
}

impl core::fmt::Display for DroneSystemError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite { sample, field } => write!(f, "sample {sample}: `{field}` is not finite"),
            Self::NegativeOmegaSquared { sample, rotor } => {
                write!(f, "sample {sample}: squared speed of rotor {} is negative", rotor + 1)
            }
            Self::Mass(m) => write!(f, "mass {m} kg must be positive and finite"),
            Self::Empty => f.write_str("no sample"),
        }
    }
}

impl core::error::Error for DroneSystemError {}

fn check_sample(i: usize, s: &DroneSample) -> Result<(), DroneSystemError> {
    let nf = |field| DroneSystemError::NonFinite { sample: i, field };
    if !s.specific_force.iter().all(|v| v.is_finite()) {
        return Err(nf("specific_force"));
    }
    if !s.omega.iter().all(|v| v.is_finite()) {
        return Err(nf("omega"));
    }
    if !s.omega_dot.iter().all(|v| v.is_finite()) {
        return Err(nf("omega_dot"));
    }
    for (j, w) in s.omega_sq.iter().enumerate() {
        if !w.is_finite() {
            return Err(nf("omega_sq"));
        }
        if *w < 0.0 {
            return Err(DroneSystemError::NegativeOmegaSquared { sample: i, rotor: j });
        }
    }
    Ok(())
}

/// The terms of E4.9 at one sample (no check of the values; see [`drone_system`]).
pub fn drone_rows(rotors: &Rotors, s: &DroneSample) -> DroneRows {
    let mut y = BodyRegressor::zeros();
    body_regressor_into(&s.specific_force, &s.omega, &s.omega_dot, &mut y);
    let mut d = SMatrix::<f64, 6, 9>::zeros();
    for (c, &k) in CHI_FROM_KHALIL.iter().enumerate() {
        d.set_column(c, &y.column(k));
    }
    let mut d_k = SMatrix::<f64, 6, 2>::zeros();
    for j in 0..4 {
        let (p, w) = (rotors.positions[j], s.omega_sq[j]);
        d_k[(2, 0)] += w;
        d_k[(3, 0)] += p[1] * w;
        d_k[(4, 0)] -= p[0] * w;
        d_k[(5, 1)] -= rotors.params.spin[j] as f64 * w;
    }
    DroneRows {
        d_m: y.column(9).into_owned(),
        d,
        d_k,
    }
}

/// A stacked linear identification system `A x ≈ b` with a direction label per row.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearSystem {
    /// Regressor of the unknowns, `r × n`.
    pub a: DMatrix<f64>,
    /// Known side, `r`.
    pub b: DVector<f64>,
    /// Block (direction) of each row, `0..n_blocks`, for [`super::estimation::wtls`].
    pub blocks: alloc::vec::Vec<usize>,
}

/// Stacks E4.10, `[−D_k  D] χ_k = −m_d d_m`, over `samples`: `a` is `6N × 11` with columns
/// [`DRONE_PARAMETERS`], `b = −m_d d_m`. Rows are grouped by direction as in E4.11
/// (rows `iN .. (i+1)N` are direction `i` of [`DIRECTIONS`]; `blocks[row] = i`).
pub fn drone_system(rotors: &Rotors, mass: f64, samples: &[DroneSample]) -> Result<LinearSystem, DroneSystemError> {
    if !(mass.is_finite() && mass > 0.0) {
        return Err(DroneSystemError::Mass(mass));
    }
    let n = samples.len();
    if n == 0 {
        return Err(DroneSystemError::Empty);
    }
    let mut a = DMatrix::zeros(6 * n, 11);
    let mut b = DVector::zeros(6 * n);
    let mut blocks = alloc::vec![0; 6 * n];
    for (i, s) in samples.iter().enumerate() {
        check_sample(i, s)?;
        let r = drone_rows(rotors, s);
        for dir in 0..6 {
            let row = dir * n + i;
            a[(row, 0)] = -r.d_k[(dir, 0)];
            a[(row, 1)] = -r.d_k[(dir, 1)];
            for c in 0..9 {
                a[(row, 2 + c)] = r.d[(dir, c)];
            }
            b[row] = -mass * r.d_m[dir];
            blocks[row] = dir;
        }
    }
    Ok(LinearSystem { a, b, blocks })
}

/// `T`, `Ṫ` of the §4.2.1 angles: `R = R_z(ψ)R_y(θ)R_x(φ)` with `η = [ψ, θ, φ]`
/// (the thesis's order there), body angular velocity `ᵈω = T(η) η̇` (E4.1) and
/// `ᵈω̇ = Ṫ η̇ + T η̈` (E4.5). Returns `(ᵈω, ᵈω̇)` in rad/s, rad/s².
/// `T = [[−sθ, 0, 1], [sφ cθ, cφ, 0], [cφ cθ, −sφ, 0]]`, singular at `θ = ±π/2`.
pub fn zyx_body_rates(
    eta: &Vector3<f64>,
    eta_dot: &Vector3<f64>,
    eta_ddot: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let (st, ct) = sin_cos(eta[1]);
    let (sf, cf) = sin_cos(eta[2]);
    let (td, fd) = (eta_dot[1], eta_dot[2]);
    let t = Matrix3::new(-st, 0.0, 1.0, sf * ct, cf, 0.0, cf * ct, -sf, 0.0);
    let t_dot = Matrix3::new(
        -ct * td,
        0.0,
        0.0,
        cf * ct * fd - sf * st * td,
        -sf * fd,
        0.0,
        -sf * ct * fd - cf * st * td,
        -cf * fd,
        0.0,
    );
    (t * eta_dot, t_dot * eta_dot + t * eta_ddot)
}

/// A [`DroneSample`] from motion-capture quantities (the MOCAP route of §4.2.2):
/// world acceleration `ᵒξ̈` of `O_d` (m/s²), gravity `ᵒg` (m/s², e.g. `[0, 0, −9.81]`),
/// angles `η = [ψ, θ, φ]` of `R = R_z(ψ)R_y(θ)R_x(φ)` and their first two derivatives
/// (E4.4, E4.1, E4.5), and the squared rotor speeds.
pub fn sample_from_mocap(
    acc_world: &Vector3<f64>,
    gravity: &Vector3<f64>,
    eta: &Vector3<f64>,
    eta_dot: &Vector3<f64>,
    eta_ddot: &Vector3<f64>,
    omega_sq: [f64; 4],
) -> DroneSample {
    let r = crate::rotation::zyx(eta[0], eta[1], eta[2]);
    let (omega, omega_dot) = zyx_body_rates(eta, eta_dot, eta_ddot);
    DroneSample {
        specific_force: r.transpose() * (acc_world - gravity),
        omega,
        omega_dot,
        omega_sq,
    }
}

/// The map from the unknowns of [`drone_system`] ([`DRONE_PARAMETERS`]) to the drone's
/// standard parameters, with its measured `mass`, for
/// [`super::consistent::consistent_ls`].
pub fn drone_body_map(mass: f64) -> super::consistent::BodyMap {
    // Khalil order [XX XY XZ YY YZ ZZ MX MY MZ M] ← unknowns [k_t k_d MX MY MZ XX YY ZZ XY XZ YZ].
    let mut fixed = [0.0; 10];
    fixed[9] = mass;
    super::consistent::BodyMap {
        columns: [
            Some(5),
            Some(8),
            Some(9),
            Some(6),
            Some(10),
            Some(7),
            Some(2),
            Some(3),
            Some(4),
            None,
        ],
        fixed,
    }
}
