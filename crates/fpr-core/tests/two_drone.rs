//! Two-drone robot: geometric model round trips through the generic forward
//! kinematics in both assembly modes, the thesis's E3.20 (corrected), joint rates
//! from finite-difference twists (E3.25), and the offset allocation E3.49.

mod common;
use common::{Rng, data, random_state, robot};
use fpr_core::allocation::wrench_map_at;
use fpr_core::full_model::{self, rotor_frame};
use fpr_core::kinematics::forward_kinematics;
use fpr_core::two_drone::{AssemblyMode, GeometryError, Layout, geometric_model, joint_rates};
use nalgebra::{Matrix3, Matrix6x4, Vector3};
use std::f64::consts::PI;

fn wrap(a: f64) -> f64 {
    a.sin().atan2(a.cos())
}

#[test]
fn geometric_model_round_trips_forward_kinematics_in_both_modes() {
    for name in ["two_drones_sim", "two_drones_prototype"] {
        let m = robot(name);
        let layout = Layout::from_model(&m).expect("two-drone layout");
        let mut d = data(&m);
        let mut rng = Rng(31);
        let mut seen = [0, 0];
        for _ in 0..200 {
            let (mut q, _) = random_state(&m, &mut rng, 1.3);
            q[6] = q[6].signum() * (0.05 + 2.2 * q[6].abs()); // 0.05 < |q2| < 2.9: away from kπ
            forward_kinematics(&m, &mut d, &q).unwrap();
            let (r1, d1) = rotor_frame(&m, &d, 0).unwrap();
            let (r2, d2) = rotor_frame(&m, &d, 1).unwrap();
            let poses = layout.poses_from_rotor_frames(&r1, &d1, &r2, &d2);
            let mode = if q[6] > 0.0 {
                AssemblyMode::Positive
            } else {
                AssemblyMode::Negative
            };
            seen[(q[6] > 0.0) as usize] += 1;
            let sol = geometric_model(&layout.geometry, &poses, mode).unwrap();
            for k in 0..9 {
                assert!(
                    wrap(sol.q[k] - q[k]).abs() < 1e-9,
                    "{name} q[{k}] {} vs {} (q = {q:?})",
                    sol.q[k],
                    q[k]
                );
            }
            assert!(
                wrap(sol.pivot - q[9]).abs() < 1e-9,
                "{name} pivot {} vs {}",
                sol.pivot,
                q[9]
            );
            // The other mode gives the mirror solution: same drones, q2 of the other sign.
            let other = if mode == AssemblyMode::Positive {
                AssemblyMode::Negative
            } else {
                AssemblyMode::Positive
            };
            let alt = geometric_model(&layout.geometry, &poses, other).unwrap();
            assert!(alt.q[6] * q[6] < 0.0);
            let mut qa = q.clone();
            qa[..9].copy_from_slice(&alt.q);
            qa[9] = alt.pivot;
            forward_kinematics(&m, &mut d, &qa).unwrap();
            let (r2a, d2a) = rotor_frame(&m, &d, 1).unwrap();
            assert!((d2a - d2).norm() < 1e-9 && (r2a - r2).norm() < 1e-9);
        }
        assert!(seen[0] > 50 && seen[1] > 50);
    }
}

#[test]
fn geometric_model_agrees_with_corrected_e3_20_and_refuses_unreachable_poses() {
    let m = robot("two_drones_sim");
    let layout = Layout::from_model(&m).unwrap();
    let (l1, l2) = (layout.geometry.l1, layout.geometry.l2);
    assert_eq!((l1, l2), (0.856, 0.856));
    let mut d = data(&m);
    let mut rng = Rng(41);
    for _ in 0..100 {
        let (mut q, _) = random_state(&m, &mut rng, 1.3);
        q[6] = q[6].signum() * (0.1 + 2.0 * q[6].abs());
        forward_kinematics(&m, &mut d, &q).unwrap();
        let (r1, d1) = rotor_frame(&m, &d, 0).unwrap();
        let (r2, d2) = rotor_frame(&m, &d, 1).unwrap();
        let poses = layout.poses_from_rotor_frames(&r1, &d1, &r2, &d2);
        let rp = fpr_core::rotation::zyx(q[3], q[4], 0.0);
        let p = rp.transpose() * (poses.r2 - poses.r1);
        let (dy, dz) = (p[1], p[2]);
        if dy.abs() < 1e-3 {
            continue;
        }
        // E3.20 with D = (−B ± √Δ)/(2A) (the thesis prints −B ± √Δ/(2A)).
        let a = (l1 * l1 - l2 * l2 + dy * dy + dz * dz) / 2.0;
        let (aa, bb, cc) = (dz * dz + dy * dy, -2.0 * a * dz, a * a - l1 * l1 * dy * dy);
        let disc = bb * bb - 4.0 * aa * cc;
        let sols: Vec<(f64, f64)> = [1.0, -1.0]
            .iter()
            .map(|s| (-bb + s * disc.sqrt()) / (2.0 * aa))
            .map(|dd| (a / dy - dz / dy * dd, dd))
            .collect();
        let mode = if q[6] > 0.0 {
            AssemblyMode::Positive
        } else {
            AssemblyMode::Negative
        };
        let sol = geometric_model(&layout.geometry, &poses, mode).unwrap();
        let o2 = (l1 * sol.q[5].cos(), l1 * sol.q[5].sin());
        assert!(
            sols.iter()
                .any(|s| (s.0 - o2.0).abs() < 1e-9 && (s.1 - o2.1).abs() < 1e-9),
            "{sols:?} vs {o2:?}"
        );
    }
    // Drones farther apart than ℓ1 + ℓ2: no assembly.
    let poses = fpr_core::two_drone::DronePoses {
        r1: Vector3::zeros(),
        rotation1: Matrix3::identity(),
        r2: Vector3::new(0.0, 2.0, 0.0),
        rotation2: Matrix3::identity(),
    };
    assert!(matches!(
        geometric_model(&layout.geometry, &poses, AssemblyMode::Positive),
        Err(GeometryError::Unreachable(_))
    ));
    let bad = fpr_core::two_drone::DronePoses {
        r1: Vector3::new(f64::NAN, 0.0, 0.0),
        ..poses
    };
    assert_eq!(
        geometric_model(&layout.geometry, &bad, AssemblyMode::Positive),
        Err(GeometryError::NonFinite)
    );
    // Vertically aligned drones (δ_y = 0, where E3.20 divides by zero) still solve.
    let poses = fpr_core::two_drone::DronePoses {
        r2: Vector3::new(0.0, 0.0, 1.2),
        ..poses
    };
    let s = geometric_model(&layout.geometry, &poses, AssemblyMode::Positive).unwrap();
    assert!(s.q[6] > 0.0 && s.q.iter().all(|x| x.is_finite()));
}

#[test]
fn joint_rates_from_drone_twists_invert_e3_24() {
    let m = robot("two_drones_prototype");
    let mut d = data(&m);
    let mut rng = Rng(51);
    for _ in 0..20 {
        let (mut q, qd) = random_state(&m, &mut rng, 1.0);
        q[6] = q[6].signum() * (0.2 + q[6].abs());
        full_model::evaluate(&m, &mut d, &q, &qd).unwrap();
        // Twists of the rotor frames by finite differences of forward kinematics.
        let h = 1e-6;
        let mut twists = Vec::new();
        let mut dp = data(&m);
        let mut dm = data(&m);
        let qp: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a + h * b).collect();
        let qm: Vec<f64> = q.iter().zip(&qd).map(|(a, b)| a - h * b).collect();
        forward_kinematics(&m, &mut dp, &qp).unwrap();
        forward_kinematics(&m, &mut dm, &qm).unwrap();
        for i in 0..2 {
            let (r, _) = rotor_frame(&m, &d, i).unwrap();
            let (rp, op) = rotor_frame(&m, &dp, i).unwrap();
            let (rm, om) = rotor_frame(&m, &dm, i).unwrap();
            let v = r.transpose() * (op - om) / (2.0 * h);
            let wx = r.transpose() * (rp - rm) / (2.0 * h);
            twists.extend_from_slice(&[v[0], v[1], v[2], wx[(2, 1)], wx[(0, 2)], wx[(1, 0)]]);
        }
        let rates = joint_rates(&m, &d, &twists).expect("regular configuration");
        for k in 0..m.nq() {
            assert!((rates[k] - qd[k]).abs() < 1e-6, "q̇[{k}] {} vs {}", rates[k], qd[k]);
        }
    }
    // At the parallel singularity q2 = 0 with arms aligned, JᵀJ loses rank.
    let mut q = vec![0.0; m.nq()];
    q[2] = 1.0;
    full_model::evaluate(&m, &mut d, &q, &vec![0.0; m.nq()]).unwrap();
    let sv = d.j.clone().svd(false, false).singular_values;
    assert!(sv.min() < 1e-12 * sv.max(), "{sv}");
}

#[test]
fn offset_allocation_reproduces_e3_49() {
    // Q_i of E3.49: rotor wrench at the joint frame F_i, from the model's rotor frame.
    let m = robot("two_drones_sim");
    let mut d = data(&m);
    forward_kinematics(&m, &mut d, &vec![0.0; m.nq()]).unwrap();
    let (ld, dd) = ([0.27365, 0.27565], 0.3);
    for i in 0..2 {
        let fpr_core::model::Attachment::Rigid { root, .. } = m.drones[i].attachment else {
            panic!()
        };
        let (rd, o_d) = rotor_frame(&m, &d, i).unwrap();
        let (rf, o_f) = fpr_core::two_drone::joint_frame(&d, root);
        let rot = rf.transpose() * rd;
        let origin = rf.transpose() * (o_d - o_f);
        let q = wrench_map_at(&m.drones[i].rotors, &rot, &origin);
        let (kt, kd, l, h) = (1.5e-5, 5e-7, ld[i], dd / 2.0);
        let r = kd / kt;
        #[rustfmt::skip]
        let expect = if i == 0 {
            Matrix6x4::from_row_slice(&[
                0.0, 0.0, 0.0, 0.0,
                0.0, 0.0, 0.0, 0.0,
                -1.0, -1.0, -1.0, -1.0,
                -l - h, -l + h, -l - h, -l + h,
                -h, h, h, -h,
                -r, -r, r, r,
            ]) * kt
        } else {
            Matrix6x4::from_row_slice(&[
                0.0, 0.0, 0.0, 0.0,
                0.0, 0.0, 0.0, 0.0,
                1.0, 1.0, 1.0, 1.0,
                l - h, l + h, l - h, l + h,
                h, -h, -h, h,
                r, r, -r, -r,
            ]) * kt
        };
        assert!((q - expect).norm() < 1e-15, "drone {i}:\n{q}\n{expect}");
    }
    let _ = PI;
}
