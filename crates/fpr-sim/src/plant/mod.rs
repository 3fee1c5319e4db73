//! The simulated robot: a rapier3d (f64) reduced-coordinate **multibody** built from an
//! [`fpr_core::Model`], independent of fpr-core's own dynamics (CRBA/RNEA).
//!
//! # How the model becomes a multibody
//! (built in three passes, `plant/build.rs`)
//! * The first body of the DHKK tree with a mass (platform `P` of the three-drone robot,
//!   arm `B1` of the two-drone robots) is the **free-floating root**. The massless
//!   virtual chain placing it (T2.1: 3 prismatic + 3 revolute joints, its own joint
//!   included) is *not* built: the six root coordinates are recovered from the root's
//!   pose by Newton iterations on the model's forward kinematics (seeded with the
//!   previous reading, so angles stay continuous).
//! * Every other body is a link: revolute joints (free axis = the DHKK `z_k`) and
//!   prismatic joints with their joint frame at the model's `q_k = 0`, so rapier's joint
//!   coordinate *is* the model coordinate (same sign, no offset). A body hanging from the
//!   virtual chain beside the root (drone `D1` of the two-drone robot, on the same axis
//!   as `B1`) becomes a revolute link of the root with coordinate `q_k − q_root`.
//!   Fixed joints merge the body into its parent. Massless intermediate bodies (the
//!   pivot body `D2` before `D2p`) are links with zero mass.
//! * Drones attached by a spherical joint at their centre of mass `O_i` are links with a
//!   three-axis spherical joint, their frame being the drone frame `F_i` (= rotor frame).
//!   Rigid drones are the tree bodies the model names; their rotor frame `F_d` is fixed on
//!   them.
//! * Mass properties come from the model's Khalil parameters (`m`, `MS`, inertia at the
//!   joint): centre of mass `MS/m`, inertia moved to it (rapier diagonalises it). The
//!   root's rapier frame has its origin at the root's centre of mass (rapier integrates a
//!   free root's translation with the centre-of-mass velocity), other links use the
//!   DHKK frame itself.
//! * All multibody damping is zeroed (rapier's default puts 0.1 on every angular DoF),
//!   sleeping is disabled, contacts between links are off.
//!
//! # Floor
//! With [`PlantOptions::floor`] the plant gets a horizontal floor (a static box whose top
//! face is at [`Floor::height`]) and massless contact spheres on the robot: under each
//! rotor of every drone, its landing gear (sphere of radius [`Floor::radius`] whose
//! bottom is [`Floor::gear`] below the rotor plane along `−z_d`), and one at the origin
//! of every built body's DHKK frame (the joints of the mechanism). Contacts are rapier's
//! (Coulomb friction [`Floor::friction`], no restitution); the spheres do not touch each
//! other (self-contacts off). Without a floor nothing collides.
//!
//! # Forces
//! Per drone, [`Plant::set_rotor_speeds`] holds `ω_1..ω_4` (rad/s): rotor `j` at `D_j`
//! (the model's [`Rotors::positions`] in `F_d`) pushes `k_t ω_j²` along `z_d` and feels the
//! drag moment `−s_j k_d ω_j² z_d` (`s_j` its spin, E1.2). The resultant force and the
//! moment about the drone body's centre of mass are applied as external forces, computed
//! from the pose at the start of each step and held during it. Speeds are applied as
//! given (no saturation: limits belong to the actuator model or the controller).
//!
//! With a floor and [`Floor::ground_effect_radius`] `R`, each rotor's thrust is scaled by
//! Cheeseman and Bennett's ground-effect factor (1955, the classical hover model, from
//! the image of the rotor in the ground): `T/T_∞ = 1 / (1 − (R / 4h)²)`, with `h` the
//! height of the rotor's centre above the floor (the vertical distance, tilt ignored). The
//! model diverges at `h = R/4` and is not meant below about `h = R/2`, where it gives
//! 4/3: `h` is held at `R/2` below that. At `h = 2R` it gives +1.6 %, at `4R` +0.4 %.
//!
//! # Integration
//! rapier's multibody integrator is semi-implicit Euler with a semi-implicit Coriolis
//! term in its mass matrix (rapier 0.36 `Multibody`; measured against Pinocchio's ABA
//! with RK4 on the two-drone tree: first order in dt): accelerations agree with
//! `M⁻¹(τ − c)` to O(dt). [`PlantOptions::substeps`] splits each step (rapier's
//! `num_solver_iterations`).

use crate::convert::{iso, rot, to_glam, to_iso, to_na, to_pose};
use fpr_core::Data;
use fpr_core::kinematics::{forward_kinematics, point_jacobian, update};
use fpr_core::model::{Attachment, Model, Rotors};
use fpr_core::rotation::{bryant_t, bryant_xyz, bryant_xyz_angles};
use nalgebra::{DMatrix, Isometry3, Matrix3, Matrix6, Rotation3, Vector3, Vector6};
use rapier3d::dynamics::{
    CCDSolver, ImpulseJointSet, IntegrationParameters, IslandManager, MultibodyJointHandle, MultibodyJointSet,
    RigidBodyHandle, RigidBodySet, SoftBodySet,
};
use rapier3d::geometry::{BroadPhaseBvh, ColliderSet, NarrowPhase};
use rapier3d::math::Vector;
use rapier3d::pipeline::PhysicsPipeline;
use std::f64::consts::TAU;
use std::fmt;

mod build;

/// Options of a [`Plant`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantOptions {
    /// Apply the model's gravity (default `true`).
    pub gravity: bool,
    /// Substeps per [`Plant::step`] (rapier's `num_solver_iterations`, default 1).
    pub substeps: usize,
    /// A floor to take off from and land on (default none; module documentation).
    pub floor: Option<Floor>,
}

/// The floor and the robot's contact spheres (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    /// Height of the floor's surface in `F_o`, m.
    pub height: f64,
    /// Landing-gear length: from the rotor plane (rotor-frame origin level) down to the
    /// bottom of the gear along `−z_d`, m.
    pub gear: f64,
    /// Radius of every contact sphere, m.
    pub radius: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Ground effect on the rotors (module documentation, "Forces"): the rotor radius
    /// `R`, m; `None`: none (the default).
    pub ground_effect_radius: Option<f64>,
}

impl Default for Floor {
    /// Floor at `z = 0`, 5 cm gear, 1 cm spheres, friction 0.8.
    fn default() -> Self {
        Self {
            height: 0.0,
            gear: 0.05,
            radius: 0.01,
            friction: 0.8,
            ground_effect_radius: None,
        }
    }
}

impl Default for PlantOptions {
    fn default() -> Self {
        Self {
            gravity: true,
            substeps: 1,
            floor: None,
        }
    }
}

/// Why a plant could not be built or driven.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantError {
    /// The model's tree has a shape the plant does not build (the message says why).
    Unsupported(String),
    /// An argument has the wrong length.
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Unsupported(m) => write!(f, "unsupported robot for the plant: {m}"),
            Self::Dimension { what, expected, got } => write!(f, "{what}: expected length {expected}, got {got}"),
        }
    }
}

impl std::error::Error for PlantError {}

/// Why [`Plant::set_body_push`] refused a push.
#[derive(Debug, Clone, PartialEq)]
pub struct PushError {
    /// The model body index given.
    pub body: usize,
    /// What is wrong.
    pub why: &'static str,
}

impl fmt::Display for PushError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "push on body {}: {}", self.body, self.why)
    }
}

impl std::error::Error for PushError {}

fn check(what: &'static str, expected: usize, got: usize) -> Result<(), PlantError> {
    if expected == got {
        Ok(())
    } else {
        Err(PlantError::Dimension { what, expected, got })
    }
}

/// The robot's state read from rapier, in fpr-core's conventions.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlantState {
    /// Simulated time since construction (or the last [`Plant::set_state`]), s.
    pub time: f64,
    /// Generalized coordinates `q` in the order of the robot file's `coordinates`.
    pub q: Vec<f64>,
    /// `q̇`.
    pub qd: Vec<f64>,
    /// Bryant angles `η_i = [φ_i, θ_i, ψ_i]` of the spherical drones (`R_i = R_x R_y R_z`,
    /// E2.2), 3 per spherical drone in drone order; `φ`, `ψ` unwrapped continuously.
    pub eta: Vec<f64>,
    /// `η̇` (from the drone's body angular velocity `ⁱω = T(η) η̇`, E2.20).
    pub eta_dot: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum LinkJoint {
    /// The free-floating root.
    Free,
    /// Revolute about the joint frame's `z`: coordinate `q[coordinate] − q[minus]`.
    Revolute { coordinate: usize, minus: Option<usize> },
    /// Prismatic along the joint frame's `z`.
    Prismatic { coordinate: usize },
    /// Spherical drone number `slot` (among spherical drones) on tree body `joint_body`.
    Spherical { slot: usize, joint_body: usize },
}

#[derive(Debug, Clone)]
struct Link {
    handle: RigidBodyHandle,
    parent: Option<usize>,
    joint: LinkJoint,
    /// Joint frame (rapier `local_frame1`) given as (model body, frame in that body's DHKK frame).
    attach: Option<(usize, Isometry3<f64>)>,
    /// First generalized-velocity index of the link's joint in the multibody.
    dof: usize,
    mass: f64,
    /// Centre of mass in the link's rapier frame, m.
    com: Vector3<f64>,
    /// Inertia at the centre of mass, axes of the link's rapier frame, kg·m².
    inertia: Matrix3<f64>,
}

#[derive(Debug, Clone)]
struct DroneLink {
    link: usize,
    /// Rotor frame `F_d` in the link's rapier frame.
    rotor_frame: Isometry3<f64>,
    rotors: Rotors,
    speeds: [f64; 4],
    /// True thrust coefficient over the model's (battery drift, identification error).
    thrust_scale: f64,
    /// Extra external force and moment (world frame, at the link's centre of mass).
    extra: (Vector3<f64>, Vector3<f64>),
}

/// The simulated robot (see the [module documentation](self)).
pub struct Plant {
    model: Model,
    data: Data,
    options: PlantOptions,
    links: Vec<Link>,
    /// Model body → (link, pose of the body's DHKK frame in the link's rapier frame).
    body_map: Vec<Option<(usize, Isometry3<f64>)>>,
    drones: Vec<DroneLink>,
    /// Link of each spherical drone, by slot.
    spherical_links: Vec<usize>,
    root: usize,
    root_chain: [usize; 6],
    jac: DMatrix<f64>,
    state: PlantState,
    /// Pose error left by the last root-coordinate Newton solve.
    readout_error: f64,
    mb_handle: MultibodyJointHandle,
    /// External push: (model body, point in its DHKK frame, world force), see [`Plant::set_body_push`].
    push: Option<(usize, Vector3<f64>, Vector3<f64>)>,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    /// Centres of the floor-contact spheres: (link, point in the link's rapier frame).
    contacts: Vec<(usize, Vector3<f64>)>,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    ccd: CCDSolver,
    soft_bodies: SoftBodySet,
    pipeline: PhysicsPipeline,
    params: IntegrationParameters,
}

impl fmt::Debug for Plant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Plant")
            .field("robot", &self.model.name)
            .field("links", &self.links.len())
            .field("time", &self.state.time)
            .finish_non_exhaustive()
    }
}

/// Mass, centre of mass and inertia at it of a set of parts `(m, c, I_G)` in one frame.
fn combine(parts: &[(f64, Vector3<f64>, Matrix3<f64>)]) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let m: f64 = parts.iter().map(|p| p.0).sum();
    if m <= 0.0 {
        return (0.0, Vector3::zeros(), Matrix3::zeros());
    }
    let c = parts.iter().map(|p| p.1 * p.0).sum::<Vector3<f64>>() / m;
    let mut i = Matrix3::zeros();
    for (mk, ck, ik) in parts {
        let d = ck - c;
        i += ik + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * *mk;
    }
    (m, c, i)
}

/// `x` shifted by a multiple of 2π to be nearest to `reference`.
fn unwrap_near(x: f64, reference: f64) -> f64 {
    x + TAU * ((reference - x) / TAU).round()
}

/// Cheeseman and Bennett's ground-effect factor `1 / (1 − (R / 4h)²)` at height `h` (m)
/// above the ground for a rotor of radius `radius` (m), `h` held at `R/2` below it.
pub fn ground_effect_factor(radius: f64, h: f64) -> f64 {
    let r = radius / (4.0 * h.max(0.5 * radius));
    1.0 / (1.0 - r * r)
}

/// Rotor force (world) and moment about `com` (world) of one quadrotor; `ground`: the
/// floor's height and the rotor radius (m) of the ground effect.
fn rotor_wrench(
    rotors: &Rotors,
    thrust_scale: f64,
    speeds: &[f64; 4],
    frame: &Isometry3<f64>,
    com: &Vector3<f64>,
    ground: Option<(f64, f64)>,
) -> (Vector3<f64>, Vector3<f64>) {
    let r = rot(frame);
    let z = r.column(2).into_owned();
    let d = frame.translation.vector;
    let (mut force, mut torque) = (Vector3::zeros(), Vector3::zeros());
    for j in 0..4 {
        let w2 = speeds[j] * speeds[j];
        let at = d + r * rotors.positions[j];
        let ge = ground.map_or(1.0, |(floor, radius)| ground_effect_factor(radius, at[2] - floor));
        let f = z * (rotors.params.k_t * thrust_scale * w2 * ge);
        force += f;
        torque += (at - com).cross(&f) - z * (rotors.params.spin[j] as f64 * rotors.params.k_d * w2);
    }
    (force, torque)
}

/// Newton iterations on the root chain's six coordinates so that the model's root frame
/// reaches `target`. `q` is the seed and the result. Returns the final error norm.
fn solve_root(
    model: &Model,
    data: &mut Data,
    jac: &mut DMatrix<f64>,
    q: &mut [f64],
    root: usize,
    chain: &[usize; 6],
    target: &Isometry3<f64>,
) -> f64 {
    let rt = rot(target);
    let pt = target.translation.vector;
    let mut err = f64::INFINITY;
    for _ in 0..50 {
        let _ = forward_kinematics(model, data, q);
        let r = data.rotations[root];
        let p = data.positions[root];
        let ep = pt - p;
        // Small-angle error vector from the antisymmetric part of R_t Rᵀ (exact zero at R = R_t).
        let e = rt * r.transpose();
        let er = Vector3::new(e[(2, 1)] - e[(1, 2)], e[(0, 2)] - e[(2, 0)], e[(1, 0)] - e[(0, 1)]) * 0.5;
        let ev = Vector6::new(ep[0], ep[1], ep[2], er[0], er[1], er[2]);
        err = ev.norm();
        if err < 1e-15 {
            break;
        }
        point_jacobian(model, data, root, &p, jac);
        let mut j6 = Matrix6::zeros();
        for (col, &c) in chain.iter().enumerate() {
            for row in 0..6 {
                j6[(row, col)] = jac[(row, c)];
            }
        }
        let Some(dx) = j6.lu().solve(&ev) else { break };
        let big = dx.amax();
        let scale = if big > 0.5 { 0.5 / big } else { 1.0 };
        for (col, &c) in chain.iter().enumerate() {
            q[c] += dx[col] * scale;
        }
        if big < 1e-15 {
            break;
        }
    }
    let _ = forward_kinematics(model, data, q);
    err
}

impl Plant {
    /// Builds the plant of `model` at state `(q0, q̇0)` with spherical-drone attitudes
    /// `(η0, η̇0)` (Bryant angles and rates, 3 per spherical drone; empty for robots
    /// without spherical drones), default options.
    pub fn new(model: &Model, q0: &[f64], qd0: &[f64], eta0: &[f64], eta_dot0: &[f64]) -> Result<Self, PlantError> {
        Self::with_options(model, q0, qd0, eta0, eta_dot0, PlantOptions::default())
    }

    /// [`Plant::new`] with options.
    pub fn with_options(
        model: &Model,
        q0: &[f64],
        qd0: &[f64],
        eta0: &[f64],
        eta_dot0: &[f64],
        options: PlantOptions,
    ) -> Result<Self, PlantError> {
        // The three passes of `build.rs`: links, their mass properties, rapier's bodies.
        let mut tree = build::links(model)?;
        let drones = build::mass_properties(model, &mut tree)?;
        let build::Bodies {
            bodies,
            colliders,
            multibody_joints,
            mb_handle,
            contacts,
        } = build::rapier_bodies(&mut tree, &drones, options)?;
        let build::Tree {
            root,
            root_chain,
            links,
            body_map,
            spherical_links,
            ..
        } = tree;
        let params = IntegrationParameters {
            dt: 1e-3,
            num_solver_iterations: options.substeps.max(1),
            ..IntegrationParameters::default()
        };
        let nq = model.nq();
        let mut plant = Self {
            model: model.clone(),
            data: Data::new(model),
            options,
            links,
            body_map,
            drones,
            spherical_links,
            root,
            root_chain,
            jac: DMatrix::zeros(6, nq),
            state: PlantState::default(),
            readout_error: 0.0,
            mb_handle,
            push: None,
            bodies,
            colliders,
            contacts,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints,
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            ccd: CCDSolver::new(),
            soft_bodies: SoftBodySet::new(),
            pipeline: PhysicsPipeline::new(),
            params,
        };
        plant.set_state(q0, qd0, eta0, eta_dot0)?;
        Ok(plant)
    }

    /// The model the plant was built from.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The options.
    pub fn options(&self) -> PlantOptions {
        self.options
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.state.time
    }

    /// Number of rapier bodies (links of the multibody).
    pub fn n_links(&self) -> usize {
        self.links.len()
    }

    /// Number of degrees of freedom of the multibody (6 for the free root + joints).
    pub fn ndofs(&self) -> usize {
        self.multibody_joints
            .get(self.mb_handle)
            .map_or(0, |(mb, _)| mb.ndofs())
    }

    /// Puts the robot at state `(q, q̇)`, spherical drones at `(η, η̇)`; resets the time to 0.
    pub fn set_state(&mut self, q: &[f64], qd: &[f64], eta: &[f64], eta_dot: &[f64]) -> Result<(), PlantError> {
        let nq = self.model.nq();
        let ns = 3 * self.spherical_links.len();
        check("q", nq, q.len())?;
        check("qd", nq, qd.len())?;
        check("eta", ns, eta.len())?;
        check("eta_dot", ns, eta_dot.len())?;
        let _ = update(&self.model, &mut self.data, q, qd);
        let d = &self.data;
        let (_, iso_root) = self.body_map[self.root].unwrap_or((0, Isometry3::identity()));
        let root_model = iso(&d.rotations[self.root], &d.positions[self.root]);
        let root_pose = root_model * iso_root.inverse();
        let com_world = root_pose.translation.vector;
        let w_root = d.omega[self.root];
        let v_com = d.velocity[self.root] + w_root.cross(&(com_world - d.positions[self.root]));
        let Some((mb, _)) = self.multibody_joints.get_mut(self.mb_handle) else {
            return Err(PlantError::Unsupported("multibody vanished".into()));
        };
        let ndofs = mb.ndofs();
        let mut disp = vec![0.0; ndofs];
        let mut vel = vec![0.0; ndofs];
        for (li, link) in self.links.iter().enumerate() {
            let Some(l) = mb.link(li) else { continue };
            let coords = l.joint().coords();
            match link.joint {
                LinkJoint::Free => {
                    vel[..3].copy_from_slice(v_com.as_slice());
                    vel[3..6].copy_from_slice(w_root.as_slice());
                }
                LinkJoint::Revolute { coordinate, minus } => {
                    let (mq, mqd) = minus.map_or((0.0, 0.0), |m| (q[m], qd[m]));
                    disp[link.dof] = q[coordinate] - mq - coords[5];
                    vel[link.dof] = qd[coordinate] - mqd;
                }
                LinkJoint::Prismatic { coordinate } => {
                    disp[link.dof] = q[coordinate] - coords[2];
                    vel[link.dof] = qd[coordinate];
                }
                LinkJoint::Spherical { slot, joint_body } => {
                    let e = Vector3::new(eta[3 * slot], eta[3 * slot + 1], eta[3 * slot + 2]);
                    let ed = Vector3::new(eta_dot[3 * slot], eta_dot[3 * slot + 1], eta_dot[3 * slot + 2]);
                    let r_i = bryant_xyz(&e);
                    let r_b = d.rotations[joint_body];
                    let target = r_b.transpose() * r_i;
                    let current = to_na_rot(l.joint().joint_rot());
                    let delta = log_rotation(&(target * current.transpose()));
                    disp[link.dof..link.dof + 3].copy_from_slice(delta.as_slice());
                    let w_i = r_i * (bryant_t(&e) * ed);
                    let rel = r_b.transpose() * (w_i - d.omega[joint_body]);
                    vel[link.dof..link.dof + 3].copy_from_slice(rel.as_slice());
                }
            }
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().copy_from_slice(&vel);
        if let Some(rb) = self.bodies.get_mut(self.links[0].handle) {
            rb.set_position(to_pose(&root_pose), true);
        }
        mb.forward_kinematics(&self.bodies, true);
        mb.update_rigid_bodies(&mut self.bodies, true);
        self.state = PlantState {
            time: 0.0,
            q: q.to_vec(),
            qd: qd.to_vec(),
            eta: eta.to_vec(),
            eta_dot: eta_dot.to_vec(),
        };
        // Read back from rapier (poses, joint coordinates, velocities), seeded with the input.
        self.read_state();
        Ok(())
    }

    /// Sets the four rotor speeds (rad/s) of drone `i`, held until changed.
    pub fn set_rotor_speeds(&mut self, i: usize, speeds: [f64; 4]) {
        self.drones[i].speeds = speeds;
    }

    /// Sets the true thrust coefficient of drone `i`'s rotors as a multiple of the
    /// model's `k_t` (default 1; battery discharge makes it drift below 1). The drag
    /// moment coefficient `k_d` is not scaled.
    pub fn set_thrust_scale(&mut self, i: usize, scale: f64) {
        self.drones[i].thrust_scale = scale;
    }

    /// Current rotor speeds of drone `i`, rad/s.
    pub fn rotor_speeds(&self, i: usize) -> [f64; 4] {
        self.drones[i].speeds
    }

    /// Sets an extra external force and moment (world frame, N and N·m, at the centre of
    /// mass of drone `i`'s body) added to the rotor wrench, held until changed — for
    /// aerodynamic drag or disturbances.
    pub fn set_drone_external_wrench(&mut self, i: usize, force: Vector3<f64>, torque: Vector3<f64>) {
        self.drones[i].extra = (force, torque);
    }

    /// Pushes model body `body` with world force `force` (N) applied at `point` (m, in the
    /// body's DHKK frame), held until changed or cleared by [`Plant::clear_body_push`] —
    /// an external push on any body of the robot, passive or drone (issue 17 §1). One
    /// push at a time. Refused for an unknown body, a body the plant does not build (the
    /// massless virtual chain) or a non-finite input.
    pub fn set_body_push(&mut self, body: usize, point: Vector3<f64>, force: Vector3<f64>) -> Result<(), PushError> {
        if body >= self.body_map.len() {
            return Err(PushError {
                body,
                why: "no such body in the model",
            });
        }
        if self.body_map[body].is_none() {
            return Err(PushError {
                body,
                why: "the plant does not build this body (virtual chain)",
            });
        }
        if !point.iter().chain(force.iter()).all(|x| x.is_finite()) {
            return Err(PushError {
                body,
                why: "the point or the force holds NaN or an infinity",
            });
        }
        self.push = Some((body, point, force));
        Ok(())
    }

    /// Removes the push of [`Plant::set_body_push`].
    pub fn clear_body_push(&mut self) {
        self.push = None;
    }

    /// The push of [`Plant::set_body_push`] as (model body, point in its DHKK frame, m,
    /// world force, N), if any.
    pub fn body_push(&self) -> Option<(usize, Vector3<f64>, Vector3<f64>)> {
        self.push
    }

    /// Rotor force (world) and moment about the drone body's centre of mass (world) that
    /// the current rotor speeds of drone `i` produce at the current pose.
    pub fn rotor_wrench(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        let d = &self.drones[i];
        let pose = self.link_pose(d.link);
        let com = pose * nalgebra::Point3::from(self.links[d.link].com);
        let ground = self
            .options
            .floor
            .and_then(|f| f.ground_effect_radius.map(|r| (f.height, r)));
        rotor_wrench(
            &d.rotors,
            d.thrust_scale,
            &d.speeds,
            &(pose * d.rotor_frame),
            &com.coords,
            ground,
        )
    }

    /// Advances the simulation by `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        for i in 0..self.drones.len() {
            let (mut f, mut t) = self.rotor_wrench(i);
            f += self.drones[i].extra.0;
            t += self.drones[i].extra.1;
            if let Some(rb) = self.bodies.get_mut(self.links[self.drones[i].link].handle) {
                rb.reset_forces(false);
                rb.reset_torques(false);
                rb.add_force(to_glam(&f), true);
                rb.add_torque(to_glam(&t), true);
            }
        }
        // User forces persist in rapier: clear the links without a drone, then add the push.
        for li in 0..self.links.len() {
            if self.drones.iter().all(|d| d.link != li)
                && let Some(rb) = self.bodies.get_mut(self.links[li].handle)
            {
                rb.reset_forces(false);
                rb.reset_torques(false);
            }
        }
        if let Some((body, point, force)) = self.push
            && let Some((li, o)) = self.body_map[body]
        {
            let at = (self.link_pose(li) * o * nalgebra::Point3::from(point)).coords;
            let com = self.link_com(li);
            if let Some(rb) = self.bodies.get_mut(self.links[li].handle) {
                rb.add_force(to_glam(&force), true);
                rb.add_torque(to_glam(&(at - com).cross(&force)), true);
            }
        }
        self.params.dt = dt;
        let gravity = if self.options.gravity {
            to_glam(&self.model.gravity)
        } else {
            Vector::ZERO
        };
        self.pipeline.step(
            gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
        self.state.time += dt;
        // Read every step: the Newton solve of the root coordinates is seeded with the
        // previous reading (about 1 µs), which keeps angles continuous.
        self.read_state();
    }

    /// Height of the lowest contact sphere's bottom above the floor, m (negative:
    /// penetration); `None` without a floor.
    pub fn floor_clearance(&self) -> Option<f64> {
        let f = self.options.floor?;
        let low = self
            .contacts
            .iter()
            .map(|(li, at)| (self.link_pose(*li) * nalgebra::Point3::from(*at)).z - f.radius)
            .fold(f64::INFINITY, f64::min);
        Some(low - f.height)
    }

    /// Like [`Plant::floor_clearance`] over the mechanism's joint spheres only (the
    /// landing gear left out: the rotor-frame spheres, four per drone, come first in the
    /// contact list), m; `None` without a floor. Near zero means the mechanism itself
    /// touches the floor: a crash, not a landing on the gear.
    pub fn mechanism_floor_clearance(&self) -> Option<f64> {
        let f = self.options.floor?;
        let gear = (4 * self.drones.len()).min(self.contacts.len());
        let low = self.contacts[gear..]
            .iter()
            .map(|(li, at)| (self.link_pose(*li) * nalgebra::Point3::from(*at)).z - f.radius)
            .fold(f64::INFINITY, f64::min);
        Some(low - f.height)
    }

    /// The state read from rapier after the last step (see [`PlantState`]).
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// Pose error (m and rad, combined norm) left by the Newton solve that recovered the
    /// root's coordinates at the last step: about 1e-15 normally, large only near a
    /// representation singularity of the root's angles (e.g. `θ = ±π/2`).
    pub fn readout_error(&self) -> f64 {
        self.readout_error
    }

    /// Velocity of the centre of mass and angular velocity (world) of drone `i`'s body.
    pub fn drone_twist(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        let li = self.drones[i].link;
        let Some((mb, _)) = self.multibody_joints.get(self.mb_handle) else {
            return (Vector3::zeros(), Vector3::zeros());
        };
        let t = mb.body_jacobian(li) * mb.generalized_velocity();
        (Vector3::new(t[0], t[1], t[2]), Vector3::new(t[3], t[4], t[5]))
    }

    /// World centre of mass of drone `i`'s body, m.
    pub fn drone_center_of_mass(&self, i: usize) -> Vector3<f64> {
        self.link_com(self.drones[i].link)
    }

    fn read_state(&mut self) {
        let Some((mb, _)) = self.multibody_joints.get(self.mb_handle) else {
            return;
        };
        let gv = mb.generalized_velocity();
        let (_, iso_root) = self.body_map[self.root].unwrap_or((0, Isometry3::identity()));
        let root_pose = to_iso(self.bodies[self.links[0].handle].position());
        let target = root_pose * iso_root;
        let st = &mut self.state;
        self.readout_error = solve_root(
            &self.model,
            &mut self.data,
            &mut self.jac,
            &mut st.q,
            self.root,
            &self.root_chain,
            &target,
        );
        // Root-chain rates from the root twist at the model root origin.
        let v_com = Vector3::new(gv[0], gv[1], gv[2]);
        let w = Vector3::new(gv[3], gv[4], gv[5]);
        let p_o = target.translation.vector;
        let v_o = v_com + w.cross(&(p_o - root_pose.translation.vector));
        point_jacobian(&self.model, &self.data, self.root, &p_o, &mut self.jac);
        let mut j6 = Matrix6::zeros();
        for (col, &c) in self.root_chain.iter().enumerate() {
            for row in 0..6 {
                j6[(row, col)] = self.jac[(row, c)];
            }
        }
        let twist = Vector6::new(v_o[0], v_o[1], v_o[2], w[0], w[1], w[2]);
        if let Some(r) = j6.lu().solve(&twist) {
            for (col, &c) in self.root_chain.iter().enumerate() {
                st.qd[c] = r[col];
            }
        }
        for (li, link) in self.links.iter().enumerate() {
            let Some(l) = mb.link(li) else { continue };
            let coords = l.joint().coords();
            match link.joint {
                LinkJoint::Free => {}
                LinkJoint::Revolute { coordinate, minus } => {
                    let (mq, mqd) = minus.map_or((0.0, 0.0), |m| (st.q[m], st.qd[m]));
                    st.q[coordinate] = coords[5] + mq;
                    st.qd[coordinate] = gv[link.dof] + mqd;
                }
                LinkJoint::Prismatic { coordinate } => {
                    st.q[coordinate] = coords[2];
                    st.qd[coordinate] = gv[link.dof];
                }
                LinkJoint::Spherical { slot, .. } => {
                    let r_i = rot(&to_iso(self.bodies[link.handle].position()));
                    let mut e = bryant_xyz_angles(&r_i);
                    e[0] = unwrap_near(e[0], st.eta[3 * slot]);
                    e[2] = unwrap_near(e[2], st.eta[3 * slot + 2]);
                    let tw = mb.body_jacobian(li) * gv;
                    let w_i = Vector3::new(tw[3], tw[4], tw[5]);
                    let body = r_i.transpose() * w_i;
                    let ed = bryant_t(&e).lu().solve(&body).unwrap_or_default();
                    st.eta[3 * slot..3 * slot + 3].copy_from_slice(e.as_slice());
                    st.eta_dot[3 * slot..3 * slot + 3].copy_from_slice(ed.as_slice());
                }
            }
        }
    }

    fn link_pose(&self, li: usize) -> Isometry3<f64> {
        to_iso(self.bodies[self.links[li].handle].position())
    }

    /// World pose of the DHKK frame of model body `body` (`None` for the virtual chain,
    /// which is not built).
    pub fn body_pose(&self, body: usize) -> Option<Isometry3<f64>> {
        let (li, o) = self.body_map.get(body).copied().flatten()?;
        Some(self.link_pose(li) * o)
    }

    /// World pose of drone `i`'s body: the drone frame `F_i` for a spherical drone, the
    /// DHKK frame of its tree body for a rigid one.
    pub fn drone_pose(&self, i: usize) -> Isometry3<f64> {
        let d = &self.drones[i];
        match self.model.drones[i].attachment {
            Attachment::Rigid { body, .. } => self.body_pose(body).unwrap_or_else(|| self.link_pose(d.link)),
            Attachment::Spherical { .. } => self.link_pose(d.link),
        }
    }

    /// World pose of drone `i`'s rotor frame `F_d` (origin `D`, `z_d` the thrust axis).
    pub fn rotor_frame(&self, i: usize) -> Isometry3<f64> {
        let d = &self.drones[i];
        self.link_pose(d.link) * d.rotor_frame
    }

    /// World positions of drone `i`'s four rotor centres `D_1..D_4`.
    pub fn rotor_positions(&self, i: usize) -> [Vector3<f64>; 4] {
        let f = self.rotor_frame(i);
        let p = &self.drones[i].rotors.positions;
        core::array::from_fn(|j| (f * nalgebra::Point3::from(p[j])).coords)
    }

    /// Velocity of the centre of mass and angular velocity (world) of every link, from
    /// rapier's body Jacobians and generalized velocities.
    pub fn link_twists(&self) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let Some((mb, _)) = self.multibody_joints.get(self.mb_handle) else {
            return Vec::new();
        };
        let gv = mb.generalized_velocity();
        (0..self.links.len())
            .map(|li| {
                let t = mb.body_jacobian(li) * gv;
                (Vector3::new(t[0], t[1], t[2]), Vector3::new(t[3], t[4], t[5]))
            })
            .collect()
    }

    /// Kinetic energy of all links, J (rapier's velocities; mass properties as built).
    pub fn kinetic_energy(&self) -> f64 {
        let tw = self.link_twists();
        self.links
            .iter()
            .enumerate()
            .map(|(li, l)| {
                let r = rot(&self.link_pose(li));
                let (v, w) = tw[li];
                0.5 * l.mass * v.norm_squared() + 0.5 * w.dot(&(r * l.inertia * r.transpose() * w))
            })
            .sum()
    }

    /// Potential energy of gravity `−m g·c` summed over links, J.
    pub fn potential_energy(&self) -> f64 {
        (0..self.links.len())
            .map(|li| -self.links[li].mass * self.model.gravity.dot(&self.link_com(li)))
            .sum()
    }

    fn link_com(&self, li: usize) -> Vector3<f64> {
        (self.link_pose(li) * nalgebra::Point3::from(self.links[li].com)).coords
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.links.iter().map(|l| l.mass).sum()
    }

    /// Centre of mass of the whole robot (world), m.
    pub fn center_of_mass(&self) -> Vector3<f64> {
        let m = self.total_mass();
        (0..self.links.len())
            .map(|li| self.link_com(li) * self.links[li].mass)
            .sum::<Vector3<f64>>()
            / m
    }

    /// Linear momentum `Σ m v_G` (world), kg·m/s.
    pub fn linear_momentum(&self) -> Vector3<f64> {
        let tw = self.link_twists();
        self.links.iter().enumerate().map(|(li, l)| tw[li].0 * l.mass).sum()
    }

    /// Angular momentum about the world origin `Σ (I_G ω + c × m v_G)`, kg·m²/s.
    pub fn angular_momentum(&self) -> Vector3<f64> {
        let tw = self.link_twists();
        (0..self.links.len())
            .map(|li| {
                let l = &self.links[li];
                let r = rot(&self.link_pose(li));
                let (v, w) = tw[li];
                r * l.inertia * r.transpose() * w + self.link_com(li).cross(&(v * l.mass))
            })
            .sum()
    }
}

/// Rotation vector (axis × angle) of a rotation matrix, accurate at small angles.
fn log_rotation(r: &Matrix3<f64>) -> Vector3<f64> {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let (w, v) = (q.scalar(), q.vector().into_owned());
    let (w, v) = if w < 0.0 { (-w, -v) } else { (w, v) };
    let s = v.norm();
    if s < 1e-300 {
        return Vector3::zeros();
    }
    v * (2.0 * s.atan2(w) / s)
}

fn mat_to_glam(m: &Matrix3<f64>) -> rapier3d::math::Matrix {
    rapier3d::math::Matrix::from_cols(
        to_glam(&m.column(0).into_owned()),
        to_glam(&m.column(1).into_owned()),
        to_glam(&m.column(2).into_owned()),
    )
}

fn to_na_rot(q: rapier3d::math::Rotation) -> Matrix3<f64> {
    let m = rapier3d::math::Matrix::from_quat(q);
    Matrix3::from_columns(&[to_na(m.x_axis), to_na(m.y_axis), to_na(m.z_axis)])
}
