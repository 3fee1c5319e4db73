//! The whole robot's regressor: `W(x, ẋ, ẍ) χ = τ` with `τ = W_k(x, Ω) k`, linear in
//! every body's Khalil standard parameters `χ` and in every drone's rotor
//! coefficients `k = [k_t,1, k_d,1, k_t,2, …]`, built generically from the DHKK tree of
//! any robot file (Khalil & Dombre 2002 ch. 12; Atkeson–An–Hollerbach 1986).
//!
//! **Coordinates.** `x = [q; η_1; …; η_ns]`: the tree's `q` (`n_q`, the robot file's
//! order) followed by the Bryant angles `η_i = [φ, θ, ψ]` (`R_i = R_x(φ)R_y(θ)R_z(ψ)`,
//! E2.2) of each drone attached by a spherical joint (chapter 2), in drone order, so
//! `n_x = n_q + 3 n_s`. Robots whose drones are bodies of the tree have `n_x = n_q`.
//!
//! **Rows.** The first `n_q` rows are the generalized forces of `q`: with `c` including
//! gravity they are `M q̈ + c` of the full model (E3.40, [`crate::full_model`]) for
//! rigid drones, and `M_t q̈ + c_t` over every coordinate (drone masses at their joints,
//! E2.17) for spherical drones. Each spherical drone adds 3 rows: the moments about its
//! centre of mass in `F_i`, `M_a η̈ + c_a` (E2.22, [`crate::attitude`]), body-frame
//! moments, not Lagrange forces (as the thesis writes E2.22).
//!
//! **Columns.** For each included tree body its ten standard parameters in its DHKK
//! frame, order [`super::rigid_body::STANDARD_PARAMETERS`] (`XX XY XZ YY YZ ZZ MX MY MZ
//! M`); for each spherical drone 7: `XX XY XZ YY YZ ZZ M` in `F_i` at `O_i` — its
//! first moments are zero by the hypothesis of chapter 2 (joint at the centre of mass),
//! the condition under which the decoupled model holds.
//!
//! **Construction.** The forward recursion gives each body's `ω`, `ω̇` and origin
//! acceleration; the body regressor `Y_k` (6 × 10, [`super::rigid_body`]) gives its
//! wrench about its origin in its frame, rotated to the world; each column is projected
//! onto the joints of its movable ancestors (backward projection): a revolute joint `j`
//! receives `z_jᵀ n + (z_j × (p_k − p_j))ᵀ f`, a prismatic one `z_jᵀ f`. Gravity enters as
//! the acceleration `−g` of the world (so `c` includes it).
//!
//! **Known inputs.** `W_k` (`n_x × 2n`): the generalized forces of each drone's rotor
//! wrench `Q Ω = k_t Q_t Ω + k_d Q_d Ω` (E1.3–E1.4), i.e. `J_iᵀ [Q_t Ω_i, Q_d Ω_i]` with `J_i`
//! the Jacobian of the rotor frame (rigid drones, [`crate::full_model`]); for a
//! spherical drone the thrust `R_i z_i k_t ΣΩ` acts at `O_i` (`J_{v,i}ᵀ`) and the moments
//! enter its three rows.

use super::rigid_body::{BodyRegressor, N_STANDARD, STANDARD_PARAMETERS, body_regressor_into, standard_parameters};
use crate::data::Data;
use crate::description::JointKind;
use crate::error::DimensionError;
use crate::full_model::rotor_frame;
use crate::kinematics::{body_point, update};
use crate::model::{Attachment, Model};
use crate::rotation::{bryant_t, bryant_t_dot, bryant_xyz};
use alloc::format;
use alloc::string::String;
use alloc::vec;
use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Columns of a spherical drone (first moments omitted): indices into
/// [`STANDARD_PARAMETERS`].
pub const SPHERICAL_DRONE_COLUMNS: [usize; 7] = [0, 1, 2, 3, 4, 5, 9];

/// Which tree bodies get parameter columns. Leaving the massless bodies out states that
/// they are known to be massless; it changes the groupings (e.g. with the virtual
/// chain massless, the first massive body is a free-floating base whose ten parameters
/// are all identifiable, up to what its siblings on the same axis share).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodySelection {
    /// Bodies with a positive mass in the robot file (massless bodies — the virtual
    /// chain placing the base, frames between joints — are known to be massless).
    Massive,
    /// Every body of the tree.
    All,
}

/// Who owns a parameter column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParameterOwner {
    /// Tree body (index in [`Model::bodies`]).
    Body(usize),
    /// Drone attached by a spherical joint (index in [`Model::drones`]).
    SphericalDrone(usize),
}

/// One column of `W`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Parameter {
    /// Owner.
    pub owner: ParameterOwner,
    /// Index into [`STANDARD_PARAMETERS`].
    pub kind: usize,
    /// `"<body or drone name>.<parameter>"`, e.g. `B2.XX`.
    pub name: String,
}

/// Why the regressor could not be evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RegressorError {
    /// An argument has the wrong length.
    Dimension(DimensionError),
    /// `argument[index]` is NaN or infinite.
    NonFinite {
        /// Argument name (`x`, `xd`, `xdd`, `omega_sq`).
        argument: &'static str,
        /// Index of the value (for `omega_sq`: `4·drone + rotor`).
        index: usize,
    },
    /// A squared rotor speed is negative (`index = 4·drone + rotor`).
    NegativeOmegaSquared {
        /// `4·drone + rotor`.
        index: usize,
    },
    /// The model has not the number of bodies, coordinates or drones this
    /// workspace was built for.
    ModelMismatch,
}

impl core::fmt::Display for RegressorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Dimension(e) => e.fmt(f),
            Self::NonFinite { argument, index } => write!(f, "`{argument}[{index}]` is not finite"),
            Self::NegativeOmegaSquared { index } => write!(
                f,
                "squared speed of rotor {} of drone {} is negative",
                index % 4 + 1,
                index / 4
            ),
            Self::ModelMismatch => f.write_str("the model does not match the regressor workspace"),
        }
    }
}

impl core::error::Error for RegressorError {}

impl From<DimensionError> for RegressorError {
    fn from(e: DimensionError) -> Self {
        Self::Dimension(e)
    }
}

fn check(argument: &'static str, expected: usize, v: &[f64]) -> Result<(), RegressorError> {
    if v.len() != expected {
        return Err(RegressorError::Dimension(DimensionError {
            argument,
            expected,
            got: v.len(),
        }));
    }
    if let Some(index) = v.iter().position(|x| !x.is_finite()) {
        return Err(RegressorError::NonFinite { argument, index });
    }
    Ok(())
}

/// Preallocated regressor of one robot: layout (constants) and workspace. Build it once
/// with [`RobotRegressor::new`], then [`RobotRegressor::evaluate`] (no allocation).
#[derive(Debug, Clone)]
pub struct RobotRegressor {
    model_name: String,
    nq: usize,
    nb: usize,
    n_drones: usize,
    /// `n_x = n_q + 3 n_s`.
    pub nx: usize,
    /// The columns of `W`.
    pub parameters: Vec<Parameter>,
    /// Names of the columns of `W_k`: `<drone>.k_t`, `<drone>.k_d` per drone.
    pub input_names: Vec<String>,
    /// First column of each tree body (`None`: not included).
    pub body_column: Vec<Option<usize>>,
    /// First column of each drone's 7 parameters if spherical (`None` otherwise).
    pub drone_column: Vec<Option<usize>>,
    /// Row of each spherical drone's first attitude row (`None` for rigid drones).
    pub drone_row: Vec<Option<usize>>,
    /// `W` (`n_x × n_χ`) of the last evaluation.
    pub w: DMatrix<f64>,
    /// `W_k` (`n_x × 2n`) of the last evaluation with rotor speeds.
    pub w_k: DMatrix<f64>,
    data: Data,
    acc: Vec<Vector3<f64>>,
    acc_w: Vec<Vector3<f64>>,
    y: BodyRegressor,
}

impl RobotRegressor {
    /// Layout and workspace for `model` (allocates).
    pub fn new(model: &Model, selection: BodySelection) -> Self {
        let nb = model.bodies.len();
        let nq = model.nq();
        let mut parameters = Vec::new();
        let mut body_column = vec![None; nb];
        for (k, b) in model.bodies.iter().enumerate() {
            if selection == BodySelection::All || b.inertia.mass > 0.0 {
                body_column[k] = Some(parameters.len());
                for (kind, p) in STANDARD_PARAMETERS.iter().enumerate() {
                    parameters.push(Parameter {
                        owner: ParameterOwner::Body(k),
                        kind,
                        name: format!("{}.{p}", b.name),
                    });
                }
            }
        }
        let mut drone_column = vec![None; model.n_drones()];
        let mut drone_row = vec![None; model.n_drones()];
        let mut row = nq;
        let mut input_names = Vec::new();
        for (i, d) in model.drones.iter().enumerate() {
            input_names.push(format!("{}.k_t", d.name));
            input_names.push(format!("{}.k_d", d.name));
            if matches!(d.attachment, Attachment::Spherical { .. }) {
                drone_column[i] = Some(parameters.len());
                drone_row[i] = Some(row);
                row += 3;
                for &kind in &SPHERICAL_DRONE_COLUMNS {
                    parameters.push(Parameter {
                        owner: ParameterOwner::SphericalDrone(i),
                        kind,
                        name: format!("{}.{}", d.name, STANDARD_PARAMETERS[kind]),
                    });
                }
            }
        }
        let nx = row;
        let np = parameters.len();
        Self {
            model_name: model.name.clone(),
            nq,
            nb,
            n_drones: model.n_drones(),
            nx,
            w: DMatrix::zeros(nx, np),
            w_k: DMatrix::zeros(nx, 2 * model.n_drones()),
            parameters,
            input_names,
            body_column,
            drone_column,
            drone_row,
            data: Data::new(model),
            acc: vec![Vector3::zeros(); nb],
            acc_w: vec![Vector3::zeros(); nb],
            y: BodyRegressor::zeros(),
        }
    }

    /// Number of parameter columns `n_χ`.
    pub fn n_parameters(&self) -> usize {
        self.parameters.len()
    }

    /// The model's own standard parameters in the column order of `W` (the values of
    /// the robot file; spherical drones: mass and inertia at the centre of mass).
    pub fn model_parameters(&self, model: &Model) -> DVector<f64> {
        let mut chi = DVector::zeros(self.parameters.len());
        for (c, p) in self.parameters.iter().enumerate() {
            chi[c] = match p.owner {
                ParameterOwner::Body(k) => standard_parameters(&model.bodies[k].inertia)[p.kind],
                ParameterOwner::SphericalDrone(i) => match &model.drones[i].attachment {
                    Attachment::Spherical { inertia } => {
                        let b = crate::spatial::BodyInertia {
                            mass: model.drones[i].mass,
                            ms: Vector3::zeros(),
                            i_o: *inertia,
                        };
                        standard_parameters(&b)[p.kind]
                    }
                    Attachment::Rigid { .. } => 0.0,
                },
            };
        }
        chi
    }

    /// The model's rotor coefficients `[k_t,1, k_d,1, …]` in the column order of `W_k`.
    pub fn model_inputs(&self, model: &Model) -> DVector<f64> {
        let mut k = DVector::zeros(2 * model.n_drones());
        for (i, d) in model.drones.iter().enumerate() {
            k[2 * i] = d.rotors.params.k_t;
            k[2 * i + 1] = d.rotors.params.k_d;
        }
        k
    }

    /// Evaluates `W(x, ẋ, ẍ)` into [`Self::w`] and, given the squared rotor speeds
    /// (`omega_sq`, 4 per drone, rad²/s², thesis numbering), `W_k` into [`Self::w_k`]
    /// (left as it was when `omega_sq` is `None`). `x`, `xd`, `xdd`: length `n_x` (rad, m
    /// and their rates). No allocation. The model must be the one the workspace was
    /// built for (same name and sizes, else [`RegressorError::ModelMismatch`]).
    pub fn evaluate(
        &mut self,
        model: &Model,
        x: &[f64],
        xd: &[f64],
        xdd: &[f64],
        omega_sq: Option<&[f64]>,
    ) -> Result<(), RegressorError> {
        if model.name != self.model_name
            || model.nq() != self.nq
            || model.bodies.len() != self.nb
            || model.n_drones() != self.n_drones
        {
            return Err(RegressorError::ModelMismatch);
        }
        check("x", self.nx, x)?;
        check("xd", self.nx, xd)?;
        check("xdd", self.nx, xdd)?;
        if let Some(o) = omega_sq {
            check("omega_sq", 4 * self.n_drones, o)?;
            if let Some(index) = o.iter().position(|v| *v < 0.0) {
                return Err(RegressorError::NegativeOmegaSquared { index });
            }
        }
        let nq = self.nq;
        update(model, &mut self.data, &x[..nq], &xd[..nq])?;
        // Forward recursion with q̈ (no gravity: it is subtracted per body below).
        for (k, b) in model.bodies.iter().enumerate() {
            let z: Vector3<f64> = self.data.rotations[k].column(2).into_owned();
            let (w_a, dw_a, a_a, p_a) = match b.parent {
                None => (Vector3::zeros(), Vector3::zeros(), Vector3::zeros(), Vector3::zeros()),
                Some(a) => (self.data.omega[a], self.acc_w[a], self.acc[a], self.data.positions[a]),
            };
            let r = self.data.positions[k] - p_a;
            let (qd, qdd) = b.coordinate.map_or((0.0, 0.0), |c| (xd[c], xdd[c]));
            let mut dw = dw_a;
            let mut acc = a_a + dw_a.cross(&r) + w_a.cross(&w_a.cross(&r));
            match b.joint {
                JointKind::Revolute => dw += z * qdd + w_a.cross(&z) * qd,
                JointKind::Prismatic => acc += z * qdd + w_a.cross(&z) * (2.0 * qd),
                JointKind::Fixed => {}
            }
            self.acc_w[k] = dw;
            self.acc[k] = acc;
        }
        self.w.fill(0.0);
        let g = model.gravity;
        for k in 0..self.nb {
            let Some(col0) = self.body_column[k] else { continue };
            let r = self.data.rotations[k];
            let rt = r.transpose();
            let a_b = rt * (self.acc[k] - g);
            let w_b = rt * self.data.omega[k];
            let dw_b = rt * self.acc_w[k];
            body_regressor_into(&a_b, &w_b, &dw_b, &mut self.y);
            let p_k = self.data.positions[k];
            for c in 0..N_STANDARD {
                let f = r * self.y.fixed_view::<3, 1>(0, c);
                let n = r * self.y.fixed_view::<3, 1>(3, c);
                self.project(model, k, &p_k, &f, &n, col0 + c);
            }
        }
        let mut s = 0;
        for (i, d) in model.drones.iter().enumerate() {
            if !matches!(d.attachment, Attachment::Spherical { .. }) {
                continue;
            }
            let (Some(col0), Some(row0)) = (self.drone_column[i], self.drone_row[i]) else {
                continue;
            };
            let (r_i, w_b, dw_b) = drone_attitude(x, xd, xdd, nq + 3 * s);
            s += 1;
            let jb = d.joint_body;
            let o = body_point(&self.data, jb, &d.joint_point);
            let rr = o - self.data.positions[jb];
            let wj = self.data.omega[jb];
            let a_o = self.acc[jb] + self.acc_w[jb].cross(&rr) + wj.cross(&wj.cross(&rr));
            let a_b = r_i.transpose() * (a_o - g);
            body_regressor_into(&a_b, &w_b, &dw_b, &mut self.y);
            for (c, &kind) in SPHERICAL_DRONE_COLUMNS.iter().enumerate() {
                let f = r_i * self.y.fixed_view::<3, 1>(0, kind);
                self.project(model, jb, &o, &f, &Vector3::zeros(), col0 + c);
                for a in 0..3 {
                    self.w[(row0 + a, col0 + c)] = self.y[(3 + a, kind)];
                }
            }
        }
        if let Some(o) = omega_sq {
            self.inputs(model, x, o);
        }
        Ok(())
    }

    /// Adds to column `col` of `W` the generalized forces of the world wrench `(f, n)`
    /// (force, moment about point `p`) applied to body `k`.
    fn project(&mut self, model: &Model, k: usize, p: &Vector3<f64>, f: &Vector3<f64>, n: &Vector3<f64>, col: usize) {
        project_into(model, &self.data, k, p, f, n, &mut self.w, col);
    }

    fn inputs(&mut self, model: &Model, x: &[f64], omega_sq: &[f64]) {
        self.w_k.fill(0.0);
        let nq = self.nq;
        let mut s = 0;
        for (i, d) in model.drones.iter().enumerate() {
            let rot = &d.rotors;
            // Q_t Ω and Q_d Ω in F_d: thrust/roll/pitch for k_t, yaw for k_d.
            let (mut ft, mut mt, mut md) = (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
            for j in 0..4 {
                let w = omega_sq[4 * i + j];
                let p = rot.positions[j];
                ft[2] += w;
                mt[0] += p[1] * w;
                mt[1] -= p[0] * w;
                md[2] -= rot.params.spin[j] as f64 * w;
            }
            match &d.attachment {
                Attachment::Rigid { body, .. } => {
                    let Some((r_d, dpt)) = rotor_frame(model, &self.data, i) else {
                        continue;
                    };
                    let (f, n) = (r_d * ft, r_d * mt);
                    project_into(model, &self.data, *body, &dpt, &f, &n, &mut self.w_k, 2 * i);
                    let n = r_d * md;
                    project_into(
                        model,
                        &self.data,
                        *body,
                        &dpt,
                        &Vector3::zeros(),
                        &n,
                        &mut self.w_k,
                        2 * i + 1,
                    );
                }
                Attachment::Spherical { .. } => {
                    let (r_i, _, _) = drone_attitude(x, x, x, nq + 3 * s);
                    s += 1;
                    let o = body_point(&self.data, d.joint_body, &d.joint_point);
                    let f = r_i * ft;
                    project_into(
                        model,
                        &self.data,
                        d.joint_body,
                        &o,
                        &f,
                        &Vector3::zeros(),
                        &mut self.w_k,
                        2 * i,
                    );
                    if let Some(row0) = self.drone_row[i] {
                        for a in 0..3 {
                            self.w_k[(row0 + a, 2 * i)] = mt[a];
                            self.w_k[(row0 + a, 2 * i + 1)] = md[a];
                        }
                    }
                }
            }
        }
    }
}

/// `(R_i, ᶦω, ᶦω̇)` of the spherical drone whose Bryant angles start at `x[at]`.
fn drone_attitude(x: &[f64], xd: &[f64], xdd: &[f64], at: usize) -> (Matrix3<f64>, Vector3<f64>, Vector3<f64>) {
    let e = Vector3::new(x[at], x[at + 1], x[at + 2]);
    let ed = Vector3::new(xd[at], xd[at + 1], xd[at + 2]);
    let edd = Vector3::new(xdd[at], xdd[at + 1], xdd[at + 2]);
    let t = bryant_t(&e);
    let w = t * ed;
    let dw = bryant_t_dot(&e, &ed) * ed + t * edd;
    (bryant_xyz(&e), w, dw)
}

/// Generalized forces of the world wrench `(f, n)` (`n` about world point `p`) applied
/// to body `k`, added to column `col` of `out`: each movable ancestor `j` of `k`
/// (itself included) gets `z_jᵀ n + (z_j × (p − p_j))ᵀ f` (revolute) or `z_jᵀ f`
/// (prismatic).
fn project_into(
    model: &Model,
    data: &Data,
    k: usize,
    p: &Vector3<f64>,
    f: &Vector3<f64>,
    n: &Vector3<f64>,
    out: &mut DMatrix<f64>,
    col: usize,
) {
    for &j in model.chain(k) {
        let b = &model.bodies[j];
        let Some(row) = b.coordinate else { continue };
        let z: Vector3<f64> = data.rotations[j].column(2).into_owned();
        let v = match b.joint {
            JointKind::Revolute => z.dot(n) + z.cross(&(p - data.positions[j])).dot(f),
            JointKind::Prismatic => z.dot(f),
            JointKind::Fixed => 0.0,
        };
        out[(row, col)] += v;
    }
}

impl RobotRegressor {
    /// Stacks `W` at `n_samples` random states (seeded, reproducible): coordinates
    /// and Bryant angles uniform in `[−π, π]` (pitch `θ` of spherical drones in
    /// `[−1.3, 1.3]`, away from the representation singularity), rates in `[−2, 2]`,
    /// accelerations in `[−5, 5]`. Returns the `(n_samples·n_x) × n_χ` matrix
    /// (allocates) — the input of [`super::base::base_parameters`].
    pub fn stack_random(&mut self, model: &Model, n_samples: usize, seed: u64) -> Result<DMatrix<f64>, RegressorError> {
        let mut rng = super::rng::SplitMix64::new(seed);
        let nx = self.nx;
        let mut out = DMatrix::zeros(n_samples * nx, self.n_parameters());
        let (mut x, mut xd, mut xdd) = (vec![0.0; nx], vec![0.0; nx], vec![0.0; nx]);
        for s in 0..n_samples {
            for i in 0..nx {
                let pitch = i >= self.nq && (i - self.nq) % 3 == 1;
                x[i] = rng.symmetric(if pitch { 1.3 } else { core::f64::consts::PI });
                xd[i] = rng.symmetric(2.0);
                xdd[i] = rng.symmetric(5.0);
            }
            self.evaluate(model, &x, &xd, &xdd, None)?;
            out.view_mut((s * nx, 0), (nx, self.n_parameters())).copy_from(&self.w);
        }
        Ok(out)
    }
}

/// One sample of a robot's motion and rotor speeds for [`RobotRegressor::stack_observations`].
#[derive(Debug, Clone, Copy)]
pub struct RobotSample<'a> {
    /// `x = [q; η]`, length `n_x` (m, rad).
    pub x: &'a [f64],
    /// `ẋ`, length `n_x`.
    pub xd: &'a [f64],
    /// `ẍ`, length `n_x`.
    pub xdd: &'a [f64],
    /// Squared rotor speeds, 4 per drone (rad²/s²).
    pub omega_sq: &'a [f64],
}

impl RobotRegressor {
    /// Stacks the homogeneous identification model `[W  −W_k] [χ; k] = 0` over `samples`:
    /// the result has `n_χ + 2n` columns (the parameters, then [`Self::input_names`]) and
    /// `N·n_x` rows grouped by row of the model (rows `iN .. (i+1)N` are row `i` — the
    /// generalized force of coordinate `i` — of every sample, as E4.11 groups the
    /// directions); the block label of a row is its model row. Allocates. Split the known
    /// columns off with [`super::estimation::split_known`].
    pub fn stack_observations(
        &mut self,
        model: &Model,
        samples: &[RobotSample<'_>],
    ) -> Result<(DMatrix<f64>, Vec<usize>), RegressorError> {
        let n = samples.len();
        let (np, nk, nx) = (self.n_parameters(), 2 * self.n_drones, self.nx);
        let mut out = DMatrix::zeros(n * nx, np + nk);
        for (s, smp) in samples.iter().enumerate() {
            self.evaluate(model, smp.x, smp.xd, smp.xdd, Some(smp.omega_sq))?;
            for i in 0..nx {
                let row = i * n + s;
                for c in 0..np {
                    out[(row, c)] = self.w[(i, c)];
                }
                for c in 0..nk {
                    out[(row, np + c)] = -self.w_k[(i, c)];
                }
            }
        }
        let blocks = (0..n * nx).map(|r| r / n.max(1)).collect();
        Ok((out, blocks))
    }
}
