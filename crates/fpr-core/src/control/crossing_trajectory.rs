//! Singularity-crossing trajectories (thesis §5.3.1) on the passive coordinates `q_p`.
//!
//! Two degree-9 polynomials per coordinate: from a start configuration at rest (static
//! equilibrium: `q̇ = q̈ = q⁽³⁾ = q⁽⁴⁾ = 0`) to a singular configuration of `J_p` reached
//! with velocity `q̇_s` and acceleration `q̈_s`, then to an end configuration at rest. The
//! third and fourth derivatives are zero at the three points (the thesis's choice),
//! so the chain is C⁴ — exactly the existing [`Trajectory`] with `continuity = 4`
//! through three [`Waypoint`]s, and it is written as a `trajectories/*.toml` file by
//! [`to_toml`] (boundary values, not coefficients: T5.2 printed coefficients rounded
//! to two digits, too coarse to be evaluated).
//!
//! Before flight the crossing state is checked with the model ([`check_crossing`]): the
//! configuration must be singular and `(q̇_s, q̈_s)` must satisfy the criterion E5.5
//! `q̇_{p,s}ᵀ(M_t q̈_s + c_t(q_s, q̇_s)) = 0`, or the trajectory is refused with the
//! criterion's value in the error. [`solve_crossing_acceleration`] completes a crossing
//! acceleration so that it does (E5.5 is linear in `q̈`).
//!
//! [`optimise_crossing`] chooses free values at the crossing as the thesis's optimiser
//! does for T5.1 (it minimises "la norme des forces de poussée et l'accélération des
//! angles sur les drones" under E5.5; the formula and weights are not printed): ours is
//! [`crossing_cost`] (mean squared drone force of the feed-forward plus a weighted mean
//! squared angular acceleration of the force directions over the crossing), Nelder–Mead
//! over the chosen entries of `q̇_s`, `q̈_s`, one entry of `q̈_s` set by E5.5 at every
//! evaluation. On T5.1's setting (`tests/crossing.rs`, `optimised_crossing_against_t51`)
//! it finds `q̇_2 ≈ 0.25–0.26 rad/s` (T5.1: 0.26) and accelerations ten times smaller
//! than T5.1's printed ones (`φ̈ ≈ 3e-4`, `q̈_2 ≈ −3e-3` against −0.016, −0.028, which
//! violate E5.5 with our model).
//!
//! Coordinates of `q` outside `q_p` (e.g. the two-drone robot's `x, ψ, θ`, drone angles)
//! take the values of a `base` configuration and zero velocity. Planning code: it
//! allocates (waypoint vectors), unlike the per-tick functions of [`super::crossing`].

use super::crossing::{CrossingError, CrossingParams, CrossingWorkspace};
use super::trajectory::{Trajectory, TrajectoryError, Waypoint};
use crate::data::Data;
use crate::decoupled;
use crate::fmath::{abs, round, sqrt};
use crate::model::Model;
use alloc::string::String;
use alloc::vec;
use core::fmt::Write;

/// Acceptance thresholds of a crossing state (ours: the thesis gives none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossingTolerance {
    /// Largest `1/κ(J_p)` accepted as "singular" (default `1e-9`).
    pub singular: f64,
    /// Largest `|E5.5| / ‖M_t q̈_s + c_t‖` accepted (default `1e-9`): the share of the
    /// generalized force the drones would have to produce along the uncontrolled
    /// direction.
    pub criterion_relative: f64,
    /// Absolute floor on `|E5.5|` (N or N·m, default `1e-12`) for `M_t q̈_s + c_t ≈ 0`.
    pub criterion_absolute: f64,
}

impl Default for CrossingTolerance {
    fn default() -> Self {
        Self {
            singular: 1e-9,
            criterion_relative: 1e-9,
            criterion_absolute: 1e-12,
        }
    }
}

/// Why a crossing trajectory was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CrossingTrajectoryError {
    /// A vector has the wrong length: `(name, expected, got)`.
    Dimension(&'static str, usize, usize),
    /// A value is not finite (its name).
    NonFinite(&'static str),
    /// A duration is not positive and finite (its name).
    Duration(&'static str),
    /// The crossing configuration is not singular: `1/κ(J_p)` and the limit.
    NotSingular {
        /// `1/κ(J_p)` at the crossing configuration.
        inv_kappa: f64,
        /// [`CrossingTolerance::singular`].
        limit: f64,
    },
    /// The crossing state violates E5.5.
    Criterion {
        /// `q̇_{p,s}ᵀ (M_t q̈_s + c_t)` with the unit kernel vector (N, N·m).
        value: f64,
        /// `value / (q̇_{p,s}ᵀ M_t q̇_{p,s})`: how much the free dynamics would accelerate
        /// differently along the unit kernel direction (units of `q̈_p`).
        kernel_acceleration: f64,
        /// `|value| / ‖M_t q̈_s + c_t‖`.
        relative: f64,
        /// [`CrossingTolerance::criterion_relative`].
        tolerance: f64,
    },
    /// The chosen coordinate cannot fix E5.5 (`q̇_{p,s}ᵀ M_t e_k = 0`): its index.
    FreeCoordinate(usize),
    /// Model or SVD failure.
    Crossing(CrossingError),
    /// The polynomial chain was refused.
    Trajectory(TrajectoryError),
}

impl core::fmt::Display for CrossingTrajectoryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Dimension(n, e, g) => write!(f, "`{n}` has {g} entries, expected {e}"),
            Self::NonFinite(n) => write!(f, "`{n}` is not finite"),
            Self::Duration(n) => write!(f, "`{n}` must be a positive, finite duration"),
            Self::NotSingular { inv_kappa, limit } => write!(
                f,
                "the crossing configuration is not singular: 1/cond(J_p) = {inv_kappa:e} > {limit:e}"
            ),
            Self::Criterion {
                value,
                kernel_acceleration,
                relative,
                tolerance,
            } => write!(
                f,
                "the crossing state violates the criterion E5.5: q̇_sᵀ(M_t q̈ + c_t) = {value:e} \
                 ({relative:e} of |M_t q̈ + c_t|, tolerance {tolerance:e}; an acceleration \
                 mismatch of {kernel_acceleration:e} along the unit kernel direction)"
            ),
            Self::FreeCoordinate(k) => write!(f, "coordinate {k} of q̈ has no effect on E5.5"),
            Self::Crossing(e) => write!(f, "{e}"),
            Self::Trajectory(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for CrossingTrajectoryError {}

impl From<CrossingError> for CrossingTrajectoryError {
    fn from(e: CrossingError) -> Self {
        Self::Crossing(e)
    }
}

/// The model's view of a crossing state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossingCheck {
    /// E5.5's value `q̇_{p,s}ᵀ (M_t q̈_s + c_t)` (unit kernel vector), N or N·m.
    pub criterion: f64,
    /// `|criterion| / ‖M_t q̈_s + c_t‖`.
    pub relative: f64,
    /// `criterion / (q̇_{p,s}ᵀ M_t q̇_{p,s})` (units of `q̈_p`, along the unit kernel).
    pub kernel_acceleration: f64,
    /// `1/κ(J_p)` at the crossing configuration.
    pub inv_kappa: f64,
}

/// `q̇_{p,s}ᵀ M_t q̇_{p,s}` (> 0 by annex D), kg·m² or kg in mixed units.
fn kernel_inertia(ws: &CrossingWorkspace, data: &Data) -> f64 {
    let n = ws.kernel.len();
    let mut acc = 0.0;
    for i in 0..n {
        for j in 0..n {
            acc += ws.kernel[i] * data.m_t[(i, j)] * ws.kernel[j];
        }
    }
    acc
}

fn check_len(name: &'static str, n: usize, x: &[f64]) -> Result<(), CrossingTrajectoryError> {
    if x.len() != n {
        return Err(CrossingTrajectoryError::Dimension(name, n, x.len()));
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(CrossingTrajectoryError::NonFinite(name));
    }
    Ok(())
}

/// Evaluates the decoupled model at the passive state `(q_p, q̇_p)` (other coordinates
/// from `base`, at rest) and analyses `J_p`.
fn evaluate_at(
    model: &Model,
    data: &mut Data,
    ws: &mut CrossingWorkspace,
    params: &CrossingParams,
    base: &[f64],
    q: &[f64],
    qd: &[f64],
) -> Result<(), CrossingTrajectoryError> {
    let (nq, np) = (model.nq(), model.np());
    check_len("base", nq, base)?;
    check_len("q", np, q)?;
    check_len("qd", np, qd)?;
    let mut qf = base.to_vec();
    let mut qdf = vec![0.0; nq];
    for (k, &c) in model.passive_coordinates.iter().enumerate() {
        qf[c] = q[k];
        qdf[c] = qd[k];
    }
    let eta = vec![0.0; 3 * model.n_spherical()];
    decoupled::evaluate(model, data, &qf, &qdf, &eta, &eta)
        .map_err(|_| CrossingTrajectoryError::Dimension("q", nq, qf.len()))?;
    ws.analyse(params, data)?;
    Ok(())
}

/// Checks a crossing state `(q_s, q̇_s, q̈_s)` (each of length `n_p`) against the model:
/// singular `J_p` and E5.5 within `tol`. On success returns the criterion's value.
pub fn check_crossing(
    model: &Model,
    data: &mut Data,
    ws: &mut CrossingWorkspace,
    params: &CrossingParams,
    base: &[f64],
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    tol: &CrossingTolerance,
) -> Result<CrossingCheck, CrossingTrajectoryError> {
    check_len("qdd", model.np(), qdd)?;
    evaluate_at(model, data, ws, params, base, q, qd)?;
    let inv_kappa = ws.analysis.inv_kappa;
    if !(inv_kappa <= tol.singular) {
        return Err(CrossingTrajectoryError::NotSingular {
            inv_kappa,
            limit: tol.singular,
        });
    }
    let value = ws.criterion(data, qdd)?;
    let mut norm = 0.0;
    for i in 0..model.np() {
        let mut f = data.c_t[i];
        for j in 0..model.np() {
            f += data.m_t[(i, j)] * qdd[j];
        }
        norm += f * f;
    }
    let norm = sqrt(norm);
    let relative = if norm > 0.0 { abs(value) / norm } else { 0.0 };
    let kernel_acceleration = value / kernel_inertia(ws, data);
    if !(abs(value) <= tol.criterion_absolute || relative <= tol.criterion_relative) {
        return Err(CrossingTrajectoryError::Criterion {
            value,
            kernel_acceleration,
            relative,
            tolerance: tol.criterion_relative,
        });
    }
    Ok(CrossingCheck {
        criterion: value,
        relative,
        kernel_acceleration,
        inv_kappa,
    })
}

/// Makes `qdd` (`q̈_s`, length `n_p`) satisfy E5.5 exactly at `(q_s, q̇_s)` by the
/// smallest change (Euclidean norm) of the coordinates listed in `free` (others kept):
/// E5.5 is affine in `q̈` with gradient `g = M_t q̇_{p,s}`, so
/// `q̈_k ← q̈_k − g_k · E5.5 / Σ_{j∈free} g_j²` for `k ∈ free`. Returns E5.5's value
/// before the change. Refuses a non-singular configuration, and a `free` set on which
/// `g` vanishes.
pub fn solve_crossing_acceleration(
    model: &Model,
    data: &mut Data,
    ws: &mut CrossingWorkspace,
    params: &CrossingParams,
    base: &[f64],
    q: &[f64],
    qd: &[f64],
    qdd: &mut [f64],
    free: &[usize],
    tol: &CrossingTolerance,
) -> Result<f64, CrossingTrajectoryError> {
    let np = model.np();
    check_len("qdd", np, qdd)?;
    if let Some(&k) = free.iter().find(|&&k| k >= np) {
        return Err(CrossingTrajectoryError::FreeCoordinate(k));
    }
    evaluate_at(model, data, ws, params, base, q, qd)?;
    if !(ws.analysis.inv_kappa <= tol.singular) {
        return Err(CrossingTrajectoryError::NotSingular {
            inv_kappa: ws.analysis.inv_kappa,
            limit: tol.singular,
        });
    }
    let before = ws.criterion(data, qdd)?;
    let g = |k: usize| (0..np).map(|i| ws.kernel[i] * data.m_t[(i, k)]).sum::<f64>();
    let g2: f64 = free.iter().map(|&k| g(k) * g(k)).sum();
    let scale = kernel_inertia(ws, data);
    if !(sqrt(g2) > 1e-9 * scale) {
        return Err(CrossingTrajectoryError::FreeCoordinate(
            free.first().copied().unwrap_or(0),
        ));
    }
    for &k in free {
        qdd[k] -= g(k) * before / g2;
    }
    Ok(before)
}

/// A crossing on `q_p` (every slice of length `n_p`).
#[derive(Debug, Clone, Copy)]
pub struct CrossingSpec<'a> {
    /// Start configuration (at rest).
    pub start: &'a [f64],
    /// Singular configuration `q_s`.
    pub singular: &'a [f64],
    /// `q̇_s` at the crossing.
    pub singular_velocity: &'a [f64],
    /// `q̈_s` at the crossing (must satisfy E5.5).
    pub singular_acceleration: &'a [f64],
    /// End configuration (at rest).
    pub end: &'a [f64],
    /// Time of the start, s.
    pub t_start: f64,
    /// Duration start → crossing, s (thesis: 2 s).
    pub to_singular: f64,
    /// Duration crossing → end, s (thesis: 2 s).
    pub from_singular: f64,
}

/// A waypoint at rest at `q` (all derivatives zero).
pub fn rest_waypoint(t: f64, q: &[f64]) -> Waypoint {
    Waypoint {
        t,
        values: q.iter().map(|&x| [x, 0.0, 0.0, 0.0, 0.0, 0.0]).collect(),
    }
}

/// The three waypoints of a crossing (start at rest, crossing state with zero third
/// and fourth derivatives, end at rest), after [`check_crossing`]. Chain them (with
/// other waypoints at rest before and after, if wanted) with `Trajectory::new(&w, 4)`.
pub fn crossing_waypoints(
    model: &Model,
    data: &mut Data,
    ws: &mut CrossingWorkspace,
    params: &CrossingParams,
    base: &[f64],
    spec: &CrossingSpec<'_>,
    tol: &CrossingTolerance,
) -> Result<([Waypoint; 3], CrossingCheck), CrossingTrajectoryError> {
    let np = model.np();
    check_len("start", np, spec.start)?;
    check_len("end", np, spec.end)?;
    if !spec.t_start.is_finite() {
        return Err(CrossingTrajectoryError::NonFinite("t_start"));
    }
    for (name, d) in [("to_singular", spec.to_singular), ("from_singular", spec.from_singular)] {
        if !(d.is_finite() && d > 0.0) {
            return Err(CrossingTrajectoryError::Duration(name));
        }
    }
    let check = check_crossing(
        model,
        data,
        ws,
        params,
        base,
        spec.singular,
        spec.singular_velocity,
        spec.singular_acceleration,
        tol,
    )?;
    let t1 = spec.t_start + spec.to_singular;
    let mid = Waypoint {
        t: t1,
        values: (0..np)
            .map(|k| {
                [
                    spec.singular[k],
                    spec.singular_velocity[k],
                    spec.singular_acceleration[k],
                    0.0,
                    0.0,
                    0.0,
                ]
            })
            .collect(),
    };
    let w = [
        rest_waypoint(spec.t_start, spec.start),
        mid,
        rest_waypoint(t1 + spec.from_singular, spec.end),
    ];
    Trajectory::new(&w, 4).map_err(CrossingTrajectoryError::Trajectory)?;
    Ok((w, check))
}

/// A trajectory file (`trajectories/*.toml`, read by `fpr_core::parse::load_trajectory`)
/// for `waypoints`: `header` lines become `#` comments, every waypoint writes `q`, `qd`,
/// `qdd`, `q3`, `q4` in full precision (shortest round-trip decimal), `notes[i]` (if
/// any, same length as `waypoints` or empty) as the waypoint's `note`.
pub fn to_toml(
    name: &str,
    description: &str,
    header: &str,
    coordinates: &[&str],
    waypoints: &[Waypoint],
    notes: &[&str],
    continuity: usize,
) -> String {
    let mut s = String::new();
    for line in header.lines() {
        if line.is_empty() {
            s.push_str("#\n");
        } else {
            let _ = writeln!(s, "# {line}");
        }
    }
    let _ = writeln!(s, "\nname = \"{name}\"");
    let _ = writeln!(s, "description = \"{description}\"");
    s.push_str("coordinates = [");
    for (i, c) in coordinates.iter().enumerate() {
        let _ = write!(s, "{}\"{c}\"", if i > 0 { ", " } else { "" });
    }
    s.push_str("]\n");
    let _ = writeln!(s, "continuity = {continuity}");
    for (i, w) in waypoints.iter().enumerate() {
        let _ = writeln!(s, "\n[[waypoint]]\nt = {:?}", w.t);
        for (d, key) in ["q", "qd", "qdd", "q3", "q4"].iter().enumerate() {
            let _ = write!(s, "{key} = [");
            for (k, b) in w.values.iter().enumerate() {
                let v = if b[d] == 0.0 { 0.0 } else { b[d] }; // no "-0.0"
                let _ = write!(s, "{}{:?}", if k > 0 { ", " } else { "" }, v);
            }
            s.push_str("]\n");
        }
        if let Some(n) = notes.get(i) {
            let _ = writeln!(s, "note = \"{n}\"");
        }
    }
    s
}

/// Cost of a crossing trajectory, the thesis's optimiser objective (§5.3.1: "minimiser la
/// norme des forces de poussée et l'accélération des angles sur les drones"), as we
/// define it (the thesis gives no formula or weights): over `[t0, t1]` sampled every
/// `dt`, the mean of `Σ_i ‖f_i‖²` (N²) plus `w_angle` times the mean of `Σ_i ‖f̂_i''‖²`
/// ((rad/s²)², the angular acceleration of the direction of drone `i`'s force, by
/// second differences), with `f_i` the drone forces of the feed-forward
/// `ν_J = (J_pᵀ)⁺(M_t q̈_p + c_t)` along the trajectory (exact through the crossing when
/// E5.5 holds there).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossingCost {
    /// Mean `Σ_i ‖f_i‖²`, N².
    pub thrust: f64,
    /// Mean `Σ_i ‖f̂_i''‖²`, (rad/s²)².
    pub angle: f64,
    /// `thrust + w_angle · angle`.
    pub total: f64,
    /// Largest `‖f_i‖`, N.
    pub thrust_peak: f64,
}

/// [`CrossingCost`] of `traj` (on `q_p`, other coordinates from `base` at rest).
pub fn crossing_cost(
    model: &Model,
    data: &mut Data,
    ws: &mut CrossingWorkspace,
    params: &CrossingParams,
    base: &[f64],
    traj: &Trajectory,
    (t0, t1, dt): (f64, f64, f64),
    w_angle: f64,
) -> Result<CrossingCost, CrossingTrajectoryError> {
    let (np, nf) = (model.np(), model.n_force_rows());
    let na = model.force_axes.len();
    if !(dt > 0.0 && t1 > t0 && w_angle >= 0.0) {
        return Err(CrossingTrajectoryError::Duration("dt"));
    }
    let steps = round((t1 - t0) / dt) as usize;
    let mut o = vec![[0.0; 6]; np];
    let (mut q, mut qd) = (vec![0.0; np], vec![0.0; np]);
    let mut nu = vec![0.0; np];
    let mut nu_j = vec![0.0; nf];
    let mut dirs: alloc::vec::Vec<f64> = alloc::vec::Vec::with_capacity((steps + 1) * nf);
    let (mut thrust, mut peak) = (0.0, 0.0f64);
    for k in 0..=steps {
        traj.eval(t0 + k as f64 * dt, &mut o);
        for i in 0..np {
            q[i] = o[i][0];
            qd[i] = o[i][1];
        }
        evaluate_at(model, data, ws, params, base, &q, &qd)?;
        for i in 0..np {
            let mut f = data.c_t[i];
            for j in 0..np {
                f += data.m_t[(i, j)] * o[j][2];
            }
            nu[i] = f;
        }
        // The pseudo-inverse: every singular value kept (Q = 1) except an exact zero.
        ws.pseudo_inverse_transpose(&nu, &mut nu_j)?;
        for d in 0..model.n_drones() {
            let f = &nu_j[d * na..(d + 1) * na];
            let n2: f64 = f.iter().map(|x| x * x).sum();
            thrust += n2;
            peak = peak.max(sqrt(n2));
            let n = sqrt(n2).max(1e-12);
            dirs.extend(f.iter().map(|x| x / n));
        }
    }
    let mut angle = 0.0;
    for k in 1..steps {
        for r in 0..nf {
            let a = (dirs[(k + 1) * nf + r] - 2.0 * dirs[k * nf + r] + dirs[(k - 1) * nf + r]) / (dt * dt);
            angle += a * a;
        }
    }
    let thrust = thrust / (steps + 1) as f64;
    let angle = if steps > 1 { angle / (steps - 1) as f64 } else { 0.0 };
    Ok(CrossingCost {
        thrust,
        angle,
        total: thrust + w_angle * angle,
        thrust_peak: peak,
    })
}

/// The free values of a crossing chosen by the optimiser.
#[derive(Debug, Clone, PartialEq)]
pub struct CrossingOptimum {
    /// `q̇_s` at the optimum (length `n_p`).
    pub singular_velocity: alloc::vec::Vec<f64>,
    /// `q̈_s` at the optimum (length `n_p`), E5.5 satisfied.
    pub singular_acceleration: alloc::vec::Vec<f64>,
    /// Its cost.
    pub cost: CrossingCost,
    /// Cost of the starting values (with `q̈_s[solve_for]` made to satisfy E5.5).
    pub start_cost: CrossingCost,
    /// Cost evaluations.
    pub evaluations: usize,
}

/// What [`optimise_crossing`] may change.
#[derive(Debug, Clone, Copy)]
pub struct CrossingFreeValues<'a> {
    /// Coordinates of `q̇_s` that are free.
    pub velocity: &'a [usize],
    /// Coordinates of `q̈_s` that are free.
    pub acceleration: &'a [usize],
    /// The coordinate of `q̈_s` set by E5.5 from the others.
    pub solve_for: usize,
    /// Weight of the angular term of [`CrossingCost`], N²/(rad/s²)².
    pub w_angle: f64,
    /// Cost sampling step, s.
    pub dt: f64,
    /// Largest number of cost evaluations.
    pub max_evaluations: usize,
}

/// The T5.1-style optimiser (§5.3.1; ours in detail): from `spec`'s crossing velocity and
/// acceleration, a Nelder–Mead search over the free entries of `q̇_s` and `q̈_s` (the
/// configurations stay those of `spec`) minimising [`crossing_cost`] over the crossing,
/// with `q̈_s[solve_for]` set by E5.5 at every evaluation (the constraint holds exactly).
/// A local minimum, as the thesis's. Planning code (allocates).
pub fn optimise_crossing(
    model: &Model,
    data: &mut Data,
    ws: &mut CrossingWorkspace,
    params: &CrossingParams,
    base: &[f64],
    spec: &CrossingSpec<'_>,
    free: &CrossingFreeValues<'_>,
    tol: &CrossingTolerance,
) -> Result<CrossingOptimum, CrossingTrajectoryError> {
    let np = model.np();
    let nv = free.velocity.len();
    let n = nv + free.acceleration.len();
    if let Some(&k) = free
        .velocity
        .iter()
        .chain(free.acceleration)
        .chain(core::iter::once(&free.solve_for))
        .find(|&&k| k >= np)
    {
        return Err(CrossingTrajectoryError::FreeCoordinate(k));
    }
    let t0 = spec.t_start;
    let t1 = t0 + spec.to_singular + spec.from_singular;
    let evaluations = core::cell::Cell::new(0usize);
    // x → (q̇_s, q̈_s) with E5.5 solved, and its cost.
    let eval_x = |x: &[f64],
                  data: &mut Data,
                  ws: &mut CrossingWorkspace|
     -> Result<(CrossingCost, alloc::vec::Vec<f64>, alloc::vec::Vec<f64>), CrossingTrajectoryError> {
        evaluations.set(evaluations.get() + 1);
        let mut qd = spec.singular_velocity.to_vec();
        let mut qdd = spec.singular_acceleration.to_vec();
        for (k, &c) in free.velocity.iter().enumerate() {
            qd[c] = x[k];
        }
        for (k, &c) in free.acceleration.iter().enumerate() {
            qdd[c] = x[nv + k];
        }
        solve_crossing_acceleration(
            model,
            data,
            ws,
            params,
            base,
            spec.singular,
            &qd,
            &mut qdd,
            &[free.solve_for],
            tol,
        )?;
        let s = CrossingSpec {
            singular_velocity: &qd,
            singular_acceleration: &qdd,
            ..*spec
        };
        let (w, _) = crossing_waypoints(model, data, ws, params, base, &s, tol)?;
        let traj = Trajectory::new(&w, 4).map_err(CrossingTrajectoryError::Trajectory)?;
        let c = crossing_cost(model, data, ws, params, base, &traj, (t0, t1, free.dt), free.w_angle)?;
        Ok((c, qd, qdd))
    };
    let x0: alloc::vec::Vec<f64> = free
        .velocity
        .iter()
        .map(|&c| spec.singular_velocity[c])
        .chain(free.acceleration.iter().map(|&c| spec.singular_acceleration[c]))
        .collect();
    let start = eval_x(&x0, data, ws)?;
    // Nelder–Mead (standard coefficients 1, 2, 0.5, 0.5); initial steps 10 % of each
    // value or 0.01.
    let mut simplex: alloc::vec::Vec<(alloc::vec::Vec<f64>, f64)> = alloc::vec![(x0.clone(), start.0.total)];
    for k in 0..n {
        let mut x = x0.clone();
        x[k] += if abs(x[k]) > 1e-3 { 0.1 * x[k] } else { 0.01 };
        let c = eval_x(&x, data, ws)?.0.total;
        simplex.push((x, c));
    }
    while evaluations.get() < free.max_evaluations {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let spread = simplex[n].1 - simplex[0].1;
        if spread <= 1e-12 * (1.0 + abs(simplex[0].1)) {
            break;
        }
        let mut centroid = alloc::vec![0.0; n];
        for (x, _) in &simplex[..n] {
            for k in 0..n {
                centroid[k] += x[k] / n as f64;
            }
        }
        let along = |t: f64| -> alloc::vec::Vec<f64> {
            (0..n)
                .map(|k| centroid[k] + t * (simplex[n].0[k] - centroid[k]))
                .collect()
        };
        let xr = along(-1.0);
        let cr = eval_x(&xr, data, ws)?.0.total;
        if cr < simplex[0].1 {
            let xe = along(-2.0);
            let ce = eval_x(&xe, data, ws)?.0.total;
            simplex[n] = if ce < cr { (xe, ce) } else { (xr, cr) };
        } else if cr < simplex[n - 1].1 {
            simplex[n] = (xr, cr);
        } else {
            let xc = along(0.5);
            let cc = eval_x(&xc, data, ws)?.0.total;
            if cc < simplex[n].1 {
                simplex[n] = (xc, cc);
            } else {
                let best = simplex[0].0.clone();
                for item in simplex.iter_mut().skip(1) {
                    let x: alloc::vec::Vec<f64> = (0..n).map(|k| best[k] + 0.5 * (item.0[k] - best[k])).collect();
                    let c = eval_x(&x, data, ws)?.0.total;
                    *item = (x, c);
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    let best = simplex[0].0.clone();
    let (cost, qd, qdd) = eval_x(&best, data, ws)?;
    Ok(CrossingOptimum {
        singular_velocity: qd,
        singular_acceleration: qdd,
        cost,
        start_cost: start.0,
        evaluations: evaluations.get(),
    })
}
