//! Kinematics against independent references: finite differences of forward
//! kinematics, the thesis's closed forms (E2.1, E3.16–E3.17, E3.24, E3.29).

mod common;
use common::{Rng, data, random_state, robot};
use fpr_core::decoupled;
use fpr_core::kinematics::{body_point, forward_kinematics, joint_jacobians, point_jacobian, update};
use fpr_core::rotation::{bryant_xyz, zyx, zyx_angles};
use fpr_core::two_drone::joint_frame;
use fpr_core::{Data, Model};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// Position of drone i's joint point and the rotation of its carrying body at q.
fn joint_pose(m: &Model, d: &mut Data, q: &[f64], i: usize) -> (Vector3<f64>, Matrix3<f64>) {
    forward_kinematics(m, d, q).unwrap();
    let dr = &m.drones[i];
    (
        body_point(d, dr.joint_body, &dr.joint_point),
        d.rotations[dr.joint_body],
    )
}

fn axpy(q: &[f64], h: f64, dir: &[f64]) -> Vec<f64> {
    q.iter().zip(dir).map(|(a, b)| a + h * b).collect()
}

#[test]
fn joint_jacobians_and_jdot_qdot_match_finite_differences() {
    for name in ["three_drones", "two_drones_sim", "two_drones_prototype"] {
        let m = robot(name);
        let mut d = data(&m);
        let mut rng = Rng(0x1234_5678 ^ name.len() as u64);
        for _ in 0..5 {
            let (q, qd) = random_state(&m, &mut rng, 1.0);
            update(&m, &mut d, &q, &qd).unwrap();
            joint_jacobians(&m, &mut d);
            let h = 1e-6;
            for i in 0..m.n_drones() {
                let jac = d.joint_jacobians[i].clone();
                let jdqd = d.joint_jdot_qdot[i];
                let mut scratch = data(&m);
                // Velocity: d/dt p(q + t q̇) and the angular velocity from R.
                let (pp, rp) = joint_pose(&m, &mut scratch, &axpy(&q, h, &qd), i);
                let (pm, rm) = joint_pose(&m, &mut scratch, &axpy(&q, -h, &qd), i);
                let (p0, r0) = joint_pose(&m, &mut scratch, &q, i);
                let v_fd = (pp - pm) / (2.0 * h);
                let wx = (rp - rm) / (2.0 * h) * r0.transpose();
                let w_fd = Vector3::new(wx[(2, 1)], wx[(0, 2)], wx[(1, 0)]);
                let t = &jac * nalgebra::DVector::from_column_slice(&qd);
                for k in 0..3 {
                    assert!(
                        (t[k] - v_fd[k]).abs() < 1e-6,
                        "{name} drone {i} v[{k}] {} vs {}",
                        t[k],
                        v_fd[k]
                    );
                    assert!((t[3 + k] - w_fd[k]).abs() < 1e-6, "{name} drone {i} w[{k}]");
                }
                // Acceleration along q(t) = q + t q̇ (q̈ = 0): second difference of p.
                let hh = 1e-4;
                let (pp, _) = joint_pose(&m, &mut scratch, &axpy(&q, hh, &qd), i);
                let (pm, _) = joint_pose(&m, &mut scratch, &axpy(&q, -hh, &qd), i);
                let a_fd = (pp - 2.0 * p0 + pm) / (hh * hh);
                for k in 0..3 {
                    assert!(
                        (jdqd[k] - a_fd[k]).abs() < 1e-5 * (1.0 + a_fd.norm()),
                        "{name} drone {i} a[{k}] {} vs {}",
                        jdqd[k],
                        a_fd[k]
                    );
                }
                // Angular part of J̇q̇ against the derivative of J_ω q̇ along the path.
                let mut dp = data(&m);
                let mut dm = data(&m);
                let mut jp = DMatrix::zeros(6, m.nq());
                let mut jm = DMatrix::zeros(6, m.nq());
                forward_kinematics(&m, &mut dp, &axpy(&q, h, &qd)).unwrap();
                forward_kinematics(&m, &mut dm, &axpy(&q, -h, &qd)).unwrap();
                let bp = body_point(&dp, m.drones[i].joint_body, &m.drones[i].joint_point);
                let bm = body_point(&dm, m.drones[i].joint_body, &m.drones[i].joint_point);
                point_jacobian(&m, &dp, m.drones[i].joint_body, &bp, &mut jp);
                point_jacobian(&m, &dm, m.drones[i].joint_body, &bm, &mut jm);
                let jdot_fd = (jp - jm) / (2.0 * h) * nalgebra::DVector::from_column_slice(&qd);
                for k in 0..6 {
                    assert!((jdqd[k] - jdot_fd[k]).abs() < 1e-5, "{name} drone {i} jdot[{k}]");
                }
            }
        }
    }
}

#[test]
fn virtual_chain_t2_1_places_the_platform_with_bryant_angles() {
    let m = robot("three_drones");
    let mut d = data(&m);
    let p = m.body_index("P").unwrap();
    let mut rng = Rng(99);
    for _ in 0..20 {
        let (q, _) = random_state(&m, &mut rng, 1.2);
        forward_kinematics(&m, &mut d, &q).unwrap();
        // q = [x y z φ θ ψ …], E2.1: R_p = R_x(φ)R_y(θ)R_z(ψ).
        assert!((d.positions[p] - Vector3::new(q[0], q[1], q[2])).norm() < 1e-14);
        let r = bryant_xyz(&Vector3::new(q[3], q[4], q[5]));
        assert!((d.rotations[p] - r).norm() < 1e-14, "{}", d.rotations[p] - r);
    }
}

#[test]
fn three_drone_legs_follow_t3_1_and_the_sign_convention() {
    let m = robot("three_drones");
    let mut d = data(&m);
    let mut q = vec![0.0; 9];
    let g = [0.0, 2.0 * std::f64::consts::PI / 3.0, -2.0 * std::f64::consts::PI / 3.0];
    for (i, qi) in [0.3, -0.4, 0.9].iter().enumerate() {
        q[6 + i] = *qi;
    }
    forward_kinematics(&m, &mut d, &q).unwrap();
    for i in 0..3 {
        let b = m.drones[i].joint_body;
        let (s, c) = g[i].sin_cos();
        // R_i at ℓ_p [cos γ, sin γ, 0], axis [sin γ, −cos γ, 0] (SPEC §9).
        assert!((d.positions[b] - Vector3::new(0.1 * c, 0.1 * s, 0.0)).norm() < 1e-14);
        assert!((d.rotations[b].column(2) - Vector3::new(s, -c, 0.0)).norm() < 1e-14);
        // O_i at 0.8 m along the leg; q_i > 0 raises the drone.
        let o = body_point(&d, b, &m.drones[i].joint_point);
        let qi = q[6 + i];
        let expect = Vector3::new(c * (0.1 + 0.8 * qi.cos()), s * (0.1 + 0.8 * qi.cos()), 0.8 * qi.sin());
        assert!((o - expect).norm() < 1e-14, "leg {i}: {o} vs {expect}");
    }
}

#[test]
fn two_drone_frames_satisfy_e3_16_and_e3_17() {
    for name in ["two_drones_sim", "two_drones_prototype"] {
        let m = robot(name);
        let mut d = data(&m);
        let mut rng = Rng(7);
        let (b1, d1, d2) = (
            m.body_index("B1").unwrap(),
            m.body_index("D1").unwrap(),
            m.body_index("D2").unwrap(),
        );
        let ix = |n: &str| m.coordinate_index(n).unwrap();
        for _ in 0..20 {
            let (q, _) = random_state(&m, &mut rng, 1.2);
            forward_kinematics(&m, &mut d, &q).unwrap();
            let (psi, theta, phi) = (q[ix("psi")], q[ix("theta")], q[ix("phi")]);
            // F' (B1): origin (x, y, z), R = R_z(ψ)R_y(θ)R_x(φ).
            let (r, o) = joint_frame(&d, b1);
            assert!((o - Vector3::new(q[ix("x")], q[ix("y")], q[ix("z")])).norm() < 1e-14);
            assert!((r - zyx(psi, theta, phi)).norm() < 1e-13);
            // E3.17: ψ_1 = ψ_2 = ψ, θ_1 = θ_2 = θ, φ_2 = φ + q2 + q3.
            let (r1, o1) = joint_frame(&d, d1);
            assert!((o1 - o).norm() < 1e-14);
            assert!((r1 - zyx(psi, theta, q[ix("phi1")])).norm() < 1e-13);
            let (r2, _) = joint_frame(&d, d2);
            let phi2 = phi + q[ix("q2")] + q[ix("q3")];
            assert!((r2 - zyx(psi, theta, phi2)).norm() < 1e-13);
            let a2 = zyx_angles(&r2);
            assert!((a2[0] - psi).abs() < 1e-12 && (a2[1] - theta).abs() < 1e-12);
            // Drone 1's centre of mass lies towards +y_1 (MX_D1 > 0, SPEC §9 on T3.3).
            let com = body_point(&d, d1, &(m.bodies[d1].inertia.ms / m.bodies[d1].inertia.mass));
            assert!((com - o1).dot(&r1.column(1)) > 0.24);
        }
    }
}

#[test]
fn two_drone_jp_matches_e3_29_and_j1_matches_e3_24() {
    for name in ["two_drones_sim", "two_drones_prototype"] {
        let m = robot(name);
        let mut d = data(&m);
        let (l1, l2) = if name == "two_drones_sim" {
            (0.856, 0.856)
        } else {
            (0.356, 0.856)
        };
        let mut rng = Rng(3);
        let ix = |n: &str| m.coordinate_index(n).unwrap();
        for _ in 0..10 {
            let (mut q, qd) = random_state(&m, &mut rng, 1.5);
            // The planar model of §3.2.4 holds in the plane x = 0, θ = ψ = 0.
            for c in ["x", "psi", "theta"] {
                q[ix(c)] = 0.0;
            }
            let eta: [f64; 0] = [];
            decoupled::evaluate(&m, &mut d, &q, &qd, &eta, &eta).unwrap();
            let (phi, q2) = (q[ix("phi")], q[ix("q2")]);
            let (s1, c1) = phi.sin_cos();
            let (s12, c12) = (phi + q2).sin_cos();
            let jp = DMatrix::from_row_slice(
                4,
                4,
                &[
                    1.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                    0.0,
                    0.0,
                    1.0,
                    0.0,
                    -l1 * s1 - l2 * s12,
                    -l2 * s12,
                    0.0,
                    1.0,
                    l1 * c1 + l2 * c12,
                    l2 * c12,
                ],
            );
            assert!((&d.j_p - &jp).norm() < 1e-13, "{name}: {} vs {}", d.j_p, jp);
        }
        // J_1 rows 1–3 of E3.24 (any ψ, θ) through the joint-frame Jacobian.
        for _ in 0..10 {
            let (q, _) = random_state(&m, &mut rng, 1.2);
            forward_kinematics(&m, &mut d, &q).unwrap();
            let mut j1 = DMatrix::zeros(6, m.nq());
            fpr_core::two_drone::joint_frame_jacobian(&m, &d, m.body_index("D1").unwrap(), &mut j1);
            let (sp, cp) = q[ix("psi")].sin_cos();
            let (st, ct) = q[ix("theta")].sin_cos();
            let (sf, cf) = q[ix("phi1")].sin_cos();
            let rows = [
                [sp * ct, cp * ct, -st],
                [sp * st * sf + cp * cf, cp * st * sf - sp * cf, ct * sf],
                [sp * st * cf - cp * sf, cp * st * cf + sp * sf, ct * cf],
            ];
            for r in 0..3 {
                for c in 0..3 {
                    assert!((j1[(r, c)] - rows[r][c]).abs() < 1e-13);
                }
                for c in 3..m.nq() {
                    assert!(j1[(r, c)].abs() < 1e-13, "O1 moves only with the platform translation");
                }
            }
            // Angular rows 4–6 of E3.24: ω_1 in F_1 = [φ̇1 − Sθ ψ̇, …].
            assert!((j1[(3, ix("phi1"))] - 1.0).abs() < 1e-13 && (j1[(3, ix("psi"))] + st).abs() < 1e-13);
            assert!((j1[(4, ix("psi"))] - sf * ct).abs() < 1e-13 && (j1[(4, ix("theta"))] - cf).abs() < 1e-13);
            assert!((j1[(5, ix("psi"))] - cf * ct).abs() < 1e-13 && (j1[(5, ix("theta"))] + sf).abs() < 1e-13);
        }
    }
}

#[test]
fn direct_passive_jacobian_is_the_joint_jacobians_one_to_the_bit() {
    // decoupled::passive_jacobian_direct (J_p from the motion subspaces) against
    // joint_jacobians + passive_jacobian (the full 6 × n_q Jacobians first), with J̇_i q̇
    // and the joint points, on every shipped robot with J_p and random states.
    let mut rng = Rng(13);
    for name in ["two_drones_sim", "two_drones_prototype", "three_drones"] {
        let m = robot(name);
        let (mut a, mut b) = (data(&m), data(&m));
        for _ in 0..20 {
            let (q, qd) = random_state(&m, &mut rng, 1.0);
            update(&m, &mut a, &q, &qd).unwrap();
            update(&m, &mut b, &q, &qd).unwrap();
            joint_jacobians(&m, &mut a);
            decoupled::passive_jacobian(&m, &mut a);
            b.j_p.fill(f64::NAN); // every entry must be written
            decoupled::passive_jacobian_direct(&m, &mut b);
            assert_eq!(a.j_p, b.j_p, "{name}");
            assert_eq!(a.joint_points, b.joint_points, "{name}");
            assert_eq!(a.joint_jdot_qdot, b.joint_jdot_qdot, "{name}");
        }
    }
}
