//! Assembly-mode tracking of the two-drone estimator through the singularity `q_2 = 0`
//! (issue 13; `fpr_core::estimation::assembly`): the drone estimates come from the
//! model's forward kinematics along an analytic motion of `q` (poses of the rotor frames,
//! their velocities by central differences in time — not the Jacobian the estimator
//! inverts), with or without noise at the motion-capture level of the experiment
//! (1 mm, 5 mrad per sample, `MocapParams::default`; ours for the rates, 0.01 m/s and
//! 0.01 rad/s, an EKF-level figure). The truth is the analytic `q`.

mod common;

use common::{Gauss, Rng, allocations, data, robot};
use fpr_core::estimation::assembly::HYSTERESIS;
use fpr_core::estimation::two_drone::{DroneEstimate, TwoDroneEstimator};
use fpr_core::estimation::{ContinuityParams, ModeTracking};
use fpr_core::full_model::rotor_frame;
use fpr_core::kinematics::forward_kinematics;
use fpr_core::two_drone::AssemblyMode;
use fpr_core::{Data, Model};
use nalgebra::{Matrix3, Rotation3, Vector3};

const DT: f64 = 1e-3;
const SIGMA_P: f64 = 1e-3;
const SIGMA_A: f64 = 5e-3;
const SIGMA_V: f64 = 0.01;
const SIGMA_W: f64 = 0.01;

/// `q(t)` of the robot (model order `[y x z ψ θ φ q2 q3 φ1 (q4)]`) with the given `q_2(t)`:
/// the other coordinates move slowly around an arbitrary configuration.
fn q_at(m: &Model, t: f64, q2: f64) -> Vec<f64> {
    let mut q = vec![
        0.2,
        0.1 + 0.05 * t.sin(),
        1.5,
        0.05,
        0.03,
        1.2 + 0.1 * (0.7 * t).sin(),
        q2,
        0.3 + 0.05 * t.sin(),
        0.1 * t.cos(),
    ];
    if m.nq() == 10 {
        q.push(0.02);
    }
    q
}

/// The two drones' estimates at `t` on the motion `q2(t)`, with noise if `g` is given.
fn drones(m: &Model, d: &mut Data, t: f64, q2: &dyn Fn(f64) -> f64, g: Option<&mut Gauss>) -> [DroneEstimate; 2] {
    let h = 1e-6;
    let mut pose = |tt: f64, i: usize| {
        forward_kinematics(m, d, &q_at(m, tt, q2(tt))).unwrap();
        rotor_frame(m, d, i).unwrap()
    };
    let mut out = [DroneEstimate {
        position: Vector3::zeros(),
        rotation: Matrix3::identity(),
        velocity: Vector3::zeros(),
        angular_velocity: Vector3::zeros(),
    }; 2];
    for (i, o) in out.iter_mut().enumerate() {
        let (rp, pp) = pose(t + h, i);
        let (rm, pm) = pose(t - h, i);
        let (r, p) = pose(t, i);
        let w = r.transpose() * (rp - rm) / (2.0 * h);
        *o = DroneEstimate {
            position: p,
            rotation: r,
            velocity: (pp - pm) / (2.0 * h),
            angular_velocity: Vector3::new(
                0.5 * (w[(2, 1)] - w[(1, 2)]),
                0.5 * (w[(0, 2)] - w[(2, 0)]),
                0.5 * (w[(1, 0)] - w[(0, 1)]),
            ),
        };
    }
    if let Some(g) = g {
        for o in &mut out {
            o.position += g.v(SIGMA_P);
            o.rotation *= Rotation3::from_scaled_axis(g.v(SIGMA_A)).into_inner();
            o.velocity += g.v(SIGMA_V);
            o.angular_velocity += g.v(SIGMA_W);
        }
    }
    out
}

/// One tick: `(t, q_true, q_continuity, q_fixed_positive, q_fixed_negative)`.
type Tick = (f64, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

/// One run of three estimators on the same samples: continuity tracking from `start`,
/// and both fixed modes.
struct Run {
    /// Truth and estimates per tick.
    ticks: Vec<Tick>,
    switches: u64,
    switch_ticks: Vec<usize>,
    zone: f64,
    allocs: u64,
    /// Continuity updates that failed on the geometry, and those solved at the fold.
    geometry_failures: u64,
    clamped: u64,
    /// The same for the fixed positive estimator.
    fixed_failures: u64,
    /// `q̂̇_2` of the continuity estimator per tick.
    qd2: Vec<f64>,
    /// `q̂̇_2` of the fixed positive estimator per tick (the plain least squares).
    qd2_fixed: Vec<f64>,
}

/// Which tracking rule [`run`] gives the tracking estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rule {
    Continuity,
    Inertia,
}

fn run(name: &str, q2: &dyn Fn(f64) -> f64, duration: f64, noise: Option<u64>, zone: Option<f64>) -> Run {
    run_with(Rule::Continuity, name, q2, duration, noise, zone)
}

fn run_with(
    rule: Rule,
    name: &str,
    q2: &dyn Fn(f64) -> f64,
    duration: f64,
    noise: Option<u64>,
    zone: Option<f64>,
) -> Run {
    let m = robot(name);
    let mut d = data(&m);
    let start = if q2(0.0) >= 0.0 {
        AssemblyMode::Positive
    } else {
        AssemblyMode::Negative
    };
    let mut cont = TwoDroneEstimator::new(&m, start).unwrap();
    let mut params = ContinuityParams::for_layout(cont.layout(), SIGMA_P, SIGMA_A);
    if let Some(z) = zone {
        params.zone = z;
    }
    cont.set_tracking(match rule {
        Rule::Continuity => ModeTracking::Continuity(params),
        Rule::Inertia => ModeTracking::Inertia(params),
    });
    let mut pos = TwoDroneEstimator::new(&m, AssemblyMode::Positive).unwrap();
    let mut neg = TwoDroneEstimator::new(&m, AssemblyMode::Negative).unwrap();
    let mut g = noise.map(|s| Gauss(Rng(s)));
    let n = (duration / DT).round() as usize;
    let mut ticks = Vec::with_capacity(n + 1);
    let mut switch_ticks = Vec::new();
    let mut allocs = 0;
    let (mut geometry_failures, mut fixed_failures) = (0, 0);
    let mut qd2 = Vec::with_capacity(n + 1);
    let mut qd2_fixed = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = k as f64 * DT;
        let [d1, d2] = drones(&m, &mut d, t, q2, g.as_mut());
        let before = cont.switches();
        let mut failed = false;
        allocs += allocations(|| {
            failed = matches!(
                cont.update_at(&m, t, &d1, &d2),
                Err(fpr_core::estimation::two_drone::TwoDroneEstimateError::Geometry(_))
            );
        });
        geometry_failures += u64::from(failed);
        qd2.push(cont.qd()[Q2]);
        if cont.switches() != before {
            switch_ticks.push(k);
        }
        fixed_failures += u64::from(matches!(
            pos.update(&m, &d1, &d2),
            Err(fpr_core::estimation::two_drone::TwoDroneEstimateError::Geometry(_))
        ));
        let _ = neg.update(&m, &d1, &d2);
        qd2_fixed.push(pos.qd()[Q2]);
        ticks.push((
            t,
            q_at(&m, t, q2(t)),
            cont.q().to_vec(),
            pos.q().to_vec(),
            neg.q().to_vec(),
        ));
    }
    Run {
        ticks,
        switches: cont.switches(),
        switch_ticks,
        zone: params.zone,
        allocs,
        geometry_failures,
        clamped: cont.clamped(),
        fixed_failures,
        qd2,
        qd2_fixed,
    }
}

const PHI: usize = 5;
const Q2: usize = 6;
const Q3: usize = 7;

/// Crossing from −0.5 to +0.5 rad (T5.2's ends), `q_2 = −0.5 cos(ωt)`, rate `0.5ω` at the crossing
/// (`t = π/(2ω)`): checks and figures.
fn crossing(name: &str, omega: f64, noise: Option<u64>) {
    let q2 = move |t: f64| -0.5 * (omega * t).cos();
    let duration = std::f64::consts::PI / omega;
    let r = run(name, &q2, duration, noise, None);
    let tc = 0.5 * duration;
    let out = HYSTERESIS * r.zone;
    // After the crossing, once the truth is out of the zone: the continuity estimate has
    // the true sign and follows q; the fixed (start) mode gives the mirrored q_2.
    let mut worst_after = 0.0f64;
    let mut wrong_sign = 0;
    let mut fixed_err_end = 0.0;
    for (t, qt, qc, _, qn) in &r.ticks {
        if *t > tc && qt[Q2] > out {
            if qc[Q2].signum() != qt[Q2].signum() {
                wrong_sign += 1;
            }
            worst_after = worst_after.max((qc[Q2] - qt[Q2]).abs());
            fixed_err_end = (qn[Q2] - qt[Q2]).abs();
        }
    }
    // The jump at the switch: |q(k) − q(k−1)| on φ, q_2, q_3, against the branch gap
    // (2|q_2| on each, module documentation) plus the tick's own change in the new mode.
    let k = *r.switch_ticks.first().expect("a switch");
    let (_, qt, qc, qp, _) = &r.ticks[k];
    let (_, _, qc0, _, _) = &r.ticks[k - 1];
    let (_, _, _, qp0, _) = &r.ticks[k - 1];
    let gap_half = qp[Q2].abs();
    let jump: Vec<f64> = [PHI, Q2, Q3].iter().map(|&i| (qc[i] - qc0[i]).abs()).collect();
    let own: Vec<f64> = [PHI, Q2, Q3].iter().map(|&i| (qp[i] - qp0[i]).abs()).collect();
    eprintln!(
        "{name}, {:.2} rad/s at the crossing, noise {}: zone {:.4} rad, {} switch(es) at {:.4} s \
         (truth crosses at {tc:.4} s, q2 {:+.4} then), jump |Δφ, Δq2, Δq3| = {:.4?} rad (branch half-gap {:.4}); \
         after: max |q̂2 − q2| {worst_after:.4} rad, wrong signs {wrong_sign}; fixed mode's error at the end {fixed_err_end:.3} rad; \
         geometry failures {} (fixed mode {}), solved at the fold {}; |Δq̇2| at the switch {:.3} rad/s \
         (largest tick-to-tick |Δq̇2| in the 50 ms before it: {:.3})",
        0.5 * omega,
        noise.is_some(),
        r.zone,
        r.switches,
        r.ticks[k].0,
        qt[Q2],
        jump,
        gap_half,
        r.geometry_failures,
        r.fixed_failures,
        r.clamped,
        (r.qd2[k] - r.qd2[k - 1]).abs(),
        (k.saturating_sub(50)..k)
            .map(|i| (r.qd2[i] - r.qd2[i.max(1) - 1]).abs())
            .fold(0.0, f64::max)
    );
    assert_eq!(r.allocs, 0, "update_at allocated");
    assert_eq!(
        r.geometry_failures, 0,
        "drones a noise beyond ℓ1 + ℓ2 are at the singularity"
    );
    assert_eq!(r.switches, 1, "one crossing, one switch");
    assert_eq!(wrong_sign, 0);
    assert!(gap_half <= out + 1e-12, "switched inside the zone: {gap_half} vs {out}");
    for (j, o) in jump.iter().zip(&own) {
        assert!(*j <= 2.0 * gap_half + o + 1e-9, "jump {j} > 2·{gap_half} + {o}");
        assert!(*j <= 2.0 * out + o + 1e-9, "jump beyond the derived bound 2·{out}");
    }
    // With noise: 4σ of |q2| at the zone's edge, σ_|q2| = σ_y/(2|q2|) with σ_y = 4 sin²(zone/2)/4
    // (the zone is 4σ of the fold measure y ≈ q2² wide): zone²/(2·1.5·zone)·… ≈ zone/3.
    let tol = if noise.is_some() { r.zone / 3.0 } else { 1e-9 };
    assert!(worst_after < tol, "q̂2 follows q2 after the crossing: {worst_after}");
    assert!(
        fixed_err_end > 0.95,
        "the fixed mode is the mirror image: {fixed_err_end}"
    );
}

#[test]
fn continuity_follows_a_slow_crossing_without_noise() {
    // The thesis's crossing rate (T5.1/T5.2: 0.26–0.43 rad/s).
    crossing("two_drones_sim", 0.6, None);
}

#[test]
fn continuity_follows_a_slow_crossing_with_mocap_noise() {
    for seed in [1, 2, 3] {
        crossing("two_drones_sim", 0.6, Some(seed));
    }
}

#[test]
fn continuity_follows_a_fast_crossing_with_mocap_noise() {
    // The crossing law's early snap (tests/crossing.rs of fpr-sim: 0.97–1.67 rad/s).
    for seed in [4, 5] {
        crossing("two_drones_sim", 3.0, Some(seed));
    }
    crossing("two_drones_nopivot", 3.0, Some(6));
    crossing("two_drones_prototype", 2.0, Some(7));
}

/// One-step continuity without the zone — at every tick the branch whose `q_2` is nearer
/// the prediction `q̂_2 + q̇_2 Δt` (`q̇_2 Δt` by the last difference) — sees the crossing
/// without noise but chatters with it: the measured `|q_2|` has a floor, both branches are
/// within the noise of the prediction there. This is why the zone and its rise test exist.
#[test]
fn one_step_continuity_is_lost_in_the_noise_floor() {
    let q2 = |t: f64| -0.5 * (0.6 * t).cos();
    let duration = std::f64::consts::PI / 0.6;
    let naive = |r: &Run| {
        let (mut prev, mut last, mut switches) = (r.ticks[0].4[Q2], r.ticks[0].4[Q2], 0);
        for (_, _, _, qp, qn) in &r.ticks[1..] {
            let pred = 2.0 * last - prev;
            let pick = if (qp[Q2] - pred).abs() < (qn[Q2] - pred).abs() {
                qp[Q2]
            } else {
                qn[Q2]
            };
            if pick.signum() != last.signum() && pick != 0.0 && last != 0.0 {
                switches += 1;
            }
            (prev, last) = (last, pick);
        }
        (switches, last)
    };
    let clean = run("two_drones_sim", &q2, duration, None, None);
    let noisy = run("two_drones_sim", &q2, duration, Some(1), None);
    let floor = noisy
        .ticks
        .iter()
        .filter(|(_, qt, ..)| qt[Q2].abs() < 1e-3)
        .map(|(.., qp, _)| qp[Q2].abs())
        .fold(f64::INFINITY, f64::min);
    let (c, n) = (naive(&clean), naive(&noisy));
    eprintln!(
        "one-step continuity: clean {} switch(es), q̂2 at the end {:+.3}; noisy {} switch(es), q̂2 at the end {:+.3} \
         (smallest measured |q2| where |q2| < 1 mrad: {floor:.4} rad); the zone rule: {} and {} switch(es)",
        c.0, c.1, n.0, n.1, clean.switches, noisy.switches
    );
    assert_eq!(c.0, 1);
    assert!(c.1 > 0.49);
    assert!(n.0 > 10, "one-step continuity chatters in the noise floor: {}", n.0);
    assert_eq!(noisy.switches, 1);
    assert!(floor > 0.01, "a floor: {floor}");
}

/// Near-singular dwell: `q_2` comes to rest at 0 (from −0.3 rad, decelerating over 2 s),
/// hovers there ±3 mrad (inside the noise) for 3 s, then leaves to +0.3 or back to
/// −0.3 rad. No chatter: at most one switch in the whole flight (one visit of the zone);
/// the sign after the dwell is a guess (the poses do not carry it), reported.
#[test]
fn a_dwell_at_the_singularity_does_not_chatter() {
    for (back, seed) in [(false, 11), (true, 12)] {
        let q2 = move |t: f64| {
            if t < 2.0 {
                -0.3 * (1.0 - t / 2.0).powi(2)
            } else if t < 5.0 {
                0.003 * (std::f64::consts::TAU * 2.0 * (t - 2.0)).sin()
            } else {
                let s = if back { -0.3 } else { 0.3 };
                s * ((t - 5.0) / 2.0).min(1.0).powi(2)
            }
        };
        for noise in [None, Some(seed)] {
            let r = run("two_drones_sim", &q2, 7.5, noise, None);
            let (_, qt, qc, ..) = r.ticks.last().unwrap();
            eprintln!(
                "dwell then {}: noise {}, {} switch(es) at {:?} s; at the end q2 {:+.3}, q̂2 {:+.3}",
                if back { "back" } else { "on" },
                noise.is_some(),
                r.switches,
                r.switch_ticks.iter().map(|&k| r.ticks[k].0).collect::<Vec<_>>(),
                qt[Q2],
                qc[Q2]
            );
            assert!(r.switches <= 1, "chatter: {} switches", r.switches);
            assert_eq!(r.allocs, 0);
        }
    }
}

#[test]
fn the_experiment_estimator_refuses_bad_zones_and_defaults_to_fixed() {
    use fpr_core::estimation::{EkfParams, ExperimentEstimator, ExperimentEstimatorError};
    let m = robot("two_drones_sim");
    let mut e = ExperimentEstimator::new(&m, AssemblyMode::Negative, EkfParams::default(), 0.0).unwrap();
    assert_eq!(e.tracking(), ModeTracking::Fixed);
    for z in [0.0, -0.1, f64::NAN, f64::INFINITY, 2.0] {
        let err = e
            .set_tracking(ModeTracking::Continuity(ContinuityParams { zone: z }))
            .unwrap_err();
        assert!(matches!(err, ExperimentEstimatorError::BadTrackingZone(_)), "{err:?}");
        assert!(err.to_string().contains("zone"), "{err}");
    }
    let p = ContinuityParams::for_layout(e.robot().layout(), SIGMA_P, SIGMA_A);
    // Independent check of the zone: 4 sin²(zone/2) = 4 σ_y, σ_y = 2(ℓ1+ℓ2)σ_d/(ℓ1ℓ2).
    let l = e.robot().layout();
    let sd = (2.0 * SIGMA_P * SIGMA_P + (l.o[0].norm_squared() + l.o[1].norm_squared()) * SIGMA_A * SIGMA_A).sqrt();
    let sy = 2.0 * (l.geometry.l1 + l.geometry.l2) * sd / (l.geometry.l1 * l.geometry.l2);
    assert!((4.0 * (p.zone / 2.0).sin().powi(2) - 4.0 * sy).abs() < 1e-12);
    e.set_tracking(ModeTracking::Continuity(p)).unwrap();
    assert_eq!(e.tracking(), ModeTracking::Continuity(p));
    assert_eq!(e.mode(), AssemblyMode::Negative);
}

/// A robot that slows down into the zone and turns back short of the singularity
/// (`q_2`: −0.5 → −0.15 → −0.5 rad, stopping at −0.15 = 0.7 zone, `y_min ≈ 2 σ_y`) keeps its
/// mode: the fold did not reach the noise level. (A parabola fitted to `y` over the visit
/// switched here: its vertex fell inside the decelerating approach.)
#[test]
fn a_robot_turning_back_before_the_singularity_keeps_its_mode() {
    let q2 = |t: f64| -0.15 - 0.35 * (std::f64::consts::PI * t / 4.0).cos().powi(2);
    for noise in [None, Some(21), Some(22)] {
        let r = run("two_drones_sim", &q2, 4.0, noise, None);
        let (_, qt, qc, ..) = r.ticks.last().unwrap();
        eprintln!(
            "turn back at −0.15 rad (zone {:.3}): noise {}, {} switch(es); at the end q2 {:+.3}, q̂2 {:+.3}",
            r.zone,
            noise.is_some(),
            r.switches,
            qt[Q2],
            qc[Q2]
        );
        assert!(0.15 > 0.5 * r.zone, "outside the noise level √σ_y = zone/2");
        assert_eq!(r.switches, 0);
        assert!(qc[Q2] < 0.0);
    }
}

/// Figures of a crossing window: ticks where the truth is inside the zone's exit edge
/// (`|q_2| < HYSTERESIS · zone`), around the crossing at `tc`.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    /// Largest tick-to-tick |Δq̂2| (rad) and |Δq̂̇2| (rad/s) in the window.
    jump: f64,
    jump_rate: f64,
    /// Largest |q̂2 − q2| (rad) and |q̂̇2 − q̇2| (rad/s) in the window.
    err: f64,
    err_rate: f64,
    /// Largest |q̂2 − q2| after the window (truth beyond the exit edge), rad.
    err_after: f64,
    /// Ticks with the wrong sign after the window.
    wrong_after: u64,
    /// First switch time, s.
    switch_at: f64,
    switches: u64,
}

fn window(r: &Run, q2: &dyn Fn(f64) -> f64, tc: f64, out: f64) -> Window {
    let qd_true = |t: f64| (q2(t + 1e-6) - q2(t - 1e-6)) / 2e-6;
    let mut w = Window {
        switch_at: r.switch_ticks.first().map_or(f64::NAN, |&k| r.ticks[k].0),
        switches: r.switches,
        ..Default::default()
    };
    for k in 1..r.ticks.len() {
        let (t, qt, qc, ..) = &r.ticks[k];
        let qc0 = &r.ticks[k - 1].2;
        if qt[Q2].abs() < out {
            w.jump = w.jump.max((qc[Q2] - qc0[Q2]).abs());
            w.jump_rate = w.jump_rate.max((r.qd2[k] - r.qd2[k - 1]).abs());
            w.err = w.err.max((qc[Q2] - qt[Q2]).abs());
            w.err_rate = w.err_rate.max((r.qd2[k] - qd_true(*t)).abs());
        } else if *t > tc {
            w.err_after = w.err_after.max((qc[Q2] - qt[Q2]).abs());
            w.wrong_after += u64::from(qc[Q2].signum() != qt[Q2].signum());
        }
    }
    w
}

/// The inertia rule (`ModeTracking::Inertia`) through the crossing `q_2 = −0.5 cos(ωt)`
/// (rate `0.5ω` at `t* = π/(2ω)`), against the truth, with the continuity rule's figures
/// printed beside it (before/after). Bounds:
/// * per-tick jump of `q̂_2` in the window: the motion of one tick, `0.5ω Δt`, plus the
///   noise. Without noise the noise term is the correction of the constant-rate
///   prediction's error accumulated through the blind band (`|q_2| < zone/2`, no
///   measurement there): `½ q̈ τ²`, `q̈ ≤ ω² zone/2`, `τ = zone/(0.5ω)`: `zone³`. With noise, `q̂_2` is the
///   measured branch at the exit edge (weight 0), whose one-tick noise is
///   `σ_q = σ_y/(2 sin(1.5 zone))` (`σ_y = 4 sin²(zone/2)/K`); the difference of two ticks
///   has `√2 σ_q`, and 5 of those bound it over a window of a few hundred ticks.
/// * per-tick jump of `q̂̇_2`: in the blend band the rate is partly the least squares,
///   which carries the velocity noise (0.01 m/s over arms of ~0.5 m, more towards the
///   singularity where `J` loses rank); the bound is the largest jump of the plain least
///   squares' `q̂̇_2` (a fixed-mode estimator on the same samples) where the truth is in
///   that band. Without noise: the motion's `q̈_2 Δt` plus the rate error accumulated
///   through the blind band, `q̈ τ ≤ ω zone²`.
/// * error through the crossing: without noise a fraction of the branch gap the
///   continuity rule leaves (`2|q_2|` up to `2 · 1.5 zone`): `zone/4`; with noise `zone/2`
///   (the filter's standard deviation at the crossing plus the rate error over the blind
///   time `√σ_y/w`).
fn inertia_crossing(name: &str, omega: f64, noise: Option<u64>) -> Window {
    let q2 = move |t: f64| -0.5 * (omega * t).cos();
    let duration = std::f64::consts::PI / omega;
    let tc = 0.5 * duration;
    let new = run_with(Rule::Inertia, name, &q2, duration, noise, None);
    let old = run_with(Rule::Continuity, name, &q2, duration, noise, None);
    let out = HYSTERESIS * new.zone;
    let (a, b) = (window(&new, &q2, tc, out), window(&old, &q2, tc, out));
    // The plain least squares' own rate noise (fixed mode, same samples) where the truth
    // is in the blend band [zone, 1.5 zone]: the rate there is partly that measurement.
    let rate_noise = (1..new.ticks.len())
        .filter(|&k| (new.zone..out).contains(&new.ticks[k].1[Q2].abs()))
        .map(|k| (new.qd2_fixed[k] - new.qd2_fixed[k - 1]).abs())
        .fold(0.0, f64::max);
    let sigma_y = 4.0 * (0.5 * new.zone).sin().powi(2) / fpr_core::estimation::assembly::ZONE_SIGMAS;
    let sigma_q = sigma_y / (2.0 * out.sin());
    let motion = 0.5 * omega * DT;
    // Without noise: the constant-rate prediction's error accumulated through the blind
    // band |q2| < zone/2, corrected when the fold measure is read again: ½ q̈ τ² with
    // q̈ ≤ ω² zone/2 there and τ = zone/(0.5ω): zone³.
    let jump_bound = motion
        + if noise.is_some() {
            5.0 * 2f64.sqrt() * sigma_q
        } else {
            new.zone.powi(3)
        };
    let err_bound = if noise.is_some() {
        0.5 * new.zone
    } else {
        0.25 * new.zone
    };
    eprintln!(
        "{name}, {:.2} rad/s at the crossing (t* = {tc:.4} s), noise {}: zone {:.4} rad; \
         inertia: {} switch(es) at {:.4} s, in |q2| < {out:.3}: max |Δq̂2| {:.4} rad/tick, max |Δq̂̇2| {:.3} rad/s/tick, \
         max |q̂2 − q2| {:.4} rad, max |q̂̇2 − q̇2| {:.3} rad/s; after: max |q̂2 − q2| {:.4}, wrong signs {}; \
         continuity: {} switch(es) at {:.4} s, max |Δq̂2| {:.4}, max |Δq̂̇2| {:.3}, max |q̂2 − q2| {:.4}, max |q̂̇2 − q̇2| {:.3}; \
         bounds: jump {jump_bound:.4} (motion {motion:.5}), rate jump {rate_noise:.3}, error {err_bound:.4}",
        0.5 * omega,
        noise.is_some(),
        new.zone,
        a.switches,
        a.switch_at,
        a.jump,
        a.jump_rate,
        a.err,
        a.err_rate,
        a.err_after,
        a.wrong_after,
        b.switches,
        b.switch_at,
        b.jump,
        b.jump_rate,
        b.err,
        b.err_rate,
    );
    assert_eq!(new.allocs, 0, "update_at allocated");
    assert_eq!(new.geometry_failures, 0);
    assert_eq!(a.switches, 1, "one crossing, one switch");
    assert_eq!(a.wrong_after, 0, "the sign right once outside the zone");
    assert!(
        a.jump < jump_bound,
        "q̂2 jumps {} rad in a tick (bound {jump_bound})",
        a.jump
    );
    assert!(
        a.err < err_bound,
        "|q̂2 − q2| {} through the crossing (bound {err_bound})",
        a.err
    );
    if noise.is_some() {
        assert!(
            a.jump_rate <= rate_noise,
            "q̂̇2 jumps {} rad/s (bound {rate_noise})",
            a.jump_rate
        );
    } else {
        // The motion's q̈2 ≤ 0.5ω² over one tick, plus the correction of the rate error
        // accumulated through the blind band: q̈ τ ≤ ω² (zone/2) · zone/(0.5ω) = ω zone².
        let b = 0.5 * omega * omega * DT + omega * new.zone * new.zone;
        assert!(a.jump_rate < b, "q̂̇2 jumps {} rad/s (bound {b})", a.jump_rate);
    }
    a
}

#[test]
fn inertia_crosses_without_a_jump_without_noise() {
    for omega in [0.6, 3.0] {
        inertia_crossing("two_drones_sim", omega, None);
    }
}

#[test]
fn inertia_crosses_without_a_jump_with_mocap_noise() {
    for (omega, seed) in [(0.6, 1), (0.6, 2), (0.6, 3), (3.0, 4), (3.0, 5)] {
        inertia_crossing("two_drones_sim", omega, Some(seed));
    }
    inertia_crossing("two_drones_nopivot", 3.0, Some(6));
    inertia_crossing("two_drones_prototype", 2.0, Some(7));
}

/// Inertia rule, robots that turn back inside the zone, judged on the truth at the end
/// and through the visit (`|q̂_2 − q_2|`, largest per-tick `|Δq̂_2|`):
/// * before the singularity, decelerating to rest at `q_2 = −c` and back to −0.5 rad in
///   4 s (`c` = 0.15, 0.10 rad: 0.7 and 0.5 zone, `y_min` = 2σ_y and 0.9σ_y): the measured
///   `y` stops falling before the filter's prediction reaches 0, its rate turns round — no
///   switch;
/// * after crossing: −0.5 → +c → −0.5 rad: with `c` = 0.25 rad (beyond the zone, 4σ_y of
///   `y`, though inside the exit edge 1.5 zone: one zone visit) the filter crosses, turns
///   round on the other side and crosses back — two switches, the sign right at the end.
///   With `c` = 0.15, 0.10 (inside the zone) the second crossing is not followed (one
///   switch per visit unless the measured `|q_2|` left the zone in between: a dwell would
///   chatter otherwise): the sign is wrong after it — a limit, printed.
///
/// Turns before the singularity closer than the noise floor (`c ≲ √σ_y` ≈ zone/2) are a
/// guess (the poses do not carry the sign), printed: c = 0.05 rad.
#[test]
fn inertia_handles_robots_turning_back_inside_the_zone() {
    for (c, seed) in [(0.25, 30), (0.15, 31), (0.10, 32), (0.05, 33)] {
        for before in [true, false] {
            let q2 = move |t: f64| {
                let s = (std::f64::consts::PI * t / 4.0).cos().powi(2);
                if before { -c - (0.5 - c) * s } else { c - (0.5 + c) * s }
            };
            for noise in [None, Some(seed)] {
                let r = run_with(Rule::Inertia, "two_drones_sim", &q2, 4.0, noise, None);
                let (_, qt, qc, ..) = r.ticks.last().unwrap();
                let (mut err, mut jump) = (0.0f64, 0.0f64);
                for k in 1..r.ticks.len() {
                    err = err.max((r.ticks[k].2[Q2] - r.ticks[k].1[Q2]).abs());
                    jump = jump.max((r.ticks[k].2[Q2] - r.ticks[k - 1].2[Q2]).abs());
                }
                eprintln!(
                    "inertia, turn back {} at {c:.2} rad (zone {:.3}): noise {}, {} switch(es) at {:?} s; at the end q2 {:+.3}, \
                     q̂2 {:+.3}; max |q̂2 − q2| {err:.4} rad, max |Δq̂2| {jump:.4} rad/tick",
                    if before { "before 0" } else { "after crossing" },
                    r.zone,
                    noise.is_some(),
                    r.switches,
                    r.switch_ticks.iter().map(|&k| r.ticks[k].0).collect::<Vec<_>>(),
                    qt[Q2],
                    qc[Q2]
                );
                assert_eq!(r.allocs, 0);
                if c < 0.5 * r.zone || (!before && c < r.zone) {
                    continue; // the noise floor, or a second crossing inside the zone: reported
                }
                assert_eq!(r.switches, if before { 0 } else { 2 }, "turn back at {c}");
                assert!(qc[Q2] < 0.0, "the sign at the end");
                // The bound of the crossings with noise (zone/2): a turn is a change of rate
                // the constant-rate prediction learns of only through the measurements.
                let tol = 0.5 * r.zone;
                assert!(err < tol, "|q̂2 − q2| {err} (bound {tol})");
            }
        }
    }
}

/// The dwell of `a_dwell_at_the_singularity_does_not_chatter` with the inertia rule: at
/// most one switch (no chatter). A dwell is what inertia cannot carry — the robot stops
/// where the poses are blind to the sign — so the sign after it is a guess and `q̂_2` may
/// step when the robot leaves (the fallback), bounded and printed.
#[test]
fn inertia_does_not_chatter_in_a_dwell() {
    for (back, seed) in [(false, 11), (true, 12)] {
        let q2 = move |t: f64| {
            if t < 2.0 {
                -0.3 * (1.0 - t / 2.0).powi(2)
            } else if t < 5.0 {
                0.003 * (std::f64::consts::TAU * 2.0 * (t - 2.0)).sin()
            } else {
                let s = if back { -0.3 } else { 0.3 };
                s * ((t - 5.0) / 2.0).min(1.0).powi(2)
            }
        };
        for noise in [None, Some(seed)] {
            let r = run_with(Rule::Inertia, "two_drones_sim", &q2, 7.5, noise, None);
            let (_, qt, qc, ..) = r.ticks.last().unwrap();
            let jump = (1..r.ticks.len())
                .map(|k| (r.ticks[k].2[Q2] - r.ticks[k - 1].2[Q2]).abs())
                .fold(0.0, f64::max);
            let sigma_y = 4.0 * (0.5 * r.zone).sin().powi(2) / fpr_core::estimation::assembly::ZONE_SIGMAS;
            // The robot stops inside the blind band: inertia does not carry it, and when it
            // leaves, the fallback steps q̂2 onto the measured |q2| (once the measure is
            // beyond the zone): at most the blind band plus the exit edge, plus the noise.
            let noise_q = 5.0 * 2f64.sqrt() * sigma_y / (2.0 * (HYSTERESIS * r.zone).sin());
            let bound = 0.5 * r.zone + HYSTERESIS * r.zone + noise_q;
            eprintln!(
                "inertia, dwell then {}: noise {}, {} switch(es) at {:?} s; at the end q2 {:+.3}, q̂2 {:+.3}; \
                 max |Δq̂2| {jump:.4} rad/tick (bound {bound:.4})",
                if back { "back" } else { "on" },
                noise.is_some(),
                r.switches,
                r.switch_ticks.iter().map(|&k| r.ticks[k].0).collect::<Vec<_>>(),
                qt[Q2],
                qc[Q2]
            );
            assert!(r.switches <= 1, "chatter: {} switches", r.switches);
            assert!(jump < bound, "{jump}");
            assert_eq!(r.allocs, 0);
        }
    }
}
