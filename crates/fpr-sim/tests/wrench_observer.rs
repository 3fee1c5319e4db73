//! The external-wrench observer (fpr-core, decoupled model) on the rapier plant (its own
//! multibody dynamics): the three-drone robot flying its thesis scenario under the
//! cascade controller, a 5 N step push on the platform at a known point
//! ([`fpr_sim::Plant::set_body_push`]); the observer gets the plant's `q`, `q̇` and the
//! rotor forces it applied. Issue 17's acceptance: within 5 % of the true force within
//! 0.3 s of the push, within 0.2 N in free flight.

mod common;
use fpr_core::estimation::wrench_observer::{self, ObserverModel, WrenchObserverParams, WrenchObserverState};
use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use nalgebra::Vector3;

/// `scenarios/<name>.toml` without drag (an external force too: without it the push is
/// the only one), with perfect sensing if asked.
fn simulation(name: &str, duration: f64, perfect: bool) -> Simulation {
    let dir = fpr_testkit::repo_path("scenarios");
    let text = std::fs::read_to_string(dir.join(format!("{name}.toml"))).unwrap();
    let mut found = false;
    let text = text
        .lines()
        .filter(|l| !(perfect && l.starts_with("noise =")))
        .map(|l| {
            if l.starts_with("drag =") {
                found = true;
                "drag = 0.0".to_string()
            } else if perfect && l.starts_with("mode =") {
                "mode = \"perfect\"".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(found, "{name}: no drag line");
    let mut sc = Scenario::parse(&text, name, Some(&dir)).unwrap();
    sc.duration = Some(duration);
    Simulation::new(sc).unwrap()
}

/// What a flight with a push measured.
#[derive(Debug)]
struct Figures {
    /// Largest |f̂| at the point in the free-flight window, N.
    free_max: f64,
    /// Time after the push from which |f̂ − F| stays within 5 % of |F|, s.
    settle: f64,
    /// |f̂ − F| 0.3 s after the push, N.
    at_03: f64,
    /// |f̂ − F| at the end, N.
    end: f64,
}

/// Flies `name` to `t_end` with a push `force` at `point` of `body` from `t_push` on; the
/// free-flight window is `[t_free, t_push)`. The observer takes the plant's rotor forces
/// and either the plant's `q`, `q̇` (`sensed = false`) or the controller's estimate.
#[allow(clippy::too_many_arguments)]
fn fly_push(
    name: &str,
    perfect: bool,
    sensed: bool,
    body: &str,
    point: Vector3<f64>,
    force: Vector3<f64>,
    (t_free, t_push, t_end): (f64, f64, f64),
    p: WrenchObserverParams,
) -> Figures {
    let mut sim = simulation(name, t_end, perfect);
    let m = sim.model.clone();
    let body = m.body_index(body).expect("body");
    let mut s = WrenchObserverState::new(&m);
    let mut forces = vec![0.0; 3 * m.n_drones()];
    let mut moments = vec![0.0; 3 * m.n_drones()];
    let mut start_rot = vec![nalgebra::Matrix3::identity(); m.n_drones()];
    let mut f = Figures {
        free_max: 0.0,
        settle: 0.0,
        at_03: f64::NAN,
        end: f64::NAN,
    };
    let mut last_bad = t_push;
    while !sim.done() {
        if (sim.time() - t_push).abs() < 1e-9 {
            sim.plant.set_body_push(body, point, force).unwrap();
        }
        // Rapier holds each force vector fixed over the step: the rotor wrench of a tick
        // points where the rotor frame pointed at its start.
        for (i, r) in start_rot.iter_mut().enumerate() {
            *r = sim.plant.rotor_frame(i).rotation.to_rotation_matrix().into_inner();
        }
        sim.step();
        let now = sim.time();
        if let Some(c) = sim.plant.floor_clearance()
            && now > t_free
        {
            assert!(c > 0.05, "{name}: on the floor at {now} s ({c} m)");
        }
        for i in 0..m.n_drones() {
            // The plant gives the moment about the drone's centre of mass; the observer
            // takes it about the rotor frame's origin D.
            let (fi, mi) = sim.plant.rotor_wrench(i);
            let d = sim.plant.rotor_frame(i).translation.vector;
            let md = mi + (sim.plant.drone_center_of_mass(i) - d).cross(&fi);
            // The same wrench (fixed in the rotor frame) turned back to the tick's start.
            let back = start_rot[i]
                * sim
                    .plant
                    .rotor_frame(i)
                    .rotation
                    .to_rotation_matrix()
                    .into_inner()
                    .transpose();
            let (fi, md) = (back * fi, back * md);
            forces[3 * i..3 * i + 3].copy_from_slice(fi.as_slice());
            moments[3 * i..3 * i + 3].copy_from_slice(md.as_slice());
        }
        let (q, qd) = if sensed {
            (sim.sensor.measurement.q.clone(), sim.sensor.measurement.qd.clone())
        } else {
            let st = sim.plant.state();
            (st.q.clone(), st.qd.clone())
        };
        wrench_observer::step(&p, &m, &mut s, &q, &qd, &forces, &moments, sim.dt).unwrap();
        let w = wrench_observer::wrench_at(&m, &mut s, body, &point).unwrap();
        if now > t_free && now <= t_push {
            f.free_max = f.free_max.max(w.force.norm());
        }
        if now > t_push + 1e-9 {
            let err = (w.force - force).norm();
            if err > 0.05 * force.norm() {
                last_bad = now;
            }
            if (now - t_push - 0.3).abs() < 0.5 * sim.dt {
                f.at_03 = err;
                eprintln!(
                    "{name}: 0.3 s after the push: force {:?} N (true {:?}), moment about the point {:?} N·m (true 0), rank {}, residual {:.3}",
                    w.force.as_slice(),
                    force.as_slice(),
                    w.moment.as_slice(),
                    w.rank,
                    w.residual
                );
            }
            f.end = err;
        }
    }
    f.settle = last_bad - t_push;
    eprintln!(
        "{name} (sensing {}, observer on {}, {:?} model), K_o {}: free flight max |f̂| {:.3} N; push {:.1} N: within 5 % after {:.3} s, \
         error 0.3 s after {:.3} N, at the end {:.3} N",
        if perfect { "perfect" } else { "scenario's" },
        if sensed { "the estimate" } else { "the true state" },
        p.model,
        p.gain,
        f.free_max,
        force.norm(),
        f.settle,
        f.at_03,
        f.end
    );
    f
}

#[test]
fn three_drones_push_on_the_platform_is_estimated() {
    let f = fly_push(
        "three_drones_thesis",
        true,
        false,
        "P",
        Vector3::new(0.0, 0.1, 0.0),
        Vector3::new(5.0, 0.0, 0.0),
        (5.0, 6.0, 7.5),
        WrenchObserverParams::DEFAULT,
    );
    assert!(f.free_max < 0.2, "{f:?}");
    assert!(f.settle <= 0.3, "{f:?}");
    assert!(f.at_03 < 0.25, "{f:?}");
}

#[test]
fn two_drones_push_on_the_mechanism_with_the_experiment_sensing() {
    let mut figures = vec![];
    for (model, sensed) in [
        (ObserverModel::Decoupled, false),
        (ObserverModel::Full, false),
        (ObserverModel::Full, true),
    ] {
        let p = WrenchObserverParams {
            model,
            ..WrenchObserverParams::DEFAULT
        };
        figures.push(fly_push(
            "experiment_26s_low",
            false,
            sensed,
            "B1",
            Vector3::zeros(),
            Vector3::new(0.0, 5.0, 0.0),
            (8.0, 10.0, 11.5),
            p,
        ));
    }
    // The full tree on the true state meets issue 17's acceptance; the decoupled model
    // cannot (the drones' centres of mass are off their pivots) and is not asserted.
    let f = &figures[1];
    assert!(f.free_max < 0.2, "{f:?}");
    assert!(f.settle <= 0.3, "{f:?}");
}

#[test]
fn bad_pushes_are_refused() {
    let m = common::robot("three_drones");
    let h = fpr_sim::trim::hover(&m, &common::reference_q(&m)).unwrap();
    let mut p = fpr_sim::Plant::new(&m, &h.q, &vec![0.0; m.nq()], &h.eta, &vec![0.0; h.eta.len()]).unwrap();
    let nb = m.bodies.len();
    let e = p.set_body_push(nb, Vector3::zeros(), Vector3::x()).unwrap_err();
    assert!(e.to_string().contains("no such body"), "{e}");
    let e = p.set_body_push(0, Vector3::zeros(), Vector3::x()).unwrap_err();
    assert!(e.to_string().contains("virtual"), "{e}");
    let plat = m.body_index("P").unwrap();
    let e = p
        .set_body_push(plat, Vector3::zeros(), Vector3::new(f64::NAN, 0.0, 0.0))
        .unwrap_err();
    assert!(e.to_string().contains("NaN"), "{e}");
    assert_eq!(p.body_push(), None);
    p.set_body_push(plat, Vector3::zeros(), Vector3::x()).unwrap();
    assert!(p.body_push().is_some());
    p.clear_body_push();
    assert_eq!(p.body_push(), None);
}
