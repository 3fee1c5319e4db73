//! The three passes that build a [`Plant`](super::Plant) from a model (see the
//! [module documentation](super)): [`links`] (the multibody's links and where each
//! model body sits in them), [`mass_properties`] (their masses, centres of mass and
//! inertias, and the drones' rotor frames), [`rapier_bodies`] (rapier bodies, multibody
//! joints and the floor's contact spheres).

use super::{DroneLink, Link, LinkJoint, PlantError, PlantOptions, combine, mat_to_glam};
use crate::convert::{iso, rot, to_glam, to_pose};
use fpr_core::description::JointKind;
use fpr_core::model::{Attachment, InertiaSet, Model};
use nalgebra::{Isometry3, Matrix3, Translation3, Vector3};
use rapier3d::dynamics::{
    GenericJointBuilder, JointAxesMask, MultibodyJointHandle, MultibodyJointSet, RigidBodyBuilder, RigidBodyHandle,
    RigidBodySet,
};
use rapier3d::geometry::{ColliderBuilder, ColliderSet};
use rapier3d::math::{Pose, Vector};
use rapier3d::prelude::MassProperties;

/// The links of the multibody and where the model's bodies are in them (pass 1).
pub(super) struct Tree {
    /// The free-floating root: the first body with a mass.
    pub(super) root: usize,
    /// The six coordinates of the virtual chain that places the root.
    pub(super) root_chain: [usize; 6],
    /// Tree links (root first, parents first), then one per spherical drone.
    pub(super) links: Vec<Link>,
    /// Model body → (link, pose of the body's DHKK frame in the link's rapier frame).
    pub(super) body_map: Vec<Option<(usize, Isometry3<f64>)>>,
    /// Link of each spherical drone, by slot.
    pub(super) spherical_links: Vec<usize>,
    /// Number of tree links (those before the spherical drones' links).
    pub(super) n_tree_links: usize,
}

/// The rapier side of the plant (pass 3).
pub(super) struct Bodies {
    pub(super) bodies: RigidBodySet,
    pub(super) colliders: ColliderSet,
    pub(super) multibody_joints: MultibodyJointSet,
    pub(super) mb_handle: MultibodyJointHandle,
    /// Centres of the floor-contact spheres: (link, point in the link's rapier frame).
    pub(super) contacts: Vec<(usize, Vector3<f64>)>,
}

fn unsupported<T>(m: String) -> Result<T, PlantError> {
    Err(PlantError::Unsupported(m))
}

/// Pass 1: the root, the links and the body → link map (frames relative to each
/// link's first body); masses are left at zero.
pub(super) fn links(model: &Model) -> Result<Tree, PlantError> {
    let nb = model.bodies.len();
    let full = model.inertias(InertiaSet::Full);
    let Some(root) = (0..nb).find(|&k| full[k].mass > 0.0) else {
        return unsupported("no body has a mass".into());
    };
    // Strict ancestors of the root: the (massless) virtual chain, not built.
    let mut is_virtual = vec![false; nb];
    let mut a = model.bodies[root].parent;
    while let Some(p) = a {
        is_virtual[p] = true;
        a = model.bodies[p].parent;
    }
    let chain = model.chain(root);
    if chain.len() != 6 || chain.iter().any(|&b| model.bodies[b].coordinate.is_none()) {
        return unsupported(format!(
            "the root body {} must be placed by exactly 6 joint coordinates (has {})",
            model.bodies[root].name,
            chain.len()
        ));
    }
    let mut root_chain = [0usize; 6];
    for (i, &b) in chain.iter().enumerate() {
        root_chain[i] = model.bodies[b].coordinate.unwrap_or(0);
    }
    let root_coord = model.bodies[root].coordinate;

    let new_link = |joint, parent, attach| Link {
        handle: RigidBodyHandle::invalid(),
        parent,
        joint,
        attach,
        dof: 0,
        mass: 0.0,
        com: Vector3::zeros(),
        inertia: Matrix3::zeros(),
    };
    let mut links: Vec<Link> = Vec::new();
    let mut body_map: Vec<Option<(usize, Isometry3<f64>)>> = vec![None; nb];
    for k in 0..nb {
        if is_virtual[k] {
            continue;
        }
        let b = &model.bodies[k];
        if k == root {
            body_map[k] = Some((links.len(), Isometry3::identity()));
            links.push(new_link(LinkJoint::Free, None, None));
            continue;
        }
        let Some(p) = b.parent else {
            return unsupported(format!("body {} is a second body on the world", b.name));
        };
        let (rk, pk) = b.local_transform(0.0);
        let t_k = iso(&rk, &pk);
        if is_virtual[p] {
            // Beside the root on the virtual chain: only on the root's own joint axis.
            let rb = &model.bodies[root];
            let (rr, pr) = rb.local_transform(0.0);
            let zr = rr.column(2).into_owned();
            let coaxial = rb.parent == Some(p)
                && rb.joint == JointKind::Revolute
                && b.joint == JointKind::Revolute
                && (zr - rk.column(2)).norm() < 1e-12
                && (pk - pr).cross(&zr).norm() < 1e-12;
            if !coaxial {
                return unsupported(format!(
                    "body {} hangs from the virtual chain but not on the root's joint axis",
                    b.name
                ));
            }
            let (Some(c), Some(rc)) = (b.coordinate, root_coord) else {
                return unsupported(format!("body {} has no coordinate", b.name));
            };
            let attach = iso(&rr, &pr).inverse() * t_k;
            body_map[k] = Some((links.len(), Isometry3::identity()));
            links.push(new_link(
                LinkJoint::Revolute {
                    coordinate: c,
                    minus: Some(rc),
                },
                Some(0),
                Some((root, attach)),
            ));
            continue;
        }
        let Some((lp, iso_p)) = body_map[p] else {
            return unsupported(format!("body {}: its antecedent is not built", b.name));
        };
        let joint = match (b.joint, b.coordinate) {
            (JointKind::Fixed, _) => {
                body_map[k] = Some((lp, iso_p * t_k));
                continue;
            }
            (JointKind::Revolute, Some(c)) => LinkJoint::Revolute {
                coordinate: c,
                minus: None,
            },
            (JointKind::Prismatic, Some(c)) => LinkJoint::Prismatic { coordinate: c },
            _ => return unsupported(format!("body {} has no coordinate", b.name)),
        };
        body_map[k] = Some((links.len(), Isometry3::identity()));
        links.push(new_link(joint, Some(lp), Some((p, t_k))));
    }
    let n_tree_links = links.len();
    // Spherical drones.
    let mut spherical_links = Vec::new();
    for d in &model.drones {
        if let Attachment::Spherical { .. } = d.attachment {
            let Some((lp, _)) = body_map[d.joint_body] else {
                return unsupported(format!("drone {}: its body is not built", d.name));
            };
            let slot = spherical_links.len();
            spherical_links.push(links.len());
            links.push(new_link(
                LinkJoint::Spherical {
                    slot,
                    joint_body: d.joint_body,
                },
                Some(lp),
                Some((
                    d.joint_body,
                    Isometry3::translation(d.joint_point[0], d.joint_point[1], d.joint_point[2]),
                )),
            ));
        }
    }
    Ok(Tree {
        root,
        root_chain,
        links,
        body_map,
        spherical_links,
        n_tree_links,
    })
}

/// Pass 2: mass properties of the links; the root's rapier origin moves to its centre
/// of mass (`tree.body_map` follows). Returns the drones with their links and rotor frames.
pub(super) fn mass_properties(model: &Model, tree: &mut Tree) -> Result<Vec<DroneLink>, PlantError> {
    let nb = model.bodies.len();
    let full = model.inertias(InertiaSet::Full);
    let Tree {
        links,
        body_map,
        spherical_links,
        n_tree_links,
        ..
    } = tree;
    for (li, link) in links.iter_mut().enumerate().take(*n_tree_links) {
        let mut parts = Vec::new();
        for k in 0..nb {
            if let Some((l, o)) = &body_map[k]
                && *l == li
                && full[k].mass > 0.0
            {
                let r = rot(o);
                let c = o * nalgebra::Point3::from(full[k].ms / full[k].mass);
                parts.push((full[k].mass, c.coords, r * full[k].inertia_at_com() * r.transpose()));
            }
        }
        (link.mass, link.com, link.inertia) = combine(&parts);
    }
    let shift = Isometry3::from_parts(Translation3::from(-links[0].com), Default::default());
    links[0].com = Vector3::zeros();
    for entry in body_map.iter_mut().flatten() {
        if entry.0 == 0 {
            entry.1 = shift * entry.1;
        }
    }
    let mut drones = Vec::new();
    let mut slot = 0;
    for d in &model.drones {
        let (li, rotor_frame) = match &d.attachment {
            Attachment::Spherical { inertia } => {
                let li = spherical_links[slot];
                slot += 1;
                links[li].mass = d.mass;
                links[li].inertia = *inertia;
                (li, Isometry3::identity())
            }
            Attachment::Rigid {
                body, rotation, origin, ..
            } => {
                let Some((li, o)) = body_map[*body] else {
                    return unsupported(format!("drone {}: its body is not built", d.name));
                };
                (li, o * iso(rotation, origin))
            }
        };
        drones.push(DroneLink {
            link: li,
            rotor_frame,
            rotors: d.rotors.clone(),
            speeds: [0.0; 4],
            thrust_scale: 1.0,
            extra: (Vector3::zeros(), Vector3::zeros()),
        });
    }
    Ok(drones)
}

/// Pass 3: rapier bodies and multibody joints (parents first), the floor and its
/// contact spheres if `options.floor`; multibody damping zeroed, self-contacts off.
pub(super) fn rapier_bodies(
    tree: &mut Tree,
    drones: &[DroneLink],
    options: PlantOptions,
) -> Result<Bodies, PlantError> {
    let Tree { links, body_map, .. } = tree;
    let mut bodies = RigidBodySet::new();
    let mut colliders = ColliderSet::new();
    let mut multibody_joints = MultibodyJointSet::new();
    let mut mb_handle = None;
    let mut dof = 0;
    for li in 0..links.len() {
        let l = &links[li];
        let principal = MassProperties::with_inertia_matrix(to_glam(&l.com), l.mass, mat_to_glam(&l.inertia));
        let mprops = if l.mass > 0.0 {
            principal
        } else {
            MassProperties::default()
        };
        let rb = RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .additional_mass_properties(mprops)
            .build();
        let h = bodies.insert(rb);
        // Make the local mass properties effective now (rapier would do it at the first step).
        if let Some(rb) = bodies.get_mut(h) {
            rb.recompute_mass_properties_from_colliders(&colliders);
        }
        links[li].handle = h;
        links[li].dof = dof;
        let l = &links[li];
        dof += match l.joint {
            LinkJoint::Free => 6,
            LinkJoint::Revolute { .. } | LinkJoint::Prismatic { .. } => 1,
            LinkJoint::Spherical { .. } => 3,
        };
        let (Some(parent), Some((ab, at))) = (l.parent, l.attach) else {
            continue;
        };
        let Some((_, iso_ab)) = body_map[ab] else {
            return unsupported("joint on a body that is not built".into());
        };
        let frame1 = iso_ab * at;
        let locked = match l.joint {
            LinkJoint::Revolute { .. } => JointAxesMask::LIN_AXES | JointAxesMask::ANG_X | JointAxesMask::ANG_Y,
            LinkJoint::Prismatic { .. } => JointAxesMask::LIN_X | JointAxesMask::LIN_Y | JointAxesMask::ANG_AXES,
            LinkJoint::Spherical { .. } => JointAxesMask::LIN_AXES,
            LinkJoint::Free => unreachable!("the root has no parent"),
        };
        let joint = GenericJointBuilder::new(locked)
            .local_frame1(to_pose(&frame1))
            .local_frame2(Pose::IDENTITY)
            .contacts_enabled(false)
            .build();
        let handle = multibody_joints.insert(links[parent].handle, h, joint, true);
        if handle.is_none() {
            return unsupported("rapier refused a joint (loop)".into());
        }
        mb_handle = mb_handle.or(handle);
    }
    let Some(mb_handle) = mb_handle else {
        return unsupported("the robot has no joint".into());
    };
    let mut contacts = Vec::new();
    if let Some(f) = options.floor {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(f.height.is_finite() && ok(f.gear) && f.radius > 0.0 && f.radius.is_finite() && ok(f.friction)) {
            return unsupported(format!(
                "floor: height {}, gear {}, radius {}, friction {}: need a finite height, gear >= 0, radius > 0, friction >= 0",
                f.height, f.gear, f.radius, f.friction
            ));
        }
        let sphere = |at: Vector3<f64>| {
            ColliderBuilder::ball(f.radius)
                .translation(to_glam(&at))
                .density(0.0)
                .friction(f.friction)
                .restitution(0.0)
                .build()
        };
        for d in drones {
            let rf = &d.rotor_frame;
            for p in &d.rotors.positions {
                let at = rf * nalgebra::Point3::from(p - Vector3::z() * (f.gear - f.radius));
                contacts.push((d.link, at.coords));
            }
        }
        for (li, o) in body_map.iter().flatten() {
            contacts.push((*li, o.translation.vector));
        }
        for (li, at) in &contacts {
            colliders.insert_with_parent(sphere(*at), links[*li].handle, &mut bodies);
        }
        let half = 0.5;
        colliders.insert(
            ColliderBuilder::cuboid(1e3, 1e3, half)
                .translation(Vector::new(0.0, 0.0, f.height - half))
                .friction(f.friction)
                .restitution(0.0)
                .build(),
        );
    }
    if let Some((mb, _)) = multibody_joints.get_mut(mb_handle) {
        mb.damping_mut().fill(0.0);
        mb.set_self_contacts_enabled(false);
    }
    Ok(Bodies {
        bodies,
        colliders,
        multibody_joints,
        mb_handle,
        contacts,
    })
}
