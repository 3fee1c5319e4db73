//! The two-drone controller (§3.2.5–§3.2.6) on the exact full-system model.

mod common;
use common::{Rng, data, robot};
use fpr_core::allocation::wrench;
use fpr_core::control::thrust_direction::planar_thrust_direction;
use fpr_core::control::two_drone::{self, TwoDroneParams, TwoDroneSetpoint, TwoDroneState, smoothstep7};
use fpr_core::full_model;
use fpr_core::rotation::zyx;
use fpr_core::{Data, Model};
use nalgebra::{DVector, Vector4};
use std::f64::consts::PI;

/// q = [y x z ψ θ φ q2 q3 φ1 q4] of the "low" hover: joint (2) below the drones, both level.
fn hover_q() -> Vec<f64> {
    vec![0.0, 0.0, 1.2, 0.0, 0.0, -PI / 3.0, 2.0 * PI / 3.0, -PI / 3.0, PI, 0.0]
}

/// Full-model accelerations under rotor speeds (true k_t = scale × model k_t).
fn accel(m: &Model, d: &mut Data, q: &[f64], qd: &[f64], omega: &[[f64; 4]; 2], kt_scale: f64) -> DVector<f64> {
    full_model::evaluate(m, d, q, qd).unwrap();
    let mut w = DVector::zeros(12);
    for i in 0..2 {
        let om2 = Vector4::from_iterator(omega[i].iter().map(|x| x * x));
        let wr = wrench(&m.drones[i].rotors, &om2);
        for k in 0..6 {
            w[6 * i + k] = wr[k] * if k == 5 { 1.0 } else { kt_scale };
        }
    }
    d.m.clone().cholesky().unwrap().solve(&(d.j.transpose() * w - &d.c))
}

fn rk4(m: &Model, d: &mut Data, q: &mut [f64], qd: &mut [f64], omega: &[[f64; 4]; 2], kt: f64, dt: f64) {
    let n = q.len();
    let a1 = accel(m, d, q, qd, omega, kt);
    let q2: Vec<f64> = (0..n).map(|i| q[i] + 0.5 * dt * qd[i]).collect();
    let v2: Vec<f64> = (0..n).map(|i| qd[i] + 0.5 * dt * a1[i]).collect();
    let a2 = accel(m, d, &q2, &v2, omega, kt);
    let q3: Vec<f64> = (0..n).map(|i| q[i] + 0.5 * dt * v2[i]).collect();
    let v3: Vec<f64> = (0..n).map(|i| qd[i] + 0.5 * dt * a2[i]).collect();
    let a3 = accel(m, d, &q3, &v3, omega, kt);
    let q4: Vec<f64> = (0..n).map(|i| q[i] + dt * v3[i]).collect();
    let v4: Vec<f64> = (0..n).map(|i| qd[i] + dt * a3[i]).collect();
    let a4 = accel(m, d, &q4, &v4, omega, kt);
    for i in 0..n {
        q[i] += dt / 6.0 * (qd[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]);
        qd[i] += dt / 6.0 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]);
    }
}

#[test]
fn planar_thrust_direction_reproduces_the_requested_force() {
    let mut rng = Rng(5);
    for _ in 0..1000 {
        let (fx, ny, nz) = (rng.next() * 3.0, rng.next() * 10.0, 10.0 + 10.0 * (rng.next() + 1.0));
        for reversed in [false, true] {
            let t = planar_thrust_direction(fx, ny, nz, reversed, 1.0);
            let z = zyx(0.0, t.theta, t.phi).column(2).into_owned() * t.f_z;
            assert!(
                (z[0] - fx).abs() < 1e-12 && (z[1] - ny).abs() < 1e-12 && (z[2] - nz).abs() < 1e-12,
                "{reversed}: {z} vs [{fx}, {ny}, {nz}]"
            );
            assert!(t.thrust > 0.0 && (t.f_z < 0.0) == reversed);
        }
        // With no lateral force the drone-2 angle is φ = atan2(−ν_y, ν_z) (E3.54 corrected).
        let t = planar_thrust_direction(0.0, ny, nz, false, 1.0);
        assert!((t.phi - (-ny).atan2(nz)).abs() < 1e-12 && t.theta == 0.0);
        let t = planar_thrust_direction(0.0, ny, nz, true, 1.0);
        assert!((t.phi - ny.atan2(-nz)).abs() < 1e-12, "E3.54 drone 1");
    }
}

#[test]
fn lateral_laws_hold_x_g_and_psi_on_the_linearised_model() {
    // m_t ẍ_G = f_x1 + f_x2 (E3.64), (m_t Δ/2) ψ̈ = f_x1 − f_x2 (E3.67), with E3.68.
    let p = two_drone::LateralParams::thesis();
    let (m_t, delta) = (3.8, 0.9);
    let (mut x, mut xd, mut psi, mut psid) = (0.3, -0.1, 0.4, 0.2);
    let dt = 1e-3;
    for _ in 0..20000 {
        let nu_x = -p.kp_x * x - p.kd_x * xd;
        let nu_psi = -p.kp_psi * psi - p.kd_psi * psid;
        let f1 = m_t * (nu_x / 2.0 + delta / 4.0 * nu_psi);
        let f2 = m_t * (nu_x / 2.0 - delta / 4.0 * nu_psi);
        let xdd = (f1 + f2) / m_t;
        let psidd = (f1 - f2) / (m_t * delta / 2.0);
        assert!((xdd - nu_x).abs() < 1e-12 && (psidd - nu_psi).abs() < 1e-12);
        xd += xdd * dt;
        x += xd * dt;
        psid += psidd * dt;
        psi += psid * dt;
    }
    assert!(x.abs() < 1e-6 && psi.abs() < 1e-6, "x_G {x}, ψ {psi}");
    assert_eq!(smoothstep7(0.0), 0.0);
    assert_eq!(smoothstep7(1.0), 1.0);
    assert!((smoothstep7(0.5) - 0.5).abs() < 1e-12);
}

/// Flies the robot from level drones (off equilibrium) holding q_x^d with a small
/// lateral and yaw disturbance at start; returns (max |e_x| over the last 3 s, final
/// |x_G|, final |ψ|, α̂).
fn fly(name: &str, kt_scale: f64, seconds: f64, excite: bool) -> (f64, f64, f64, [f64; 2]) {
    let m = robot(name);
    let p = TwoDroneParams::thesis(&m, 1e-3).unwrap();
    let mut s = TwoDroneState::new(&m);
    let mut d = data(&m);
    let mut q = hover_q();
    q.truncate(m.nq());
    let mut qd = vec![0.0; m.nq()];
    full_model::evaluate(&m, &mut d, &q, &qd).unwrap();
    let o = [
        fpr_core::kinematics::body_point(&d, m.drones[0].joint_body, &m.drones[0].joint_point),
        fpr_core::kinematics::body_point(&d, m.drones[1].joint_body, &m.drones[1].joint_point),
    ];
    let q_x0 = [o[0][1], o[0][2], o[1][1], o[1][2]];
    // Disturbed start: off-plane offset, yaw, pitch.
    q[1] = 0.05;
    q[3] = 0.1;
    let dt = 1e-3;
    let mut worst: f64 = 0.0;
    for k in 0..(seconds / dt) as usize {
        let t = k as f64 * dt;
        let mut sp = TwoDroneSetpoint {
            q: q_x0,
            ..Default::default()
        };
        if excite {
            for (i, ph) in [(0usize, 0.0), (2, 0.5)] {
                sp.q[i] += 0.15 * (0.8 * t + ph).sin();
                sp.qd[i] = 0.12 * (0.8 * t + ph).cos();
                sp.qdd[i] = -0.096 * (0.8 * t + ph).sin();
                sp.q[i + 1] += 0.1 * (1.1 * t).sin();
                sp.qd[i + 1] = 0.11 * (1.1 * t).cos();
                sp.qdd[i + 1] = -0.121 * (1.1 * t).sin();
            }
        }
        let f = two_drone::step(&p, &m, &mut s, &sp, &q, &qd, dt);
        assert!(!f.invalid_input, "t = {t}");
        let omega = [s.status.rotors[0].omega, s.status.rotors[1].omega];
        for w in omega.iter().flatten() {
            assert!(w.is_finite() && *w >= 115.0 - 1e-9 && *w <= 900.0 + 1e-9);
        }
        rk4(&m, &mut d, &mut q, &mut qd, &omega, kt_scale, dt);
        if std::env::var("FPR_DEBUG").is_ok() && k % 500 == 0 {
            eprintln!(
                "t={t:.1} e_x={:?} xg={:?} epsi={:.3} qa={:?} des={:?} f={:?}",
                s.status.e_x.map(|x| (x * 1e4).round() / 1e4),
                s.status.x_g,
                s.status.e_psi,
                s.status.e_a.map(|x| (x * 1e3).round() / 1e3),
                s.status.qa_desired.map(|x| (x * 1e3).round() / 1e3),
                s.status.thrust
            );
        }
        if t > seconds - 3.0 {
            worst = s.status.e_x.iter().fold(worst, |a, e| a.max(e.abs()));
        }
    }
    (worst, s.status.x_g[0].abs(), s.status.e_psi.abs(), s.status.alpha_hat)
}

#[test]
fn two_drone_controller_stabilises_the_full_model_from_level_drones() {
    for name in ["two_drones_sim", "two_drones_prototype", "two_drones_nopivot"] {
        let (e, xg, psi, _) = fly(name, 1.0, 25.0, false);
        assert!(e < 5e-3, "{name}: |e_x| up to {e} over the last 3 s");
        assert!(xg < 5e-3 && psi < 5e-3, "{name}: x_G {xg}, ψ {psi}");
    }
}

#[test]
fn two_drone_adaptive_loop_recovers_a_thrust_coefficient_error() {
    // Both drones' true k_t 20 % below the model's; persistent excitation of q_x.
    let (e, xg, psi, alpha) = fly("two_drones_prototype", 0.8, 60.0, true);
    for a in alpha {
        assert!((a - 0.8).abs() < 0.05, "α̂ = {alpha:?}, true 0.8");
    }
    assert!(
        e < 0.05 && xg < 0.02 && psi < 0.02,
        "tracking while adapting: e_x {e}, x_G {xg}, ψ {psi}"
    );
}

#[test]
fn two_drone_invalid_inputs_hold_the_command_and_setpoints_are_clamped() {
    let m = robot("two_drones_prototype");
    let (_, file) = fpr_core::parse::load(
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../robots/two_drones_prototype.toml"),
    )
    .unwrap();
    let p = fpr_core::parse::two_drone_params(&file, &m, 1e-3, "two_drones_prototype.toml").unwrap();
    let mut s = TwoDroneState::new(&m);
    let q = hover_q();
    let qd = vec![0.0; 10];
    let sp = TwoDroneSetpoint {
        q: [-0.3, 1.2, 0.5, 1.2],
        ..Default::default()
    };
    let f = two_drone::step(&p, &m, &mut s, &sp, &q[..9], &qd, 1e-3);
    assert!(f.invalid_input);
    assert_eq!(s.status.rotors[0].omega, [115.0; 4], "idle before any valid tick");
    two_drone::step(&p, &m, &mut s, &sp, &q, &qd, 1e-3);
    let good = s.status.rotors.map(|r| r.omega);
    let mut nan = q.clone();
    nan[4] = f64::NAN;
    for (case, f) in [
        ("nan", two_drone::step(&p, &m, &mut s, &sp, &nan, &qd, 1e-3)),
        ("dt", two_drone::step(&p, &m, &mut s, &sp, &q, &qd, -1e-3)),
        (
            "setpoint",
            two_drone::step(
                &p,
                &m,
                &mut s,
                &TwoDroneSetpoint {
                    psi: f64::INFINITY,
                    ..sp
                },
                &q,
                &qd,
                1e-3,
            ),
        ),
    ] {
        assert!(f.invalid_input, "{case}");
        assert_eq!(s.status.rotors.map(|r| r.omega), good, "{case}");
    }
    let f = two_drone::step(
        &p,
        &m,
        &mut s,
        &TwoDroneSetpoint {
            q: [-0.3, 0.1, 0.5, 1.2],
            ..sp
        },
        &q,
        &qd,
        1e-3,
    );
    assert!(f.setpoint_clamped && !f.invalid_input);
    assert!(s.status.rotors.iter().flat_map(|r| r.omega).all(|w| w.is_finite()));
}
