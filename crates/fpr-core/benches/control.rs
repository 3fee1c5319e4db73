//! Controller-tick benchmarks (issue: a full tick under 5 µs, zero allocations).
//!
//! Run with `cargo bench -p fpr-core --bench control`.

use criterion::{Criterion, criterion_group, criterion_main};
use fpr_core::control::adaptive::AdaptiveParams;
use fpr_core::control::cascade::{self, CascadeEstimate, CascadeParams, CascadeSetpoint, CascadeState, OuterLaw};
use fpr_core::parse;
use std::hint::black_box;
use std::path::PathBuf;

fn robot(name: &str) -> fpr_core::Model {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../robots")
        .join(format!("{name}.toml"));
    parse::load(&p).expect("robot file").0
}

fn benches(c: &mut Criterion) {
    let m = robot("three_drones");
    let q = [0.01, -0.02, 1.0, 0.02, -0.01, 0.03, -0.45, -0.5, -0.55];
    let qd = [0.02, 0.01, -0.01, 0.03, -0.02, 0.01, 0.04, -0.03, 0.02];
    let eta = [0.05, -0.5, 0.1, 0.4, 0.22, -0.1, -0.4, 0.21, 0.2];
    let eta_d = [0.1, 0.2, -0.1, 0.0, 0.3, 0.1, -0.2, 0.1, 0.0];
    let qr = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.5, -0.5, -0.5];
    let z9 = [0.0; 9];
    let z3 = [0.0; 3];
    for (label, adaptive) in [("pid", false), ("adaptive", true)] {
        let mut p = CascadeParams::thesis(&m, 1e-3).unwrap();
        if adaptive {
            p.outer = OuterLaw::Adaptive(AdaptiveParams::thesis());
        }
        let mut s = CascadeState::new(&m);
        c.bench_function(
            &format!("three_drones/cascade_tick_{label} (model + outer + pinv + filters + SMC + rotors)"),
            |b| {
                b.iter(|| {
                    let sp = CascadeSetpoint {
                        q: &qr,
                        qd: &z9,
                        qdd: &z9,
                        psi: &z3,
                        psi_d: &z3,
                        psi_dd: &z3,
                    };
                    let est = CascadeEstimate {
                        q: black_box(&q),
                        qd: &qd,
                        eta: &eta,
                        eta_dot: &eta_d,
                    };
                    cascade::step(&p, &m, &mut s, &sp, &est, 1e-3)
                })
            },
        );
    }
}

fn two_drone(c: &mut Criterion) {
    use fpr_core::control::two_drone::{self, TwoDroneParams, TwoDroneSetpoint, TwoDroneState};
    let m = robot("two_drones_prototype");
    let p = TwoDroneParams::thesis(&m, 1e-3).unwrap();
    let mut s = TwoDroneState::new(&m);
    let q = [0.01, 0.005, 1.21, 0.02, -0.01, -1.04, 2.09, -1.05, 3.13, 0.01];
    let qd = [0.02, 0.01, -0.01, 0.03, -0.02, 0.01, 0.04, -0.03, 0.02, 0.0];
    let sp = TwoDroneSetpoint {
        q: [0.0, 1.2, 0.356 + 0.428, 1.2],
        ..Default::default()
    };
    c.bench_function(
        "two_drones_prototype/controller_tick (full + planar models, adaptive outer, lateral, E3.57 inner, rotors)",
        |b| b.iter(|| two_drone::step(&p, &m, &mut s, &sp, black_box(&q), &qd, 1e-3)),
    );
}

criterion_group!(control, benches, two_drone);
criterion_main!(control);
