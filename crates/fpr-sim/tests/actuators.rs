//! Actuator models: transport delay, first-order lag, limits, thrust drift, drag.

use fpr_sim::Plant;
use fpr_sim::actuator::{ActuatorOptions, Actuators};
use nalgebra::Vector3;
use std::path::PathBuf;

fn plant(name: &str) -> Plant {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../robots/{name}.toml"));
    let (m, _) = fpr_core::parse::load(&p).unwrap();
    let q = vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.5, -0.5, -0.5];
    Plant::new(&m, &q, &[0.0; 9], &[0.0; 9], &[0.0; 9]).unwrap()
}

#[test]
fn delay_then_first_order_lag_then_limits() {
    let mut p = plant("three_drones");
    let dt = 1e-3;
    let opts = ActuatorOptions {
        tau: 0.03,
        delay: 0.02,
        ..Default::default()
    };
    let mut a = Actuators::new(&p, opts, dt, 10.0, &[[400.0; 4]; 3]);
    let cmd = [[600.0, 600.0, 2000.0, 0.0]; 3];
    let mut hist = Vec::new();
    for _ in 0..400 {
        a.apply(&mut p, 0.0, &cmd);
        hist.push(a.speeds[0]);
    }
    // 20 ticks of pure delay.
    for h in &hist[..20] {
        assert_eq!(h[0], 400.0);
    }
    // Then ω = ω_c + (ω_0 − ω_c) e^{−(t − delay)/τ} at the tick instants.
    for (k, h) in hist.iter().enumerate().skip(20) {
        let n = (k - 19) as f64;
        let expect = 600.0 - 200.0 * (-dt / 0.03f64).exp().powf(n);
        assert!((h[0] - expect).abs() < 1e-9, "tick {k}: {} vs {expect}", h[0]);
    }
    // Limits of the robot file (100..1000 rad/s).
    assert!((hist[399][2] - 1000.0).abs() < 1.0 && hist[399][2] <= 1000.0);
    assert!((hist[399][3] - 100.0).abs() < 1.0 && hist[399][3] >= 100.0);
    assert_eq!(p.rotor_speeds(0), a.speeds[0]);
}

#[test]
fn thrust_drift_and_drag() {
    let mut p = plant("three_drones");
    let opts = ActuatorOptions {
        kt_drift_rate: vec![-0.01, -0.005, 0.0],
        kt_scale: vec![1.1],
        drag: [1.0, 1.0, 1.0],
        ..Default::default()
    };
    let mut a = Actuators::new(&p, opts, 1e-3, 10.0, &[[500.0; 4]; 3]);
    a.apply(&mut p, 5.0, &[[500.0; 4]; 3]);
    assert!((a.thrust_scale[0] - 1.1 * 0.95).abs() < 1e-12);
    assert!((a.thrust_scale[1] - 1.1 * 0.975).abs() < 1e-12);
    assert!((a.thrust_scale[2] - 1.1).abs() < 1e-12);
    // The plant's thrust follows the scale: k_t s Σω² along z_d.
    let (f, _) = p.rotor_wrench(0);
    assert!((f.norm() - 1.5e-5 * 1.045 * 4.0 * 500.0 * 500.0).abs() < 1e-9);
    // Drag: −A v of the drone's centre of mass.
    let s = p.state().clone();
    let mut qd = vec![0.0; 9];
    qd[0] = 2.0;
    p.set_state(&s.q, &qd, &s.eta, &s.eta_dot).unwrap();
    a.apply(&mut p, 5.0, &[[500.0; 4]; 3]);
    let (v, _) = p.drone_twist(1);
    assert!((a.drag_force[1] + v).norm() < 1e-12 && (v - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-9);
    // The drift is a rate per second (−1 %/s: 0.95 at 5 s, above), and stops at the
    // flight's end (10 s): 0.90 at 20 s.
    a.apply(&mut p, 20.0, &[[500.0; 4]; 3]);
    assert!((a.thrust_scale[0] - 1.1 * 0.90).abs() < 1e-12);
    assert!((a.thrust_scale[1] - 1.1 * 0.95).abs() < 1e-12);
}
