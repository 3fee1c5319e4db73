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
