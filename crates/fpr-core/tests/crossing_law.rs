//! The crossing controller (`kind = "crossing"`, thesis §5.2) against the regular
//! two-drone law at the singularity `q_2 = 0` of `two_drones_sim`, on the shipped T5.2
//! crossing (`trajectories/singularity_two_drones_44s.toml`, E5.5 satisfied at 22 s).
//!
//! Independent reference for the thrust: the trajectory's own feed-forward,
//! `ν_ff = M_t q̈_p^d + c_t` at the reference, solved for the drone forces by nalgebra's
//! SVD pseudo-inverse of `J_pᵀ` (exact at the crossing because E5.5 holds there).

mod common;
use common::{data, three_singular};
use fpr_core::control::crossing_law::CrossingLaw;
use fpr_core::control::two_drone::TwoDrone;
use fpr_core::control::{Estimate, Reference};
use fpr_core::parse::{self, RobotFile};
use fpr_core::{Model, decoupled, kinematics};
use std::path::PathBuf;

fn load(name: &str) -> (Model, RobotFile) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../robots")
        .join(format!("{name}.toml"));
    parse::load(&p).unwrap()
}

fn trajectory() -> fpr_core::control::trajectory::Trajectory {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../trajectories/singularity_two_drones_44s.toml");
    parse::load_trajectory(&p).unwrap().trajectory
}

/// Full `q` of `two_drones_sim` (`[y x z ψ θ φ q2 q3 φ1 q4]`) from `q_p = [y z φ q2]`
/// with both drones level (`φ + q2 + q3 = 0`, drone 1 turned by `φ1 = π` as in the
/// two-drone hover of the conformance tests).
fn full_q(qp: &[f64; 4]) -> Vec<f64> {
    vec![
        qp[0],
        0.0,
        qp[1],
        0.0,
        0.0,
        qp[2],
        qp[3],
        -qp[2] - qp[3],
        std::f64::consts::PI,
        0.0,
    ]
}

fn full_qd(qdp: &[f64; 4]) -> Vec<f64> {
    vec![
        qdp[0],
        0.0,
        qdp[1],
        0.0,
        0.0,
        qdp[2],
        qdp[3],
        -qdp[2] - qdp[3],
        0.0,
        0.0,
    ]
}

/// Peak desired thrust of each law over one tick at the estimate `(q, q̇)` for the
/// reference at `t` of the shipped crossing.
struct Run {
    crossing: f64,
    regular: f64,
    feed_forward: f64,
    inv_kappa: f64,
}

fn at(t: f64, dq_p: [f64; 4], dqd_p: [f64; 4]) -> Run {
    let (m, mut f) = load("two_drones_sim");
    let traj = trajectory();
    let mut o = [[0.0; 6]; 4];
    traj.eval(t, &mut o);
    let qp = [o[0][0], o[1][0], o[2][0], o[3][0]];
    let qdp = [o[0][1], o[1][1], o[2][1], o[3][1]];
    let qddp = [o[0][2], o[1][2], o[2][2], o[3][2]];
    // Feed-forward (independent: nalgebra's SVD).
    let mut d = data(&m);
    decoupled::evaluate(&m, &mut d, &full_q(&qp), &full_qd(&qdp), &[], &[]).unwrap();
    let nu = &d.m_t * nalgebra::DVector::from_row_slice(&qddp) + &d.c_t;
    let nu_j = d.j_p.transpose().pseudo_inverse(1e-9).unwrap() * &nu;
    let feed_forward = (0..2).map(|i| nu_j.rows(2 * i, 2).norm()).fold(0.0, f64::max);
    // Reference on q_x for the regular law: joint points, J_p q̇_p, J_p q̈_p + J̇_p q̇_p.
    kinematics::forward_kinematics(&m, &mut d, &full_q(&qp)).unwrap();
    let mut qx = [0.0; 4];
    let mut qxd = [0.0; 4];
    let mut qxdd = [0.0; 4];
    for i in 0..2 {
        let dr = &m.drones[i];
        let p = kinematics::body_point(&d, dr.joint_body, &dr.joint_point);
        qx[2 * i] = p[1];
        qx[2 * i + 1] = p[2];
    }
    decoupled::evaluate(&m, &mut d, &full_q(&qp), &full_qd(&qdp), &[], &[]).unwrap();
    for k in 0..4 {
        for c in 0..4 {
            qxd[k] += d.j_p[(k, c)] * qdp[c];
            qxdd[k] += d.j_p[(k, c)] * qddp[c];
        }
        qxdd[k] += d.joint_jdot_qdot[k / 2][1 + k % 2];
    }
    // The estimate: the reference state plus the tracking error.
    let qe: [f64; 4] = std::array::from_fn(|k| qp[k] + dq_p[k]);
    let qde: [f64; 4] = std::array::from_fn(|k| qdp[k] + dqd_p[k]);
    let (q, qd) = (full_q(&qe), full_qd(&qde));
    let est = Estimate {
        q: &q,
        qd: &qd,
        eta: &[],
        eta_dot: &[],
    };
    let mut regular = parse::controller(&f, &m, 1e-3, "two_drones_sim").unwrap();
    assert_eq!(regular.name(), "two_drone");
    regular.step(&m, &Reference::new(&qx, &qxd, &qxdd), &est, 1e-3);
    let reg = regular.as_any().downcast_ref::<TwoDrone>().unwrap();
    let regular_peak = reg
        .state
        .status
        .thrust_desired
        .iter()
        .fold(0.0f64, |a, b| a.max(b.abs()));
    f.controller.insert("kind".into(), "crossing".into());
    let mut cross = parse::controller(&f, &m, 1e-3, "two_drones_sim").unwrap();
    assert_eq!(cross.name(), "crossing");
    let flags = cross.step(&m, &Reference::new(&qp, &qdp, &qddp), &est, 1e-3);
    assert!(!flags.invalid_input);
    let c = cross.as_any().downcast_ref::<CrossingLaw>().unwrap();
    let crossing_peak = match &c.backend {
        fpr_core::control::crossing_law::Backend::TwoDrone(t) => {
            t.state.status.thrust_desired.iter().fold(0.0f64, |a, b| a.max(b.abs()))
        }
        _ => unreachable!(),
    };
    Run {
        crossing: crossing_peak,
        regular: regular_peak,
        feed_forward,
        inv_kappa: c.status.analysis.inv_kappa,
    }
}

#[test]
fn demanded_thrust_stays_bounded_at_the_singularity_only_with_the_crossing_law() {
    // Tracking errors of the size the thesis's simulation shows (Fig. 5.11: ~1–2 cm) and
    // a velocity error along the crossing.
    let dq = [0.01, -0.015, 0.0, 0.0];
    let dqd = [0.02, -0.01, 0.0, 0.03];
    let cases = [(22.0, 0.0), (22.0, 0.004), (22.0, -0.004), (22.0, 0.008), (21.98, 0.0)];
    let runs: Vec<Run> = cases
        .iter()
        .map(|&(t, dq2)| {
            let mut e = dq;
            e[3] = dq2;
            let r = at(t, e, dqd);
            eprintln!(
                "t = {t} s, q2 error {dq2}: 1/κ = {:.1e}, peak demanded thrust: crossing law {:.2} N, regular law {:.1} N, feed-forward {:.2} N",
                r.inv_kappa, r.crossing, r.regular, r.feed_forward
            );
            r
        })
        .collect();
    for r in &runs {
        assert!(r.inv_kappa < 0.01, "the estimate is in the singular zone");
        assert!(
            r.crossing < 1.5 * r.feed_forward,
            "crossing law: {} N against 1.5 × {} N",
            r.crossing,
            r.feed_forward
        );
    }
    // Exactly at s_n = 0 the regular law's damped inverse (s⁺ = s/λ², linalg::PseudoInverse)
    // drops the kernel direction too; it blows up next to it, where s_n ≈ λ = 1e-3 s_1
    // (|q2| ≈ 4–8 mrad here), a distance crossed in 15–30 ms at q̇2 = 0.26 rad/s.
    for r in &runs[1..] {
        assert!(r.regular > 1.2 * r.crossing, "{} vs {}", r.regular, r.crossing);
    }
    let worst = runs[1..].iter().fold(0.0f64, |a, r| a.max(r.regular / r.feed_forward));
    assert!(
        worst > 4.0,
        "the regular law should blow up next to the singularity: {worst} × the feed-forward"
    );
}

#[test]
fn far_from_the_singularity_the_crossing_law_is_the_regular_law() {
    // At 10 s the arms are far from aligned: both laws give the same thrust for the same
    // tracking error (the blends are 1 and J_p⁻¹ is exact).
    let r = at(10.0, [0.01, -0.015, 0.0, 0.0], [0.02, -0.01, 0.0, 0.0]);
    eprintln!(
        "t = 10 s: 1/κ = {:.2}, crossing {:.4} N, regular {:.4} N",
        r.inv_kappa, r.crossing, r.regular
    );
    assert!(r.inv_kappa > 0.03);
    assert!(
        (r.crossing - r.regular).abs() < 1e-6 * r.regular,
        "{} vs {}",
        r.crossing,
        r.regular
    );
}

#[test]
fn the_law_reuses_the_estimate_model_bit_for_bit() {
    // The law copies the backend's kinematics, J_p and M_t at the estimate into the
    // crossing step instead of evaluating them again: its q̇_p, q̈_p, ν and ν_J must be
    // exactly (==) those of the stand-alone `drone_coordinate_step`, which evaluates the
    // model itself, from the same workspace state (warm SVD) and inputs.
    use fpr_core::control::crossing::{DroneCoordinateInput, drone_coordinate_step};
    use fpr_core::control::crossing_law::Backend;
    use std::f64::consts::{FRAC_PI_2, PI};
    let three = load("three_drones").0;
    let s = three_singular(&three, &mut data(&three), 0.6, -1.0, -0.75)[8];
    let two_q = |a: f64| vec![0.0, 0.0, 1.5, 0.0, 0.0, FRAC_PI_2, a, -FRAC_PI_2 - a, PI, 0.0];
    let three_q = |a: f64| vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.6, 0.6, a];
    let cases: Vec<(&str, Vec<f64>)> = vec![
        ("two_drones_sim", two_q(-0.6)),
        ("two_drones_sim", two_q(0.15)),
        ("two_drones_sim", two_q(0.0)),
        ("three_drones", three_q(-1.3)),
        ("three_drones", three_q(s + 0.05)),
        ("three_drones", three_q(s)),
    ];
    let mut blends = Vec::new();
    for (name, q) in &cases {
        let (m, mut f) = load(name);
        f.controller.insert("kind".into(), "crossing".into());
        let mut law = parse::controller(&f, &m, 1e-3, name).unwrap();
        let eta = vec![0.0; 3 * m.n_spherical()];
        let qd: Vec<f64> = (0..m.nq()).map(|k| 0.01 + 0.003 * k as f64).collect();
        let qp: Vec<f64> = m.passive_coordinates.iter().map(|&k| q[k] + 0.01).collect();
        let (qdp, qddp) = (vec![0.02; m.np()], vec![0.1; m.np()]);
        let r = Reference::new(&qp, &qdp, &qddp);
        let e = Estimate {
            q,
            qd: &qd,
            eta: &eta,
            eta_dot: &eta,
        };
        assert!(!law.step(&m, &r, &e, 1e-3).invalid_input);
        let mut ws = law.as_any().downcast_ref::<CrossingLaw>().unwrap().ws.clone();
        assert!(!law.step(&m, &r, &e, 1e-3).invalid_input);
        let c = law.as_any().downcast_ref::<CrossingLaw>().unwrap();
        let nf = m.n_force_rows();
        let nu_x: Vec<f64> = match &c.backend {
            Backend::TwoDrone(t) => t.state.status.nu_x.to_vec(),
            Backend::Cascade(k) => k.state.status.nu_p[..nf].to_vec(),
        };
        // q̇_x = J_p q̇_p at the estimate, summed in the law's order.
        let mut d = data(&m);
        decoupled::evaluate(&m, &mut d, q, &qd, &eta, &eta).unwrap();
        let qx_dot: Vec<f64> = (0..nf)
            .map(|k| {
                let mut acc = 0.0;
                for (col, &ci) in m.passive_coordinates.iter().enumerate() {
                    acc += d.j_p[(k, col)] * qd[ci];
                }
                acc
            })
            .collect();
        let input = DroneCoordinateInput {
            q,
            qd: &qd,
            eta: &eta,
            eta_dot: &eta,
            qx_dot: &qx_dot,
            qp_dot_desired: &qdp,
            nu_x: &nu_x,
        };
        let crit = drone_coordinate_step(&m, &mut data(&m), &mut ws, &c.params.crossing, &input).unwrap();
        assert_eq!(crit, c.status.criterion, "{name} {q:?}");
        assert_eq!(ws.qp_dot, c.ws.qp_dot, "{name} {q:?}");
        assert_eq!(ws.qp_ddot, c.ws.qp_ddot, "{name} {q:?}");
        assert_eq!(ws.nu, c.ws.nu, "{name} {q:?}");
        assert_eq!(ws.nu_j, c.ws.nu_j, "{name} {q:?}");
        blends.push(c.status.analysis.blend_kinematics);
    }
    // Regular, blended and singular cases were all exercised.
    assert!(blends.contains(&1.0) && blends.contains(&0.0), "{blends:?}");
    assert!(blends.iter().any(|&b| b > 0.0 && b < 1.0), "{blends:?}");
}
