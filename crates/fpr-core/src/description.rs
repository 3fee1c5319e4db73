//! Plain-data description of a robot, as written in `robots/*.toml`
//! (see [`crate::parse`] for the file format). [`crate::Model::from_description`]
//! validates it and precomputes everything the algorithms need.

use alloc::string::String;
use alloc::vec::Vec;

/// Kind of the joint between a body and its antecedent (DHKK `σ`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Revolute (`σ = 0`): the coordinate adds to `θ`.
    Revolute,
    /// Prismatic (`σ = 1`): the coordinate adds to `r`.
    Prismatic,
    /// Rigid connection (`σ = 2`): no coordinate.
    Fixed,
}

/// Whether a body belongs to the passive architecture or to a drone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyPart {
    /// Part of the passive architecture (platform, legs, arms, virtual bodies).
    Passive,
    /// Part of a drone rigidly or through a joint chain carried by the tree
    /// (excluded from `M_p`, `c_p`; lumped at its joint in `M_t`, `c_t`).
    Drone,
}

/// Khalil's standard inertial parameters of a body, in its DHKK frame, at the
/// frame origin (T3.5 / T4.5 convention).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InertialParameters {
    /// Mass `m`, kg.
    pub mass: f64,
    /// First moments `[MX, MY, MZ] = m·OG`, kg·m, in the body frame.
    pub first_moment: [f64; 3],
    /// Inertia about the frame origin `[XX, YY, ZZ, XY, XZ, YZ]`, kg·m², in the body
    /// frame (products are the matrix entries: `I = [[XX, XY, XZ], [XY, YY, YZ], [XZ, YZ, ZZ]]`).
    pub inertia: [f64; 6],
}

impl InertialParameters {
    /// Parameters from a mass, a centre of mass `com` (m, body frame) and the inertia
    /// at the centre of mass `[XX, YY, ZZ, XY, XZ, YZ]` (kg·m², axes of the body frame),
    /// moved to the frame origin with Huygens–Steiner (E1.14 of annex A).
    pub fn from_com(mass: f64, com: [f64; 3], inertia_com: [f64; 6]) -> Self {
        let [x, y, z] = com;
        let [xx, yy, zz, xy, xz, yz] = inertia_com;
        Self {
            mass,
            first_moment: [mass * x, mass * y, mass * z],
            inertia: [
                xx + mass * (y * y + z * z),
                yy + mass * (x * x + z * z),
                zz + mass * (x * x + y * y),
                xy - mass * x * y,
                xz - mass * x * z,
                yz - mass * y * z,
            ],
        }
    }
}

/// One body of the DHKK tree: `ᵃⁿᵗT_j = Rot(z,γ) Trans(z,b) Rot(x,α) Trans(x,d) Rot(z,θ) Trans(z,r)`.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyDescription {
    /// Unique name.
    pub name: String,
    /// Antecedent body, or `world` for the fixed frame `F_o`.
    pub ant: String,
    /// Joint kind (DHKK `σ`).
    pub joint: JointKind,
    /// Name of the generalized coordinate moved by the joint (`None` iff fixed).
    pub coordinate: Option<String>,
    /// Whether the joint is actuated (DHKK `μ`; always 0 for a flying parallel robot,
    /// kept for completeness).
    pub actuated: bool,
    /// DHKK `γ`, rad.
    pub gamma: f64,
    /// DHKK `b`, m.
    pub b: f64,
    /// DHKK `α`, rad.
    pub alpha: f64,
    /// DHKK `d`, m.
    pub d: f64,
    /// DHKK `θ` (constant part; the coordinate adds to it for revolute joints), rad.
    pub theta: f64,
    /// DHKK `r` (constant part; the coordinate adds to it for prismatic joints), m.
    pub r: f64,
    /// Inertial parameters (all zero for virtual bodies).
    pub inertia: InertialParameters,
    /// Passive architecture or drone.
    pub part: BodyPart,
}

/// How a drone is attached to the tree.
#[derive(Debug, Clone, PartialEq)]
pub enum AttachmentDescription {
    /// Spherical joint at the drone's centre of mass `O_i` (chapter 2): the drone is
    /// not a body of the tree; its orientation `η_i` (Bryant angles) is free.
    Spherical {
        /// Body carrying the joint (the last body of the leg).
        body: String,
        /// `O_i` in that body's frame, m.
        point: [f64; 3],
        /// Drone mass, kg.
        mass: f64,
        /// Drone inertia at its centre of mass in its frame `F_i`, `[XX, YY, ZZ, XY, XZ, YZ]`, kg·m².
        inertia: [f64; 6],
    },
    /// The drone is a body of the tree (its inertia is the body's); the rotors act
    /// in the rotor frame `F_d` fixed on that body (§3.2 two-drone robot).
    Rigid {
        /// The tree body that carries the rotors (must be a [`BodyPart::Drone`] body).
        body: String,
        /// Origin `D` of the rotor frame (centre of the rotor cross) in the body frame, m.
        origin: [f64; 3],
        /// Axis `x_d` of the rotor frame expressed in the body frame (unit).
        x_axis: [f64; 3],
        /// Axis `z_d` (thrust direction) of the rotor frame expressed in the body frame (unit).
        z_axis: [f64; 3],
    },
}

/// Rotor set of a quadrotor in the thesis's layout (§1.1.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorsDescription {
    /// Thrust coefficient `k_t`, N·s²/rad² (thrust `k_t ω²`).
    pub k_t: f64,
    /// Drag-moment coefficient `k_d`, N·m·s²/rad² (moment `k_d ω²`).
    pub k_d: f64,
    /// Distance `d` between the axes of two adjacent rotors (D1–D3 in the thesis), m.
    pub d: f64,
    /// Spin of rotors 1..4 about `z_d`: `+1` direct (counter-clockwise), `−1` opposite.
    /// A rotor spinning in the direct sense feels a drag moment `−k_d ω² z_d` (E1.2).
    pub spin: [i8; 4],
    /// Minimum rotor speed, rad/s.
    pub speed_min: f64,
    /// Maximum rotor speed, rad/s.
    pub speed_max: f64,
}

/// One drone (actuator) of the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneDescription {
    /// Unique name.
    pub name: String,
    /// How it is attached.
    pub attachment: AttachmentDescription,
    /// Its rotors.
    pub rotors: RotorsDescription,
}

/// The passive-architecture model used by the cascade controller
/// (E2.17, or its planar restriction E3.29–E3.37).
#[derive(Debug, Clone, PartialEq)]
pub struct PassiveModelDescription {
    /// Coordinates forming `q_p`, in order (a subset of the robot's coordinates; the
    /// others are frozen at their current value). Empty: all coordinates of passive bodies.
    pub coordinates: Vec<String>,
    /// World axes along which the drone forces act (`x`, `y`, `z`); empty: all three.
    /// `["y", "z"]` gives the vertical-plane model of §3.2.4.
    pub force_axes: Vec<String>,
}

/// A drone-orientation coordinate of the full model as a linear combination of
/// generalized coordinates (rows of `Ψ`, E3.44).
#[derive(Debug, Clone, PartialEq)]
pub struct AttitudeCoordinateDescription {
    /// Name (e.g. `phi2`).
    pub name: String,
    /// `(coordinate, coefficient)` pairs.
    pub terms: Vec<(String, f64)>,
}

/// A whole robot.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotDescription {
    /// Robot name.
    pub name: String,
    /// Gravity magnitude `g`, m/s² (gravity is `[0, 0, −g]`).
    pub gravity: f64,
    /// Generalized coordinates `q`, in order.
    pub coordinates: Vec<String>,
    /// DHKK bodies (any order; antecedents are resolved by name).
    pub bodies: Vec<BodyDescription>,
    /// Drones.
    pub drones: Vec<DroneDescription>,
    /// Passive model used by the controller.
    pub passive: PassiveModelDescription,
    /// Orientation coordinates `q_a` of the full model (§3.2.4); empty if unused.
    pub attitude: Vec<AttitudeCoordinateDescription>,
}
