//! The external-wrench observer in the simulated closed loop (scenario `[observer]`) and
//! the scenario's pushes (`[[push]]`, [`crate::Plant::set_body_push`]).
//!
//! The observer ([`fpr_core::estimation::wrench_observer::CommandedObserver`]) runs on
//! what the controller knows, never on the plant: at tick `k` it takes the estimate the
//! controller flew on (`q`, `q̇` at `t_k`, and the spherical drones' `η`) and the rotor
//! speeds the controller commanded at tick `k − 1`, turned into each drone's wrench
//! (`Q Ω`, E1.4, at `D` in `F_d`) and into the world with the rotor frame of the estimate
//! at `t_{k−1}` (the plant holds each force fixed over its step). Motor lag, delay and
//! thrust-coefficient errors of the plant are therefore seen as external force, as on the
//! robot.
//!
//! The truth beside it is the push the plant applied over the step that ended at `t_k`
//! (the interval the estimate of tick `k` describes): its world force, its moment about
//! the observer's point, and its generalized force `J_vᵀ F` on the estimate's coordinates
//! at the plant's true `q` (the model's kinematics).

use crate::scenario::{ObserverOptions, Push};
use fpr_core::estimation::wrench_observer::{CommandedObserver, ObserverModel};
use fpr_core::kinematics::{body_point, forward_kinematics, point_jacobian};
use fpr_core::{Data, Model};
use nalgebra::{DMatrix, Vector3};

/// A push resolved to the model's body index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResolvedPush {
    /// Body index in the model.
    pub body: usize,
    /// Point in the body's DHKK frame, m.
    pub point: Vector3<f64>,
    /// Force, N, world frame.
    pub force: Vector3<f64>,
    /// Window `[from, until)`, s.
    pub from: f64,
    /// End of the window, s.
    pub until: f64,
}

/// Resolves the scenario's pushes against `model` (body names); the error message names
/// the field and the value.
/// `built(k)`: whether the plant builds body `k` (not the virtual chain).
pub fn resolve_pushes(
    model: &Model,
    pushes: &[Push],
    built: &dyn Fn(usize) -> bool,
) -> Result<Vec<ResolvedPush>, String> {
    pushes
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let body = body_named(model, &p.body, built).map_err(|list| {
                format!(
                    "field `push[{k}].body` = \"{}\": robot {} has no built body of that name (bodies: {list})",
                    p.body, model.name
                )
            })?;
            Ok(ResolvedPush {
                body,
                point: Vector3::from(p.point),
                force: Vector3::from(p.force),
                from: p.from,
                until: p.until,
            })
        })
        .collect()
}

/// The index of a body the plant builds (not the virtual chain), or the list of names.
fn body_named(model: &Model, name: &str, built: &dyn Fn(usize) -> bool) -> Result<usize, String> {
    match model.body_index(name) {
        Some(k) if built(k) => Ok(k),
        _ => Err((0..model.bodies.len())
            .filter(|&k| built(k))
            .map(|k| model.bodies[k].name.as_str())
            .collect::<Vec<_>>()
            .join(", ")),
    }
}

/// The observer of a flight ([`CommandedObserver`]: on the estimate and the commanded
/// rotor speeds) and what it estimated at the last tick.
pub type ClosedLoopObserver = CommandedObserver;

/// The observer of `[observer]` on `model`; the error message names the field and the value.
/// `built(k)`: whether the plant builds body `k`.
pub fn closed_loop_observer(
    model: &Model,
    o: &ObserverOptions,
    built: &dyn Fn(usize) -> bool,
) -> Result<ClosedLoopObserver, String> {
    let model_name = match o.params.model {
        ObserverModel::Decoupled => "decoupled",
        ObserverModel::Full => "full",
    };
    o.params
        .validate(model)
        .map_err(|e| format!("field `observer.model` = \"{model_name}\": {e}"))?;
    let point = match &o.point {
        None => None,
        Some((name, off)) => {
            let b = body_named(model, name, built).map_err(|list| {
                format!(
                    "field `observer.point.body` = \"{name}\": robot {} has no built body of that name (bodies: {list})",
                    model.name
                )
            })?;
            Some((b, Vector3::from(*off)))
        }
    };
    CommandedObserver::new(model, o.params, point).map_err(|e| format!("field `observer`: {e}"))
}

/// The truth beside the estimate: world force (N), moment about the observer's point
/// (N·m, world) and generalized force on the estimate's coordinates (N or N·m) of the
/// push applied over the last step, computed at the plant's true `q` with the model's
/// kinematics.
#[derive(Debug, Clone)]
pub struct PushTruth {
    /// World force, N (zero without a push).
    pub force: Vector3<f64>,
    /// Moment about the observer's point, N·m, world frame (zero without a point).
    pub moment: Vector3<f64>,
    /// `J_vᵀ F` on the estimate's coordinates.
    pub tau: Vec<f64>,
    data: Data,
    jac: DMatrix<f64>,
}

impl PushTruth {
    /// Sized for `model` and an estimate of `n` coordinates.
    pub fn new(model: &Model, n: usize) -> Self {
        Self {
            force: Vector3::zeros(),
            moment: Vector3::zeros(),
            tau: vec![0.0; n],
            data: Data::new(model),
            jac: DMatrix::zeros(6, model.nq()),
        }
    }

    /// The truth of `push` at the plant's true `q`; `point` the observer's point,
    /// `full` whether the estimate covers all of `q` (else the passive coordinates). No
    /// allocation.
    pub fn update(
        &mut self,
        model: &Model,
        q: &[f64],
        push: Option<&ResolvedPush>,
        point: Option<(usize, Vector3<f64>)>,
        full: bool,
    ) {
        self.force = Vector3::zeros();
        self.moment = Vector3::zeros();
        self.tau.fill(0.0);
        let Some(p) = push else { return };
        if forward_kinematics(model, &mut self.data, q).is_err() {
            return;
        }
        self.force = p.force;
        let at = body_point(&self.data, p.body, &p.point);
        if let Some((b, o)) = point {
            let c = body_point(&self.data, b, &o);
            self.moment = (at - c).cross(&p.force);
        }
        point_jacobian(model, &self.data, p.body, &at, &mut self.jac);
        for (k, t) in self.tau.iter_mut().enumerate() {
            let col = if full { k } else { model.passive_coordinates[k] };
            *t = (0..3).map(|r| self.jac[(r, col)] * p.force[r]).sum();
        }
    }
}
