//! Tests of the §4.2 estimators (TLS, OLS, WTLS, essential parameters) and of the
//! parallel decimation against closed forms, Monte Carlo runs and synthetic flights.

use fpr_core::control::butterworth::Butterworth;
use fpr_core::identification::decimation::{DecimationError, decimate};
use fpr_core::identification::drone::{DroneSample, drone_system};
use fpr_core::identification::estimation::{
    EstimationError, Method, block_residuals, essential_parameters, essential_parameters_held, ols, tls, wtls,
};
use fpr_core::identification::rng::SplitMix64;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

fn gaussian_matrix(rng: &mut SplitMix64, r: usize, c: usize, s: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| s * rng.normal())
}

#[test]
fn tls_of_one_parameter_is_the_closed_form() {
    // min Σ (b − x a)² / (1 + x²): x = (S_bb − S_aa + √((S_bb − S_aa)² + 4 S_ab²)) / (2 S_ab).
    let mut rng = SplitMix64::new(5);
    let r = 300;
    let a0: Vec<f64> = (0..r).map(|_| rng.normal()).collect();
    let a = DMatrix::from_fn(r, 1, |i, _| a0[i] + 0.1 * rng.normal());
    let b = DVector::from_fn(r, |i, _| 2.0 * a0[i] + 0.1 * rng.normal());
    let (saa, sbb, sab) = (a.column(0).norm_squared(), b.norm_squared(), a.column(0).dot(&b));
    let x = (sbb - saa + ((sbb - saa).powi(2) + 4.0 * sab * sab).sqrt()) / (2.0 * sab);
    let est = tls(&a, &b).unwrap();
    println!("TLS 1 parameter: {} vs closed form {x}", est.x[0]);
    assert!((est.x[0] - x).abs() < 1e-12 * x.abs());
    // Exact data: recovered to rounding, zero σ.
    let b0 = DVector::from_fn(r, |i, _| 2.0 * a0[i]);
    let a0m = DMatrix::from_column_slice(r, 1, &a0);
    let est = tls(&a0m, &b0).unwrap();
    assert!((est.x[0] - 2.0).abs() < 1e-12 && est.sigma[0] < 1e-10);
}

/// Empirical standard deviation of each component over `xs`.
fn empirical(xs: &[DVector<f64>]) -> (DVector<f64>, DVector<f64>) {
    let n = xs.len() as f64;
    let mean = xs.iter().fold(DVector::zeros(xs[0].len()), |m, x| m + x) / n;
    let var = xs
        .iter()
        .fold(DVector::zeros(xs[0].len()), |v, x| v + (x - &mean).map(|e| e * e))
        / (n - 1.0);
    (mean, var.map(f64::sqrt))
}

#[test]
fn tls_and_ols_standard_deviations_are_honest_by_monte_carlo() {
    let (r, n, sigma, trials) = (400, 3, 0.05, 400);
    let mut rng = SplitMix64::new(17);
    let a0 = gaussian_matrix(&mut rng, r, n, 1.0);
    let x_true = DVector::from_row_slice(&[1.5, -0.7, 0.3]);
    let b0 = &a0 * &x_true;
    let (mut t_x, mut t_s, mut o_x, mut o_s) = (vec![], vec![], vec![], vec![]);
    for _ in 0..trials {
        // TLS: i.i.d. errors on every entry of [A b] (the model of E4.19).
        let a = &a0 + gaussian_matrix(&mut rng, r, n, sigma);
        let b = &b0 + gaussian_matrix(&mut rng, r, 1, sigma).column(0);
        let e = tls(&a, &b).unwrap();
        t_x.push(e.x);
        t_s.push(e.sigma);
        // OLS: errors on b only.
        let e = ols(&a0, &b).unwrap();
        o_x.push(e.x);
        o_s.push(e.sigma);
    }
    for (name, xs, ss) in [("TLS", &t_x, &t_s), ("OLS", &o_x, &o_s)] {
        let (mean, emp) = empirical(xs);
        let reported = ss.iter().fold(DVector::zeros(n), |m, s| m + s) / trials as f64;
        for j in 0..n {
            let ratio = reported[j] / emp[j];
            println!(
                "{name} x{j}: truth {:.4}, mean {:.5}, empirical σ {:.3e}, reported σ {:.3e} (ratio {ratio:.3})",
                x_true[j], mean[j], emp[j], reported[j]
            );
            assert!((0.8..1.2).contains(&ratio), "{name} x{j}: ratio {ratio}");
            assert!((mean[j] - x_true[j]).abs() < 4.0 * emp[j] / (trials as f64).sqrt() + 0.1 * emp[j]);
        }
    }
}

/// A parameter the data barely excite on its own but whose column leans on a kept one
/// (`a₃ = 0.3 a₀ + small`): dropped to zero (the thesis's rule) its effect `0.3 x₃` goes
/// into `x₀`; held at its true value the kept estimates are unbiased, and equal TLS on
/// the kept columns with `b − a₃ x₃` computed here.
#[test]
fn essential_parameters_held_at_prior_values_do_not_bias_the_kept_ones() {
    let (r, sigma) = (600, 0.01);
    let mut rng = SplitMix64::new(31);
    let mut a0 = gaussian_matrix(&mut rng, r, 4, 1.0);
    let lean = a0.column(0) * 0.3 + gaussian_matrix(&mut rng, r, 1, 0.01).column(0);
    a0.set_column(3, &lean);
    let x_true = DVector::from_row_slice(&[1.0, -2.0, 0.5, 2.0]);
    let b = &a0 * &x_true + gaussian_matrix(&mut rng, r, 1, sigma).column(0);
    let a = &a0 + gaussian_matrix(&mut rng, r, 4, sigma);
    let zero = essential_parameters(&a, &b, 20.0, Method::Tls).unwrap();
    let held_values = DVector::from_row_slice(&[0.0, 0.0, 0.0, 2.0]);
    let held = essential_parameters_held(&a, &b, 20.0, Method::Tls, Some(&held_values)).unwrap();
    println!(
        "dropped: x0 = {:.4} (σ {:.1e}); held: x0 = {:.4}; removed {:?}",
        zero.estimate.x[0], zero.estimate.sigma[0], held.estimate.x[0], held.removed
    );
    assert_eq!(zero.kept, vec![0, 1, 2]);
    assert_eq!(held.kept, vec![0, 1, 2]);
    // Dropped: x0 ≈ 1 + 0.3·2, far outside its σ.
    assert!((zero.estimate.x[0] - 1.6).abs() < 0.05, "{}", zero.estimate.x[0]);
    // Held: every kept estimate within 4σ of the truth.
    for (i, &c) in held.kept.iter().enumerate() {
        assert!((held.estimate.x[i] - x_true[c]).abs() < 4.0 * held.estimate.sigma[i]);
    }
    // The same as TLS on the kept columns with the held column moved to b by hand.
    let kept = a.columns(0, 3).into_owned();
    let b_known = &b - a.column(3) * 2.0;
    let direct = tls(&kept, &b_known).unwrap();
    for i in 0..3 {
        assert!((held.estimate.x[i] - direct.x[i]).abs() <= 1e-12 * direct.x[i].abs());
        assert!((held.estimate.sigma[i] - direct.sigma[i]).abs() <= 1e-9 * direct.sigma[i]);
    }
    // `None` is the thesis's rule exactly.
    assert_eq!(
        essential_parameters_held(&a, &b, 20.0, Method::Tls, None).unwrap(),
        zero
    );
    // Bad held values.
    let short = DVector::from_row_slice(&[0.0, 2.0]);
    assert_eq!(
        essential_parameters_held(&a, &b, 20.0, Method::Tls, Some(&short)).unwrap_err(),
        EstimationError::Dimension { rows: 4, got: 2 }
    );
    let nan = DVector::from_row_slice(&[0.0, f64::NAN, 0.0, 2.0]);
    let e = essential_parameters_held(&a, &b, 20.0, Method::Tls, Some(&nan)).unwrap_err();
    assert_eq!(e, EstimationError::HeldValue { col: 1 });
    assert!(e.to_string().contains("column 1"), "{e}");
}

#[test]
fn essential_parameters_drop_the_unexcited_columns() {
    let (r, sigma) = (600, 0.02);
    let mut rng = SplitMix64::new(23);
    let mut a0 = gaussian_matrix(&mut rng, r, 5, 1.0);
    a0.column_mut(3).scale_mut(1e-3); // barely excited
    a0.column_mut(4).fill(0.0); // not excited at all
    let x_true = DVector::from_row_slice(&[1.0, -2.0, 0.5, 0.8, 0.4]);
    let b = &a0 * &x_true + gaussian_matrix(&mut rng, r, 1, sigma).column(0);
    let mut a = &a0 + gaussian_matrix(&mut rng, r, 5, sigma);
    a.column_mut(4).fill(0.0);
    // Plain TLS refuses the zero column.
    assert_eq!(tls(&a, &b).unwrap_err(), EstimationError::ZeroColumn { col: 4 });
    for method in [Method::Tls, Method::Ols] {
        let e = essential_parameters(&a, &b, 20.0, method).unwrap();
        println!(
            "{method:?}: kept {:?}, removed {:?}, %σ {:.3}",
            e.kept, e.removed, e.estimate.sigma_pct
        );
        assert_eq!(e.kept, vec![0, 1, 2]);
        assert_eq!(e.removed[0], (4, f64::INFINITY));
        assert_eq!(e.removed[1].0, 3);
        for (i, &c) in e.kept.iter().enumerate() {
            assert!((e.estimate.x[i] - x_true[c]).abs() < 4.0 * e.estimate.sigma[i] + 1e-3);
        }
    }
    assert_eq!(
        essential_parameters(&a, &b, 1.0, Method::Tls).unwrap_err(),
        EstimationError::Ratio(1.0)
    );
}

#[test]
fn wtls_estimates_each_block_noise_and_beats_tls() {
    let (ri, n, trials) = (300, 3, 100);
    let sig = [0.01, 0.3];
    let mut rng = SplitMix64::new(31);
    let a0 = gaussian_matrix(&mut rng, 2 * ri, n, 1.0);
    let x_true = DVector::from_row_slice(&[0.9, -1.1, 0.4]);
    let b0 = &a0 * &x_true;
    let blocks: Vec<usize> = (0..2 * ri).map(|i| i / ri).collect();
    let (mut mse_w, mut mse_t) = (0.0, 0.0);
    let mut block_sigma = [0.0; 2];
    for _ in 0..trials {
        let mut a = a0.clone();
        let mut b = b0.clone();
        for i in 0..2 * ri {
            let s = sig[blocks[i]];
            for c in 0..n {
                a[(i, c)] += s * rng.normal();
            }
            b[i] += s * rng.normal();
        }
        let w = wtls(&a, &b, &blocks).unwrap();
        block_sigma[0] += w.block_sigma[0] / trials as f64;
        block_sigma[1] += w.block_sigma[1] / trials as f64;
        mse_w += (&w.estimate.x - &x_true).norm_squared();
        mse_t += (tls(&a, &b).unwrap().x - &x_true).norm_squared();
    }
    println!("WTLS block σ {block_sigma:?} (truth {sig:?}); MSE WTLS {mse_w:.3e} vs TLS {mse_t:.3e}");
    for k in 0..2 {
        assert!((block_sigma[k] / sig[k] - 1.0).abs() < 0.2);
    }
    assert!(mse_w < 0.5 * mse_t);
    assert_eq!(
        wtls(&a0, &b0, &blocks[1..]).unwrap_err(),
        EstimationError::Dimension { rows: 600, got: 599 }
    );
}

#[test]
fn estimators_refuse_bad_input() {
    let mut a = DMatrix::from_element(10, 2, 1.0);
    let b = DVector::from_element(10, 1.0);
    assert_eq!(
        tls(&a, &DVector::zeros(9)).unwrap_err(),
        EstimationError::Dimension { rows: 10, got: 9 }
    );
    a[(4, 1)] = f64::NAN;
    assert_eq!(
        tls(&a, &b).unwrap_err(),
        EstimationError::NonFinite { row: 4, col: Some(1) }
    );
    let small = DMatrix::from_element(3, 2, 1.0);
    assert!(matches!(
        tls(&small, &DVector::zeros(3)),
        Err(EstimationError::TooFewRows { .. })
    ));
    let blocks = [0, 0, 0, 1, 1, 1, 1, 1, 1, 1];
    let mut rng = SplitMix64::new(2);
    let a = gaussian_matrix(&mut rng, 10, 2, 1.0);
    assert_eq!(
        wtls(&a, &b, &blocks).unwrap_err(),
        EstimationError::BlockTooSmall { block: 0, rows: 3 }
    );
}

/// A synthetic flight of one quadrotor, by the Newton–Euler equations at the centre of
/// mass (independent of the regressor): random rotor speeds around hover and random
/// angular velocities; the specific force at `O_d` and `ω̇` follow.
fn synthetic_drone(
    rng: &mut SplitMix64,
    rotors: &fpr_core::model::Rotors,
    m: f64,
    c: &Vector3<f64>,
    ig: &Matrix3<f64>,
    n: usize,
    omega_scale: f64,
) -> Vec<DroneSample> {
    let (kt, kd) = (rotors.params.k_t, rotors.params.k_d);
    let hover = m * 9.81 / (4.0 * kt);
    (0..n)
        .map(|_| {
            let omega_sq = [0; 4].map(|_: i32| hover * (1.0 + 0.3 * rng.symmetric(1.0)));
            let w = rng.vector3(omega_scale);
            let mut f = Vector3::zeros();
            let mut mo = Vector3::zeros();
            for j in 0..4 {
                let fj = Vector3::new(0.0, 0.0, kt * omega_sq[j]);
                f += fj;
                mo += rotors.positions[j].cross(&fj)
                    - Vector3::new(0.0, 0.0, kd * rotors.params.spin[j] as f64 * omega_sq[j]);
            }
            // At G: m (a_G − g) = f, I_G ω̇ + ω × I_G ω = n_G = n_O − OG × f.
            let a_g = f / m;
            let dw = ig.try_inverse().unwrap() * (mo - c.cross(&f) - w.cross(&(ig * w)));
            let a_o = a_g - dw.cross(c) - w.cross(&w.cross(c));
            DroneSample {
                specific_force: a_o,
                omega: w,
                omega_dot: dw,
                omega_sq,
            }
        })
        .collect()
}

#[test]
fn drone_tls_recovers_synthetic_parameters() {
    let model = fpr_core::parse::load(format!(
        "{}/../../robots/two_drones_prototype.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .0;
    let rotors = &model.drones[0].rotors;
    let m = 1.6758; // drone 1's reference mass (§4.2.5)
    let c = Vector3::new(0.006, 0.013, -0.09);
    let ig = Matrix3::new(0.020, 1e-4, -2e-4, 1e-4, 0.018, 3e-4, -2e-4, 3e-4, 0.030);
    let io = ig + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
    let truth = [
        rotors.params.k_t,
        rotors.params.k_d,
        m * c[0],
        m * c[1],
        m * c[2],
        io[(0, 0)],
        io[(1, 1)],
        io[(2, 2)],
        io[(0, 1)],
        io[(0, 2)],
        io[(1, 2)],
    ];
    let mut rng = SplitMix64::new(8);
    let mut samples = synthetic_drone(&mut rng, rotors, m, &c, &ig, 3000, 2.0);
    // Measurement noise on the motion (accelerometer 0.05 m/s², gyro 0.01 rad/s,
    // angular acceleration 0.2 rad/s²).
    for s in &mut samples {
        s.specific_force += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.05;
        s.omega += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01;
        s.omega_dot += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.2;
    }
    let sys = drone_system(rotors, m, &samples).unwrap();
    let e = tls(&sys.a, &sys.b).unwrap();
    let names = fpr_core::identification::drone::DRONE_PARAMETERS;
    for j in 0..11 {
        let dev = (e.x[j] - truth[j]) / e.sigma[j];
        println!(
            "{:>4}: truth {:+.4e}, TLS {:+.4e}, σ {:.2e} ({:.2} %), error {dev:+.2} σ",
            names[j], truth[j], e.x[j], e.sigma[j], e.sigma_pct[j]
        );
        assert!(dev.abs() < 5.0, "{}: {dev} σ", names[j]);
    }
    assert!((e.x[0] / truth[0] - 1.0).abs() < 5e-3, "k_t within 0.5 %");
    for j in 2..7 {
        assert!((e.x[j] / truth[j] - 1.0).abs() < 0.05, "{} within 5 %", names[j]);
    }
    let w = wtls(&sys.a, &sys.b, &sys.blocks).unwrap();
    println!("WTLS block σ {:?}", w.block_sigma);
    // Residual table (T4.1 layout): the residual of each direction is the injected noise
    // seen through the model, e.g. F_z: m·0.05 m/s² plus the first-moment terms.
    let res = block_residuals(&sys.a, &sys.b, &e.x, &sys.blocks, &[0, 1]).unwrap();
    for (d, r) in fpr_core::identification::drone::DIRECTIONS.iter().zip(&res) {
        println!(
            "  {d}: residual {:.3}, effort {:.3}, relative {:.2} %",
            r.rms, r.effort_rms, r.relative_pct
        );
    }
    // Independent: the F_z row residual recomputed from the samples.
    let fz: f64 = samples
        .iter()
        .map(|s| {
            let thrust = e.x[0] * s.omega_sq.iter().sum::<f64>();
            let (ms, w, dw) = (Vector3::new(e.x[2], e.x[3], e.x[4]), s.omega, s.omega_dot);
            let f = s.specific_force * m + dw.cross(&ms) + w.cross(&w.cross(&ms));
            (f[2] - thrust).powi(2)
        })
        .sum::<f64>();
    let fz = (fz / samples.len() as f64).sqrt();
    assert!((res[2].rms - fz).abs() < 1e-9 * fz, "{} vs {fz}", res[2].rms);
    assert!(res[0].relative_pct.is_infinite() && res[2].relative_pct < 2.0);
    assert!((w.estimate.x[0] / truth[0] - 1.0).abs() < 5e-3);
}

#[test]
fn decimation_keeps_linear_relations_and_has_zero_phase() {
    let dt = 1e-3;
    let r = 5000;
    let filter = Butterworth::new(4, 20.0, dt).unwrap();
    let mut rng = SplitMix64::new(4);
    let mut m = DMatrix::zeros(r, 4);
    for c in 0..3 {
        let (f1, f2, p) = (1.0 + 5.0 * rng.uniform(), 30.0 + 50.0 * rng.uniform(), rng.uniform());
        for i in 0..r {
            let t = i as f64 * dt;
            m[(i, c)] = (std::f64::consts::TAU * f1 * t + p).sin()
                + 0.3 * (std::f64::consts::TAU * f2 * t).sin()
                + 0.05 * rng.normal();
        }
    }
    let x = [0.7, -1.3, 2.1];
    for i in 0..r {
        m[(i, 3)] = x[0] * m[(i, 0)] + x[1] * m[(i, 1)] + x[2] * m[(i, 2)];
    }
    let d = decimate(&m, &filter, 10).unwrap();
    assert_eq!(d.nrows(), 500);
    let mut worst: f64 = 0.0;
    for i in 0..d.nrows() {
        let lhs = x[0] * d[(i, 0)] + x[1] * d[(i, 1)] + x[2] * d[(i, 2)];
        worst = worst.max((lhs - d[(i, 3)]).abs());
    }
    assert!(worst < 1e-12, "{worst:e}");
    // Zero phase: a 2 Hz sine passes unchanged (no lag), a 150 Hz one is removed.
    let mut s = DMatrix::zeros(r, 2);
    for i in 0..r {
        let t = i as f64 * dt;
        s[(i, 0)] = (std::f64::consts::TAU * 2.0 * t).sin();
        s[(i, 1)] = (std::f64::consts::TAU * 150.0 * t).sin();
    }
    let d = decimate(&s, &filter, 1).unwrap();
    let (mut e_low, mut e_high): (f64, f64) = (0.0, 0.0);
    for i in 1000..4000 {
        e_low = e_low.max((d[(i, 0)] - s[(i, 0)]).abs());
        e_high = e_high.max(d[(i, 1)].abs());
    }
    println!("filtfilt: 2 Hz max deviation {e_low:.1e}, 150 Hz residual amplitude {e_high:.1e}");
    assert!(e_low < 1e-3 && e_high < 1e-5);
    assert_eq!(
        decimate(&m, &filter, 50).unwrap_err(),
        DecimationError::Aliasing {
            cutoff_hz: 20.0,
            nyquist_hz: 10.0
        }
    );
    assert_eq!(decimate(&m, &filter, 0).unwrap_err(), DecimationError::Factor);
    m[(7, 2)] = f64::NAN;
    assert_eq!(
        decimate(&m, &filter, 5).unwrap_err(),
        DecimationError::NonFinite { row: 7, col: 2 }
    );
}

/// E4.25: a symmetric drone (`MX = MY = 0`, `XX = YY`, no products) flown near hover
/// (small angular velocities): `ZZ` and `k_d` enter only through `ZZ ω̇_z = k_d Σ ∓ω_i²`,
/// so the known mass does not fix them; the essential-parameter iteration must drop
/// them first.
#[test]
fn e4_25_zz_and_kd_are_not_identifiable_near_hover() {
    let model = fpr_core::parse::load(format!(
        "{}/../../robots/two_drones_prototype.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .0;
    let rotors = &model.drones[0].rotors;
    let m = 1.6758;
    let c = Vector3::new(0.0, 0.0, -0.09);
    let ig = Matrix3::from_diagonal(&Vector3::new(0.02, 0.02, 0.03));
    let mut rng = SplitMix64::new(12);
    // Near hover: angular velocities of a few degrees per second.
    let mut samples = synthetic_drone(&mut rng, rotors, m, &c, &ig, 3000, 0.05);
    for s in &mut samples {
        s.specific_force += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.05;
        s.omega_dot += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.2;
    }
    let sys = drone_system(rotors, m, &samples).unwrap();
    let e = essential_parameters(&sys.a, &sys.b, 20.0, Method::Tls).unwrap();
    let names = fpr_core::identification::drone::DRONE_PARAMETERS;
    let kept: Vec<&str> = e.kept.iter().map(|&c| names[c]).collect();
    let removed: Vec<(&str, f64)> = e.removed.iter().map(|&(c, p)| (names[c], p)).collect();
    println!("near hover: essential {kept:?}; removed (with %σ) {removed:?}");
    // The first two removed are ZZ and k_d, with huge relative deviations (E4.25).
    let first: Vec<&str> = removed[..2].iter().map(|r| r.0).collect();
    assert!(first.contains(&"ZZ") && first.contains(&"k_d"), "{first:?}");
    assert!(removed[..2].iter().all(|r| r.1 > 1e3));
    assert!(kept.contains(&"k_t") && kept.contains(&"MZ"));
    // XX and YY are well determined (%σ < 2 %) wherever the ratio criterion stops:
    // the criterion compares them with k_t's tiny %σ and may drop them (r_σ = 20).
    for p in ["XX", "YY"] {
        if let Some(r) = removed.iter().find(|r| r.0 == p) {
            assert!(r.1 < 2.0, "{p}: {}", r.1);
        }
    }
}

/// A flat drone (`I₃ = I₁ + I₂` at G, on the boundary of the LMI, as a real quadrotor nearly is — the case where T4.5 went
/// wrong) and short noisy logs: the plain estimate is often non-physical; the
/// consistent one never is, and fits the data almost as well.
#[test]
fn consistent_estimate_is_physical_and_fits_as_well() {
    use fpr_core::identification::consistent::{ConsistentSettings, consistent_ls};
    use fpr_core::identification::drone::drone_body_map;
    use fpr_core::identification::rigid_body::consistency_margin;
    let model = fpr_core::parse::load(format!(
        "{}/../../robots/two_drones_prototype.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .0;
    let rotors = &model.drones[0].rotors;
    let m = 1.6758;
    let c = Vector3::new(0.006, 0.013, -0.09);
    let ig = Matrix3::from_diagonal(&Vector3::new(0.020, 0.018, 0.038)); // planar: I₃ = I₁ + I₂
    let map = drone_body_map(m);
    let (mut nonphysical, mut worst_ratio, mut max_iter) = (0, 0.0f64, 0);
    for seed in 0..100 {
        let mut rng = SplitMix64::new(1000 + seed);
        let mut samples = synthetic_drone(&mut rng, rotors, m, &c, &ig, 40, 2.0);
        for s in &mut samples {
            s.specific_force += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5;
        }
        let sys = drone_system(rotors, m, &samples).unwrap();
        let plain = ols(&sys.a, &sys.b).unwrap();
        let margin = consistency_margin(&map.parameters(&plain.x));
        let cons = consistent_ls(
            &sys.a,
            &sys.b,
            std::slice::from_ref(&map),
            &ConsistentSettings::default(),
        )
        .unwrap();
        // The LMI holds (to the solver tolerance, 1e-9 relative) on every seed.
        let size = fpr_core::identification::rigid_body::pseudo_inertia(&map.parameters(&cons.x))
            .abs()
            .max();
        assert!(cons.margins[0] > -1e-8 * size, "seed {seed}: {}", cons.margins[0]);
        max_iter = max_iter.max(cons.iterations);
        // Never a better fit than the unconstrained optimum, and close to it.
        assert!(cons.residual_norm >= plain.residual_norm * (1.0 - 1e-9));
        if margin < 0.0 {
            nonphysical += 1;
            worst_ratio = worst_ratio.max(cons.residual_norm / plain.residual_norm);
        } else {
            // Physical already: the constraint is inactive, same answer.
            assert!((cons.residual_norm / plain.residual_norm - 1.0).abs() < 1e-6);
        }
    }
    println!(
        "consistent LS: {nonphysical}/100 plain (OLS) estimates non-physical; residual ratio at worst {worst_ratio:.5}; ADMM iterations at most {max_iter}"
    );
    assert!(nonphysical > 0, "the test needs non-physical plain estimates");
    assert!(worst_ratio < 1.1);
}

/// Issue 12 §2 acceptance: short noisy logs of the flat drone (`I₃ = I₁ + I₂` at G, the
/// LMI's boundary, where T4.5 went wrong) with the mass known. TLS, the thesis's
/// estimator, often returns a non-physical set; the consistent estimate, by two
/// independent solvers (ADMM, `no_std`; clarabel's interior point on the LMI's
/// supporting half-spaces), is physical on every one of 100 seeds, the two agree, and
/// where TLS is non-physical the consistent residual is within 10 % of TLS's.
#[test]
fn consistent_estimate_by_admm_and_clarabel_agree_and_beat_nonphysical_tls() {
    use fpr_core::identification::consistent::{ConsistentSettings, consistent_ls};
    use fpr_core::identification::consistent_clarabel::consistent_ls_clarabel;
    use fpr_core::identification::drone::drone_body_map;
    use fpr_core::identification::rigid_body::{consistency_margin, pseudo_inertia};
    let model = fpr_core::parse::load(format!(
        "{}/../../robots/two_drones_prototype.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .0;
    let rotors = &model.drones[0].rotors;
    let m = 1.6758;
    let c = Vector3::new(0.006, 0.013, -0.09);
    let ig = Matrix3::from_diagonal(&Vector3::new(0.020, 0.018, 0.038)); // planar: I₃ = I₁ + I₂
    let map = drone_body_map(m);
    let settings = ConsistentSettings::default();
    let (mut nonphysical, mut worst_ratio, mut worst_agree, mut worst_res) = (0, 0.0f64, 0.0f64, 0.0f64);
    let (mut t_admm, mut t_cl, mut max_rounds) = (0.0, 0.0, 0);
    for seed in 0..100 {
        let mut rng = SplitMix64::new(5000 + seed);
        let mut samples = synthetic_drone(&mut rng, rotors, m, &c, &ig, 40, 2.0);
        for s in &mut samples {
            s.specific_force += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5;
            s.omega_dot += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5;
        }
        let sys = drone_system(rotors, m, &samples).unwrap();
        let plain = tls(&sys.a, &sys.b).unwrap();
        let margin = consistency_margin(&map.parameters(&plain.x));
        let t = std::time::Instant::now();
        let admm = consistent_ls(&sys.a, &sys.b, std::slice::from_ref(&map), &settings).unwrap();
        t_admm += t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let cl = consistent_ls_clarabel(&sys.a, &sys.b, std::slice::from_ref(&map), &settings).unwrap();
        t_cl += t.elapsed().as_secs_f64();
        max_rounds = max_rounds.max(cl.iterations);
        for (what, e) in [("ADMM", &admm), ("clarabel", &cl)] {
            // The LMI, recomputed here from the estimate (eigenvalues of J).
            let j = pseudo_inertia(&map.parameters(&e.x));
            let lmin = j.symmetric_eigen().eigenvalues.min();
            assert!(lmin > -1e-7 * j.abs().max(), "seed {seed}, {what}: λ_min(J) = {lmin:e}");
        }
        // The two solvers agree: same residual, same parameters (each relative to its
        // column's scale, ‖A_j‖ x_j, so k_t and the inertias weigh alike).
        worst_res = worst_res.max((admm.residual_norm / cl.residual_norm - 1.0).abs());
        let dev = (0..11)
            .map(|j| sys.a.column(j).norm() * (admm.x[j] - cl.x[j]))
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt()
            / sys.b.norm();
        worst_agree = worst_agree.max(dev);
        if margin < 0.0 {
            nonphysical += 1;
            worst_ratio = worst_ratio.max(cl.residual_norm / plain.residual_norm);
        }
    }
    println!(
        "100 seeds: TLS non-physical on {nonphysical}; consistent/TLS residual at worst {worst_ratio:.4}; \
         ADMM vs clarabel: residual {worst_res:.1e}, parameters {worst_agree:.1e} (relative); \
         time per solve ADMM {:.2} ms, clarabel {:.2} ms ({max_rounds} cutting-plane rounds at most)",
        t_admm * 10.0,
        t_cl * 10.0
    );
    assert!(
        nonphysical >= 10,
        "the test needs non-physical TLS estimates ({nonphysical})"
    );
    assert!(worst_ratio < 1.1, "{worst_ratio}");
    // Agreement at the solvers' tolerances (ADMM 1e-9 on its residuals, clarabel's
    // interior point stops a little inside the cone).
    assert!(worst_res < 1e-7 && worst_agree < 1e-5, "{worst_res:e} {worst_agree:e}");
}
