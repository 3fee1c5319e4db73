//! Scenario pushes (`[[push]]`) and the external-wrench observer in the closed loop
//! (`[observer]`), logged on `/external_wrench` and read back from the MCAP file.
//!
//! References independent of the observer: the push the scenario file declares (5 N
//! along x on the platform over [6, 7.5) s, also logged as the plant's truth), and the
//! first-order lag `1 − e^{−K_o t}` the observer's residual follows after a step.

use fpr_sim::log::EXTERNAL_WRENCH_TOPIC;
use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;

/// Flies the scenario `name` with its log into a temporary file; returns the log read back.
fn fly_logged(name: &str) -> fpr_sim::log_read::LogRead {
    let sc = Scenario::load(name).unwrap();
    let mut sim = Simulation::new(sc).unwrap();
    let dir = std::env::temp_dir().join(format!("fpr-sim-push-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("push.mcap");
    let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let flight = fpr_sim::run::fly(&mut sim, Some(f), false).unwrap();
    assert!(flight.healthy);
    assert!(sim.observer.as_ref().unwrap().refused == 0);
    let log = fpr_sim::log_read::read(&path, false, "").unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    log
}

/// `push_two_drones`: the prototype on the experiment's sensing (the observer on the EKFs'
/// estimate, the whole tree), 5 N along y on body B1 over [10, 11.5) s, read back from the
/// MCAP file. The truth is the scenario's push. The sensing noise reaches the estimate
/// through `K_o`: judged are the mean error over the push from 0.3 s in (within 5 % of
/// the push, issue 17's figure), over the free second before it, and the largest errors
/// (logged every 10 ticks), bounded at about 1.5× what the flight gives today
/// (2026-12-18: means 0.054 N free, 0.021 N pushed; maxima 0.78 N free, 0.92 N pushed —
/// issue 17's 0.2 N in free flight is not met on this sensing: the motion-capture
/// velocity noise through K_o = 15 /s). A deliberate bug — the scenario's observer on the
/// decoupled model — fails the maxima (2.7 N free, 6.3 N pushed: the drones' off-pivot
/// inertia, as they tilt, reads as an external force).
#[test]
fn two_drones_push_on_the_experiments_sensing_is_estimated() {
    let log = fly_logged("push_two_drones");
    let ch = log.topic(EXTERNAL_WRENCH_TOPIC).expect("no /external_wrench channel");
    let get = |n: &str| ch.field(n).unwrap_or_else(|| panic!("no field {n}: {:?}", ch.fields()));
    let (fx, fy, fz) = (get("force_x"), get("force_y"), get("force_z"));
    let (tx, ty, tz) = (get("true_force_x"), get("true_force_y"), get("true_force_z"));
    let (t_on, t_off) = (10.0, 11.5);
    let (mut free, mut push) = (vec![], vec![]);
    for (k, &t) in ch.t.iter().enumerate() {
        let want = if t > t_on + 1e-6 && t < t_off + 0.5e-3 {
            5.0
        } else {
            0.0
        };
        assert!(
            tx[k].abs() < 1e-9 && (ty[k] - want).abs() < 1e-9 && tz[k].abs() < 1e-9,
            "truth at {t} s: [{}, {}, {}] N, the scenario says [0, {want}, 0]",
            tx[k],
            ty[k],
            tz[k]
        );
        let e = [fx[k] - tx[k], fy[k] - ty[k], fz[k] - tz[k]];
        if (9.0..t_on).contains(&t) {
            free.push(e);
        }
        if t >= t_on + 0.3 && t < t_off {
            push.push(e);
        }
    }
    let stats = |v: &[[f64; 3]]| {
        let n = v.len() as f64;
        let mean: Vec<f64> = (0..3).map(|i| v.iter().map(|e| e[i]).sum::<f64>() / n).collect();
        let max = v
            .iter()
            .map(|e| (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt())
            .fold(0.0, f64::max);
        (mean, max)
    };
    let (free_mean, free_max) = stats(&free);
    let (push_mean, push_max) = stats(&push);
    eprintln!(
        "push_two_drones from the MCAP log: f̂ − F free flight mean {free_mean:.3?} N, max |.| {free_max:.3} N; \
         from 0.3 s after the push mean {push_mean:.3?} N, max |.| {push_max:.3} N ({} records)",
        push.len()
    );
    assert!(push.len() > 100 && free.len() > 50);
    let norm = |m: &[f64]| (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
    assert!(norm(&free_mean) < 0.08, "free flight mean {free_mean:?} N");
    assert!(
        norm(&push_mean) < 0.05 * 5.0,
        "mean error during the push {push_mean:?} N"
    );
    assert!(free_max < 1.2, "{free_max}");
    assert!(push_max < 1.4, "{push_max}");
}

#[test]
fn logged_estimate_follows_the_logged_push() {
    let log = fly_logged("push_three_drones");
    let ch = log.topic(EXTERNAL_WRENCH_TOPIC).expect("no /external_wrench channel");
    let get = |n: &str| ch.field(n).unwrap_or_else(|| panic!("no field {n}: {:?}", ch.fields()));
    let (fx, fy, fz) = (get("force_x"), get("force_y"), get("force_z"));
    let (tx, ty, tz) = (get("true_force_x"), get("true_force_y"), get("true_force_z"));
    let (gain, f_push, t_on, t_off) = (15.0, 5.0, 6.0, 7.5);
    let (mut free_max, mut push_max, mut after_max, mut lag_err): (f64, f64, f64, f64) = (0.0, 0.0, 0.0, 0.0);
    let mut n_push = 0;
    for (k, &t) in ch.t.iter().enumerate() {
        // The truth is the scenario's push over the step that ended at t.
        let want = if t > t_on + 1e-6 && t < t_off + 0.5e-3 {
            f_push
        } else {
            0.0
        };
        assert!(
            (tx[k] - want).abs() < 1e-9 && ty[k].abs() < 1e-9 && tz[k].abs() < 1e-9,
            "truth at {t} s: [{}, {}, {}] N, the scenario says [{want}, 0, 0]",
            tx[k],
            ty[k],
            tz[k]
        );
        let err = ((fx[k] - tx[k]).powi(2) + (fy[k] - ty[k]).powi(2) + (fz[k] - tz[k]).powi(2)).sqrt();
        if (5.0..t_on).contains(&t) {
            free_max = free_max.max(err);
        }
        if t >= t_on + 0.3 && t < t_off {
            push_max = push_max.max(err);
            n_push += 1;
        }
        if t >= t_off + 0.3 {
            after_max = after_max.max(err);
        }
        // The first 0.2 s of the step: the closed-form lag (the push acts from t_on).
        if t > t_on && t < t_on + 0.2 {
            let lag = f_push * (1.0 - (-gain * (t - t_on)).exp());
            lag_err = lag_err.max((fx[k] - lag).abs());
        }
    }
    eprintln!(
        "push_three_drones from the MCAP log: |f̂ − F| free flight max {free_max:.3} N, from 0.3 s after the push {push_max:.3} N \
         ({n_push} records), from 0.3 s after the release {after_max:.3} N; |f̂_x − 5(1 − e^(−K_o t))| over the first 0.2 s {lag_err:.3} N"
    );
    assert!(n_push > 100, "{n_push}");
    // The bounds of tests/wrench_observer.rs (same robot, push and observer): 0.2 N in free
    // flight, 5 % of the push from 0.3 s on.
    assert!(free_max < 0.2, "{free_max}");
    assert!(push_max < 0.05 * f_push, "{push_max}");
    assert!(after_max < 0.05 * f_push, "{after_max}");
    // Measured 4e-4 N (the core test's 7e-4 relative); 0.02 N leaves room for rounding only.
    assert!(lag_err < 0.02, "{lag_err}");
    // The generalized force: τ̂_e on q_p against J_vᵀ F at the true q.
    let m = fpr_core::parse::load(fpr_testkit::repo_path("robots/three_drones.toml"))
        .unwrap()
        .0;
    for &c in &m.passive_coordinates {
        let name = &m.coordinates[c];
        let (est, truth) = (get(&format!("tau_{name}")), get(&format!("true_tau_{name}")));
        let worst =
            ch.t.iter()
                .enumerate()
                .filter(|(_, t)| **t >= t_on + 0.3 && **t < t_off)
                .map(|(k, _)| (est[k] - truth[k]).abs())
                .fold(0.0, f64::max);
        assert!(worst < 0.25, "tau_{name}: {worst}");
    }
}

/// The shipped push scenario without its `[observer]` and `[[push]]` sections, plus
/// `extra`: the error of parsing or of setting it up.
fn parse_err(extra: &str) -> String {
    let base = fpr_sim::scenario::embedded("scenarios", "push_three_drones").unwrap();
    let dir = fpr_testkit::repo_path("scenarios");
    let body: String = base
        .split("[[push]]")
        .next()
        .unwrap()
        .split("[observer]")
        .next()
        .unwrap()
        .to_owned();
    let text = format!("{body}\n{extra}\n");
    match Scenario::parse(&text, "bad.toml", Some(&dir)) {
        Err(e) => e.to_string(),
        Ok(sc) => match Simulation::new(sc) {
            Err(e) => {
                assert_eq!(e.file(), Some("push_three_drones"), "{e}");
                e.to_string()
            }
            Ok(_) => panic!("accepted: {extra}"),
        },
    }
}

#[test]
fn bad_pushes_and_observers_are_refused_with_file_field_and_value() {
    let push = |body: &str, force: &str, from: &str, until: &str| {
        format!("[[push]]\nbody = \"{body}\"\nforce = {force}\nfrom = {from}\nuntil = {until}\n")
    };
    let cases = [
        (
            push("Q", "[1.0, 0.0, 0.0]", "1.0", "2.0"),
            vec!["push_three_drones", "push[0].body", "\"Q\"", "P"],
        ),
        (
            push("P", "[1.0, 0.0, 0.0]", "2.0", "1.0"),
            vec!["bad.toml", "push[0]", "from = 2", "until = 1"],
        ),
        (
            push("P", "[1.0, 0.0, 0.0]", "-1.0", "1.0"),
            vec!["bad.toml", "push[0]", "from = -1"],
        ),
        (
            push("P", "[1.0, 0.0, 0.0]", "nan", "1.0"),
            vec!["bad.toml", "push[0]", "NaN"],
        ),
        (
            push("P", "[nan, 0.0, 0.0]", "1.0", "2.0"),
            vec!["bad.toml", "push[0].force", "NaN"],
        ),
        (
            push("P", "[1.0, 0.0, 0.0]", "1.0", "3.0") + &push("P", "[1.0, 0.0, 0.0]", "2.0", "4.0"),
            vec!["bad.toml", "push", "overlap", "[1, 3)", "[2, 4)"],
        ),
        (
            "[observer]\nmodel = \"kalman\"".to_owned(),
            vec!["bad.toml", "observer.model", "kalman"],
        ),
        (
            "[observer]\ngain = -1.0".to_owned(),
            vec!["bad.toml", "observer.gain", "-1"],
        ),
        (
            "[observer]\ngain = nan".to_owned(),
            vec!["bad.toml", "observer.gain", "NaN"],
        ),
        (
            "[observer]\npoint = { body = \"tool\" }".to_owned(),
            vec!["push_three_drones", "observer.point.body", "tool"],
        ),
        (
            "[observer]\npoint = { body = \"P\", offset = [0.0, inf, 0.0] }".to_owned(),
            vec!["bad.toml", "observer.point.offset", "inf"],
        ),
        // Spherical drones: the full model does not apply.
        (
            "[observer]\nmodel = \"full\"".to_owned(),
            vec!["push_three_drones", "observer.model", "full"],
        ),
    ];
    for (extra, words) in cases {
        let e = parse_err(&extra);
        for w in &words {
            assert!(e.contains(w), "{extra}: {e:?} lacks {w:?}");
        }
    }
}
