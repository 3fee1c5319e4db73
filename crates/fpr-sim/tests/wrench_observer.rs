//! The external-wrench observer (fpr-core, decoupled model) on the rapier plant (its own
//! multibody dynamics): the three-drone robot flying its thesis scenario under the
//! cascade controller, a 5 N step push on the platform at a known point
//! ([`fpr_sim::Plant::set_body_push`]); the observer gets the plant's `q`, `q̇` and the
//! rotor forces it applied. Issue 17's acceptance: within 5 % of the true force within
//! 0.3 s of the push, within 0.2 N in free flight.

mod common;
use fpr_core::estimation::wrench_observer::{self, WrenchObserverParams, WrenchObserverState};
use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use nalgebra::Vector3;

/// `scenarios/<name>.toml` with the given sensing mode line replaced and no drag (the
/// drag is an external force too; without it the push is the only one).
fn simulation(name: &str, duration: f64, perfect: bool) -> Simulation {
    let dir = fpr_testkit::repo_path("scenarios");
    let mut text = std::fs::read_to_string(dir.join(format!("{name}.toml"))).unwrap();
    assert!(text.contains("drag = 1.0"), "{name}: drag line not found");
    text = text.replace("drag = 1.0", "drag = 0.0");
    if perfect {
        text = text
            .replace("mode = \"thesis\"", "mode = \"perfect\"")
            .lines()
            .filter(|l| !l.starts_with("noise ="))
            .collect::<Vec<_>>()
            .join("\n");
    }
    let mut sc = Scenario::parse(&text, name, Some(&dir)).unwrap();
    sc.duration = Some(duration);
    Simulation::new(sc).unwrap()
}

#[test]
fn three_drones_push_on_the_platform_is_estimated() {
    let mut sim = simulation("three_drones_thesis", 7.5, true);
    let m = sim.model.clone();
    let body = m.body_index("P").expect("platform `P`");
    let point = Vector3::new(0.0, 0.1, 0.0);
    let push = Vector3::new(5.0, 0.0, 0.0);
    let (t_push, t_free) = (6.0, 5.0);
    let p = WrenchObserverParams::DEFAULT;
    let mut s = WrenchObserverState::new(&m);
    let mut forces = vec![0.0; 3 * m.n_drones()];
    let (mut free_max, mut free_tau_max) = (0.0f64, 0.0f64);
    let mut last_bad = t_push; // last instant with |f̂ − F| > 5 % |F| after the push
    let mut at_03 = f64::NAN;
    let mut dt_last = 0.0;
    while !sim.done() {
        let t = sim.time();
        if (t - t_push).abs() < 1e-9 {
            sim.plant.set_body_push(body, point, push).unwrap();
        }
        sim.step();
        let now = sim.time();
        for i in 0..m.n_drones() {
            let (f, _) = sim.plant.rotor_wrench(i);
            forces[3 * i..3 * i + 3].copy_from_slice(f.as_slice());
        }
        let st = sim.plant.state().clone();
        wrench_observer::step(&p, &m, &mut s, &st.q, &st.qd, &forces, sim.dt).unwrap();
        let w = wrench_observer::wrench_at(&m, &mut s, body, &point).unwrap();
        if now > t_free && now <= t_push {
            free_max = free_max.max(w.force.norm());
            free_tau_max = free_tau_max.max(s.external().iter().fold(0.0, |a, x| a.max(x.abs())));
        }
        if now > t_push + 1e-9 {
            let err = (w.force - push).norm();
            if err > 0.05 * push.norm() {
                last_bad = now;
            }
            if (now - t_push - 0.3).abs() < 0.5 * sim.dt {
                at_03 = err;
                eprintln!(
                    "0.3 s after the push: force {:?} N, moment about the point {:?} N·m (true {:?}, 0), rank {}, residual {:.3}",
                    w.force.as_slice(),
                    w.moment.as_slice(),
                    push.as_slice(),
                    w.rank,
                    w.residual
                );
            }
            dt_last = err;
        }
    }
    let settle = last_bad - t_push;
    eprintln!(
        "three_drones, K_o {}: free flight max |f̂| {free_max:.3} N (max |τ̂_e| component {free_tau_max:.3}); push 5 N: \
         within 5 % after {settle:.3} s, error 0.3 s after {at_03:.3} N, at the end {dt_last:.3} N",
        p.gain
    );
    assert!(free_max < 0.2, "free flight {free_max} N");
    assert!(settle <= 0.3, "settled after {settle} s");
    assert!(at_03 < 0.25, "{at_03}");
}
