//! `fpr identify` (thesis §4.2): acceptance on simulated flights of one Pelican with the
//! experiment's sensors, against the plant's parameters as the thesis gives them (T4.1,
//! written in robots/pelican_single.toml; the k_t scale of the scenario) — numbers
//! typed here, not computed by the code under test — and the typed errors on bad input.

use fpr_core::identification::drone::DRONE_PARAMETERS;
use fpr_sim::identify::{
    AccelBias, ConsistentSolver, DataSource, IdentMethod, IdentifyError, IdentifyOptions, Status, identify,
};
use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fpr-identify-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Flies `scenario` (optionally shortened, with another trajectory text) and logs it.
fn fly(scenario: &str, duration: Option<f64>, trajectory: Option<&str>, sensors: bool, out: &Path) {
    fly_with(scenario, duration, trajectory, sensors, out, |_| {});
}

fn fly_with(
    scenario: &str,
    duration: Option<f64>,
    trajectory: Option<&str>,
    sensors: bool,
    out: &Path,
    edit: impl Fn(&mut Scenario),
) {
    let mut sc = Scenario::load(scenario).unwrap();
    edit(&mut sc);
    if let Some(d) = duration {
        sc.duration = Some(d);
    }
    if let Some(t) = trajectory {
        sc.trajectory.text = t.to_owned();
    }
    sc.log_sensors = sensors;
    let mut sim = Simulation::new(sc).unwrap();
    let f = std::io::BufWriter::new(std::fs::File::create(out).unwrap());
    let r = fpr_sim::run::fly(&mut sim, Some(f), false).unwrap();
    assert!(r.healthy, "{scenario}: the flight diverged");
}

/// The 60 s identification flight (shared by the tests of this file).
fn flight() -> &'static Path {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        let p = tmp("shared").join("identification.mcap");
        fly("pelican_identification", None, None, true, &p);
        p
    })
}

/// The plant's parameters: T4.1 as written in robots/pelican_single.toml (F_d at D),
/// true k_t = the file's 1.43e-5 × the scenario's kt_scale 1.02.
const K_T: f64 = 1.43e-5 * 1.02;
const MX: f64 = 9.63e-3;
const MY: f64 = 2.18e-2;
const MZ: f64 = -0.160;
const XX: f64 = 3.65e-2;
const YY: f64 = 3.25e-2;

fn value(id: &fpr_sim::identify::Identification, name: &str) -> Option<f64> {
    id.parameters
        .iter()
        .find(|p| p.name == name)
        .and_then(|p| p.estimate.map(|e| e.0))
}

fn check_acceptance(id: &fpr_sim::identify::Identification, what: &str) {
    print!("{what}\n{}", id.tables());
    let kt = value(id, "k_t").expect("k_t identified");
    assert!((kt / K_T - 1.0).abs() < 5e-3, "{what}: k_t {kt:e} vs {K_T:e}");
    // 5 % (the issue's bound). MY was 5.75 % off (6 σ) while the unidentified ZZ was
    // set to zero (§4.2.4) instead of the file's value (see fpr_sim::identify, step 7).
    for (n, truth, tol) in [
        ("MX", MX, 0.05),
        ("MY", MY, 0.05),
        ("MZ", MZ, 0.05),
        ("XX", XX, 0.05),
        ("YY", YY, 0.05),
    ] {
        let v = value(id, n).unwrap_or_else(|| panic!("{what}: {n} not identified"));
        assert!((v / truth - 1.0).abs() < tol, "{what}: {n} = {v:e} vs {truth:e}");
    }
    // E4.25: the yaw axis is not excited, ZZ and k_d are not identifiable.
    for n in ["ZZ", "k_d"] {
        let p = id.parameters.iter().find(|p| p.name == n).unwrap();
        assert!(
            p.estimate.is_none() && p.status != Status::Identified,
            "{what}: {n} reported {:?}",
            p.status
        );
    }
}

/// The 60 s flight (seed 41, thesis sensing figures), motion capture route, TLS.
#[test]
fn mocap_identification_recovers_the_plant() {
    let mut o = IdentifyOptions::new(flight(), "pelican_single");
    o.source = DataSource::Mocap;
    let id = identify(&o).unwrap();
    check_acceptance(&id, "mocap, TLS");
    // Residuals per direction: F_z within a few % of the thrust (T4.1: 1.82 %).
    assert!(id.residuals[2].relative_pct < 5.0, "{:?}", id.residuals[2]);
    let mut o = IdentifyOptions::new(flight(), "pelican_single");
    o.method = IdentMethod::Wtls;
    check_acceptance(&identify(&o).unwrap(), "mocap, WTLS");
}

/// The accelerometer bias the log's IMU had: the constant bias [`Sensors::new`] draws
/// for the sensors logged by `fpr fly` (`ExperimentSensing::default()`, seed = the
/// scenario's + 1, sim.rs), read from the simulator's truth — independent of the code
/// under test (it never sees it). The random walk (1e-3 m/s³/√Hz, ≈ 0.008 m/s² after
/// 60 s) is not included.
fn true_accel_bias(scenario_seed: u64) -> nalgebra::Vector3<f64> {
    let f = fpr_sim::sensing::ExperimentSensing::default();
    let params = fpr_sim::sensors::SensorParams {
        imu: f.imu,
        mocap: f.mocap,
        seed: scenario_seed.wrapping_add(1),
    };
    fpr_sim::sensors::Sensors::new(1, params, 0.0)
        .unwrap()
        .truth(0)
        .accel_bias
}

/// The six identified parameters' errors against the plant, %, in one line.
fn error_line(id: &fpr_sim::identify::Identification) -> String {
    let err = |n: &str, t: f64| value(id, n).map_or(f64::NAN, |v| 100.0 * (v / t - 1.0));
    format!(
        "error % k_t {:+.2} MX {:+.2} MY {:+.2} MZ {:+.2} XX {:+.2} YY {:+.2}",
        err("k_t", K_T),
        err("MX", MX),
        err("MY", MY),
        err("MZ", MZ),
        err("XX", XX),
        err("YY", YY)
    )
}

/// The IMU route's acceptance: k_t within 1 %, MX, MY, MZ, XX, YY within 5 %, and, when
/// estimated, the bias within 0.02 m/s² + 3σ of the simulator's `truth` (a few σ, and the
/// random walk, not in this truth) and k_t within 3 of its σ (which then includes the
/// bias's).
fn assert_imu_acceptance(id: &fpr_sim::identify::Identification, truth: &nalgebra::Vector3<f64>, what: &str) {
    let kt = value(id, "k_t").unwrap_or_else(|| panic!("{what}: k_t not identified"));
    assert!((kt / K_T - 1.0).abs() < 0.01, "{what}: k_t {kt:e} vs {K_T:e}");
    for (n, t) in [("MX", MX), ("MY", MY), ("MZ", MZ), ("XX", XX), ("YY", YY)] {
        let v = value(id, n).unwrap_or_else(|| panic!("{what}: {n} not identified"));
        assert!((v / t - 1.0).abs() < 0.05, "{what}: {n} = {v:e} vs {t:e}");
    }
    if let Some(b) = id.accel_bias.as_ref()
        && let Some(sg) = b.sigma
    {
        // σ honest with the bias estimated: k_t's includes the bias's uncertainty
        // (propagated; without it, seed 41 gave k_t +0.20 % at σ 0.06 %, 3.3σ).
        let p = id.parameters.iter().find(|p| p.name == "k_t").unwrap();
        let (v, s, _) = p.estimate.unwrap();
        assert!((v - K_T).abs() < 3.0 * s, "{what}: k_t {v:e} ± {s:e} vs {K_T:e}");
        let inside = [("MX", MX), ("MY", MY), ("MZ", MZ), ("XX", XX), ("YY", YY)]
            .iter()
            .filter(|(n, t)| {
                let e = id.parameters.iter().find(|p| p.name == *n).unwrap().estimate.unwrap();
                (e.0 - t).abs() < 3.0 * e.1
            })
            .count();
        println!(
            "{what}: k_t within 3σ ({:.2}σ), {inside} of MX..YY within 3σ",
            (v - K_T) / s
        );
        for k in 0..3 {
            assert!(
                (b.value[k] - truth[k]).abs() < 0.02 + 3.0 * sg[k],
                "{what}, bias axis {k}: {} ± {} vs {}",
                b.value[k],
                sg[k],
                truth[k]
            );
        }
    }
}

/// The IMU route on the same flight (issue 12). Without a bias term (the thesis's
/// E4.9, `--accel-bias none`) the accelerometer's constant bias is read as thrust
/// (`b_z` → `k_t`) and, through `ms × f` in the moment rows (`MZ b_y` in `m_x`, `MZ b_x`
/// in `m_y`), as first moments: k_t −5.6 %, MY +7.7 %. With the true bias subtracted
/// (the evidence that it is the cause) and with the bias estimated from the log (the
/// fix, [`AccelBias::Estimate`], the default), the acceptance of the mocap route holds
/// except k_t within 1 % (the IMU route's k_t is separated from `b_z` by the thrust's
/// variation only).
#[test]
fn imu_identification_estimates_the_accelerometer_bias() {
    let truth = true_accel_bias(41);
    let run = |bias: AccelBias, method: IdentMethod, what: &str| {
        let mut o = IdentifyOptions::new(flight(), "pelican_single");
        o.source = DataSource::Imu;
        o.accel_bias = bias;
        o.method = method;
        let id = identify(&o).unwrap();
        print!("{what}\n{}", id.tables());
        println!("{what}: {}\n", error_line(&id));
        id
    };
    println!("true accelerometer bias {truth:?} m/s^2");
    let none = run(AccelBias::None, IdentMethod::Tls, "imu, no bias term");
    // Before the fix: the bias's signature (k_t off by about b_z / g).
    let kt = value(&none, "k_t").unwrap();
    assert!((kt / K_T - 1.0).abs() > 0.02, "k_t {kt:e}: the bias no longer shows");
    for (bias, method, what) in [
        (AccelBias::Known(truth), IdentMethod::Tls, "imu, true bias subtracted"),
        (AccelBias::Estimate, IdentMethod::Tls, "imu, bias estimated"),
        (AccelBias::Estimate, IdentMethod::Wtls, "imu, bias estimated, WTLS"),
    ] {
        let id = run(bias, method, what);
        assert_imu_acceptance(&id, &truth, what);
        assert!(id.residuals[2].relative_pct < 5.0, "{:?}", id.residuals[2]);
    }
}

/// The IMU route's bias estimate on other seeds (other noise, other biases drawn by the
/// sensors): with the bias term, k_t within 1 %, MX, MY, MZ, XX, YY within 5 % and the
/// bias within 0.02 m/s² + 3σ of the simulator's; the errors without it are printed
/// (measured: k_t +0.4 … +2.1 %, MY −3.6 … +11.4 %, MX 105 % or not identified).
#[test]
fn imu_accelerometer_bias_on_other_seeds() {
    let dir = tmp("imu-seeds");
    let one = |seed: u64| {
        let p = dir.join(format!("seed{seed}.mcap"));
        fly_with("pelican_identification", None, None, true, &p, |sc| sc.seed = seed);
        let mut o = IdentifyOptions::new(&p, "pelican_single");
        o.source = DataSource::Imu;
        let with = identify(&o).unwrap();
        o.accel_bias = AccelBias::None;
        let without = identify(&o).unwrap();
        std::fs::remove_file(&p).unwrap();
        (seed, with, without)
    };
    let runs: Vec<_> = std::thread::scope(|s| {
        let h: Vec<_> = [[2001u64, 2003], [2002, 2004]]
            .into_iter()
            .map(|seeds| s.spawn(move || seeds.map(one)))
            .collect();
        h.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    for (seed, with, without) in &runs {
        let truth = true_accel_bias(*seed);
        println!("seed {seed}, bias none: {}", error_line(without));
        println!("seed {seed}, bias estimated: {}", error_line(with));
        let b = with.accel_bias.as_ref().unwrap();
        println!("seed {seed}: bias {:?} ± {:?}, truth {:?}", b.value, b.sigma, truth);
        assert!(b.sigma.is_some(), "seed {seed}: the bias was estimated");
        assert_imu_acceptance(with, &truth, &format!("seed {seed}"));
    }
}

/// Cross-validation (T4.4) on the second trajectory: the identified model explains the
/// other flight about as well as its own.
#[test]
fn cross_validation_on_a_second_flight() {
    let v = tmp("validate").join("validation.mcap");
    fly("pelican_validation", None, None, true, &v);
    let mut o = IdentifyOptions::new(flight(), "pelican_single");
    o.validate = Some(v);
    let id = identify(&o).unwrap();
    print!("{}", id.tables());
    let val = id.validation.as_ref().unwrap();
    assert!(val[2].relative_pct < 5.0, "F_z on the validation flight: {:?}", val[2]);
    for k in 0..5 {
        assert!(
            val[k].rms < 3.0 * id.residuals[k].rms + 1e-3,
            "direction {k}: {:?} vs {:?}",
            val[k],
            id.residuals[k]
        );
    }
}

/// `--out`: the identified robot file loads and carries the identified values.
#[test]
fn identified_robot_file_loads_with_the_values() {
    let d = tmp("out");
    let out = d.join("identified.toml");
    let o = IdentifyOptions::new(flight(), "pelican_single");
    let id = fpr_sim::identify::run(&o, Some(&out)).unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains("k_t identified, sigma") && text.contains("ZZ kept from the input file"),
        "{text}"
    );
    let (m, _) = fpr_core::parse::load(&out).unwrap();
    let p = fpr_sim::identify::drone_parameters(&m, 0);
    for k in 0..11 {
        assert!(
            (p.chi[k] - id.chi[k]).abs() <= 1e-9 * id.chi[k].abs().max(1e-6),
            "parameter {k}: {} written, {} identified",
            p.chi[k],
            id.chi[k]
        );
    }
    // The values not identified are the input's (T4.1's file values, typed here).
    assert!((p.chi[1] - 5e-7).abs() < 1e-15 && (p.chi[7] - 7.339e-3).abs() < 1e-9);
}

/// The battery drift: `--window 10` follows the true k_t within 1 %.
#[test]
fn windowed_kt_follows_the_battery_drift() {
    let p = tmp("drift").join("drift.mcap");
    fly("pelican_identification_drift", None, None, true, &p);
    let mut o = IdentifyOptions::new(&p, "pelican_single");
    o.window = Some(10.0);
    let id = identify(&o).unwrap();
    print!("{}", id.tables());
    let w = id.windows.as_ref().unwrap();
    assert!(w.len() >= 8, "{} windows", w.len());
    for r in w {
        // Truth typed here: 1.43e-5 × 1.02 × (1 − 0.06 t / 60).
        let truth = 1.43e-5 * 1.02 * (1.0 - 0.06 * r.t_mid / 60.0);
        assert!(
            (r.k_t / truth - 1.0).abs() < 0.01,
            "t = {}: k_t {:e} vs {truth:e}",
            r.t_mid,
            r.k_t
        );
    }
    // The first and last windows differ by most of the 6 % drift.
    let drop = 1.0 - w.last().unwrap().k_t / w[0].k_t;
    assert!(drop > 0.03, "drop {drop}");
}

#[test]
fn a_log_without_the_sensor_channels_is_refused_naming_the_channel() {
    let p = tmp("nochannel").join("plain.mcap");
    fly("pelican_identification", Some(0.5), None, false, &p);
    let e = identify(&IdentifyOptions::new(&p, "pelican_single")).unwrap_err();
    assert!(matches!(e, IdentifyError::MissingChannel { .. }), "{e:?}");
    let s = e.to_string();
    assert!(s.contains("/rotor_commands") && s.contains("sensors = true"), "{s}");
}

#[test]
fn a_hover_is_too_little_excitation() {
    let traj = r#"name = "hover"
coordinates = ["x", "y", "z"]
[[waypoint]]
t = 0
q = [0, 0, 1.5]
[[waypoint]]
t = 20
q = [0, 0, 1.5]
"#;
    let p = tmp("hover").join("hover.mcap");
    // A still hover: the controller sees the true state (no measurement noise to stir it).
    fly_with("pelican_identification", Some(20.0), Some(traj), true, &p, |sc| {
        sc.sensing = fpr_sim::sensing::Sensing::Perfect;
    });
    let e = identify(&IdentifyOptions::new(&p, "pelican_single")).unwrap_err();
    let IdentifyError::TooLittleExcitation { condition, .. } = &e else {
        panic!("{e:?}");
    };
    let s = e.to_string();
    assert!(
        s.contains("condition number") && s.contains("more exciting"),
        "{s} ({condition})"
    );
    // The IMU route: the bias's z component is not told from k_t without thrust changes.
    let mut o = IdentifyOptions::new(&p, "pelican_single");
    o.source = DataSource::Imu;
    let e = identify(&o).unwrap_err();
    let IdentifyError::BiasNotSeparable { sigma, limit, .. } = &e else {
        panic!("{e:?}");
    };
    println!("{e}");
    assert!(sigma[2] > *limit, "{sigma:?}");
    assert!(e.to_string().contains("accelerometer bias"), "{e}");
}

#[test]
fn robot_and_log_mismatch_and_unknown_drones_are_refused() {
    let p = tmp("mismatch").join("short.mcap");
    fly("pelican_identification", Some(3.0), None, true, &p);
    let mut o = IdentifyOptions::new(&p, "two_drones_prototype");
    let e = identify(&o).unwrap_err();
    assert!(matches!(e, IdentifyError::DroneRequired { .. }), "{e:?}");
    o.drone = Some("D1".into());
    let e = identify(&o).unwrap_err();
    let s = e.to_string();
    assert!(
        matches!(e, IdentifyError::DroneNotInLog { .. }) && s.contains("D1") && s.contains("pelican_single"),
        "{s}"
    );
    o.drone = Some("D7".into());
    let s = identify(&o).unwrap_err().to_string();
    assert!(s.contains("D7") && s.contains("D1, D2"), "{s}");
    let o = IdentifyOptions::new(&p, "no_such_robot.toml");
    assert!(matches!(identify(&o).unwrap_err(), IdentifyError::Robot { .. }));
    let o = IdentifyOptions::new(p.with_extension("missing"), "pelican_single");
    assert!(matches!(identify(&o).unwrap_err(), IdentifyError::Log { .. }));
}

/// A log written by hand: `/rotor_commands` at 1 kHz and `/mocap` at 250 Hz for drone P,
/// with `edit` applied to the mocap rows (row index, JSON object).
fn handmade(path: &Path, edit: impl Fn(usize, &mut BTreeMap<String, serde_json::Value>)) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(f).unwrap();
    let meta = BTreeMap::new();
    let s = w.add_schema("j", "jsonschema", b"{}").unwrap();
    let cmd = w.add_channel(s, "/rotor_commands", "json", &meta).unwrap();
    let moc = w.add_channel(s, "/mocap", "json", &meta).unwrap();
    let mut write = |ch: u16, seq: u32, t: f64, v: &BTreeMap<String, serde_json::Value>| {
        let ns = (t * 1e9) as u64;
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: seq,
            log_time: ns,
            publish_time: ns,
        };
        w.write_to_known_channel(&h, &serde_json::to_vec(v).unwrap()).unwrap();
    };
    for k in 0..5000u32 {
        let t = k as f64 * 1e-3;
        let mut v = BTreeMap::new();
        for j in 1..=4 {
            v.insert(format!("P_cmd_{j}"), serde_json::json!(540.0));
            v.insert(format!("P_omega_{j}"), serde_json::json!(540.0));
        }
        write(cmd, k, t, &v);
        if k % 4 == 0 {
            let row = (k / 4) as usize;
            let mut v = BTreeMap::new();
            v.insert("drone".into(), serde_json::json!(0));
            v.insert("stamp".into(), serde_json::json!(t));
            for f in ["x", "y", "psi", "theta", "phi"] {
                v.insert(f.into(), serde_json::json!(0.01 * (t * 3.0).sin()));
            }
            v.insert("z".into(), serde_json::json!(1.5));
            edit(row, &mut v);
            write(moc, k / 4, t, &v);
        }
    }
    w.finish().unwrap();
}

#[test]
fn nan_and_out_of_order_rows_are_named() {
    let d = tmp("rows");
    let p = d.join("nan.mcap");
    handmade(&p, |row, v| {
        if row == 321 {
            v.insert("theta".into(), serde_json::Value::Null);
        }
    });
    let e = identify(&IdentifyOptions::new(&p, "pelican_single")).unwrap_err();
    assert_eq!(
        e,
        IdentifyError::NonFinite {
            file: p.display().to_string(),
            topic: "/mocap",
            row: 321,
            field: "theta".into()
        }
    );
    assert!(e.to_string().contains("/mocap, row 321: `theta`"), "{e}");
    let p = d.join("order.mcap");
    handmade(&p, |row, v| {
        if row == 700 {
            v.insert("stamp".into(), serde_json::json!(0.5));
        }
    });
    let e = identify(&IdentifyOptions::new(&p, "pelican_single")).unwrap_err();
    assert!(
        matches!(
            e,
            IdentifyError::OutOfOrder {
                topic: "/mocap",
                row: 700,
                ..
            }
        ),
        "{e:?}"
    );
    // A missing field is named too.
    let p = d.join("field.mcap");
    handmade(&p, |row, v| {
        if row == 12 {
            v.remove("phi");
        }
    });
    let s = identify(&IdentifyOptions::new(&p, "pelican_single"))
        .unwrap_err()
        .to_string();
    assert!(s.contains("/mocap, row 12: no field `phi`"), "{s}");
    // The CLI prints the error and exits with 1 (no panic).
    let code = fpr_sim::cli::run(["fpr", "identify", p.to_str().unwrap(), "--robot", "pelican_single"]);
    assert_eq!(code, 1);
}

/// `--method consistent` (issue 12 §2) through the CLI function and `identify`: both
/// solvers run from the command line; on the 60 s flight the estimate is physical, the
/// two solvers agree, and it meets the same acceptance as TLS against the plant.
#[test]
fn consistent_method_through_the_cli() {
    let log = flight().to_str().unwrap().to_owned();
    for solver in ["clarabel", "admm"] {
        let code = fpr_sim::cli::run([
            "fpr",
            "identify",
            &log,
            "--robot",
            "pelican_single",
            "--method",
            "consistent",
            "--solver",
            solver,
        ]);
        assert_eq!(code, 0, "--solver {solver}");
    }
    let mut o = IdentifyOptions::new(flight(), "pelican_single");
    o.method = IdentMethod::Consistent;
    let cl = identify(&o).unwrap();
    o.solver = ConsistentSolver::Admm;
    let admm = identify(&o).unwrap();
    check_acceptance(&cl, "mocap, consistent (clarabel)");
    // Physical: λ_min of the pseudo-inertia, recomputed here from the identified values.
    for (what, id) in [("clarabel", &cl), ("ADMM", &admm)] {
        let p = |k: usize| id.chi[k];
        // J at D in F_d from [k_t k_d MX MY MZ XX YY ZZ XY XZ YZ] and the mass.
        let io = nalgebra::Matrix3::new(p(5), p(8), p(9), p(8), p(6), p(10), p(9), p(10), p(7));
        let sigma = nalgebra::Matrix3::identity() * (0.5 * io.trace()) - io;
        let mut j = nalgebra::Matrix4::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&sigma);
        for i in 0..3 {
            j[(i, 3)] = p(2 + i);
            j[(3, i)] = p(2 + i);
        }
        j[(3, 3)] = id.mass;
        let lmin = j.symmetric_eigen().eigenvalues.min();
        println!(
            "{what}: λ_min(J) {lmin:.3e} (reported {:.3e}; TLS set {:.3e})",
            id.consistency.1, id.consistency.0
        );
        assert!(
            lmin >= -1e-9 && (lmin - id.consistency.1).abs() < 1e-12,
            "{what}: {lmin:e}"
        );
    }
    for k in 0..11 {
        let (a, c) = (admm.chi[k], cl.chi[k]);
        assert!(
            (a - c).abs() <= 1e-5 * c.abs(),
            "{}: ADMM {a:e}, clarabel {c:e}",
            DRONE_PARAMETERS[k]
        );
    }
}

/// The robot file with every first moment and inertia (`com`, `inertia`, `inertia_com`)
/// scaled by `f`, the masses kept: a CAD model that is `f − 1` off, as the prior of the
/// parameters a flight does not identify.
fn scaled_inertias(path: &Path, f: f64) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        if ["com", "inertia", "inertia_com"].contains(&key) {
            let inner = line.split('[').nth(1).unwrap().split(']').next().unwrap();
            let v: Vec<String> = inner
                .split(',')
                .map(|x| format!("{:e}", x.trim().parse::<f64>().unwrap() * f))
                .collect();
            out += &format!("{key} = [{}]\n", v.join(", "));
        } else {
            out += line;
            out += "\n";
        }
    }
    out
}

/// The identified base parameters of `id` against the truth: `(name, value, truth, σ, %σ)`
/// of every one identified, and the truth's `k_t` (the file's × kt_scale 1.03, typed here).
fn whole_errors(id: &fpr_sim::identify_whole::WholeIdentification) -> Vec<(String, f64, f64, f64, f64)> {
    use fpr_core::identification::robot::{BodySelection, RobotRegressor};
    let (model, _) = fpr_core::parse::load(fpr_testkit::repo_path("robots/two_drones_prototype.toml")).unwrap();
    let rr = RobotRegressor::new(&model, BodySelection::Massive);
    let chi = rr.model_parameters(&model);
    let chi_u =
        nalgebra::DVector::from_iterator(id.standard_columns.len(), id.standard_columns.iter().map(|&c| chi[c]));
    let truth = id.base.base_values(&chi_u).unwrap();
    let kt = [1.42e-5 * 1.03, 5e-7, 1.37e-5 * 1.03, 5e-7];
    let nb = truth.len();
    id.rows
        .iter()
        .enumerate()
        .filter(|(_, r)| !r.known)
        .filter_map(|(i, r)| {
            let tv = if i < nb { truth[i] } else { kt[i - nb] };
            r.estimate.map(|(v, sg, sp)| (r.name.clone(), v, tv, sg, sp))
        })
        .collect()
}

/// Issue 12 §3–4, whole robot: `two_drones_prototype_identification` (60 s, experiment
/// sensing) → `fpr identify --whole`. The truth base parameters are computed here from
/// the true robot file (the plant's) through the same base map, and the true k_t are
/// the file's × the scenario's kt_scale 1.03 (typed here). The acceptance as the issue
/// writes it: every base parameter the flight identifies is within 5 % of its truth —
/// with the true file as the prior of the parameters not identified, and again with a
/// file whose first moments and inertias are all 20 % off (the masses weighed). Both
/// drones' k_t within 0.5 %.
///
/// Measured over seeds 43–48 (prior = the true file): the worst identified parameter is
/// B1.MX, −1.0 … −4.8 %; with the thesis's rule (`--unidentified zero`: the 22
/// non-identified base parameters set to zero, among them `B1.XX + D1.YY + B2.YY` =
/// 0.204 kg·m²) B1.MX was −4.0 … −7.6 % and B2.ZZ +4.5 … +9.6 %.
#[test]
fn whole_robot_base_parameters_from_an_exciting_flight() {
    use fpr_core::identification::robot::{BodySelection, RobotRegressor};
    let p = tmp("whole").join("whole.mcap");
    fly("two_drones_prototype_identification", None, None, true, &p);
    let mut o = IdentifyOptions::new(&p, "two_drones_prototype");
    o.whole = true;
    let id = fpr_sim::identify_whole::identify_whole(&o).unwrap();
    print!("{}", id.tables());
    let off = tmp("whole").join("prototype_20pct_off.toml");
    std::fs::write(
        &off,
        scaled_inertias(&fpr_testkit::repo_path("robots/two_drones_prototype.toml"), 1.2),
    )
    .unwrap();
    let mut o_off = o.clone();
    o_off.robot = off.display().to_string();
    let id_off = fpr_sim::identify_whole::identify_whole(&o_off).unwrap();
    let mut o_zero = o.clone();
    o_zero.unidentified = fpr_sim::identify::Unidentified::Zero;
    let id_zero = fpr_sim::identify_whole::identify_whole(&o_zero).unwrap();
    let mut within_3_sigma = 0;
    for (label, run) in [
        ("prior: the true file", &id),
        ("prior: inertias 20 % off", &id_off),
        ("--unidentified zero (printed only)", &id_zero),
    ] {
        println!(
            "{label}\n{:>12} {:>12} {:>8} {:>7}  name",
            "identified", "truth", "error%", "sigma%"
        );
        let errors = whole_errors(run);
        for (name, v, tv, sg, sp) in &errors {
            let err = 100.0 * (v - tv) / tv.abs();
            println!("{v:>12.4e} {tv:>12.4e} {err:>8.2} {sp:>7.2}  {name}");
            if run.options.unidentified == fpr_sim::identify::Unidentified::File {
                assert!(err.abs() < 5.0, "{label}: {name}: {v:e} vs truth {tv:e} ({err:.2} %)");
                within_3_sigma += usize::from((v - tv).abs() < 3.0 * sg);
            }
        }
        assert!(errors.len() >= 9, "{label}: {} parameters identified", errors.len());
    }
    println!("truth within 3σ: {within_3_sigma} of the parameters identified in the two runs");
    let kt = [1.42e-5 * 1.03, 1.37e-5 * 1.03];
    let (nb, nk) = (id.base.n_base(), 4);
    assert_eq!(id.rows.len(), nb + nk + 4);
    // Both drones' k_t, within 0.5 % (the one-drone acceptance).
    for (j, i) in [nb, nb + 2].into_iter().enumerate() {
        let (v, _, _) = id.rows[i]
            .estimate
            .unwrap_or_else(|| panic!("{} not identified", id.rows[i].name));
        assert!((v / kt[j] - 1.0).abs() < 5e-3, "{}: {v:e}", id.rows[i].name);
    }
    // The per-row series (the figure of measured vs predicted generalized forces): their
    // RMS difference per coordinate is the table's residual, the measured side its effort.
    let n = id.time.len();
    assert_eq!(id.measured.shape(), (n, id.coordinates.len()));
    assert_eq!(id.predicted.shape(), (n, id.coordinates.len()));
    assert!(
        id.time.windows(2).all(|w| (w[1] - w[0] - 0.2).abs() < 1e-6),
        "5 Hz rows"
    );
    let rms = |v: &mut dyn Iterator<Item = f64>| (v.map(|x| x * x).sum::<f64>() / n as f64).sqrt();
    for (k, r) in id.residuals.iter().enumerate() {
        assert_eq!(r.rows, n);
        let res = rms(&mut (0..n).map(|i| id.predicted[(i, k)] - id.measured[(i, k)]));
        assert!(
            (res - r.rms).abs() <= 1e-9 * r.rms.max(1e-300),
            "{}: {res} vs {}",
            id.coordinates[k],
            r.rms
        );
        let eff = rms(&mut (0..n).map(|i| id.measured[(i, k)]));
        assert!((eff - r.effort_rms).abs() <= 1e-9 * r.effort_rms.max(1e-300));
    }
    // The driven rows are used, the out-of-plane noise rows of the base are not.
    let used = |c: &str| id.rows_used[id.coordinates.iter().position(|n| n == c).unwrap()];
    assert!(["y", "z", "phi", "q2", "q3", "phi1"].iter().all(|c| used(c)));
    assert!(!used("psi"));
    // The command line: the tables, exit 0.
    let log = p.to_str().unwrap();
    let args = ["fpr", "identify", log, "--robot", "two_drones_prototype", "--whole"];
    let mut zero: Vec<&str> = args.to_vec();
    zero.extend(["--unidentified", "zero"]);
    assert_eq!(fpr_sim::cli::run(zero), 0);
    // `--out`: the identified robot file. Loaded again, its standard parameters map (by
    // the base map, computed here) to the identified base values where identified and
    // to the input file's elsewhere — but for a body whose identified set is not
    // physical, written between the file's and the identified; its k_t are the identified
    // ones; the masses stay.
    let out = tmp("whole").join("whole.toml");
    let mut args: Vec<&str> = args.to_vec();
    args.extend(["--out", out.to_str().unwrap()]);
    assert_eq!(fpr_sim::cli::run(args), 0);
    let (m1, _) = fpr_core::parse::load(fpr_testkit::repo_path("robots/two_drones_prototype.toml")).unwrap();
    let m1_text = std::fs::read_to_string(fpr_testkit::repo_path("robots/two_drones_prototype.toml")).unwrap();
    let (_, limited) = id.robot_file(&m1_text, &m1).unwrap();
    println!("bodies limited to the physical set: {limited:?}");
    let (m2, _) = fpr_core::parse::load(&out).unwrap();
    let rr2 = RobotRegressor::new(&m2, BodySelection::Massive);
    let chi2 = rr2.model_parameters(&m2);
    let chi2_u =
        nalgebra::DVector::from_iterator(id.standard_columns.len(), id.standard_columns.iter().map(|&c| chi2[c]));
    let base2 = id.base.base_values(&chi2_u).unwrap();
    for (c, r) in id.rows.iter().enumerate().take(nb) {
        let want = r.estimate.map_or(r.file_value, |e| e.0);
        let lead = r.name.split(' ').next().unwrap();
        if r.estimate.is_some() && limited.iter().any(|(n, _)| n == lead) {
            let (lo, hi) = (want.min(r.file_value), want.max(r.file_value));
            assert!(
                base2[c] >= lo - 1e-12 && base2[c] <= hi + 1e-12,
                "{}: written {:e} outside [{lo:e}, {hi:e}]",
                r.name,
                base2[c]
            );
            continue;
        }
        assert!(
            (base2[c] - want).abs() <= 1e-9 * want.abs().max(1e-9),
            "{}: written {:e}, want {want:e}",
            r.name,
            base2[c]
        );
    }
    for (i, d) in m2.drones.iter().enumerate() {
        let (v, _, _) = id.rows[nb + 2 * i].estimate.unwrap();
        assert_eq!(d.rotors.params.k_t, v, "{}", d.name);
        assert_eq!(
            d.rotors.params.k_d, m1.drones[i].rotors.params.k_d,
            "k_d not identified: kept"
        );
    }
    for (a, b) in m1.bodies.iter().zip(&m2.bodies) {
        assert_eq!(a.inertia.mass, b.inertia.mass, "{}", a.name);
    }
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("B1.MX identified, sigma") && text.contains("identified by `fpr identify --whole`"));
    assert_eq!(text.matches("NOT PHYSICAL as identified").count(), limited.len());
    for (n, a) in &limited {
        // The largest consistent fraction: the identified value itself is not consistent.
        assert!((0.0..1.0).contains(a), "{n}: {a}");
    }
}

/// Issue 12 §4: the identified file flown. `--out` from the 60 s identification flight,
/// then pelican_validation (another trajectory, another seed) with the controller on the
/// identified file against the true plant (`plant_robot` = pelican_single with the
/// scenario's kt_scale 1.02), and the same flight with the controller on the plant's own
/// parameters (pelican_single.toml with k_t = 1.43e-5 × 1.02, typed here): mean |e| per
/// coordinate within 10 %. Also flown, for the report: the nominal file (k_t 2 % low) —
/// it tracks z ~20 % *better* than the exact parameters (measured: the law's thrust
/// bias from the 2 % low k_t offsets its lag), so it is not the reference.
#[test]
fn the_identified_robot_file_flies_like_the_true_one() {
    let out = tmp("fly-identified").join("identified.toml");
    let o = IdentifyOptions::new(flight(), "pelican_single");
    fpr_sim::identify::run(&o, Some(&out)).unwrap();
    let nominal = std::fs::read_to_string(fpr_testkit::repo_path("robots/pelican_single.toml")).unwrap();
    let exact: String = nominal
        .lines()
        .map(|l| {
            if l.trim_start().starts_with("k_t =") {
                format!("k_t = {:e}", 1.43e-5 * 1.02)
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(exact != nominal);
    let errors = |name: &str, text: &str| {
        let mut sc = Scenario::load("pelican_validation").unwrap();
        sc.plant_robot = Some(sc.robot.clone());
        sc.robot = fpr_sim::scenario::Source {
            name: name.into(),
            text: text.to_owned(),
        };
        let mut sim = Simulation::new(sc).unwrap();
        let r = fpr_sim::run::fly(&mut sim, None::<std::io::Cursor<Vec<u8>>>, false).unwrap();
        assert!(r.healthy, "{name}");
        sim.metrics.clone()
    };
    let truth = errors("exact", &exact);
    let ident = errors("identified", &std::fs::read_to_string(&out).unwrap());
    let nom = errors("nominal", &nominal);
    print!(
        "plant's parameters:\n{}identified file:\n{}nominal file:\n{}",
        truth.table(),
        ident.table(),
        nom.table()
    );
    for (k, name) in truth.names.iter().enumerate() {
        let (t, i, n) = (truth.mean()[k], ident.mean()[k], nom.mean()[k]);
        if t == 0.0 && i == 0.0 {
            continue; // ψ of the single-drone law: not tracked (0)
        }
        println!(
            "{name}: mean |e| exact {t:.4e}, identified {i:.4e} (ratio {:.3}), nominal {n:.4e} (ratio {:.3})",
            i / t,
            n / t
        );
        assert!((i / t - 1.0).abs() <= 0.10, "{name}: identified {i:e} vs exact {t:e}");
    }
    // A plant robot of another structure is refused, naming the field.
    let mut sc = Scenario::load("pelican_validation").unwrap();
    sc.plant_robot = Some(fpr_sim::scenario::robot_source("two_drones_prototype").unwrap());
    let Err(e) = Simulation::new(sc) else {
        panic!("a plant robot of another structure was accepted");
    };
    assert!(
        matches!(e, fpr_sim::sim::SetupError::PlantRobot { .. }) && e.to_string().contains("plant_robot"),
        "{e}"
    );
}

/// Issue 12 acceptance, σ honesty: 20 seeds of the identification flight (30 s each, the
/// first half of the 60 s trajectory; mocap, TLS): the plant's value is inside ±3σ of
/// the estimate for at least 95 % of the identified parameters (k_t, MX, MY, MZ, XX, YY
/// when the essential-parameter step keeps them: XX is dropped on these 30 s flights,
/// MX on some). Two flights at a time (~80 s in the test profile).
#[test]
fn standard_deviations_are_honest_over_20_seeds() {
    let truth = [("k_t", K_T), ("MX", MX), ("MY", MY), ("MZ", MZ), ("XX", XX), ("YY", YY)];
    let dir = tmp("seeds");
    let one = |seed: u64| -> Vec<(&'static str, f64, f64)> {
        let p = dir.join(format!("seed{seed}.mcap"));
        fly_with("pelican_identification", Some(30.0), None, true, &p, |sc| {
            sc.seed = 1000 + seed
        });
        let id = identify(&IdentifyOptions::new(&p, "pelican_single")).unwrap();
        std::fs::remove_file(&p).unwrap();
        truth
            .iter()
            .filter_map(|(n, _)| {
                let r = id.parameters.iter().find(|r| r.name == *n)?;
                r.estimate.map(|(v, s, _)| (*n, v, s))
            })
            .collect()
    };
    let results: Vec<Vec<(&str, f64, f64)>> = std::thread::scope(|s| {
        let h: Vec<_> = (0..2u64)
            .map(|w| s.spawn(move || (0..10u64).map(|k| one(2 * k + w)).collect::<Vec<_>>()))
            .collect();
        h.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let (mut inside, mut total) = (0, 0);
    println!(
        "{:<4} {:>6} {:>10} {:>10} {:>8}",
        "par", "n", "mean err%", "mean σ%", "max |z|"
    );
    for (n, t) in truth {
        let z: Vec<(f64, f64)> = results
            .iter()
            .flatten()
            .filter(|r| r.0 == n)
            .map(|r| ((r.1 - t) / r.2, 100.0 * (r.1 - t) / t.abs()))
            .collect();
        let sig: f64 = results
            .iter()
            .flatten()
            .filter(|r| r.0 == n)
            .map(|r| 100.0 * r.2 / t.abs())
            .sum::<f64>()
            / z.len().max(1) as f64;
        let mean_err = z.iter().map(|v| v.1).sum::<f64>() / z.len().max(1) as f64;
        let zmax = z.iter().map(|v| v.0.abs()).fold(0.0, f64::max);
        println!("{n:<4} {:>6} {mean_err:>10.3} {sig:>10.3} {zmax:>8.2}", z.len());
        inside += z.iter().filter(|v| v.0.abs() <= 3.0).count();
        total += z.len();
    }
    println!("truth inside ±3σ: {inside}/{total}");
    assert!(total >= 80, "{total} estimates");
    assert!(inside as f64 >= 0.95 * total as f64, "{inside}/{total} inside ±3σ");
}
