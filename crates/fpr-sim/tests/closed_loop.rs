//! Closed-loop flights of the shipped scenarios (plant + sensing + controller +
//! actuators at 1 kHz), determinism, logging neutrality and the MCAP content.
//!
//! # Error bounds: regression bounds, 1.25× (means) and 1.5× (maxima) of today's flights
//! Each flight is deterministic (its seed), so every two-drone scenario has its own
//! bounds ([`MEASURED`]): [`MEAN_HEADROOM`] = 1.25× its own mean |error| of each
//! coordinate, tracking and estimation, and [`MAX_HEADROOM`] = 1.5× its largest; a
//! regression of a quarter on any coordinate's mean fails. Bounds shared by a class (1.5× the
//! worst of the six replicas) let three deliberate changes to `experiment_26s_low` pass
//! (50 % larger motor lag, λ_p 2 → 1.4, 1.5× motion-capture noise), and so did 1.5×
//! per-scenario bounds (each moves its worst figure by 1.26–1.47×); the 1.25× mean bounds
//! catch all three ([`MEASURED`]). Measured on 2026-12-18
//! at `105f713` (main) with `cargo test -p fpr-sim --test closed_loop -- experiment_
//! two_drones_thesis --nocapture` (the tables it prints, 5 decimals; the replicas' figures
//! are the same at `02ca295`). When a change legitimately moves a flight (a new
//! disturbance, issue 14's `realistic` replica), re-measure and restate the figures there.
//! The three-drone and no-pivot bounds below are still their own (1.5× the worst of a
//! group).
//!
//! They imply the physical scales the tests used to check, which stay true:
//! * two-drone robots no worse than the thesis's experiment (T4.6: `q_x` means
//!   0.8–1.7 cm, maxima 3.3–5.8 cm; `x_G` 4–5 cm mean, 13–16 cm max; angles 0.012 rad
//!   mean), with the thesis's sensing noise (±1 cm, ±0.01 rad) or the experiment's
//!   (IMU + motion capture + EKF) and its actuator lag;
//! * estimation (experiment sensing), `q̂ − q` against the plant's truth: the fused
//!   estimate beats a raw motion-capture sample (0.8 mm, the mean |n| of the 1 mm-σ
//!   mocap noise, σ√(2/π); 4 mrad for 5 mrad) and the velocity estimate beats differencing
//!   two 250 Hz poses (σ ≈ √2·1 mm/4 ms = 0.35 m/s); fewer than 0.5 % of the poses
//!   refused (the 99.9 % χ² gate refuses 0.1 % of good poses), no geometric failure;
//! * three drones (§3.1.3, no experiment): after the 5 s stabilisation phase, errors on
//!   the scale of the ±1e-2 measurement noise; over the whole run every error below the
//!   initial perturbation's scale (0.25 rad, 10 cm).
//!
//! Every scenario is flown whole (437 s of flight in all, about 150 s of test time on
//! two cores: the dependencies are optimised in test builds).

use fpr_sim::log::{ESTIMATOR_TOPIC, JSON_TOPICS, Logger, SCENE_TOPIC};
use fpr_sim::scenario::{self, Scenario};
use fpr_sim::sim::Simulation;
use std::collections::BTreeMap;
use std::io::Cursor;

fn fly(name: &str, metrics_from: f64) -> Simulation {
    let mut sc = Scenario::load(name).unwrap();
    sc.metrics_from = metrics_from;
    let mut sim = Simulation::new(sc).unwrap();
    let r = fpr_sim::run::fly::<Cursor<Vec<u8>>>(&mut sim, None, false).unwrap();
    eprintln!(
        "{name}: {:.0}x real time\n{}",
        r.real_time_factor(),
        sim.metrics.table()
    );
    assert!(r.healthy, "{name} diverged");
    sim
}

fn check(sim: &Simulation, name: &str, mean_max: f64, max_max: f64) {
    let (mean, max) = sim.metrics.get(name).unwrap();
    assert!(
        mean < mean_max && max < max_max,
        "{}: {name} mean {mean:.4} (bound {mean_max}), max {max:.4} (bound {max_max})",
        sim.scenario.name
    );
}

/// Bound on a mean |error|: this many times what the flight does today.
const MEAN_HEADROOM: f64 = 1.25;
/// Bound on a largest |error|: this many times what the flight does today (a maximum is
/// one instant's figure, more sensitive than a mean to a change that moves the flight
/// legitimately).
const MAX_HEADROOM: f64 = 1.5;

/// What a two-drone flight does today: `(coordinate, mean, max)` of |error| (m, rad,
/// m/s, rad/s), as the test prints them (module documentation: date and commit).
struct Measured {
    scenario: &'static str,
    /// Tracking errors (`sim.metrics`: q_x, x_G, ψ, drone angles).
    tracking: &'static [(&'static str, f64, f64)],
    /// Estimation errors `q̂ − q` and `q̂̇ − q̇` against the plant (experiment sensing,
    /// and two_drones_thesis's drone poses through the models).
    estimation: &'static [(&'static str, f64, f64)],
}

/// Every two-drone scenario flown here, measured on 2026-12-18 at `105f713`.
///
/// Deliberate changes to `experiment_26s_low` tried against these bounds (then reverted;
/// the test prints each flight's largest ratio to its measured figures):
/// * `motor_tau` 0.03 → 0.045 s (50 % more rotor lag): φ1 mean × 1.47 — fails (it passed
///   the former 1.5× on means);
/// * `lambda_p` 2 → 1.4 (outer loop): y2 mean × 1.257, θ1 max × 1.37 — fails (passed);
/// * motion-capture noise × 1.5 (1.5 mm, 7.5 mrad): estimate of y, mean × 1.31 — fails
///   (passed);
/// * `motor_tau` and `motor_delay` both × 1.5 (75 ms of lag): the flight diverges (y1 max
///   4.5 m) — fails.
///
/// Measured 2026-12-18 (the first three at `5405dbb`, with [`MEAN_HEADROOM`] = 1.25 and
/// [`MAX_HEADROOM`] = 1.5). Unchanged flights sit at × 1.000–1.014 of these figures (the
/// 5-decimal rounding), so a mean bound at 1.25× leaves a quarter for legitimate change.
const MEASURED: &[Measured] = &[
    Measured {
        scenario: "experiment_26s_low",
        tracking: &[
            ("y1", 0.00310, 0.02044),
            ("z1", 0.00498, 0.02368),
            ("y2", 0.00346, 0.01384),
            ("z2", 0.00485, 0.02219),
            ("x_G", 0.00519, 0.01861),
            ("psi", 0.00198, 0.00602),
            ("theta1", 0.00175, 0.00827),
            ("phi1", 0.00403, 0.03162),
            ("phi2", 0.00384, 0.02571),
            ("theta2", 0.00157, 0.01297),
        ],
        estimation: &[
            ("y", 0.00032, 0.00161),
            ("x", 0.00038, 0.00211),
            ("z", 0.00039, 0.00184),
            ("psi", 0.00078, 0.00397),
            ("theta", 0.00082, 0.00409),
            ("phi", 0.00136, 0.00665),
            ("q2", 0.00142, 0.00904),
            ("q3", 0.00126, 0.00555),
            ("phi1", 0.00079, 0.00392),
            ("q4", 0.00117, 0.00542),
            ("d_y", 0.00666, 0.03019),
            ("d_x", 0.01679, 0.09096),
            ("d_z", 0.02163, 0.11639),
            ("d_psi", 0.03487, 0.18722),
            ("d_theta", 0.07548, 0.40866),
            ("d_phi", 0.04189, 0.21618),
            ("d_q2", 0.03006, 0.21044),
            ("d_q3", 0.10094, 0.56373),
            ("d_phi1", 0.07535, 0.40242),
            ("d_q4", 0.10752, 0.60286),
        ],
    },
    Measured {
        scenario: "experiment_34s_low",
        tracking: &[
            ("y1", 0.00295, 0.01475),
            ("z1", 0.00450, 0.02190),
            ("y2", 0.00326, 0.01090),
            ("z2", 0.00455, 0.02244),
            ("x_G", 0.00549, 0.01740),
            ("psi", 0.00158, 0.00945),
            ("theta1", 0.00172, 0.01000),
            ("phi1", 0.00365, 0.03056),
            ("phi2", 0.00375, 0.02742),
            ("theta2", 0.00146, 0.00915),
        ],
        estimation: &[
            ("y", 0.00031, 0.00171),
            ("x", 0.00038, 0.00191),
            ("z", 0.00038, 0.00179),
            ("psi", 0.00084, 0.00372),
            ("theta", 0.00084, 0.00420),
            ("phi", 0.00136, 0.00581),
            ("q2", 0.00142, 0.00706),
            ("q3", 0.00119, 0.00613),
            ("phi1", 0.00078, 0.00409),
            ("q4", 0.00114, 0.00518),
            ("d_y", 0.00643, 0.03092),
            ("d_x", 0.01673, 0.09633),
            ("d_z", 0.02176, 0.12563),
            ("d_psi", 0.03486, 0.19218),
            ("d_theta", 0.07555, 0.46447),
            ("d_phi", 0.04193, 0.24386),
            ("d_q2", 0.03033, 0.21360),
            ("d_q3", 0.10088, 0.55976),
            ("d_phi1", 0.07600, 0.40217),
            ("d_q4", 0.10734, 0.62585),
        ],
    },
    Measured {
        scenario: "experiment_26s_high",
        tracking: &[
            ("y1", 0.00292, 0.01223),
            ("z1", 0.00393, 0.02189),
            ("y2", 0.00251, 0.01111),
            ("z2", 0.00445, 0.02236),
            ("x_G", 0.00706, 0.02093),
            ("psi", 0.00216, 0.00631),
            ("theta1", 0.00203, 0.00829),
            ("phi1", 0.00390, 0.02165),
            ("phi2", 0.00396, 0.01980),
            ("theta2", 0.00155, 0.00565),
        ],
        estimation: &[
            ("y", 0.00031, 0.00197),
            ("x", 0.00039, 0.00176),
            ("z", 0.00041, 0.00177),
            ("psi", 0.00083, 0.00421),
            ("theta", 0.00082, 0.00429),
            ("phi", 0.00136, 0.00714),
            ("q2", 0.00145, 0.00862),
            ("q3", 0.00119, 0.00556),
            ("phi1", 0.00081, 0.00408),
            ("q4", 0.00115, 0.00550),
            ("d_y", 0.00627, 0.03470),
            ("d_x", 0.01681, 0.10561),
            ("d_z", 0.02159, 0.11342),
            ("d_psi", 0.03502, 0.19079),
            ("d_theta", 0.07578, 0.46795),
            ("d_phi", 0.04266, 0.28284),
            ("d_q2", 0.02993, 0.22112),
            ("d_q3", 0.10151, 0.52975),
            ("d_phi1", 0.07520, 0.39066),
            ("d_q4", 0.10683, 0.62446),
        ],
    },
    Measured {
        scenario: "experiment_34s_high",
        tracking: &[
            ("y1", 0.00258, 0.01152),
            ("z1", 0.00377, 0.02437),
            ("y2", 0.00232, 0.01026),
            ("z2", 0.00412, 0.02498),
            ("x_G", 0.00461, 0.01714),
            ("psi", 0.00169, 0.00893),
            ("theta1", 0.00168, 0.00642),
            ("phi1", 0.00382, 0.02462),
            ("phi2", 0.00415, 0.02280),
            ("theta2", 0.00149, 0.00892),
        ],
        estimation: &[
            ("y", 0.00031, 0.00160),
            ("x", 0.00039, 0.00199),
            ("z", 0.00037, 0.00181),
            ("psi", 0.00081, 0.00385),
            ("theta", 0.00082, 0.00399),
            ("phi", 0.00136, 0.00724),
            ("q2", 0.00141, 0.00858),
            ("q3", 0.00118, 0.00588),
            ("phi1", 0.00079, 0.00341),
            ("q4", 0.00118, 0.00547),
            ("d_y", 0.00648, 0.03203),
            ("d_x", 0.01683, 0.09635),
            ("d_z", 0.02175, 0.11565),
            ("d_psi", 0.03498, 0.17895),
            ("d_theta", 0.07589, 0.40172),
            ("d_phi", 0.04336, 0.29491),
            ("d_q2", 0.03065, 0.20242),
            ("d_q3", 0.10174, 0.58151),
            ("d_phi1", 0.07603, 0.41398),
            ("d_q4", 0.10665, 0.59363),
        ],
    },
    Measured {
        scenario: "two_drones_thesis",
        tracking: &[
            ("y1", 0.00089, 0.01015),
            ("z1", 0.00028, 0.00606),
            ("y2", 0.00083, 0.01058),
            ("z2", 0.00031, 0.00622),
            ("x_G", 0.00070, 0.00244),
            ("psi", 0.00045, 0.00130),
            ("theta1", 0.00026, 0.00104),
            ("phi1", 0.00039, 0.03426),
            ("phi2", 0.00044, 0.04078),
            ("theta2", 0.00027, 0.00112),
        ],
        estimation: &[
            ("y", 0.00501, 0.01015),
            ("x", 0.00511, 0.01270),
            ("z", 0.00512, 0.01273),
            ("psi", 0.00501, 0.01000),
            ("theta", 0.00502, 0.01000),
            ("phi", 0.00918, 0.04165),
            ("q2", 0.00936, 0.03364),
            ("q3", 0.01088, 0.04723),
            ("phi1", 0.00497, 0.01000),
            ("q4", 0.00669, 0.02022),
            ("d_y", 0.00499, 0.01044),
            ("d_x", 0.00359, 0.01256),
            ("d_z", 0.00513, 0.01269),
            ("d_psi", 0.00267, 0.01064),
            ("d_theta", 0.00499, 0.01198),
            ("d_phi", 0.00917, 0.04374),
            ("d_q2", 0.00927, 0.03567),
            ("d_q3", 0.01093, 0.04779),
            ("d_phi1", 0.00499, 0.01006),
            ("d_q4", 0.00667, 0.02042),
        ],
    },
    Measured {
        scenario: "experiment_54s_low",
        tracking: &[
            ("y1", 0.00239, 0.02206),
            ("z1", 0.00354, 0.02340),
            ("y2", 0.00265, 0.01361),
            ("z2", 0.00352, 0.02213),
            ("x_G", 0.00565, 0.01382),
            ("psi", 0.00188, 0.00651),
            ("theta1", 0.00158, 0.00584),
            ("phi1", 0.00349, 0.02976),
            ("phi2", 0.00364, 0.02608),
            ("theta2", 0.00140, 0.00662),
        ],
        estimation: &[
            ("y", 0.00032, 0.00159),
            ("x", 0.00040, 0.00186),
            ("z", 0.00038, 0.00213),
            ("psi", 0.00082, 0.00417),
            ("theta", 0.00082, 0.00396),
            ("phi", 0.00142, 0.00837),
            ("q2", 0.00150, 0.00976),
            ("q3", 0.00124, 0.00717),
            ("phi1", 0.00079, 0.00416),
            ("q4", 0.00115, 0.00536),
            ("d_y", 0.00669, 0.03336),
            ("d_x", 0.01673, 0.10588),
            ("d_z", 0.02163, 0.12580),
            ("d_psi", 0.03468, 0.18972),
            ("d_theta", 0.07543, 0.39537),
            ("d_phi", 0.04211, 0.23675),
            ("d_q2", 0.03145, 0.21110),
            ("d_q3", 0.10045, 0.58582),
            ("d_phi1", 0.07531, 0.43668),
            ("d_q4", 0.10722, 0.57902),
        ],
    },
    Measured {
        scenario: "experiment_54s_high",
        tracking: &[
            ("y1", 0.00229, 0.01111),
            ("z1", 0.00353, 0.02222),
            ("y2", 0.00219, 0.01101),
            ("z2", 0.00392, 0.02563),
            ("x_G", 0.00539, 0.02191),
            ("psi", 0.00225, 0.00991),
            ("theta1", 0.00185, 0.01000),
            ("phi1", 0.00397, 0.03145),
            ("phi2", 0.00409, 0.02266),
            ("theta2", 0.00143, 0.00909),
        ],
        estimation: &[
            ("y", 0.00032, 0.00162),
            ("x", 0.00040, 0.00202),
            ("z", 0.00040, 0.00204),
            ("psi", 0.00080, 0.00401),
            ("theta", 0.00082, 0.00403),
            ("phi", 0.00138, 0.00689),
            ("q2", 0.00145, 0.00857),
            ("q3", 0.00119, 0.00597),
            ("phi1", 0.00087, 0.00491),
            ("q4", 0.00115, 0.00560),
            ("d_y", 0.00653, 0.03237),
            ("d_x", 0.01687, 0.09830),
            ("d_z", 0.02176, 0.12057),
            ("d_psi", 0.03470, 0.20925),
            ("d_theta", 0.07556, 0.40184),
            ("d_phi", 0.04288, 0.27761),
            ("d_q2", 0.03075, 0.23656),
            ("d_q3", 0.10174, 0.57618),
            ("d_phi1", 0.07568, 0.42575),
            ("d_q4", 0.10704, 0.58801),
        ],
    },
];

/// Checks every coordinate of `errors` (names, means, maxima) against `measured`; every
/// coordinate must have a measured figure.
fn check_measured(
    scenario: &str,
    what: &str,
    names: &[String],
    mean: &[f64],
    max: &[f64],
    measured: &[(&str, f64, f64)],
) {
    assert_eq!(
        names.len(),
        measured.len(),
        "{scenario}: {what}: {names:?} flown, {} measured",
        measured.len()
    );
    // The largest ratio of a figure to its measured value, printed: how close the flight
    // comes to its bounds (and, for a deliberate change, whether it would be caught).
    let mut worst = [(0.0f64, ""), (0.0f64, "")];
    for (k, n) in names.iter().enumerate() {
        let &(_, m0, x0) = measured
            .iter()
            .find(|(c, ..)| c == n)
            .unwrap_or_else(|| panic!("{scenario}: {what} of {n}: no measured figure"));
        if mean[k] / m0 > worst[0].0 {
            worst[0] = (mean[k] / m0, n);
        }
        if max[k] / x0 > worst[1].0 {
            worst[1] = (max[k] / x0, n);
        }
        let (mb, xb) = (MEAN_HEADROOM * m0, MAX_HEADROOM * x0);
        assert!(
            mean[k] < mb && max[k] < xb,
            "{scenario}: {what} of {n}: mean {:.5} (bound {mb:.5} = {MEAN_HEADROOM} × {m0}), max {:.5} (bound {xb:.5} = {MAX_HEADROOM} × {x0})",
            mean[k],
            max[k]
        );
    }
    eprintln!(
        "{scenario}: {what}: largest ratio to the measured figure: mean × {:.3} ({}), max × {:.3} ({})",
        worst[0].0, worst[0].1, worst[1].0, worst[1].1
    );
}

fn check_two_drone(name: &str) -> Simulation {
    let b = MEASURED
        .iter()
        .find(|m| m.scenario == name)
        .unwrap_or_else(|| panic!("{name}: no measured figures"));
    let start = Simulation::new(Scenario::load(name).unwrap()).unwrap();
    let sim = fly(name, 0.0);
    if let Some(c0) = start.plant.floor_clearance() {
        // Take-off from the floor and landing back on it: the first and last waypoints
        // put the gear on the floor; the robot starts on it (today −0.00 mm: ±1 mm) and
        // ends on it or just above (today 0 … 3.3 mm: −1 mm … +5 mm).
        let c1 = sim.plant.floor_clearance().unwrap();
        eprintln!(
            "{name}: floor clearance at start {:.2} mm, at the end {:.2} mm",
            c0 * 1e3,
            c1 * 1e3
        );
        assert!(
            c0.abs() < 1e-3 && c1 > -1e-3 && c1 < 5e-3,
            "{name}: clearance {c0} at start, {c1} at the end"
        );
    }
    let m = &sim.metrics;
    check_measured(name, "tracking", &m.names, &m.mean(), &m.max, b.tracking);
    if let (Some(em), Some(p)) = (&sim.estimation_metrics, &sim.sensor.drone_poses) {
        // Drone-pose sensing (§3.2.7): ±1e-2 on the poses and twists through the models
        // (the uniform noise alone: mean |e| 5 mm, max 10 mm).
        eprintln!("estimation errors:\n{}", em.table());
        check_measured(name, "estimate", &em.names, &em.mean(), &em.max, b.estimation);
        assert_eq!((p.geometry_failures, p.singular, p.mode_switches), (0, 0, 0), "{name}");
    } else if let Some(em) = &sim.estimation_metrics {
        let p = sim.sensor.experiment.as_ref().unwrap();
        eprintln!("estimation errors:\n{}", em.table());
        check_measured(name, "estimate", &em.names, &em.mean(), &em.max, b.estimation);
        let poses = 2 * (sim.time() / 0.004) as u64;
        assert!(
            p.refused_poses * 200 < poses,
            "{} of {poses} poses refused",
            p.refused_poses
        );
        assert_eq!(p.geometry_failures, 0);
        assert!(
            sim.scenario.floor.is_some(),
            "{name}: the replicas take off from a floor"
        );
    } else {
        assert!(
            !name.starts_with("experiment"),
            "{name}: the replicas fly on experiment sensing"
        );
    }
    sim
}

#[test]
fn three_drones_thesis_converges_and_tracks() {
    // After 5 s, today: positions 7.67 mm mean (x), 18.9 mm max (z); platform and leg
    // angles 13.2 mrad mean (θ), 41.7 mrad max (q2); drone angles 0.32 / 1.45 mrad.
    let sim = fly("three_drones_thesis", 5.0);
    for c in ["x", "y", "z"] {
        check(&sim, c, 0.0115, 0.028);
    }
    for c in ["phi", "theta", "psi", "q1", "q2", "q3"] {
        check(&sim, c, 0.02, 0.063);
    }
    for d in 1..=3 {
        for a in ["phi", "theta", "psi"] {
            check(&sim, &format!("{a}_D{d}"), 5e-4, 2.2e-3);
        }
    }
    // Whole run, today: 37.3 mm (x) and 0.228 rad (θ_D1; ψ_Di start at the 0.2 rad
    // perturbation): 1.5× for positions; the angles keep the perturbation's scale.
    let all = fly("three_drones_thesis", 0.0);
    for (k, n) in all.metrics.names.iter().enumerate() {
        let bound = if all.metrics.units[k] == "m" { 0.056 } else { 0.25 };
        assert!(
            all.metrics.max[k] < bound,
            "{n}: max {} over the whole run",
            all.metrics.max[k]
        );
    }
}

#[test]
fn two_drones_thesis_converges_and_tracks() {
    check_two_drone("two_drones_thesis");
}

#[test]
fn experiment_54s_both_modes() {
    let low = check_two_drone("experiment_54s_low");
    let high = check_two_drone("experiment_54s_high");
    let q2 = low.model.coordinate_index("q2").unwrap();
    assert!(low.plant.state().q[q2] > 0.0, "low mode: q2 > 0");
    assert!(high.plant.state().q[q2] < 0.0, "high mode: q2 < 0");
}

#[test]
fn experiment_34s_both_modes() {
    check_two_drone("experiment_34s_low");
    check_two_drone("experiment_34s_high");
}

#[test]
fn experiment_26s_both_modes() {
    check_two_drone("experiment_26s_low");
    check_two_drone("experiment_26s_high");
}

fn short(name: &str, seconds: f64, seed: Option<u64>) -> Simulation {
    let mut sc = Scenario::load(name).unwrap();
    sc.duration = Some(seconds);
    if let Some(s) = seed {
        sc.seed = s;
    }
    Simulation::new(sc).unwrap()
}

fn bits(sim: &Simulation) -> Vec<u64> {
    let s = sim.plant.state();
    s.q.iter().chain(&s.qd).chain(&s.eta).map(|x| x.to_bits()).collect()
}

#[test]
fn a_seed_determines_the_flight() {
    for name in ["three_drones_thesis", "experiment_26s_low"] {
        let run = |seed| {
            let mut sim = short(name, 1.0, seed);
            fpr_sim::run::fly::<Cursor<Vec<u8>>>(&mut sim, None, false).unwrap();
            (bits(&sim), sim.metrics.mean())
        };
        let (a, ma) = run(Some(7));
        let (b, mb) = run(Some(7));
        let (c, _) = run(Some(8));
        assert_eq!(a, b, "{name}: same seed, different flight");
        assert_eq!(ma, mb);
        assert_ne!(a, c, "{name}: the seed must change the noise");
    }
}

#[test]
fn logging_does_not_change_the_flight_and_every_channel_has_content() {
    for name in ["three_drones_thesis", "experiment_34s_high"] {
        let mut plain = short(name, 1.0, None);
        fpr_sim::run::fly::<Cursor<Vec<u8>>>(&mut plain, None, false).unwrap();
        let mut logged = short(name, 1.0, None);
        let mut buf = Cursor::new(Vec::new());
        let flight = fpr_sim::run::fly(&mut logged, Some(&mut buf), false).unwrap();
        assert_eq!(bits(&plain), bits(&logged), "{name}: logging changed the result");
        assert_eq!(plain.metrics, logged.metrics);
        let bytes = buf.into_inner();
        // Decode again with the mcap crate: every channel, every message.
        let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
        let topics: Vec<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
        assert!(topics.contains(&"/tf".to_owned()));
        for t in JSON_TOPICS {
            assert!(topics.contains(&t.to_owned()), "{name}: no channel {t}");
        }
        let mut per: BTreeMap<String, usize> = BTreeMap::new();
        let expected = 1000 / logged.scenario.log_every;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let topic = m.channel.topic.clone();
            *per.entry(topic.clone()).or_default() += 1;
            if topic == "/tf" {
                assert_eq!(m.channel.schema.as_ref().unwrap().name, "foxglove.FrameTransforms");
                let tf = <foxglove::messages::FrameTransforms as foxglove::Decode>::decode(&m.data[..]).unwrap();
                // Every built body plus one rotor frame per drone, all finite.
                let n_bodies = (0..logged.model.bodies.len())
                    .filter(|&k| logged.plant.body_pose(k).is_some())
                    .count();
                assert_eq!(tf.transforms.len(), n_bodies + logged.model.n_drones());
                for f in &tf.transforms {
                    let p = f.translation.as_ref().unwrap();
                    let r = f.rotation.as_ref().unwrap();
                    assert!(f.parent_frame_id == "world" && !f.child_frame_id.is_empty());
                    assert!([p.x, p.y, p.z].iter().all(|v| v.is_finite()));
                    let n = r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w;
                    assert!((n - 1.0).abs() < 1e-9);
                }
            } else if topic == SCENE_TOPIC {
                assert_eq!(m.channel.schema.as_ref().unwrap().name, "foxglove.SceneUpdate");
                let sc = <foxglove::messages::SceneUpdate as foxglove::Decode>::decode(&m.data[..]).unwrap();
                // The robot and the reference-pose ghost at every update; the reference
                // path with the first one and then every PATH_REPEAT_PERIOD (1 s: once in
                // this 1 s flight).
                let first = per[&topic] == 1;
                let ids: Vec<&str> = sc.entities.iter().map(|e| e.id.as_str()).collect();
                let want: &[&str] = if first {
                    &["robot", "reference_pose", "reference_path", "rotor_thrust"]
                } else {
                    &["robot", "reference_pose", "rotor_thrust"]
                };
                assert_eq!(ids, want, "{name}: {topic}");
                let e = &sc.entities[0];
                assert!(sc.entities.iter().all(|e| e.frame_id == "world"));
                let ghost = &sc.entities[1].lines;
                assert_eq!(ghost.len(), 1);
                assert_eq!(
                    ghost[0].points.len(),
                    2 * fpr_core::geometry::robot_geometry(&logged.model).segments.len()
                );
                if first {
                    let want = if logged.model.n_spherical() > 0 { 1 } else { 2 };
                    assert_eq!(
                        sc.entities[2].lines.len(),
                        want,
                        "{name}: one strip per reference point"
                    );
                }
                // The mechanism, then one line list of arms per drone: every arm as long as
                // the model's rotor position (rigid frame), every point finite.
                let nd = logged.model.n_drones();
                assert_eq!(e.lines.len(), 1 + nd);
                assert!(!e.lines[0].points.is_empty() && e.lines[0].points.len() % 2 == 0);
                for (i, l) in e.lines[1..].iter().enumerate() {
                    assert_eq!(l.points.len(), 8);
                    for (j, pair) in l.points.chunks(2).enumerate() {
                        let d = ((pair[0].x - pair[1].x).powi(2)
                            + (pair[0].y - pair[1].y).powi(2)
                            + (pair[0].z - pair[1].z).powi(2))
                        .sqrt();
                        let want = logged.model.drones[i].rotors.positions[j].norm();
                        assert!((d - want).abs() < 1e-9, "{topic}: drone {i} arm {j}: {d} vs {want}");
                    }
                }
                for l in &e.lines {
                    assert!(l.points.iter().all(|p| [p.x, p.y, p.z].iter().all(|v| v.is_finite())));
                }
                let refs = if logged.model.n_spherical() > 0 { 1 } else { 2 };
                assert_eq!(e.spheres.len(), refs);
                assert_eq!(e.cylinders.len(), 4 * nd, "one disc per rotor");
                assert_eq!(e.arrows.len(), nd, "one thrust arrow per drone");
                assert_eq!(e.cubes.len(), usize::from(logged.scenario.floor.is_some()));
            } else {
                assert_eq!(m.channel.message_encoding, "json");
                let schema = m.channel.schema.as_ref().unwrap();
                assert_eq!(schema.encoding, "jsonschema");
                let s: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
                let fields = s["properties"].as_object().unwrap();
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                let obj = v.as_object().unwrap();
                assert!(!obj.is_empty(), "{topic}: empty message");
                assert_eq!(obj.len(), fields.len(), "{topic}: fields vs schema");
                for (k, x) in obj {
                    assert!(fields.contains_key(k), "{topic}: {k} not in the schema");
                    assert!(x.as_f64().is_some_and(f64::is_finite), "{topic}.{k} = {x}");
                }
            }
        }
        let experiment = logged.sensor.experiment.is_some();
        assert_eq!(
            topics.contains(&ESTIMATOR_TOPIC.to_owned()),
            experiment,
            "{name}: {topics:?}"
        );
        let all: Vec<&str> = ["/tf", SCENE_TOPIC]
            .into_iter()
            .chain(JSON_TOPICS)
            .chain(experiment.then_some(ESTIMATOR_TOPIC))
            .collect();
        for t in &all {
            assert_eq!(per.get(*t).copied().unwrap_or(0), expected, "{name}: messages on {t}");
        }
        assert_eq!(flight.messages as usize, expected * all.len());
    }
}

#[test]
fn logger_writes_to_a_file_too() {
    let sim = short("three_drones_thesis", 0.1, None);
    let dir = std::env::temp_dir().join(format!("fpr-sim-log-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("a.mcap");
    let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut l = Logger::new(f, &sim).unwrap();
    l.record(&sim).unwrap();
    l.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 8);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_shipped_scenario_loads_and_names_its_files() {
    let names: Vec<&str> = scenario::shipped_scenarios().collect();
    // Every file of scenarios/ is embedded.
    let on_disk = std::fs::read_dir(fpr_testkit::repo_path("scenarios"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "toml"))
        .count();
    assert_eq!(names.len(), on_disk);
    assert!(names.contains(&"reconfiguration_three_drones"));
    assert!(names.contains(&"two_drones_prototype_identification"));
    for n in names {
        let sc = Scenario::load(n).unwrap();
        assert_eq!(sc.name, n);
        Simulation::new(sc).unwrap();
    }
}

/// Log times: a channel's record describes the instant it is stamped with, so `/error`
/// at `τ` equals `/truth` at `τ` minus `/reference` at `τ` (the logger writes after the
/// step: the tick's channels are stamped at the tick, the plant's after the step).
#[test]
fn log_channels_are_stamped_with_the_instant_they_describe() {
    let mut sc = Scenario::load("three_drones_thesis").unwrap();
    sc.duration = Some(0.05);
    sc.log_every = 1;
    let mut sim = Simulation::new(sc).unwrap();
    let mut buf = Cursor::new(Vec::new());
    fpr_sim::run::fly(&mut sim, Some(&mut buf), false).unwrap();
    let bytes = buf.into_inner();
    let mut by: BTreeMap<(String, u64), serde_json::Value> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.message_encoding == "json" {
            by.insert(
                (m.channel.topic.clone(), m.log_time),
                serde_json::from_slice(&m.data).unwrap(),
            );
        }
    }
    let passive: Vec<String> = sim
        .model
        .passive_coordinates
        .iter()
        .map(|&c| sim.model.coordinates[c].clone())
        .collect();
    let mut checked = 0;
    for ((topic, t), err) in &by {
        if topic != "/error" {
            continue;
        }
        let (Some(truth), Some(reference)) = (by.get(&("/truth".into(), *t)), by.get(&("/reference".into(), *t)))
        else {
            continue;
        };
        // Field names: the metrics' (T4.6) and the reference's, in the order of the passive
        // coordinates (the JSON objects are read back as sorted maps).
        let e: Vec<f64> = sim
            .metrics
            .names
            .iter()
            .map(|n| err[n.as_str()].as_f64().unwrap())
            .collect();
        let r: Vec<f64> = sim
            .reference
            .names
            .iter()
            .map(|n| reference[n.as_str()].as_f64().unwrap())
            .collect();
        for (k, name) in passive.iter().enumerate() {
            let q = truth[name.as_str()].as_f64().unwrap();
            assert!(
                (e[k] - (q - r[k])).abs() < 1e-8,
                "t = {t} ns, {name}: error {} vs truth − reference {}",
                e[k],
                q - r[k]
            );
        }
        checked += 1;
    }
    // Every tick but the first (no truth record at t = 0) and the last.
    assert!(checked >= 48, "{checked} instants checked");
}

/// The robot without the pivot (`robots/two_drones_nopivot.toml`: `x_G` through the
/// common pitch θ, corrected E3.56, and `ψ` by drag moments) flown on its default
/// scenario, the thesis's §3.2.7 simulation (its parameters, l1 = l2 = 0.856 m), judged
/// like the robot with the pivot: the joint positions by the thesis's experiment bounds
/// (T4.6), the rest by bounds about 1.5× what it flies today (measured 2026-12-17,
/// printed by this test), so that a regression of its lateral laws shows. On the
/// prototype's replica it does not fit (its arms reach below the 0.45 m stands): the
/// set-up must refuse it rather than fly a robot started inside the floor.
#[test]
fn the_robot_without_pivot_flies_its_scenario_and_is_refused_where_it_does_not_fit() {
    let robot = scenario::robot_source("two_drones_nopivot").unwrap();
    assert_eq!(
        Scenario::default_for_robot("two_drones_nopivot"),
        Some("two_drones_thesis")
    );
    let mut sc = Scenario::load("two_drones_thesis").unwrap();
    sc.robot = robot.clone();
    let mut sim = Simulation::new(sc).unwrap();
    let r = fpr_sim::run::fly::<Cursor<Vec<u8>>>(&mut sim, None, false).unwrap();
    eprintln!("two_drones_nopivot on two_drones_thesis:\n{}", sim.metrics.table());
    assert!(r.healthy, "two_drones_nopivot diverged");
    assert_eq!(sim.model.name, "two_drones_nopivot");
    // Measured (seed 2, drone-pose sensing, ψ by the sliding mode of §3.2.5, 2026-12-18):
    // y, z means 0.28–0.88 mm, maxima 6.1–10.6 mm; x_G 1.16 / 3.70 mm; ψ 0.43 / 1.53 mrad;
    // θ 0.36 / 2.68 mrad; φ1, φ2 0.39–0.43 / 34–41 mrad.
    for c in ["y1", "z1", "y2", "z2"] {
        check(&sim, c, 0.0014, 0.016);
    }
    check(&sim, "x_G", 0.0017, 0.0056);
    check(&sim, "psi", 6.5e-4, 2.3e-3);
    check(&sim, "theta", 5.5e-4, 4e-3);
    for c in ["phi1", "phi2"] {
        check(&sim, c, 6.5e-4, 0.062);
    }
    // §3.2.6's finding: flying ψ by the drag moments saturates them (the robot's yaw
    // inertia, ~1 kg·m², against ~0.8 N·m per drone here). Today on 42 951 of 60 000
    // ticks, driven by the sensing noise through the sliding mode's K_s·sat(σ/ε): 0 ticks
    // with perfect sensing, and 0 with the PD on ψ instead (ψ 0.09 / 0.34 mrad then).
    let ticks = sim.ticks();
    eprintln!("yaw moments limited on {} of {ticks} ticks", sim.peaks.yaw_scaled_ticks);
    assert!(
        sim.peaks.yaw_scaled_ticks * 2 > ticks,
        "yaw moments limited on {} of {ticks} ticks",
        sim.peaks.yaw_scaled_ticks
    );
    let mut replica = Scenario::load("experiment_54s_low").unwrap();
    replica.robot = robot;
    match Simulation::new(replica) {
        Err(e @ fpr_sim::sim::SetupError::StartsInFloor { .. }) => {
            let m = e.to_string();
            eprintln!("{m}");
            assert!(
                m.contains("experiment_54s_low") && m.contains("two_drones_nopivot") && m.contains("inside the floor"),
                "{m}"
            );
        }
        Err(e) => panic!("refused for another reason: {e}"),
        Ok(_) => panic!("two_drones_nopivot accepted on the prototype's replica, inside the floor"),
    }
}

/// `[sensing] mode = "perfect"` (README, scenario files): the controller sees the
/// plant's true state, bit for bit, at every tick — `q`, `q̇` and the drones' `η`, `η̇`.
/// The same scenario in the thesis mode must differ (its ±1e-2 noise), so a "perfect"
/// mode that fell back to the default noise fails; and the perfect flight must track at
/// least as well as the noisy one.
#[test]
fn perfect_sensing_hands_the_controller_the_true_state() {
    let dir = fpr_testkit::repo_path("scenarios");
    for name in ["three_drones_thesis", "two_drones_thesis"] {
        let text = std::fs::read_to_string(dir.join(format!("{name}.toml"))).unwrap();
        let perfect_text = text
            .replace("mode = \"thesis\"", "mode = \"perfect\"")
            .replace("mode = \"drone_poses\"", "mode = \"perfect\"")
            .lines()
            .filter(|l| !l.starts_with("noise ="))
            .collect::<Vec<_>>()
            .join("\n");
        assert_ne!(perfect_text, text, "{name}: the mode line was not found");
        let mut runs = Vec::new();
        for (mode, t) in [("perfect", &perfect_text), ("thesis", &text)] {
            let mut sc = Scenario::parse(t, name, Some(&dir)).unwrap();
            sc.duration = Some(3.0);
            let mut sim = Simulation::new(sc).unwrap();
            let mut max_dev: f64 = 0.0;
            let mut max_err_dev: f64 = 0.0;
            while !sim.done() {
                let truth = sim.plant.state().clone();
                sim.step();
                // The errors "as measured" (on the estimate; the model's centre of mass for
                // x_G) against the true ones (the plant's centre of mass): equal when the
                // estimate is the truth.
                if mode == "perfect" {
                    for (a, b) in sim.measured_errors.iter().zip(&sim.errors) {
                        max_err_dev = max_err_dev.max((a - b).abs());
                    }
                }
                let m = &sim.sensor.measurement;
                let pairs = [
                    (&m.q, &truth.q),
                    (&m.qd, &truth.qd),
                    (&m.eta, &truth.eta),
                    (&m.eta_dot, &truth.eta_dot),
                ];
                for (got, want) in pairs {
                    assert_eq!(got.len(), want.len(), "{name} {mode}");
                    for (a, b) in got.iter().zip(want) {
                        max_dev = max_dev.max((a - b).abs());
                    }
                }
            }
            eprintln!(
                "{name}, {mode} sensing: max |measured − true| = {max_dev:.3e}; tracking errors as measured − true: {max_err_dev:.3e}"
            );
            match mode {
                "perfect" => {
                    let mm = sim
                        .measured_metrics
                        .as_ref()
                        .expect("measured errors with perfect sensing");
                    assert_eq!(mm.count, sim.metrics.count);
                    assert!(max_err_dev < 1e-12, "{name}: {max_err_dev}");
                }
                _ => assert_eq!(
                    sim.measured_metrics.is_none(),
                    matches!(sim.scenario.sensing, fpr_sim::sensing::Sensing::Thesis { .. }),
                    "{name}: errors as measured for every mode but thesis (whose measurement is q itself plus noise)"
                ),
            }
            runs.push((max_dev, sim.metrics.clone()));
        }
        assert_eq!(
            runs[0].0, 0.0,
            "{name}: perfect sensing differs from the truth by {}",
            runs[0].0
        );
        assert!(
            runs[1].0 > 5e-3,
            "{name}: the thesis mode shows no noise ({})",
            runs[1].0
        );
        let mean = |m: &fpr_sim::sim::Metrics| m.sum.iter().sum::<f64>();
        assert!(
            mean(&runs[0].1) <= mean(&runs[1].1),
            "{name}: perfect sensing tracks worse than noisy sensing"
        );
    }
}
