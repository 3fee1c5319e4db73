//! Identification benchmarks: one evaluation of the whole-robot regressor (`W` and
//! `W_k`), and TLS of a 60 s single-drone log at 1 kHz (360 000 rows × 12).
//!
//! Run with `cargo bench -p fpr-core --bench identification`.

use criterion::{Criterion, criterion_group, criterion_main};
use fpr_core::identification::estimation::tls;
use fpr_core::identification::rng::SplitMix64;
use fpr_core::identification::robot::{BodySelection, RobotRegressor};
use fpr_core::parse;
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;
use std::path::PathBuf;

fn robot(name: &str) -> fpr_core::Model {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../robots")
        .join(format!("{name}.toml"));
    parse::load(&p).expect("robot file").0
}

fn benches(c: &mut Criterion) {
    for name in ["three_drones", "two_drones_prototype"] {
        let m = robot(name);
        let mut reg = RobotRegressor::new(&m, BodySelection::Massive);
        let mut rng = SplitMix64::new(1);
        let x: Vec<f64> = (0..reg.nx).map(|_| rng.symmetric(1.0)).collect();
        let xd: Vec<f64> = (0..reg.nx).map(|_| rng.symmetric(1.0)).collect();
        let xdd: Vec<f64> = (0..reg.nx).map(|_| rng.symmetric(1.0)).collect();
        let o = vec![2.5e5; 4 * m.n_drones()];
        c.bench_function(
            &format!("{name}/regressor W, W_k ({} parameters)", reg.n_parameters()),
            |b| {
                b.iter(|| {
                    reg.evaluate(&m, black_box(&x), black_box(&xd), black_box(&xdd), Some(black_box(&o)))
                        .unwrap()
                })
            },
        );
    }
    let mut rng = SplitMix64::new(2);
    let (r, n) = (360_000, 11);
    let a = DMatrix::from_fn(r, n, |_, _| rng.normal());
    let x = DVector::from_fn(n, |i, _| 1.0 + i as f64);
    let b = &a * &x + DVector::from_fn(r, |_, _| 0.01 * rng.normal());
    let mut g = c.benchmark_group("tls");
    g.sample_size(10);
    g.bench_function("60 s drone log at 1 kHz (360000 x 12)", |bch| {
        bch.iter(|| tls(black_box(&a), black_box(&b)).unwrap())
    });
    g.finish();
}

criterion_group!(identification, benches);
criterion_main!(identification);
