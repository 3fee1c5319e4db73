//! Pure-Rust evaluation loops (no Python objects, so they run with the GIL released)
//! writing each sample's results into [`Buf`]s. A single call is a batch of one
//! without the leading axis, so batched and looped results are the same numbers.

use crate::convert::Buf;
use crate::errors::{Error, Result};
use crate::results::{Dynamics, FullModel, Kinematics, Singularity};
use fpr_core::kinematics::{body_point, joint_jacobians, update};
use fpr_core::singularity::{SvdWorkspace, jp_singular_values, platform_det_d};
use fpr_core::{Data, Model, decoupled, full_model};
use pyo3::prelude::*;

/// Whether `det D` is defined for this robot (three spherical drones).
pub(crate) fn has_det_d(model: &Model) -> bool {
    model.n_drones() == 3 && model.n_spherical() == 3
}

/// Centre of mass of body `k` in the body frame (the origin for massless bodies).
pub(crate) fn local_com(model: &Model, k: usize) -> numpy::nalgebra::Vector3<f64> {
    let bi = &model.bodies[k].inertia;
    if bi.mass > 0.0 {
        bi.ms / bi.mass
    } else {
        numpy::nalgebra::Vector3::zeros()
    }
}

/// Kinematics outputs.
pub(crate) struct KinematicsRecord {
    positions: Buf,
    rotations: Buf,
    com_positions: Buf,
    joint_points: Buf,
    joint_jacobians: Buf,
    rotor_rotations: Buf,
    rotor_origins: Buf,
    velocities: Option<Buf>,
    angular_velocities: Option<Buf>,
    jdot_qdot: Option<Buf>,
}

impl KinematicsRecord {
    pub(crate) fn new(model: &Model, samples: Option<usize>, with_velocity: bool) -> Self {
        let (nb, n, nq) = (model.bodies.len(), model.n_drones(), model.nq());
        let vel = |item: &[usize]| with_velocity.then(|| Buf::new(samples, item));
        Self {
            positions: Buf::new(samples, &[nb, 3]),
            rotations: Buf::new(samples, &[nb, 3, 3]),
            com_positions: Buf::new(samples, &[nb, 3]),
            joint_points: Buf::new(samples, &[n, 3]),
            joint_jacobians: Buf::new(samples, &[n, 6, nq]),
            rotor_rotations: Buf::new(samples, &[n, 3, 3]),
            rotor_origins: Buf::new(samples, &[n, 3]),
            velocities: vel(&[nb, 3]),
            angular_velocities: vel(&[nb, 3]),
            jdot_qdot: vel(&[n, 6]),
        }
    }

    /// Evaluates at `(q, qd)` (`qd = 0` when the record has no velocity outputs) and appends.
    pub(crate) fn eval(&mut self, model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<()> {
        update(model, data, q, qd)?;
        joint_jacobians(model, data);
        for k in 0..model.bodies.len() {
            self.positions.matrix(&data.positions[k].transpose());
            self.rotations.matrix(&data.rotations[k]);
            self.com_positions
                .matrix(&body_point(data, k, &local_com(model, k)).transpose());
            if let Some(b) = &mut self.velocities {
                b.matrix(&data.velocity[k].transpose());
            }
            if let Some(b) = &mut self.angular_velocities {
                b.matrix(&data.omega[k].transpose());
            }
        }
        for i in 0..model.n_drones() {
            self.joint_points.matrix(&data.joint_points[i].transpose());
            self.joint_jacobians.matrix(&data.joint_jacobians[i]);
            match full_model::rotor_frame(model, data, i) {
                Some((r, d)) => {
                    self.rotor_rotations.matrix(&r);
                    self.rotor_origins.matrix(&d.transpose());
                }
                None => {
                    self.rotor_rotations.nan(9);
                    self.rotor_origins.nan(3);
                }
            }
            if let Some(b) = &mut self.jdot_qdot {
                b.matrix(&data.joint_jdot_qdot[i].transpose());
            }
        }
        Ok(())
    }

    pub(crate) fn into_py(self, py: Python<'_>) -> PyResult<Kinematics> {
        let opt = |b: Option<Buf>| -> PyResult<Py<PyAny>> { b.map_or_else(|| Ok(py.None()), |b| b.into_py(py)) };
        Ok(Kinematics {
            positions: self.positions.into_py(py)?,
            rotations: self.rotations.into_py(py)?,
            com_positions: self.com_positions.into_py(py)?,
            joint_points: self.joint_points.into_py(py)?,
            joint_jacobians: self.joint_jacobians.into_py(py)?,
            rotor_rotations: self.rotor_rotations.into_py(py)?,
            rotor_origins: self.rotor_origins.into_py(py)?,
            velocities: opt(self.velocities)?,
            angular_velocities: opt(self.angular_velocities)?,
            jdot_qdot: opt(self.jdot_qdot)?,
        })
    }
}

/// Decoupled-model outputs.
pub(crate) struct DynamicsRecord {
    m_t: Buf,
    c_t: Buf,
    j_p: Buf,
    r_r: Buf,
    drone_rotations: Buf,
    m_p: Buf,
    c_p: Buf,
    m_a: Buf,
    c_a: Buf,
}

impl DynamicsRecord {
    pub(crate) fn new(model: &Model, samples: Option<usize>) -> Self {
        let (np, n, nf, ns) = (model.np(), model.n_drones(), model.n_force_rows(), model.n_spherical());
        Self {
            m_t: Buf::new(samples, &[np, np]),
            c_t: Buf::new(samples, &[np]),
            j_p: Buf::new(samples, &[nf, np]),
            r_r: Buf::new(samples, &[nf, n]),
            drone_rotations: Buf::new(samples, &[n, 3, 3]),
            m_p: Buf::new(samples, &[np, np]),
            c_p: Buf::new(samples, &[np]),
            m_a: Buf::new(samples, &[3 * ns, 3 * ns]),
            c_a: Buf::new(samples, &[3 * ns]),
        }
    }

    /// Evaluates the decoupled model and `M_p`, `c_p`, and appends.
    pub(crate) fn eval(
        &mut self,
        model: &Model,
        data: &mut Data,
        q: &[f64],
        qd: &[f64],
        eta: &[f64],
        eta_dot: &[f64],
    ) -> Result<()> {
        decoupled::evaluate(model, data, q, qd, eta, eta_dot)?;
        decoupled::passive_dynamics(model, data, qd);
        self.m_t.matrix(&data.m_t);
        self.c_t.extend(data.c_t.as_slice());
        self.j_p.matrix(&data.j_p);
        self.r_r.matrix(&data.r_r);
        for r in &data.drone_rotations {
            self.drone_rotations.matrix(r);
        }
        self.m_p.matrix(&data.m_p);
        self.c_p.extend(data.c_p.as_slice());
        self.m_a.matrix(&data.m_a);
        self.c_a.extend(data.c_a.as_slice());
        Ok(())
    }

    pub(crate) fn into_py(self, py: Python<'_>) -> PyResult<Dynamics> {
        Ok(Dynamics {
            m_t: self.m_t.into_py(py)?,
            c_t: self.c_t.into_py(py)?,
            j_p: self.j_p.into_py(py)?,
            r_r: self.r_r.into_py(py)?,
            drone_rotations: self.drone_rotations.into_py(py)?,
            m_p: self.m_p.into_py(py)?,
            c_p: self.c_p.into_py(py)?,
            m_a: self.m_a.into_py(py)?,
            c_a: self.c_a.into_py(py)?,
        })
    }
}

/// Full-model outputs.
pub(crate) struct FullModelRecord {
    m: Buf,
    c: Buf,
    j: Buf,
    j_v: Buf,
    j_w: Buf,
    a_m: Buf,
    psi: Buf,
}

impl FullModelRecord {
    /// Fails for robots with spherical drones (before any evaluation).
    pub(crate) fn new(model: &Model, samples: Option<usize>) -> Result<Self> {
        if model.n_spherical() > 0 {
            return Err(full_model::FullModelError::SphericalDrone.into());
        }
        let (nq, n, na) = (model.nq(), model.n_drones(), model.psi.nrows());
        Ok(Self {
            m: Buf::new(samples, &[nq, nq]),
            c: Buf::new(samples, &[nq]),
            j: Buf::new(samples, &[6 * n, nq]),
            j_v: Buf::new(samples, &[3 * n, nq]),
            j_w: Buf::new(samples, &[3 * n, nq]),
            a_m: Buf::new(samples, &[na, 3 * n]),
            psi: Buf::new(samples, &[na, nq]),
        })
    }

    pub(crate) fn eval(&mut self, model: &Model, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<()> {
        full_model::evaluate(model, data, q, qd)?;
        self.m.matrix(&data.m);
        self.c.extend(data.c.as_slice());
        self.j.matrix(&data.j);
        self.j_v.matrix(&data.j_v);
        self.j_w.matrix(&data.j_w);
        self.a_m.matrix(&data.a_m);
        self.psi.matrix(&model.psi);
        Ok(())
    }

    pub(crate) fn into_py(self, py: Python<'_>) -> PyResult<FullModel> {
        Ok(FullModel {
            m: self.m.into_py(py)?,
            c: self.c.into_py(py)?,
            j: self.j.into_py(py)?,
            j_v: self.j_v.into_py(py)?,
            j_w: self.j_w.into_py(py)?,
            a_m: self.a_m.into_py(py)?,
            psi: self.psi.into_py(py)?,
        })
    }
}

/// Singularity-measure outputs.
pub(crate) struct SingularityRecord {
    det_d: Option<Buf>,
    sv: Buf,
    condition: Buf,
    kernel: Buf,
    ws: SvdWorkspace,
}

impl SingularityRecord {
    pub(crate) fn new(model: &Model, samples: Option<usize>) -> Self {
        let np = model.np();
        Self {
            det_d: has_det_d(model).then(|| Buf::new(samples, &[])),
            sv: Buf::new(samples, &[np]),
            condition: Buf::new(samples, &[]),
            kernel: Buf::new(samples, &[np]),
            ws: SvdWorkspace::new(model),
        }
    }

    pub(crate) fn eval(&mut self, model: &Model, data: &mut Data, q: &[f64], zeros: &[f64]) -> Result<()> {
        update(model, data, q, zeros)?;
        joint_jacobians(model, data);
        decoupled::passive_jacobian(model, data);
        if let Some(b) = &mut self.det_d {
            b.push(platform_det_d(model, data).unwrap_or(f64::NAN));
        }
        let cond = jp_singular_values(data, &mut self.ws);
        self.condition.push(cond);
        self.sv.extend(self.ws.s.as_slice());
        let np = model.np();
        if np > 0 {
            self.kernel.extend(self.ws.v.column(np - 1).as_slice());
        }
        Ok(())
    }

    pub(crate) fn into_py(self, py: Python<'_>) -> PyResult<Singularity> {
        Ok(Singularity {
            det_d: self.det_d.map_or_else(|| Ok(py.None()), |b| b.into_py(py))?,
            jp_singular_values: self.sv.into_py(py)?,
            jp_condition: self.condition.into_py(py)?,
            jp_kernel: self.kernel.into_py(py)?,
        })
    }
}

/// Runs `f` for rows `0..n` of row-major inputs, tagging errors with the row.
pub(crate) fn rows(n: usize, mut f: impl FnMut(usize) -> Result<()>) -> Result<()> {
    for r in 0..n {
        f(r).map_err(|e: Error| e.at_row(r))?;
    }
    Ok(())
}
