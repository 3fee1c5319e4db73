//! Joint coordinates of the two-drone robot (§3.2) from the two drones' estimates:
//! rotor-frame poses → [`Layout::poses_from_rotor_frames`] → [`geometric_model`] (in a
//! given assembly mode) → `q`; `q̇` from the drone twists by the least squares of
//! E3.24–E3.25, `q̇ = (JᵀJ)⁻¹ Jᵀ t` with `J` the full model's rotor-frame Jacobian
//! (the same relation as [`crate::two_drone::joint_rates`], here without allocation).
//!
//! Coordinates: the model's `q` must start with `[y, x, z, ψ, θ, φ, q_2, q_3, φ_1]`
//! (the order of [`crate::two_drone::Solution::q`], that of every `robots/two_drones_*.toml`),
//! followed by the pivot `q_4` for robots with the extra pivot (`n_q = 10`). Angles:
//! ZYX, `R = R_z(ψ)R_y(θ)R_x(φ)` (E3.16).

use super::assembly::{INERTIA_TWIST_STD, InertiaTracker, ModeTracker, ModeTracking, fold_measure};
use crate::data::Data;
use crate::fmath::wrap_angle;
use crate::full_model::{FullModelError, rotor_jacobians_at};
use crate::linalg::{cholesky, cholesky_solve_vec, gram};
use crate::model::Model;
use crate::two_drone::{AssemblyMode, DronePoses, Geometry, GeometryError, Layout, Solution, geometric_model};
use alloc::vec;
use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// One drone's estimated state, as [`super::Ekf`] gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroneEstimate {
    /// Rotor-frame origin `D`, m, `F_o`.
    pub position: Vector3<f64>,
    /// `ᵒR_d`.
    pub rotation: Matrix3<f64>,
    /// Velocity of `D`, m/s, `F_o`.
    pub velocity: Vector3<f64>,
    /// Angular velocity, rad/s, in `F_d`.
    pub angular_velocity: Vector3<f64>,
}

impl DroneEstimate {
    /// From a filter's current estimate.
    pub fn from_ekf(ekf: &super::Ekf) -> Self {
        Self {
            position: ekf.position(),
            rotation: ekf.rotation(),
            velocity: ekf.velocity(),
            angular_velocity: ekf.angular_velocity(),
        }
    }
}

/// Why the robot's coordinates could not be computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TwoDroneEstimateError {
    /// The model is not a two-drone robot of §3.2 (no [`Layout`], or `n_q` not 9 or 10).
    NotTwoDrone,
    /// The geometric model has no solution for these poses.
    Geometry(GeometryError),
    /// The full model could not be evaluated (for `J`).
    Model(FullModelError),
    /// `JᵀJ` is not positive definite (parallel singularity `q_2 = kπ` or `θ = ±π/2`):
    /// `q` is valid, `q̇` is not.
    Singular,
}

impl core::fmt::Display for TwoDroneEstimateError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotTwoDrone => f.write_str("the model is not a two-drone robot"),
            Self::Geometry(e) => write!(f, "geometric model: {e}"),
            Self::Model(e) => write!(f, "full model: {e}"),
            Self::Singular => f.write_str("joint rates undefined at a singularity"),
        }
    }
}

impl core::error::Error for TwoDroneEstimateError {}

/// The mode tracker of [`ModeTracking::Continuity`] or [`ModeTracking::Inertia`].
#[derive(Debug, Clone)]
enum Tracker {
    Continuity(ModeTracker),
    Inertia(InertiaTracker),
}

impl Tracker {
    fn zone_edge(&self) -> f64 {
        match self {
            Self::Continuity(t) => t.zone_edge(),
            Self::Inertia(t) => t.zone_edge(),
        }
    }
    fn reset(&mut self) {
        match self {
            Self::Continuity(t) => t.reset(),
            Self::Inertia(t) => t.reset(),
        }
    }
    fn tracking(&self) -> ModeTracking {
        match self {
            Self::Continuity(t) => ModeTracking::Continuity(*t.params()),
            Self::Inertia(t) => ModeTracking::Inertia(*t.params()),
        }
    }
}

/// Index of `q_2` in the model's coordinates (module documentation).
const Q2: usize = 6;

/// Preallocated estimator of `q`, `q̇` for one two-drone model.
#[derive(Debug, Clone)]
pub struct TwoDroneEstimator {
    layout: Layout,
    mode: AssemblyMode,
    tracker: Option<Tracker>,
    switches: u64,
    clamped: u64,
    at_fold: bool,
    data: Data,
    jtj: DMatrix<f64>,
    chol: DMatrix<f64>,
    twist: DVector<f64>,
    rhs: DVector<f64>,
    unit: DVector<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
}

impl TwoDroneEstimator {
    /// For `model` in assembly `mode`. Allocates the workspaces.
    pub fn new(model: &Model, mode: AssemblyMode) -> Result<Self, TwoDroneEstimateError> {
        let layout = Layout::from_model(model).ok_or(TwoDroneEstimateError::NotTwoDrone)?;
        let nq = model.nq();
        if nq != 9 && nq != 10 {
            return Err(TwoDroneEstimateError::NotTwoDrone);
        }
        Ok(Self {
            layout,
            mode,
            tracker: None,
            switches: 0,
            clamped: 0,
            at_fold: false,
            data: Data::new(model),
            jtj: DMatrix::zeros(nq, nq),
            chol: DMatrix::zeros(nq, nq),
            twist: DVector::zeros(12),
            rhs: DVector::zeros(nq),
            unit: DVector::zeros(nq),
            q: vec![0.0; nq],
            qd: vec![0.0; nq],
        })
    }

    /// Assembly mode used.
    pub fn mode(&self) -> AssemblyMode {
        self.mode
    }
    /// Changes the assembly mode (e.g. after a planned singularity crossing). A
    /// [`ModeTracking::Continuity`] or [`ModeTracking::Inertia`] tracker restarts from it.
    pub fn set_mode(&mut self, mode: AssemblyMode) {
        self.mode = mode;
        if let Some(t) = &mut self.tracker {
            t.reset();
        }
    }
    /// Chooses how [`TwoDroneEstimator::update_at`] selects the mode (the tracker starts
    /// from the current mode). [`ModeTracking::Fixed`] by default.
    pub fn set_tracking(&mut self, tracking: ModeTracking) {
        self.tracker = match tracking {
            ModeTracking::Fixed => None,
            ModeTracking::Continuity(p) => Some(Tracker::Continuity(ModeTracker::new(p))),
            ModeTracking::Inertia(p) => Some(Tracker::Inertia(InertiaTracker::new(p))),
        };
    }
    /// How the mode is selected.
    pub fn tracking(&self) -> ModeTracking {
        self.tracker.as_ref().map_or(ModeTracking::Fixed, Tracker::tracking)
    }
    /// The [`ModeTracking::Continuity`] tracker, if that is the tracking.
    pub fn tracker(&self) -> Option<&ModeTracker> {
        match &self.tracker {
            Some(Tracker::Continuity(t)) => Some(t),
            _ => None,
        }
    }
    /// The [`ModeTracking::Inertia`] tracker, if that is the tracking.
    pub fn inertia_tracker(&self) -> Option<&InertiaTracker> {
        match &self.tracker {
            Some(Tracker::Inertia(t)) => Some(t),
            _ => None,
        }
    }
    /// Mode changes made by the tracker since construction (not those of
    /// [`TwoDroneEstimator::set_mode`]).
    pub fn switches(&self) -> u64 {
        self.switches
    }
    /// Updates whose drones were a noise farther apart than `ℓ_1 + ℓ_2` and were solved
    /// at the singularity (with a tracker only; see [`TwoDroneEstimator::coordinates`]).
    pub fn clamped(&self) -> u64 {
        self.clamped
    }
    /// Forgets the tracker's motion (after a filter reset); the counter is kept.
    pub fn reset_tracking(&mut self) {
        if let Some(t) = &mut self.tracker {
            t.reset();
        }
    }
    /// Layout read from the model.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }
    /// Last `q` (model order), rad and m.
    pub fn q(&self) -> &[f64] {
        &self.q
    }
    /// Last `q̇` (model order), rad/s and m/s.
    pub fn qd(&self) -> &[f64] {
        &self.qd
    }

    /// Computes `q` only (geometric model, in the current mode). No allocation. With
    /// [`ModeTracking::Continuity`] or [`ModeTracking::Inertia`], drones farther apart than `ℓ_1 + ℓ_2` by no more than
    /// the tracking zone's noise (fold measure `y ≥ −4 sin²(zone/2)`) are solved at the
    /// singularity (`q_2 = 0`, their in-plane separation scaled to `ℓ_1 + ℓ_2`) instead of
    /// failing: that is where a crossing puts them, and the noise does the rest.
    pub fn coordinates(&mut self, d1: &DroneEstimate, d2: &DroneEstimate) -> Result<&[f64], TwoDroneEstimateError> {
        let poses = self
            .layout
            .poses_from_rotor_frames(&d1.rotation, &d1.position, &d2.rotation, &d2.position);
        let edge = self.tracker.as_ref().map(Tracker::zone_edge);
        let (sol, fold) =
            solve(&self.layout.geometry, &poses, self.mode, edge).map_err(TwoDroneEstimateError::Geometry)?;
        self.at_fold = fold;
        self.clamped += u64::from(fold);
        self.q[..9].copy_from_slice(&sol.q);
        if self.q.len() == 10 {
            self.q[9] = sol.pivot;
        }
        Ok(&self.q)
    }

    /// [`TwoDroneEstimator::update`] at estimator time `time` (s) with the mode selected
    /// by the tracking ([`TwoDroneEstimator::set_tracking`]; with
    /// [`ModeTracking::Fixed`] exactly [`TwoDroneEstimator::update`]). With
    /// [`ModeTracking::Continuity`] the tracker reads the fold measure of the poses
    /// ([`fold_measure`]), chooses the mode, and the update runs in that mode. With
    /// [`ModeTracking::Inertia`], `q_2` and `q̇_2` are blended from the tracker's filter to
    /// the measured branch with its [`InertiaTracker::weight`] (`φ`, `q_3` interpolated
    /// between the two branches at the blended `q_2`, the other rates the least squares
    /// with `q̇_2` given): no jump at the switch, and no [`TwoDroneEstimateError::Singular`]
    /// inside the zone (the rates other than `q̇_2` stay determined at the fold). No allocation.
    pub fn update_at(
        &mut self,
        model: &Model,
        time: f64,
        d1: &DroneEstimate,
        d2: &DroneEstimate,
    ) -> Result<(&[f64], &[f64]), TwoDroneEstimateError> {
        let Some(t) = &mut self.tracker else {
            return self.update(model, d1, d2);
        };
        let poses = self
            .layout
            .poses_from_rotor_frames(&d1.rotation, &d1.position, &d2.rotation, &d2.position);
        let y = fold_measure(&self.layout.geometry, &poses);
        let mode = match t {
            Tracker::Continuity(t) => t.select(time, y, self.mode),
            Tracker::Inertia(t) => t.select(time, y, self.mode),
        };
        if mode != self.mode {
            self.mode = mode;
            self.switches += 1;
        }
        let Tracker::Inertia(t) = t else {
            return self.update(model, d1, d2);
        };
        let (q2f, w, edge) = (t.state().0, t.weight(), t.zone_edge());
        self.coordinates(d1, d2)?;
        if w > 0.0 {
            // The other branch, and q between the branches at the blended q2.
            let other = match self.mode {
                AssemblyMode::Positive => AssemblyMode::Negative,
                AssemblyMode::Negative => AssemblyMode::Positive,
            };
            let (o, _) =
                solve(&self.layout.geometry, &poses, other, Some(edge)).map_err(TwoDroneEstimateError::Geometry)?;
            let (m_phi, m_q2, m_q3) = (self.q[Q2 - 1], self.q[Q2], self.q[Q2 + 1]);
            let (o_phi, o_q2, o_q3) = (o.q[Q2 - 1], o.q[Q2], o.q[Q2 + 1]);
            let q2 = w * q2f + (1.0 - w) * m_q2;
            let gap = m_q2 - o_q2;
            let f = if gap.abs() > 1e-12 {
                ((q2 - o_q2) / gap).clamp(0.0, 1.0)
            } else {
                1.0
            };
            self.q[Q2 - 1] = wrap_angle(o_phi + f * wrap_angle(m_phi - o_phi));
            self.q[Q2] = q2;
            self.q[Q2 + 1] = wrap_angle(o_q3 + f * wrap_angle(m_q3 - o_q3));
        }
        // Rates: the least squares (and the variance of its q̇2 for the tracker), then,
        // inside the zone, again with q̇2 given (blended).
        self.normal_equations(model, d1, d2)?;
        let mut ls = None;
        if !self.at_fold && cholesky(&self.jtj, &mut self.chol).is_ok() {
            cholesky_solve_vec(&self.chol, &mut self.rhs);
            if self.rhs.iter().all(|x| x.is_finite()) {
                self.unit.fill(0.0);
                self.unit[Q2] = 1.0;
                cholesky_solve_vec(&self.chol, &mut self.unit);
                let var = INERTIA_TWIST_STD * INERTIA_TWIST_STD * self.unit[Q2];
                ls = Some((self.rhs[Q2], var));
                if w <= 0.0 {
                    self.qd.copy_from_slice(self.rhs.as_slice());
                }
            }
            if w > 0.0 {
                // The right-hand side again, for the solve with q̇2 given below.
                self.rhs.gemv_tr(1.0, &self.data.j, &self.twist, 0.0);
            }
        }
        let mut qd2f = 0.0;
        if let Some(Tracker::Inertia(t)) = &mut self.tracker {
            if let Some((v, var)) = ls {
                t.correct_rate(v, var);
            }
            qd2f = t.state().1;
        }
        if w <= 0.0 {
            return match ls {
                Some(_) => Ok((&self.q, &self.qd)),
                None => Err(TwoDroneEstimateError::Singular),
            };
        }
        let qd2 = match ls {
            Some((v, _)) => w * qd2f + (1.0 - w) * v,
            None => qd2f,
        };
        // JᵀJ q̇ = Jᵀt with the row and column of q̇2 replaced by q̇2 = given.
        let n = self.rhs.len();
        for i in 0..n {
            if i != Q2 {
                self.rhs[i] -= self.jtj[(i, Q2)] * qd2;
            }
            self.jtj[(i, Q2)] = 0.0;
            self.jtj[(Q2, i)] = 0.0;
        }
        self.rhs[Q2] = qd2;
        self.jtj[(Q2, Q2)] = 1.0;
        self.solve_normal_equations()?;
        Ok((&self.q, &self.qd))
    }

    /// `q̇` from the normal equations in the workspaces (`JᵀJ q̇ = Jᵀt`, by Cholesky);
    /// [`TwoDroneEstimateError::Singular`] (and `q̇` unchanged) when `JᵀJ` is not positive
    /// definite or the solution is not finite.
    fn solve_normal_equations(&mut self) -> Result<(), TwoDroneEstimateError> {
        cholesky(&self.jtj, &mut self.chol).map_err(|_| TwoDroneEstimateError::Singular)?;
        cholesky_solve_vec(&self.chol, &mut self.rhs);
        if !self.rhs.iter().all(|x| x.is_finite()) {
            return Err(TwoDroneEstimateError::Singular);
        }
        self.qd.copy_from_slice(self.rhs.as_slice());
        Ok(())
    }

    /// `J` at the current `q`, the twists `t`, `JᵀJ` and `Jᵀt` into the workspaces.
    fn normal_equations(
        &mut self,
        model: &Model,
        d1: &DroneEstimate,
        d2: &DroneEstimate,
    ) -> Result<(), TwoDroneEstimateError> {
        rotor_jacobians_at(model, &mut self.data, &self.q).map_err(TwoDroneEstimateError::Model)?;
        for (i, d) in [d1, d2].iter().enumerate() {
            let v = d.rotation.transpose() * d.velocity;
            for k in 0..3 {
                self.twist[6 * i + k] = v[k];
                self.twist[6 * i + 3 + k] = d.angular_velocity[k];
            }
        }
        let j = &self.data.j;
        let sized = gram(j, &mut self.jtj).is_ok();
        debug_assert!(sized);
        self.rhs.gemv_tr(1.0, j, &self.twist, 0.0);
        Ok(())
    }

    /// Computes `q` (geometric model) then `q̇` (least squares on the rotor-frame twists
    /// `[ᵈv(D); ᵈω]` of both drones, in `F_d`). No allocation. On
    /// [`TwoDroneEstimateError::Singular`] `q` is updated and `q̇` is left unchanged (also
    /// when the poses were solved at the singularity, see [`TwoDroneEstimator::coordinates`]).
    pub fn update(
        &mut self,
        model: &Model,
        d1: &DroneEstimate,
        d2: &DroneEstimate,
    ) -> Result<(&[f64], &[f64]), TwoDroneEstimateError> {
        self.coordinates(d1, d2)?;
        if self.at_fold {
            // Exactly singular: q̇ is undefined there (JᵀJ is singular to rounding and its
            // Cholesky factor gave q̇ of 1e5–1e6 rad/s): the last q̇ is kept.
            return Err(TwoDroneEstimateError::Singular);
        }
        self.normal_equations(model, d1, d2)?;
        self.solve_normal_equations()?;
        Ok((&self.q, &self.qd))
    }
}

/// The geometric model in `mode`; with a tracker's zone edge `edge` (on the fold
/// measure), drones farther apart than `ℓ_1 + ℓ_2` with `y ≥ −edge` are solved at the
/// singularity ([`onto_fold`]; the flag says so).
fn solve(
    g: &Geometry,
    poses: &DronePoses,
    mode: AssemblyMode,
    edge: Option<f64>,
) -> Result<(Solution, bool), GeometryError> {
    match geometric_model(g, poses, mode) {
        // Drones a noise farther apart than ℓ1 + ℓ2 (the fold measure y ≥ −(the zone's
        // edge), i.e. within K σ_y of the singularity) are at the singularity, not an
        // error — the in-plane separation is brought back to ℓ1 + ℓ2 (q_2 = 0). Without
        // it a crossing in flight fails the geometry on the noise.
        Err(GeometryError::Unreachable(d))
            if d > g.l1 + g.l2 && edge.zip(fold_measure(g, poses)).is_some_and(|(e, y)| y >= -e) =>
        {
            geometric_model(g, &onto_fold(g, poses, d), mode).map(|s| (s, true))
        }
        r => r.map(|s| (s, false)),
    }
}

/// `poses` with drone 2's joint point moved along `O_1O_3` in the robot plane so that the
/// in-plane distance `d` (> `ℓ_1 + ℓ_2`) becomes `ℓ_1 + ℓ_2`: the singular configuration
/// nearest the measurement (the out-of-plane offset is kept).
fn onto_fold(g: &Geometry, poses: &DronePoses, d: f64) -> DronePoses {
    let a = crate::rotation::zyx_angles(&poses.rotation1);
    let rp = crate::rotation::zyx(a[0], a[1], 0.0);
    let mut p = rp.transpose() * (poses.r2 - poses.r1);
    let f = (g.l1 + g.l2) / d;
    p[1] *= f;
    p[2] *= f;
    let mut out = *poses;
    out.r2 = poses.r1 + rp * p;
    out
}
