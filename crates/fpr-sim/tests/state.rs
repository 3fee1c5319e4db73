//! The plant reads back the state it was given, and its bodies and rotor frames sit
//! where fpr-core's forward kinematics puts them.

mod common;
use common::*;
use fpr_core::rotation::bryant_xyz;
use fpr_core::{Data, full_model, kinematics};
use fpr_sim::Plant;
use nalgebra::{Isometry3, Vector3};

#[test]
fn state_after_construction_reproduces_q0_qd0() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    for name in ROBOTS {
        let m = robot(name);
        for trial in 0..20 {
            let (q, qd, eta, etad) = random_state(&m, &mut rng, 1.2, 2.0);
            let p = Plant::new(&m, &q, &qd, &eta, &etad).unwrap();
            let s = p.state().clone();
            let (eq, eqd) = (max_abs_diff(&s.q, &q), max_abs_diff(&s.qd, &qd));
            let (ee, eed) = (max_abs_diff(&s.eta, &eta), max_abs_diff(&s.eta_dot, &etad));
            eprintln!("{name} #{trial}: |Δq| {eq:.1e} |Δq̇| {eqd:.1e} |Δη| {ee:.1e} |Δη̇| {eed:.1e}");
            assert!(
                eq < 1e-12 && eqd < 1e-12 && ee < 1e-12 && eed < 1e-12,
                "{name}: {s:?}\nq {q:?}\nqd {qd:?}"
            );
            // Ground truth poses against fpr-core's forward kinematics.
            let mut d = Data::new(&m);
            kinematics::forward_kinematics(&m, &mut d, &q).unwrap();
            for k in 0..m.bodies.len() {
                if let Some(pose) = p.body_pose(k) {
                    let r = pose.rotation.to_rotation_matrix().into_inner();
                    assert!(
                        (r - d.rotations[k]).norm() < 1e-12,
                        "{name}: rotation of {}",
                        m.bodies[k].name
                    );
                    assert!((pose.translation.vector - d.positions[k]).norm() < 1e-12);
                }
            }
            if m.n_spherical() == 0 {
                for i in 0..m.n_drones() {
                    let (r, o) = full_model::rotor_frame(&m, &d, i).unwrap();
                    let f = p.rotor_frame(i);
                    assert!((f.rotation.to_rotation_matrix().into_inner() - r).norm() < 1e-12);
                    assert!((f.translation.vector - o).norm() < 1e-12);
                }
            }
        }
    }
}

fn assert_poses_match_model(name: &str, m: &fpr_core::Model, p: &Plant, q: &[f64], eta: &[f64], tol: f64) {
    let mut d = Data::new(m);
    kinematics::forward_kinematics(m, &mut d, q).unwrap();
    let close = |pose: &Isometry3<f64>, r: &nalgebra::Matrix3<f64>, o: &Vector3<f64>| {
        (pose.rotation.to_rotation_matrix().into_inner() - r).norm() < tol && (pose.translation.vector - o).norm() < tol
    };
    for k in 0..m.bodies.len() {
        if let Some(pose) = p.body_pose(k) {
            assert!(
                close(&pose, &d.rotations[k], &d.positions[k]),
                "{name}: pose of {} differs from FK(state)",
                m.bodies[k].name
            );
        }
    }
    let mut s = 0;
    for i in 0..m.n_drones() {
        let (r, o) = match full_model::rotor_frame(m, &d, i) {
            Some(f) => f,
            None => {
                let e = Vector3::new(eta[3 * s], eta[3 * s + 1], eta[3 * s + 2]);
                s += 1;
                let jp = kinematics::body_point(&d, m.drones[i].joint_body, &m.drones[i].joint_point);
                (bryant_xyz(&e), jp)
            }
        };
        assert!(
            close(&p.rotor_frame(i), &r, &o),
            "{name}: rotor frame {i} differs from the model's"
        );
        let pos = p.rotor_positions(i);
        for j in 0..4 {
            let expect = o + r * m.drones[i].rotors.positions[j];
            assert!((pos[j] - expect).norm() < tol);
        }
    }
}

#[test]
fn poses_after_motion_match_the_model_at_the_read_state() {
    let mut rng = Rng(0x51afd7ed558ccd);
    for name in ROBOTS {
        let m = robot(name);
        let (q, qd, eta, etad) = random_state(&m, &mut rng, 1.0, 2.0);
        let mut p = Plant::new(&m, &q, &qd, &eta, &etad).unwrap();
        for i in 0..m.n_drones() {
            let r = &m.drones[i].rotors.params;
            p.set_rotor_speeds(
                i,
                core::array::from_fn(|j| r.speed_min + (r.speed_max - r.speed_min) * (0.3 + 0.1 * j as f64)),
            );
        }
        // 0.5 s of tumbling flight: the root coordinates come from Newton iterations,
        // far from the initial seed; angles keep unwrapping continuously.
        for k in 0..500 {
            p.step(1e-3);
            if k % 50 == 49 {
                let s = p.state().clone();
                assert!(p.readout_error() < 1e-12, "{name}: readout error {}", p.readout_error());
                assert_poses_match_model(name, &m, &p, &s.q, &s.eta, 1e-10);
            }
        }
        let s = p.state().clone();
        eprintln!("{name}: after 0.5 s q = {:?}", s.q);
        assert!(max_abs_diff(&s.q, &q) > 0.1, "{name}: the robot did not move");
    }
}

#[test]
fn wrong_lengths_are_refused_and_the_multibody_has_the_model_dofs() {
    let m = robot("three_drones");
    let z = vec![0.0; 9];
    let e = Plant::new(&m, &z[..8], &z, &z, &z).unwrap_err();
    assert_eq!(e.to_string(), "q: expected length 9, got 8");
    assert!(Plant::new(&m, &z, &z, &z[..6], &z).is_err());
    // Free root (6) + three legs (1 each) + three spherical drones (3 each).
    assert_eq!(Plant::new(&m, &z, &z, &z, &z).unwrap().ndofs(), 18);
    let m2 = robot("two_drones_prototype");
    let z2 = vec![0.0; m2.nq()];
    // Free root B1 (6) + q2, q3, q4, φ1 — the same count as the model's coordinates.
    let p = Plant::new(&m2, &z2, &z2, &[], &[]).unwrap();
    assert_eq!(p.ndofs(), m2.nq());
    assert_eq!(p.n_links(), 5);
}
