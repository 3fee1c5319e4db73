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

use super::assembly::{ModeTracker, ModeTracking, fold_measure};
use crate::data::Data;
use crate::full_model::{FullModelError, rotor_jacobians};
use crate::linalg::{cholesky, cholesky_solve_vec};
use crate::model::Model;
use crate::two_drone::{AssemblyMode, GeometryError, Layout, geometric_model};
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

/// Preallocated estimator of `q`, `q̇` for one two-drone model.
#[derive(Debug, Clone)]
pub struct TwoDroneEstimator {
    layout: Layout,
    mode: AssemblyMode,
    tracker: Option<ModeTracker>,
    switches: u64,
    clamped: u64,
    at_fold: bool,
    data: Data,
    jtj: DMatrix<f64>,
    chol: DMatrix<f64>,
    twist: DVector<f64>,
    rhs: DVector<f64>,
    zeros: Vec<f64>,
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
            zeros: vec![0.0; nq],
            q: vec![0.0; nq],
            qd: vec![0.0; nq],
        })
    }

    /// Assembly mode used.
    pub fn mode(&self) -> AssemblyMode {
        self.mode
    }
    /// Changes the assembly mode (e.g. after a planned singularity crossing). A
    /// [`ModeTracking::Continuity`] tracker restarts from it.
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
            ModeTracking::Continuity(p) => Some(ModeTracker::new(p)),
        };
    }
    /// How the mode is selected.
    pub fn tracking(&self) -> ModeTracking {
        self.tracker
            .as_ref()
            .map_or(ModeTracking::Fixed, |t| ModeTracking::Continuity(*t.params()))
    }
    /// The continuity tracker, if any.
    pub fn tracker(&self) -> Option<&ModeTracker> {
        self.tracker.as_ref()
    }
    /// Mode changes made by the tracker since construction (not those of
    /// [`TwoDroneEstimator::set_mode`]).
    pub fn switches(&self) -> u64 {
        self.switches
    }
    /// Updates whose drones were a noise farther apart than `ℓ_1 + ℓ_2` and were solved
    /// at the singularity (continuity tracking only; see [`TwoDroneEstimator::coordinates`]).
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

    /// Computes `q` only (geometric model). No allocation. With
    /// [`ModeTracking::Continuity`], drones farther apart than `ℓ_1 + ℓ_2` by no more than
    /// the tracking zone's noise (fold measure `y ≥ −4 sin²(zone/2)`) are solved at the
    /// singularity (`q_2 = 0`, their in-plane separation scaled to `ℓ_1 + ℓ_2`) instead of
    /// failing: that is where a crossing puts them, and the noise does the rest.
    pub fn coordinates(&mut self, d1: &DroneEstimate, d2: &DroneEstimate) -> Result<&[f64], TwoDroneEstimateError> {
        let poses = self
            .layout
            .poses_from_rotor_frames(&d1.rotation, &d1.position, &d2.rotation, &d2.position);
        let g = &self.layout.geometry;
        self.at_fold = false;
        let sol = match geometric_model(g, &poses, self.mode) {
            // With continuity tracking: drones a noise farther apart than ℓ1 + ℓ2 (the fold
            // measure y ≥ −(the zone's edge), i.e. within K σ_y of the singularity) are at the
            // singularity, not an error — the in-plane separation is brought back to ℓ1 + ℓ2
            // (q_2 = 0). Without it a crossing in flight fails the geometry on the noise.
            Err(GeometryError::Unreachable(d))
                if d > g.l1 + g.l2
                    && self
                        .tracker
                        .as_ref()
                        .zip(fold_measure(g, &poses))
                        .is_some_and(|(t, y)| y >= -t.zone_edge()) =>
            {
                self.clamped += 1;
                self.at_fold = true;
                geometric_model(g, &onto_fold(g, &poses, d), self.mode)
            }
            r => r,
        }
        .map_err(TwoDroneEstimateError::Geometry)?;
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
    /// ([`fold_measure`]), chooses the mode, and the update runs in that mode. No allocation.
    pub fn update_at(
        &mut self,
        model: &Model,
        time: f64,
        d1: &DroneEstimate,
        d2: &DroneEstimate,
    ) -> Result<(&[f64], &[f64]), TwoDroneEstimateError> {
        if let Some(t) = &mut self.tracker {
            let poses = self
                .layout
                .poses_from_rotor_frames(&d1.rotation, &d1.position, &d2.rotation, &d2.position);
            let y = fold_measure(&self.layout.geometry, &poses);
            let mode = t.select(time, y, self.mode);
            if mode != self.mode {
                self.mode = mode;
                self.switches += 1;
            }
        }
        self.update(model, d1, d2)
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
        rotor_jacobians(model, &mut self.data, &self.q, &self.zeros).map_err(TwoDroneEstimateError::Model)?;
        for (i, d) in [d1, d2].iter().enumerate() {
            let v = d.rotation.transpose() * d.velocity;
            for k in 0..3 {
                self.twist[6 * i + k] = v[k];
                self.twist[6 * i + 3 + k] = d.angular_velocity[k];
            }
        }
        let j = &self.data.j;
        self.jtj.gemm_tr(1.0, j, j, 0.0);
        cholesky(&self.jtj, &mut self.chol).map_err(|_| TwoDroneEstimateError::Singular)?;
        self.rhs.gemv_tr(1.0, j, &self.twist, 0.0);
        cholesky_solve_vec(&self.chol, &mut self.rhs);
        if !self.rhs.iter().all(|x| x.is_finite()) {
            return Err(TwoDroneEstimateError::Singular);
        }
        self.qd.copy_from_slice(self.rhs.as_slice());
        Ok((&self.q, &self.qd))
    }
}

/// `poses` with drone 2's joint point moved along `O_1O_3` in the robot plane so that the
/// in-plane distance `d` (> `ℓ_1 + ℓ_2`) becomes `ℓ_1 + ℓ_2`: the singular configuration
/// nearest the measurement (the out-of-plane offset is kept).
fn onto_fold(
    g: &crate::two_drone::Geometry,
    poses: &crate::two_drone::DronePoses,
    d: f64,
) -> crate::two_drone::DronePoses {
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
