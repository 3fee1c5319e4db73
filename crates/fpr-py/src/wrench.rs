//! `fpr.WrenchObserver`: the external-wrench observer of fpr-core
//! ([`fpr_core::estimation::wrench_observer`]) on a robot, tick by tick.

use crate::convert::{ArrayArg, slice_to_py};
use crate::errors::{Error, Len};
use crate::robot::Robot;
use fpr_core::decoupled::drone_rotations;
use fpr_core::estimation::wrench_observer::{self, ObserverModel, WrenchObserverParams, WrenchObserverState};
use fpr_core::kinematics::forward_kinematics;
use fpr_core::{Data, Model};
use numpy::nalgebra::{Vector3, Vector4};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Arc;

/// ``WrenchObserver(robot, model="decoupled", gain=15.0)``: the generalized-momentum
/// observer of external forces (De Luca's residual; fpr-core
/// ``estimation::wrench_observer``).
///
/// ``model``: ``"decoupled"`` (``M_t``, ``c_t`` on ``q_p``, E2.17: the estimate has
/// ``n_p`` entries, :attr:`names` the passive coordinates) or ``"full"`` (the whole tree,
/// E3.40, rigid drones only: ``n_q`` entries). ``gain``: ``K_o``, 1/s — a step of external
/// force is followed as ``1 − e^{−K_o t}``.
///
/// Each :meth:`update` takes ``q``, ``q̇`` at the end of a tick and the drones' thrusts
/// held over it, either as world-frame ``forces`` (``(n, 3)``, N) and ``moments``
/// (``(n, 3)``, N·m about each rotor frame's origin ``D``; the full model needs them) or
/// as rotor speeds ``omega`` (``(n, 4)``, rad/s) turned into ``Q Ω`` (E1.4) at the
/// rotor frames of ``q`` (and ``eta``, the spherical drones' Bryant angles, rad). The
/// first update after construction or :meth:`reset` only initialises (estimate zero).
/// A tick costs tens of microseconds: the GIL is kept.
/// Raises :class:`fpr.ParameterError` (bad model or gain), :class:`fpr.DimensionError`
/// (shapes), ``ValueError`` (non-finite input, unknown body).
#[pyclass(module = "fpr._fpr")]
pub struct WrenchObserver {
    model: Arc<Model>,
    params: WrenchObserverParams,
    state: WrenchObserverState,
    data: Data,
    forces: Vec<f64>,
    moments: Vec<f64>,
}

fn value_err(e: impl std::fmt::Display) -> Error {
    Error::Value(e.to_string())
}

#[pymethods]
impl WrenchObserver {
    #[new]
    #[pyo3(signature = (robot, model = "decoupled", gain = 15.0))]
    fn new(robot: Bound<'_, Robot>, model: &str, gain: f64) -> PyResult<Self> {
        let m = Arc::clone(&robot.get().model);
        let which = match model {
            "decoupled" => ObserverModel::Decoupled,
            "full" => ObserverModel::Full,
            _ => {
                return Err(Error::parameter(
                    "model",
                    Some(format!("{model:?}")),
                    "expected \"decoupled\" or \"full\"",
                )
                .into());
            }
        };
        let params = WrenchObserverParams { gain, model: which };
        if !(gain.is_finite() && gain > 0.0) {
            return Err(Error::parameter("gain", Some(format!("{gain}")), "expected K_o > 0, 1/s").into());
        }
        params
            .validate(&m)
            .map_err(|e| Error::parameter("model", Some(format!("{model:?}")), &e.to_string()))?;
        let n = 3 * m.n_drones();
        Ok(Self {
            state: WrenchObserverState::new(&m),
            data: Data::new(&m),
            params,
            forces: vec![0.0; n],
            moments: vec![0.0; n],
            model: m,
        })
    }

    /// ``"decoupled"`` or ``"full"``.
    #[getter]
    fn model(&self) -> &'static str {
        match self.params.model {
            ObserverModel::Decoupled => "decoupled",
            ObserverModel::Full => "full",
        }
    }

    /// ``K_o``, 1/s.
    #[getter]
    fn gain(&self) -> f64 {
        self.params.gain
    }

    /// Coordinates of the estimate's entries (passive coordinates, or all of ``q``).
    #[getter]
    fn names(&self) -> Vec<String> {
        match self.params.model {
            ObserverModel::Decoupled => self
                .model
                .passive_coordinates
                .iter()
                .map(|&c| self.model.coordinates[c].clone())
                .collect(),
            ObserverModel::Full => self.model.coordinates.clone(),
        }
    }

    /// The last estimate ``τ̂_e`` (N for prismatic, N·m for revolute coordinates), zeros
    /// before the second update.
    #[getter]
    fn external(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        slice_to_py(py, self.state.external())
    }

    /// Forgets the history: the next update initialises again.
    fn reset(&mut self) {
        self.state.reset();
    }

    /// One tick: ``q``, ``qd`` ``(n_q,)`` at its end and the thrusts held over the last
    /// ``dt`` seconds (``forces``/``moments`` or ``omega``/``eta``, see the class). Returns
    /// ``τ̂_e`` as a numpy array (:attr:`names`).
    #[pyo3(signature = (q, qd, forces = None, moments = None, dt = 0.001, *, omega = None, eta = None))]
    #[allow(clippy::too_many_arguments)]
    fn update(
        &mut self,
        py: Python<'_>,
        q: ArrayArg<'_>,
        qd: ArrayArg<'_>,
        forces: Option<ArrayArg<'_>>,
        moments: Option<ArrayArg<'_>>,
        dt: f64,
        omega: Option<ArrayArg<'_>>,
        eta: Option<ArrayArg<'_>>,
    ) -> PyResult<Py<PyAny>> {
        let m = &*self.model;
        let (nq, n) = (m.nq(), m.n_drones());
        let q = crate::convert::vector(&q, "q", nq)?;
        let qd = crate::convert::vector(&qd, "qd", nq)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::parameter("dt", Some(format!("{dt}")), "expected a positive tick, s").into());
        }
        match (forces, omega) {
            (Some(f), None) => {
                self.forces = crate::convert::values(&f, "forces", &[Len::Is(n), Len::Is(3)])?.1;
                self.moments = match moments {
                    Some(mo) => crate::convert::values(&mo, "moments", &[Len::Is(n), Len::Is(3)])?.1,
                    None if self.params.model == ObserverModel::Full => {
                        return Err(Error::Value(
                            "update: the full model needs `moments` ((n, 3), N·m about each D, world) with `forces`"
                                .into(),
                        )
                        .into());
                    }
                    None => vec![0.0; 3 * n],
                };
            }
            (None, Some(w)) => {
                let w = crate::convert::values(&w, "omega", &[Len::Is(n), Len::Is(4)])?.1;
                let eta = crate::convert::vector_or_zeros(eta.as_ref(), "eta", 3 * m.n_spherical())?;
                forward_kinematics(m, &mut self.data, &q).map_err(value_err)?;
                drone_rotations(m, &mut self.data, &eta).map_err(value_err)?;
                for (i, d) in m.drones.iter().enumerate() {
                    let s = &w[4 * i..4 * i + 4];
                    let om = Vector4::new(s[0] * s[0], s[1] * s[1], s[2] * s[2], s[3] * s[3]);
                    let wr = d.rotors.allocation * om;
                    let r = self.data.drone_rotations[i];
                    let f = r * wr.fixed_rows::<3>(0);
                    let mo = r * wr.fixed_rows::<3>(3);
                    self.forces[3 * i..3 * i + 3].copy_from_slice(f.as_slice());
                    self.moments[3 * i..3 * i + 3].copy_from_slice(mo.as_slice());
                }
            }
            _ => {
                return Err(Error::Value(
                    "update: give the thrusts as `forces` (and `moments`) or as `omega`, not both nor neither".into(),
                )
                .into());
            }
        }
        let out = wrench_observer::step(
            &self.params,
            m,
            &mut self.state,
            &q,
            &qd,
            &self.forces,
            &self.moments,
            dt,
        )
        .map_err(value_err)?;
        slice_to_py(py, out)
    }

    /// The estimate as one wrench at ``point`` (m, in the frame of body ``body``, a name
    /// of the robot file), world frame, at the last update's configuration: ``{"force":
    /// (3,) N, "moment": (3,) N·m about the point, "rank": int (observable wrench
    /// directions), "residual": float (the part of τ̂_e no wrench at the point explains)}``.
    #[pyo3(signature = (body, point = None))]
    fn wrench_at<'py>(
        &mut self,
        py: Python<'py>,
        body: &str,
        point: Option<ArrayArg<'_>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let m = &*self.model;
        let b = m.body_index(body).ok_or_else(|| {
            Error::Value(format!(
                "wrench_at: body = {body:?}: robot {} has no such body (bodies: {})",
                m.name,
                m.bodies.iter().map(|b| b.name.as_str()).collect::<Vec<_>>().join(", ")
            ))
        })?;
        let p = crate::convert::vector_or_zeros(point.as_ref(), "point", 3)?;
        let w =
            wrench_observer::wrench_at(m, &mut self.state, b, &Vector3::new(p[0], p[1], p[2])).map_err(value_err)?;
        let d = PyDict::new(py);
        d.set_item("force", slice_to_py(py, w.force.as_slice())?)?;
        d.set_item("moment", slice_to_py(py, w.moment.as_slice())?)?;
        d.set_item("rank", w.rank)?;
        d.set_item("residual", w.residual)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "WrenchObserver(robot={:?}, model={:?}, gain={})",
            self.model.name,
            self.model(),
            self.params.gain
        )
    }
}
