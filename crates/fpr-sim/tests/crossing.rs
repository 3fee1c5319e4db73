//! The singularity crossing of thesis §5.3 in closed loop (`singularity_two_drones`):
//! the crossing controller keeps the demanded thrust bounded through `q_2 = 0`, measured
//! against an independent reference, the trajectory's own feed-forward — the drone forces
//! `ν_J` that solve `J_pᵀ ν_J = M_t q̈_p^d + c_t` along the reference (nalgebra's SVD
//! pseudo-inverse; exact through the crossing because the trajectory satisfies E5.5).

use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;

/// Largest per-drone force of the feed-forward over `[t0, t1]`, N (every 10 ms).
fn feed_forward_peak(sim: &Simulation, t0: f64, t1: f64) -> f64 {
    let m = &sim.model;
    let mut d = fpr_core::Data::new(m);
    let mut o = vec![[0.0; 6]; 4];
    let mut peak = 0.0f64;
    let steps = ((t1 - t0) / 0.01).round() as usize;
    for k in 0..=steps {
        let t = t0 + k as f64 * 0.01;
        sim.trajectory.eval(t, &mut o);
        let mut q = vec![0.0; m.nq()];
        let mut qd = vec![0.0; m.nq()];
        for (i, &c) in m.passive_coordinates.iter().enumerate() {
            q[c] = o[i][0];
            qd[c] = o[i][1];
        }
        fpr_core::decoupled::evaluate(m, &mut d, &q, &qd, &[], &[]).unwrap();
        let qdd = nalgebra::DVector::from_iterator(4, (0..4).map(|i| o[i][2]));
        let nu = &d.m_t * qdd + &d.c_t;
        let nu_j = d.j_p.transpose().pseudo_inverse(1e-9).unwrap() * nu;
        for i in 0..2 {
            peak = peak.max(nu_j.rows(2 * i, 2).norm());
        }
    }
    peak
}

#[test]
fn the_crossing_law_flies_through_the_singularity_with_bounded_thrust() {
    let mut sc = Scenario::load("singularity_two_drones").unwrap();
    sc.duration = None; // the whole 44 s: crossing at 22 s, then the way back to rest
    let mut sim = Simulation::new(sc).unwrap();
    let q2 = sim.model.coordinate_index("q2").unwrap();
    let mut q2_min = f64::INFINITY;
    let mut q2_max = f64::NEG_INFINITY;
    // Ticks with a drone's roll/pitch moments scaled down by the rotor limits, per second.
    let mut tilt = [0u32; 44];
    let idx: Vec<usize> = ["y1", "z1", "y2", "z2"]
        .iter()
        .map(|n| sim.metrics.names.iter().position(|m| m == n).unwrap())
        .collect();
    // Mean |e| of the joint points over the last 6 s (after the crossing, back at rest).
    let (mut late, mut late_n) = ([0.0f64; 4], 0.0);
    while !sim.done() {
        sim.step();
        if sim.time() > 38.0 {
            for (k, &i) in idx.iter().enumerate() {
                late[k] += sim.errors[i].abs();
            }
            late_n += 1.0;
        }
        let k = ((sim.time() - 1e-3) as usize).min(43);
        tilt[k] += u32::from(sim.controller.rotors().iter().any(|r| r.tilt_scale < 1.0));
        let v = sim.plant.state().q[q2];
        if sim.time() > 16.0 {
            q2_min = q2_min.min(v);
            q2_max = q2_max.max(v);
        }
        if sim.tick.is_multiple_of(1000) {
            assert!(sim.healthy(), "diverged at t = {}", sim.time());
        }
    }
    let ff = feed_forward_peak(&sim, sim.scenario.metrics_from, 44.0);
    let p = &sim.peaks;
    let w = sim.window_metrics.as_ref().unwrap();
    eprintln!(
        "peak demanded thrust {:.2} N at {:.2} s, feed-forward peak {ff:.2} N; saturated ticks {} (thrust {}, roll/pitch {}, yaw {}); q2 in [{q2_min:.3}, {q2_max:.3}] after 16 s",
        p.thrust_desired,
        p.thrust_desired_at,
        p.saturated_ticks,
        p.thrust_clamped_ticks,
        p.tilt_scaled_ticks,
        p.yaw_scaled_ticks
    );
    eprintln!(
        "inside [16, 28) s:\n{}outside:\n{}",
        w.inside.table(),
        w.outside.table()
    );
    assert!(q2_min < -0.25 && q2_max > 0.25, "the robot crossed q2 = 0");
    assert!(sim.plant.state().q[q2] > 0.2, "and ended in the low mode");
    assert!(
        p.thrust_desired < 1.5 * ff,
        "demanded thrust {} N against 1.5 × the feed-forward peak {ff} N",
        p.thrust_desired
    );
    assert_eq!(p.thrust_clamped_ticks, 0, "no thrust reaches a rotor limit");
    eprintln!("roll/pitch-saturated ticks per second: {tilt:?}");
    let rate = |a: usize, b: usize| tilt[a..b].iter().sum::<u32>() as f64 / (b - a) as f64;
    let (inside, outside) = (rate(16, 28), rate(5, 16));
    let approach = rate(12, 16);
    eprintln!(
        "roll/pitch saturation: {inside:.0} ticks/s in [16, 28) s, {approach:.0} ticks/s in [12, 16) s, {outside:.0} ticks/s in [5, 16) s"
    );
    // Known limit (not the crossing's): the regular two-drone law's attitude loop already
    // saturates roll/pitch from ~10 s on, as the arms come vertical, at the same rate with
    // the regular law; the crossing must not add to it.
    assert!(
        inside <= 1.25 * approach,
        "the crossing adds roll/pitch saturation: {inside} against {approach} ticks/s"
    );
    // Per joint point (the direction of a position error is arbitrary): mean |e_y| +
    // mean |e_z| in the 12 s window within 3× the rest of the flight.
    for (y, z) in [("y1", "z1"), ("y2", "z2")] {
        let m = |w: &fpr_sim::sim::Metrics| w.get(y).unwrap().0 + w.get(z).unwrap().0;
        let (e_in, e_out) = (m(&w.inside), m(&w.outside));
        eprintln!("joint {y}/{z}: mean |e_y| + |e_z| = {e_in:.4} m in the window, {e_out:.4} m elsewhere");
        assert!(e_in < 3.0 * e_out, "{y}/{z}: {e_in} against {e_out}");
    }
    let late: Vec<f64> = late.iter().map(|v| v / late_n).collect();
    eprintln!("mean |e| of y1 z1 y2 z2 over 38–44 s: {late:.4?}");
    for (k, n) in ["y1", "z1", "y2", "z2"].iter().enumerate() {
        let out = w.outside.get(n).unwrap().0;
        assert!(late[k] < 3.0 * out, "{n} has not recovered: {} against {out}", late[k]);
    }
}

/// Experiment sensing (IMU + motion capture + EKF, the daemon's estimator): the assembly
/// mode of the geometric model follows the measured sign of `q_2` through the crossing,
/// so `q̂_2` follows `q_2` from −0.3 to +0.3 rad. With the mode declared at start the
/// estimate would be the mirror image after 22 s (`q̂_2 = −|q_2|`, an error of 0.6 rad
/// at 24 s).
#[test]
fn the_estimator_mode_follows_the_robot_through_the_crossing() {
    let mut sc = Scenario::load("singularity_two_drones").unwrap();
    sc.sensing = fpr_sim::sensing::Sensing::Experiment(fpr_sim::sensing::ExperimentSensing::default());
    sc.duration = Some(24.0);
    let mut sim = Simulation::new(sc).unwrap();
    let k = sim.model.coordinate_index("q2").unwrap();
    let mut worst = 0.0f64;
    let mut worst_near = 0.0f64;
    while !sim.done() {
        sim.step();
        let t = sim.time();
        if t > 20.0 {
            let p = sim.sensor.experiment.as_ref().unwrap();
            let (est, truth) = (p.estimator.q()[k], sim.plant.state().q[k]);
            let e = (est - truth).abs();
            if truth.abs() > 0.1 {
                worst = worst.max(e);
            } else {
                worst_near = worst_near.max(e);
            }
        }
    }
    let p = sim.sensor.experiment.as_ref().unwrap();
    eprintln!(
        "mode switches {}, final q2 {:.3} (estimate {:.3}); max |q̂2 − q2| after 20 s: {worst:.4} rad where |q2| > 0.1, {worst_near:.4} rad where |q2| ≤ 0.1",
        p.mode_switches,
        sim.plant.state().q[k],
        p.estimator.q()[k]
    );
    assert!(sim.plant.state().q[k] > 0.25, "the robot crossed");
    assert!(p.mode_switches >= 1 && p.mode_switches % 2 == 1, "{}", p.mode_switches);
    assert_eq!(p.estimator.robot().mode(), fpr_core::two_drone::AssemblyMode::Positive);
    assert!(worst < 0.05, "q̂2 follows q2 away from the singularity: {worst}");
    assert!(
        worst_near < 0.15,
        "and near it (geometric model ill-conditioned there): {worst_near}"
    );
}
