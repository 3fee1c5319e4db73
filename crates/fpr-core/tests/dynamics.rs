//! Dynamics against independent references: the kinetic energy computed body by
//! body from finite-difference velocities of the centres of mass, Lagrange's
//! equations by finite differences, energy conservation, static balance.

mod common;
use common::{Rng, data, random_state, robot};
use fpr_core::decoupled::{self, explicit_lumping, lumped_dynamics, passive_dynamics};
use fpr_core::dynamics::{bias_forces, mass_matrix, rnea};
use fpr_core::kinematics::{forward_kinematics, joint_jacobians, update};
use fpr_core::model::{Attachment, InertiaSet};
use fpr_core::{Data, Model, full_model};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

const SETS: [InertiaSet; 3] = [InertiaSet::Passive, InertiaSet::Lumped, InertiaSet::Full];

fn axpy(q: &[f64], h: f64, dir: &[f64]) -> Vec<f64> {
    q.iter().zip(dir).map(|(a, b)| a + h * b).collect()
}

/// (mass, centre of mass in F_o, ⁰R_k, inertia at G in the body frame).
type MassPoint = (f64, Vector3<f64>, Matrix3<f64>, Matrix3<f64>);

/// Centres of mass (world) and rotations of all bodies of `set` at q, plus lumped points.
fn mass_points(m: &Model, d: &mut Data, set: InertiaSet, q: &[f64]) -> Vec<MassPoint> {
    forward_kinematics(m, d, q).unwrap();
    let mut out = Vec::new();
    for (k, bi) in m.inertias(set).iter().enumerate() {
        if bi.mass > 0.0 {
            let c = d.positions[k] + d.rotations[k] * (bi.ms / bi.mass);
            out.push((bi.mass, c, d.rotations[k], bi.inertia_at_com()));
        }
    }
    out
}

/// Kinetic energy from finite-difference velocities of each body's centre of mass
/// and rotation: Σ ½ m v_G² + ½ ωᵀ I_G ω (no Jacobian involved).
fn kinetic_energy_fd(m: &Model, q: &[f64], qd: &[f64], set: InertiaSet) -> f64 {
    let h = 1e-6;
    let mut d = data(m);
    let p = mass_points(m, &mut d, set, &axpy(q, h, qd));
    let n = mass_points(m, &mut d, set, &axpy(q, -h, qd));
    let z = mass_points(m, &mut d, set, q);
    let mut t = 0.0;
    for ((a, b), c) in p.iter().zip(&n).zip(&z) {
        let v = (a.1 - b.1) / (2.0 * h);
        let wx = (a.2 - b.2) / (2.0 * h) * c.2.transpose();
        let w = Vector3::new(wx[(2, 1)], wx[(0, 2)], wx[(1, 0)]);
        let ig = c.2 * c.3 * c.2.transpose();
        t += 0.5 * c.0 * v.norm_squared() + 0.5 * w.dot(&(ig * w));
    }
    t
}

fn potential(m: &Model, q: &[f64], set: InertiaSet) -> f64 {
    let mut d = data(m);
    mass_points(m, &mut d, set, q)
        .iter()
        .map(|(mass, c, _, _)| -mass * m.gravity.dot(c))
        .sum()
}

fn mass_matrix_at(m: &Model, q: &[f64], set: InertiaSet) -> DMatrix<f64> {
    let mut d = data(m);
    forward_kinematics(m, &mut d, q).unwrap();
    mass_matrix(m, &mut d, set);
    d.mass_matrix.clone()
}

#[test]
fn mass_matrix_is_the_hessian_of_the_kinetic_energy() {
    for name in ["three_drones", "two_drones_sim", "two_drones_prototype"] {
        let m = robot(name);
        let mut rng = Rng(11);
        for set in SETS {
            for _ in 0..3 {
                let (q, _) = random_state(&m, &mut rng, 1.0);
                let mm = mass_matrix_at(&m, &q, set);
                let n = m.nq();
                assert!((&mm - mm.transpose()).norm() < 1e-12);
                let e = |i: usize| -> Vec<f64> { (0..n).map(|k| if k == i { 1.0 } else { 0.0 }).collect() };
                let scale = mm.norm();
                for i in 0..n {
                    let mii = 2.0 * kinetic_energy_fd(&m, &q, &e(i), set);
                    assert!(
                        (mm[(i, i)] - mii).abs() < 1e-7 * scale,
                        "{name} {set:?} M[{i},{i}] {} vs {}",
                        mm[(i, i)],
                        mii
                    );
                    for j in 0..i {
                        let s: Vec<f64> = e(i).iter().zip(e(j)).map(|(a, b)| a + b).collect();
                        let mij = kinetic_energy_fd(&m, &q, &s, set)
                            - kinetic_energy_fd(&m, &q, &e(i), set)
                            - kinetic_energy_fd(&m, &q, &e(j), set);
                        assert!(
                            (mm[(i, j)] - mij).abs() < 1e-7 * scale,
                            "{name} {set:?} M[{i},{j}] {} vs {}",
                            mm[(i, j)],
                            mij
                        );
                    }
                }
                if set != InertiaSet::Passive {
                    // Positive definite on the coordinates that carry mass.
                    let sub: Vec<usize> = if set == InertiaSet::Full {
                        (0..n).collect()
                    } else {
                        m.passive_coordinates.clone()
                    };
                    let mut ms = DMatrix::zeros(sub.len(), sub.len());
                    for (a, &i) in sub.iter().enumerate() {
                        for (b, &j) in sub.iter().enumerate() {
                            ms[(a, b)] = mm[(i, j)];
                        }
                    }
                    let ev = ms.symmetric_eigen().eigenvalues;
                    assert!(ev.min() > 1e-6, "{name} {set:?}: {ev}");
                }
            }
        }
    }
}

#[test]
fn bias_forces_satisfy_lagranges_equations() {
    for name in ["three_drones", "two_drones_sim", "two_drones_prototype"] {
        let m = robot(name);
        let n = m.nq();
        let mut rng = Rng(5);
        for set in SETS {
            for _ in 0..3 {
                let (q, qd) = random_state(&m, &mut rng, 1.0);
                let mut d = data(&m);
                update(&m, &mut d, &q, &qd).unwrap();
                bias_forces(&m, &mut d, set, &qd);
                let c = d.tau.clone();
                let h = 1e-6;
                let qdv = DVector::from_column_slice(&qd);
                // c = Ṁ q̇ − ∂T/∂q + ∂U/∂q.
                let mdot = (mass_matrix_at(&m, &axpy(&q, h, &qd), set) - mass_matrix_at(&m, &axpy(&q, -h, &qd), set))
                    / (2.0 * h);
                let mut lag = &mdot * &qdv;
                for k in 0..n {
                    let mut qp = q.clone();
                    let mut qm = q.clone();
                    qp[k] += h;
                    qm[k] -= h;
                    let tp = 0.5 * qdv.dot(&(mass_matrix_at(&m, &qp, set) * &qdv));
                    let tm = 0.5 * qdv.dot(&(mass_matrix_at(&m, &qm, set) * &qdv));
                    let du = (potential(&m, &qp, set) - potential(&m, &qm, set)) / (2.0 * h);
                    lag[k] += -(tp - tm) / (2.0 * h) + du;
                }
                let scale = 1.0 + c.norm();
                assert!((&c - &lag).norm() < 1e-6 * scale, "{name} {set:?}\n{c}\n{lag}");
                // RNEA with q̈ gives M q̈ + c.
                let qdd = rng.vec(n, 1.0);
                let mut tau = DVector::zeros(n);
                rnea(&m, &mut d, set, &qd, Some(&qdd), true, &mut tau);
                let mm = mass_matrix_at(&m, &q, set);
                assert!((tau - (&mm * DVector::from_column_slice(&qdd) + &c)).norm() < 1e-10 * scale);
            }
        }
    }
}

/// q̈ of the free tree (no gravity, no input): M q̈ = −c.
fn free_acc(m: &Model, d: &mut Data, set: InertiaSet, q: &[f64], qd: &[f64]) -> DVector<f64> {
    update(m, d, q, qd).unwrap();
    mass_matrix(m, d, set);
    let mut tau = DVector::zeros(m.nq());
    rnea(m, d, set, qd, None, false, &mut tau);
    d.mass_matrix
        .clone()
        .cholesky()
        .expect("M positive definite")
        .solve(&(-tau))
}

/// RK4 integration of the free dynamics for 1 s: relative energy drift and the
/// largest drift of the linear momentum (rows x, y, z of M q̇).
fn free_flight_drift(m: &Model, set: InertiaSet, dt: f64) -> (f64, f64) {
    let mut d = data(m);
    let n = m.nq();
    let mut rng = Rng(21);
    let (mut q, qd0) = random_state(m, &mut rng, 0.5);
    let mut qd = DVector::from_column_slice(&qd0);
    let mut observe = |q: &[f64], qd: &DVector<f64>| {
        forward_kinematics(m, &mut d, q).unwrap();
        mass_matrix(m, &mut d, set);
        let p = &d.mass_matrix * qd;
        (
            0.5 * qd.dot(&p),
            ["x", "y", "z"].map(|c| p[m.coordinate_index(c).unwrap()]),
        )
    };
    let (e0, p0) = observe(&q, &qd);
    let mut d = data(m);
    for _ in 0..(1.0 / dt).round() as usize {
        let k1q = qd.clone();
        let k1v = free_acc(m, &mut d, set, &q, qd.as_slice());
        let q2: Vec<f64> = (0..n).map(|i| q[i] + 0.5 * dt * k1q[i]).collect();
        let v2 = &qd + &k1v * (0.5 * dt);
        let k2v = free_acc(m, &mut d, set, &q2, v2.as_slice());
        let q3: Vec<f64> = (0..n).map(|i| q[i] + 0.5 * dt * v2[i]).collect();
        let v3 = &qd + &k2v * (0.5 * dt);
        let k3v = free_acc(m, &mut d, set, &q3, v3.as_slice());
        let q4: Vec<f64> = (0..n).map(|i| q[i] + dt * v3[i]).collect();
        let v4 = &qd + &k3v * dt;
        let k4v = free_acc(m, &mut d, set, &q4, v4.as_slice());
        for i in 0..n {
            q[i] += dt / 6.0 * (k1q[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]);
        }
        qd += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
    }
    let mut observe = |q: &[f64], qd: &DVector<f64>| {
        forward_kinematics(m, &mut d, q).unwrap();
        mass_matrix(m, &mut d, set);
        let p = &d.mass_matrix * qd;
        (
            0.5 * qd.dot(&p),
            ["x", "y", "z"].map(|c| p[m.coordinate_index(c).unwrap()]),
        )
    };
    let (e1, p1) = observe(&q, &qd);
    let dp = (0..3).map(|k| (p1[k] - p0[k]).abs()).fold(0.0, f64::max);
    (((e1 - e0) / e0).abs(), dp)
}

#[test]
fn free_dynamics_conserve_energy_and_momentum() {
    // Without gravity or inputs, energy and linear momentum are invariants; RK4 at
    // 1 ms keeps them to ~1e-8, and halving the step divides the drift by ~16
    // (fourth order), which only holds if M and c are consistent.
    for (name, set) in [
        ("three_drones", InertiaSet::Lumped),
        ("two_drones_prototype", InertiaSet::Full),
    ] {
        let m = robot(name);
        let (e1, p1) = free_flight_drift(&m, set, 1e-3);
        let (e2, p2) = free_flight_drift(&m, set, 5e-4);
        assert!(e1 < 1e-7 && p1 < 1e-7, "{name}: energy drift {e1}, momentum drift {p1}");
        assert!(
            e2 < e1 / 8.0 || e1 < 1e-12,
            "{name}: energy drift {e1} -> {e2} when halving dt"
        );
        assert!(
            p2 < p1 / 8.0 || p1 < 1e-12,
            "{name}: momentum drift {p1} -> {p2} when halving dt"
        );
    }
}

#[test]
fn static_balance_of_the_three_drone_robot() {
    // At rest, J_pᵀ F = c_t has a solution F (world forces at O_i) whose resultant
    // balances the total weight and whose moment balances the weights' moment.
    let m = robot("three_drones");
    let mut d = data(&m);
    let mut rng = Rng(8);
    let m_total: f64 = m.inertias(InertiaSet::Full).iter().map(|b| b.mass).sum::<f64>()
        + m.drones.iter().map(|dr| dr.mass).sum::<f64>();
    assert!((m_total - 7.3).abs() < 1e-12);
    for _ in 0..10 {
        let (mut q, _) = random_state(&m, &mut rng, 0.6);
        for k in 6..9 {
            q[k] = -0.2 - 0.6 * q[k].abs(); // inside the singularity-free workspace
        }
        let zero = vec![0.0; 9];
        decoupled::evaluate(&m, &mut d, &q, &zero, &zero, &zero).unwrap();
        let f = d.j_p.transpose().lu().solve(&d.c_t).expect("J_p regular");
        let mut force = Vector3::zeros();
        let mut moment = Vector3::zeros();
        for i in 0..3 {
            let fi = Vector3::new(f[3 * i], f[3 * i + 1], f[3 * i + 2]);
            force += fi;
            moment += d.joint_points[i].cross(&fi);
        }
        let mut dd = data(&m);
        let w: Vec<_> = mass_points(&m, &mut dd, InertiaSet::Lumped, &q);
        let mut weight_moment = Vector3::zeros();
        for (mass, c, _, _) in &w {
            weight_moment += c.cross(&(m.gravity * *mass));
        }
        assert!((force + m.gravity * m_total).norm() < 1e-10, "{force}");
        assert!((moment + weight_moment).norm() < 1e-10, "{moment} vs {weight_moment}");
    }
}

#[test]
fn static_balance_of_the_two_drone_robot_full_model() {
    let m = robot("two_drones_prototype");
    let mut d = data(&m);
    let mut rng = Rng(9);
    let m_total: f64 = m.inertias(InertiaSet::Full).iter().map(|b| b.mass).sum();
    for _ in 0..10 {
        let (q, _) = random_state(&m, &mut rng, 0.8);
        let zero = vec![0.0; m.nq()];
        full_model::evaluate(&m, &mut d, &q, &zero).unwrap();
        // Minimum-norm wrenches w with Jᵀ w = c.
        let jt = d.j.transpose();
        let y = (&jt * jt.transpose()).cholesky().unwrap().solve(&d.c);
        let w = jt.transpose() * y;
        assert!((&jt * &w - &d.c).norm() < 1e-9);
        let mut force = Vector3::zeros();
        let mut moment = Vector3::zeros();
        for i in 0..2 {
            let (r, o) = full_model::rotor_frame(&m, &d, i).unwrap();
            let f = r * Vector3::new(w[6 * i], w[6 * i + 1], w[6 * i + 2]);
            let mo = r * Vector3::new(w[6 * i + 3], w[6 * i + 4], w[6 * i + 5]);
            force += f;
            moment += o.cross(&f) + mo;
        }
        let mut dd = data(&m);
        let mut weight_moment = Vector3::zeros();
        for (mass, c, _, _) in mass_points(&m, &mut dd, InertiaSet::Full, &q) {
            weight_moment += c.cross(&(m.gravity * mass));
        }
        assert!((force + m.gravity * m_total).norm() < 1e-9, "{force}");
        assert!((moment + weight_moment).norm() < 1e-9);
    }
}

#[test]
fn lumped_model_equals_the_explicit_sums_of_e2_15() {
    for name in ["three_drones", "two_drones_sim", "two_drones_prototype"] {
        let m = robot(name);
        let mut d = data(&m);
        let mut rng = Rng(17);
        for _ in 0..5 {
            let (q, qd) = random_state(&m, &mut rng, 1.0);
            update(&m, &mut d, &q, &qd).unwrap();
            joint_jacobians(&m, &mut d);
            passive_dynamics(&m, &mut d, &qd);
            lumped_dynamics(&m, &mut d, &qd);
            let (mt, ct) = explicit_lumping(&m, &d);
            assert!((&mt - &d.m_t).norm() < 1e-12 * mt.norm(), "{name}");
            assert!(
                (&ct - &d.c_t).norm() < 1e-11 * (1.0 + ct.norm()),
                "{name}\n{ct}\n{}",
                d.c_t
            );
        }
    }
}

#[test]
fn attitude_model_matches_euler_equations() {
    // M_a η̈ + c_a = ⁱm with ⁱω = T η̇: compare with Σ ω̇ + ω × Σ ω from finite differences.
    let m = robot("three_drones");
    let mut d = data(&m);
    let mut rng = Rng(4);
    let eta = rng.vec(9, 1.0);
    let eta_d = rng.vec(9, 1.0);
    let eta_dd = rng.vec(9, 1.0);
    fpr_core::attitude::attitude_dynamics(&m, &mut d, &eta, &eta_d).unwrap();
    let mom = &d.m_a * DVector::from_column_slice(&eta_dd) + &d.c_a;
    let h = 1e-5;
    for i in 0..3 {
        let Attachment::Spherical { inertia } = m.drones[i].attachment else {
            panic!()
        };
        let w_at = |t: f64| {
            let e = Vector3::new(eta[3 * i], eta[3 * i + 1], eta[3 * i + 2])
                + Vector3::new(eta_d[3 * i], eta_d[3 * i + 1], eta_d[3 * i + 2]) * t
                + Vector3::new(eta_dd[3 * i], eta_dd[3 * i + 1], eta_dd[3 * i + 2]) * (0.5 * t * t);
            let ed = Vector3::new(eta_d[3 * i], eta_d[3 * i + 1], eta_d[3 * i + 2])
                + Vector3::new(eta_dd[3 * i], eta_dd[3 * i + 1], eta_dd[3 * i + 2]) * t;
            // Body angular velocity from the rotation matrices, not from T.
            let r = |s: f64| fpr_core::rotation::bryant_xyz(&(e + ed * s));
            let wx = r(0.0).transpose() * (r(1e-6) - r(-1e-6)) / 2e-6;
            Vector3::new(wx[(2, 1)], wx[(0, 2)], wx[(1, 0)])
        };
        let w = w_at(0.0);
        let wd = (w_at(h) - w_at(-h)) / (2.0 * h);
        let expect = inertia * wd + w.cross(&(inertia * w));
        for k in 0..3 {
            assert!(
                (mom[3 * i + k] - expect[k]).abs() < 1e-5,
                "drone {i}: {} vs {}",
                mom[3 * i + k],
                expect[k]
            );
        }
    }
}
