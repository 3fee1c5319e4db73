//! The `/scene` channel draws the robot as one connected body: every drone's rotor frame
//! and every built body's frame (both read from `/tf`, the plant's own poses) are joined
//! to each other by drawn segments, and the thesis's lengths are among them (legs
//! R_i O_i = 0.8 m of §3.1; the offsets ℓ_d1 = 0.27365 m, ℓ_d2 = 0.27565 m from the joints
//! to the drone centres and the arms of §3.2.7 / §4.3.1).

use fpr_sim::log::SCENE_TOPIC;
use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use std::io::Cursor;

type P = [f64; 3];
/// Drawn segments (world, m) and `/tf` frame origins (name, world position, m).
type Drawing = (Vec<(P, P)>, Vec<(String, P)>);

/// The last `/scene` and `/tf` of a 50 ms flight of `scenario`.
fn last_scene(scenario: &str) -> Drawing {
    let mut sc = Scenario::load(scenario).unwrap();
    sc.duration = Some(0.05);
    sc.log_every = 10;
    let mut sim = Simulation::new(sc).unwrap();
    let mut buf = Cursor::new(Vec::new());
    fpr_sim::run::fly(&mut sim, Some(&mut buf), false).unwrap();
    let bytes = buf.into_inner();
    let (mut segs, mut frames) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == SCENE_TOPIC {
            let sc = <foxglove::messages::SceneUpdate as foxglove::Decode>::decode(&m.data[..]).unwrap();
            segs.clear();
            for l in &sc.entities[0].lines {
                for pair in l.points.chunks(2) {
                    segs.push(([pair[0].x, pair[0].y, pair[0].z], [pair[1].x, pair[1].y, pair[1].z]));
                }
            }
        } else if m.channel.topic == "/tf" {
            let tf = <foxglove::messages::FrameTransforms as foxglove::Decode>::decode(&m.data[..]).unwrap();
            frames = tf
                .transforms
                .iter()
                .filter(|f| f.child_frame_id != "reference")
                .map(|f| {
                    let t = f.translation.as_ref().unwrap();
                    (f.child_frame_id.clone(), [t.x, t.y, t.z])
                })
                .collect();
        }
    }
    (segs, frames)
}

fn dist(a: &P, b: &P) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Union-find over the segment end points (points closer than 1e-9 m are one node).
fn components(segs: &[(P, P)], extra: &[P]) -> (Vec<P>, Vec<usize>) {
    let mut nodes: Vec<P> = Vec::new();
    let id = |p: &P, nodes: &mut Vec<P>| match nodes.iter().position(|q| dist(p, q) < 1e-9) {
        Some(i) => i,
        None => {
            nodes.push(*p);
            nodes.len() - 1
        }
    };
    let mut edges = Vec::new();
    for (a, b) in segs {
        let (i, j) = (id(a, &mut nodes), id(b, &mut nodes));
        edges.push((i, j));
    }
    for p in extra {
        id(p, &mut nodes);
    }
    let mut parent: Vec<usize> = (0..nodes.len()).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for (i, j) in edges {
        let (a, b) = (find(&mut parent, i), find(&mut parent, j));
        parent[a] = b;
    }
    let roots = (0..nodes.len()).map(|i| find(&mut parent, i)).collect();
    (nodes, roots)
}

#[test]
fn every_drone_is_drawn_joined_to_the_mechanism() {
    for (scenario, lengths) in [
        ("three_drones_thesis", &[0.8, 0.8, 0.8, 0.1][..]),
        ("two_drones_thesis", &[0.27365, 0.27565, 0.856, 0.856][..]),
        ("experiment_54s_low", &[0.27365, 0.27565, 0.356, 0.856][..]),
    ] {
        let (segs, frames) = last_scene(scenario);
        assert!(!segs.is_empty() && frames.len() > 2, "{scenario}");
        let points: Vec<P> = frames.iter().map(|f| f.1).collect();
        let (nodes, root) = components(&segs, &points);
        let comp = |p: &P| root[nodes.iter().position(|q| dist(p, q) < 1e-9).unwrap()];
        let first = comp(&points[0]);
        for (name, p) in &frames {
            // A frame origin that no segment reaches is its own component.
            assert_eq!(
                comp(p),
                first,
                "{scenario}: frame {name} at {p:?} is not joined to {}",
                frames[0].0
            );
        }
        let drawn: Vec<f64> = segs.iter().map(|(a, b)| dist(a, b)).collect();
        let mut used = vec![false; drawn.len()];
        for &want in lengths {
            let k = (0..drawn.len()).find(|&k| !used[k] && (drawn[k] - want).abs() < 1e-6);
            assert!(k.is_some(), "{scenario}: no drawn segment of {want} m in {drawn:?}");
            used[k.unwrap()] = true;
        }
    }
}

/// A decoded MCAP log of a flight: `/scene` updates and the JSON channels `/truth`,
/// `/rotors`, `/reference` by log time (ns), fields by name (SI units).
struct FlightLog {
    /// The plant's robot (what the scene must draw).
    model: fpr_core::Model,
    /// Tick, s.
    dt: f64,
    /// Duration of the flight, s.
    duration: f64,
    scenes: Json<foxglove::messages::SceneUpdate>,
    truth: Json<Fields>,
    rotors: Json<Fields>,
    reference: Json<Fields>,
}
type Fields = std::collections::BTreeMap<String, f64>;
type Json<T> = std::collections::BTreeMap<u64, T>;

/// A `duration` s `fpr fly`-style flight of `robots/<file>` (its default scenario, as
/// `fpr fly ROBOT` picks it), logged at every tick.
fn flight_log(file: &std::path::Path, duration: f64) -> FlightLog {
    let src = fpr_sim::scenario::robot_source(file.to_str().unwrap()).unwrap();
    let (m, _) = fpr_core::parse::load_str(&src.text, &src.name).unwrap();
    let name = Scenario::default_for_robot(&m.name).unwrap_or_else(|| panic!("{}: no default scenario", m.name));
    let mut sc = Scenario::load(name).unwrap();
    sc.robot = src;
    sc.duration = Some(duration);
    sc.log_every = 1;
    let mut sim = Simulation::new(sc).unwrap();
    let mut buf = Cursor::new(Vec::new());
    fpr_sim::run::fly(&mut sim, Some(&mut buf), false).unwrap();
    let bytes = buf.into_inner();
    let json = |data: &[u8]| -> Fields {
        let v: serde_json::Value = serde_json::from_slice(data).unwrap();
        v.as_object()
            .unwrap()
            .iter()
            .map(|(k, x)| (k.clone(), x.as_f64().unwrap_or(f64::NAN)))
            .collect()
    };
    let mut log = FlightLog {
        model: sim.plant_model.clone(),
        dt: sim.dt,
        duration: sim.duration,
        scenes: Json::new(),
        truth: Json::new(),
        rotors: Json::new(),
        reference: Json::new(),
    };
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let t = m.log_time;
        match m.channel.topic.as_str() {
            SCENE_TOPIC => {
                let s = <foxglove::messages::SceneUpdate as foxglove::Decode>::decode(&m.data[..]).unwrap();
                log.scenes.insert(t, s);
            }
            "/truth" => {
                log.truth.insert(t, json(&m.data));
            }
            "/rotors" => {
                log.rotors.insert(t, json(&m.data));
            }
            "/reference" => {
                log.reference.insert(t, json(&m.data));
            }
            _ => {}
        }
    }
    log
}

/// One `/scene` update with the plant's `/truth` of the same instant.
struct Snapshot {
    /// The plant's robot.
    model: fpr_core::Model,
    scene: foxglove::messages::SceneUpdate,
    /// `/truth` fields by name.
    truth: Fields,
    /// `/rotors` of the tick whose step the scene shows (log time `t_ns − dt`).
    rotors: Fields,
    /// Log time of the snapshot, ns.
    t_ns: u64,
}

/// The last `/scene` of a 50 ms flight of `file`, with its `/truth` and `/rotors`.
fn snapshot(file: &std::path::Path) -> Snapshot {
    let mut log = flight_log(file, 0.05);
    let dt_ns = (log.dt * 1e9).round() as u64;
    let t_ns = *log
        .scenes
        .keys()
        .rev()
        .find(|t| log.truth.contains_key(t) && log.rotors.contains_key(&(*t - dt_ns)))
        .expect("a /scene with a /truth at the same log time and /rotors one tick before");
    Snapshot {
        model: log.model,
        scene: log.scenes.remove(&t_ns).unwrap(),
        truth: log.truth.remove(&t_ns).unwrap(),
        rotors: log.rotors.remove(&(t_ns - dt_ns)).unwrap(),
        t_ns,
    }
}

/// Every robot file of the repository.
fn robot_files() -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(fpr_testkit::repo_path("robots"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    assert!(v.len() >= 5, "robot files: {v:?}");
    v
}

/// End points of the line segments drawn by entity `id` of a scene (line lists pair
/// points; strips and loops join consecutive points), world frame, m.
fn drawn_segments(scene: &foxglove::messages::SceneUpdate, id: &str) -> Vec<(P, P)> {
    use foxglove::messages::line_primitive::Type;
    let mut segs = Vec::new();
    for e in scene.entities.iter().filter(|e| e.id == id) {
        assert_eq!(e.frame_id, "world", "entity {} not in world", e.id);
        for l in &e.lines {
            let o = l.pose.as_ref().and_then(|p| p.position.as_ref());
            let q = l.pose.as_ref().and_then(|p| p.orientation.as_ref());
            assert!(
                q.is_none_or(|q| q.w == 1.0 && q.x == 0.0 && q.y == 0.0 && q.z == 0.0),
                "line poses are translations only here"
            );
            let off = o.map_or([0.0; 3], |o| [o.x, o.y, o.z]);
            let pts: Vec<P> = if l.indices.is_empty() {
                l.points
                    .iter()
                    .map(|p| [p.x + off[0], p.y + off[1], p.z + off[2]])
                    .collect()
            } else {
                l.indices
                    .iter()
                    .map(|&i| {
                        let p = &l.points[i as usize];
                        [p.x + off[0], p.y + off[1], p.z + off[2]]
                    })
                    .collect()
            };
            if l.r#type == Type::LineList as i32 {
                segs.extend(pts.chunks(2).filter(|c| c.len() == 2).map(|c| (c[0], c[1])));
            } else {
                segs.extend(pts.windows(2).map(|w| (w[0], w[1])));
                if l.r#type == Type::LineLoop as i32 && pts.len() > 2 {
                    segs.push((pts[pts.len() - 1], pts[0]));
                }
            }
        }
    }
    segs
}

/// What the model says must be drawn, from its forward kinematics at the logged `q`
/// (fpr-core, not the plant nor the scene code): one segment per body from its joint
/// origin to each child's joint origin (revolute and fixed children), from a spherical
/// drone's leg frame to its centre `O_i`, from a rigid drone's joint body origin to its
/// attachment point and from its rotor body's origin to the rotor-frame origin `D` (the
/// drone centre); the drone centres; the root (origin of the first body with mass, i.e.
/// the base after the massless virtual chain of a free root).
struct Expected {
    segments: Vec<(String, P, P, f64)>,
    centres: Vec<(String, P)>,
    root: P,
}

fn expected(s: &Snapshot) -> Expected {
    use fpr_core::description::JointKind;
    use fpr_core::model::Attachment;
    let m = &s.model;
    let q: Vec<f64> = m.coordinates.iter().map(|c| s.truth[c.as_str()]).collect();
    let mut data = fpr_core::Data::new(m);
    fpr_core::kinematics::forward_kinematics(m, &mut data, &q).unwrap();
    let w = |k: usize, p: &nalgebra::Vector3<f64>| -> P {
        let v = fpr_core::kinematics::body_point(&data, k, p);
        [v[0], v[1], v[2]]
    };
    let z = nalgebra::Vector3::zeros();
    let mut segments = Vec::new();
    let mut push = |what: String, a: P, b: P, len: f64| {
        if len > 1e-9 {
            segments.push((what, a, b, len));
        }
    };
    for (j, b) in m.bodies.iter().enumerate() {
        if let Some(k) = b.parent
            && b.joint != JointKind::Prismatic
        {
            let (_, p) = b.local_transform(0.0);
            push(
                format!("{} → {}", m.bodies[k].name, b.name),
                w(k, &z),
                w(j, &z),
                p.norm(),
            );
        }
    }
    let mut centres = Vec::new();
    for d in &m.drones {
        match &d.attachment {
            Attachment::Spherical { .. } => {
                let o = w(d.joint_body, &d.joint_point);
                push(
                    format!("{} → centre of {}", m.bodies[d.joint_body].name, d.name),
                    w(d.joint_body, &z),
                    o,
                    d.joint_point.norm(),
                );
                centres.push((d.name.clone(), o));
            }
            Attachment::Rigid { body, origin, .. } => {
                push(
                    format!("{} → attachment of {}", m.bodies[d.joint_body].name, d.name),
                    w(d.joint_body, &z),
                    w(d.joint_body, &d.joint_point),
                    d.joint_point.norm(),
                );
                let c = w(*body, origin);
                push(
                    format!("{} → centre of {}", m.bodies[*body].name, d.name),
                    w(*body, &z),
                    c,
                    origin.norm(),
                );
                centres.push((d.name.clone(), c));
            }
        }
    }
    let base = m
        .bodies
        .iter()
        .position(|b| b.inertia.mass > 0.0)
        .expect("a body with mass");
    Expected {
        segments,
        centres,
        root: w(base, &z),
    }
}

/// Points closer than this are one node of the drawn graph, m (the plant's link poses
/// and the logged coordinates, rounded to 1e-9, agree far better than this).
const MERGE: f64 = 1e-7;
/// A model point matches a drawn end point within this, m.
const MATCH: f64 = 1e-6;

/// Union-find over drawn end points merged within [`MERGE`]: the nodes and each node's
/// component.
fn graph(segs: &[(P, P)]) -> (Vec<P>, Vec<usize>) {
    let mut nodes: Vec<P> = Vec::new();
    let mut id = |p: &P| match nodes.iter().position(|q| dist(p, q) < MERGE) {
        Some(i) => i,
        None => {
            nodes.push(*p);
            nodes.len() - 1
        }
    };
    let edges: Vec<(usize, usize)> = segs.iter().map(|(a, b)| (id(a), id(b))).collect();
    let mut parent: Vec<usize> = (0..nodes.len()).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for (i, j) in edges {
        let (a, b) = (find(&mut parent, i), find(&mut parent, j));
        parent[a] = b;
    }
    let comp = (0..nodes.len()).map(|i| find(&mut parent, i)).collect();
    (nodes, comp)
}

/// Checks drawn segments `segs` against what the model says must be drawn (`e`): every
/// drone centre joined to the root through drawn segments, every model segment drawn
/// between the model's points. Returns the failures and a summary line.
fn check_drawing(label: &str, segs: &[(P, P)], e: &Expected) -> (Vec<String>, String) {
    let mut failures = Vec::new();
    let (nodes, comp) = graph(segs);
    let node_of = |p: &P| {
        nodes
            .iter()
            .enumerate()
            .map(|(i, q)| (dist(p, q), i))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .filter(|(d, _)| *d < MATCH)
            .map(|(_, i)| i)
    };
    let nearest = |p: &P| nodes.iter().map(|q| dist(p, q)).fold(f64::INFINITY, f64::min);
    let root = node_of(&e.root);
    if root.is_none() {
        failures.push(format!(
            "{label}: no drawn segment reaches the root {:?} (nearest drawn point {:.3e} m away)",
            e.root,
            nearest(&e.root)
        ));
    }
    let mut joined = 0;
    for (name, c) in &e.centres {
        match (node_of(c), root) {
            (None, _) => failures.push(format!(
                "{label}: no drawn segment reaches the centre of drone {name} at {c:?} (nearest drawn point {:.3e} m away)",
                nearest(c)
            )),
            (Some(n), Some(r)) if comp[n] != comp[r] => failures.push(format!(
                "{label}: drone {name}'s centre {c:?} is drawn but not joined to the root {:?}",
                e.root
            )),
            (Some(_), Some(_)) => joined += 1,
            (Some(_), None) => {}
        }
    }
    let mut found = 0;
    for (what, a, b, len) in &e.segments {
        let hit = segs
            .iter()
            .find(|(p, q)| (dist(p, a) < MATCH && dist(q, b) < MATCH) || (dist(p, b) < MATCH && dist(q, a) < MATCH));
        match hit {
            None => failures.push(format!("{label}: segment {what} ({len} m) not drawn")),
            Some((p, q)) if (dist(p, q) - len).abs() > 2.0 * MATCH => {
                failures.push(format!("{label}: {what}: drawn {} m, model {len} m", dist(p, q)))
            }
            Some(_) => found += 1,
        }
    }
    let mut c = comp.clone();
    c.sort();
    c.dedup();
    let summary = format!(
        "{label}: {} drawn segments ({} nodes, {} components); {found}/{} model segments drawn; {joined}/{} drone centres joined to the root",
        segs.len(),
        nodes.len(),
        c.len(),
        e.segments.len(),
        e.centres.len()
    );
    (failures, summary)
}

/// Issue 19 §1: for every robot file, every drone centre (fpr-core's forward kinematics
/// at the logged `/truth`, not the plant's poses) is joined to the root through drawn
/// segments, and every segment the model implies is drawn between the model's points.
#[test]
fn every_robot_file_is_drawn_as_one_body_with_the_model_lengths() {
    let mut failures = Vec::new();
    for file in robot_files() {
        let s = snapshot(&file);
        let label = format!("{} at t = {} s", s.model.name, s.t_ns as f64 * 1e-9);
        let (f, summary) = check_drawing(&label, &drawn_segments(&s.scene, "robot"), &expected(&s));
        eprintln!("{summary}");
        failures.extend(f);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Issue 19 §1: the reference pose as a ghost. Where the reference names the model's
/// coordinates (`q_p`: three drones, the single Pelican) the ghost is the robot at those
/// coordinates (the others as flown): checked like the robot, against fpr-core's
/// forward kinematics at `/truth` overlaid with the `/reference` the scene shows (one
/// tick earlier). For the two-drone joint references `q_x` the ghost's joints ① and ③
/// are at the reference's `(y, z)` points and every model segment length is drawn.
#[test]
fn reference_pose_ghost_is_the_robot_at_the_reference() {
    let mut failures = Vec::new();
    for file in robot_files() {
        let mut log = flight_log(&file, 0.3);
        let dt_ns = (log.dt * 1e9).round() as u64;
        let t_ns = *log.scenes.keys().next_back().unwrap();
        let reference = log.reference.remove(&(t_ns - dt_ns)).unwrap();
        let mut s = Snapshot {
            model: log.model,
            scene: log.scenes.remove(&t_ns).unwrap(),
            truth: log.truth.remove(&t_ns).unwrap(),
            rotors: Fields::new(),
            t_ns,
        };
        let robot = s.model.name.clone();
        let label = format!("{robot} ghost at t = {} s", t_ns as f64 * 1e-9);
        let ghost = drawn_segments(&s.scene, "reference_pose");
        assert!(!ghost.is_empty(), "{label}: no ghost");
        let flown = expected(&s);
        let joints = reference.contains_key("y1");
        if !joints {
            for (k, v) in &reference {
                assert!(
                    s.model.coordinate_index(k).is_some(),
                    "{robot}: reference {k} is no coordinate"
                );
                s.truth.insert(k.clone(), *v);
            }
        }
        let e = expected(&s);
        if joints {
            // Joints ① and ③: the drone chain roots' origins, whatever x.
            let (nodes, comp) = graph(&ghost);
            let mut c = comp.clone();
            c.sort();
            c.dedup();
            assert_eq!(c.len(), 1, "{label}: ghost in {} pieces", c.len());
            for (k, (y, z)) in [("y1", "z1"), ("y2", "z2")].iter().enumerate() {
                let want = [reference[*y], reference[*z]];
                let hit = nodes
                    .iter()
                    .any(|p| (p[1] - want[0]).abs() < 1e-7 && (p[2] - want[1]).abs() < 1e-7);
                if !hit {
                    failures.push(format!(
                        "{label}: no ghost joint at the reference point {} (y, z) = {want:?}",
                        k + 1
                    ));
                }
            }
            for (what, _, _, len) in &e.segments {
                if !ghost.iter().any(|(a, b)| (dist(a, b) - len).abs() < 1e-9) {
                    failures.push(format!("{label}: no ghost segment of {what}'s {len} m"));
                }
            }
        } else {
            let (f, summary) = check_drawing(&label, &ghost, &e);
            eprintln!("{summary}");
            failures.extend(f);
            // The reference point is the ghost's root (platform or drone position).
            let r = [reference["x"], reference["y"], reference["z"]];
            if dist(&r, &e.root) > 1e-9 {
                failures.push(format!("{label}: reference point {r:?}, ghost root {:?}", e.root));
            }
        }
        if !joints {
            // How far the flown robot is from its reference (what the ghost shows).
            let off = flown
                .centres
                .iter()
                .zip(&e.centres)
                .map(|(a, b)| dist(&a.1, &b.1))
                .fold(0.0, f64::max);
            eprintln!("{label}: flown drone centres up to {off:.2e} m from the ghost's");
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Each drone's rotor frame `(R_d, D)` in the world from fpr-core's forward kinematics at
/// the logged `/truth` (not the plant's poses): a rigid drone's from its tree body, a
/// spherical drone's at its centre `O_i` with `R_i = R_x(φ)R_y(θ)R_z(ψ)` of the logged
/// `phi_<drone>`, `theta_<drone>`, `psi_<drone>` (E2.2).
fn rotor_frames(s: &Snapshot) -> Vec<(nalgebra::Matrix3<f64>, nalgebra::Vector3<f64>)> {
    use fpr_core::model::Attachment;
    let m = &s.model;
    let q: Vec<f64> = m.coordinates.iter().map(|c| s.truth[c.as_str()]).collect();
    let mut data = fpr_core::Data::new(m);
    fpr_core::kinematics::forward_kinematics(m, &mut data, &q).unwrap();
    m.drones
        .iter()
        .map(|d| match &d.attachment {
            Attachment::Rigid {
                body, rotation, origin, ..
            } => (
                data.rotations[*body] * rotation,
                fpr_core::kinematics::body_point(&data, *body, origin),
            ),
            Attachment::Spherical { .. } => {
                let a = |n: &str| s.truth[format!("{n}_{}", d.name).as_str()];
                let eta = nalgebra::Vector3::new(a("phi"), a("theta"), a("psi"));
                (
                    fpr_core::rotation::bryant_xyz(&eta),
                    fpr_core::kinematics::body_point(&data, d.joint_body, &d.joint_point),
                )
            }
        })
        .collect()
}

fn vec3(v: &foxglove::messages::Vector3) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(v.x, v.y, v.z)
}

/// A pose's position and rotation matrix.
fn pose_of(p: &foxglove::messages::Pose) -> (nalgebra::Vector3<f64>, nalgebra::Matrix3<f64>) {
    let o = p.orientation.as_ref().unwrap();
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o.w, o.x, o.y, o.z));
    (vec3(p.position.as_ref().unwrap()), q.to_rotation_matrix().into_inner())
}

fn robot_entity(s: &Snapshot) -> &foxglove::messages::SceneEntity {
    s.scene.entities.iter().find(|e| e.id == "robot").expect("entity robot")
}

/// Issue 19 §1: one disc per rotor, centred on the model's rotor position `D + R_d D_j`,
/// flat face normal to `z_d`, diameter `2 · 0.4 d`, coloured by spin sign.
#[test]
fn rotor_discs_sit_on_the_model_rotors_coloured_by_spin() {
    for file in robot_files() {
        let s = snapshot(&file);
        let robot = &s.model.name;
        let frames = rotor_frames(&s);
        let discs = &robot_entity(&s).cylinders;
        assert_eq!(discs.len(), 4 * s.model.drones.len(), "{robot}: one disc per rotor");
        for (i, d) in s.model.drones.iter().enumerate() {
            let (r, o) = &frames[i];
            for j in 0..4 {
                let c = &discs[4 * i + j];
                let (p, rc) = pose_of(c.pose.as_ref().unwrap());
                let want = o + r * d.rotors.positions[j];
                // The model's rotor: d/√2 from D, in the rotor plane.
                let local = d.rotors.positions[j];
                assert!((local.norm() - d.rotors.params.d / 2f64.sqrt()).abs() < 1e-12 && local[2] == 0.0);
                assert!(
                    (p - want).norm() < 1e-6,
                    "{robot} drone {} rotor {}: disc at {p:?}, model rotor at {want:?}",
                    d.name,
                    j + 1
                );
                let axis = rc.column(2).into_owned();
                assert!(
                    (axis - r.column(2)).norm() < 1e-6,
                    "{robot} drone {} rotor {}: disc axis {axis:?}, z_d {:?}",
                    d.name,
                    j + 1,
                    r.column(2)
                );
                let size = vec3(c.size.as_ref().unwrap());
                let dia = 2.0 * 0.4 * d.rotors.params.d;
                assert!((size[0] - dia).abs() < 1e-12 && (size[1] - dia).abs() < 1e-12 && size[2] < 0.1 * dia);
                let col = c.color.as_ref().unwrap();
                let want_col = if d.rotors.params.spin[j] > 0 {
                    fpr_sim::log::SPIN_DIRECT_COLOR
                } else {
                    fpr_sim::log::SPIN_OPPOSITE_COLOR
                };
                assert_eq!(
                    (col.r, col.g, col.b),
                    want_col,
                    "{robot} drone {} rotor {}",
                    d.name,
                    j + 1
                );
            }
        }
        // Both spin senses are shown (each quadrotor has two of each).
        let senses: std::collections::BTreeSet<_> = discs
            .iter()
            .map(|c| (c.color.as_ref().unwrap().r * 1e3) as i64)
            .collect();
        assert_eq!(senses.len(), 2, "{robot}: two disc colours");
    }
}

/// Issue 19 §1: each drone's thrust as an arrow from `D` along `z_d`, of length
/// `THRUST_ARROW_SCALE` × the thrust the log's `/rotors` gives for the step the scene
/// shows (`s_i k_t Σ ω_j²`, the plant's `k_t`); near hover the thrusts' vertical
/// components carry the robot's weight.
#[test]
fn thrust_arrows_are_the_logged_thrusts_along_z_d() {
    use fpr_core::model::Attachment;
    use fpr_sim::log::THRUST_ARROW_SCALE;
    for file in robot_files() {
        let s = snapshot(&file);
        let robot = &s.model.name;
        let frames = rotor_frames(&s);
        let arrows = &robot_entity(&s).arrows;
        assert_eq!(arrows.len(), s.model.drones.len(), "{robot}: one arrow per drone");
        let mut lift = 0.0;
        for (i, d) in s.model.drones.iter().enumerate() {
            let (r, o) = &frames[i];
            let a = &arrows[i];
            let (p, ra) = pose_of(a.pose.as_ref().unwrap());
            let w2: f64 = (1..=4)
                .map(|j| s.rotors[&format!("{}_omega_{j}", d.name)].powi(2))
                .sum();
            let thrust = s.rotors[&format!("{}_kt_scale", d.name)] * d.rotors.params.k_t * w2;
            let length = a.shaft_length + a.head_length;
            assert!((p - o).norm() < 1e-6, "{robot} {}: arrow tail {p:?}, D {o:?}", d.name);
            let dir = ra.column(0).into_owned();
            assert!(
                (dir - r.column(2)).norm() < 1e-6,
                "{robot} {}: arrow along {dir:?}, z_d {:?}",
                d.name,
                r.column(2)
            );
            assert!(
                (length - THRUST_ARROW_SCALE * thrust).abs() < 1e-9,
                "{robot} {}: arrow {length} m, {THRUST_ARROW_SCALE} m/N × {thrust} N",
                d.name
            );
            assert!(a.head_length > 0.0 && a.shaft_length > a.head_length);
            lift += thrust * r[(2, 2)];
        }
        let mass: f64 = s.model.bodies.iter().map(|b| b.inertia.mass).sum::<f64>()
            + s.model
                .drones
                .iter()
                .filter(|d| matches!(d.attachment, Attachment::Spherical { .. }))
                .map(|d| d.mass)
                .sum::<f64>();
        let weight = mass * s.model.gravity.norm();
        assert!(
            (lift / weight - 1.0).abs() < 0.25,
            "{robot}: vertical thrust {lift} N against a weight of {weight} N at t = {} s",
            s.t_ns as f64 * 1e-9
        );
    }
}

/// Issue 19 §1 (each rotor's thrust): entity `rotor_thrust` holds one arrow per rotor, its
/// tail on the model's rotor position `D + R_d D_j`, along `z_d`, of length
/// `THRUST_ARROW_SCALE` × `s_i k_t ω_j²` from the log's `/rotors`; a drone's four add up to
/// its own arrow in `robot`.
#[test]
fn rotor_arrows_are_each_rotors_logged_thrust() {
    use fpr_sim::log::THRUST_ARROW_SCALE;
    for file in robot_files() {
        let s = snapshot(&file);
        let robot = &s.model.name;
        let frames = rotor_frames(&s);
        let e = s
            .scene
            .entities
            .iter()
            .find(|e| e.id == "rotor_thrust")
            .unwrap_or_else(|| panic!("{robot}: no entity rotor_thrust"));
        assert_eq!(e.arrows.len(), 4 * s.model.drones.len(), "{robot}: one arrow per rotor");
        let drone_arrows = &robot_entity(&s).arrows;
        for (i, d) in s.model.drones.iter().enumerate() {
            let (r, o) = &frames[i];
            let mut sum = 0.0;
            for j in 0..4 {
                let a = &e.arrows[4 * i + j];
                let (p, ra) = pose_of(a.pose.as_ref().unwrap());
                let centre = o + r * d.rotors.positions[j];
                assert!(
                    (p - centre).norm() < 1e-6,
                    "{robot} {} rotor {j}: tail {p:?}, rotor {centre:?}",
                    d.name
                );
                assert!(
                    (ra.column(0).into_owned() - r.column(2)).norm() < 1e-6,
                    "{robot}: along z_d"
                );
                let w = s.rotors[&format!("{}_omega_{}", d.name, j + 1)];
                let thrust = s.rotors[&format!("{}_kt_scale", d.name)] * d.rotors.params.k_t * w * w;
                let length = a.shaft_length + a.head_length;
                assert!(
                    (length - THRUST_ARROW_SCALE * thrust).abs() < 1e-9,
                    "{robot} {} rotor {j}: arrow {length} m, thrust {thrust} N",
                    d.name
                );
                sum += length;
            }
            let whole = drone_arrows[i].shaft_length + drone_arrows[i].head_length;
            assert!(
                (sum - whole).abs() < 1e-9,
                "{robot} {}: rotors {sum} m, drone {whole} m",
                d.name
            );
        }
    }
}

/// Issue 19 §1: the reference path is one line strip per reference point (the platform
/// or joint ① position `x y z`, or the two-drone joint points `y1 z1`, `y2 z2` in the
/// plane x = 0), sampled every `PATH_SAMPLE_PERIOD` over the flight: its points equal
/// the `/reference` the controller was given at those ticks, and it is written again
/// `PATH_REPEAT_PERIOD` later.
#[test]
fn reference_path_is_the_reference_at_its_samples() {
    use fpr_sim::log::{PATH_REPEAT_PERIOD, PATH_SAMPLE_PERIOD};
    for file in robot_files() {
        let log = flight_log(&file, 1.1);
        let robot = &log.model.name;
        let with_path: Vec<(u64, &foxglove::messages::SceneEntity)> = log
            .scenes
            .iter()
            .filter_map(|(t, s)| s.entities.iter().find(|e| e.id == "reference_path").map(|e| (*t, e)))
            .collect();
        let first = log.scenes.keys().next().unwrap();
        assert_eq!(with_path[0].0, *first, "{robot}: the path comes with the first update");
        assert_eq!(
            with_path.len(),
            2,
            "{robot}: path written at {:?}",
            with_path.iter().map(|p| p.0).collect::<Vec<_>>()
        );
        let gap = (with_path[1].0 - with_path[0].0) as f64 * 1e-9;
        assert!(
            (gap - PATH_REPEAT_PERIOD).abs() < 1.5 * log.dt,
            "{robot}: path repeated after {gap} s"
        );
        let path = with_path[0].1;
        let every = (PATH_SAMPLE_PERIOD / log.dt).round() as u64;
        let ticks = (log.duration / log.dt).round() as u64;
        let n = (ticks / every + 1) as usize;
        let dt_ns = (log.dt * 1e9).round() as u64;
        // The reference's points by name, as the module documentation says.
        let r0 = log.reference.values().next().unwrap();
        let points = |r: &Fields| -> Vec<[f64; 3]> {
            let g = |n: &str| r.get(n).copied();
            if g("x").is_some() || g("y").is_some() || g("z").is_some() {
                vec![[g("x").unwrap_or(0.0), g("y").unwrap_or(0.0), g("z").unwrap_or(0.0)]]
            } else {
                vec![[0.0, r["y1"], r["z1"]], [0.0, r["y2"], r["z2"]]]
            }
        };
        let k = points(r0).len();
        assert_eq!(path.lines.len(), k, "{robot}: one strip per reference point");
        let mut compared = 0;
        for (j, strip) in path.lines.iter().enumerate() {
            assert_eq!(strip.r#type, foxglove::messages::line_primitive::Type::LineStrip as i32);
            assert_eq!(strip.points.len(), n, "{robot}: {n} samples");
            for (s, p) in strip.points.iter().enumerate() {
                let t_ns = s as u64 * every * dt_ns;
                if let Some(r) = log.reference.get(&t_ns) {
                    let want = points(r)[j];
                    let got = [p.x, p.y, p.z];
                    assert!(
                        dist(&got, &want) < 3e-9,
                        "{robot}: path point {s} of strip {j}: {got:?}, /reference at {} s: {want:?}",
                        t_ns as f64 * 1e-9
                    );
                    compared += 1;
                }
            }
        }
        // Every sample but the one at the end of the flight (no tick there) is checked.
        assert_eq!(compared, k * (n - 1), "{robot}");
        // The path moves or the reference is a hover: either way not all one point
        // unless /reference is constant too.
        let moving = log.reference.values().any(|r| points(r) != points(r0));
        let drawn_moving = path.lines[0].points.windows(2).any(|w| w[0] != w[1]);
        assert_eq!(moving, drawn_moving, "{robot}");
    }
}
