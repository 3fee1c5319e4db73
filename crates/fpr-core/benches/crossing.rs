//! One evaluation of the singularity-crossing outer loop in drone coordinates
//! (`fpr_core::control::crossing::drone_coordinate_step`: model at `q`, warm-started SVD
//! of `J_p`, blended `q̇_p`, model at `(q, q̇_p)`, E5.20, `ν`, E5.13) for both robots, far
//! from, in the blend zone of, and at a singularity of `J_p`. Target: ≤ 5 µs per tick.
//!
//! `…/crossing_law_tick_*`: one whole tick of the crossing controller (`kind = "crossing"`,
//! `fpr_core::control::crossing_law`) through the `Controller` trait — outer law, the
//! crossing step above, and the regular law's thrust, filters, inner loop and rotors.
//!
//! `…/<law>_tick_far (regular law, reference)`: the robot's regular law on the same
//! machine load, for the ratio.
//!
//! Run with `cargo bench -p fpr-core --bench crossing`.
//!
//! Measured 2026-12-17 on the 2-core VM shared with two other sessions (load average
//! 5–7, so wall times are ~2× inflated and noisy: ±30 % between runs of unchanged code):
//! crossing-law tick 25–36 µs on both robots, regular laws 15 µs (cascade) and 29 µs
//! (two-drone) in the same run. Target (≤ 5 µs) not met. Instructions per tick (valgrind
//! --tool=callgrind on this binary, `--bench --profile-time 1 <name>`, inclusive cost of
//! the law's `step` over its calls from criterion's `iter`; load-independent):
//!
//! | tick                       | before (main 1275c9a) | after (branch cross3) |
//! |----------------------------|-----------------------|-----------------------|
//! | two_drones_sim crossing far/blend/singular | 83.4 / 86.3 / 85.3 k | 72.5 / 75.6 / 74.8 k |
//! | three_drones crossing far/near/singular    | 82.8 / 91.9 / 91.8 k | 62.3 / 71.5 / 71.4 k |
//! | two_drones_sim regular two-drone law       | 58.7 k               | 59.9 k                |
//! | three_drones regular cascade               | 38.2 k               | 38.1 k                |
//! | 9×9 `analyse` (warm Jacobi SVD)            | 16.1 k               | 7.4 k                 |
//!
//! Removed: the crossing step evaluated the forward kinematics, the joint Jacobians, `J_p`
//! and `M_t` at the estimate again (the backend had just done it: now copied,
//! `Data::copy_configuration_from`, the same numbers) and `M_t` and the full `J_i` again
//! at the blended velocity (only `c_t` and `J̇_i q̇` depend on it); the SVD ran on dynamic
//! sizes (now stack arrays for 4×4 and 9×9, bit-identical); the reference built the full
//! `6 × n_q` joint Jacobians for `J_p`.
//!
//! 2026-12-18 (branch tick1, same method; every law output bit-identical to main 927c142
//! over a 1500-tick sweep through the singularity: both robots in drone coordinates,
//! three_drones also in passive coordinates):
//!
//! | tick                                       | main 927c142          | tick1                 |
//! |--------------------------------------------|-----------------------|-----------------------|
//! | two_drones_sim crossing far/blend/singular | 73.0 / 75.8 / 75.0 k  | 60.3 / 61.3 / 60.9 k  |
//! | three_drones crossing far/near/singular    | 62.8 / 71.8 / 71.7 k  | 52.1 / 57.1 / 57.1 k  |
//! | two_drones_sim regular two-drone law       | 60.5 k                | 50.1 k                |
//! | three_drones regular cascade               | 36.7 k                | 34.4 k                |
//! | 9×9 `analyse` (warm Jacobi SVD)            | 7.7 k                 | 7.7 k                 |
//!
//! Wall time (criterion's estimate, µs), two interleaved runs of each binary (main
//! 927c142 | tick1), `--bench tick`, 10:26–10:32 UTC at load average 1.8–2.7 (the other
//! session on the other core: main's figures reproduce the quiet run quoted in issue 13;
//! an earlier pair at load 3–4.5 scattered ±50 % and is not kept):
//!
//! | tick                                  | main 927c142  | tick1         |
//! |---------------------------------------|---------------|---------------|
//! | two_drones_sim crossing far           | 7.0, 6.6      | 5.6, 5.7      |
//! | two_drones_sim crossing blend         | 6.9, 6.7      | 5.8, 5.9      |
//! | two_drones_sim crossing singular      | 6.7, 6.7      | 5.7, 5.9      |
//! | two_drones_sim regular two-drone law  | 5.3, 5.3      | 4.5, 4.9      |
//! | three_drones crossing far             | 5.9, 5.7      | 5.5, 4.9      |
//! | three_drones crossing near            | 6.6, 6.3      | 5.9, 5.4      |
//! | three_drones crossing singular        | 6.3, 6.3      | 5.5, 5.7      |
//! | three_drones regular cascade          | 3.5, 3.1      | 2.9, 3.0      |
//!
//! Target (≤ 5 µs per crossing tick) not met: ~15 % faster on both robots, three_drones
//! far at the limit, two_drones_sim ~0.7 µs above it (its regular law alone is 4.5–4.9 µs).
//!
//! Removed: in drone coordinates the backend's `c_t` at the estimate (nothing after `ν_J`
//! reads it; the crossing step evaluates `c_t` at its blended `q̇_p`); for the cascade
//! backend also its velocity pass, `J̇_i q̇` and the full `6 × n_q` `J_i`
//! (`decoupled::evaluate_configuration`), the crossing step running in its data without
//! the copy; `q̇_x = J_p q̇_p` summed twice; the `J_p` products of the reference with the
//! sizes as constants. Made cheaper, the same operations: `det J_p`,
//! Cholesky factor and solves (`linalg`, for orders 4, 9, 10: also the regular laws'
//! `M`, `M_t`), `project`, `joint_velocity`, `joint_acceleration` (its normal matrix on
//! column slices) with the shipped sizes as constants; bounds-checked `(r, c)` indexing
//! replaced by column slices in the `J_p` products, `passive_jacobian`, the full model's
//! `A_m` and rotor Jacobians. Remaining, three_drones far: the backend's configuration
//! terms 13.6 k (`M_t` 5.7 k, `J_p` 2.7 k, forward kinematics 2.6 k), the crossing step
//! 17 k (SVD 7.8 k, `c_t` 3 k, velocities 1.5 k), the reference's kinematics 9.1 k, the
//! cascade after `ν_J` 4.7 k; two_drones_sim far: the backend's full and planar models
//! 31 k (full model 23.8 k: both `M` 10 k, as in the regular law), the law after `ν_J`
//! 11.8 k, the crossing step 8 k (`c_t` 3 k), the reference 6.5 k.

use criterion::{Criterion, criterion_group, criterion_main};
use fpr_core::control::crossing::{CrossingParams, CrossingWorkspace, DroneCoordinateInput, drone_coordinate_step};
use fpr_core::control::{Estimate, Reference};
use fpr_core::kinematics::forward_kinematics;
use fpr_core::singularity::platform_det_d;
use fpr_core::{Data, Model, parse};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

fn robot(name: &str) -> Model {
    robot_file(name).0
}

fn robot_file(name: &str) -> (Model, parse::RobotFile) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../robots")
        .join(format!("{name}.toml"));
    parse::load(&p).expect("robot file")
}

/// One tick of the crossing law at `q` (reference: the same `q_p`, small rates).
fn bench_law(c: &mut Criterion, name: &str, configs: &[(&str, Vec<f64>)]) {
    let (m, mut f) = robot_file(name);
    // Reference under the same machine load: the robot's regular law (its file's kind)
    // on the first configuration.
    {
        let mut law = parse::controller(&f, &m, 1e-3, name).expect("regular law");
        let q = &configs[0].1;
        let eta = vec![0.0; 3 * m.n_spherical()];
        let qd = vec![0.01; m.nq()];
        let e = Estimate {
            q,
            qd: &qd,
            eta: &eta,
            eta_dot: &eta,
        };
        let (qp, qdp, qddp) = law_reference(&m, q, law.reference_space());
        let r = Reference::new(&qp, &qdp, &qddp);
        assert!(!law.step(&m, &r, &e, 1e-3).invalid_input, "{name} regular");
        c.bench_function(
            &format!("{name}/{}_tick_{} (regular law, reference)", law.name(), configs[0].0),
            |b| b.iter(|| law.step(&m, black_box(&r), black_box(&e), 1e-3)),
        );
    }
    f.controller.insert("kind".into(), "crossing".into());
    let eta = vec![0.0; 3 * m.n_spherical()];
    let qd = vec![0.01; m.nq()];
    for (label, q) in configs {
        let mut law = parse::controller(&f, &m, 1e-3, name).expect("crossing law");
        let qp: Vec<f64> = m.passive_coordinates.iter().map(|&k| q[k] + 0.01).collect();
        let qdp = vec![0.02; m.np()];
        let qddp = vec![0.0; m.np()];
        let e = Estimate {
            q,
            qd: &qd,
            eta: &eta,
            eta_dot: &eta,
        };
        let r = Reference::new(&qp, &qdp, &qddp);
        assert!(!law.step(&m, &r, &e, 1e-3).invalid_input, "{name} {label}");
        c.bench_function(&format!("{name}/crossing_law_tick_{label}"), |b| {
            b.iter(|| law.step(&m, black_box(&r), black_box(&e), 1e-3))
        });
    }
}

/// A reference near `q` in the law's space: `q_p + 0.01` (passive) or the drone points
/// of `q` + 0.01 (the two-drone law's `q_x`), rates 0.02, no acceleration.
fn law_reference(m: &Model, q: &[f64], space: fpr_core::control::ReferenceSpace) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let v: Vec<f64> = match space {
        fpr_core::control::ReferenceSpace::Passive => m.passive_coordinates.iter().map(|&k| q[k] + 0.01).collect(),
        _ => {
            let mut d = Data::new(m);
            forward_kinematics(m, &mut d, q).unwrap();
            m.drones
                .iter()
                .flat_map(|dr| {
                    let p = fpr_core::kinematics::body_point(&d, dr.joint_body, &dr.joint_point);
                    m.force_axes.iter().map(move |&a| p[a] + 0.01).collect::<Vec<_>>()
                })
                .collect()
        }
    };
    let n = v.len();
    (v, vec![0.02; n], vec![0.0; n])
}

/// q3 with det D = 0 for legs q1 = q2 = 0.6 (bisection, as in tests/crossing.rs).
fn three_singular_q3(m: &Model, d: &mut Data) -> f64 {
    let mut det_at = |q3: f64| {
        forward_kinematics(m, d, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.6, 0.6, q3]).unwrap();
        platform_det_d(m, d).unwrap()
    };
    let (mut lo, mut hi) = (-1.0, -0.75);
    let f_lo = det_at(lo);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if det_at(mid) * f_lo > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

fn bench_robot(c: &mut Criterion, m: &Model, configs: &[(&str, Vec<f64>)]) {
    let (np, nq, nf) = (m.np(), m.nq(), m.n_force_rows());
    let p = CrossingParams::default();
    let eta = vec![0.0; 3 * m.n_spherical()];
    let qd = vec![0.0; nq];
    let qx_dot = vec![0.02; nf];
    let qp_d = vec![0.03; np];
    let nu_x = vec![0.1; nf];
    for (label, q) in configs {
        let mut d = Data::new(m);
        let mut ws = CrossingWorkspace::new(m).unwrap();
        let input = DroneCoordinateInput {
            q,
            qd: &qd,
            eta: &eta,
            eta_dot: &eta,
            qx_dot: &qx_dot,
            qp_dot_desired: &qp_d,
            nu_x: &nu_x,
        };
        drone_coordinate_step(m, &mut d, &mut ws, &p, &input).unwrap();
        let a = ws.analysis;
        if *label == "far" {
            // Reference under the same machine load: the step evaluates the model twice.
            c.bench_function(&format!("{}/decoupled_evaluate (reference)", m.name), |b| {
                b.iter(|| fpr_core::decoupled::evaluate(m, &mut d, black_box(q), &qd, &eta, &eta).unwrap())
            });
        }
        c.bench_function(
            &format!(
                "{}/crossing_step_{label} (1/κ = {:.1e}, blend {:.2})",
                m.name, a.inv_kappa, a.blend_kinematics
            ),
            |b| b.iter(|| drone_coordinate_step(m, &mut d, &mut ws, &p, black_box(&input)).unwrap()),
        );
        c.bench_function(
            &format!("{}/analyse_{label} (warm Jacobi SVD of J_p, blends, kernel)", m.name),
            |b| b.iter(|| ws.analyse(&p, black_box(&d)).unwrap()),
        );
    }
}

fn benches(c: &mut Criterion) {
    let two = robot("two_drones_sim");
    let q2 = |q2: f64| vec![0.0, 0.0, 1.5, 0.0, 0.0, std::f64::consts::FRAC_PI_2, q2, 0.0, 0.0, 0.0];
    bench_robot(
        c,
        &two,
        &[("far", q2(-0.6)), ("blend", q2(0.15)), ("singular", q2(0.0))],
    );
    // Drones level (φ1 = π, φ + q2 + q3 = 0) for the law's attitude loop.
    let q2l = |a: f64| {
        let mut q = q2(a);
        q[7] = -std::f64::consts::FRAC_PI_2 - a;
        q[8] = std::f64::consts::PI;
        q
    };
    bench_law(
        c,
        "two_drones_sim",
        &[("far", q2l(-0.6)), ("blend", q2l(0.15)), ("singular", q2l(0.0))],
    );
    let three = robot("three_drones");
    let mut d = Data::new(&three);
    let s = three_singular_q3(&three, &mut d);
    let q3 = |q3: f64| vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.6, 0.6, q3];
    bench_robot(
        c,
        &three,
        &[("far", q3(-1.3)), ("near", q3(s + 0.05)), ("singular", q3(s))],
    );
    bench_law(
        c,
        "three_drones",
        &[("far", q3(-1.3)), ("near", q3(s + 0.05)), ("singular", q3(s))],
    );
}

criterion_group! {
    name = crossing;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(2)).sample_size(30);
    targets = benches
}
criterion_main!(crossing);
