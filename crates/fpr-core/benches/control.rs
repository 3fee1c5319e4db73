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

criterion_group!(control, benches);
criterion_main!(control);
