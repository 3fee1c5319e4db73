//! Butterworth filters against the analytic bilinear-transform response and their
//! derivative outputs against finite differences of their output.

use fpr_core::control::butterworth::{Butterworth, FilterError, FilterState, butterworth_polynomial};
use nalgebra::Complex;
use std::f64::consts::PI;

/// Steady-state gain and phase of the filter at `f` Hz, measured by least-squares
/// fitting of a sine over the last whole periods of a long run.
fn measured_response(filt: &Butterworth, f: f64) -> (f64, f64) {
    let dt = filt.dt();
    let mut s = FilterState::default();
    let n_settle = (20.0 / filt.cutoff_hz() / dt) as usize + (10.0 / f / dt) as usize;
    let period = (1.0 / f / dt).round() as usize;
    let n_fit = period * ((2.0 / f / dt) as usize / period).max(1);
    let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..n_settle + n_fit {
        let t = k as f64 * dt;
        let y = filt.step(&mut s, (2.0 * PI * f * t).sin()).value;
        if k >= n_settle {
            let (sn, cs) = (2.0 * PI * f * t).sin_cos();
            ss += sn * sn;
            sc += sn * cs;
            cc += cs * cs;
            ys += y * sn;
            yc += y * cs;
        }
    }
    let det = ss * cc - sc * sc;
    let a = (ys * cc - yc * sc) / det; // y ≈ a sin + b cos = g sin(ωt + φ)
    let b = (yc * ss - ys * sc) / det;
    ((a * a + b * b).sqrt(), b.atan2(a))
}

/// Bilinear-transform Butterworth evaluated from its analog poles (independent of
/// the state-space implementation).
fn analytic(order: usize, fc: f64, dt: f64, f: f64) -> Complex<f64> {
    let wa = 2.0 / dt * (PI * fc * dt).tan();
    let big_w = 2.0 / dt * (PI * f * dt).tan();
    let s = Complex::new(0.0, big_w);
    let mut h = Complex::new(1.0, 0.0);
    for k in 1..=order {
        let ang = PI * (2 * k + order - 1) as f64 / (2 * order) as f64;
        let p = Complex::new(ang.cos(), ang.sin()) * wa;
        h *= -p / (s - p);
    }
    h
}

#[test]
fn magnitude_and_phase_match_the_analytic_response() {
    let dt = 1e-3;
    for (order, fc) in [(1, 5.0), (2, 3.0), (3, 5.0), (4, 1.0), (3, 3.0), (6, 20.0), (8, 10.0)] {
        let filt = Butterworth::new(order, fc, dt).unwrap();
        for ratio in [0.2, 0.5, 1.0, 2.0, 4.0] {
            let f = fc * ratio;
            let (g, ph) = measured_response(&filt, f);
            let h = analytic(order, fc, dt, f);
            let closed = 1.0 / (1.0 + ((PI * f * dt).tan() / (PI * fc * dt).tan()).powi(2 * order as i32)).sqrt();
            assert!((h.norm() - closed).abs() < 1e-12, "pole product vs closed form");
            assert!(
                (g - closed).abs() < 2e-4,
                "N={order} fc={fc} f={f}: gain {g} vs {closed}"
            );
            let dphi = (ph - h.arg() + PI).rem_euclid(2.0 * PI) - PI;
            assert!(
                dphi.abs() < 2e-3 || closed < 1e-3,
                "N={order} fc={fc} f={f}: phase {ph} vs {}",
                h.arg()
            );
        }
        // −3 dB at the cut-off.
        let (g, _) = measured_response(&filt, fc);
        assert!((g - 0.5f64.sqrt()).abs() < 2e-4, "N={order}: {g}");
    }
}

#[test]
fn derivative_outputs_are_consistent_with_the_output() {
    let dt = 1e-3;
    for (order, fc) in [(2, 3.0), (3, 5.0), (4, 1.0), (5, 8.0)] {
        let filt = Butterworth::new(order, fc, dt).unwrap();
        let mut s = FilterState::default();
        let input = |t: f64| (1.3 * t).sin() + 0.5 * (7.0 * t).cos() + if t > 1.0 { 0.3 } else { 0.0 };
        let out: Vec<_> = (0..4000).map(|k| filt.step(&mut s, input(k as f64 * dt))).collect();
        let mut worst: f64 = 0.0;
        let amax = out.iter().map(|o| o.accel.abs()).fold(0.0, f64::max);
        let rmax = out.iter().map(|o| o.rate.abs()).fold(0.0, f64::max);
        for k in 1..out.len() - 1 {
            // Trapezoid identity of the Tustin states (exact up to rounding).
            let trap = (out[k + 1].value - out[k].value) / dt - 0.5 * (out[k].rate + out[k + 1].rate);
            assert!(trap.abs() < 1e-9 * (1.0 + out[k].rate.abs()), "N={order} k={k}: {trap}");
            if order >= 3 {
                let trap2 = (out[k + 1].rate - out[k].rate) / dt - 0.5 * (out[k].accel + out[k + 1].accel);
                assert!(
                    trap2.abs() < 1e-7 * (1.0 + out[k].accel.abs()),
                    "N={order} k={k}: {trap2}"
                );
            }
            // Central differences, O(dt²), away from the input step.
            if k > 5 && (k as f64 * dt - 1.0).abs() > 0.02 {
                let cd = (out[k + 1].value - out[k - 1].value) / (2.0 * dt);
                worst = worst.max((cd - out[k].rate).abs());
                let cd2 = (out[k + 1].rate - out[k - 1].rate) / (2.0 * dt);
                assert!(
                    (cd2 - out[k].accel).abs() < 1e-3 * amax,
                    "N={order} k={k}: {cd2} vs {}",
                    out[k].accel
                );
            }
        }
        assert!(
            worst < 1e-3 * rmax,
            "N={order}: central difference vs rate {worst} (max rate {rmax})"
        );
    }
}

#[test]
fn unit_dc_gain_and_no_start_transient() {
    let filt = Butterworth::new(3, 5.0, 1e-3).unwrap();
    let mut s = FilterState::default();
    let first = filt.step(&mut s, 2.5);
    assert_eq!((first.value, first.rate, first.accel), (2.5, 0.0, 0.0));
    for _ in 0..2000 {
        let o = filt.step(&mut s, 2.5);
        assert!((o.value - 2.5).abs() < 1e-12 && o.rate.abs() < 1e-10);
    }
    let mut y = 0.0;
    for _ in 0..3000 {
        y = filt.step(&mut s, -1.0).value;
    }
    assert!((y + 1.0).abs() < 1e-9);
    s.reset();
    assert_eq!(filt.step(&mut s, 4.0).value, 4.0);
}

#[test]
fn polynomial_and_refusals() {
    // Known normalised Butterworth polynomials.
    let p3 = butterworth_polynomial(3);
    assert!((p3[0] - 1.0).abs() < 1e-14 && (p3[1] - 2.0).abs() < 1e-14 && (p3[2] - 2.0).abs() < 1e-14 && p3[3] == 1.0);
    let p4 = butterworth_polynomial(4);
    assert!((p4[1] - 2.613_125_929_752_753).abs() < 1e-12 && (p4[2] - 3.414_213_562_373_095).abs() < 1e-12);
    assert_eq!(Butterworth::new(0, 5.0, 1e-3), Err(FilterError::Order(0)));
    assert_eq!(Butterworth::new(9, 5.0, 1e-3), Err(FilterError::Order(9)));
    assert_eq!(Butterworth::new(3, 500.0, 1e-3), Err(FilterError::Cutoff(500.0)));
    assert_eq!(Butterworth::new(3, -1.0, 1e-3), Err(FilterError::Cutoff(-1.0)));
    assert!(matches!(Butterworth::new(3, 5.0, 0.0), Err(FilterError::SampleTime(_))));
    assert!(matches!(
        Butterworth::new(3, f64::NAN, 1e-3),
        Err(FilterError::Cutoff(_))
    ));
}

/// `filtfilt_lanes` (the identification's zero-phase pass, interleaved and specialised
/// per order) gives bitwise the values of `step` run forward, then backward from rest,
/// for every order, one or four channels, and lengths 0, 1, 2 and long.
#[test]
fn filtfilt_lanes_is_bitwise_step_forward_then_backward() {
    let reference = |filt: &Butterworth, x: &[f64]| -> Vec<f64> {
        let mut y = x.to_vec();
        let mut s = FilterState::default();
        for v in y.iter_mut() {
            *v = filt.step(&mut s, *v).value;
        }
        let mut s = FilterState::default();
        for v in y.iter_mut().rev() {
            *v = filt.step(&mut s, *v).value;
        }
        y
    };
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for order in 1..=fpr_core::control::butterworth::MAX_ORDER {
        let filt = Butterworth::new(order, 7.0, 1e-3).unwrap();
        for len in [0, 1, 2, 500] {
            let cols: Vec<Vec<f64>> = (0..4).map(|_| (0..len).map(|_| rnd()).collect()).collect();
            let want: Vec<Vec<f64>> = cols.iter().map(|c| reference(&filt, c)).collect();
            let mut one = cols[0].clone();
            assert!(filt.filtfilt_lanes(&mut [&mut one[..]]));
            assert_eq!(
                one.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                want[0].iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "order {order}, len {len}, one lane"
            );
            let mut four = cols.clone();
            let [a, b, c, d] = &mut four[..] else { panic!() };
            assert!(filt.filtfilt_lanes(&mut [&mut a[..], &mut b[..], &mut c[..], &mut d[..]]));
            for (k, (got, w)) in four.iter().zip(&want).enumerate() {
                assert!(
                    got.iter().zip(w).all(|(g, w)| g.to_bits() == w.to_bits()),
                    "order {order}, len {len}, lane {k}"
                );
            }
        }
    }
    // Unequal lengths: refused, untouched.
    let filt = Butterworth::new(4, 7.0, 1e-3).unwrap();
    let (mut a, mut b) = (vec![1.0; 5], vec![1.0; 6]);
    assert!(!filt.filtfilt_lanes(&mut [&mut a[..], &mut b[..]]));
    assert_eq!(a, vec![1.0; 5]);
}
