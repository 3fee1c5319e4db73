//! The daemon's flight core in process (no shared memory), on a flying robot fed by the
//! simulator's sensor models: the cost of the **critical path** (both IMU samples →
//! [`Flight::on_imu`] → [`Flight::tick`] → commands), and of the **deferred** work (a
//! motion-capture pose → [`Flight::on_mocap`]: the EKF's delayed-measurement correction
//! with its 8 ms re-integration; the external-wrench observer, [`Flight::observe`], on
//! the whole tree), which the daemon runs after the commands are out.
//!
//! Run with `cargo bench -p fpr-sim --bench daemon_tick`. The latency through shared
//! memory is measured by `cargo run --release -p fpr-sim --example daemon_latency`.

use criterion::{Criterion, criterion_group, criterion_main};
use fpr_daemon::messages::Request;
use fpr_daemon::mode::Mode;
use std::time::{Duration, Instant};

use fpr_sim::rig::Rig;

/// Time spent in the timed parts of the ticks.
#[derive(Default)]
struct Spent {
    critical: Duration,
    mocap: Duration,
    poses: u64,
    observer: Duration,
}

/// One tick, the critical path and the deferred mocap corrections timed apart.
fn step(rig: &mut Rig, spent: &mut Spent) {
    let s = rig.sample();
    let t0 = Instant::now();
    for m in &s.imu {
        rig.flight.on_imu(m);
    }
    rig.flight.tick(false, false);
    std::hint::black_box(rig.flight.commands());
    let t1 = Instant::now();
    for m in &s.mocap {
        rig.flight.on_mocap(m);
    }
    let t2 = Instant::now();
    // Timed here; `Rig::advance` runs it once more (the observer then steps twice per
    // tick: its estimate is meaningless in this bench, its cost is the same).
    let t3 = Instant::now();
    rig.flight.observe();
    let t4 = Instant::now();
    std::hint::black_box(&rig.flight.status);
    spent.critical += t1 - t0;
    spent.mocap += t2 - t1;
    spent.observer += t4 - t3;
    spent.poses += s.mocap.len() as u64;
    rig.advance();
}

/// Ground phase, arm, take-off: the robot ends up flying at its hold point.
fn fly(rig: &mut Rig) {
    let mut s = Spent::default();
    for (ticks, request) in [(1000, Some(Request::Arm)), (500, Some(Request::TakeOff)), (4000, None)] {
        for _ in 0..ticks {
            step(rig, &mut s);
        }
        if let Some(r) = request {
            rig.request(r);
        }
    }
    assert!(rig.flight.mode().flying(), "{:?}", rig.flight.mode());
    assert_ne!(
        rig.flight.mode(),
        Mode::Hold,
        "failsafe: {:#x}",
        rig.flight.status.failsafe
    );
}

fn benches(c: &mut Criterion) {
    let mut rig = Rig::experiment_replica(1e4).expect("the experiment replica rig");
    fly(&mut rig);
    let mut g = c.benchmark_group("daemon_tick");
    g.bench_function("critical path (2 IMU samples, tick, commands)", |b| {
        b.iter_custom(|iters| {
            let mut s = Spent::default();
            for _ in 0..iters {
                step(&mut rig, &mut s);
            }
            s.critical
        })
    });
    g.bench_function("deferred: one mocap pose (EKF correction, 8 ms re-integration)", |b| {
        b.iter_custom(|iters| {
            let mut s = Spent::default();
            while s.poses < iters {
                step(&mut rig, &mut s);
            }
            s.mocap.mul_f64(iters as f64 / s.poses as f64)
        })
    });
    g.bench_function("deferred: the wrench observer (full tree, K_o 15/s)", |b| {
        b.iter_custom(|iters| {
            let mut s = Spent::default();
            for _ in 0..iters {
                step(&mut rig, &mut s);
            }
            s.observer
        })
    });
    g.finish();
}

criterion_group!(daemon, benches);
criterion_main!(daemon);
