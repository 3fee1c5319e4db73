//! The robot's drawable geometry, from its model alone: one list of segments and rotor
//! discs, each fixed in a body frame or a drone's rotor frame. Every renderer of the
//! robot (the URDF export's visuals, [`crate::urdf`]; the 3D scene of the logs) draws
//! these primitives, so they all show the same robot.
//!
//! What is drawn ([`robot_geometry`]):
//! * [`SegmentKind::Link`] — in each body's frame, from its origin (a point of its joint
//!   axis) to the joint origin of each child whose joint is revolute or fixed (a
//!   prismatic child's origin moves along the joint: no constant segment joins it);
//! * [`SegmentKind::DroneArm`] — to every drone attachment point: for a spherical drone,
//!   from the origin of its leg's frame to the joint point `O_i` (the drone's centre);
//!   for a rigid drone, in the frame of the body that carries its rotors, from the body
//!   origin to the drone's centre of mass and to the rotor-frame origin `D`;
//! * [`SegmentKind::RotorArm`] — in each rotor frame `F_d`, from `D` to each rotor centre;
//! * [`RotorDisc`] — one disc per rotor, in `F_d` (normal `z_d`).
//!
//! Segments shorter than [`MIN_SEGMENT_LENGTH`] (coincident origins, as along the
//! massless virtual chain of a free root) are left out. Lengths in m.

use crate::description::{BodyPart, JointKind};
use crate::model::{Attachment, Model};
use alloc::vec::Vec;
use nalgebra::Vector3;

/// Segments shorter than this are not drawn, m.
pub const MIN_SEGMENT_LENGTH: f64 = 1e-9;

/// Rotor disc radius as a fraction of the adjacent-rotor distance `d` (a drawing
/// choice: the robot files give no propeller size; `0.4 d` leaves `0.2 d` between
/// adjacent discs).
pub const ROTOR_DISC_RADIUS_RATIO: f64 = 0.4;

/// The frame a primitive is fixed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeometryFrame {
    /// The DHKK frame of body `k` (index in [`Model::bodies`]).
    Body(usize),
    /// The rotor frame `F_d` of drone `i` (index in [`Model::drones`]): origin `D` at the
    /// centre of the rotor cross, `z_d` the thrust axis. For a spherical drone it is the
    /// drone frame `F_i` at its centre `O_i` (where the model applies its thrust).
    Rotors(usize),
}

/// What a segment stands for (renderers choose thickness and colour from it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmentKind {
    /// A body of the tree, from its joint to a child's joint.
    Link,
    /// From a body's joint to a drone attachment point (spherical joint, drone centre
    /// of mass, rotor-frame origin).
    DroneArm,
    /// An arm of a drone's rotor cross, from `D` to a rotor centre.
    RotorArm,
}

impl SegmentKind {
    /// Suggested drawing radius, m (URDF cylinders; a scene may use twice it as line width).
    pub const fn radius(self) -> f64 {
        match self {
            Self::Link => 0.01,
            Self::DroneArm => 0.008,
            Self::RotorArm => 0.005,
        }
    }
}

/// A straight segment fixed in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Frame the end points are expressed (and fixed) in.
    pub frame: GeometryFrame,
    /// What it draws.
    pub kind: SegmentKind,
    /// The drone it is drawn with: segments fixed in the bodies of a rigid drone's chain
    /// or in a rotor frame; `None` for segments fixed in passive bodies (a spherical
    /// drone's leg included).
    pub drone: Option<usize>,
    /// First end point, m, in [`Segment::frame`].
    pub from: Vector3<f64>,
    /// Second end point, m, in [`Segment::frame`].
    pub to: Vector3<f64>,
}

impl Segment {
    /// Length, m.
    pub fn length(&self) -> f64 {
        (self.to - self.from).norm()
    }
}

/// A rotor drawn as a disc in its drone's rotor frame `F_d`, normal to `z_d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorDisc {
    /// Drone index.
    pub drone: usize,
    /// Rotor index `0..4` (rotor `j + 1` of the thesis's numbering, §1.1.1).
    pub rotor: usize,
    /// Rotor centre in `F_d`, m ([`crate::model::Rotors::positions`]).
    pub centre: Vector3<f64>,
    /// Disc radius, m (`ROTOR_DISC_RADIUS_RATIO · d`).
    pub radius: f64,
}

/// Everything drawn for one robot.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Geometry {
    /// Segments, bodies first (body order), then drone arms and rotor arms (drone order).
    pub segments: Vec<Segment>,
    /// Rotor discs, drone order then rotor order.
    pub rotors: Vec<RotorDisc>,
}

/// Which drone each body belongs to (the bodies of a rigid drone's chain), if any.
pub fn body_drones(model: &Model) -> Vec<Option<usize>> {
    let mut of = alloc::vec![None; model.bodies.len()];
    for (i, d) in model.drones.iter().enumerate() {
        if let Attachment::Rigid { body, .. } = d.attachment {
            // Walk up from the rotor body while the bodies are drone bodies.
            let mut k = body;
            while k < of.len() {
                of[k] = Some(i);
                match model.bodies[k].parent {
                    Some(p) if p < k && model.bodies[p].part == BodyPart::Drone => k = p,
                    _ => break,
                }
            }
        }
    }
    of
}

/// Appends a segment unless it is shorter than [`MIN_SEGMENT_LENGTH`].
fn push(
    g: &mut Geometry,
    frame: GeometryFrame,
    kind: SegmentKind,
    drone: Option<usize>,
    from: Vector3<f64>,
    to: Vector3<f64>,
) {
    let s = Segment {
        frame,
        kind,
        drone,
        from,
        to,
    };
    if s.length() >= MIN_SEGMENT_LENGTH {
        g.segments.push(s);
    }
}

/// The drawable geometry of `model` (see the module doc). Indices in the model that
/// are out of range are skipped (the URDF export checks them and reports an error).
pub fn robot_geometry(model: &Model) -> Geometry {
    let nb = model.bodies.len();
    let owner = body_drones(model);
    let mut g = Geometry::default();
    for k in 0..nb {
        for (j, child) in model.bodies.iter().enumerate() {
            if child.parent != Some(k) || j == k || child.joint == JointKind::Prismatic {
                continue;
            }
            let (_, p) = child.local_transform(0.0);
            push(
                &mut g,
                GeometryFrame::Body(k),
                SegmentKind::Link,
                owner[k],
                Vector3::zeros(),
                p,
            );
        }
    }
    for (i, d) in model.drones.iter().enumerate() {
        match &d.attachment {
            Attachment::Spherical { .. } => {
                if d.joint_body < nb {
                    push(
                        &mut g,
                        GeometryFrame::Body(d.joint_body),
                        SegmentKind::DroneArm,
                        owner[d.joint_body],
                        Vector3::zeros(),
                        d.joint_point,
                    );
                }
            }
            Attachment::Rigid { body, origin, .. } => {
                if *body < nb {
                    let bi = &model.bodies[*body].inertia;
                    let frame = GeometryFrame::Body(*body);
                    if bi.mass > 0.0 {
                        push(
                            &mut g,
                            frame,
                            SegmentKind::DroneArm,
                            Some(i),
                            Vector3::zeros(),
                            bi.ms / bi.mass,
                        );
                    }
                    push(&mut g, frame, SegmentKind::DroneArm, Some(i), Vector3::zeros(), *origin);
                }
            }
        }
        for p in &d.rotors.positions {
            push(
                &mut g,
                GeometryFrame::Rotors(i),
                SegmentKind::RotorArm,
                Some(i),
                Vector3::zeros(),
                *p,
            );
        }
        for (j, p) in d.rotors.positions.iter().enumerate() {
            g.rotors.push(RotorDisc {
                drone: i,
                rotor: j,
                centre: *p,
                radius: ROTOR_DISC_RADIUS_RATIO * d.rotors.params.d,
            });
        }
    }
    g
}
