//! The singularity-crossing core (thesis chapter 5): criterion E5.5, projection E5.13,
//! second-order kinematics E5.20, crossing trajectories (§5.3.1). Every check is against
//! an independent reference: closed forms, nalgebra's SVD, finite differences of the
//! forward kinematics, the explicit sums of E2.15–E2.17.

mod common;
use common::{Rng, allocations, data, robot, three_singular};
use fpr_core::control::crossing::{
    Blend, CrossingParams, CrossingWorkspace, DroneCoordinateInput, drone_coordinate_step, smoothstep,
};
use fpr_core::control::crossing_trajectory::{
    CrossingSpec, CrossingTolerance, CrossingTrajectoryError, check_crossing, crossing_waypoints, rest_waypoint,
    solve_crossing_acceleration, to_toml,
};
use fpr_core::control::trajectory::{Trajectory, Waypoint};
use fpr_core::kinematics::forward_kinematics;
use fpr_core::singularity::platform_det_d;
use fpr_core::{Data, Model, decoupled, kinematics};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::FRAC_PI_2;

// two_drones_sim: q = [y x z ψ θ φ q2 q3 φ1 q4], q_p = [y z φ q2].

fn two_q(y: f64, z: f64, phi: f64, q2: f64) -> [f64; 10] {
    [y, 0.0, z, 0.0, 0.0, phi, q2, 0.0, 0.0, 0.0]
}

/// Full `q̇` of the two-drone robot from `q̇_p`.
fn two_qd(qp: &[f64; 4]) -> [f64; 10] {
    [qp[0], 0.0, qp[1], 0.0, 0.0, qp[2], qp[3], 0.0, 0.0, 0.0]
}

fn eval(m: &Model, d: &mut Data, q: &[f64], qd: &[f64]) {
    let eta = vec![0.0; 3 * m.n_spherical()];
    decoupled::evaluate(m, d, q, qd, &eta, &eta).unwrap();
}

/// Joint points `O_i` stacked on the force axes, by forward kinematics only.
fn drone_points(m: &Model, d: &mut Data, q: &[f64]) -> Vec<f64> {
    forward_kinematics(m, d, q).unwrap();
    let mut out = Vec::new();
    for dr in &m.drones {
        let p = kinematics::body_point(d, dr.joint_body, &dr.joint_point);
        for &a in &m.force_axes {
            out.push(p[a]);
        }
    }
    out
}

/// `q` with the passive coordinates moved by `dv` (length `n_p`).
fn moved(m: &Model, q: &[f64], dv: &[f64], h: f64) -> Vec<f64> {
    let mut q = q.to_vec();
    for (k, &c) in m.passive_coordinates.iter().enumerate() {
        q[c] += h * dv[k];
    }
    q
}

/// Null vector of `a` (`n × n`) by nalgebra's SVD (independent of ours), unit.
fn nalgebra_null(a: &DMatrix<f64>) -> (DVector<f64>, f64, f64) {
    let svd = a.clone().svd(true, true);
    let mut idx: Vec<usize> = (0..svd.singular_values.len()).collect();
    idx.sort_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]));
    let vt = svd.v_t.unwrap();
    let v = vt.row(idx[0]).transpose().into_owned();
    (v, svd.singular_values[idx[0]], svd.singular_values[idx[1]])
}

fn aligned(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    let c = a.dot(b) / (a.norm() * b.norm());
    1.0 - c.abs()
}

#[test]
fn criterion_at_the_two_drone_singularity_matches_the_closed_form_kernel() {
    let m = robot("two_drones_sim");
    let mut d = data(&m);
    let mut ws = CrossingWorkspace::new(&m).unwrap();
    let p = CrossingParams::default();
    let (l1, l2) = (0.856, 0.856);
    let mut rng = Rng(5);
    for case in 0..6 {
        let phi = if case == 0 {
            FRAC_PI_2
        } else {
            0.3 + 2.5 * (0.5 + 0.5 * rng.next())
        };
        let q = two_q(0.3 * rng.next(), 1.5 + 0.3 * rng.next(), phi, 0.0);
        // T5.1's crossing state at case 0, random ones after.
        let qdp = if case == 0 {
            [0.0, 0.0, 0.0, 0.26]
        } else {
            [0.2 * rng.next(), 0.2 * rng.next(), 0.3 * rng.next(), 0.3 * rng.next()]
        };
        let qdd = if case == 0 {
            [0.0, 0.0, -0.016, -0.028]
        } else {
            [rng.next(), rng.next(), rng.next(), rng.next()]
        };
        eval(&m, &mut d, &q, &two_qd(&qdp));
        let a = ws.analyse(&p, &d).unwrap();
        assert!(
            a.inv_kappa < 1e-14 && a.blend_kinematics == 0.0 && a.blend_projection == 0.0,
            "{a:?}"
        );
        // Closed form (§5.1.2): q̇_s = [0 0 −1/(ℓ1+ℓ2) 1/ℓ2].
        let closed = DVector::from_vec(vec![0.0, 0.0, -1.0 / (l1 + l2), 1.0 / l2]);
        assert!((&d.j_p * &closed).norm() < 1e-14, "J_p q̇_s = {}", &d.j_p * &closed);
        assert!(
            aligned(&ws.kernel, &closed) < 1e-14,
            "kernel {} vs {}",
            ws.kernel,
            closed
        );
        // Drone points do not move along it (finite differences of the forward kinematics).
        let h = 1e-5;
        let up = drone_points(&m, &mut d, &moved(&m, &q, closed.as_slice(), h));
        let dn = drone_points(&m, &mut d, &moved(&m, &q, closed.as_slice(), -h));
        let fd: f64 = up
            .iter()
            .zip(&dn)
            .map(|(a, b)| ((a - b) / (2.0 * h)).abs())
            .fold(0.0, f64::max);
        assert!(fd < 1e-9, "O_i move along the kernel: {fd}");
        // Criterion against the explicit sums of E2.15–E2.17 along the closed-form kernel.
        eval(&m, &mut d, &q, &two_qd(&qdp));
        let c = ws.criterion(&d, &qdd).unwrap();
        decoupled::passive_dynamics(&m, &mut d, &two_qd(&qdp));
        let (mt, ct) = decoupled::explicit_lumping(&m, &d);
        let unit = closed.normalize() * ws.kernel.dot(&closed).signum();
        let reference = unit.dot(&(&mt * DVector::from_row_slice(&qdd) + &ct));
        assert!(
            (c - reference).abs() < 1e-10 * (1.0 + reference.abs()),
            "criterion {c} vs explicit {reference}"
        );
        if case == 0 {
            eprintln!(
                "two_drones_sim, T5.1 crossing state (φ = π/2, q̇_2 = 0.26, q̈ = [0 0 −0.016 −0.028]): E5.5 = {c:.6e}"
            );
        }
    }
}

#[test]
fn criterion_at_a_three_drone_singularity_det_d_zero() {
    let m = robot("three_drones");
    let mut d = data(&m);
    let mut ws = CrossingWorkspace::new(&m).unwrap();
    let p = CrossingParams::default();
    let mut rng = Rng(9);
    for (a, lo, hi) in [(0.6, -1.0, -0.75), (0.5, -1.0, -0.6)] {
        let q = three_singular(&m, &mut d, a, lo, hi);
        let qd: Vec<f64> = rng.vec(9, 0.3);
        let qdd: Vec<f64> = rng.vec(9, 1.0);
        eval(&m, &mut d, &q, &qd);
        let det = platform_det_d(&m, &d).unwrap();
        let an = ws.analyse(&p, &d).unwrap();
        let (null, smin, s2) = nalgebra_null(&d.j_p);
        eprintln!(
            "three_drones singular at q = {:?}: det D = {det:.2e}, ours 1/κ = {:.2e}, nalgebra s_min = {smin:.2e}, s_(n-1) = {s2:.3}",
            &q[6..],
            an.inv_kappa
        );
        assert!(det.abs() < 1e-12 && an.inv_kappa < 1e-10, "{det} {an:?}");
        assert!(s2 > 1e-2, "rank loss larger than one: s_(n-1) = {s2}");
        assert!((&d.j_p * &ws.kernel).norm() < 1e-10);
        assert!(aligned(&ws.kernel, &null) < 1e-10, "{} vs {}", ws.kernel, null);
        let h = 1e-5;
        let up = drone_points(&m, &mut d, &moved(&m, &q, ws.kernel.as_slice(), h));
        let dn = drone_points(&m, &mut d, &moved(&m, &q, ws.kernel.as_slice(), -h));
        let fd: f64 = up
            .iter()
            .zip(&dn)
            .map(|(a, b)| ((a - b) / (2.0 * h)).abs())
            .fold(0.0, f64::max);
        assert!(fd < 1e-8, "O_i move along the kernel: {fd}");
        eval(&m, &mut d, &q, &qd);
        let c = ws.criterion(&d, &qdd).unwrap();
        decoupled::passive_dynamics(&m, &mut d, &qd);
        let (mt, ct) = decoupled::explicit_lumping(&m, &d);
        let unit = &null * ws.kernel.dot(&null).signum();
        let reference = unit.dot(&(&mt * DVector::from_row_slice(&qdd) + &ct));
        assert!(
            (c - reference).abs() < 1e-8 * (1.0 + reference.abs()),
            "{c} vs {reference}"
        );
    }
}

#[test]
fn smoothstep_and_blend() {
    assert_eq!(smoothstep(0.0), 0.0);
    assert_eq!(smoothstep(1.0), 1.0);
    assert_eq!(smoothstep(-0.5), 0.0);
    assert_eq!(smoothstep(1.5), 1.0);
    assert!((smoothstep(0.5) - 0.5).abs() < 1e-15);
    // Derivatives 1–3 vanish at both ends: one-sided differences shrink like h (the 4th
    // derivative, 840 at 0 and −840 at 1, bounds them), the 4th does not.
    for h in [1e-3, 5e-4] {
        for (x0, dir) in [(0.0, 1.0), (1.0, -1.0)] {
            let f = |k: f64| smoothstep(x0 + dir * k * h);
            let d1 = (f(1.0) - f(0.0)) / h;
            let d2 = (f(2.0) - 2.0 * f(1.0) + f(0.0)) / (h * h);
            let d3 = (f(3.0) - 3.0 * f(2.0) + 3.0 * f(1.0) - f(0.0)) / (h * h * h);
            let d4 = (f(4.0) - 4.0 * f(3.0) + 6.0 * f(2.0) - 4.0 * f(1.0) + f(0.0)) / (h * h * h * h);
            assert!(
                d1.abs() < 840.0 * h * h * h && d2.abs() < 840.0 * h * h && d3.abs() < 840.0 * 3.0 * h,
                "{x0}: {d1} {d2} {d3}"
            );
            assert!((d4.abs() - 840.0).abs() < 30000.0 * h, "{x0}: d4 = {d4}");
        }
    }
    // Monotone on [0, 1].
    let mut prev = 0.0;
    for k in 1..=1000 {
        let v = smoothstep(k as f64 / 1000.0);
        assert!(v >= prev);
        prev = v;
    }
    // σ_s (E5.11): 0 below ε, 1 above n_s ε, linear between, continuous.
    let b = Blend {
        epsilon: 0.01,
        n_s: 3.0,
    };
    assert_eq!(b.sigma(0.0099), 0.0);
    assert_eq!(b.sigma(0.0301), 1.0);
    assert!((b.sigma(0.02) - 0.5).abs() < 1e-12);
    assert!(b.sigma(0.01).abs() < 1e-12 && (b.sigma(0.03) - 1.0).abs() < 1e-12);
    assert_eq!(b.sigma(f64::NAN), 0.0);
    assert!((b.factor(0.02) - 0.5).abs() < 1e-12);
}

/// A regular and a singular configuration of robot `name`: `two_drones_sim` at
/// `φ = 1.2, q2 = −1` and at `φ = phi_singular, q2 = 0` (arms aligned); `three_drones`
/// with legs `−0.5, −0.6, −0.7` and at `det D = 0` with legs `q1 = q2 = 0.6`.
fn far_and_singular(name: &str, m: &Model, d: &mut Data, phi_singular: f64) -> (Vec<f64>, Vec<f64>) {
    if name == "two_drones_sim" {
        (
            two_q(0.1, 1.5, 1.2, -1.0).to_vec(),
            two_q(0.1, 1.5, phi_singular, 0.0).to_vec(),
        )
    } else {
        let qs = three_singular(m, d, 0.6, -1.0, -0.75);
        (vec![0.1, -0.1, 1.0, 0.05, -0.05, 0.2, -0.5, -0.6, -0.7], qs.to_vec())
    }
}

#[test]
fn projection_is_the_pseudo_inverse_far_and_a_projection_at_the_singularity() {
    let p = CrossingParams::default();
    let mut rng = Rng(21);
    for name in ["two_drones_sim", "three_drones"] {
        let m = robot(name);
        let mut d = data(&m);
        let mut ws = CrossingWorkspace::new(&m).unwrap();
        let np = m.np();
        let (q_far, q_sing) = far_and_singular(name, &m, &mut d, 1.2);
        let zero = vec![0.0; m.nq()];
        // Far: ν_J = (J_pᵀ)⁺ ν.
        eval(&m, &mut d, &q_far, &zero);
        let a = ws.analyse(&p, &d).unwrap();
        assert_eq!(a.blend_projection, 1.0, "{a:?}");
        for _ in 0..5 {
            let nu = rng.vec(np, 20.0);
            let mut nu_j = vec![0.0; m.n_force_rows()];
            ws.project(&nu, &mut nu_j).unwrap();
            let reference = d.j_p.transpose().pseudo_inverse(1e-14).unwrap() * DVector::from_row_slice(&nu);
            let err = (DVector::from_row_slice(&nu_j) - &reference).norm();
            assert!(err < 1e-12 * reference.norm(), "{name}: {err} of {}", reference.norm());
        }
        // At the singularity: J_pᵀ ν_J = projection of ν onto Im(J_pᵀ) = ker(J_p)^⊥,
        // ν_J has no component in ker(J_pᵀ) (no internal force), and it is bounded.
        eval(&m, &mut d, &q_sing, &zero);
        let a = ws.analyse(&p, &d).unwrap();
        assert_eq!(a.blend_projection, 0.0);
        let (null, _, s2) = nalgebra_null(&d.j_p);
        let (left_null, _, _) = nalgebra_null(&d.j_p.transpose());
        for _ in 0..5 {
            let nu = DVector::from_vec(rng.vec(np, 20.0));
            let mut nu_j = vec![0.0; m.n_force_rows()];
            ws.project(nu.as_slice(), &mut nu_j).unwrap();
            let nu_j = DVector::from_vec(nu_j);
            assert!(nu_j.iter().all(|x| x.is_finite()));
            let projected = &nu - &null * null.dot(&nu);
            let back = d.j_p.transpose() * &nu_j;
            assert!(
                (&back - &projected).norm() < 1e-10 * nu.norm(),
                "{name}: {back} vs {projected}"
            );
            assert!(
                left_null.dot(&nu_j).abs() < 1e-10 * nu_j.norm(),
                "{name}: internal force"
            );
            assert!(
                nu_j.norm() <= nu.norm() / s2 * (1.0 + 1e-9),
                "{name}: |ν_J| = {}",
                nu_j.norm()
            );
        }
    }
}

#[test]
fn nalgebra_dynamic_svd_allocates() {
    // Why crossing.rs carries its own Jacobi SVD (module header).
    let a = DMatrix::from_fn(9, 9, |i, j| ((i * 9 + j) as f64).sin());
    let n = allocations(|| {
        std::hint::black_box(a.clone_owned().svd(true, true));
    });
    assert!(n > 1, "nalgebra's DMatrix SVD made {n} allocations");
    eprintln!("nalgebra DMatrix 9×9 SVD: {n} allocations per call");
}

/// `q̈_x` by second differences of the forward kinematics along `q(t) = q + q̇t + q̈t²/2`.
fn fd_qx_ddot(m: &Model, d: &mut Data, q: &[f64], qdp: &[f64], qddp: &[f64]) -> Vec<f64> {
    let h = 1e-4;
    let at = |d: &mut Data, t: f64| {
        let mut qq = q.to_vec();
        for (k, &c) in m.passive_coordinates.iter().enumerate() {
            qq[c] += qdp[k] * t + 0.5 * qddp[k] * t * t;
        }
        drone_points(m, d, &qq)
    };
    let (a, b, c) = (at(d, h), at(d, 0.0), at(d, -h));
    (0..a.len()).map(|i| (a[i] - 2.0 * b[i] + c[i]) / (h * h)).collect()
}

fn full_qd(m: &Model, qdp: &[f64]) -> Vec<f64> {
    let mut qd = vec![0.0; m.nq()];
    for (k, &c) in m.passive_coordinates.iter().enumerate() {
        qd[c] = qdp[k];
    }
    qd
}

#[test]
fn second_order_kinematics_regular_and_at_the_singularity() {
    // Far: E5.19 inverts E5.15. At the singularity: E5.18 returns *the* acceleration
    // (annex D: unique) when it satisfies E5.5, although E5.15 alone leaves it free.
    let p = CrossingParams::default();
    let mut rng = Rng(33);
    for name in ["two_drones_sim", "three_drones"] {
        let m = robot(name);
        let mut d = data(&m);
        let mut ws = CrossingWorkspace::new(&m).unwrap();
        let np = m.np();
        let (q_far, q_sing) = far_and_singular(name, &m, &mut d, FRAC_PI_2);
        for (label, q) in [("far", &q_far), ("singular", &q_sing)] {
            for _ in 0..4 {
                let qdp = rng.vec(np, 0.3);
                let mut qddp = rng.vec(np, 1.0);
                eval(&m, &mut d, q, &full_qd(&m, &qdp));
                let a = ws.analyse(&p, &d).unwrap();
                if label == "singular" {
                    assert_eq!(a.blend_kinematics, 0.0);
                    // Make q̈ satisfy E5.5: remove k·q̇_s with k = E5.5 / (q̇_sᵀ M_t q̇_s).
                    let c = ws.criterion(&d, &qddp).unwrap();
                    let mv = &d.m_t * &ws.kernel;
                    let k = c / ws.kernel.dot(&mv);
                    for i in 0..np {
                        qddp[i] -= k * ws.kernel[i];
                    }
                    assert!(ws.criterion(&d, &qddp).unwrap().abs() < 1e-12);
                } else {
                    assert_eq!(a.blend_kinematics, 1.0);
                }
                let qx_ddot = fd_qx_ddot(&m, &mut d, q, &qdp, &qddp);
                eval(&m, &mut d, q, &full_qd(&m, &qdp));
                ws.analyse(&p, &d).unwrap();
                let mut out = vec![0.0; np];
                ws.joint_acceleration(&m, &d, &qx_ddot, &mut out).unwrap();
                let err = out.iter().zip(&qddp).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                assert!(err < 2e-5, "{name} {label}: q̈_p {out:?} vs {qddp:?} ({err})");
            }
        }
    }
}

#[test]
fn velocity_takes_only_the_kernel_component_from_the_desired_trajectory() {
    let m = robot("two_drones_sim");
    let mut d = data(&m);
    let mut ws = CrossingWorkspace::new(&m).unwrap();
    let p = CrossingParams::default();
    let mut rng = Rng(41);
    for q2 in [0.0, 0.02, 0.05, 0.3] {
        let q = two_q(0.0, 1.5, FRAC_PI_2, q2);
        eval(&m, &mut d, &q, &[0.0; 10]);
        let a = ws.analyse(&p, &d).unwrap();
        let qd_des = DVector::from_vec(rng.vec(4, 0.3));
        // Measured velocities consistent with the desired ones: q̇_p = q̇_p^d everywhere.
        let qx_dot = &d.j_p * &qd_des;
        let mut out = vec![0.0; 4];
        ws.joint_velocity(qx_dot.as_slice(), qd_des.as_slice(), &mut out)
            .unwrap();
        let err = (DVector::from_vec(out.clone()) - &qd_des).norm();
        assert!(err < 1e-10, "q2 = {q2} (blend {}): {err}", a.blend_kinematics);
        // Inconsistent measurement: J_p q̇_p still reproduces the measured q̇_x's part in Im(J_p).
        let noise = DVector::from_vec(rng.vec(4, 0.05));
        let qx_noisy = &qx_dot + &noise;
        ws.joint_velocity(qx_noisy.as_slice(), qd_des.as_slice(), &mut out)
            .unwrap();
        let out = DVector::from_vec(out);
        assert!(out.iter().all(|x| x.is_finite()));
        if q2 == 0.0 {
            let (left_null, _, _) = nalgebra_null(&d.j_p.transpose());
            let measured_part = &qx_noisy - &left_null * left_null.dot(&qx_noisy);
            assert!((&d.j_p * &out - measured_part).norm() < 1e-10);
            assert!((ws.kernel.dot(&out) - ws.kernel.dot(&qd_des)).abs() < 1e-12);
        }
        if a.blend_kinematics == 1.0 {
            let reference = d.j_p.clone().lu().solve(&qx_noisy).unwrap();
            assert!((out - reference).norm() < 1e-10);
        }
    }
}

/// `two_drones_sim` with other arm lengths and drone masses.
fn random_two_drone(rng: &mut Rng) -> (Model, f64, f64) {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../robots/two_drones_sim.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let l1 = 0.85 + 0.35 * rng.next();
    let l2 = 0.85 + 0.35 * rng.next();
    let text = text
        .replacen("d = 0.856\nnote = \"arm B2", &format!("d = {l1}\nnote = \"arm B2"), 1)
        .replacen("d = 0.856\npart = \"drone\"", &format!("d = {l2}\npart = \"drone\""), 1)
        .replacen("mass = 1.71", &format!("mass = {}", 1.7 + 0.6 * rng.next()), 1)
        .replacen("mass = 1.68", &format!("mass = {}", 1.7 + 0.6 * rng.next()), 1);
    let (m, _) = fpr_core::parse::load_str(&text, "random two_drones").unwrap();
    (m, l1, l2)
}

/// Step-to-step continuity along a path of [`drone_coordinate_step`] calls: the largest
/// change (sup norm) of `(q̇_p, q̈_p, ν_J)` and, when given, of E5.5's value, between
/// consecutive steps. E5.5's value is taken with the kernel's sign aligned step to step
/// (the kernel is a direction; `ws.kernel` is flipped to match).
#[derive(Default)]
struct Continuity {
    prev: Option<Vec<f64>>,
    prev_kernel: Option<DVector<f64>>,
    jump: f64,
}

impl Continuity {
    /// Records the outputs in `ws` of the step just taken (`crit`: its E5.5 value, or
    /// `None` to track the outputs alone); asserts they are finite (`at`: the path
    /// parameter, for the message). Returns the sign-aligned E5.5 value (0 for `None`).
    fn record(&mut self, ws: &mut CrossingWorkspace, crit: Option<f64>, at: f64) -> f64 {
        let mut c = crit.unwrap_or(0.0);
        if crit.is_some() {
            if let Some(pk) = &self.prev_kernel
                && pk.dot(&ws.kernel) < 0.0
            {
                c = -c;
                ws.kernel.neg_mut();
            }
            self.prev_kernel = Some(ws.kernel.clone());
        }
        let v: Vec<f64> = ws
            .qp_dot
            .iter()
            .chain(ws.qp_ddot.iter())
            .chain(ws.nu_j.iter())
            .copied()
            .chain(crit.map(|_| c))
            .collect();
        assert!(v.iter().all(|x| x.is_finite()), "non-finite at {at}");
        if let Some(pv) = &self.prev {
            let j = v.iter().zip(pv).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            self.jump = self.jump.max(j);
        }
        self.prev = Some(v);
        c
    }
}

/// Runs a path at `steps` and `2·steps` steps (`run` returns its largest step-to-step
/// change and a figure of interest) and asserts that halving the step halves the
/// change (Lipschitz: no jump). Returns `(change, change at the half step, figure)`.
fn halving_the_step_halves_the_jumps(run: impl Fn(usize) -> (f64, f64), steps: usize) -> (f64, f64, f64) {
    let (j1, x) = run(steps);
    let (j2, _) = run(2 * steps);
    assert!(j2 / j1 < 0.6, "not Lipschitz: jumps {j1} → {j2} when the step halves");
    (j1, j2, x)
}

/// Runs [`drone_coordinate_step`] along `q2 ∈ [−0.1, 0.1]` in `steps` steps; returns the
/// largest change of `(q̇_p, q̈_p, ν_J, E5.5)` between consecutive steps (sup norm) and
/// the largest `|ν_J|`.
fn sweep(m: &Model, phi: f64, steps: usize) -> (f64, f64) {
    let mut d = data(m);
    let mut ws = CrossingWorkspace::new(m).unwrap();
    let p = CrossingParams::default();
    let (mut track, mut max_nu) = (Continuity::default(), 0.0f64);
    for k in 0..=steps {
        let q2 = -0.1 + 0.2 * k as f64 / steps as f64;
        let q = two_q(0.05, 1.5, phi, q2);
        let input = DroneCoordinateInput {
            q: &q,
            qd: &[0.0; 10],
            eta: &[],
            eta_dot: &[],
            qx_dot: &[0.05, -0.02, 0.1, 0.03],
            qp_dot_desired: &[0.0, 0.0, -0.1, 0.26],
            nu_x: &[0.2, 0.1, -0.3, 0.05],
        };
        let crit = drone_coordinate_step(m, &mut d, &mut ws, &p, &input).unwrap();
        track.record(&mut ws, Some(crit), q2);
        max_nu = max_nu.max(ws.nu_j.amax());
    }
    (track.jump, max_nu)
}

#[test]
fn finite_and_continuous_through_the_singularity_on_random_robots() {
    // Property over random two-drone robots (arm lengths, drone masses) and their
    // singular configurations (q2 = 0, any φ): along q2 ∈ [−0.1, 0.1] the blended
    // velocity, acceleration, forces and E5.5's value are finite, and halving the step halves the
    // largest change between steps (Lipschitz: no jump), with a bound ∝ the step.
    let mut rng = Rng(77);
    let mut worst = 0.0f64;
    for _ in 0..6 {
        let (m, l1, l2) = random_two_drone(&mut rng);
        let phi = 0.4 + 2.3 * (0.5 + 0.5 * rng.next());
        let (j1, j2, nu1) = halving_the_step_halves_the_jumps(|steps| sweep(&m, phi, steps), 2000);
        let h = 0.2 / 2000.0;
        eprintln!(
            "l1 = {l1:.3}, l2 = {l2:.3}, φ = {phi:.3}: max jump {j1:.3e} (step {h:.0e}), {j2:.3e} (step {:.0e}); max |ν_J| {nu1:.1} N",
            h / 2.0
        );
        assert!(j1 < 2e4 * h, "jump {j1} at step {h}");
        worst = worst.max(j1 / h);
    }
    eprintln!("largest change per unit q2: {worst:.3e}");
}

#[test]
fn crossing_evaluation_does_not_allocate() {
    for name in ["two_drones_sim", "three_drones"] {
        let m = robot(name);
        let mut d = data(&m);
        let mut ws = CrossingWorkspace::new(&m).unwrap();
        let p = CrossingParams::default();
        let (np, nq, nf) = (m.np(), m.nq(), m.n_force_rows());
        let q: Vec<f64> = if name == "two_drones_sim" {
            two_q(0.0, 1.5, FRAC_PI_2, 0.02).to_vec()
        } else {
            three_singular(&m, &mut d, 0.6, -1.0, -0.75).to_vec()
        };
        let qd = vec![0.01; nq];
        let eta = vec![0.0; 3 * m.n_spherical()];
        let (qx_dot, qp_d, nu_x) = (vec![0.02; nf], vec![0.03; np], vec![0.1; nf]);
        let mut out_p = vec![0.0; np];
        let mut out_f = vec![0.0; nf];
        let input = DroneCoordinateInput {
            q: &q,
            qd: &qd,
            eta: &eta,
            eta_dot: &eta,
            qx_dot: &qx_dot,
            qp_dot_desired: &qp_d,
            nu_x: &nu_x,
        };
        let n = allocations(|| {
            for _ in 0..10 {
                std::hint::black_box(drone_coordinate_step(&m, &mut d, &mut ws, &p, &input).unwrap());
                ws.analyse(&p, &d).unwrap();
                std::hint::black_box(ws.criterion(&d, &qp_d).unwrap());
                ws.project(&qp_d, &mut out_f).unwrap();
                ws.joint_velocity(&qx_dot, &qp_d, &mut out_p).unwrap();
                ws.joint_acceleration(&m, &d, &nu_x, &mut out_p).unwrap();
            }
        });
        assert_eq!(n, 0, "{name}: {n} allocations");
        // Use before analysis, bad parameters, wrong sizes: errors, not panics.
        let fresh = CrossingWorkspace::new(&m).unwrap();
        assert_eq!(
            fresh.criterion(&d, &qp_d),
            Err(fpr_core::control::crossing::CrossingError::NotAnalysed)
        );
        let mut bad = CrossingParams::default();
        bad.projection.n_s = 1.0;
        assert!(bad.validate().is_err() && CrossingParams::default().validate().is_ok());
        let mut nan_q = q.clone();
        nan_q[0] = f64::NAN;
        let input = DroneCoordinateInput { q: &nan_q, ..input };
        assert!(drone_coordinate_step(&m, &mut d, &mut ws, &p, &input).is_err());
        assert!(ws.project(&qp_d[1..], &mut out_f).is_err());
        assert!(ws.joint_velocity(&qx_dot, &qp_d, &mut out_p[1..]).is_err());
    }
}

// --- Crossing trajectories (§5.3.1) ------------------------------------------------

const Z0: f64 = 1.5;

/// The T5.1 crossing state, its acceleration moved (in φ, q2 only) to the nearest one satisfying E5.5.
fn t51_crossing(m: &Model, d: &mut Data, ws: &mut CrossingWorkspace) -> ([f64; 4], [f64; 4], [f64; 4], f64) {
    let qs = [0.0, Z0, FRAC_PI_2, 0.0];
    let qds = [0.0, 0.0, 0.0, 0.26];
    let mut qdds = [0.0, 0.0, -0.016, -0.028];
    let raw = solve_crossing_acceleration(
        m,
        d,
        ws,
        &CrossingParams::default(),
        &[0.0; 10],
        &qs,
        &qds,
        &mut qdds,
        &[2, 3],
        &CrossingTolerance::default(),
    )
    .unwrap();
    (qs, qds, qdds, raw)
}

/// The 44 s crossing of §5.3 regenerated (see the header it writes).
fn thesis_44s(m: &Model) -> (Vec<Waypoint>, String) {
    let mut d = data(m);
    let mut ws = CrossingWorkspace::new(m).unwrap();
    let (qs, qds, qdds, raw) = t51_crossing(m, &mut d, &mut ws);
    let spec = CrossingSpec {
        start: &[0.0, Z0, FRAC_PI_2, -0.3],
        singular: &qs,
        singular_velocity: &qds,
        singular_acceleration: &qdds,
        end: &[0.0, Z0, 1.54, 0.3],
        t_start: 20.0,
        to_singular: 2.0,
        from_singular: 2.0,
    };
    let kin = {
        let q = two_q(0.0, Z0, FRAC_PI_2, 0.0);
        eval(m, &mut d, &q, &two_qd(&qds));
        ws.analyse(&CrossingParams::default(), &d).unwrap();
        ws.kernel.dot(&(&d.m_t * &ws.kernel))
    };
    let mis = raw / kin;
    let (w, check) = crossing_waypoints(
        m,
        &mut d,
        &mut ws,
        &CrossingParams::default(),
        &[0.0; 10],
        &spec,
        &CrossingTolerance::default(),
    )
    .unwrap();
    let mut all = vec![rest_waypoint(0.0, &[0.0, Z0, 0.92, -1.8])];
    all.extend(w);
    all.push(rest_waypoint(44.0, &[0.0, Z0, -0.9, 1.8]));
    let header = format!(
        "Two-drone robot, thesis §5.3: 44 s flight through the singularity q2 = 0 (arms aligned,
vertical), an in-flight change of assembly mode (high, q2 < 0 → low, q2 > 0).
Coordinates q_p = [y z phi q2] of the planar passive chain (E3.29): joint (1) position
(m), arm-1 angle and the joint-(2) angle (rad). Written by the generator
fpr_core::control::crossing_trajectory (test `shipped_44s_trajectory_is_the_generator_output`
in crates/fpr-core/tests/crossing.rs rewrites it with FPR_WRITE_TRAJECTORY=1).
Segments: 20 s, 2 s, 2 s, 20 s, degree 9 (continuity 4): derivatives 3 and 4 zero at
every waypoint; rest (all derivatives zero) at t = 0, 20, 24, 44.

Where the numbers come from:
* durations 20/2/2/20 s: from the ratios of T5.2's coefficients (a5..a9 of a rest-to-rest
  degree-9 segment are 126, -420, 540, -315, 70 times delta/T^k) and the text (4 s crossing,
  crossing at its middle, 44 s in total).
* t = 0 (high mode) phi = 0.92, q2 = -1.8: T5.2's a0 of stage 1 (rounded there to 2 digits).
* t = 44 (low mode) phi = -0.9, q2 = 1.8: T5.2's stage-4 a0 (1.54 printed as 1.5) plus the
  rise delta = a5 T^5/126 (-2.44 and +1.35), i.e. the mirror image of the start.
* t = 20, 22, 24: T5.1 (the optimiser's result): q2 = -0.3, 0, 0.3; q2' = 0.26 rad/s at the
  crossing; phi = 1.57 at start and crossing read as pi/2 (arms vertical; the text's
  \"phi = pi\" is a misprint), phi = 1.54 at the end of the crossing. T5.2 uses q2 = +-0.5 and
  q2' = 0.43 instead (T5.1 scaled by 5/3); we follow T5.1, as the issue asks.
* crossing acceleration: T5.1 gives q'' = [0 0 -0.016 -0.028]. With our model
  (robots/two_drones_sim.toml) that violates E5.5 by {raw:.4e} N·m along the unit kernel
  vector (the kernel motion moves only the light arms, q_s'M_t q_s = {kin:.4} kg·m^2, so
  this is a mismatch of {mis:.4} rad/s^2 along the uncontrolled direction), and so does
  T5.2's q2'' = 2 a2 = -0.046. Ours: the nearest acceleration (Euclidean, changing phi''
  and q2'' only, joint (1) kept fixed as by the thesis's optimiser) that satisfies E5.5:
  phi'' = {:.6}, q2'' = {:.6} rad/s^2 (written below in full precision); E5.5 then holds
  to rounding (checked when the file is generated and by crates/fpr-core/tests/crossing.rs).
* y = 0 (thesis, T5.2: joint (1) fixed) and z = {Z0} m (ours: the thesis's z = 0 is its
  frame's origin; ours is the floor, and the low mode puts joint (2) 0.67 m below joint (1)).",
        qdds[2], qdds[3]
    );
    assert!(check.criterion.abs() < 1e-14, "E5.5 = {}", check.criterion);
    (all, header)
}

fn thesis_44s_toml(m: &Model) -> String {
    let (w, header) = thesis_44s(m);
    to_toml(
        "singularity_two_drones_44s",
        "Two-drone robot, thesis §5.3: 44 s crossing of the singularity q2 = 0 (high to low assembly mode)",
        &header,
        &["y", "z", "phi", "q2"],
        &w,
        &[
            "high mode at rest (T5.2 stage-1 start)",
            "start of the crossing, at rest (T5.1)",
            "the singularity: arms aligned and vertical, E5.5 holds (T5.1; q'' ours)",
            "end of the crossing, at rest (T5.1)",
            "low mode at rest (mirror of the start, T5.2 stage 4)",
        ],
        4,
    )
}

#[test]
fn generated_crossing_satisfies_e5_5_and_its_boundary_conditions() {
    let m = robot("two_drones_sim");
    let (w, _) = thesis_44s(&m);
    let traj = Trajectory::new(&w, 4).unwrap();
    assert_eq!(traj.span(), (0.0, 44.0));
    let mut out = [[0.0; 6]; 4];
    // E5.5 at the crossing, from the trajectory itself (not the spec), with the explicit
    // sums of E2.15–E2.17 and the closed-form kernel [0 0 −1/(ℓ1+ℓ2) 1/ℓ2].
    traj.eval(22.0, &mut out);
    let (q, qd, qdd): (Vec<f64>, Vec<f64>, Vec<f64>) = (
        out.iter().map(|b| b[0]).collect(),
        out.iter().map(|b| b[1]).collect(),
        out.iter().map(|b| b[2]).collect(),
    );
    let mut d = data(&m);
    let qf = two_q(q[0], q[1], q[2], q[3]);
    decoupled::evaluate(&m, &mut d, &qf, &two_qd(&[qd[0], qd[1], qd[2], qd[3]]), &[], &[]).unwrap();
    decoupled::passive_dynamics(&m, &mut d, &two_qd(&[qd[0], qd[1], qd[2], qd[3]]));
    let (mt, ct) = decoupled::explicit_lumping(&m, &d);
    let kernel = DVector::from_vec(vec![0.0, 0.0, -1.0 / 1.712, 1.0 / 0.856]).normalize();
    assert!((&d.j_p * &kernel).norm() < 1e-14);
    let f = &mt * DVector::from_vec(qdd.clone()) + &ct;
    let e55 = kernel.dot(&f);
    eprintln!(
        "crossing at t = 22 s: q = {q:?}, q̇ = {qd:?}, q̈ = {qdd:?}; E5.5 = {e55:.3e} (|M_t q̈ + c_t| = {:.3})",
        f.norm()
    );
    assert!(e55.abs() < 1e-9 * f.norm(), "E5.5 = {e55}");
    // Boundary conditions by finite differences of the positions (derivatives 1..4).
    let pos = |t: f64, i: usize| {
        let mut o = [[0.0; 6]; 4];
        traj.eval(t, &mut o);
        o[i][0]
    };
    let h = 2e-3;
    let expect = |t: f64, i: usize| -> [f64; 5] {
        if (t - 22.0).abs() < 1e-9 {
            [q[i], qd[i], qdd[i], 0.0, 0.0]
        } else {
            [
                w.iter().find(|x| (x.t - t).abs() < 1e-9).unwrap().values[i][0],
                0.0,
                0.0,
                0.0,
                0.0,
            ]
        }
    };
    for t in [0.0, 20.0, 22.0, 24.0, 44.0] {
        for i in 0..4 {
            let f = |k: f64| pos(t + k * h, i);
            let d1 = (f(1.0) - f(-1.0)) / (2.0 * h);
            let d2 = (f(1.0) - 2.0 * f(0.0) + f(-1.0)) / (h * h);
            let d3 = (f(2.0) - 2.0 * f(1.0) + 2.0 * f(-1.0) - f(-2.0)) / (2.0 * h * h * h);
            let d4 = (f(2.0) - 4.0 * f(1.0) + 6.0 * f(0.0) - 4.0 * f(-1.0) + f(-2.0)) / (h * h * h * h);
            let e = expect(t, i);
            let got = [f(0.0), d1, d2, d3, d4];
            let tol = [1e-12, 1e-5, 1e-4, 5e-2, 5e-1];
            for k in 0..5 {
                assert!(
                    (got[k] - e[k]).abs() < tol[k],
                    "t = {t}, coordinate {i}, derivative {k}: {} vs {}",
                    got[k],
                    e[k]
                );
            }
        }
    }
    // The derivatives the file promises are those of the polynomials (no FD): exact.
    traj.eval(22.0, &mut out);
    assert!(out.iter().all(|b| b[3].abs() < 1e-9 && b[4].abs() < 1e-9));
}

#[test]
fn a_crossing_that_violates_e5_5_is_refused_with_the_criterion_value() {
    let m = robot("two_drones_sim");
    let mut d = data(&m);
    let mut ws = CrossingWorkspace::new(&m).unwrap();
    let p = CrossingParams::default();
    let tol = CrossingTolerance::default();
    let qs = [0.0, Z0, FRAC_PI_2, 0.0];
    let qds = [0.0, 0.0, 0.0, 0.26];
    // Wrong: joint (2) accelerating along the uncontrolled direction.
    let bad = [0.0, 0.0, -0.016, 0.05];
    let spec = CrossingSpec {
        start: &[0.0, Z0, FRAC_PI_2, -0.3],
        singular: &qs,
        singular_velocity: &qds,
        singular_acceleration: &bad,
        end: &[0.0, Z0, 1.54, 0.3],
        t_start: 0.0,
        to_singular: 2.0,
        from_singular: 2.0,
    };
    let err = crossing_waypoints(&m, &mut d, &mut ws, &p, &[0.0; 10], &spec, &tol).unwrap_err();
    // Independent value: explicit sums along the closed-form kernel.
    let qf = two_q(0.0, Z0, FRAC_PI_2, 0.0);
    decoupled::evaluate(&m, &mut d, &qf, &two_qd(&qds), &[], &[]).unwrap();
    decoupled::passive_dynamics(&m, &mut d, &two_qd(&qds));
    let (mt, ct) = decoupled::explicit_lumping(&m, &d);
    let kernel = DVector::from_vec(vec![0.0, 0.0, -1.0 / 1.712, 1.0 / 0.856]).normalize();
    let reference = kernel.dot(&(&mt * DVector::from_row_slice(&bad) + &ct));
    match err {
        CrossingTrajectoryError::Criterion { value, relative, .. } => {
            assert!((value - reference).abs() < 1e-10, "{value} vs {reference}");
            assert!(relative > CrossingTolerance::default().criterion_relative);
            eprintln!("refused: {err}");
            assert!(err.to_string().contains(&format!("{value:e}")));
        }
        other => panic!("expected a criterion error, got {other:?}"),
    }
    // T5.1's printed acceleration, as printed, is refused too (the value is in the header).
    let t51 = [0.0, 0.0, -0.016, -0.028];
    let e = check_crossing(&m, &mut d, &mut ws, &p, &[0.0; 10], &qs, &qds, &t51, &tol).unwrap_err();
    eprintln!("T5.1 as printed: {e}");
    assert!(matches!(e, CrossingTrajectoryError::Criterion { .. }));
    // A configuration that is not singular is refused.
    let e = check_crossing(
        &m,
        &mut d,
        &mut ws,
        &p,
        &[0.0; 10],
        &[0.0, Z0, FRAC_PI_2, 0.3],
        &qds,
        &t51,
        &tol,
    )
    .unwrap_err();
    assert!(matches!(e, CrossingTrajectoryError::NotSingular { .. }), "{e:?}");
}

#[test]
fn shipped_44s_trajectory_is_the_generator_output() {
    let m = robot("two_drones_sim");
    let text = thesis_44s_toml(&m);
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../trajectories/singularity_two_drones_44s.toml");
    if std::env::var_os("FPR_WRITE_TRAJECTORY").is_some() {
        std::fs::write(&path, &text).unwrap();
    }
    let shipped = std::fs::read_to_string(&path).unwrap();
    // Same text up to the last bits of the generated accelerations (platform libm).
    let strip = |t: &str| -> Vec<String> { t.lines().filter(|l| !l.starts_with("qdd")).map(String::from).collect() };
    assert_eq!(
        strip(&shipped),
        strip(&text),
        "trajectories/singularity_two_drones_44s.toml differs from the generator's output"
    );
    // It parses and evaluates like the generator's trajectory.
    let file = fpr_core::parse::parse_trajectory(&shipped, "singularity_two_drones_44s.toml").unwrap();
    assert_eq!(file.coordinates, ["y", "z", "phi", "q2"]);
    let (w, _) = thesis_44s(&m);
    let traj = Trajectory::new(&w, 4).unwrap();
    let (mut a, mut b) = ([[0.0; 6]; 4], [[0.0; 6]; 4]);
    for k in 0..=440 {
        let t = k as f64 * 0.1;
        traj.eval(t, &mut a);
        file.trajectory.eval(t, &mut b);
        for i in 0..4 {
            for k in 0..6 {
                assert!((a[i][k] - b[i][k]).abs() < 1e-12, "t = {t}: {a:?} vs {b:?}");
            }
        }
    }
}

#[test]
fn default_thresholds_on_the_two_drone_robot() {
    // Where Blend::THESIS_FIG_5_5 (ε = 0.01, n_s = 3) switches along the crossing path
    // (φ = π/2): the values quoted in its documentation.
    let m = robot("two_drones_sim");
    let mut d = data(&m);
    let mut ws = CrossingWorkspace::new(&m).unwrap();
    let p = CrossingParams::default();
    let mut inv_kappa = |q2: f64| {
        eval(&m, &mut d, &two_q(0.0, Z0, FRAC_PI_2, q2), &[0.0; 10]);
        ws.analyse(&p, &d).unwrap().inv_kappa
    };
    let mut solve = |target: f64| {
        let (mut lo, mut hi) = (1e-6, 1.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if inv_kappa(mid) < target { lo = mid } else { hi = mid }
        }
        0.5 * (lo + hi)
    };
    let (a, b) = (solve(0.01), solve(0.03));
    eprintln!(
        "two_drones_sim, φ = π/2: 1/κ = 0.01 at |q2| = {a:.4}, 0.03 at |q2| = {b:.4}; 1/κ(0.3) = {:.4}",
        inv_kappa(0.3)
    );
    assert!((a - 0.082).abs() < 0.002 && (b - 0.245).abs() < 0.003, "{a} {b}");
}

#[test]
fn warm_started_svd_converges_at_the_singularity_and_matches_nalgebra() {
    let p = CrossingParams::default();
    for name in ["two_drones_sim", "three_drones"] {
        let m = robot(name);
        let mut d = data(&m);
        let mut ws = CrossingWorkspace::new(&m).unwrap();
        let qs: Vec<f64> = if name == "two_drones_sim" {
            two_q(0.0, Z0, FRAC_PI_2, 0.0).to_vec()
        } else {
            three_singular(&m, &mut d, 0.6, -1.0, -0.75).to_vec()
        };
        // Repeated ticks at the exact singularity (warm start from the previous V).
        let zero = vec![0.0; m.nq()];
        eval(&m, &mut d, &qs, &zero);
        ws.analyse(&p, &d).unwrap(); // cold start
        let mut max_sweeps = 0;
        for _ in 0..200 {
            let a = ws.analyse(&p, &d).unwrap();
            max_sweeps = max_sweeps.max(a.sweeps);
        }
        let last = ws.analyse(&p, &d).unwrap().sweeps;
        eprintln!("{name}: warm analyses at the singularity use ≤ {max_sweeps} sweeps (last {last})");
        assert!(max_sweeps <= 3, "{name}: {max_sweeps} sweeps when warm");
        // A 1 kHz-like path through the singularity: every analysis equals nalgebra's SVD.
        // A cold-started SVD (V = I) at every tick: the warm one must give the same
        // singular values and right singular vectors (up to sign, where the singular
        // value is separated from its neighbours) to 1e-12.
        let idx = if name == "two_drones_sim" { 6 } else { 8 };
        let (mut worst, mut sweeps, mut worst_cold, mut worst_v) = (0.0f64, 0, 0.0f64, 0.0f64);
        let mut cold = CrossingWorkspace::new(&m).unwrap();
        for k in -300..=300 {
            let mut q = qs.clone();
            q[idx] += k as f64 * 2.6e-4;
            eval(&m, &mut d, &q, &zero);
            let a = ws.analyse(&p, &d).unwrap();
            sweeps = sweeps.max(a.sweeps);
            cold.reset();
            cold.analyse(&p, &d).unwrap();
            let (sw, sc) = (ws.singular_values(), cold.singular_values());
            let np = m.np();
            for j in 0..np {
                worst_cold = worst_cold.max((sw[j] - sc[j]).abs() / sc[0]);
                let gap = [j.checked_sub(1), (j + 1 < np).then_some(j + 1)]
                    .iter()
                    .flatten()
                    .map(|&i| (sc[i] - sc[j]).abs() / sc[0])
                    .fold(f64::INFINITY, f64::min);
                if gap > 1e-2 {
                    let (vw, vc) = (
                        ws.right_singular_vectors().column(j),
                        cold.right_singular_vectors().column(j),
                    );
                    let sign = vw.dot(&vc).signum();
                    worst_v = worst_v.max((vw - vc * sign).amax());
                }
            }
            let mut sv: Vec<f64> = d
                .j_p
                .clone()
                .svd(false, false)
                .singular_values
                .iter()
                .copied()
                .collect();
            sv.sort_by(|x, y| y.total_cmp(x));
            for (j, s) in sv.iter().enumerate() {
                worst = worst.max((s - ws.singular_values()[j]).abs() / sv[0]);
            }
            let v = ws.right_singular_vectors();
            assert!((v.transpose() * v - DMatrix::identity(m.np(), m.np())).amax() < 1e-13);
        }
        eprintln!(
            "{name}: warm-started SVD along the path: max |Δs|/s_1 = {worst:.1e} (nalgebra), \
             {worst_cold:.1e} (cold start), max |Δv| = {worst_v:.1e} (cold start), ≤ {sweeps} sweeps per tick"
        );
        assert!(worst < 1e-13, "{name}: {worst}");
        assert!(worst_cold < 1e-12 && worst_v < 1e-12, "{name}: {worst_cold} {worst_v}");
        assert!(sweeps <= 4, "{name}: {sweeps}");
    }
}

/// Feed-forward through the crossing with perfect tracking: the crossing law's `ν_J` and
/// `q̈_p` against the regular inverse `J_p⁻ᵀ(M_t q̈_p + c_t)`, on a trajectory; returns
/// `(max |ν_J| crossing law, max |ν_J| regular, max |q̈_p − q̈_p^d| where blend = 1 or at
/// the crossing tick)`.
fn feed_forward_through(m: &Model, traj: &Trajectory, t0: f64, t1: f64) -> (f64, f64, f64) {
    let mut d = data(m);
    let mut ws = CrossingWorkspace::new(m).unwrap();
    let p = CrossingParams::default();
    let mut o = [[0.0; 6]; 4];
    let (mut max_cross, mut max_reg, mut max_acc_err) = (0.0f64, 0.0f64, 0.0f64);
    let steps = ((t1 - t0) / 1e-3).round() as usize;
    for k in 0..=steps {
        let t = if steps == 0 { t0 } else { t0 + k as f64 * 1e-3 };
        traj.eval(t, &mut o);
        let q = two_q(o[0][0], o[1][0], o[2][0], o[3][0]);
        let qdp = [o[0][1], o[1][1], o[2][1], o[3][1]];
        let qddp = DVector::from_vec(vec![o[0][2], o[1][2], o[2][2], o[3][2]]);
        eval(m, &mut d, &q, &two_qd(&qdp));
        let qx_dot = &d.j_p * DVector::from_row_slice(&qdp);
        let mut qx_ddot = &d.j_p * &qddp;
        for i in 0..2 {
            qx_ddot[2 * i] += d.joint_jdot_qdot[i][1];
            qx_ddot[2 * i + 1] += d.joint_jdot_qdot[i][2];
        }
        let nu = &d.m_t * &qddp + &d.c_t;
        // The regular law is undefined at the crossing tick itself; measure it elsewhere.
        if (t - 22.0).abs() > 1e-9 {
            let inv = d.j_p.transpose().try_inverse().unwrap();
            max_reg = max_reg.max((inv * &nu).norm());
        }
        let input = DroneCoordinateInput {
            q: &q,
            qd: &[0.0; 10],
            eta: &[],
            eta_dot: &[],
            qx_dot: qx_dot.as_slice(),
            qp_dot_desired: &qdp,
            nu_x: qx_ddot.as_slice(),
        };
        drone_coordinate_step(m, &mut d, &mut ws, &p, &input).unwrap();
        max_cross = max_cross.max(ws.nu_j.norm());
        if ws.analysis.blend_kinematics == 1.0 || (t - 22.0).abs() < 1e-9 {
            max_acc_err = max_acc_err.max((&ws.qp_ddot - &qddp).amax());
        }
    }
    (max_cross, max_reg, max_acc_err)
}

#[test]
fn feed_forward_stays_bounded_through_the_crossing() {
    let m = robot("two_drones_sim");
    let (w, _) = thesis_44s(&m);
    let good = Trajectory::new(&w, 4).unwrap();
    // The same flight with T5.1's acceleration as printed (violates E5.5 by 1.4e-3 N·m).
    let mut wb = w.clone();
    wb[2].values[2][2] = -0.016;
    wb[2].values[3][2] = -0.028;
    let bad = Trajectory::new(&wb, 4).unwrap();
    let (c_good, r_good, acc_err) = feed_forward_through(&m, &good, 20.0, 24.0);
    let (c_bad, r_bad, _) = feed_forward_through(&m, &bad, 20.0, 24.0);
    let (c_far, r_far, _) = feed_forward_through(&m, &good, 10.0, 12.0);
    eprintln!(
        "max |ν_J| over the 4 s crossing, N: E5.5-consistent trajectory: crossing law {c_good:.2}, regular inverse {r_good:.2}; \
         T5.1 as printed: crossing law {c_bad:.2}, regular inverse {r_bad:.3e}; far (10–12 s): {c_far:.2} / {r_far:.2}; \
         max |q̈_p − q̈_p^d| where exact: {acc_err:.1e}"
    );
    assert!(
        (c_far - r_far).abs() < 1e-9 * r_far,
        "far from the singularity both laws agree"
    );
    assert!(
        acc_err < 1e-8,
        "E5.19 away from / E5.18 at the singularity reproduce q̈_p^d: {acc_err}"
    );
    assert!(
        c_good < 1.5 * c_far.max(r_good) && c_bad < 1.5 * c_far.max(r_good),
        "crossing law bounded"
    );
    assert!(
        r_bad > r_good,
        "T5.1 as printed makes the regular inverse peak at the crossing"
    );
    // Closer to the crossing than a 1 ms tick: the regular inverse grows like 1/δ on the
    // violating trajectory (and not on the consistent one); the crossing law does not.
    for delta in [1e-4, 1e-5, 1e-6] {
        let (cg, rg, _) = feed_forward_through(&m, &good, 22.0 + delta, 22.0 + delta);
        let (cb, rb, _) = feed_forward_through(&m, &bad, 22.0 + delta, 22.0 + delta);
        eprintln!(
            "t = 22 s + {delta:.0e}: |ν_J| consistent {cg:.2} / {rg:.2}, T5.1 as printed {cb:.2} / {rb:.3e} (crossing law / regular)"
        );
        assert!(cg < 1.5 * c_far && cb < 1.5 * c_far && rg < 1.5 * c_far);
        assert!(rb > 0.01 / delta, "regular inverse {rb} at δ = {delta}");
    }
}

#[test]
fn generator_is_generic_three_drone_crossing() {
    // The three-drone robot through det D = 0 (the thesis does not do it): legs q1 = q2 =
    // 0.6, q3 crossing its singular value with the kernel velocity; every coordinate of
    // q̈ free for E5.5.
    let m = robot("three_drones");
    let mut d = data(&m);
    let mut ws = CrossingWorkspace::new(&m).unwrap();
    let p = CrossingParams::default();
    let tol = CrossingTolerance::default();
    let qs = three_singular(&m, &mut d, 0.6, -1.0, -0.75);
    let zero = [0.0; 9];
    eval(&m, &mut d, &qs, &zero);
    ws.analyse(&p, &d).unwrap();
    let k: Vec<f64> = ws.kernel.iter().map(|x| 0.3 * x).collect();
    let mut qdd = [0.1, -0.05, 0.2, 0.0, 0.05, 0.0, 0.1, -0.1, 0.3];
    let all: Vec<usize> = (0..9).collect();
    let raw = solve_crossing_acceleration(&m, &mut d, &mut ws, &p, &qs, &qs, &k, &mut qdd, &all, &tol).unwrap();
    let start: Vec<f64> = (0..9).map(|i| qs[i] - 0.5 * k[i]).collect();
    let end: Vec<f64> = (0..9).map(|i| qs[i] + 0.5 * k[i]).collect();
    let spec = CrossingSpec {
        start: &start,
        singular: &qs,
        singular_velocity: &k,
        singular_acceleration: &qdd,
        end: &end,
        t_start: 0.0,
        to_singular: 2.0,
        from_singular: 2.0,
    };
    let (w, check) = crossing_waypoints(&m, &mut d, &mut ws, &p, &qs, &spec, &tol).unwrap();
    let traj = Trajectory::new(&w, 4).unwrap();
    let mut o = [[0.0; 6]; 9];
    traj.eval(2.0, &mut o);
    let q: Vec<f64> = o.iter().map(|b| b[0]).collect();
    let qd: Vec<f64> = o.iter().map(|b| b[1]).collect();
    let a: Vec<f64> = o.iter().map(|b| b[2]).collect();
    eval(&m, &mut d, &q, &qd);
    let (null, _, _) = nalgebra_null(&d.j_p);
    decoupled::passive_dynamics(&m, &mut d, &qd);
    let (mt, ct) = decoupled::explicit_lumping(&m, &d);
    let f = &mt * DVector::from_vec(a) + &ct;
    let e55 = null.dot(&f);
    let det = |d: &mut Data, q: &[f64]| {
        forward_kinematics(&m, d, q).unwrap();
        platform_det_d(&m, d).unwrap()
    };
    let (d0, d1) = (det(&mut d, &start), det(&mut d, &end));
    eprintln!(
        "three_drones crossing: E5.5 before the correction {raw:.3e}, after {:.1e} (independent {e55:.1e} of |f| = {:.2}); det D {d0:.3e} → {d1:.3e}",
        check.criterion,
        f.norm()
    );
    assert!(e55.abs() < 1e-9 * f.norm());
    assert!(d0 * d1 < 0.0, "det D does not change sign: {d0} → {d1}");
}

#[test]
fn finite_and_continuous_through_three_drone_singularities() {
    let m = robot("three_drones");
    let p = CrossingParams::default();
    let mut d0 = data(&m);
    for (a, lo, hi) in [(0.6, -1.0, -0.75), (0.5, -1.0, -0.6)] {
        let qs = three_singular(&m, &mut d0, a, lo, hi);
        let run = |steps: usize| {
            let mut d = data(&m);
            let mut ws = CrossingWorkspace::new(&m).unwrap();
            let (mut track, mut max_nu) = (Continuity::default(), 0.0f64);
            for k in 0..=steps {
                let mut q = qs.to_vec();
                q[8] += -0.05 + 0.1 * k as f64 / steps as f64;
                let input = DroneCoordinateInput {
                    q: &q,
                    qd: &[0.0; 9],
                    eta: &[0.0; 9],
                    eta_dot: &[0.0; 9],
                    qx_dot: &[0.05, -0.02, 0.1, 0.03, 0.0, -0.01, 0.02, 0.04, -0.03],
                    qp_dot_desired: &[0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2],
                    nu_x: &[0.2, 0.1, -0.3, 0.05, 0.0, 0.1, -0.1, 0.2, 0.0],
                };
                drone_coordinate_step(&m, &mut d, &mut ws, &p, &input).unwrap();
                track.record(&mut ws, None, q[8]);
                max_nu = max_nu.max(ws.nu_j.amax());
            }
            (track.jump, max_nu)
        };
        let (j1, j2, nu) = halving_the_step_halves_the_jumps(run, 2000);
        eprintln!(
            "three_drones q1 = q2 = {a}, q3 = {:.4} ± 0.05: max jump {j1:.3e} (step 5e-5), {j2:.3e} (step 2.5e-5); max |ν_J| {nu:.1} N",
            qs[8]
        );
    }
}

// --- Three-drone reconfiguration (issue 13 §3: `reconfiguration_three_drones`) -------

/// Platform height of the reconfiguration, m (ours: drone 1 hangs up to 0.79 m below
/// the platform; 1.5 m keeps it 0.7 m above the floor).
const THREE_Z: f64 = 1.5;
/// Legs 1 and 2 at the crossing: `q1 = −b`, `q2 = b`, leg 3 in the platform plane.
const THREE_B: f64 = 1.1;
/// Platform pitch θ of the whole flight, rad (ours, see the trajectory header).
const THREE_THETA: f64 = 0.3;
/// Swing of legs 1 and 2 on each side of the crossing, rad.
const THREE_SWING: f64 = 0.3;

fn three_q(phi: f64, legs: [f64; 3]) -> [f64; 9] {
    [0.0, 0.0, THREE_Z, phi, THREE_THETA, 0.0, legs[0], legs[1], legs[2]]
}

/// E5.5 at rest (gravity only) along the unit kernel at legs `(−b, b, 0)`, platform roll `phi`.
fn three_gravity_criterion(m: &Model, d: &mut Data, ws: &mut CrossingWorkspace, phi: f64) -> f64 {
    eval(m, d, &three_q(phi, [-THREE_B, THREE_B, 0.0]), &[0.0; 9]);
    ws.reset();
    ws.analyse(&CrossingParams::default(), d).unwrap();
    ws.kernel.dot(&d.c_t)
}

/// The platform roll that makes gravity orthogonal to the uncontrolled direction at the
/// crossing (the thesis's choice for its two-drone crossing, §5.3: arms vertical), by
/// bisection on [0.05, 0.35] rad.
fn three_gravity_free_roll(m: &Model, d: &mut Data, ws: &mut CrossingWorkspace) -> f64 {
    let (mut lo, mut hi) = (0.05, 0.35);
    let f_lo = three_gravity_criterion(m, d, ws, lo);
    assert!(f_lo * three_gravity_criterion(m, d, ws, hi) < 0.0);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if three_gravity_criterion(m, d, ws, mid) * f_lo > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Durations of the reconfiguration flight, s: hold, to the crossing, from it, hold.
const THREE_T: [f64; 4] = [8.0, 2.0, 2.0, 12.0];

/// The reconfiguration flight of `three_drones` (see the header it writes).
fn three_reconfiguration(m: &Model) -> (Vec<Waypoint>, String) {
    let mut d = data(m);
    let mut ws = CrossingWorkspace::new(m).unwrap();
    let p = CrossingParams::default();
    let tol = CrossingTolerance::default();
    let phi = three_gravity_free_roll(m, &mut d, &mut ws);
    let (b, s) = (THREE_B, THREE_SWING);
    let start = three_q(phi, [-b + s, b + s, 0.0]);
    let qs = three_q(phi, [-b, b, 0.0]);
    let end = three_q(phi, [-b - s, b - s, 0.0]);
    // Legs 1 and 2 turn together (the direction of grad det D at the crossing) at
    // 0.26 rad/s, T5.1's ratio of crossing speed to mean speed (0.26 against 0.3 rad / 2 s).
    let v = 0.26 * s / 0.3;
    let qds = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -v, -v, 0.0];
    let mut qdds = [0.0; 9];
    let all: Vec<usize> = (0..9).collect();
    let raw = solve_crossing_acceleration(m, &mut d, &mut ws, &p, &qs, &qs, &qds, &mut qdds, &all, &tol).unwrap();
    // E5.5 already holds with q̈ = 0 (the header says so): keep the rounding out of the file.
    assert!(raw.abs() < 1e-12, "E5.5 at q̈ = 0: {raw}");
    qdds = [0.0; 9];
    let gravity = three_gravity_criterion(m, &mut d, &mut ws, phi);
    assert!(gravity.abs() < 1e-12, "gravity along the kernel: {gravity}");
    let t0 = THREE_T[0];
    let spec = CrossingSpec {
        start: &start,
        singular: &qs,
        singular_velocity: &qds,
        singular_acceleration: &qdds,
        end: &end,
        t_start: t0,
        to_singular: THREE_T[1],
        from_singular: THREE_T[2],
    };
    let (w, check) = crossing_waypoints(m, &mut d, &mut ws, &p, &qs, &spec, &tol).unwrap();
    assert!(check.criterion.abs() < 1e-12, "E5.5 = {}", check.criterion);
    let t_end = t0 + THREE_T[1] + THREE_T[2] + THREE_T[3];
    let mut all_w = vec![rest_waypoint(0.0, &start)];
    all_w.extend(w);
    all_w.push(rest_waypoint(t_end, &end));
    let det = |d: &mut Data, q: &[f64]| {
        forward_kinematics(m, d, q).unwrap();
        platform_det_d(m, d).unwrap()
    };
    let (d0, d1) = (det(&mut d, &start), det(&mut d, &end));
    let ik = |d: &mut Data, ws: &mut CrossingWorkspace, q: &[f64]| {
        eval(m, d, q, &[0.0; 9]);
        ws.reset();
        ws.analyse(&p, d).unwrap();
        let sv = ws.singular_values();
        (ws.analysis.inv_kappa, sv[7] / sv[0])
    };
    let (k0, _) = ik(&mut d, &mut ws, &start);
    let (k1, _) = ik(&mut d, &mut ws, &end);
    let (_, second) = ik(&mut d, &mut ws, &qs);
    let header = format!(
        "Three-drone robot (robots/three_drones.toml): an in-flight change of assembly mode through
the singularity det D = 0 of the platform (E3.8-E3.9), which the thesis does not fly (§3.1.2:
\"un changement de configuration ... nécessite de traverser une singularité\").
Coordinates q_p = [x y z phi theta psi q1 q2 q3] (m, rad; Bryant angles E2.1; q_i > 0 raises
drone i above the platform plane, SPEC §9). Written by the generator
fpr_core::control::crossing_trajectory (test `shipped_reconfiguration_trajectory_is_the_generator_output`
in crates/fpr-core/tests/crossing.rs rewrites it with FPR_WRITE_TRAJECTORY=1).
Segments {t0} s (hold), {} s, {} s, {} s (hold), degree 9 (continuity 4): derivatives 3 and 4
zero at every waypoint; rest at t = 0, {t0}, {}, {t_end}; the crossing at t = {}.

Every number is ours (the thesis has no three-drone crossing); why:
* the crossing configuration: legs 1 and 2 at q1 = -{b}, q2 = +{b} (drone 1 below, drone 2
  above the platform plane), leg 3 in the platform plane. The whole line q1 = -q2, q3 = 0 is
  singular (the planes P_1, P_2, P_3 and P_4 of E3.8 meet in a point). Maps of det D and of
  the singular values of J_p over q_i in [-1.45, 1.45] (thesis Fig. 3.5's range) showed:
  - the thesis's hint, all legs through the platform plane together (q1 = q2 = q3 = 0), is
    a degenerate point of the singular set (the four planes coincide: only in-plane forces
    reach the platform); of the straight paths we sampled from the workspace [-pi/2, 0]^3
    to all-positive legs, those that cross det D = 0 only once all pass through it;
  - on the other sheets, either the gravity part of E5.5 is large (e.g. legs 1, 2 through
    the plane together, q1 = q2 = 0: the platform and legs would have to accelerate at
    ~67 units/s^2 along the unit kernel; the nearest E5.5-consistent acceleration drops
    the platform at 9 m/s^2), or a second
    singular value is small (the sheets with a kernel antisymmetric in q1, q2 come in
    pairs 0.2-0.3 rad apart, and J_p is ill-conditioned between them);
  - here J_p loses rank 1 only (s_8/s_1 = {second:.3} at the crossing), both ends are
    regular (1/cond(J_p) = {k0:.4} at the start, {k1:.4} at the end; the crossing law is
    purely regular above 0.03) and det D changes sign ({d0:+.4} m to {d1:+.4} m).
* the platform attitude: theta = {THREE_THETA} rad, and phi = {phi:.6} rad found by bisection
  so that gravity is orthogonal to the uncontrolled direction at the crossing (E5.5 at rest
  below 1e-12 N, N·m), the thesis's choice for its crossing (§5.3, arms vertical). A
  level platform would need the platform to accelerate at ~23 units/s^2 along the kernel.
* the crossing motion: legs 1 and 2 turn together by -{s} rad on each side (the direction
  of grad det D there), {v:.2} rad/s at the crossing (T5.1's ratio of crossing speed to mean
  speed, 0.26 against 0.3 rad in 2 s); 2 s + 2 s as T5.1.
* the crossing acceleration: q'' = 0. With the crossing velocity E5.5 holds already
  (|E5.5| < 1e-12: the velocity terms vanish along the kernel too); otherwise the generator
  takes the nearest acceleration (Euclidean, every coordinate free) that satisfies it.
  Checked when the file is generated and by the tests.
* z = {THREE_Z} m: drone 1 hangs up to 0.8 m below the platform.
* hold {t0} s before (start from the static hover attitude) and {} s after (recovery).",
        THREE_T[1],
        THREE_T[2],
        THREE_T[3],
        t0 + THREE_T[1] + THREE_T[2],
        t0 + THREE_T[1],
        THREE_T[3],
    );
    (all_w, header)
}

fn three_reconfiguration_toml(m: &Model) -> String {
    let (w, header) = three_reconfiguration(m);
    to_toml(
        "reconfiguration_three_drones",
        "Three-drone robot: in-flight change of assembly mode through det D = 0 (legs 1 and 2 turn together, leg 3 in the platform plane)",
        &header,
        &["x", "y", "z", "phi", "theta", "psi", "q1", "q2", "q3"],
        &w,
        &[
            "start at rest (det D < 0)",
            "start of the crossing, at rest",
            "the singularity det D = 0: E5.5 holds, gravity orthogonal to the kernel",
            "end of the crossing, at rest (det D > 0)",
            "end at rest",
        ],
        4,
    )
}

#[test]
fn reconfiguration_crossing_satisfies_e5_5_and_changes_the_assembly_mode() {
    // Independent of the generator's own check: at t = 10 s of the generated trajectory,
    // the kernel of J_p by nalgebra's SVD, M_t and c_t by the explicit sums of E2.15–E2.17.
    let m = robot("three_drones");
    let (w, _) = three_reconfiguration(&m);
    let traj = Trajectory::new(&w, 4).unwrap();
    let mut d = data(&m);
    let mut o = [[0.0; 6]; 9];
    let at = |t: f64, o: &mut [[f64; 6]; 9], k: usize| -> Vec<f64> {
        traj.eval(t, o);
        o.iter().map(|b| b[k]).collect()
    };
    let (q, qd, qdd) = (at(10.0, &mut o, 0), at(10.0, &mut o, 1), at(10.0, &mut o, 2));
    eval(&m, &mut d, &q, &qd);
    let (null, s_min, s_next) = nalgebra_null(&d.j_p);
    decoupled::passive_dynamics(&m, &mut d, &qd);
    let (mt, ct) = decoupled::explicit_lumping(&m, &d);
    let f = &mt * DVector::from_vec(qdd) + &ct;
    let e55 = null.dot(&f);
    // Gravity alone (at rest) along the kernel: the reason for the platform's roll.
    eval(&m, &mut d, &q, &[0.0; 9]);
    decoupled::passive_dynamics(&m, &mut d, &[0.0; 9]);
    let (_, c0) = decoupled::explicit_lumping(&m, &d);
    let det = |d: &mut Data, q: &[f64]| {
        forward_kinematics(&m, d, q).unwrap();
        platform_det_d(&m, d).unwrap()
    };
    let (d0, ds, d1) = (
        det(&mut d, &at(8.0, &mut o, 0)),
        det(&mut d, &q),
        det(&mut d, &at(12.0, &mut o, 0)),
    );
    // det D along the crossing, every 10 ms: one sign change, at the crossing.
    let mut changes = Vec::new();
    let mut prev = d0;
    for k in 1..=400 {
        let t = 8.0 + k as f64 * 0.01;
        let v = det(&mut d, &at(t, &mut o, 0));
        if v * prev < 0.0 {
            changes.push(t);
        }
        prev = v;
    }
    eprintln!(
        "reconfiguration crossing at 10 s: singular values {s_min:.1e}, next {s_next:.3}; E5.5 = {e55:.1e} (|M_t q̈ + c_t| = {:.2}), gravity along the kernel {:.1e} (|c_t| = {:.2}); det D {d0:+.4} (8 s), {ds:.1e} (10 s), {d1:+.4} (12 s), sign changes at {changes:?} s",
        f.norm(),
        null.dot(&c0),
        c0.norm()
    );
    assert!(s_min < 1e-12 && s_next > 0.1, "rank loss 1");
    assert!(e55.abs() < 1e-9 * f.norm(), "E5.5 = {e55}");
    assert!(null.dot(&c0).abs() < 1e-9 * c0.norm());
    assert!(d0 < -0.1 && d1 > 0.1 && ds.abs() < 1e-12);
    assert!(changes.len() == 1 && (changes[0] - 10.0).abs() < 0.011, "{changes:?}");
}

#[test]
fn shipped_reconfiguration_trajectory_is_the_generator_output() {
    let m = robot("three_drones");
    let text = three_reconfiguration_toml(&m);
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../trajectories/reconfiguration_three_drones.toml");
    if std::env::var_os("FPR_WRITE_TRAJECTORY").is_some() {
        std::fs::write(&path, &text).unwrap();
    }
    let shipped = std::fs::read_to_string(&path).unwrap();
    let strip = |t: &str| -> Vec<String> {
        t.lines()
            .filter(|l| !l.starts_with("qdd") && !l.starts_with("q = "))
            .map(String::from)
            .collect()
    };
    assert_eq!(
        strip(&shipped),
        strip(&text),
        "trajectories/reconfiguration_three_drones.toml differs from the generator's output"
    );
    let file = fpr_core::parse::parse_trajectory(&shipped, "reconfiguration_three_drones.toml").unwrap();
    let (w, _) = three_reconfiguration(&m);
    let traj = Trajectory::new(&w, 4).unwrap();
    let (mut a, mut b) = ([[0.0; 6]; 9], [[0.0; 6]; 9]);
    let end = traj.span().1;
    for k in 0..=(end * 10.0) as usize {
        let t = k as f64 * 0.1;
        traj.eval(t, &mut a);
        file.trajectory.eval(t, &mut b);
        for i in 0..9 {
            for k in 0..6 {
                assert!((a[i][k] - b[i][k]).abs() < 1e-9, "t = {t}: {a:?} vs {b:?}");
            }
        }
    }
}

// --- Property: random three-drone robots through their singular configurations -------

/// `three_drones` with each leg's platform radius ℓ_p ∈ [0.07, 0.13] m, length
/// ℓ_{R_i O_i} ∈ [0.65, 0.95] m, leg mass ∈ [0.4, 0.8] kg and drone mass ∈ [1.2, 1.8] kg
/// drawn independently (so the robot has no symmetry left).
fn random_three_drone(rng: &mut Rng) -> (Model, String) {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../robots/three_drones.toml");
    let mut text = std::fs::read_to_string(path).unwrap();
    let mut desc = String::new();
    for _ in 0..3 {
        let (lp, l) = (0.1 + 0.03 * rng.next(), 0.8 + 0.15 * rng.next());
        let (ml, md) = (0.6 + 0.2 * rng.next(), 1.5 + 0.3 * rng.next());
        text = text
            .replacen("d = 0.1\n", &format!("d = {lp}\n"), 1)
            .replacen("mass = 0.6\n", &format!("mass = {ml}\n"), 1)
            .replacen(
                "point = [0.8, 0.0, 0.0]\nmass = 1.5\n",
                &format!("point = [{l}, 0.0, 0.0]\nmass = {md}\n"),
                1,
            );
        desc += &format!("(ℓp {lp:.3}, ℓ {l:.3}, m {ml:.2}/{md:.2}) ");
    }
    let (m, _) = fpr_core::parse::load_str(&text, "random three_drones").unwrap();
    (m, desc)
}

/// A rank-1 singular configuration of `m` (det D = 0, second-smallest singular value of
/// `J_p` above 3 % of the largest) on a random line through random legs: `(q_s, u)` with
/// `u` the unit direction of the line in leg space.
fn random_three_singular(m: &Model, rng: &mut Rng) -> ([f64; 9], [f64; 3]) {
    let mut d = data(m);
    let mut ws = CrossingWorkspace::new(m).unwrap();
    // A tilted platform (det D does not depend on the platform pose, J_p's conditioning does).
    let pose = |l: [f64; 3]| [0.0, 0.0, 1.5, 0.14, -0.08, 0.0, l[0], l[1], l[2]];
    let det = |d: &mut Data, l: [f64; 3]| {
        forward_kinematics(m, d, &pose(l)).unwrap();
        platform_det_d(m, d).unwrap()
    };
    loop {
        let a = [1.2 * rng.next(), 1.2 * rng.next(), 1.2 * rng.next()];
        let u = [rng.next(), rng.next(), rng.next()];
        let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        let u = [u[0] / n, u[1] / n, u[2] / n];
        let at = |s: f64| [a[0] + s * u[0], a[1] + s * u[1], a[2] + s * u[2]];
        let (mut lo, mut f_lo) = (-0.5, det(&mut d, at(-0.5)));
        let mut hi = None;
        for k in 1..=50 {
            let s = -0.5 + k as f64 / 50.0;
            if det(&mut d, at(s)) * f_lo < 0.0 {
                hi = Some(s);
                break;
            }
            lo = s;
            f_lo = det(&mut d, at(s));
        }
        let Some(mut hi) = hi else { continue };
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if det(&mut d, at(mid)) * f_lo > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let qs = pose(at(0.5 * (lo + hi)));
        eval(m, &mut d, &qs, &[0.0; 9]);
        ws.reset();
        ws.analyse(&CrossingParams::default(), &d).unwrap();
        let s = ws.singular_values();
        if s[7] / s[0] > 0.03 && s[8] / s[0] < 1e-9 {
            return (qs, u);
        }
    }
}

#[test]
fn criterion_and_blended_kinematics_are_continuous_through_random_three_drone_singularities() {
    // Property over random (asymmetric) three-drone robots and random rank-1 singular
    // configurations of each: along a line through the singularity (±0.05 rad of the
    // legs), with fixed demanded motion, the blended q̇_p, q̈_p, ν_J and E5.5's value
    // (the kernel's sign aligned step to step: the kernel is a direction) are finite, and
    // halving the step halves the largest change between steps (Lipschitz: no jump).
    let mut rng = Rng(2026);
    let p = CrossingParams::default();
    for _ in 0..5 {
        let (m, desc) = random_three_drone(&mut rng);
        let (qs, u) = random_three_singular(&m, &mut rng);
        let qd: Vec<f64> = (0..9).map(|_| 0.1 * rng.next()).collect();
        let nu_x: Vec<f64> = (0..9).map(|_| 0.5 * rng.next()).collect();
        let qx_dot: Vec<f64> = (0..9).map(|_| 0.1 * rng.next()).collect();
        let run = |steps: usize| {
            let mut d = data(&m);
            let mut ws = CrossingWorkspace::new(&m).unwrap();
            let (mut track, mut max_crit) = (Continuity::default(), 0.0f64);
            for k in 0..=steps {
                let s = -0.05 + 0.1 * k as f64 / steps as f64;
                let mut q = qs.to_vec();
                for i in 0..3 {
                    q[6 + i] += s * u[i];
                }
                let input = DroneCoordinateInput {
                    q: &q,
                    qd: &qd,
                    eta: &[0.0; 9],
                    eta_dot: &[0.0; 9],
                    qx_dot: &qx_dot,
                    qp_dot_desired: &qd,
                    nu_x: &nu_x,
                };
                let crit = drone_coordinate_step(&m, &mut d, &mut ws, &p, &input).unwrap();
                let crit = track.record(&mut ws, Some(crit), s);
                max_crit = max_crit.max(crit.abs());
            }
            (track.jump, max_crit)
        };
        let (j1, j2, crit) = halving_the_step_halves_the_jumps(run, 1000);
        eprintln!(
            "{desc}: singular legs {:.3?}, line {u:.2?}: max jump {j1:.3e} (step 1e-4), {j2:.3e} (step 5e-5); max |E5.5| {crit:.3}",
            &qs[6..]
        );
    }
}

// --- The T5.1 optimiser (§5.3.1) ------------------------------------------------------

#[test]
fn optimised_crossing_against_t51() {
    // T5.1's setting: configurations at start / crossing / end fixed (φ = π/2, π/2, 1.54;
    // q2 = −0.3, 0, 0.3), joint (1) fixed; free: q̇2 and φ̈ at the crossing, q̈2 from E5.5.
    // Starting point: T5.1's own values (q̇2 = 0.26, φ̈ = −0.016).
    use fpr_core::control::crossing_trajectory::{CrossingFreeValues, crossing_cost, optimise_crossing};
    let m = robot("two_drones_sim");
    let mut d = data(&m);
    let mut ws = CrossingWorkspace::new(&m).unwrap();
    let p = CrossingParams::default();
    let tol = CrossingTolerance::default();
    let spec = CrossingSpec {
        start: &[0.0, Z0, FRAC_PI_2, -0.3],
        singular: &[0.0, Z0, FRAC_PI_2, 0.0],
        singular_velocity: &[0.0, 0.0, 0.0, 0.26],
        singular_acceleration: &[0.0, 0.0, -0.016, -0.028],
        end: &[0.0, Z0, 1.54, 0.3],
        t_start: 0.0,
        to_singular: 2.0,
        from_singular: 2.0,
    };
    for w_angle in [10.0, 1000.0] {
        let free = CrossingFreeValues {
            velocity: &[3],
            acceleration: &[2],
            solve_for: 3,
            w_angle,
            dt: 0.01,
            max_evaluations: 150,
        };
        let opt = optimise_crossing(&m, &mut d, &mut ws, &p, &[0.0; 10], &spec, &free, &tol).unwrap();
        let (qd, qdd) = (&opt.singular_velocity, &opt.singular_acceleration);
        eprintln!(
            "w_angle {w_angle}: optimum q̇2 = {:.4}, φ̈ = {:.5}, q̈2 = {:.5} (T5.1: 0.26, −0.016, −0.028); cost {:.4} (thrust {:.3} N², angle {:.3e}, peak {:.2} N) against {:.4} at T5.1's q̇2, φ̈ ({} evaluations)",
            qd[3],
            qdd[2],
            qdd[3],
            opt.cost.total,
            opt.cost.thrust,
            opt.cost.angle,
            opt.cost.thrust_peak,
            opt.start_cost.total,
            opt.evaluations
        );
        assert!(opt.cost.total <= opt.start_cost.total);
        // E5.5 at the optimum, independently: closed-form kernel, explicit sums.
        let qf = two_q(0.0, Z0, FRAC_PI_2, 0.0);
        let qdf = two_qd(&[qd[0], qd[1], qd[2], qd[3]]);
        decoupled::evaluate(&m, &mut d, &qf, &qdf, &[], &[]).unwrap();
        decoupled::passive_dynamics(&m, &mut d, &qdf);
        let (mt, ct) = decoupled::explicit_lumping(&m, &d);
        let kernel = DVector::from_vec(vec![0.0, 0.0, -1.0 / 1.712, 1.0 / 0.856]).normalize();
        let f = &mt * DVector::from_row_slice(qdd) + &ct;
        assert!(kernel.dot(&f).abs() < 1e-9 * f.norm(), "E5.5 = {}", kernel.dot(&f));
        // A local minimum: no better point on a small cross around it.
        let cost_at = |d: &mut Data, ws: &mut CrossingWorkspace, v: f64, a: f64| {
            let mut qdd = [0.0, 0.0, a, 0.0];
            let qd = [0.0, 0.0, 0.0, v];
            solve_crossing_acceleration(&m, d, ws, &p, &[0.0; 10], spec.singular, &qd, &mut qdd, &[3], &tol).unwrap();
            let s = CrossingSpec {
                singular_velocity: &qd,
                singular_acceleration: &qdd,
                ..spec
            };
            let (w, _) = crossing_waypoints(&m, d, ws, &p, &[0.0; 10], &s, &tol).unwrap();
            let traj = Trajectory::new(&w, 4).unwrap();
            crossing_cost(&m, d, ws, &p, &[0.0; 10], &traj, (0.0, 4.0, 0.01), w_angle)
                .unwrap()
                .total
        };
        let c0 = cost_at(&mut d, &mut ws, qd[3], qdd[2]);
        for (dv, da) in [(0.01, 0.0), (-0.01, 0.0), (0.0, 0.002), (0.0, -0.002)] {
            let c = cost_at(&mut d, &mut ws, qd[3] + dv, qdd[2] + da);
            assert!(c >= c0 - 1e-9 * c0, "({dv}, {da}): {c} < {c0}");
        }
    }
}
