//! URDF export (`fpr_core::urdf`) of every robot file: a `check_urdf`-style validity
//! check of the XML read back by an independent parser (roxmltree), the exported
//! masses and inertias, and the URDF's own forward kinematics (composed here from the
//! `<origin>`/`<axis>` elements) against fpr's kinematics. The dynamics against
//! Pinocchio are in `crates/fpr-py/tests/test_urdf.py`.

mod common;
use common::{Rng, robot};
use fpr_core::dynamics::mass_matrix;
use fpr_core::error::ModelErrorKind;
use fpr_core::full_model::rotor_frame;
use fpr_core::geometry::{GeometryFrame, SegmentKind, robot_geometry};
use fpr_core::kinematics::{body_point, forward_kinematics};
use fpr_core::model::{Attachment, InertiaSet};
use fpr_core::rotation::{bryant_xyz, rot_x, rot_y, rot_z};
use fpr_core::urdf::{UrdfError, rotor_frame_link, rotor_link, spherical_joint_names, to_urdf};
use fpr_core::{Data, Model};
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use std::collections::{BTreeMap, BTreeSet};

const ROBOTS: [&str; 4] = [
    "three_drones",
    "two_drones_sim",
    "two_drones_prototype",
    "two_drones_nopivot",
];

#[derive(Debug, Clone)]
struct Inertial {
    mass: f64,
    com: Vector3<f64>,
    com_rot: Matrix3<f64>,
    inertia: Matrix3<f64>,
}

#[derive(Debug, Clone)]
struct Link {
    inertial: Option<Inertial>,
    /// Cylinder visuals: (centre, axis rotation, radius, length).
    visuals: Vec<(Vector3<f64>, Matrix3<f64>, f64, f64)>,
}

#[derive(Debug, Clone)]
struct Joint {
    ty: String,
    parent: String,
    child: String,
    rot: Matrix3<f64>,
    xyz: Vector3<f64>,
    axis: Vector3<f64>,
}

struct Urdf {
    name: String,
    links: BTreeMap<String, Link>,
    joints: BTreeMap<String, Joint>,
    /// Joint names in document order.
    order: Vec<String>,
}

fn nums(s: &str, n: usize, what: &str) -> Vec<f64> {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(|x| {
            x.parse::<f64>()
                .unwrap_or_else(|_| panic!("{what}: `{x}` is not a number"))
        })
        .collect();
    assert_eq!(v.len(), n, "{what}: `{s}`");
    assert!(v.iter().all(|x| x.is_finite()), "{what}: `{s}`");
    v
}

fn from_rpy(v: &[f64]) -> Matrix3<f64> {
    rot_z(v[2]) * rot_y(v[1]) * rot_x(v[0])
}

fn origin(node: roxmltree::Node, what: &str) -> (Matrix3<f64>, Vector3<f64>) {
    match node.children().find(|c| c.has_tag_name("origin")) {
        None => (Matrix3::identity(), Vector3::zeros()),
        Some(o) => {
            let xyz = nums(o.attribute("xyz").unwrap_or("0 0 0"), 3, what);
            let rpy = nums(o.attribute("rpy").unwrap_or("0 0 0"), 3, what);
            (from_rpy(&rpy), Vector3::new(xyz[0], xyz[1], xyz[2]))
        }
    }
}

fn attr_f(node: roxmltree::Node, a: &str, what: &str) -> f64 {
    nums(node.attribute(a).unwrap_or_else(|| panic!("{what}: no `{a}`")), 1, what)[0]
}

/// Parses the document and checks its structure the way `check_urdf` does: a `<robot>`
/// root with a name, unique link and joint names, every joint with one existing parent
/// and child, no link with two parents, exactly one root link, no cycle.
fn parse(xml: &str) -> Urdf {
    let doc = roxmltree::Document::parse(xml).unwrap_or_else(|e| panic!("not well-formed XML: {e}"));
    let robot = doc.root_element();
    assert_eq!(robot.tag_name().name(), "robot");
    let name = robot.attribute("name").expect("robot name").to_owned();
    let mut links = BTreeMap::new();
    let mut joints = BTreeMap::new();
    let mut order = Vec::new();
    let mut materials = BTreeSet::new();
    for node in robot.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "material" => {
                let m = node.attribute("name").expect("material name");
                assert!(materials.insert(m.to_owned()), "material {m} twice");
                let c = node.children().find(|c| c.has_tag_name("color")).expect("color");
                let rgba = nums(c.attribute("rgba").unwrap(), 4, m);
                assert!(rgba.iter().all(|x| (0.0..=1.0).contains(x)));
            }
            "link" => {
                let lname = node.attribute("name").expect("link name").to_owned();
                assert!(!lname.is_empty());
                let inertial = node.children().find(|c| c.has_tag_name("inertial")).map(|i| {
                    let (com_rot, com) = origin(i, &lname);
                    let m = i.children().find(|c| c.has_tag_name("mass")).expect("mass");
                    let t = i.children().find(|c| c.has_tag_name("inertia")).expect("inertia");
                    let g = |a: &str| attr_f(t, a, &lname);
                    let (xy, xz, yz) = (g("ixy"), g("ixz"), g("iyz"));
                    Inertial {
                        mass: attr_f(m, "value", &lname),
                        com,
                        com_rot,
                        inertia: Matrix3::new(g("ixx"), xy, xz, xy, g("iyy"), yz, xz, yz, g("izz")),
                    }
                });
                let mut visuals = Vec::new();
                for v in node.children().filter(|c| c.has_tag_name("visual")) {
                    let (r, p) = origin(v, &lname);
                    let geom = v.children().find(|c| c.has_tag_name("geometry")).expect("geometry");
                    let cyl = geom.children().find(|c| c.has_tag_name("cylinder")).expect("cylinder");
                    let mat = v.children().find(|c| c.has_tag_name("material")).expect("material");
                    assert!(
                        materials.contains(mat.attribute("name").unwrap()),
                        "{lname}: undefined material"
                    );
                    visuals.push((p, r, attr_f(cyl, "radius", &lname), attr_f(cyl, "length", &lname)));
                }
                assert!(
                    links.insert(lname.clone(), Link { inertial, visuals }).is_none(),
                    "link {lname} twice"
                );
            }
            "joint" => {
                let jname = node.attribute("name").expect("joint name").to_owned();
                let ty = node.attribute("type").expect("joint type").to_owned();
                let get = |tag: &str| {
                    let v: Vec<_> = node.children().filter(|c| c.has_tag_name(tag)).collect();
                    assert_eq!(v.len(), 1, "{jname}: one <{tag}>");
                    v[0].attribute("link").expect("link attribute").to_owned()
                };
                let (parent, child) = (get("parent"), get("child"));
                let (rot, xyz) = origin(node, &jname);
                let axis = node
                    .children()
                    .find(|c| c.has_tag_name("axis"))
                    .map_or(Vector3::x(), |a| {
                        let v = nums(a.attribute("xyz").unwrap(), 3, &jname);
                        Vector3::new(v[0], v[1], v[2])
                    });
                let limit = node
                    .children()
                    .find(|c| c.has_tag_name("limit"))
                    .map(|l| (attr_f(l, "lower", &jname), attr_f(l, "upper", &jname)));
                match ty.as_str() {
                    "revolute" | "prismatic" => {
                        let (lo, hi) = limit.unwrap_or_else(|| panic!("{jname}: URDF needs <limit>"));
                        assert!(lo < hi);
                        assert!((axis.norm() - 1.0).abs() < 1e-12, "{jname}: axis");
                    }
                    "fixed" => {}
                    t => panic!("{jname}: unexpected joint type {t}"),
                }
                order.push(jname.clone());
                let j = Joint {
                    ty,
                    parent,
                    child,
                    rot,
                    xyz,
                    axis,
                };
                assert!(joints.insert(jname.clone(), j).is_none(), "joint {jname} twice");
            }
            t => panic!("unexpected element <{t}>"),
        }
    }
    // Tree checks.
    let mut parent_of: BTreeMap<&str, &str> = BTreeMap::new();
    for (jn, j) in &joints {
        assert!(
            links.contains_key(&j.parent),
            "joint {jn}: dangling parent {}",
            j.parent
        );
        assert!(links.contains_key(&j.child), "joint {jn}: dangling child {}", j.child);
        assert!(
            parent_of.insert(j.child.as_str(), j.parent.as_str()).is_none(),
            "link {} has two parents",
            j.child
        );
    }
    let roots: Vec<&String> = links.keys().filter(|l| !parent_of.contains_key(l.as_str())).collect();
    assert_eq!(roots, vec!["world"], "exactly one root link, `world`");
    for l in links.keys() {
        let (mut k, mut steps) = (l.as_str(), 0);
        while let Some(p) = parent_of.get(k) {
            k = p;
            steps += 1;
            assert!(steps <= joints.len(), "cycle through {l}");
        }
    }
    Urdf {
        name,
        links,
        joints,
        order,
    }
}

fn export(model: &Model) -> (String, Urdf) {
    let xml = to_urdf(model).unwrap_or_else(|e| panic!("{}: {e}", model.name));
    let u = parse(&xml);
    (xml, u)
}

/// World pose of every link from the URDF's joints at joint values `value(name)`.
fn urdf_fk(u: &Urdf, value: impl Fn(&str) -> f64) -> BTreeMap<String, (Matrix3<f64>, Vector3<f64>)> {
    let mut pose = BTreeMap::new();
    pose.insert("world".to_owned(), (Matrix3::identity(), Vector3::zeros()));
    // Document order is parents first (checked by the lookup).
    for jn in &u.order {
        let j = &u.joints[jn];
        let (rp, pp) = *pose
            .get(&j.parent)
            .unwrap_or_else(|| panic!("joint {jn} before its parent link"));
        let (mut r, mut p) = (rp * j.rot, pp + rp * j.xyz);
        match j.ty.as_str() {
            "revolute" => r *= Rotation3::from_axis_angle(&Unit::new_normalize(j.axis), value(jn)).into_inner(),
            "prismatic" => p += r * j.axis * value(jn),
            _ => {}
        }
        pose.insert(j.child.clone(), (r, p));
    }
    pose
}

fn check_inertia(link: &str, i: &Inertial) {
    assert!(i.mass > 0.0, "{link}: mass");
    let g = i.com_rot * i.inertia * i.com_rot.transpose();
    let e = g.symmetric_eigen().eigenvalues;
    let mut e = [e[0], e[1], e[2]];
    e.sort_by(f64::total_cmp);
    assert!(
        e[0] > 0.0,
        "{link}: inertia not positive definite, principal moments {e:?}"
    );
    assert!(
        e[0] + e[1] >= e[2] * (1.0 - 1e-9),
        "{link}: principal moments {e:?} violate the triangle inequality"
    );
}

#[test]
fn every_robot_file_exports_a_valid_tree_with_its_masses() {
    for name in ROBOTS {
        let model = robot(name);
        let (_, u) = export(&model);
        assert_eq!(u.name, model.name);
        // Every coordinate is the joint of the same name, of its body's kind.
        for b in &model.bodies {
            if let Some(c) = b.coordinate {
                let j = &u.joints[&model.coordinates[c]];
                assert_eq!(j.child, b.name);
                let ty = format!("{:?}", b.joint).to_lowercase();
                assert_eq!(j.ty, ty, "{}", b.name);
            }
        }
        let mut spherical = 0.0;
        for d in &model.drones {
            assert!(u.links.contains_key(&rotor_frame_link(&d.name)));
            for r in 0..4 {
                assert!(u.links.contains_key(&rotor_link(&d.name, r)));
            }
            if let Attachment::Spherical { .. } = d.attachment {
                spherical += d.mass;
                for j in spherical_joint_names(&d.name) {
                    assert_eq!(u.joints[&j].ty, "revolute");
                }
            }
        }
        let movable = u.joints.values().filter(|j| j.ty != "fixed").count();
        assert_eq!(movable, model.nq() + 3 * model.n_spherical(), "{name}");
        // Masses: the sum of the links' against the model's, and against the mass
        // matrix entry of the root's first prismatic joint (the whole robot translates).
        let total: f64 = u
            .links
            .values()
            .filter_map(|l| l.inertial.as_ref())
            .map(|i| i.mass)
            .sum();
        let bodies: f64 = model.bodies.iter().map(|b| b.inertia.mass).sum();
        assert!((total - bodies - spherical).abs() < 1e-12, "{name}: {total}");
        let root = model.bodies.iter().position(|b| b.parent.is_none()).unwrap();
        let c = model.bodies[root].coordinate.unwrap();
        let mut data = Data::new(&model);
        forward_kinematics(&model, &mut data, &vec![0.0; model.nq()]).unwrap();
        mass_matrix(&model, &mut data, InertiaSet::Lumped);
        assert!((data.mass_matrix[(c, c)] - total).abs() < 1e-12, "{name}: M[{c},{c}]");
        for (l, link) in &u.links {
            if let Some(i) = &link.inertial {
                check_inertia(l, i);
            }
        }
        println!(
            "{name}: {} links, {} joints, total mass {total} kg",
            u.links.len(),
            u.joints.len()
        );
    }
}

#[test]
fn urdf_kinematics_and_centres_of_mass_are_fprs() {
    let mut rng = Rng(0x5eed_0123);
    for name in ROBOTS {
        let model = robot(name);
        let (_, u) = export(&model);
        let mut data = Data::new(&model);
        forward_kinematics(&model, &mut data, &vec![0.0; model.nq()]).unwrap();
        let rot0: Vec<Matrix3<f64>> = data.rotations.clone();
        let mut worst: f64 = 0.0;
        for _ in 0..50 {
            let q: Vec<f64> = (0..model.nq()).map(|_| rng.next() * 3.0).collect();
            let beta: Vec<Vector3<f64>> = (0..model.n_drones())
                .map(|_| Vector3::new(rng.next() * 3.0, rng.next() * 1.5, rng.next() * 3.0))
                .collect();
            forward_kinematics(&model, &mut data, &q).unwrap();
            let value = |jn: &str| {
                if let Some(c) = model.coordinate_index(jn) {
                    return q[c];
                }
                for (i, d) in model.drones.iter().enumerate() {
                    if let Some(a) = spherical_joint_names(&d.name).iter().position(|n| n == jn) {
                        return beta[i][a];
                    }
                }
                panic!("joint {jn} moves no coordinate")
            };
            let pose = urdf_fk(&u, value);
            let mut err = |a: f64| worst = worst.max(a);
            for (k, b) in model.bodies.iter().enumerate() {
                let (r, p) = pose[&b.name];
                err((r - data.rotations[k]).norm());
                err((p - data.positions[k]).norm());
                if let Some(i) = &u.links[&b.name].inertial {
                    let com = body_point(&data, k, &(b.inertia.ms / b.inertia.mass));
                    err((p + r * i.com - com).norm());
                }
            }
            for (i, d) in model.drones.iter().enumerate() {
                let (rf, pf) = pose[&rotor_frame_link(&d.name)];
                let (rd, pd) = match d.attachment {
                    Attachment::Rigid { .. } => rotor_frame(&model, &data, i).unwrap(),
                    Attachment::Spherical { .. } => {
                        // R_i = ⁰R_leg(q) ⁰R_leg(0)ᵀ R_x R_y R_z(β), at the joint point O_i.
                        let jb = d.joint_body;
                        let r = data.rotations[jb] * rot0[jb].transpose() * bryant_xyz(&beta[i]);
                        let (rl, pl) = pose[&d.name];
                        err((rl - r).norm());
                        err((pl - body_point(&data, jb, &d.joint_point)).norm());
                        (r, body_point(&data, jb, &d.joint_point))
                    }
                };
                err((rf - rd).norm());
                err((pf - pd).norm());
                for (j, rp) in d.rotors.positions.iter().enumerate() {
                    let (_, p) = pose[&rotor_link(&d.name, j)];
                    err((p - (pd + rd * rp)).norm());
                }
            }
        }
        println!("{name}: max URDF-vs-fpr kinematics difference {worst:e}");
        assert!(worst < 1e-12, "{name}: {worst:e}");
    }
}

/// The shared geometry's segments join the points they claim to (through fpr's
/// kinematics), and the URDF draws each of them once, plus a disc per rotor.
#[test]
fn geometry_segments_join_joints_and_attachment_points() {
    for name in ROBOTS {
        let model = robot(name);
        let g = robot_geometry(&model);
        let mut data = Data::new(&model);
        let q: Vec<f64> = (0..model.nq()).map(|i| 0.3 + 0.1 * i as f64).collect();
        forward_kinematics(&model, &mut data, &q).unwrap();
        let world = |s: &fpr_core::geometry::Segment| match s.frame {
            GeometryFrame::Body(k) => (body_point(&data, k, &s.from), body_point(&data, k, &s.to)),
            GeometryFrame::Rotors(i) => {
                let (r, d) = match rotor_frame(&model, &data, i) {
                    Some(f) => f,
                    // A spherical drone's F_d: its centre O_i (orientation irrelevant here:
                    // the rotor arms are checked by length).
                    None => (
                        Matrix3::identity(),
                        body_point(&data, model.drones[i].joint_body, &model.drones[i].joint_point),
                    ),
                };
                (d + r * s.from, d + r * s.to)
            }
        };
        let has = |kind: SegmentKind, a: Vector3<f64>, b: Vector3<f64>| {
            g.segments.iter().any(|s| {
                let (x, y) = world(s);
                s.kind == kind && (x - a).norm() < 1e-12 && (y - b).norm() < 1e-12
            })
        };
        for (j, b) in model.bodies.iter().enumerate() {
            if let Some(k) = b.parent
                && b.joint != fpr_core::description::JointKind::Prismatic
                && (data.positions[j] - data.positions[k]).norm() > 1e-9
            {
                assert!(
                    has(SegmentKind::Link, data.positions[k], data.positions[j]),
                    "{name}: {}",
                    b.name
                );
            }
        }
        for (i, d) in model.drones.iter().enumerate() {
            let o = body_point(&data, d.joint_body, &d.joint_point);
            match d.attachment {
                Attachment::Spherical { .. } => {
                    assert!(has(SegmentKind::DroneArm, data.positions[d.joint_body], o), "{name}")
                }
                Attachment::Rigid { body, .. } => {
                    let bi = &model.bodies[body].inertia;
                    let com = body_point(&data, body, &(bi.ms / bi.mass));
                    let (_, dd) = rotor_frame(&model, &data, i).unwrap();
                    assert!(has(SegmentKind::DroneArm, data.positions[body], com), "{name}");
                    assert!(has(SegmentKind::DroneArm, data.positions[body], dd), "{name}");
                }
            }
            let arms: Vec<f64> = g
                .segments
                .iter()
                .filter(|s| s.kind == SegmentKind::RotorArm && s.drone == Some(i))
                .map(|s| s.length())
                .collect();
            assert_eq!(arms.len(), 4);
            let half_diag = d.rotors.params.d / 2f64.sqrt();
            assert!(arms.iter().all(|l| (l - half_diag).abs() < 1e-12));
        }
        // The three-drone robot: platform spokes of 0.1 m and legs of 0.8 m (T3.1, T3.2).
        if name == "three_drones" {
            let mut lengths: Vec<f64> = g
                .segments
                .iter()
                .filter(|s| s.kind != SegmentKind::RotorArm)
                .map(|s| s.length())
                .collect();
            lengths.sort_by(f64::total_cmp);
            let expect = [0.1, 0.1, 0.1, 0.8, 0.8, 0.8];
            assert_eq!(lengths.len(), 6);
            assert!(
                lengths.iter().zip(expect).all(|(a, b)| (a - b).abs() < 1e-12),
                "{lengths:?}"
            );
        }
        let (_, u) = export(&model);
        let visuals: usize = u.links.values().map(|l| l.visuals.len()).sum();
        assert_eq!(visuals, g.segments.len() + g.rotors.len(), "{name}");
        for l in u.links.values() {
            assert!(l.visuals.iter().all(|v| v.2 > 0.0 && v.3 > 0.0));
        }
    }
}

#[test]
fn names_are_escaped() {
    let mut model = robot("two_drones_sim");
    model.name = "a<b & \"c\" 'd'>".to_owned();
    model.bodies[6].name = "B&1".to_owned();
    let (xml, u) = export(&model);
    assert_eq!(u.name, model.name);
    assert!(u.links.contains_key("B&1"));
    assert!(xml.contains("B&amp;1"));
}

#[test]
fn non_physical_or_broken_models_are_refused_naming_the_body() {
    // Drone D1 of two_drones_sim with a yaw moment that breaks the triangle inequality
    // (as the thesis's identified T3.5 values do): principal moments at G [1e-3, 1e-2, 2e-2].
    let mut model = robot("two_drones_sim");
    let k = model.body_index("D1").unwrap();
    let bi = model.bodies[k].inertia;
    let c = bi.ms / bi.mass;
    let s = fpr_core::rotation::skew(&c);
    model.bodies[k].inertia.i_o = Matrix3::from_diagonal(&Vector3::new(1e-3, 1e-2, 2e-2)) - s * s * bi.mass;
    match to_urdf(&model) {
        Err(UrdfError::InvalidModel(e)) => {
            assert_eq!(e.field, "body.D1.inertia");
            assert_eq!(e.kind, ModelErrorKind::TriangleInequality);
            let msg = UrdfError::InvalidModel(e).to_string();
            assert!(msg.contains("body.D1.inertia") && msg.contains("triangle"), "{msg}");
        }
        r => panic!("accepted: {r:?}"),
    }
    let mut model = robot("three_drones");
    model.bodies[7].dhkk[3] = f64::NAN;
    match to_urdf(&model) {
        Err(UrdfError::InvalidModel(e)) => assert_eq!(e.field, "body.B2.dhkk"),
        r => panic!("accepted: {r:?}"),
    }
    // A body named like the spherical drone D1's link.
    let mut model = robot("three_drones");
    model.bodies[6].name = "D1".to_owned();
    assert_eq!(
        to_urdf(&model),
        Err(UrdfError::DuplicateName {
            element: "link",
            name: "D1".to_owned()
        })
    );
    // A coordinate named like a generated joint.
    let mut model = robot("two_drones_sim");
    model.coordinates[7] = "D1_rotors_fixed".to_owned();
    assert!(matches!(
        to_urdf(&model),
        Err(UrdfError::DuplicateName { element: "joint", .. })
    ));
    // Indices out of range.
    let mut model = robot("two_drones_sim");
    model.drones[0].joint_body = 99;
    assert!(matches!(to_urdf(&model), Err(UrdfError::InvalidModel(e)) if e.field == "drone.D1.body"));
    let mut model = robot("two_drones_sim");
    model.bodies[3].coordinate = Some(42);
    assert!(matches!(to_urdf(&model), Err(UrdfError::InvalidModel(e)) if e.field == "body.V4.q"));
}
