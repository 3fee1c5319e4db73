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
//!
//! # Which model ([`ObserverModel`])
//! The decoupled model is exact when each drone hangs at its centre of mass by a
//! spherical joint (chapter 2, `three_drones`): the drone's attitude dynamics pass no
//! force to `q_p`. A rigid drone whose centre of mass is away from its joint point (the
//! two-drone robots: 25 cm) pushes on `q_p` with `m_i(α × r + ω × (ω × r))`, which the
//! lumped model does not have — the observer would report it as an external force.
//! [`ObserverModel::Full`] runs the same residual on the whole tree instead (E3.40:
//! `M q̈ + c = J_vᵀ f + J_ωᵀ m` on all of `q`, the drones as bodies, `J` at each rotor
//! frame `D`): `p = M q̇`, `β = c − Ṁ q̇`, `τ = Σ J_{D,i}ᵀ [f_i; m_i]`, for robots whose
//! drones are all rigid.

use crate::data::Data;
use crate::decoupled::{lumped_bias, lumped_mass_matrix, passive_jacobian};
use crate::dynamics::{bias_forces, mass_matrix};
use crate::error::DimensionError;
use crate::fmath::exp;
use crate::full_model::rotor_frame;
use crate::kinematics::{body_point, forward_kinematics, joint_jacobians, point_jacobian, velocities};
use crate::model::{Attachment, InertiaSet, Model, Rotors};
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
    /// [`ObserverModel::Full`] on a robot with a spherical drone (not a body of the tree).
    FullModelSphericalDrone,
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
            Self::FullModelSphericalDrone => f.write_str(
                "wrench observer: the full model needs every drone to be a body of the tree (this robot has a spherical drone)",
            ),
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

/// The dynamic model the residual runs on (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObserverModel {
    /// `M_t`, `c_t` on `q_p` (E2.17): the estimate has `n_p` entries. Drone moments are ignored.
    #[default]
    Decoupled,
    /// `M`, `c` of the whole tree (E3.40), rigid drones only: the estimate has `n_q` entries.
    Full,
}

/// Observer constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchObserverParams {
    /// Gain `K_o`, 1/s: the estimate follows a step of external force as
    /// `1 − e^{−K_o t}` (time constant `1/K_o`). Higher: faster, noisier (the velocity
    /// noise reaches the estimate amplified by about `√(K_o/dt)·M_t`).
    pub gain: f64,
    /// The model the residual runs on.
    pub model: ObserverModel,
}

impl WrenchObserverParams {
    /// `K_o = 15 /s`: 95 % of a step within 0.2 s (issue 17 asks for 5 % within 0.3 s),
    /// the decoupled model.
    pub const DEFAULT: Self = Self {
        gain: 15.0,
        model: ObserverModel::Decoupled,
    };

    /// Checks the gain and that the model applies to `model`.
    pub fn validate(&self, model: &Model) -> Result<(), WrenchObserverError> {
        if !(self.gain.is_finite() && self.gain > 0.0) {
            return Err(WrenchObserverError::Gain(self.gain));
        }
        if self.model == ObserverModel::Full && model.n_spherical() > 0 {
            return Err(WrenchObserverError::FullModelSphericalDrone);
        }
        Ok(())
    }

    /// Number of generalized coordinates the estimate covers (`n_p` or `n_q`).
    pub fn coordinates(&self, model: &Model) -> usize {
        match self.model {
            ObserverModel::Decoupled => model.np(),
            ObserverModel::Full => model.nq(),
        }
    }
}

impl Default for WrenchObserverParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Observer state and preallocated workspace, sized for one model (either
/// [`ObserverModel`]).
#[derive(Debug, Clone)]
pub struct WrenchObserverState {
    /// Model workspace, evaluated at the last tick's `(q, q̇)`.
    pub data: Data,
    /// The model of the running estimate (`None`: no tick since the last reset).
    started: Option<ObserverModel>,
    /// Number of coordinates of the running estimate.
    n: usize,
    p_hat: Vec<f64>,
    residual: Vec<f64>,
    beta_prev: Vec<f64>,
    beta: Vec<f64>,
    tau_prev_jac: Vec<f64>,
    m_cur: DMatrix<f64>,
    m_dot: DMatrix<f64>,
    bias: Vec<f64>,
    q_shift: Vec<f64>,
    force: DVector<f64>,
    j_p_prev: DMatrix<f64>,
    /// Previous tick's rotor-frame Jacobians (full model), one `6 × n_q` per drone.
    j_d_prev: Vec<DMatrix<f64>>,
    jac: DMatrix<f64>,
    momentum: Vec<f64>,
    thrust_force: Vec<f64>,
}

impl WrenchObserverState {
    /// State sized for `model`; [`WrenchObserverState::reset`] state.
    pub fn new(model: &Model) -> Self {
        let (nf, nq) = (model.n_force_rows(), model.nq());
        Self {
            data: Data::new(model),
            started: None,
            n: model.np(),
            p_hat: vec![0.0; nq],
            residual: vec![0.0; nq],
            beta_prev: vec![0.0; nq],
            beta: vec![0.0; nq],
            tau_prev_jac: vec![0.0; nq],
            m_cur: DMatrix::zeros(nq, nq),
            m_dot: DMatrix::zeros(nq, nq),
            bias: vec![0.0; nq],
            q_shift: vec![0.0; nq],
            force: DVector::zeros(nf),
            j_p_prev: DMatrix::zeros(nf, model.np()),
            j_d_prev: vec![DMatrix::zeros(6, nq); model.n_drones()],
            jac: DMatrix::zeros(6, nq),
            momentum: vec![0.0; nq],
            thrust_force: vec![0.0; nq],
        }
    }

    /// Forgets the history: the next tick restarts the residual at zero.
    pub fn reset(&mut self) {
        self.started = None;
        self.residual.fill(0.0);
    }

    /// Estimated external generalized force (N for prismatic, N·m for revolute
    /// coordinates): on `q_p` in the order of `model.passive_coordinates` (decoupled
    /// model) or on all of `q` (full model); zeros before any tick.
    pub fn external(&self) -> &[f64] {
        &self.residual[..self.n]
    }

    /// `p = M q̇` of the last tick, same coordinates as [`Self::external`].
    pub fn momentum(&self) -> &[f64] {
        &self.momentum[..self.n]
    }

    /// `τ` of the drones over the last tick, same coordinates as [`Self::external`].
    pub fn thrust_force(&self) -> &[f64] {
        &self.thrust_force[..self.n]
    }

    /// Whether a tick has run since the last reset.
    pub fn started(&self) -> bool {
        self.started.is_some()
    }
}

/// World-frame force of one drone's rotors, N: `k_t Σ ω_j²` along `z_d` (E1.2, the thrust
/// row of E1.4), with `rotation` the drone's rotor frame (columns `x_d, y_d, z_d` in `F_o`)
/// and `speeds` in rad/s.
pub fn rotor_force(rotors: &Rotors, rotation: &Matrix3<f64>, speeds: &[f64; 4]) -> Vector3<f64> {
    let s: f64 = speeds.iter().map(|w| w * w).sum();
    rotation.column(2).into_owned() * (rotors.params.k_t * s)
}

/// Mass matrix of the chosen model at the configuration of the last forward kinematics
/// into `out` (`n × n` top-left block).
fn mass_of(model: &Model, data: &mut Data, which: ObserverModel, out: &mut DMatrix<f64>) {
    match which {
        ObserverModel::Decoupled => {
            lumped_mass_matrix(model, data);
            let n = model.np();
            for j in 0..n {
                for i in 0..n {
                    out[(i, j)] = data.m_t[(i, j)];
                }
            }
        }
        ObserverModel::Full => {
            mass_matrix(model, data, InertiaSet::Full);
            out.copy_from(&data.mass_matrix);
        }
    }
}

/// `M`, `Ṁ` (central difference along `q̇`), `c` of the chosen model at `(q, q̇)`; leaves
/// `data` at `(q, q̇)` with the Jacobians the forces need. Sizes are checked by the caller.
fn evaluate(
    model: &Model,
    s: &mut WrenchObserverState,
    which: ObserverModel,
    q: &[f64],
    qd: &[f64],
) -> Result<(), DimensionError> {
    let big = qd.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let h = 1e-4 / big;
    for sign in [1.0, -1.0] {
        for (i, x) in s.q_shift.iter_mut().enumerate() {
            *x = q[i] + sign * h * qd[i];
        }
        forward_kinematics(model, &mut s.data, &s.q_shift)?;
        if sign > 0.0 {
            mass_of(model, &mut s.data, which, &mut s.m_dot);
        } else {
            mass_of(model, &mut s.data, which, &mut s.m_cur);
        }
    }
    // Ṁ = (M₊ − M₋)/2h.
    let inv = 0.5 / h;
    for (a, b) in s.m_dot.iter_mut().zip(s.m_cur.iter()) {
        *a = (*a - b) * inv;
    }
    forward_kinematics(model, &mut s.data, q)?;
    velocities(model, &mut s.data, qd)?;
    mass_of(model, &mut s.data, which, &mut s.m_cur);
    match which {
        ObserverModel::Decoupled => {
            joint_jacobians(model, &mut s.data);
            lumped_bias(model, &mut s.data, qd);
            passive_jacobian(model, &mut s.data);
            s.bias[..model.np()].copy_from_slice(s.data.c_t.as_slice());
        }
        ObserverModel::Full => {
            bias_forces(model, &mut s.data, InertiaSet::Full, qd);
            s.bias.copy_from_slice(s.data.tau.as_slice());
        }
    }
    Ok(())
}

/// One observer tick: `q`, `q̇` (length `n_q`) at the tick's end, `forces` (length `3n`,
/// world frame, N) the thrust vector of each drone held over the last `dt` seconds
/// (e.g. [`rotor_force`] of the rotor speeds commanded at the previous tick), `moments`
/// (length `3n`, world frame, N·m, about each rotor frame's origin `D`; used by the full
/// model only, may be empty for the decoupled one). The first tick after a reset (or
/// after a change of [`ObserverModel`]) only initialises (`p̂ = p`, estimate zero) and
/// ignores `forces`, `moments` and `dt`. Returns the estimate
/// ([`WrenchObserverState::external`]). No allocation, no panic; a refused tick leaves
/// the state unchanged.
#[allow(clippy::too_many_arguments)]
pub fn step<'a>(
    p: &WrenchObserverParams,
    model: &Model,
    s: &'a mut WrenchObserverState,
    q: &[f64],
    qd: &[f64],
    forces: &[f64],
    moments: &[f64],
    dt: f64,
) -> Result<&'a [f64], WrenchObserverError> {
    let (nq, nd) = (model.nq(), model.n_drones());
    p.validate(model)?;
    let full = p.model == ObserverModel::Full;
    check("q", nq, q.len())?;
    check("qd", nq, qd.len())?;
    check("forces", 3 * nd, forces.len())?;
    if full || !moments.is_empty() {
        check("moments", 3 * nd, moments.len())?;
    }
    check("state", nq, s.residual.len())?;
    check("state.data", nq, s.data.nq)?;
    check("state.drones", nd, s.j_d_prev.len())?;
    if !q.iter().all(|x| x.is_finite()) {
        return Err(WrenchObserverError::NonFinite("q"));
    }
    if !qd.iter().all(|x| x.is_finite()) {
        return Err(WrenchObserverError::NonFinite("qd"));
    }
    let running = s.started == Some(p.model);
    if running {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(WrenchObserverError::TimeStep(dt));
        }
        if !forces.iter().all(|x| x.is_finite()) {
            return Err(WrenchObserverError::NonFinite("forces"));
        }
        if !moments.iter().all(|x| x.is_finite()) {
            return Err(WrenchObserverError::NonFinite("moments"));
        }
    }
    evaluate(model, s, p.model, q, qd)?;
    let n = p.coordinates(model);
    s.n = n;
    // p = M q̇, β = c − Ṁ q̇ (on the observed coordinates).
    for i in 0..n {
        let (mut m, mut md) = (0.0, 0.0);
        for j in 0..n {
            let c = if full { j } else { model.passive_coordinates[j] };
            m += s.m_cur[(i, j)] * qd[c];
            md += s.m_dot[(i, j)] * qd[c];
        }
        s.momentum[i] = m;
        s.beta[i] = s.bias[i] - md;
    }
    // τ at this tick's configuration with the forces of the last tick, and the previous
    // Jacobians' share (trapezoid over the tick): into thrust_force and tau_prev_jac.
    if full {
        s.thrust_force[..n].fill(0.0);
        s.tau_prev_jac[..n].fill(0.0);
        for i in 0..nd {
            let Some((_, d_world)) = rotor_frame(model, &s.data, i) else {
                return Err(WrenchObserverError::FullModelSphericalDrone);
            };
            let Attachment::Rigid { body, .. } = model.drones[i].attachment else {
                return Err(WrenchObserverError::FullModelSphericalDrone);
            };
            point_jacobian(model, &s.data, body, &d_world, &mut s.jac);
            if running {
                for c in 0..nq {
                    let (mut now, mut before) = (0.0, 0.0);
                    for r in 0..3 {
                        now += s.jac[(r, c)] * forces[3 * i + r] + s.jac[(r + 3, c)] * moments[3 * i + r];
                        before +=
                            s.j_d_prev[i][(r, c)] * forces[3 * i + r] + s.j_d_prev[i][(r + 3, c)] * moments[3 * i + r];
                    }
                    s.thrust_force[c] += now;
                    s.tau_prev_jac[c] += before;
                }
            }
            s.j_d_prev[i].copy_from(&s.jac);
        }
    } else {
        let na = model.force_axes.len();
        for i in 0..nd {
            for (ai, &axis) in model.force_axes.iter().enumerate() {
                s.force[i * na + ai] = forces[3 * i + axis];
            }
        }
        let d = &s.data;
        for i in 0..n {
            let (mut now, mut before) = (0.0, 0.0);
            for r in 0..s.force.len() {
                now += d.j_p[(r, i)] * s.force[r];
                before += s.j_p_prev[(r, i)] * s.force[r];
            }
            s.thrust_force[i] = now;
            s.tau_prev_jac[i] = before;
        }
        s.j_p_prev.copy_from(&d.j_p);
    }
    if !running {
        s.p_hat[..n].copy_from_slice(&s.momentum[..n]);
        s.residual.fill(0.0);
        s.thrust_force.fill(0.0);
        s.beta_prev[..n].copy_from_slice(&s.beta[..n]);
        s.started = Some(p.model);
        return Ok(&s.residual[..n]);
    }
    let k_d = (1.0 - exp(-p.gain * dt)) / dt;
    for i in 0..n {
        let tau = 0.5 * (s.thrust_force[i] + s.tau_prev_jac[i]);
        s.thrust_force[i] = tau;
        s.p_hat[i] += dt * (tau - 0.5 * (s.beta_prev[i] + s.beta[i]) + s.residual[i]);
        s.beta_prev[i] = s.beta[i];
    }
    for i in 0..n {
        s.residual[i] = k_d * (s.momentum[i] - s.p_hat[i]);
    }
    Ok(&s.residual[..n])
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
/// force `J_bᵀ w` (`J_b` the point's `[v; ω]` Jacobian on the observed columns, annex A.1)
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
    if s.started.is_none() {
        return Err(WrenchObserverError::NotStarted);
    }
    if !point.iter().all(|x| x.is_finite()) {
        return Err(WrenchObserverError::NonFinite("point"));
    }
    let world = body_point(&s.data, body, point);
    point_jacobian(model, &s.data, body, &world, &mut s.jac);
    let pc = &model.passive_coordinates;
    let full = s.started == Some(ObserverModel::Full);
    let col = |k: usize| if full { k } else { pc[k] };
    let n = s.n;
    let mut g = Matrix6::zeros();
    let mut b = Vector6::zeros();
    for r in 0..6 {
        for k in 0..n {
            b[r] += s.jac[(r, col(k))] * s.residual[k];
        }
        for c2 in 0..6 {
            let mut acc = 0.0;
            for k in 0..n {
                acc += s.jac[(r, col(k))] * s.jac[(c2, col(k))];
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
    for k in 0..n {
        let mut acc = -s.residual[k];
        for r in 0..6 {
            acc += s.jac[(r, col(k))] * w[r];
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

/// The observer in a closed loop, on what a controller knows: the estimate it flew on and
/// the rotor speeds it commanded (the simulator's scenario `[observer]` and the daemon's
/// `[observer]` run this one).
///
/// At tick `k`, [`CommandedObserver::step`] takes the estimate at `t_k` (`q`, `q̇`, the
/// spherical drones' `η`) with the drones' wrenches held since tick `k − 1`, then turns
/// the rotor speeds just commanded into each drone's wrench (`Q Ω`, E1.4, at `D` in
/// `F_d`), rotated into `F_o` with the estimate's rotor frames at `t_k`, for the next
/// tick (the rotors hold the command over the period). Motor lag, delay and
/// thrust-coefficient errors are therefore seen as external force, as on the robot.
#[derive(Debug, Clone)]
pub struct CommandedObserver {
    /// Model and gain.
    pub params: WrenchObserverParams,
    /// The observer's state ([`WrenchObserverState::external`]: τ̂_e, N or N·m).
    pub state: WrenchObserverState,
    /// The point whose wrench is reported: body index and the point in the body's DHKK
    /// frame, m (`None`: none).
    pub point: Option<(usize, Vector3<f64>)>,
    /// The wrench at the point at the last tick (world frame; `None` before the first
    /// tick, without a point, or when the tick was refused).
    pub at_point: Option<PointWrench>,
    /// Ticks the observer refused (non-finite or mis-sized estimate); the estimate is held.
    pub refused: u64,
    /// The last refusal.
    pub last_error: Option<WrenchObserverError>,
    forces: Vec<f64>,
    moments: Vec<f64>,
    data: Data,
}

impl CommandedObserver {
    /// The observer of `params` on `model`, reporting the wrench at `point` (body index,
    /// point in its frame, m). Allocates everything it will use.
    pub fn new(
        model: &Model,
        params: WrenchObserverParams,
        point: Option<(usize, Vector3<f64>)>,
    ) -> Result<Self, WrenchObserverError> {
        params.validate(model)?;
        if let Some((b, p)) = point {
            if b >= model.bodies.len() {
                return Err(WrenchObserverError::UnknownBody(b, model.bodies.len()));
            }
            if !p.iter().all(|x| x.is_finite()) {
                return Err(WrenchObserverError::NonFinite("point"));
            }
        }
        let n = 3 * model.n_drones();
        Ok(Self {
            params,
            state: WrenchObserverState::new(model),
            point,
            at_point: None,
            refused: 0,
            last_error: None,
            forces: vec![0.0; n],
            moments: vec![0.0; n],
            data: Data::new(model),
        })
    }

    /// Names of τ̂_e's entries: `tau_<coordinate>` (the passive coordinates for the
    /// decoupled model, all of `q` for the full one).
    pub fn names(&self, model: &Model) -> Vec<alloc::string::String> {
        match self.params.model {
            ObserverModel::Decoupled => model
                .passive_coordinates
                .iter()
                .map(|&c| alloc::format!("tau_{}", model.coordinates[c]))
                .collect(),
            ObserverModel::Full => model.coordinates.iter().map(|c| alloc::format!("tau_{c}")).collect(),
        }
    }

    /// τ̂_e of the last tick (N or N·m per coordinate; zeros before the second tick).
    pub fn external(&self) -> &[f64] {
        self.state.external()
    }

    /// Forgets the estimate (the next tick initialises) and the held wrenches.
    pub fn reset(&mut self) {
        self.state.reset();
        self.at_point = None;
        self.forces.fill(0.0);
        self.moments.fill(0.0);
    }

    /// One tick: the estimate at `t_k` (`q`, `q̇` of length `n_q`, `η` of length
    /// `3 n_spherical`) with the wrenches held since the last tick, then the wrenches of
    /// `commands` (rad/s, the rotor speeds just commanded, one row per drone) at the
    /// estimate's attitude for the next one. A refused tick holds the estimate and
    /// counts in [`CommandedObserver::refused`]. Returns whether the tick was accepted.
    /// No allocation, no panic.
    pub fn step(&mut self, model: &Model, q: &[f64], qd: &[f64], eta: &[f64], commands: &[[f64; 4]], dt: f64) -> bool {
        let accepted = match step(
            &self.params,
            model,
            &mut self.state,
            q,
            qd,
            &self.forces,
            &self.moments,
            dt,
        ) {
            Ok(_) => {
                self.at_point = match self.point {
                    Some((b, p)) => wrench_at(model, &mut self.state, b, &p).ok(),
                    None => None,
                };
                true
            }
            Err(e) => {
                self.at_point = None;
                self.refused += 1;
                self.last_error = Some(e);
                false
            }
        };
        if forward_kinematics(model, &mut self.data, q).is_err()
            || crate::decoupled::drone_rotations(model, &mut self.data, eta).is_err()
        {
            return accepted;
        }
        for (i, (d, w)) in model.drones.iter().zip(commands).enumerate() {
            let om = nalgebra::Vector4::new(w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]);
            let wrench = d.rotors.allocation * om;
            let r = self.data.drone_rotations[i];
            let f = r * wrench.fixed_rows::<3>(0);
            let m = r * wrench.fixed_rows::<3>(3);
            self.forces[3 * i..3 * i + 3].copy_from_slice(f.as_slice());
            self.moments[3 * i..3 * i + 3].copy_from_slice(m.as_slice());
        }
        accepted
    }
}
