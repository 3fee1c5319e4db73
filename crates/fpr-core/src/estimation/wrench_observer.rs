//! External generalized forces on `q_p` by a generalized-momentum observer (De Luca's
//! residual: A. De Luca, R. Mattone, "Sensorless robot collision detection and hybrid
//! force/motion control", ICRA 2005) on the decoupled model of chapter 2, and their
//! wrench at a point of the robot (issue 17 §1).
//!
//! # Model and derivation
//! The decoupled model (E2.17, [`crate::decoupled`]) with an unknown external
//! generalized force `τ_e` on `q_p`:
//!
//! `M_t(q) q̈_p + c_t(q, q̇) = τ + τ_e`, `τ = J_pᵀ F` (E2.17, E2.25: `F` the force-axis
//! components of the drones' thrust vectors `R_r f_z`, each acting at its joint point
//! `O_i`; the controllers build the same map as `ν = J_pᵀ ν_J`, E2.29),
//!
//! where `c_t = C(q, q̇) q̇ + g(q)` is what [`crate::decoupled::lumped_bias`] computes
//! (recursive Newton–Euler with `q̈ = 0`, gravity on): the Coriolis/centrifugal *vector*
//! and gravity together, not the matrix `C`. The momentum `p = M_t q̇_p` obeys
//!
//! `ṗ = Ṁ_t q̇_p + M_t q̈_p = τ + τ_e − β`, `β = c_t − Ṁ_t q̇_p`.
//!
//! With a Christoffel `C` (so that `Ṁ_t = C + Cᵀ`, annex A.2's Lagrange form),
//! `β = g − Cᵀ q̇_p` — the `β` of De Luca's residual `p̂̇ = τ + Cᵀq̇ − g + r` — but `β` is
//! unique and needs no `C`: only `c_t` (which we have) and `Ṁ_t q̇_p`. `Ṁ_t` is the
//! derivative of `M_t(q(t))` along the motion, i.e. the directional derivative of `M_t`
//! along `q̇` (it does not depend on `q̈`), evaluated here by a central difference of two
//! composite-rigid-body evaluations, `Ṁ_t ≈ [M_t(q + h q̇) − M_t(q − h q̇)] / 2h` with
//! `h = 10⁻⁴ s / max(1, |q̇|_∞)` (truncation `O(h²)`, ~10⁻⁸ relative; rounding ~10⁻¹²).
//!
//! # Residual and its discretisation
//! `r = K (p − p̂)`, `p̂̇ = τ − β + r`, `p̂(0) = p(0)` gives `ṙ = K (τ_e − r)`: each
//! component of `r` follows `τ_e` as a first-order lag of time constant `1/K_o`. Per tick
//! (`q`, `q̇` at `t_k`, the thrust vectors held over `(t_{k−1}, t_k]`):
//!
//! `p̂_k = p̂_{k−1} + dt/2 [(J_{p,k−1} + J_{p,k})ᵀ F − β_{k−1} − β_k] + dt r_{k−1}`,
//! `r_k = K_d (p_k − p̂_k)`, `K_d = (1 − e^{−K_o dt}) / dt`,
//!
//! so that `r_k = e^{−K_o dt} r_{k−1} + (1 − e^{−K_o dt}) τ̄_e` (with `τ̄_e` the mean of
//! `τ_e` over the tick): the samples of the continuous first-order lag exactly, for any
//! `dt`, up to the trapezoidal integration of `τ − β` (`O(dt³)` per tick).
//!
//! Coordinates outside `q_p` (the drones' pivots of the two-drone robot) are taken as
//! the model takes them: their velocities enter `c_t` and `Ṁ_t`, their accelerations
//! do not enter the `q_p` rows (the lumped drones have no inertia about them).

use crate::data::Data;
use crate::decoupled::{lumped_bias, lumped_mass_matrix, passive_jacobian};
use crate::error::DimensionError;
use crate::fmath::exp;
use crate::kinematics::{body_point, forward_kinematics, joint_jacobians, point_jacobian, velocities};
use crate::model::{Model, Rotors};
use alloc::vec;
use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

/// Why the observer refused its parameters or a tick.
#[derive(Debug, Clone, PartialEq)]
pub enum WrenchObserverError {
    /// An argument has the wrong length.
    Dimension(DimensionError),
    /// The gain `K_o` is not a positive finite number (1/s): the value given.
    Gain(f64),
    /// The time step is not a positive finite number (s): the value given.
    TimeStep(f64),
    /// An input holds NaN or an infinity: which one.
    NonFinite(&'static str),
    /// The body index names no body of the model: `(index, number of bodies)`.
    UnknownBody(usize, usize),
    /// No estimate yet: the observer has not run a tick since its last reset.
    NotStarted,
}

impl core::fmt::Display for WrenchObserverError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Dimension(e) => write!(f, "wrench observer: {e}"),
            Self::Gain(k) => write!(f, "wrench observer: gain K_o = {k} 1/s, must be positive and finite"),
            Self::TimeStep(dt) => write!(f, "wrench observer: dt = {dt} s, must be positive and finite"),
            Self::NonFinite(what) => write!(f, "wrench observer: `{what}` holds NaN or an infinity"),
            Self::UnknownBody(b, n) => write!(f, "wrench observer: body index {b}, the model has {n} bodies"),
            Self::NotStarted => f.write_str("wrench observer: no tick since the last reset"),
        }
    }
}

impl core::error::Error for WrenchObserverError {}

impl From<DimensionError> for WrenchObserverError {
    fn from(e: DimensionError) -> Self {
        Self::Dimension(e)
    }
}

fn check(argument: &'static str, expected: usize, got: usize) -> Result<(), WrenchObserverError> {
    if expected == got {
        Ok(())
    } else {
        Err(WrenchObserverError::Dimension(DimensionError {
            argument,
            expected,
            got,
        }))
    }
}

/// Observer constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchObserverParams {
    /// Gain `K_o`, 1/s: the estimate follows a step of external force as
    /// `1 − e^{−K_o t}` (time constant `1/K_o`). Higher: faster, noisier (the velocity
    /// noise reaches the estimate amplified by about `√(K_o/dt)·M_t`).
    pub gain: f64,
}

impl WrenchObserverParams {
    /// `K_o = 15 /s`: 95 % of a step within 0.2 s (issue 17 asks for 5 % within 0.3 s).
    pub const DEFAULT: Self = Self { gain: 15.0 };

    /// Checks the gain.
    pub fn validate(&self) -> Result<(), WrenchObserverError> {
        if self.gain.is_finite() && self.gain > 0.0 {
            Ok(())
        } else {
            Err(WrenchObserverError::Gain(self.gain))
        }
    }
}

impl Default for WrenchObserverParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Observer state and preallocated workspace, sized for one model.
#[derive(Debug, Clone)]
pub struct WrenchObserverState {
    /// Model workspace, evaluated at the last tick's `(q, q̇)`.
    pub data: Data,
    started: bool,
    p_hat: DVector<f64>,
    residual: DVector<f64>,
    beta_prev: DVector<f64>,
    beta: DVector<f64>,
    j_p_prev: DMatrix<f64>,
    m_plus: DMatrix<f64>,
    q_shift: Vec<f64>,
    force: DVector<f64>,
    jac: DMatrix<f64>,
    /// `p = M_t q̇_p` of the last tick (kg·m/s, kg·m²/s by the units of `q_p`).
    pub momentum: DVector<f64>,
    /// `τ = J_pᵀ F` of the thrusts over the last tick (N, N·m).
    pub thrust_force: DVector<f64>,
}

impl WrenchObserverState {
    /// State sized for `model`; [`WrenchObserverState::reset`] state.
    pub fn new(model: &Model) -> Self {
        let (np, nf, nq) = (model.np(), model.n_force_rows(), model.nq());
        Self {
            data: Data::new(model),
            started: false,
            p_hat: DVector::zeros(np),
            residual: DVector::zeros(np),
            beta_prev: DVector::zeros(np),
            beta: DVector::zeros(np),
            j_p_prev: DMatrix::zeros(nf, np),
            m_plus: DMatrix::zeros(np, np),
            q_shift: vec![0.0; nq],
            force: DVector::zeros(nf),
            jac: DMatrix::zeros(6, nq),
            momentum: DVector::zeros(np),
            thrust_force: DVector::zeros(np),
        }
    }

    /// Forgets the history: the next tick restarts the residual at zero.
    pub fn reset(&mut self) {
        self.started = false;
        self.residual.fill(0.0);
    }

    /// Estimated external generalized force on `q_p` (N for prismatic, N·m for revolute
    /// coordinates, in the order of `model.passive_coordinates`); zeros before any tick.
    pub fn external(&self) -> &[f64] {
        self.residual.as_slice()
    }

    /// Whether a tick has run since the last reset.
    pub fn started(&self) -> bool {
        self.started
    }
}

/// World-frame force of one drone's rotors, N: `k_t Σ ω_j²` along `z_d` (E1.2, the thrust
/// row of E1.4), with `rotation` the drone's rotor frame (columns `x_d, y_d, z_d` in `F_o`)
/// and `speeds` in rad/s.
pub fn rotor_force(rotors: &Rotors, rotation: &Matrix3<f64>, speeds: &[f64; 4]) -> Vector3<f64> {
    let s: f64 = speeds.iter().map(|w| w * w).sum();
    rotation.column(2).into_owned() * (rotors.params.k_t * s)
}

/// `c_t − Ṁ_t q̇_p` at `(q, q̇)` into `out`; leaves `data` at `(q, q̇)` with `M_t`, `c_t`,
/// `J_p` evaluated. Sizes are checked by the caller.
fn beta_and_model(model: &Model, s: &mut WrenchObserverState, q: &[f64], qd: &[f64]) -> Result<(), DimensionError> {
    let big = qd.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let h = 1e-4 / big;
    for (i, x) in s.q_shift.iter_mut().enumerate() {
        *x = q[i] + h * qd[i];
    }
    forward_kinematics(model, &mut s.data, &s.q_shift)?;
    lumped_mass_matrix(model, &mut s.data);
    s.m_plus.copy_from(&s.data.m_t);
    for (i, x) in s.q_shift.iter_mut().enumerate() {
        *x = q[i] - h * qd[i];
    }
    forward_kinematics(model, &mut s.data, &s.q_shift)?;
    lumped_mass_matrix(model, &mut s.data);
    // m_plus ← Ṁ_t = (M₊ − M₋)/2h.
    let inv = 0.5 / h;
    for (a, b) in s.m_plus.iter_mut().zip(s.data.m_t.iter()) {
        *a = (*a - b) * inv;
    }
    forward_kinematics(model, &mut s.data, q)?;
    velocities(model, &mut s.data, qd)?;
    joint_jacobians(model, &mut s.data);
    lumped_mass_matrix(model, &mut s.data);
    lumped_bias(model, &mut s.data, qd);
    passive_jacobian(model, &mut s.data);
    Ok(())
}

/// One observer tick: `q`, `q̇` (length `n_q`) at the tick's end, `forces` (length `3n`,
/// world frame, N) the thrust vector of each drone held over the last `dt` seconds
/// (e.g. [`rotor_force`] of the rotor speeds commanded at the previous tick). The first
/// tick after a reset only initialises (`p̂ = p`, estimate zero) and ignores `forces`
/// and `dt`. Returns the estimate ([`WrenchObserverState::external`]). No allocation,
/// no panic; a refused tick leaves the state unchanged.
pub fn step<'a>(
    p: &WrenchObserverParams,
    model: &Model,
    s: &'a mut WrenchObserverState,
    q: &[f64],
    qd: &[f64],
    forces: &[f64],
    dt: f64,
) -> Result<&'a [f64], WrenchObserverError> {
    let (np, nq, n) = (model.np(), model.nq(), model.n_drones());
    p.validate()?;
    check("q", nq, q.len())?;
    check("qd", nq, qd.len())?;
    check("forces", 3 * n, forces.len())?;
    check("state", np, s.residual.len())?;
    check("state.data", nq, s.data.nq)?;
    if !q.iter().all(|x| x.is_finite()) {
        return Err(WrenchObserverError::NonFinite("q"));
    }
    if !qd.iter().all(|x| x.is_finite()) {
        return Err(WrenchObserverError::NonFinite("qd"));
    }
    if s.started {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(WrenchObserverError::TimeStep(dt));
        }
        if !forces.iter().all(|x| x.is_finite()) {
            return Err(WrenchObserverError::NonFinite("forces"));
        }
    }
    beta_and_model(model, s, q, qd)?;
    let d = &s.data;
    let pc = &model.passive_coordinates;
    // p = M_t q̇_p, β = c_t − Ṁ_t q̇_p.
    for i in 0..np {
        let (mut m, mut md) = (0.0, 0.0);
        for (j, &c) in pc.iter().enumerate() {
            m += d.m_t[(i, j)] * qd[c];
            md += s.m_plus[(i, j)] * qd[c];
        }
        s.momentum[i] = m;
        s.beta[i] = d.c_t[i] - md;
    }
    if !s.started {
        s.p_hat.copy_from(&s.momentum);
        s.residual.fill(0.0);
        s.thrust_force.fill(0.0);
        s.beta_prev.copy_from(&s.beta);
        s.j_p_prev.copy_from(&d.j_p);
        s.started = true;
        return Ok(s.residual.as_slice());
    }
    let na = model.force_axes.len();
    for i in 0..n {
        for (ai, &axis) in model.force_axes.iter().enumerate() {
            s.force[i * na + ai] = forces[3 * i + axis];
        }
    }
    let k_d = (1.0 - exp(-p.gain * dt)) / dt;
    for i in 0..np {
        let mut tau = 0.0;
        for r in 0..s.force.len() {
            tau += 0.5 * (s.j_p_prev[(r, i)] + d.j_p[(r, i)]) * s.force[r];
        }
        s.thrust_force[i] = tau;
        let beta = s.beta[i];
        s.p_hat[i] += dt * (tau - 0.5 * (s.beta_prev[i] + beta) + s.residual[i]);
        s.beta_prev[i] = beta;
    }
    for i in 0..np {
        s.residual[i] = k_d * (s.momentum[i] - s.p_hat[i]);
    }
    s.j_p_prev.copy_from(&d.j_p);
    Ok(s.residual.as_slice())
}

/// The external estimate seen as one wrench at a point of the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointWrench {
    /// Force, world frame, N.
    pub force: Vector3<f64>,
    /// Moment about the point, world frame, N·m.
    pub moment: Vector3<f64>,
    /// Number of wrench directions the point's motion on `q_p` can observe (6 for a
    /// free platform; 3 for a planar robot): the components outside are set to zero
    /// (least squares, minimum norm).
    pub rank: usize,
    /// `|J_bᵀ w − τ̂_e|`: the part of the estimate no wrench at this point explains
    /// (e.g. a push elsewhere), N or N·m.
    pub residual: f64,
}

/// The wrench `w = [f; m]` at `point` (body frame of body `body`, m) whose generalized
/// force `J_bᵀ w` (`J_b` the point's `[v; ω]` Jacobian on the `q_p` columns, annex A.1)
/// best matches the estimate, in the least-squares sense with the minimum norm
/// (`w = (J_b J_bᵀ)⁺ J_b τ̂_e`, eigenvalues below `10⁻⁹·max` dropped). Uses the
/// configuration of the last tick. No allocation.
pub fn wrench_at(
    model: &Model,
    s: &mut WrenchObserverState,
    body: usize,
    point: &Vector3<f64>,
) -> Result<PointWrench, WrenchObserverError> {
    if body >= model.bodies.len() {
        return Err(WrenchObserverError::UnknownBody(body, model.bodies.len()));
    }
    if !s.started {
        return Err(WrenchObserverError::NotStarted);
    }
    if !point.iter().all(|x| x.is_finite()) {
        return Err(WrenchObserverError::NonFinite("point"));
    }
    let world = body_point(&s.data, body, point);
    point_jacobian(model, &s.data, body, &world, &mut s.jac);
    let pc = &model.passive_coordinates;
    let mut g = Matrix6::zeros();
    let mut b = Vector6::zeros();
    for r in 0..6 {
        for (k, &c) in pc.iter().enumerate() {
            b[r] += s.jac[(r, c)] * s.residual[k];
        }
        for c2 in 0..6 {
            let mut acc = 0.0;
            for &c in pc {
                acc += s.jac[(r, c)] * s.jac[(c2, c)];
            }
            g[(r, c2)] = acc;
        }
    }
    let eig = g.symmetric_eigen();
    let top = eig.eigenvalues.iter().fold(0.0f64, |a, v| a.max(*v));
    let mut w = Vector6::zeros();
    let mut rank = 0;
    for k in 0..6 {
        let l = eig.eigenvalues[k];
        if top > 0.0 && l > 1e-9 * top {
            rank += 1;
            let v = eig.eigenvectors.column(k);
            w += v * (v.dot(&b) / l);
        }
    }
    let mut res2 = 0.0;
    for (k, &c) in pc.iter().enumerate() {
        let mut acc = -s.residual[k];
        for r in 0..6 {
            acc += s.jac[(r, c)] * w[r];
        }
        res2 += acc * acc;
    }
    Ok(PointWrench {
        force: Vector3::new(w[0], w[1], w[2]),
        moment: Vector3::new(w[3], w[4], w[5]),
        rank,
        residual: crate::fmath::sqrt(res2),
    })
}
