//! The floor (contact spheres on the landing gear and the joints, rapier contacts):
//! a hovering robot that just touches it is not disturbed; with the rotors off it falls
//! onto it and stays on it — never through it, never gaining energy (the energy is
//! computed with fpr-core's mass matrix and centre of mass, independently of rapier);
//! with more thrust than weight it takes off.

mod common;
use common::*;
use fpr_core::Data;
use fpr_core::dynamics::mass_matrix;
use fpr_core::kinematics::update;
use fpr_core::model::InertiaSet;
use fpr_sim::plant::Floor;
use fpr_sim::{Plant, PlantOptions, trim};
use nalgebra::{DVector, Point3, Vector3};

/// Lowest point of every contact sphere (bottom of the sphere), m.
fn lowest(p: &Plant, f: &Floor) -> f64 {
    let m = p.model();
    let mut z = f64::INFINITY;
    for i in 0..m.n_drones() {
        let rf = p.rotor_frame(i);
        for d in &m.drones[i].rotors.positions {
            let c = rf * Point3::from(d - Vector3::z() * (f.gear - f.radius));
            z = z.min(c.z - f.radius);
        }
    }
    for k in 0..m.bodies.len() {
        if let Some(b) = p.body_pose(k) {
            z = z.min(b.translation.vector.z - f.radius);
        }
    }
    z
}

/// Kinetic + potential energy from fpr-core (rigid drones only), J.
fn energy(p: &Plant, data: &mut Data) -> f64 {
    let m = p.model();
    let s = p.state();
    update(m, data, &s.q, &s.qd).unwrap();
    mass_matrix(m, data, InertiaSet::Full);
    let qd = DVector::from_column_slice(&s.qd);
    let ke = 0.5 * qd.dot(&(&data.mass_matrix * &qd));
    let (mass, g, _) = fpr_core::full_model::center_of_mass(m, data);
    ke - mass * m.gravity.dot(&g)
}

#[test]
fn robots_hover_above_land_on_and_take_off_from_the_floor() {
    for name in ROBOTS {
        let m = robot(name);
        let h = trim::hover(&m, &reference_q(&m)).unwrap();
        let (nq, ns) = (m.nq(), h.eta.len());
        let free = Plant::new(&m, &h.q, &vec![0.0; nq], &h.eta, &vec![0.0; ns]).unwrap();
        let mut f = Floor::default();
        // The floor 1 mm below the lowest sphere of the hovering robot.
        f.height = lowest(&free, &f) - 1e-3;
        let opts = PlantOptions {
            floor: Some(f),
            ..PlantOptions::default()
        };
        let build = || Plant::with_options(&m, &h.q, &vec![0.0; nq], &h.eta, &vec![0.0; ns], opts).unwrap();
        // (a) Hover just above the floor: undisturbed.
        let mut p = build();
        for (i, s) in h.speeds.iter().enumerate() {
            p.set_rotor_speeds(i, *s);
        }
        for _ in 0..500 {
            p.step(1e-3);
        }
        let dq = max_abs_diff(&p.state().q, &h.q);
        assert!(dq < 1e-6, "{name}: hover above the floor drifted by {dq:.2e}");
        // (b) Rotors off: falls onto the floor, stays on it, loses energy.
        let mut p = build();
        let mut data = Data::new(&m);
        let rigid = m.n_spherical() == 0;
        let e0 = if rigid { energy(&p, &mut data) } else { 0.0 };
        let z0 = p.center_of_mass().z;
        let mut deepest: f64 = 0.0;
        for k in 0..2000 {
            p.step(1e-3);
            deepest = deepest.min(lowest(&p, &f) - f.height);
            let c = p.floor_clearance().unwrap();
            assert!((c - (lowest(&p, &f) - f.height)).abs() < 1e-12, "{name}: clearance {c}");
            if rigid && k % 10 == 0 {
                let e = energy(&p, &mut data);
                assert!(
                    e < e0 + 1e-3 * e0.abs().max(1.0),
                    "{name}: energy {e} > {e0} at step {k}"
                );
            }
            assert!(p.state().q.iter().all(|v| v.is_finite()), "{name}: non-finite state");
        }
        let drop = z0 - p.center_of_mass().z;
        eprintln!(
            "{name}: fell {drop:.3} m onto the floor, deepest penetration {:.1} mm",
            -deepest * 1e3
        );
        // Today 0.3–0.9 mm deep (three_drones the deepest): bound 1.5 mm.
        assert!(deepest > -1.5e-3, "{name}: {:.1} mm through the floor", -deepest * 1e3);
        assert!(drop > 0.0, "{name}: did not fall");
        let vmax = p.state().qd.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(vmax < 0.5, "{name}: still moving fast on the floor ({vmax})");
        // (c) From the floor with 5 % more speed than the trim (10 % more thrust): lifts off.
        let mut p = build();
        for (i, s) in h.speeds.iter().enumerate() {
            p.set_rotor_speeds(i, s.map(|w| w * 1.05));
        }
        let c0 = p.center_of_mass().z;
        for _ in 0..500 {
            p.step(1e-3);
        }
        let rise = p.center_of_mass().z - c0;
        eprintln!("{name}: rose {rise:.4} m in 0.5 s from the floor (closed form 0.1257 m)");
        // a = (1.05² − 1) g = 1.006 m/s² upwards with the attitude held: ½ a t² = 0.1257 m.
        // Today every robot rises 0.1259 m (+0.2 mm, the gear leaving the contact): ±0.5 mm.
        let want = 0.5 * (1.05f64.powi(2) - 1.0) * 9.81 * 0.25;
        assert!(
            (rise - want).abs() < 5e-4,
            "{name}: rose {rise:.4} m in 0.5 s, closed form {want:.4} m"
        );
        assert!(lowest(&p, &f) - f.height > 0.05, "{name}: did not leave the floor");
    }
}

/// Ground effect (issue 14 §2): a Pelican hovering level at the trim speeds (out of ground
/// effect: thrust = weight) above a floor with `ground_effect_radius = R` feels its
/// thrust scaled by Cheeseman and Bennett's `1 / (1 − (R/4h)²)`, written out here, `h`
/// the rotors' height (all four at the rotor-frame origin's height when level). Checked
/// on the rotor force and on the motion: over 20 ms the robot rises `(k − 1) g` times the
/// integrator's displacement at unit acceleration.
#[test]
fn ground_effect_scales_the_thrust_as_cheeseman_and_bennett() {
    let m = robot("pelican_single");
    let h = trim::hover(&m, &reference_q(&m)).unwrap();
    let (nq, ns) = (m.nq(), h.eta.len());
    let mut free = Plant::new(&m, &h.q, &vec![0.0; nq], &h.eta, &vec![0.0; ns]).unwrap();
    for (i, s) in h.speeds.iter().enumerate() {
        free.set_rotor_speeds(i, *s);
    }
    let rotor_z = free.rotor_frame(0).translation.vector[2];
    let radius: f64 = 0.127;
    let g = 9.81;
    let dt = 1e-3;
    for k in [0.3, 0.75, 1.0, 2.0, 4.0] {
        let height = k * radius;
        let f = Floor {
            height: rotor_z - height,
            // A gear shorter than the gap: the robot does not touch the floor.
            gear: 0.5 * height.min(0.05),
            ground_effect_radius: Some(radius),
            ..Floor::default()
        };
        let opts = PlantOptions {
            floor: Some(f),
            ..PlantOptions::default()
        };
        let mut p = Plant::with_options(&m, &h.q, &vec![0.0; nq], &h.eta, &vec![0.0; ns], opts).unwrap();
        for (i, s) in h.speeds.iter().enumerate() {
            p.set_rotor_speeds(i, *s);
        }
        let h_eff = height.max(0.5 * radius);
        let want = 1.0 / (1.0 - (radius / (4.0 * h_eff)).powi(2));
        let weight = free.rotor_wrench(0).0[2];
        let got = p.rotor_wrench(0).0[2] / weight;
        let z0 = p.center_of_mass().z;
        for _ in 0..20 {
            p.step(dt);
        }
        let n = 20.0;
        let rise = p.center_of_mass().z - z0;
        // Semi-implicit Euler (rapier): after n steps at constant acceleration a the
        // position moved a dt² n(n+1)/2 (½ a t² (1 + 1/n)).
        let rise_want = (want - 1.0) * g * dt * dt * n * (n + 1.0) / 2.0;
        eprintln!(
            "h = {height:.4} m ({k} R): thrust × {got:.5} (Cheeseman–Bennett {want:.5}), rise in 20 ms {:.3} mm (closed form {:.3} mm)",
            rise * 1e3,
            rise_want * 1e3
        );
        assert!((got - want).abs() < 1e-12, "h = {height}: factor {got} vs {want}");
        // The thrust is evaluated at each step's start pose: the rise changes h by < 0.1 mm.
        assert!(
            (rise - rise_want).abs() < 0.02 * rise_want + 2e-6,
            "h = {height}: rise {rise} vs {rise_want}"
        );
    }
    // Without the option (the default) the floor does not change the thrust.
    let f = Floor {
        height: rotor_z - 0.1,
        gear: 0.05,
        ..Floor::default()
    };
    let opts = PlantOptions {
        floor: Some(f),
        ..PlantOptions::default()
    };
    let p = Plant::with_options(&m, &h.q, &vec![0.0; nq], &h.eta, &vec![0.0; ns], opts).unwrap();
    let mut q = p;
    for (i, s) in h.speeds.iter().enumerate() {
        q.set_rotor_speeds(i, *s);
    }
    let mut r = Plant::new(&m, &h.q, &vec![0.0; nq], &h.eta, &vec![0.0; ns]).unwrap();
    for (i, s) in h.speeds.iter().enumerate() {
        r.set_rotor_speeds(i, *s);
    }
    assert_eq!(q.rotor_wrench(0).0, r.rotor_wrench(0).0);
}
