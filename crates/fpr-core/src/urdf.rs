//! URDF export of a robot model ([`to_urdf`]): a file that ROS tools
//! (`check_urdf`, `robot_state_publisher`, RViz), Pinocchio and Foxglove load.
//!
//! ## What is written
//!
//! * **Links.** A massless root link [`ROOT_LINK`] (`world`, fpr's fixed frame `F_o`),
//!   then one link per body of the DHKK tree, named after the body, whose link frame
//!   *is* the body's DHKK frame `F_j`. A body with mass gets an `<inertial>`: its mass,
//!   its centre of mass `MS/m` and the inertia tensor *at the centre of mass* in the
//!   link axes (`I_G = I_O + m [c]×[c]×` from Khalil's standard parameters, which fpr
//!   keeps at the frame origin). Massless bodies (the virtual chain) have none.
//! * **Joints.** One per body, from its antecedent's link (or `world`) to its link:
//!   `<origin>` is the constant part `Rot(z,γ) Trans(z,b) Rot(x,α) Trans(x,d) Rot(z,θ)
//!   Trans(z,r)` of the DHKK transform and `<axis>` is `z` of the joint frame, so the
//!   URDF joint value *is* fpr's coordinate (revolute adds to `θ`, prismatic to `r`).
//!   A movable joint is named after the coordinate it moves (a ROS `JointState` with
//!   fpr's coordinate names drives it); a fixed DHKK joint is `<body>_fixed`.
//! * **Free root: named joints, not `floating`.** The robot files place the free body
//!   with a massless virtual chain of three prismatic and three revolute joints
//!   (T2.1: `x, y, z` and Bryant angles). It is exported as written: six named
//!   prismatic/revolute joints and five massless links (`V1`…`V5`). So the URDF's
//!   configuration and velocity vectors are fpr's `q`, `q̇`, component by component
//!   (matched by joint name), and the mass matrix and nonlinear effects Pinocchio
//!   computes from the file are fpr's `M(q)`, `c(q, q̇)`. A `floating` joint would
//!   parameterise the same motion with a position + quaternion and a body twist: a
//!   different `q` (7 numbers) and velocity (`v ≠ q̇`), hence a congruent but different
//!   mass matrix. (A floating-base user can still load the file with a free-flyer root
//!   joint on the first massive link and ignore the virtual chain.)
//! * **Spherical drones** (chapter 2: a drone on a spherical joint at its centre of
//!   mass `O_i`). URDF has no spherical joint; it becomes three revolute joints
//!   `<drone>_sph_x`, `<drone>_sph_y`, `<drone>_sph_z` about the successive moving axes
//!   `x, y, z`, with massless intermediate links `<drone>_sph1`, `<drone>_sph2`, then the
//!   drone link `<drone>` (frame `F_i`, mass and inertia at `O_i` from the file). The
//!   first joint's frame sits at `O_i` with the orientation the world frame has *at
//!   q = 0*, fixed on the leg: `R_i = ⁰R_leg(q) ⁰R_leg(0)ᵀ R_x(β₁) R_y(β₂) R_z(β₃)`. The
//!   angles `β` are *relative* to the leg — fpr's `η_i` are *absolute* Bryant angles
//!   (`R_i = R_x(φ_i) R_y(θ_i) R_z(ψ_i)`, E2.2). At `q = 0` they coincide; elsewhere
//!   `η = angles(⁰R_leg(q) ⁰R_leg(0)ᵀ R(β))` and the drone's body angular velocity
//!   is `T(η) η̇ = R_iᵀ ω_leg + T(β) β̇`: the URDF's mass matrix is `M' = Tᵀ M T` with
//!   `T = ∂(q, η)/∂(q, β)` and fpr's `M = blockdiag(M_t, T(η)ᵀ M_a)` (E2.17, E2.22),
//!   which the Python test checks against Pinocchio. (Absolute angles cannot be URDF
//!   joints: every joint turns about an axis fixed in its parent link, the leg.)
//! * **Rotor frames.** Every drone gets a fixed link `<drone>_rotors` at its rotor frame
//!   `F_d` (origin `D` at the centre of the rotor cross, `z_d` the thrust axis; for a
//!   spherical drone `F_d = F_i`), and fixed links `<drone>_rotor1` … `<drone>_rotor4` at
//!   the rotor centres (axes of `F_d`; numbering of §1.1.1).
//! * **Visuals** from [`crate::geometry::robot_geometry`] (the same geometry as the
//!   3D scene): cylinders for the segments (links, drone arms, rotor arms) in the frame
//!   they are fixed in, a thin disc per rotor. No collision elements.
//! * **Limits.** URDF requires `<limit>` on revolute and prismatic joints (a
//!   `continuous` joint would be a unit-complex pair in Pinocchio, not an angle). fpr's
//!   joints have no limits: revolute joints get `±π` ([`REVOLUTE_LIMIT`]), prismatic
//!   ones `±100 m` ([`PRISMATIC_LIMIT`]); `effort = 0` (passive joints, DHKK `μ = 0`: the
//!   drones' rotors actuate the robot), `velocity` [`VELOCITY_LIMIT`] (a placeholder).
//! * Gravity is not part of URDF: set it in the loading tool (`model.gravity` in
//!   Pinocchio) to fpr's `[0, 0, −g]`; a comment in the file gives `g`.
//!
//! ## Inertia checks
//! Every exported inertia must be physical: positive mass, `I_G` symmetric positive
//! definite and its principal moments satisfying the triangle inequality (no rigid
//! body has others; URDF consumers may refuse them — MuJoCo's compiler does). The
//! identified drone inertias of the thesis (T3.5, T4.5) violate the triangle
//! inequality (their yaw moment); the robot files replace that moment (documented in
//! their headers) and [`crate::Model::from_description`] refuses such data, so a
//! model loaded from a file always exports. A hand-built [`Model`] with non-physical
//! data is refused with an [`UrdfError::InvalidModel`] naming the body and the moments
//! — never exported silently, never "fixed".
//!
//! ## Example
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let (model, _file) = fpr_core::parse::load("../../robots/two_drones_sim.toml")?;
//! let xml = fpr_core::urdf::to_urdf(&model)?; // then write it to a .urdf file
//! assert!(xml.contains(r#"<joint name="phi1" type="revolute">"#)); // drone 1's joint (1)
//! assert!(xml.contains(r#"<link name="D1_rotors"/>"#) || xml.contains(r#"<link name="D1_rotors">"#));
//! # Ok(())
//! # }
//! ```
//!
//! Frames: URDF origins are `xyz` (m) and `rpy` (rad, `R = R_z(yaw) R_y(pitch)
//! R_x(roll)`) of the child frame in the parent link frame. Numbers are written with
//! the shortest decimal form that reads back to the same `f64`.

use crate::description::JointKind;
use crate::error::{ModelError, ModelErrorKind as K};
use crate::fmath::{atan2, sin_cos};
use crate::geometry::{GeometryFrame, robot_geometry};
use crate::model::{Attachment, Model, check_inertia};
use crate::spatial::BodyInertia;
use alloc::collections::BTreeSet;
use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;
use core::fmt::{self, Write};
use nalgebra::{Matrix3, Vector3};

/// Name of the root link (fpr's world frame `F_o`).
pub const ROOT_LINK: &str = "world";
/// Limits written on revolute joints, rad (`[−π, π]`; fpr's joints are unlimited).
pub const REVOLUTE_LIMIT: f64 = core::f64::consts::PI;
/// Limits written on prismatic joints, m (`[−100, 100]`; fpr's joints are unlimited).
pub const PRISMATIC_LIMIT: f64 = 100.0;
/// `velocity` attribute of every joint limit, rad/s or m/s (URDF requires one; fpr has none).
pub const VELOCITY_LIMIT: f64 = 1000.0;
/// Thickness of a rotor disc, m (drawing).
pub const ROTOR_DISC_THICKNESS: f64 = 0.005;

/// Why a model could not be exported.
#[derive(Debug, Clone, PartialEq)]
pub enum UrdfError {
    /// A value of the model cannot be written as a valid URDF: a non-finite number,
    /// a non-physical inertia (the field names the body or drone), an index out of
    /// range, a rotor frame that is not a rotation, or an empty name.
    InvalidModel(ModelError),
    /// Two links or two joints of the export would have the same name (a generated
    /// name such as `D1_rotors` or `D1_sph_x` clashes with a body or coordinate name).
    DuplicateName {
        /// `"link"` or `"joint"`.
        element: &'static str,
        /// The clashing name.
        name: String,
    },
}

impl fmt::Display for UrdfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidModel(e) => write!(f, "cannot export to URDF: {e}"),
            Self::DuplicateName { element, name } => write!(
                f,
                "cannot export to URDF: two {element}s would be named `{name}` (rename the body, drone or coordinate)"
            ),
        }
    }
}

impl core::error::Error for UrdfError {}

impl From<ModelError> for UrdfError {
    fn from(e: ModelError) -> Self {
        Self::InvalidModel(e)
    }
}

/// Names of the three revolute joints that stand for spherical drone `drone`'s joint
/// (about `x`, then the new `y`, then the new `z`).
pub fn spherical_joint_names(drone: &str) -> [String; 3] {
    [
        format!("{drone}_sph_x"),
        format!("{drone}_sph_y"),
        format!("{drone}_sph_z"),
    ]
}

/// Name of drone `drone`'s rotor-frame link (`F_d`).
pub fn rotor_frame_link(drone: &str) -> String {
    format!("{drone}_rotors")
}

/// Name of rotor `rotor` (`0..4`, rotor `rotor + 1` of §1.1.1) of drone `drone`.
pub fn rotor_link(drone: &str, rotor: usize) -> String {
    format!("{drone}_rotor{}", rotor + 1)
}

/// Writes `s` with the five XML special characters escaped (for attribute values).
fn escape(out: &mut String, s: &str) {
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
}

/// A number as the shortest decimal that reads back to the same `f64`.
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // `{:?}` is exact and switches to exponent form for very small or large values;
        // `-0.0` is written `0.0`.
        let x = if self.0 == 0.0 { 0.0 } else { self.0 };
        write!(f, "{x:?}")
    }
}

/// URDF `rpy` of a rotation: `[roll, pitch, yaw]` with `R = R_z(yaw) R_y(pitch) R_x(roll)`,
/// `pitch ∈ [−π/2, π/2]`. Accurate to rounding everywhere, gimbal lock included: the yaw
/// is taken first (0 at gimbal lock), then pitch and roll from `R_z(yaw)ᵀ R = R_y(pitch) R_x(roll)`, whose
/// entries used here do not vanish with `cos(pitch)`.
pub(crate) fn rpy(r: &Matrix3<f64>) -> [f64; 3] {
    // At gimbal lock (pitch = ±π/2) any yaw works: take 0 rather than the angle of rounding noise.
    let yaw = if r[(1, 0)].abs() + r[(0, 0)].abs() < 1e-15 {
        0.0
    } else {
        atan2(r[(1, 0)], r[(0, 0)])
    };
    let (sy, cy) = sin_cos(yaw);
    // M = R_z(yaw)ᵀ R = [[cp, sp sr, sp cr], [0, cr, −sr], [−sp, cp sr, cp cr]].
    let m00 = cy * r[(0, 0)] + sy * r[(1, 0)];
    let m20 = r[(2, 0)];
    let m11 = cy * r[(1, 1)] - sy * r[(0, 1)];
    let m12 = cy * r[(1, 2)] - sy * r[(0, 2)];
    let pitch = atan2(-m20, m00);
    let roll = atan2(-m12, m11);
    [roll, pitch, yaw]
}

/// A rotation whose `z` axis is the unit vector `u` (the orthonormal basis of Duff et
/// al., "Building an orthonormal basis, revisited", 2017: accurate for every `u`).
fn z_to(u: &Vector3<f64>) -> Matrix3<f64> {
    let sign = if u[2] >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (sign + u[2]);
    let b = u[0] * u[1] * a;
    let x = Vector3::new(1.0 + sign * u[0] * u[0] * a, sign * b, -sign * u[0]);
    let y = Vector3::new(b, sign + u[1] * u[1] * a, -u[1]);
    Matrix3::from_columns(&[x, y, *u])
}

/// The XML being built.
struct Writer {
    out: String,
    links: BTreeSet<String>,
    joints: BTreeSet<String>,
}

impl Writer {
    fn attr(&mut self, name: &str, value: &str) {
        self.out.push(' ');
        self.out.push_str(name);
        self.out.push_str("=\"");
        escape(&mut self.out, value);
        self.out.push('"');
    }

    fn origin(&mut self, indent: &str, r: &Matrix3<f64>, p: &Vector3<f64>) {
        let [a, b, c] = rpy(r);
        let _ = writeln!(
            self.out,
            "{indent}<origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>",
            Num(p[0]),
            Num(p[1]),
            Num(p[2]),
            Num(a),
            Num(b),
            Num(c)
        );
    }

    fn check_name(&mut self, element: &'static str, name: &str) -> Result<(), UrdfError> {
        if name.is_empty() {
            return Err(ModelError::new(
                format!("{element} name"),
                "\"\"",
                K::Invalid("a URDF name must not be empty"),
            )
            .into());
        }
        let set = if element == "link" {
            &mut self.links
        } else {
            &mut self.joints
        };
        if !set.insert(String::from(name)) {
            return Err(UrdfError::DuplicateName {
                element,
                name: String::from(name),
            });
        }
        Ok(())
    }

    /// `<link name=…>` with an optional inertial and visuals.
    fn link(&mut self, name: &str, inertial: Option<&Inertial>, visuals: &[Visual]) -> Result<(), UrdfError> {
        self.check_name("link", name)?;
        self.out.push_str("  <link");
        self.attr("name", name);
        if inertial.is_none() && visuals.is_empty() {
            self.out.push_str("/>\n");
            return Ok(());
        }
        self.out.push_str(">\n");
        if let Some(i) = inertial {
            let g = &i.inertia_com;
            self.out.push_str("    <inertial>\n");
            self.origin("      ", &Matrix3::identity(), &i.com);
            let _ = writeln!(self.out, "      <mass value=\"{}\"/>", Num(i.mass));
            let _ = writeln!(
                self.out,
                "      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>",
                Num(g[(0, 0)]),
                Num(g[(0, 1)]),
                Num(g[(0, 2)]),
                Num(g[(1, 1)]),
                Num(g[(1, 2)]),
                Num(g[(2, 2)])
            );
            self.out.push_str("    </inertial>\n");
        }
        for v in visuals {
            self.out.push_str("    <visual>\n");
            self.origin("      ", &v.rotation, &v.centre);
            let _ = writeln!(
                self.out,
                "      <geometry><cylinder radius=\"{}\" length=\"{}\"/></geometry>",
                Num(v.radius),
                Num(v.length)
            );
            let _ = writeln!(self.out, "      <material name=\"{}\"/>", v.material);
            self.out.push_str("    </visual>\n");
        }
        self.out.push_str("  </link>\n");
        Ok(())
    }

    /// `<joint>`; `axis_limit`: the axis (joint frame) and the limit for movable joints.
    fn joint(
        &mut self,
        name: &str,
        kind: JointKind,
        parent: &str,
        child: &str,
        r: &Matrix3<f64>,
        p: &Vector3<f64>,
        axis: [f64; 3],
    ) -> Result<(), UrdfError> {
        self.check_name("joint", name)?;
        let ty = match kind {
            JointKind::Revolute => "revolute",
            JointKind::Prismatic => "prismatic",
            JointKind::Fixed => "fixed",
        };
        self.out.push_str("  <joint");
        self.attr("name", name);
        self.attr("type", ty);
        self.out.push_str(">\n    <parent");
        self.attr("link", parent);
        self.out.push_str("/>\n    <child");
        self.attr("link", child);
        self.out.push_str("/>\n");
        self.origin("    ", r, p);
        let limit = match kind {
            JointKind::Revolute => Some(REVOLUTE_LIMIT),
            JointKind::Prismatic => Some(PRISMATIC_LIMIT),
            JointKind::Fixed => None,
        };
        if let Some(l) = limit {
            let _ = writeln!(
                self.out,
                "    <axis xyz=\"{} {} {}\"/>\n    <limit lower=\"{}\" upper=\"{}\" effort=\"0\" velocity=\"{}\"/>",
                Num(axis[0]),
                Num(axis[1]),
                Num(axis[2]),
                Num(-l),
                Num(l),
                Num(VELOCITY_LIMIT)
            );
        }
        self.out.push_str("  </joint>\n");
        Ok(())
    }
}

/// An `<inertial>`: mass (kg), centre of mass (m, link frame), inertia at the centre of
/// mass (kg·m², link axes).
struct Inertial {
    mass: f64,
    com: Vector3<f64>,
    inertia_com: Matrix3<f64>,
}

/// A cylinder visual: centre and axis orientation (`z` of `rotation` along the
/// cylinder) in the link frame.
struct Visual {
    centre: Vector3<f64>,
    rotation: Matrix3<f64>,
    radius: f64,
    length: f64,
    material: String,
}

/// Drawing colours: the mechanism, then one per drone (cycled), RGBA.
const MECHANISM_RGBA: [f64; 4] = [0.6, 0.6, 0.6, 1.0];
const DRONE_RGBA: [[f64; 4]; 4] = [
    [0.9, 0.2, 0.2, 1.0],
    [0.2, 0.4, 0.9, 1.0],
    [0.9, 0.6, 0.1, 1.0],
    [0.6, 0.2, 0.8, 1.0],
];

fn material(drone: Option<usize>) -> String {
    match drone {
        None => String::from("fpr_mechanism"),
        Some(i) => format!("fpr_drone{}", i % DRONE_RGBA.len() + 1),
    }
}

fn finite(field: &str, vs: &[f64]) -> Result<(), UrdfError> {
    match vs.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(ModelError::new(field, format!("{v}"), K::NonFinite).into()),
        None => Ok(()),
    }
}

/// The `<inertial>` of a body or drone, `None` if massless; refuses non-physical data.
/// `owner` is `body.<name>` or `drone.<name>`: errors name `<owner>.mass` or `<owner>.inertia`.
fn inertial(owner: &str, bi: &BodyInertia) -> Result<Option<Inertial>, UrdfError> {
    finite(&format!("{owner}.mass"), &[bi.mass])?;
    finite(&format!("{owner}.inertia"), bi.ms.as_slice())?;
    finite(&format!("{owner}.inertia"), bi.i_o.as_slice())?;
    check_inertia(owner, bi, true)?;
    if bi.mass == 0.0 {
        return Ok(None);
    }
    let g = bi.inertia_at_com();
    Ok(Some(Inertial {
        mass: bi.mass,
        com: bi.ms / bi.mass,
        inertia_com: (g + g.transpose()) * 0.5,
    }))
}

/// Checks that `r` is a rotation (orthonormal, determinant +1) to 1e-9.
fn rotation(field: &str, r: &Matrix3<f64>) -> Result<(), UrdfError> {
    finite(field, r.as_slice())?;
    let err = (r.transpose() * r - Matrix3::identity()).norm();
    if err > 1e-9 || r.determinant() < 0.0 {
        return Err(ModelError::new(field, format!("{r:?}"), K::Frame).into());
    }
    Ok(())
}

/// Exports `model` as a URDF document (see the module doc for the conventions):
/// links with inertials, joints named after fpr's coordinates, spherical drones as
/// three revolute joints, rotor frames as fixed links, cylinder visuals.
///
/// Errors (never a panic): [`UrdfError::InvalidModel`] names the field (e.g.
/// `body.D1.inertia`) of a non-finite number, a non-physical inertia, an index out of
/// range or a non-orthonormal rotor frame; [`UrdfError::DuplicateName`] a name clash.
pub fn to_urdf(model: &Model) -> Result<String, UrdfError> {
    let nb = model.bodies.len();
    let nq = model.nq();
    let n = model.drones.len();
    // Structure first: indices and numbers (a `Model` has public fields).
    for (k, b) in model.bodies.iter().enumerate() {
        let f = format!("body.{}", b.name);
        if let Some(p) = b.parent
            && p >= k
        {
            return Err(ModelError::new(
                format!("{f}.ant"),
                format!("{p}"),
                K::Invalid("antecedent index must be smaller than the body's (parents first)"),
            )
            .into());
        }
        match (b.joint, b.coordinate) {
            (JointKind::Fixed, _) => {}
            (_, Some(c)) if c < nq => {}
            (_, c) => return Err(ModelError::new(format!("{f}.q"), format!("{c:?}"), K::Coordinate).into()),
        }
        finite(&format!("{f}.dhkk"), &b.dhkk)?;
        finite(&format!("{f}.dhkk"), b.fixed_rotation.as_slice())?;
        finite(&format!("{f}.dhkk"), b.fixed_translation.as_slice())?;
        finite(&format!("{f}.dhkk"), b.constant_rotation.as_slice())?;
    }
    for d in &model.drones {
        let f = format!("drone.{}", d.name);
        if d.joint_body >= nb {
            return Err(ModelError::new(format!("{f}.body"), format!("{}", d.joint_body), K::MissingBody).into());
        }
        finite(&format!("{f}.point"), d.joint_point.as_slice())?;
        finite(&format!("{f}.rotors.d"), &[d.rotors.params.d])?;
        for p in &d.rotors.positions {
            finite(&format!("{f}.rotors"), p.as_slice())?;
        }
        if let Attachment::Rigid {
            body,
            rotation: r,
            origin,
            ..
        } = &d.attachment
        {
            if *body >= nb {
                return Err(ModelError::new(format!("{f}.body"), format!("{body}"), K::MissingBody).into());
            }
            finite(&format!("{f}.origin"), origin.as_slice())?;
            rotation(&format!("{f}.x_axis/z_axis"), r)?;
        }
    }
    // World rotations at q = 0 (spherical joint frames).
    let mut rot0: Vec<Matrix3<f64>> = Vec::with_capacity(nb);
    for b in &model.bodies {
        let (r, _) = b.local_transform(0.0);
        let ra = b.parent.map_or_else(Matrix3::identity, |p| rot0[p]);
        rot0.push(ra * r);
    }

    // Visuals per link, from the shared geometry.
    let geometry = robot_geometry(model);
    let mut body_visuals: Vec<Vec<Visual>> = (0..nb).map(|_| Vec::new()).collect();
    let mut rotor_visuals: Vec<Vec<Visual>> = (0..n).map(|_| Vec::new()).collect();
    for s in &geometry.segments {
        let axis = s.to - s.from;
        let len = axis.norm();
        let v = Visual {
            centre: (s.from + s.to) * 0.5,
            rotation: z_to(&(axis / len)),
            radius: s.kind.radius(),
            length: len,
            material: material(s.drone),
        };
        match s.frame {
            GeometryFrame::Body(k) if k < nb => body_visuals[k].push(v),
            GeometryFrame::Rotors(i) if i < n => rotor_visuals[i].push(v),
            _ => {}
        }
    }

    let mut w = Writer {
        out: String::new(),
        links: BTreeSet::new(),
        joints: BTreeSet::new(),
    };
    w.out.push_str("<?xml version=\"1.0\"?>\n");
    w.out.push_str(
        "<!-- Generated by fpr (fpr_core::urdf::to_urdf). Link frames are the bodies' DHKK frames;\n     \
         movable joints are named after fpr's coordinates. Gravity is not part of URDF:\n     ",
    );
    let _ = writeln!(w.out, "use [0, 0, -{}] m/s^2. -->", Num(-model.gravity[2]));
    w.out.push_str("<robot");
    w.attr("name", &model.name);
    w.out.push_str(">\n");
    let _ = writeln!(
        w.out,
        "  <material name=\"{}\"><color rgba=\"{} {} {} {}\"/></material>",
        material(None),
        MECHANISM_RGBA[0],
        MECHANISM_RGBA[1],
        MECHANISM_RGBA[2],
        MECHANISM_RGBA[3]
    );
    for (i, c) in DRONE_RGBA.iter().enumerate().take(n) {
        let _ = writeln!(
            w.out,
            "  <material name=\"{}\"><color rgba=\"{} {} {} {}\"/></material>",
            material(Some(i)),
            c[0],
            c[1],
            c[2],
            c[3]
        );
    }
    w.link(ROOT_LINK, None, &[])?;
    for (k, b) in model.bodies.iter().enumerate() {
        let inert = inertial(&format!("body.{}", b.name), &b.inertia)?;
        let visuals = core::mem::take(&mut body_visuals[k]);
        w.link(&b.name, inert.as_ref(), &visuals)?;
        let parent = b.parent.map_or(ROOT_LINK, |p| model.bodies[p].name.as_str());
        let (r, p) = b.local_transform(0.0);
        let name = match b.coordinate {
            Some(c) if b.joint != JointKind::Fixed => model.coordinates[c].clone(),
            _ => format!("{}_fixed", b.name),
        };
        w.joint(&name, b.joint, parent, &b.name, &r, &p, [0.0, 0.0, 1.0])?;
    }
    for (i, d) in model.drones.iter().enumerate() {
        let f = format!("drone.{}", d.name);
        let (rotor_parent, rr, rp) = match &d.attachment {
            Attachment::Spherical { inertia } => {
                let bi = BodyInertia {
                    mass: d.mass,
                    ms: Vector3::zeros(),
                    i_o: *inertia,
                };
                if !(d.mass > 0.0) {
                    return Err(ModelError::new(format!("{f}.mass"), format!("{}", d.mass), K::NonPositiveMass).into());
                }
                let inert = inertial(&f, &bi)?;
                let names = spherical_joint_names(&d.name);
                let links = [format!("{}_sph1", d.name), format!("{}_sph2", d.name), d.name.clone()];
                let leg = model.bodies[d.joint_body].name.as_str();
                let first = rot0[d.joint_body].transpose();
                let axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
                for j in 0..3 {
                    let inert_j = if j == 2 { inert.as_ref() } else { None };
                    w.link(&links[j], inert_j, &[])?;
                    let (parent, r, p) = if j == 0 {
                        (leg, first, d.joint_point)
                    } else {
                        (links[j - 1].as_str(), Matrix3::identity(), Vector3::zeros())
                    };
                    w.joint(&names[j], JointKind::Revolute, parent, &links[j], &r, &p, axes[j])?;
                }
                (d.name.clone(), Matrix3::identity(), Vector3::zeros())
            }
            Attachment::Rigid {
                body, rotation, origin, ..
            } => (model.bodies[*body].name.clone(), *rotation, *origin),
        };
        let frame = rotor_frame_link(&d.name);
        let visuals = core::mem::take(&mut rotor_visuals[i]);
        w.link(&frame, None, &visuals)?;
        w.joint(
            &format!("{frame}_fixed"),
            JointKind::Fixed,
            &rotor_parent,
            &frame,
            &rr,
            &rp,
            [0.0; 3],
        )?;
        for disc in geometry.rotors.iter().filter(|r| r.drone == i) {
            let name = rotor_link(&d.name, disc.rotor);
            let v = Visual {
                centre: Vector3::zeros(),
                rotation: Matrix3::identity(),
                radius: disc.radius,
                length: ROTOR_DISC_THICKNESS,
                material: material(Some(i)),
            };
            w.link(&name, None, core::slice::from_ref(&v))?;
            w.joint(
                &format!("{name}_fixed"),
                JointKind::Fixed,
                &frame,
                &name,
                &Matrix3::identity(),
                &disc.centre,
                [0.0; 3],
            )?;
        }
    }
    w.out.push_str("</robot>\n");
    Ok(w.out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::{rot_x, rot_y, rot_z};

    fn from_rpy(a: [f64; 3]) -> Matrix3<f64> {
        rot_z(a[2]) * rot_y(a[1]) * rot_x(a[0])
    }

    #[test]
    fn rpy_reads_back_everywhere_gimbal_lock_included() {
        let h = core::f64::consts::FRAC_PI_2;
        let mut cases: Vec<Matrix3<f64>> = Vec::new();
        // DHKK products of quarter turns (the robot files' frames), and near-singular pitches.
        for a in [-h, 0.0, h, 2.0 * h] {
            for t in [-h, 0.0, h, 1.0] {
                for g in [0.0, 2.0 * h / 3.0 * 2.0, -0.3] {
                    cases.push(rot_z(g) * rot_x(a) * rot_z(t));
                }
            }
        }
        for p in [h, -h, h - 1e-9, -h + 1e-7, h - 1e-4, 0.3] {
            for (r, y) in [(0.0, 0.0), (0.7, -2.0), (-3.0, 1.2)] {
                cases.push(from_rpy([r, p, y]));
            }
        }
        // Pseudo-random rotations.
        let mut s = 12345u64;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 7.0
        };
        for _ in 0..200 {
            cases.push(rot_z(next()) * rot_x(next()) * rot_y(next()));
        }
        for r in &cases {
            let a = rpy(r);
            assert!(a[1].abs() <= h + 1e-15);
            let err = (from_rpy(a) - r).norm();
            assert!(err < 2e-15, "{r} -> {a:?}: {err}");
        }
    }

    #[test]
    fn z_to_maps_z_onto_the_direction() {
        for u in [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.3, -0.4, 0.5).normalize(),
            Vector3::new(1e-13, 0.0, -1.0).normalize(),
        ] {
            let r = z_to(&u);
            assert!((r * Vector3::z() - u).norm() < 1e-15, "{u}");
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-15);
            assert!((r.determinant() - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn escape_writes_the_five_entities() {
        let mut s = String::new();
        escape(&mut s, "a<b>&\"c'");
        assert_eq!(s, "a&lt;b&gt;&amp;&quot;c&apos;");
    }
}
