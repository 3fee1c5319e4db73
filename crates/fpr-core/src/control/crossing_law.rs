//! The singularity-crossing controller (thesis §5.2, Fig. 5.6) behind the common
//! [`Controller`] interface, `kind = "crossing"`, for any robot file whose `J_p` is square
//! (`n_f = n_p`: `two_drones_*`, `three_drones`) or tall.
//!
//! One tick, reference on `q_p` ([`ReferenceSpace::Passive`]):
//!
//! * **drone coordinates** ([`TrackingSpace::Drones`], §5.2.2, the thesis's choice for its
//!   simulation): the reference is mapped to the drone points `q_x` through the model
//!   (`q_x^d = x(q_p^d)`, `q̇_x^d = J_p q̇_p^d`, `q̈_x^d = J_p q̈_p^d + J̇_p q̇_p^d`, E5.14–E5.15,
//!   at the reference configuration); the measured `q_x`, `q̇_x = J_p q̇_p` (the kernel
//!   component of a noisy `q̇_p` is annihilated by `J_p`); the backend's outer law (PID or
//!   adaptive, chapter 3) gives `ν_x`; [`super::crossing::drone_coordinate_step`] gives the blended `q̇_p`
//!   (kernel component from `q̇_p^d`), `q̈_p` (E5.20 with `q̈_p` on its left, the misprint
//!   corrected), `ν = M_t q̈_p + c_t` and `ν_J` (E5.13 corrected: `U (Sᵀ)⁺ Q Vᵀ ν`). Needs
//!   `n_f = n_p`.
//! * **passive coordinates** ([`TrackingSpace::Passive`], §5.2.1, E5.6 + E5.13): the outer
//!   law on `e_p = q_p − q_p^d` with the measured `q̇_p`, `ν = M_t ν_p + c_t`, `ν_J` by the
//!   same projection. Works for tall `J_p` too.
//!
//! With the adaptive outer law, `J_{p,α} = diag(α̂) J_p` (rows of drone `i` scaled by
//! `α̂_i`), so `J_{p,α}ᵀ x = ν ⇔ J_pᵀ (diag(α̂) x) = ν`: the projected `ν_J` is divided
//! drone by drone by `α̂_i` (exactly the regular laws' `(J_{p,α}ᵀ)⁺ ν` when `J_p` is
//! invertible, and still bounded at the singularity).
//!
//! Everything after `ν_J` is the backend's, unchanged: the two-drone controller of
//! §3.2.5–§3.2.6 (lateral laws, planar thrust and angles, filters, inner sliding mode
//! with E3.57, rotor speeds, adaptation) for two rigid drones, the chapter-2 cascade for
//! spherical drones. In drone coordinates the adaptation of the cascade receives
//! `σ_p = J_pᵀ σ_x`, which turns its `J_{v,i} M_t⁻¹ σ_p` into the two-drone law's
//! `J_{v,i} M_t⁻¹ J_pᵀ σ_x` (re-derived in [`super::two_drone`]).
//!
//! No allocation, no panic per tick; an invalid input (wrong length, non-finite, `dt ≤ 0`,
//! model or SVD failure) holds the last command and raises [`Flags::invalid_input`].
//! [`Flags::near_singular`] is raised while a blend factor is below 1.

use super::cascade::{self, Cascade, CascadeEstimate, CascadeSetpoint, OuterLaw};
use super::crossing::{
    Analysis, CrossingParams, CrossingWorkspace, DroneCoordinateInput, drone_coordinate_step_configured,
};
use super::rotor_command::RotorCommand;
use super::two_drone::{self, TwoDrone, TwoDroneSetpoint};
use super::{Controller, Estimate, Flags, Reference, ReferenceSpace, Signal};
use crate::data::Data;
use crate::decoupled;
use crate::fmath::abs;
use crate::kinematics;
use crate::model::Model;
use crate::singularity::platform_det_d;
use alloc::boxed::Box;
use alloc::vec;
use alloc::vec::Vec;
use nalgebra::DMatrix;

/// Coordinates of the tracking error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackingSpace {
    /// Drone points `q_x` with the second-order kinematics of E5.15–E5.20 (§5.2.2; needs
    /// a square `J_p`).
    Drones,
    /// Passive coordinates `q_p` with the projection of E5.13 only (§5.2.1).
    Passive,
}

/// The law after `ν_J`: the regular controller of the robot.
#[derive(Debug, Clone)]
pub enum Backend {
    /// Two rigid drones (§3.2.5–§3.2.6).
    TwoDrone(Box<TwoDrone>),
    /// Spherical drones, chapter-2 cascade.
    Cascade(Box<Cascade>),
}

/// Why crossing-law parameters were refused.
#[derive(Debug, Clone, PartialEq)]
pub enum CrossingLawError {
    /// The crossing thresholds are invalid.
    Params(&'static str),
    /// The model does not fit (its `J_p` is wide, or not square for drone coordinates).
    Model(&'static str),
}

impl core::fmt::Display for CrossingLawError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Params(w) => write!(f, "crossing parameters: {w}"),
            Self::Model(w) => write!(f, "crossing law: {w}"),
        }
    }
}

impl core::error::Error for CrossingLawError {}

/// Crossing-specific constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossingLawParams {
    /// Blends and SVD limits ([`CrossingParams`]).
    pub crossing: CrossingParams,
    /// Tracking coordinates.
    pub space: TrackingSpace,
}

/// Signals of the last valid tick.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CrossingLawStatus {
    /// Singular-value analysis of `J_p` at the estimate.
    pub analysis: Analysis,
    /// Singular values of `J_p`, descending (units of `J_p`: 1 or m/rad), `n_p`.
    pub singular_values: Vec<f64>,
    /// `det J_p` (square `J_p`; 0 otherwise). Changes sign through a crossing.
    pub det_jp: f64,
    /// `det D` of the three-drone robot (E3.8–E3.9); 0 for other robots.
    pub det_d: f64,
    /// E5.5 for the demanded motion, `q̇_{p,s}ᵀ ν` (N or N·m): the part of `ν` the
    /// projection drops.
    pub criterion: f64,
    /// Tracked coordinates (`q_x` or `q_p`), measured, m or rad.
    pub tracked: Vec<f64>,
    /// Their reference.
    pub tracked_desired: Vec<f64>,
    /// `ν` (N, N·m), `n_p`.
    pub nu: Vec<f64>,
    /// `ν_J` after the `α̂` division (N, world frame at the `O_i`), `n_f`.
    pub nu_j: Vec<f64>,
    /// Flags of the last tick.
    pub flags: Flags,
}

/// The crossing controller: parameters, backend law, crossing workspace, scratch.
#[derive(Debug, Clone)]
pub struct CrossingLaw {
    /// Crossing constants.
    pub params: CrossingLawParams,
    /// The regular controller after `ν_J` (its parameters and state).
    pub backend: Backend,
    /// SVD workspace of `J_p`.
    pub ws: CrossingWorkspace,
    /// Signals of the last tick.
    pub status: CrossingLawStatus,
    /// Model workspace of the reference and of the crossing step.
    data: Data,
    q_ref: Vec<f64>,
    qd_ref: Vec<f64>,
    qp_ref: Vec<f64>,
    x_d: Vec<f64>,
    xd_d: Vec<f64>,
    xdd_d: Vec<f64>,
    x_dot: Vec<f64>,
    nu_x: Vec<f64>,
    tmp_p: Vec<f64>,
    lu: DMatrix<f64>,
    zeros: Vec<f64>,
}

impl CrossingLaw {
    /// The crossing law for `model` with `params` and its regular `backend` (built for the
    /// same model).
    pub fn new(params: CrossingLawParams, backend: Backend, model: &Model) -> Result<Self, CrossingLawError> {
        params.crossing.validate().map_err(|e| match e {
            super::crossing::CrossingError::Params(w) => CrossingLawError::Params(w),
            _ => CrossingLawError::Params("invalid thresholds"),
        })?;
        let (nq, np, nf) = (model.nq(), model.np(), model.n_force_rows());
        let ws =
            CrossingWorkspace::new(model).map_err(|_| CrossingLawError::Model("J_p has fewer rows than columns"))?;
        if params.space == TrackingSpace::Drones && nf != np {
            return Err(CrossingLawError::Model(
                "space = \"drones\" needs a square J_p (n_p = 3n); use space = \"passive\"",
            ));
        }
        if let Backend::TwoDrone(t) = &backend
            && params.space == TrackingSpace::Passive
            && matches!(t.params.outer, OuterLaw::Adaptive(_))
        {
            return Err(CrossingLawError::Model(
                "space = \"passive\" with the two-drone backend needs outer_pid (its adaptation is written on q_x)",
            ));
        }
        let m = |n: usize| vec![0.0; n];
        Ok(Self {
            params,
            backend,
            ws,
            status: CrossingLawStatus {
                singular_values: m(np),
                tracked: m(nf.max(np)),
                tracked_desired: m(nf.max(np)),
                nu: m(np),
                nu_j: m(nf),
                ..Default::default()
            },
            data: Data::new(model),
            q_ref: m(nq),
            qd_ref: m(nq),
            qp_ref: m(np),
            x_d: m(nf),
            xd_d: m(nf),
            xdd_d: m(nf),
            x_dot: m(nf),
            nu_x: m(nf.max(np)),
            tmp_p: m(np),
            lu: DMatrix::zeros(np, np),
            zeros: m(model.n_drones()),
        })
    }

    fn hold(&mut self) -> Flags {
        let f = Flags {
            invalid_input: true,
            ..Flags::default()
        };
        self.status.flags = f;
        f
    }
}

fn finite(x: &[f64]) -> bool {
    x.iter().all(|v| v.is_finite())
}

/// Determinant of the square `a` by Gaussian elimination with partial pivoting in the
/// scratch `lu` (same size); no allocation. For the shipped robots' sizes (4×4, 9×9)
/// on a stack array ([`determinant_fixed`], the same operations: the same result to the
/// bit, unit test below), else [`determinant_dynamic`].
fn determinant(a: &DMatrix<f64>, lu: &mut DMatrix<f64>) -> f64 {
    match a.shape() {
        (4, 4) => determinant_fixed::<4>(a.as_slice()),
        (9, 9) => determinant_fixed::<9>(a.as_slice()),
        _ => determinant_dynamic(a, lu),
    }
}

/// [`determinant_dynamic`] of the column-major `N × N` matrix `a` (length `N²`) on stack
/// columns `x[c][r]`: the same operations in the same order, with the sizes known at
/// compile time (no bounds checks, unrolled inner loops).
fn determinant_fixed<const N: usize>(a: &[f64]) -> f64 {
    if a.len() != N * N {
        return 0.0;
    }
    let mut x = [[0.0; N]; N];
    for (c, col) in x.iter_mut().enumerate() {
        col.copy_from_slice(&a[c * N..(c + 1) * N]);
    }
    let mut det = 1.0;
    for k in 0..N {
        let mut p = k;
        for r in k + 1..N {
            if abs(x[k][r]) > abs(x[k][p]) {
                p = r;
            }
        }
        if x[k][p] == 0.0 {
            return 0.0;
        }
        if p != k {
            for col in x.iter_mut() {
                col.swap(p, k);
            }
            det = -det;
        }
        let piv = x[k][k];
        det *= piv;
        for r in k + 1..N {
            x[k][r] /= piv;
        }
        let (left, right) = x.split_at_mut(k + 1);
        let f = &left[k];
        for col in right.iter_mut() {
            let v = col[k];
            for r in k + 1..N {
                let fr = f[r];
                if fr != 0.0 {
                    col[r] -= fr * v;
                }
            }
        }
    }
    det
}

/// Determinant of the square `a` by Gaussian elimination with partial pivoting in the
/// scratch `lu` (same size); no allocation. Works on the column-major slice, column by
/// column (each entry receives the same operations as in row order: the same result).
fn determinant_dynamic(a: &DMatrix<f64>, lu: &mut DMatrix<f64>) -> f64 {
    if a.nrows() != a.ncols() || lu.shape() != a.shape() {
        return 0.0;
    }
    lu.copy_from(a);
    let n = a.nrows();
    let x = lu.as_mut_slice();
    let mut det = 1.0;
    for k in 0..n {
        let col_k = k * n;
        let mut p = k;
        for r in k + 1..n {
            if abs(x[col_k + r]) > abs(x[col_k + p]) {
                p = r;
            }
        }
        if x[col_k + p] == 0.0 {
            return 0.0;
        }
        if p != k {
            for c in 0..n {
                x.swap(c * n + p, c * n + k);
            }
            det = -det;
        }
        let piv = x[col_k + k];
        det *= piv;
        // The multipliers f_r = a_rk / a_kk replace column k below the pivot.
        for r in k + 1..n {
            x[col_k + r] /= piv;
        }
        let (left, right) = x.split_at_mut((k + 1) * n);
        let f = &left[col_k + k + 1..col_k + n];
        for col in right.chunks_exact_mut(n) {
            let v = col[k];
            for (o, &fr) in col[k + 1..].iter_mut().zip(f) {
                if fr != 0.0 {
                    *o -= fr * v;
                }
            }
        }
    }
    det
}

/// `q_x` (joint points on the force axes) of `data` into `out` (length `n_f`).
fn drone_points(model: &Model, data: &Data, out: &mut [f64]) {
    let na = model.force_axes.len();
    for (k, o) in out.iter_mut().enumerate() {
        *o = data.joint_points[k / na][model.force_axes[k % na]];
    }
}

/// `out = J_p v_p + (J̇_p q̇ on the force axes if `with_jdot`)`, `v_p` on `q_p`. The
/// shipped robots' square sizes (4, 9) run the same body with the lengths as constants.
fn jp_times(model: &Model, data: &Data, v_p: &[f64], with_jdot: bool, out: &mut [f64]) {
    let nf = data.j_p.nrows();
    match (data.j_p.shape(), v_p.len(), out.len()) {
        ((4, 4), 4, 4) => jp_times_sized(model, data, 4, &v_p[..4], with_jdot, &mut out[..4]),
        ((9, 9), 9, 9) => jp_times_sized(model, data, 9, &v_p[..9], with_jdot, &mut out[..9]),
        _ => jp_times_sized(model, data, nf, v_p, with_jdot, out),
    }
}

/// The body of [`jp_times`], `nf` the rows of `J_p`.
#[inline(always)]
fn jp_times_sized(model: &Model, data: &Data, nf: usize, v_p: &[f64], with_jdot: bool, out: &mut [f64]) {
    let na = model.force_axes.len();
    let jp = data.j_p.as_slice(); // column-major: (k, c) at c·n_f + k
    for (k, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for (c, v) in v_p.iter().enumerate() {
            acc += jp[c * nf + k] * v;
        }
        if with_jdot {
            acc += data.joint_jdot_qdot[k / na][model.force_axes[k % na]];
        }
        *o = acc;
    }
}

impl CrossingLaw {
    /// The reference on `q_x` (into `x_d`, `xd_d`, `xdd_d`) from `q_p^d` in `qp_ref`, the
    /// other coordinates at the estimate's; `false` if the model cannot be evaluated.
    fn reference_in_drone_points(&mut self, model: &Model, r: &Reference<'_>, e: &Estimate<'_>) -> bool {
        self.q_ref.copy_from_slice(e.q);
        self.qd_ref.copy_from_slice(e.qd);
        for (k, &c) in model.passive_coordinates.iter().enumerate() {
            self.q_ref[c] = self.qp_ref[k];
            self.qd_ref[c] = r.qd[k];
        }
        // Kinematics only (x(q_p^d), J_p, J̇_p q̇): no dynamics, no drone attitudes, no
        // full joint Jacobians.
        if kinematics::update(model, &mut self.data, &self.q_ref, &self.qd_ref).is_err() {
            return false;
        }
        decoupled::passive_jacobian_direct(model, &mut self.data);
        drone_points(model, &self.data, &mut self.x_d);
        jp_times(model, &self.data, r.qd, false, &mut self.xd_d);
        jp_times(model, &self.data, r.qdd, true, &mut self.xdd_d);
        true
    }

    /// The crossing computations after the tracking law: `ν_J` from `ν_x` (drone
    /// coordinates) or from `ν_p` (passive, with `backend_data` the model at the
    /// estimate), into `status.nu`, `status.nu_j` (divided by `α̂`).
    fn crossing_forces(
        &mut self,
        model: &Model,
        r: &Reference<'_>,
        e: &Estimate<'_>,
        nu_track: &[f64],
        alpha: &[f64],
    ) -> bool {
        let np = model.np();
        let backend_data = data_of(&self.backend);
        let crit = match self.params.space {
            TrackingSpace::Drones => {
                // self.x_dot: q̇_x = J_p q̇_p at the estimate, from the tracking errors.
                let input = DroneCoordinateInput {
                    q: e.q,
                    qd: e.qd,
                    eta: e.eta,
                    eta_dot: e.eta_dot,
                    qx_dot: &self.x_dot,
                    qp_dot_desired: r.qd,
                    nu_x: &nu_track[..model.n_force_rows()],
                };
                // The backend evaluated the model at the estimate: its kinematics, J_p and
                // M_t are used instead of evaluated again (the same numbers). The cascade
                // left the velocity terms to this step (nothing after ν_J reads them): in
                // its own data. The two-drone law's full model needs the measured
                // velocities after ν_J (centre-of-mass rate): a copy.
                let step_data = match &mut self.backend {
                    Backend::Cascade(c) => &mut c.state.data,
                    Backend::TwoDrone(t) => {
                        if !self.data.copy_configuration_from(&t.state.data) {
                            return false;
                        }
                        &mut self.data
                    }
                };
                match drone_coordinate_step_configured(model, step_data, &mut self.ws, &self.params.crossing, &input) {
                    Ok(c) => c,
                    Err(_) => return false,
                }
            }
            TrackingSpace::Passive => {
                if self.ws.analyse(&self.params.crossing, backend_data).is_err() {
                    return false;
                }
                for i in 0..np {
                    let mut acc = backend_data.c_t[i];
                    for j in 0..np {
                        acc += backend_data.m_t[(i, j)] * nu_track[j];
                    }
                    self.ws.nu[i] = acc;
                }
                let nu = core::mem::take(&mut self.ws.nu);
                let mut nu_j = core::mem::take(&mut self.ws.nu_j);
                let res = self.ws.project(nu.as_slice(), nu_j.as_mut_slice());
                self.ws.nu = nu;
                self.ws.nu_j = nu_j;
                if res.is_err() {
                    return false;
                }
                self.ws.kernel.dot(&self.ws.nu)
            }
        };
        let st = &mut self.status;
        st.criterion = crit;
        st.analysis = self.ws.analysis;
        st.singular_values.copy_from_slice(self.ws.singular_values().as_slice());
        st.nu.copy_from_slice(self.ws.nu.as_slice());
        let na = model.force_axes.len();
        for (k, v) in st.nu_j.iter_mut().enumerate() {
            let a = alpha.get(k / na).copied().unwrap_or(1.0);
            *v = self.ws.nu_j[k] / a;
        }
        let backend_data = data_of(&self.backend);
        st.det_jp = determinant(&backend_data.j_p, &mut self.lu);
        st.det_d = platform_det_d(model, backend_data).unwrap_or(0.0);
        st.nu_j.iter().all(|v| v.is_finite())
    }
}

/// The backend's model workspace (evaluated at the estimate).
fn data_of(b: &Backend) -> &Data {
    match b {
        Backend::TwoDrone(t) => &t.state.data,
        Backend::Cascade(c) => &c.state.data,
    }
}

fn scalar(v: &[f64]) -> Option<f64> {
    match v {
        [] => Some(0.0),
        [x] => Some(*x),
        _ => None,
    }
}

impl Controller for CrossingLaw {
    fn name(&self) -> &'static str {
        "crossing"
    }

    fn reference_space(&self) -> ReferenceSpace {
        ReferenceSpace::Passive
    }

    fn reset(&mut self) {
        match &mut self.backend {
            Backend::TwoDrone(t) => t.reset(),
            Backend::Cascade(c) => c.reset(),
        }
        self.ws.reset();
    }

    fn step(&mut self, model: &Model, r: &Reference<'_>, e: &Estimate<'_>, dt: f64) -> Flags {
        let (nq, np, nf) = (model.nq(), model.np(), model.n_force_rows());
        let ok = r.q.len() == np
            && r.qd.len() == np
            && r.qdd.len() == np
            && e.q.len() == nq
            && e.qd.len() == nq
            && self.q_ref.len() == nq
            && self.x_d.len() == nf
            && dt.is_finite()
            && dt > 0.0
            && finite(r.q)
            && finite(r.qd)
            && finite(r.qdd)
            && finite(e.q)
            && finite(e.qd)
            && finite(e.eta)
            && finite(e.eta_dot)
            && r.x_g.is_finite();
        if !ok {
            return self.hold();
        }
        let space = self.params.space;
        let mut flags = Flags::default();
        match &mut self.backend {
            Backend::TwoDrone(t) => {
                let headings = [r.psi, r.psi_d, r.psi_dd]
                    .iter()
                    .all(|v| scalar(v).is_some_and(f64::is_finite));
                if !headings
                    || nf != 4
                    || np != 4
                    || !two_drone::prepare(model, &mut t.state, e.q, e.qd, space == TrackingSpace::Passive)
                {
                    return self.hold();
                }
            }
            Backend::Cascade(c) => {
                let n = model.n_drones();
                let heading_ok = [r.psi, r.psi_d, r.psi_dd].iter().all(|v| v.is_empty() || v.len() == n)
                    && finite(r.psi)
                    && finite(r.psi_d)
                    && finite(r.psi_dd);
                // Drone coordinates: the velocity terms are evaluated by the crossing step
                // at its blended q̇_p, in the same data (nothing after ν_J reads them).
                let evaluated = match space {
                    TrackingSpace::Drones => {
                        decoupled::evaluate_configuration(model, &mut c.state.data, e.q, e.eta, e.eta_dot)
                    }
                    TrackingSpace::Passive => {
                        decoupled::evaluate(model, &mut c.state.data, e.q, e.qd, e.eta, e.eta_dot)
                    }
                };
                if !heading_ok || e.eta.len() != 3 * n || e.eta_dot.len() != 3 * n || evaluated.is_err() {
                    return self.hold();
                }
            }
        }
        // Reference on q_p (cascade: clamped to its workspace).
        self.qp_ref.copy_from_slice(r.q);
        if let Backend::Cascade(c) = &self.backend {
            for k in 0..np {
                let v = r.q[k].clamp(c.params.q_min[k], c.params.q_max[k]);
                flags.setpoint_clamped |= v != r.q[k];
                self.qp_ref[k] = v;
            }
        }
        let n_track = if space == TrackingSpace::Drones { nf } else { np };
        if space == TrackingSpace::Drones {
            if !self.reference_in_drone_points(model, r, e) {
                return self.hold();
            }
        } else {
            self.x_d[..np.min(nf)].copy_from_slice(&self.qp_ref[..np.min(nf)]);
        }
        // Tracking errors and the backend's outer law.
        let mut alpha = [1.0; 8];
        match &mut self.backend {
            Backend::TwoDrone(t) => {
                let st = &mut t.state.status;
                let mut xdd = [0.0; 4];
                for k in 0..4 {
                    let (meas, meas_rate, des, des_rate, ff) = match space {
                        TrackingSpace::Drones => {
                            let (jp, nfj) = (t.state.data.j_p.as_slice(), t.state.data.j_p.nrows());
                            let mut v = 0.0;
                            for (c, &ci) in model.passive_coordinates.iter().enumerate() {
                                v += jp[c * nfj + k] * e.qd[ci];
                            }
                            let na = model.force_axes.len();
                            let meas = t.state.data.joint_points[k / na][model.force_axes[k % na]];
                            self.x_dot[k] = v; // q̇_x = J_p q̇_p for the crossing step
                            (meas, v, self.x_d[k], self.xd_d[k], self.xdd_d[k])
                        }
                        TrackingSpace::Passive => {
                            let c = model.passive_coordinates[k];
                            (e.q[c], e.qd[c], self.qp_ref[k], r.qd[k], r.qdd[k])
                        }
                    };
                    let mut des = des;
                    let mut des_rate = des_rate;
                    if space == TrackingSpace::Drones {
                        let c = des.clamp(t.params.q_min[k], t.params.q_max[k]);
                        if c != des {
                            flags.setpoint_clamped = true;
                            des = c;
                            des_rate = 0.0;
                        }
                    }
                    st.q_x[k] = meas;
                    st.e_x[k] = meas - des;
                    st.ed_x[k] = meas_rate - des_rate;
                    self.status.tracked[k] = meas;
                    self.status.tracked_desired[k] = des;
                    self.x_d[k] = des;
                    self.xd_d[k] = des_rate;
                    xdd[k] = ff;
                }
                two_drone::outer_x(&t.params, &mut t.state, &xdd, dt);
                self.nu_x[..4].copy_from_slice(&t.state.status.nu_x);
                if matches!(t.params.outer, OuterLaw::Adaptive(_)) {
                    alpha[..2].copy_from_slice(&two_drone::alpha_hat(&t.state));
                }
            }
            Backend::Cascade(c) => {
                let st = &mut c.state.status;
                for k in 0..n_track {
                    let (meas, meas_rate, des, des_rate) = match space {
                        TrackingSpace::Drones => {
                            let (jp, nfj) = (c.state.data.j_p.as_slice(), c.state.data.j_p.nrows());
                            let mut v = 0.0;
                            for (cc, &ci) in model.passive_coordinates.iter().enumerate() {
                                v += jp[cc * nfj + k] * e.qd[ci];
                            }
                            let na = model.force_axes.len();
                            let meas = c.state.data.joint_points[k / na][model.force_axes[k % na]];
                            self.x_dot[k] = v; // q̇_x = J_p q̇_p for the crossing step
                            (meas, v, self.x_d[k], self.xd_d[k])
                        }
                        TrackingSpace::Passive => {
                            let ci = model.passive_coordinates[k];
                            let rate = if self.qp_ref[k] != r.q[k] { 0.0 } else { r.qd[k] };
                            (e.q[ci], e.qd[ci], self.qp_ref[k], rate)
                        }
                    };
                    st.e_p[k] = meas - des;
                    st.ed_p[k] = meas_rate - des_rate;
                    self.status.tracked[k] = meas;
                    self.status.tracked_desired[k] = des;
                }
                let ff: &[f64] = match space {
                    TrackingSpace::Drones => &self.xdd_d,
                    TrackingSpace::Passive => r.qdd,
                };
                cascade::outer(&c.params, &mut c.state, ff, dt);
                self.nu_x[..n_track].copy_from_slice(&c.state.status.nu_p[..n_track]);
                if matches!(c.params.outer, OuterLaw::Adaptive(_)) {
                    let a = cascade::alpha_hat(&c.state);
                    let n = a.len().min(alpha.len());
                    alpha[..n].copy_from_slice(&a[..n]);
                }
            }
        }
        let nu_track = core::mem::take(&mut self.nu_x);
        let ok = self.crossing_forces(model, r, e, &nu_track, &alpha);
        self.nu_x = nu_track;
        if !ok {
            return self.hold();
        }
        let a = &self.status.analysis;
        flags.near_singular = a.blend_projection < 1.0 || a.blend_kinematics < 1.0;
        // The backend from ν_J on.
        let flags = match &mut self.backend {
            Backend::TwoDrone(t) => {
                t.state.status.nu.copy_from_slice(&self.status.nu[..4]);
                t.state.status.nu_j.copy_from_slice(&self.status.nu_j[..4]);
                let sp = TwoDroneSetpoint {
                    q: [self.x_d[0], self.x_d[1], self.x_d[2], self.x_d[3]],
                    qd: [self.xd_d[0], self.xd_d[1], self.xd_d[2], self.xd_d[3]],
                    qdd: [self.xdd_d[0], self.xdd_d[1], self.xdd_d[2], self.xdd_d[3]],
                    x_g: r.x_g,
                    psi: scalar(r.psi).unwrap_or(0.0),
                    psi_d: scalar(r.psi_d).unwrap_or(0.0),
                    psi_dd: scalar(r.psi_dd).unwrap_or(0.0),
                };
                two_drone::finish_from_nu_j(&t.params, model, &mut t.state, &sp, e.q, e.qd, dt, flags)
            }
            Backend::Cascade(c) => {
                if space == TrackingSpace::Drones && matches!(c.params.outer, OuterLaw::Adaptive(_)) {
                    // σ_p = J_pᵀ σ_x for the adaptation (module header).
                    for j in 0..np {
                        let mut acc = 0.0;
                        for k in 0..nf {
                            acc += c.state.data.j_p[(k, j)] * c.state.status.sigma_p[k];
                        }
                        self.tmp_p[j] = acc;
                    }
                    c.state.status.sigma_p.copy_from_slice(&self.tmp_p);
                }
                c.state.status.nu.copy_from_slice(&self.status.nu);
                cascade::set_nu_j(&mut c.state, &self.status.nu_j);
                let z = &self.zeros[..];
                let sp = CascadeSetpoint {
                    q: &self.qp_ref,
                    qd: r.qd,
                    qdd: r.qdd,
                    psi: if r.psi.is_empty() { z } else { r.psi },
                    psi_d: if r.psi_d.is_empty() { z } else { r.psi_d },
                    psi_dd: if r.psi_dd.is_empty() { z } else { r.psi_dd },
                };
                let est = CascadeEstimate {
                    q: e.q,
                    qd: e.qd,
                    eta: e.eta,
                    eta_dot: e.eta_dot,
                };
                cascade::finish_from_nu_j(&c.params, model, &mut c.state, &sp, &est, dt, flags)
            }
        };
        self.status.flags = flags;
        flags
    }

    fn rotors(&self) -> &[RotorCommand] {
        match &self.backend {
            Backend::TwoDrone(t) => t.rotors(),
            Backend::Cascade(c) => c.rotors(),
        }
    }

    fn attitude_setpoint(&self) -> &[f64] {
        match &self.backend {
            Backend::TwoDrone(t) => t.attitude_setpoint(),
            Backend::Cascade(c) => c.attitude_setpoint(),
        }
    }

    fn flags(&self) -> Flags {
        self.status.flags
    }

    fn signals(&self, visit: &mut dyn FnMut(Signal<'_>)) {
        match &self.backend {
            Backend::TwoDrone(t) => t.signals(visit),
            Backend::Cascade(c) => c.signals(visit),
        }
        let st = &self.status;
        visit(Signal::Vector("singular_value_", &st.singular_values));
        visit(Signal::Scalar("inv_kappa", st.analysis.inv_kappa));
        visit(Signal::Scalar("blend_projection", st.analysis.blend_projection));
        visit(Signal::Scalar("blend_kinematics", st.analysis.blend_kinematics));
        visit(Signal::Scalar("criterion", st.criterion));
        visit(Signal::Scalar("det_jp", st.det_jp));
        visit(Signal::Scalar("det_d", st.det_d));
        visit(Signal::Vector("nu_j_", &st.nu_j));
    }

    fn as_any(&self) -> &dyn core::any::Any {
        self
    }

    fn boxed_clone(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic entries in [−1, 1) (a linear congruential generator).
    fn entries(seed: &mut u64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| {
                *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            })
            .collect()
    }

    fn same<const N: usize>(seed: &mut u64) {
        let mut a = DMatrix::from_column_slice(N, N, &entries(seed, N * N));
        let mut lu = DMatrix::zeros(N, N);
        let d = determinant_dynamic(&a, &mut lu);
        assert_eq!(determinant_fixed::<N>(a.as_slice()).to_bits(), d.to_bits(), "{N}×{N}");
        assert_eq!(determinant(&a, &mut lu).to_bits(), d.to_bits());
        // Independent value (nalgebra's LU), to rounding.
        let r = a.clone().determinant();
        assert!((d - r).abs() <= 1e-12 * r.abs().max(1.0), "{d} vs {r}");
        // Exact zeros (a zero column below the pivot, a singular matrix) take the same path.
        for i in 0..N {
            a[(i, N - 1)] = 0.5 * a[(i, 0)];
        }
        a[(N - 1, 0)] = 0.0;
        let d = determinant_dynamic(&a, &mut lu);
        assert_eq!(
            determinant_fixed::<N>(a.as_slice()).to_bits(),
            d.to_bits(),
            "{N}×{N} singular"
        );
    }

    #[test]
    fn fixed_size_determinant_is_the_dynamic_one_to_the_bit() {
        let mut seed = 2026;
        for _ in 0..200 {
            same::<4>(&mut seed);
            same::<9>(&mut seed);
        }
    }
}
