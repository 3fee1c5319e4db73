//! Closed-loop benchmarks: one 1 ms tick of the lock-step loop (reference, sensing,
//! controller, actuators, plant step and readout) for the three-drone thesis scenario
//! and the two-drone experiment replica, with and without MCAP logging (at the
//! scenario's rate, 100 Hz). The real-time factor is `1 ms / (time per tick)`.
//!
//! Run with `cargo bench -p fpr-sim --bench closed_loop`. The flight restarts from the
//! scenario's start every 5000 ticks (outside the timed region).

use criterion::{Criterion, criterion_group, criterion_main};
use fpr_sim::log::Logger;
use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use std::io::Cursor;
use std::time::{Duration, Instant};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed_loop_tick");
    g.measurement_time(Duration::from_secs(4)).sample_size(20);
    for name in ["three_drones_thesis", "experiment_54s_low", "two_drones_thesis"] {
        let sc = Scenario::load(name).expect("shipped scenario");
        for log in [false, true] {
            let id = format!("{name}{}", if log { "+log" } else { "" });
            g.bench_function(&id, |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    let mut done = 0;
                    while done < iters {
                        let mut sim = Simulation::new(sc.clone()).expect("scenario");
                        let mut logger = log.then(|| Logger::new(Cursor::new(Vec::new()), &sim).expect("log"));
                        let n = (iters - done).min(5000);
                        let t = Instant::now();
                        for _ in 0..n {
                            sim.step();
                            if let Some(l) = logger.as_mut()
                                && sim.tick.is_multiple_of(sim.scenario.log_every as u64)
                            {
                                l.record(&sim).expect("record");
                            }
                        }
                        total += t.elapsed();
                        done += n;
                    }
                    total
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
