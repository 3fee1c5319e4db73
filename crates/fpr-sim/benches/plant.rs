//! Plant benchmarks: one 1 ms step of the rapier multibody (rotor forces, integration and
//! the state readout in fpr-core coordinates — what a 1 kHz closed loop pays).
//!
//! Run with `cargo bench -p fpr-sim --bench plant`. The robot starts at its hover trim
//! and is put back there every 1000 steps (outside the timed region) so the benchmark
//! measures a hovering robot, not one that has tumbled away.

use criterion::{Criterion, criterion_group, criterion_main};
use fpr_sim::{Plant, PlantOptions, trim};
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn robot(name: &str) -> fpr_core::Model {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../robots")
        .join(format!("{name}.toml"));
    fpr_core::parse::load(&p).expect("robot file").0
}

fn reference_q(m: &fpr_core::Model) -> Vec<f64> {
    m.coordinates
        .iter()
        .map(|c| match c.as_str() {
            "z" => 1.0,
            "q1" | "q2" | "q3" if m.n_spherical() == 3 => -0.5,
            "q2" => 1.0,
            "q3" => -1.0,
            _ => 0.0,
        })
        .collect()
}

/// Times `iters` steps, resetting every 1000 steps.
fn run(p: &mut Plant, h: &trim::Hover, iters: u64) -> Duration {
    let qd = vec![0.0; h.q.len()];
    let etad = vec![0.0; h.eta.len()];
    let mut total = Duration::ZERO;
    let mut left = iters;
    while left > 0 {
        let n = left.min(1000);
        p.set_state(&h.q, &qd, &h.eta, &etad).expect("state");
        let t0 = Instant::now();
        for _ in 0..n {
            p.step(1e-3);
            std::hint::black_box(p.state());
        }
        total += t0.elapsed();
        left -= n;
    }
    total
}

fn benches(c: &mut Criterion) {
    for name in ["three_drones", "two_drones_prototype"] {
        let m = robot(name);
        let h = trim::hover(&m, &reference_q(&m)).expect("hover trim");
        for substeps in [1, 4] {
            let opts = PlantOptions {
                substeps,
                ..PlantOptions::default()
            };
            let qd = vec![0.0; m.nq()];
            let etad = vec![0.0; h.eta.len()];
            let mut p = Plant::with_options(&m, &h.q, &qd, &h.eta, &etad, opts).expect("plant");
            for (i, s) in h.speeds.iter().enumerate() {
                p.set_rotor_speeds(i, *s);
            }
            c.bench_function(&format!("{name}/step 1 ms, {substeps} substep(s)"), |b| {
                b.iter_custom(|iters| run(&mut p, &h, iters))
            });
        }
    }
}

criterion_group! {
    name = plant;
    config = Criterion::default().measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    targets = benches
}
criterion_main!(plant);
