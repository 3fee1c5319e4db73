//! Quadrotor allocation (E1.3–E1.5) and singularity measures (E3.8–E3.9, `J_p` rank).

mod common;
use common::{Rng, data, robot};
use fpr_core::allocation::{omega_squared, wrench};
use fpr_core::decoupled;
use fpr_core::kinematics::forward_kinematics;
use fpr_core::singularity::{SvdWorkspace, jp_singular_values, platform_det_d};
use nalgebra::{Matrix4, Vector3, Vector4};

#[test]
fn allocation_matches_e1_3_and_round_trips() {
    let m = robot("three_drones");
    let r = &m.drones[0].rotors;
    let (kt, kd, h) = (1.5e-5, 5e-7, 0.15);
    let mut rng = Rng(61);
    for _ in 0..20 {
        let w = Vector4::from_iterator((0..4).map(|_| 400.0 + 300.0 * rng.next()));
        let om = w.map(|x| x * x);
        let wr = wrench(r, &om);
        // E1.3 written out.
        let expect = [
            0.0,
            0.0,
            kt * om.sum(),
            kt * h * (-om[0] + om[1] - om[2] + om[3]),
            kt * h * (om[0] - om[1] - om[2] + om[3]),
            kd * (-om[0] - om[1] + om[2] + om[3]),
        ];
        for k in 0..6 {
            assert!((wr[k] - expect[k]).abs() < 1e-12 * (1.0 + expect[k].abs()), "row {k}");
        }
        // E1.5: Ω = Q_r⁻¹ [f_z; m] recovers the rotor speeds.
        let back = omega_squared(r, wr[2], &Vector3::new(wr[3], wr[4], wr[5]));
        assert!((back - om).norm() < 1e-8 * om.norm());
    }
    let qr: Matrix4<f64> = r.allocation.fixed_rows::<4>(2).into_owned();
    assert!((qr * r.allocation_inverse - Matrix4::identity()).norm() < 1e-12);
    // Rotor positions: counter-clockwise from x_d the rotors are 2, 4, 1, 3 (§1.1.1),
    // and d is the distance between adjacent rotors (D1–D3).
    let ang = |j: usize| {
        r.positions[j][1]
            .atan2(r.positions[j][0])
            .rem_euclid(std::f64::consts::TAU)
    };
    let mut order: Vec<usize> = (0..4).collect();
    order.sort_by(|a, b| ang(*a).total_cmp(&ang(*b)));
    assert_eq!(order.iter().map(|j| j + 1).collect::<Vec<_>>(), vec![2, 4, 1, 3]);
    assert!(((r.positions[0] - r.positions[2]).norm() - 0.3).abs() < 1e-15);
}

#[test]
fn det_d_vanishes_on_a_constructed_singularity_and_not_inside_the_workspace() {
    let m = robot("three_drones");
    let mut d = data(&m);
    let mut ws = SvdWorkspace::new(&m);
    let zero = [0.0; 9];
    let eval = |d: &mut fpr_core::Data, ws: &mut SvdWorkspace, q: &[f64]| {
        decoupled::evaluate(&m, d, q, &zero, &zero, &zero).unwrap();
        let det = platform_det_d(&m, d).unwrap();
        let cond = jp_singular_values(d, ws);
        (det, cond, ws.s[ws.s.len() - 1])
    };
    // All legs in the platform plane (q_i = 0): the four planes coincide — singular.
    // The determinant does not depend on the platform pose (§3.1.2).
    let mut rng = Rng(71);
    for _ in 0..5 {
        let mut q = [0.0; 9];
        for k in 0..6 {
            q[k] = rng.next();
        }
        let (det, cond, smin) = eval(&mut d, &mut ws, &q);
        assert!(det.abs() < 1e-14, "det D = {det}");
        assert!(smin < 1e-12 && cond > 1e10, "σ_min = {smin}, cond = {cond}");
    }
    // Inside q_i ∈ [−π/2, 0], away from the boundary: far from zero and J_p regular;
    // |det D| is invariant under rigid motions of the robot.
    let mut min_det = f64::INFINITY;
    for _ in 0..200 {
        let mut q = [0.0; 9];
        for k in 0..6 {
            q[k] = rng.next();
        }
        for k in 6..9 {
            q[k] = -0.3 - 1.0 * (rng.next() * 0.5 + 0.5); // [−1.3, −0.3]
        }
        let (det, cond, _) = eval(&mut d, &mut ws, &q);
        let mut q0 = q;
        q0[..6].fill(0.0);
        let (det0, _, _) = eval(&mut d, &mut ws, &q0);
        assert!(
            (det - det0).abs() < 1e-12,
            "det D depends on the platform pose: {det} vs {det0}"
        );
        assert!(cond < 1e4, "cond(J_p) = {cond} at {q:?}");
        min_det = min_det.min(det.abs());
    }
    assert!(min_det > 5e-4, "min |det D| = {min_det} (Fig. 3.5 threshold 5e-4)");
    // A singular configuration with the legs tilted: the three P_i meet on the
    // platform axis at z = −ℓ_p tan q (symmetric legs); P_4 is z = ℓ sin q; they all
    // share a point only at q = 0 — so an asymmetric singularity is found by bisection
    // on q3 with q1, q2 fixed, and J_p loses rank there too.
    let det_at = |d: &mut fpr_core::Data, q3: f64| {
        let q = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.6, q3];
        forward_kinematics(&m, d, &q).unwrap();
        platform_det_d(&m, d).unwrap()
    };
    let (mut lo, mut hi) = (-1.0, -0.75); // det D: +3.8e-2 and −4.3e-4 there
    let mut f_lo = det_at(&mut d, lo);
    assert!(f_lo * det_at(&mut d, hi) < 0.0, "no sign change to bisect");
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        let f = det_at(&mut d, mid);
        if f * f_lo > 0.0 {
            lo = mid;
            f_lo = f;
        } else {
            hi = mid;
        }
    }
    let q = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.6, 0.5 * (lo + hi)];
    let (det, cond, _) = eval(&mut d, &mut ws, &q);
    assert!(
        det.abs() < 1e-12 && cond > 1e8,
        "det {det} cond {cond} at q3 = {}",
        q[8]
    );
}
