//! Model-evaluation benchmarks (issue: full model of `three_drones` under 2 µs).
//!
//! Run with `cargo bench -p fpr-core --bench model`.

use criterion::{Criterion, criterion_group, criterion_main};
use fpr_core::{Data, decoupled, full_model, parse};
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
    let mut d = Data::new(&m);
    let q = [0.1, -0.2, 1.0, 0.05, -0.04, 0.3, -0.4, -0.5, -0.6];
    let qd = [0.2, 0.1, -0.1, 0.3, -0.2, 0.1, 0.4, -0.3, 0.2];
    let eta = [0.05, -0.02, 0.1, 0.03, 0.02, -0.1, -0.04, 0.01, 0.2];
    let eta_d = [0.1, 0.2, -0.1, 0.0, 0.3, 0.1, -0.2, 0.1, 0.0];
    c.bench_function(
        "three_drones/decoupled_model (FK, J_i, Jdot qd, M_t, c_t, J_p, R_r, M_a, c_a)",
        |b| {
            b.iter(|| {
                decoupled::evaluate(
                    &m,
                    &mut d,
                    black_box(&q),
                    black_box(&qd),
                    black_box(&eta),
                    black_box(&eta_d),
                )
                .unwrap()
            })
        },
    );

    let m2 = robot("two_drones_prototype");
    let mut d2 = Data::new(&m2);
    let q2 = [0.0, 0.01, 1.2, 0.02, -0.03, 0.4, 1.2, -0.3, 0.2, 0.05];
    let qd2 = [0.1, -0.1, 0.2, 0.05, 0.02, 0.3, -0.2, 0.1, 0.1, 0.0];
    c.bench_function("two_drones_prototype/full_model (M, c, J, J_v, J_w, A_m)", |b| {
        b.iter(|| full_model::evaluate(&m2, &mut d2, black_box(&q2), black_box(&qd2)).unwrap())
    });
    c.bench_function(
        "two_drones_prototype/decoupled_model (planar M_t, c_t, J_p, R_r)",
        |b| b.iter(|| decoupled::evaluate(&m2, &mut d2, black_box(&q2), black_box(&qd2), &[], &[]).unwrap()),
    );
}

criterion_group!(model, benches);

fn parts(c: &mut Criterion) {
    use fpr_core::model::InertiaSet;
    let m = robot("three_drones");
    let mut d = Data::new(&m);
    let q = [0.1, -0.2, 1.0, 0.05, -0.04, 0.3, -0.4, -0.5, -0.6];
    let qd = [0.2, 0.1, -0.1, 0.3, -0.2, 0.1, 0.4, -0.3, 0.2];
    let eta = [0.05, -0.02, 0.1, 0.03, 0.02, -0.1, -0.04, 0.01, 0.2];
    let mut g = c.benchmark_group("three_drones/parts");
    g.bench_function("fk", |b| {
        b.iter(|| fpr_core::kinematics::forward_kinematics(&m, &mut d, black_box(&q)).unwrap())
    });
    g.bench_function("update", |b| {
        b.iter(|| fpr_core::kinematics::update(&m, &mut d, black_box(&q), &qd).unwrap())
    });
    g.bench_function("jacobians", |b| {
        b.iter(|| fpr_core::kinematics::joint_jacobians(&m, &mut d))
    });
    g.bench_function("crba", |b| {
        b.iter(|| {
            fpr_core::kinematics::forward_kinematics(&m, &mut d, black_box(&q)).unwrap();
            fpr_core::dynamics::mass_matrix(&m, &mut d, InertiaSet::Lumped)
        })
    });
    let mut tau = nalgebra::DVector::zeros(9);
    g.bench_function("rnea", |b| {
        b.iter(|| fpr_core::dynamics::rnea(&m, &mut d, InertiaSet::Lumped, &qd, None, true, &mut tau))
    });
    g.bench_function("rotations+attitude", |b| {
        b.iter(|| {
            decoupled::drone_rotations(&m, &mut d, black_box(&eta)).unwrap();
            fpr_core::attitude::attitude_dynamics(&m, &mut d, &eta, &eta).unwrap()
        })
    });
    g.finish();
}
criterion_group!(model_parts, parts);
criterion_main!(model, model_parts);
