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

/// One `/scene` update of a short flight, with the plant's `/truth` and the `/rotors`
/// record of the same instant (log time, ns), decoded from the MCAP log.
struct Snapshot {
    /// The plant's robot (what the scene must draw).
    model: fpr_core::Model,
    scene: foxglove::messages::SceneUpdate,
    /// `/truth` fields by name (SI units).
    truth: std::collections::BTreeMap<String, f64>,
    /// Log time of the snapshot, ns.
    t_ns: u64,
}

/// A 50 ms `fpr fly`-style flight of `robots/<file>` (its default scenario, as `fpr fly
/// ROBOT` picks it), logged at every tick, and the last `/scene` with its `/truth`.
fn snapshot(file: &std::path::Path) -> Snapshot {
    use std::collections::BTreeMap;
    let src = fpr_sim::scenario::robot_source(file.to_str().unwrap()).unwrap();
    let (m, _) = fpr_core::parse::load_str(&src.text, &src.name).unwrap();
    let name = Scenario::default_for_robot(&m.name).unwrap_or_else(|| panic!("{}: no default scenario", m.name));
    let mut sc = Scenario::load(name).unwrap();
    sc.robot = src;
    sc.duration = Some(0.05);
    sc.log_every = 1;
    let mut sim = Simulation::new(sc).unwrap();
    let mut buf = Cursor::new(Vec::new());
    fpr_sim::run::fly(&mut sim, Some(&mut buf), false).unwrap();
    let bytes = buf.into_inner();
    let json = |data: &[u8]| -> BTreeMap<String, f64> {
        let v: serde_json::Value = serde_json::from_slice(data).unwrap();
        v.as_object()
            .unwrap()
            .iter()
            .map(|(k, x)| (k.clone(), x.as_f64().unwrap_or(f64::NAN)))
            .collect()
    };
    let (mut scenes, mut truths) = (BTreeMap::new(), BTreeMap::new());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let t = m.log_time;
        match m.channel.topic.as_str() {
            SCENE_TOPIC => {
                let s = <foxglove::messages::SceneUpdate as foxglove::Decode>::decode(&m.data[..]).unwrap();
                scenes.insert(t, s);
            }
            "/truth" => {
                truths.insert(t, json(&m.data));
            }
            _ => {}
        }
    }
    let (&t_ns, scene) = scenes
        .iter()
        .rev()
        .find(|(t, _)| truths.contains_key(t))
        .expect("a /scene with a /truth at the same log time");
    Snapshot {
        model: sim.plant_model.clone(),
        scene: scene.clone(),
        truth: truths.remove(&t_ns).unwrap(),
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

/// Issue 19 §1: for every robot file, every drone centre (fpr-core's forward kinematics
/// at the logged `/truth`, not the plant's poses) is joined to the root through drawn
/// segments, and every segment the model implies is drawn between the model's points.
#[test]
fn every_robot_file_is_drawn_as_one_body_with_the_model_lengths() {
    let mut failures = Vec::new();
    for file in robot_files() {
        let s = snapshot(&file);
        let robot = s.model.name.clone();
        let t = s.t_ns as f64 * 1e-9;
        let segs = drawn_segments(&s.scene, "robot");
        let e = expected(&s);
        let (nodes, comp) = graph(&segs);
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
                "{robot} at t = {t} s: no drawn segment reaches the root {:?} (nearest drawn point {:.3e} m away)",
                e.root,
                nearest(&e.root)
            ));
        }
        let mut joined = 0;
        for (name, c) in &e.centres {
            match (node_of(c), root) {
                (None, _) => failures.push(format!(
                    "{robot} at t = {t} s: no drawn segment reaches the centre of drone {name} at {c:?} (nearest drawn point {:.3e} m away)",
                    nearest(c)
                )),
                (Some(n), Some(r)) if comp[n] != comp[r] => failures.push(format!(
                    "{robot} at t = {t} s: drone {name}'s centre {c:?} is drawn but not joined to the root {:?}",
                    e.root
                )),
                (Some(_), Some(_)) => joined += 1,
                (Some(_), None) => {}
            }
        }
        let mut found = 0;
        for (what, a, b, len) in &e.segments {
            let hit = segs.iter().find(|(p, q)| {
                (dist(p, a) < MATCH && dist(q, b) < MATCH) || (dist(p, b) < MATCH && dist(q, a) < MATCH)
            });
            match hit {
                None => failures.push(format!("{robot} at t = {t} s: segment {what} ({len} m) not drawn")),
                Some((p, q)) if (dist(p, q) - len).abs() > 2.0 * MATCH => {
                    failures.push(format!("{robot}: {what}: drawn {} m, model {len} m", dist(p, q)))
                }
                Some(_) => found += 1,
            }
        }
        eprintln!(
            "{robot}: {} drawn segments ({} nodes, {} components); {found}/{} model segments drawn; {joined}/{} drone centres joined to the root",
            segs.len(),
            nodes.len(),
            {
                let mut c = comp.clone();
                c.sort();
                c.dedup();
                c.len()
            },
            e.segments.len(),
            e.centres.len()
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
