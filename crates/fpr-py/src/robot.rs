//! `fpr.Robot`: a validated robot model with its evaluation workspace.

use crate::convert::{
    ArrayArg, Buf, batch, batch_or_zeros, matrix_to_py, slice_to_py, values, vector, vector_or_zeros,
};
use crate::errors::{Error, Len, Result};
use crate::eval::{DynamicsRecord, FullModelRecord, KinematicsRecord, SingularityRecord, local_com, rows};
use crate::results::{Dynamics, FullModel, GeometricSolution, Kinematics, Singularity};
use fpr_core::description::BodyPart;
use fpr_core::model::Attachment;
use fpr_core::two_drone::{AssemblyMode, Layout, geometric_model};
use fpr_core::{Data, Model, allocation, parse};
use numpy::PyUntypedArrayMethods;
use numpy::nalgebra::{Matrix3, Vector3, Vector4};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// Coordinate names of the two-drone geometric model's output, thesis order, then the pivot.
const TWO_DRONE_COORDINATES: [&str; 10] = ["y", "x", "z", "psi", "theta", "phi", "q2", "q3", "phi1", "q4"];

/// A flying parallel robot loaded from a robot description file (``robots/*.toml``).
///
/// Conventions: SI units, radians, world frame ``z`` up, gravity ``[0, 0, -g]``. Vectors
/// of generalized coordinates ``q`` follow :attr:`coordinates`; passive-model quantities
/// are on :attr:`passive_coordinates`. Arguments accept numpy arrays or sequences
/// (converted to float64); wrong shapes raise :class:`fpr.DimensionError`.
///
/// A ``Robot`` is immutable and may be shared between threads; the batched methods
/// release the GIL while they compute.
#[pyclass(frozen, module = "fpr._fpr")]
pub struct Robot {
    pub(crate) model: Arc<Model>,
    /// Workspace reused by single calls (a fresh one is made if it is busy).
    workspace: Mutex<Data>,
    /// The file's text and name (for pickling).
    pub(crate) text: String,
    pub(crate) file: String,
    path: Option<PathBuf>,
    layout: Option<Layout>,
}

impl Robot {
    pub(crate) fn from_text(text: String, file: String, path: Option<PathBuf>) -> Result<Self> {
        let (model, _file) = parse::load_str(&text, &file)?;
        let layout = Layout::from_model(&model);
        Ok(Self {
            workspace: Mutex::new(Data::new(&model)),
            model: Arc::new(model),
            text,
            file,
            path,
            layout,
        })
    }

    /// Runs `f` with the shared workspace, or a fresh one if another thread holds it.
    fn with_data<T>(&self, f: impl FnOnce(&Model, &mut Data) -> T) -> T {
        match self.workspace.try_lock() {
            Ok(mut d) => f(&self.model, &mut d),
            Err(_) => f(&self.model, &mut Data::new(&self.model)),
        }
    }

    fn drone_index(&self, drone: &Bound<'_, PyAny>) -> Result<usize> {
        let n = self.model.n_drones();
        if let Ok(i) = drone.extract::<isize>() {
            let j = if i < 0 { i + n as isize } else { i };
            if j < 0 || j >= n as isize {
                return Err(Error::Value(format!(
                    "drone index {i} out of range (the robot has {n} drones)"
                )));
            }
            return Ok(j as usize);
        }
        if let Ok(name) = drone.extract::<String>() {
            return self.model.drones.iter().position(|d| d.name == name).ok_or_else(|| {
                let names: Vec<&str> = self.model.drones.iter().map(|d| d.name.as_str()).collect();
                Error::Value(format!("no drone named {name:?} (drones: {})", names.join(", ")))
            });
        }
        Err(Error::Value(
            "a drone is given by its index (int) or its name (str)".to_owned(),
        ))
    }

    fn layout(&self) -> Result<&Layout> {
        self.layout.as_ref().ok_or_else(|| {
            Error::Model(format!(
                "robot `{}` is not a two-drone robot (two rigid drones, coordinates q2 and q3): \
                 the two-drone geometric model does not apply",
                self.model.name
            ))
        })
    }
}

fn nq_args(model: &Model) -> (usize, Len) {
    (model.nq(), Len::Is(model.nq()))
}

#[pymethods]
impl Robot {
    /// Loads and validates a robot file.
    ///
    /// Raises :class:`fpr.LoadError` (with ``file``, ``field``, ``value``) when the file
    /// cannot be read, is not valid TOML, has an unknown or ill-typed key, or describes
    /// an invalid robot.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let file = path.display().to_string();
        match std::fs::read_to_string(&path) {
            Ok(text) => Ok(Self::from_text(text, file, Some(path))?),
            // Let the core loader report the I/O error in its own words.
            Err(_) => match parse::load(&path) {
                Err(e) => Err(Error::from(e).into()),
                Ok(_) => Err(pyo3::exceptions::PyOSError::new_err(format!("{file}: cannot read"))),
            },
        }
    }

    /// Builds a robot from the text of a robot file; ``file`` names it in error messages
    /// (default ``"<string>"``).
    #[staticmethod]
    #[pyo3(signature = (text, file = None))]
    fn loads(text: String, file: Option<String>) -> PyResult<Self> {
        Ok(Self::from_text(
            text,
            file.unwrap_or_else(|| "<string>".to_owned()),
            None,
        )?)
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String, String))> {
        let r = slf.get();
        Ok((slf.get_type().getattr("loads")?, (r.text.clone(), r.file.clone())))
    }

    fn __repr__(&self) -> String {
        let drones: Vec<String> = self.model.drones.iter().map(|d| format!("'{}'", d.name)).collect();
        format!(
            "Robot(name='{}', n_q={}, n_p={}, drones=[{}])",
            self.model.name,
            self.model.nq(),
            self.model.np(),
            drones.join(", ")
        )
    }

    /// Robot name (the file's ``name``).
    #[getter]
    fn name(&self) -> &str {
        &self.model.name
    }

    /// Path the robot was loaded from (None for :meth:`loads`).
    #[getter]
    fn path(&self) -> Option<PathBuf> {
        self.path.clone()
    }

    /// Names of the generalized coordinates, in the order of ``q``.
    #[getter]
    fn coordinates(&self) -> Vec<String> {
        self.model.coordinates.clone()
    }

    /// Number of generalized coordinates ``n_q``.
    #[getter]
    fn n_q(&self) -> usize {
        self.model.nq()
    }

    /// Number of passive coordinates ``n_p`` (length of ``q_p``).
    #[getter]
    fn n_p(&self) -> usize {
        self.model.np()
    }

    /// Number of drones ``n``.
    #[getter]
    fn n_drones(&self) -> usize {
        self.model.n_drones()
    }

    /// Number of drones attached by spherical joints (3 attitude angles each in ``eta``).
    #[getter]
    fn n_spherical(&self) -> usize {
        self.model.n_spherical()
    }

    /// Number of bodies of the tree (rows of :attr:`Kinematics.positions`).
    #[getter]
    fn n_bodies(&self) -> usize {
        self.model.bodies.len()
    }

    /// Names of the passive coordinates ``q_p``.
    #[getter]
    fn passive_coordinates(&self) -> Vec<String> {
        self.model
            .passive_coordinates
            .iter()
            .map(|&c| self.model.coordinates[c].clone())
            .collect()
    }

    /// Indices of the passive coordinates in ``q`` (``q_p = q[robot.passive_indices]``).
    #[getter]
    fn passive_indices(&self) -> Vec<usize> {
        self.model.passive_coordinates.clone()
    }

    /// World axes (``"x"``, ``"y"``, ``"z"``) along which drone forces enter the passive model
    /// (rows of ``J_p``, ``R_r``: drone-major, then these axes).
    #[getter]
    fn force_axes(&self) -> Vec<&'static str> {
        self.model.force_axes.iter().map(|&a| ["x", "y", "z"][a]).collect()
    }

    /// Names of the full-model attitude coordinates ``q_a`` (rows of :attr:`psi`).
    #[getter]
    fn attitude_coordinates(&self) -> Vec<String> {
        self.model.attitude_names.clone()
    }

    /// ``Ψ`` (E3.44), ``q̇_a = Ψ q̇``, shape ``(n_a, n_q)``.
    #[getter]
    fn psi(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        matrix_to_py(py, &self.model.psi)
    }

    /// Gravity vector ``[0, 0, -g]``, m/s², world frame, shape ``(3,)``.
    #[getter]
    fn gravity(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        slice_to_py(py, self.model.gravity.as_slice())
    }

    /// Names of the bodies, in the order of the kinematics arrays (parents first).
    #[getter]
    fn body_names(&self) -> Vec<String> {
        self.model.bodies.iter().map(|b| b.name.clone()).collect()
    }

    /// Index of each body's antecedent (None: the world frame).
    #[getter]
    fn body_parents(&self) -> Vec<Option<usize>> {
        self.model.bodies.iter().map(|b| b.parent).collect()
    }

    /// Part of the robot each body belongs to: ``"passive"`` (the articulated mechanism)
    /// or ``"drone"`` (a rigid drone's chain).
    #[getter]
    fn body_parts(&self) -> Vec<&'static str> {
        self.model
            .bodies
            .iter()
            .map(|b| match b.part {
                BodyPart::Passive => "passive",
                BodyPart::Drone => "drone",
            })
            .collect()
    }

    /// Mass of every body, kg, shape ``(n_b,)`` (drone bodies included; spherical drones
    /// are not bodies: see :attr:`drone_masses`).
    #[getter]
    fn body_masses(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let m: Vec<f64> = self.model.bodies.iter().map(|b| b.inertia.mass).collect();
        slice_to_py(py, &m)
    }

    /// Centre of mass of every body in its own frame, m, shape ``(n_b, 3)`` (zeros for massless bodies).
    #[getter]
    fn body_coms(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let nb = self.model.bodies.len();
        let mut b = Buf::new(None, &[nb, 3]);
        for k in 0..nb {
            b.matrix(&local_com(&self.model, k).transpose());
        }
        b.into_py(py)
    }

    /// Inertia tensor of every body about its centre of mass, in its own frame, kg·m²,
    /// shape ``(n_b, 3, 3)`` (zeros for massless bodies).
    #[getter]
    fn body_inertias(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let nb = self.model.bodies.len();
        let mut b = Buf::new(None, &[nb, 3, 3]);
        for body in &self.model.bodies {
            if body.inertia.mass > 0.0 {
                b.matrix(&body.inertia.inertia_at_com());
            } else {
                b.matrix(&Matrix3::<f64>::zeros());
            }
        }
        b.into_py(py)
    }

    /// Names of the drones.
    #[getter]
    fn drone_names(&self) -> Vec<String> {
        self.model.drones.iter().map(|d| d.name.clone()).collect()
    }

    /// Mass of every drone (for a rigid drone, of its whole chain), kg, shape ``(n,)``.
    #[getter]
    fn drone_masses(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let m: Vec<f64> = self.model.drones.iter().map(|d| d.mass).collect();
        slice_to_py(py, &m)
    }

    /// How each drone is attached: ``"spherical"`` (at its centre of mass) or ``"rigid"``.
    #[getter]
    fn drone_attachments(&self) -> Vec<&'static str> {
        self.model
            .drones
            .iter()
            .map(|d| match d.attachment {
                Attachment::Spherical { .. } => "spherical",
                Attachment::Rigid { .. } => "rigid",
            })
            .collect()
    }

    /// The drones (name, attachment, mass, rotor constants, allocation matrices).
    #[getter]
    fn drones(&self, py: Python<'_>) -> PyResult<Vec<Drone>> {
        (0..self.model.n_drones())
            .map(|i| Drone::new(py, &self.model, i))
            .collect()
    }

    /// Kinematics at ``q`` (shape ``(n_q,)``) and, if given, ``qd`` (``(n_q,)``, rad/s, m/s).
    ///
    /// Returns a :class:`Kinematics`; its velocity fields are None without ``qd``.
    #[pyo3(signature = (q, qd = None))]
    fn kinematics(&self, py: Python<'_>, q: ArrayArg<'_>, qd: Option<ArrayArg<'_>>) -> PyResult<Kinematics> {
        let nq = self.model.nq();
        let q = vector(&q, "q", nq)?;
        let with_velocity = qd.is_some();
        let qd = vector_or_zeros(qd.as_ref(), "qd", nq)?;
        let mut rec = KinematicsRecord::new(&self.model, None, with_velocity);
        self.with_data(|m, d| rec.eval(m, d, &q, &qd))?;
        rec.into_py(py)
    }

    /// Batched :meth:`kinematics`: ``q`` of shape ``(N, n_q)``, ``qd`` (optional) ``(N, n_q)``.
    /// Every field gets a leading axis of length ``N``. Releases the GIL.
    #[pyo3(signature = (q, qd = None))]
    fn kinematics_batch(&self, py: Python<'_>, q: ArrayArg<'_>, qd: Option<ArrayArg<'_>>) -> PyResult<Kinematics> {
        let (nq, _) = nq_args(&self.model);
        let (n, q) = batch(&q, "q", nq, None)?;
        let with_velocity = qd.is_some();
        let qd = batch_or_zeros(qd.as_ref(), "qd", nq, n)?;
        let model = Arc::clone(&self.model);
        let rec = py.detach(move || -> Result<KinematicsRecord> {
            let mut rec = KinematicsRecord::new(&model, Some(n), with_velocity);
            let mut data = Data::new(&model);
            rows(n, |r| {
                rec.eval(&model, &mut data, &q[r * nq..][..nq], &qd[r * nq..][..nq])
            })?;
            Ok(rec)
        })?;
        rec.into_py(py)
    }

    /// Decoupled model (:class:`Dynamics`) at ``q``, ``qd`` (``(n_q,)`` each) and, for the
    /// spherical drones, Bryant angles ``eta`` and rates ``eta_dot`` (``(3 n_s,)`` each,
    /// ``[φ, θ, ψ]`` per drone, ``R = R_x(φ) R_y(θ) R_z(ψ)``; default zeros).
    #[pyo3(signature = (q, qd, eta = None, eta_dot = None))]
    fn dynamics(
        &self,
        py: Python<'_>,
        q: ArrayArg<'_>,
        qd: ArrayArg<'_>,
        eta: Option<ArrayArg<'_>>,
        eta_dot: Option<ArrayArg<'_>>,
    ) -> PyResult<Dynamics> {
        let (nq, ns3) = (self.model.nq(), 3 * self.model.n_spherical());
        let q = vector(&q, "q", nq)?;
        let qd = vector(&qd, "qd", nq)?;
        let eta = vector_or_zeros(eta.as_ref(), "eta", ns3)?;
        let eta_dot = vector_or_zeros(eta_dot.as_ref(), "eta_dot", ns3)?;
        let mut rec = DynamicsRecord::new(&self.model, None);
        self.with_data(|m, d| rec.eval(m, d, &q, &qd, &eta, &eta_dot))?;
        rec.into_py(py)
    }

    /// Batched :meth:`dynamics`: ``q``, ``qd`` of shape ``(N, n_q)``, ``eta``, ``eta_dot``
    /// ``(N, 3 n_s)`` (default zeros). Every field gets a leading axis of length ``N``.
    /// Releases the GIL.
    #[pyo3(signature = (q, qd, eta = None, eta_dot = None))]
    fn dynamics_batch(
        &self,
        py: Python<'_>,
        q: ArrayArg<'_>,
        qd: ArrayArg<'_>,
        eta: Option<ArrayArg<'_>>,
        eta_dot: Option<ArrayArg<'_>>,
    ) -> PyResult<Dynamics> {
        let (nq, ns3) = (self.model.nq(), 3 * self.model.n_spherical());
        let (n, q) = batch(&q, "q", nq, None)?;
        let (_, qd) = batch(&qd, "qd", nq, Some(n))?;
        let eta = batch_or_zeros(eta.as_ref(), "eta", ns3, n)?;
        let eta_dot = batch_or_zeros(eta_dot.as_ref(), "eta_dot", ns3, n)?;
        let model = Arc::clone(&self.model);
        let rec = py.detach(move || -> Result<DynamicsRecord> {
            let mut rec = DynamicsRecord::new(&model, Some(n));
            let mut data = Data::new(&model);
            rows(n, |r| {
                rec.eval(
                    &model,
                    &mut data,
                    &q[r * nq..][..nq],
                    &qd[r * nq..][..nq],
                    &eta[r * ns3..][..ns3],
                    &eta_dot[r * ns3..][..ns3],
                )
            })?;
            Ok(rec)
        })?;
        rec.into_py(py)
    }

    /// Full-system model (:class:`FullModel`) at ``q``, ``qd`` (``(n_q,)`` each).
    ///
    /// Raises :class:`fpr.ModelError` for robots with spherical drones (use
    /// :meth:`dynamics`) or where ``M`` is not positive definite.
    fn full_model(&self, py: Python<'_>, q: ArrayArg<'_>, qd: ArrayArg<'_>) -> PyResult<FullModel> {
        let nq = self.model.nq();
        let mut rec = FullModelRecord::new(&self.model, None)?;
        let q = vector(&q, "q", nq)?;
        let qd = vector(&qd, "qd", nq)?;
        self.with_data(|m, d| rec.eval(m, d, &q, &qd))?;
        rec.into_py(py)
    }

    /// Batched :meth:`full_model`: ``q``, ``qd`` of shape ``(N, n_q)``. Releases the GIL.
    fn full_model_batch(&self, py: Python<'_>, q: ArrayArg<'_>, qd: ArrayArg<'_>) -> PyResult<FullModel> {
        let nq = self.model.nq();
        FullModelRecord::new(&self.model, None)?;
        let (n, q) = batch(&q, "q", nq, None)?;
        let (_, qd) = batch(&qd, "qd", nq, Some(n))?;
        let model = Arc::clone(&self.model);
        let rec = py.detach(move || -> Result<FullModelRecord> {
            let mut rec = FullModelRecord::new(&model, Some(n))?;
            let mut data = Data::new(&model);
            rows(n, |r| {
                rec.eval(&model, &mut data, &q[r * nq..][..nq], &qd[r * nq..][..nq])
            })?;
            Ok(rec)
        })?;
        rec.into_py(py)
    }

    /// Singularity measures (:class:`Singularity`) at ``q`` (``(n_q,)``): ``det D`` of the
    /// three-legged platform when defined, and the singular values of ``J_p``.
    fn singularity(&self, py: Python<'_>, q: ArrayArg<'_>) -> PyResult<Singularity> {
        let nq = self.model.nq();
        let q = vector(&q, "q", nq)?;
        let zeros = vec![0.0; nq];
        let mut rec = SingularityRecord::new(&self.model, None);
        self.with_data(|m, d| rec.eval(m, d, &q, &zeros))?;
        rec.into_py(py)
    }

    /// The robot as a URDF document (``str``) for ROS tools, Pinocchio and Foxglove; if
    /// ``path`` is given, also writes it there (UTF-8).
    ///
    /// Link frames are the bodies' DHKK frames, with inertials at the centres of mass;
    /// movable joints are named after :attr:`coordinates` (the free root's virtual chain
    /// as named prismatic/revolute joints, so the URDF's ``q``, ``v`` are fpr's ``q``,
    /// ``q̇``); a spherical drone is three revolute joints ``<drone>_sph_x``, ``_sph_y``,
    /// ``_sph_z`` (angles relative to its leg, equal to the absolute Bryant angles
    /// ``eta`` at ``q = 0``); each drone has fixed frames ``<drone>_rotors`` (``F_d``) and
    /// ``<drone>_rotor1`` … ``<drone>_rotor4``. URDF has no gravity: use :attr:`gravity`.
    /// Conventions in full: the Rust docs of ``fpr_core::urdf``.
    ///
    /// Raises :class:`fpr.ModelError` if the model cannot be exported (a name clash with
    /// a generated name, non-physical data) and :class:`OSError` if ``path`` cannot be
    /// written.
    #[pyo3(signature = (path = None))]
    fn to_urdf(&self, path: Option<PathBuf>) -> PyResult<String> {
        let xml = fpr_core::urdf::to_urdf(&self.model).map_err(|e| PyErr::from(Error::Model(e.to_string())))?;
        if let Some(p) = path {
            std::fs::write(&p, &xml)
                .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", p.display())))?;
        }
        Ok(xml)
    }

    /// Batched :meth:`singularity`: ``q`` of shape ``(N, n_q)``. Releases the GIL.
    fn singularity_batch(&self, py: Python<'_>, q: ArrayArg<'_>) -> PyResult<Singularity> {
        let nq = self.model.nq();
        let (n, q) = batch(&q, "q", nq, None)?;
        let model = Arc::clone(&self.model);
        let rec = py.detach(move || -> Result<SingularityRecord> {
            let mut rec = SingularityRecord::new(&model, Some(n));
            let mut data = Data::new(&model);
            let zeros = vec![0.0; nq];
            rows(n, |r| rec.eval(&model, &mut data, &q[r * nq..][..nq], &zeros))?;
            Ok(rec)
        })?;
        rec.into_py(py)
    }

    /// Attitude inverse dynamics of the spherical drones (E2.18–E2.22): body-frame
    /// moments ``m = M_a η̈ + c_a`` (N·m, ``(3 n_s,)``) for Bryant angles ``eta``, rates
    /// ``eta_dot`` and accelerations ``eta_ddot`` (``(3 n_s,)`` each, ``[φ, θ, ψ]`` per
    /// drone). Batched: ``(N, 3 n_s)`` arguments give ``(N, 3 n_s)``.
    fn attitude_moments(
        &self,
        py: Python<'_>,
        eta: ArrayArg<'_>,
        eta_dot: ArrayArg<'_>,
        eta_ddot: ArrayArg<'_>,
    ) -> PyResult<Py<PyAny>> {
        let ns3 = 3 * self.model.n_spherical();
        let single = eta.ndim() == 1;
        let (n, e, ed, edd) = if single {
            (
                1,
                vector(&eta, "eta", ns3)?,
                vector(&eta_dot, "eta_dot", ns3)?,
                vector(&eta_ddot, "eta_ddot", ns3)?,
            )
        } else {
            let (n, e) = batch(&eta, "eta", ns3, None)?;
            (
                n,
                e,
                batch(&eta_dot, "eta_dot", ns3, Some(n))?.1,
                batch(&eta_ddot, "eta_ddot", ns3, Some(n))?.1,
            )
        };
        let mut out = Buf::new((!single).then_some(n), &[ns3]);
        self.with_data(|m, d| -> Result<()> {
            for r in 0..n {
                let s = r * ns3..(r + 1) * ns3;
                fpr_core::attitude::attitude_dynamics(m, d, &e[s.clone()], &ed[s.clone()])?;
                for i in 0..ns3 {
                    let mut acc = d.c_a[i];
                    for j in 0..ns3 {
                        acc += d.m_a[(i, j)] * edd[s.start + j];
                    }
                    out.push(acc);
                }
            }
            Ok(())
        })?;
        out.into_py(py)
    }

    /// Joint rates from the drones' measured twists (E3.24–E3.25): ``q̇ = J⁺ t`` with
    /// ``J`` the rotor-frame Jacobian of the full model at ``q`` (``(n_q,)``) and
    /// ``twists`` ``(6n,)`` = ``[v(D_i); ω_i]`` of each rotor frame, expressed in it
    /// (m/s, rad/s). Returns ``(n_q,)``. Batched: ``q`` ``(N, n_q)``, ``twists``
    /// ``(N, 6n)`` give ``(N, n_q)`` (GIL released).
    ///
    /// Raises :class:`fpr.ModelError` for robots with spherical drones or at a
    /// singularity (``JᵀJ`` not positive definite: ``q_2 = kπ``, ``θ = ±π/2``).
    fn joint_rates(&self, py: Python<'_>, q: ArrayArg<'_>, twists: ArrayArg<'_>) -> PyResult<Py<PyAny>> {
        let (nq, n6) = (self.model.nq(), 6 * self.model.n_drones());
        FullModelRecord::new(&self.model, None)?;
        let single = q.ndim() == 1;
        let (n, qv, tv) = if single {
            (1, vector(&q, "q", nq)?, vector(&twists, "twists", n6)?)
        } else {
            let (n, qv) = batch(&q, "q", nq, None)?;
            (n, qv, batch(&twists, "twists", n6, Some(n))?.1)
        };
        let model = Arc::clone(&self.model);
        let out = py.detach(move || -> Result<Buf> {
            let mut out = Buf::new((!single).then_some(n), &[nq]);
            let mut data = Data::new(&model);
            let zeros = vec![0.0; nq];
            rows(n, |r| {
                fpr_core::full_model::evaluate(&model, &mut data, &qv[r * nq..][..nq], &zeros)?;
                let x = fpr_core::two_drone::joint_rates(&model, &data, &tv[r * n6..][..n6]).ok_or_else(|| {
                    Error::Model(
                        "joint rates: JᵀJ is not positive definite (singular configuration: q2 = kπ or θ = ±π/2)"
                            .to_owned(),
                    )
                })?;
                out.extend(x.as_slice());
                Ok(())
            })?;
            Ok(out)
        })?;
        out.into_py(py)
    }

    /// Squared rotor speeds ``Ω = Q_r⁻¹ [f_z; m]`` (E1.5), rad²/s², of ``drone`` (index or
    /// name) for thrust ``thrust`` (N, along ``z_d``) and moments ``moments`` (N·m, at ``D``,
    /// in ``F_d``). ``thrust`` a float and ``moments`` ``(3,)`` give ``(4,)``; ``thrust``
    /// ``(N,)`` and ``moments`` ``(N, 3)`` give ``(N, 4)``. Entries may be negative when the
    /// request is not feasible (no saturation).
    fn omega_squared(
        &self,
        py: Python<'_>,
        drone: &Bound<'_, PyAny>,
        thrust: ArrayArg<'_>,
        moments: ArrayArg<'_>,
    ) -> PyResult<Py<PyAny>> {
        let i = self.drone_index(drone)?;
        let rotors = &self.model.drones[i].rotors;
        let single = thrust.ndim() == 0;
        let (n, f) = if single {
            (1, values(&thrust, "thrust", &[])?.1)
        } else {
            let (shape, f) = values(&thrust, "thrust", &[Len::Any])?;
            (shape[0], f)
        };
        let m = if single {
            vector(&moments, "moments", 3)?
        } else {
            batch(&moments, "moments", 3, Some(n))?.1
        };
        let mut out = Buf::new((!single).then_some(n), &[4]);
        for r in 0..n {
            let w = allocation::omega_squared(rotors, f[r], &Vector3::from_column_slice(&m[3 * r..3 * r + 3]));
            out.extend(w.as_slice());
        }
        out.into_py(py)
    }

    /// Wrench ``[f; m] = Q Ω`` (E1.4) of ``drone`` (index or name) at ``D`` in ``F_d``
    /// (N, N·m) for squared rotor speeds ``omega_squared`` (rad²/s²): ``(4,)`` → ``(6,)``,
    /// ``(N, 4)`` → ``(N, 6)``.
    fn wrench(&self, py: Python<'_>, drone: &Bound<'_, PyAny>, omega_squared: ArrayArg<'_>) -> PyResult<Py<PyAny>> {
        let i = self.drone_index(drone)?;
        let rotors = &self.model.drones[i].rotors;
        let single = omega_squared.ndim() == 1;
        let (n, w) = if single {
            (1, vector(&omega_squared, "omega_squared", 4)?)
        } else {
            batch(&omega_squared, "omega_squared", 4, None)?
        };
        let mut out = Buf::new((!single).then_some(n), &[6]);
        for r in 0..n {
            let f = allocation::wrench(rotors, &Vector4::from_column_slice(&w[4 * r..4 * r + 4]));
            out.extend(f.as_slice());
        }
        out.into_py(py)
    }

    /// Two-drone direct geometric model (E3.18–E3.22): the configuration from the measured
    /// rotor frames of both drones (what motion capture gives).
    ///
    /// ``rotor_rotations``: ``(2, 3, 3)``, the rotor frames' axes (columns) in ``F_o``;
    /// ``rotor_origins``: ``(2, 3)``, their origins ``D_1``, ``D_2`` in ``F_o``, m (the
    /// :attr:`Kinematics.rotor_rotations` / :attr:`Kinematics.rotor_origins` of a
    /// configuration). ``mode``: assembly mode ``"positive"`` (``q_2 > 0``) or ``"negative"``.
    ///
    /// Raises :class:`fpr.ModelError` for robots that are not two-drone robots and
    /// :class:`fpr.GeometryError` when no assembly reaches the poses.
    #[pyo3(signature = (rotor_rotations, rotor_origins, mode = "positive"))]
    fn geometric_model(
        &self,
        py: Python<'_>,
        rotor_rotations: ArrayArg<'_>,
        rotor_origins: ArrayArg<'_>,
        mode: &str,
    ) -> PyResult<GeometricSolution> {
        let layout = self.layout()?;
        let mode = match mode {
            "positive" => AssemblyMode::Positive,
            "negative" => AssemblyMode::Negative,
            other => {
                return Err(Error::Value(format!(
                    "assembly mode must be \"positive\" or \"negative\", not {other:?}"
                ))
                .into());
            }
        };
        let (_, r) = values(
            &rotor_rotations,
            "rotor_rotations",
            &[Len::Is(2), Len::Is(3), Len::Is(3)],
        )?;
        let (_, o) = values(&rotor_origins, "rotor_origins", &[Len::Is(2), Len::Is(3)])?;
        let index: Vec<Option<usize>> = self
            .model
            .coordinates
            .iter()
            .map(|c| TWO_DRONE_COORDINATES.iter().position(|t| t == c))
            .collect();
        if let Some(k) = index.iter().position(Option::is_none) {
            return Err(Error::Model(format!(
                "coordinate `{}` of robot `{}` is not one of the two-drone model's {:?}",
                self.model.coordinates[k], self.model.name, TWO_DRONE_COORDINATES
            ))
            .into());
        }
        let r1 = Matrix3::from_row_slice(&r[..9]);
        let r2 = Matrix3::from_row_slice(&r[9..]);
        let d1 = Vector3::from_column_slice(&o[..3]);
        let d2 = Vector3::from_column_slice(&o[3..]);
        let poses = layout.poses_from_rotor_frames(&r1, &d1, &r2, &d2);
        let sol = geometric_model(&layout.geometry, &poses, mode).map_err(Error::from)?;
        let mut all = [0.0; 10];
        all[..9].copy_from_slice(&sol.q);
        all[9] = sol.pivot;
        let q: Vec<f64> = index.iter().map(|k| k.map_or(f64::NAN, |k| all[k])).collect();
        Ok(GeometricSolution {
            q: slice_to_py(py, &q)?,
            q_thesis: slice_to_py(py, &sol.q)?,
            pivot: pyo3::types::PyFloat::new(py, sol.pivot).into_any().unbind(),
        })
    }
}

/// One drone of a robot: attachment, mass and rotors (E1.3–E1.5).
#[pyclass(frozen, module = "fpr._fpr")]
pub struct Drone {
    /// Drone name.
    #[pyo3(get)]
    name: String,
    /// Index of the drone in the robot (order of ``Robot.drone_names``).
    #[pyo3(get)]
    index: usize,
    /// ``"spherical"`` (attached at its centre of mass) or ``"rigid"`` (a body of the tree).
    #[pyo3(get)]
    attachment: &'static str,
    /// Mass (of the whole drone chain for rigid drones), kg.
    #[pyo3(get)]
    mass: f64,
    /// Passive body on which the drone's force acts in the decoupled model.
    #[pyo3(get)]
    joint_body: String,
    /// Joint point ``O_i`` in the frame of :attr:`joint_body`, m, shape ``(3,)``.
    #[pyo3(get)]
    joint_point: Py<PyAny>,
    /// Inertia about the centre of mass in the drone frame ``F_i``, kg·m², ``(3, 3)``, for
    /// spherical drones (None for rigid drones: their bodies are in ``Robot.body_inertias``).
    #[pyo3(get)]
    inertia: Py<PyAny>,
    /// Thrust constant ``k_t``, N·s² (rotor thrust ``k_t ω²``).
    #[pyo3(get)]
    k_t: f64,
    /// Drag-moment constant ``k_d``, N·m·s².
    #[pyo3(get)]
    k_d: f64,
    /// Distance between adjacent rotors ``d``, m.
    #[pyo3(get)]
    arm: f64,
    /// Spin of each rotor (+1 direct about ``z_d``, −1 otherwise).
    #[pyo3(get)]
    spin: Py<PyTuple>,
    /// Minimum rotor speed, rad/s.
    #[pyo3(get)]
    speed_min: f64,
    /// Maximum rotor speed, rad/s.
    #[pyo3(get)]
    speed_max: f64,
    /// Rotor positions ``D_1..D_4`` in the rotor frame ``F_d``, m, shape ``(4, 3)``.
    #[pyo3(get)]
    rotor_positions: Py<PyAny>,
    /// ``Q`` (E1.4): wrench ``[f; m]`` at ``D`` in ``F_d`` = ``Q Ω``, shape ``(6, 4)``.
    #[pyo3(get)]
    allocation: Py<PyAny>,
    /// ``Q_r⁻¹`` (E1.5): ``Ω = Q_r⁻¹ [f_z; m]``, shape ``(4, 4)``.
    #[pyo3(get)]
    allocation_inverse: Py<PyAny>,
}

impl Drone {
    fn new(py: Python<'_>, model: &Model, i: usize) -> PyResult<Self> {
        let d = &model.drones[i];
        let p = &d.rotors.params;
        let mut pos = Buf::new(None, &[4, 3]);
        for r in &d.rotors.positions {
            pos.matrix(&r.transpose());
        }
        Ok(Self {
            name: d.name.clone(),
            index: i,
            attachment: match d.attachment {
                Attachment::Spherical { .. } => "spherical",
                Attachment::Rigid { .. } => "rigid",
            },
            mass: d.mass,
            joint_body: model.bodies[d.joint_body].name.clone(),
            joint_point: slice_to_py(py, d.joint_point.as_slice())?,
            inertia: match &d.attachment {
                Attachment::Spherical { inertia } => matrix_to_py(py, inertia)?,
                Attachment::Rigid { .. } => py.None(),
            },
            k_t: p.k_t,
            k_d: p.k_d,
            arm: p.d,
            spin: PyTuple::new(py, p.spin.iter().map(|&s| s as i32))?.unbind(),
            speed_min: p.speed_min,
            speed_max: p.speed_max,
            rotor_positions: pos.into_py(py)?,
            allocation: matrix_to_py(py, &d.rotors.allocation)?,
            allocation_inverse: matrix_to_py(py, &d.rotors.allocation_inverse)?,
        })
    }
}

#[pymethods]
impl Drone {
    fn __repr__(&self) -> String {
        format!(
            "Drone(name='{}', index={}, attachment='{}', mass={})",
            self.name, self.index, self.attachment, self.mass
        )
    }
}
