//! `Simulation::new` refuses bad scenarios with a typed error naming the file, the field
//! and the value (`SetupError`), so the Python `ScenarioError` can carry the file.

use fpr_sim::scenario::{Scenario, Source};
use fpr_sim::sim::{SetupError, Simulation};

fn refused(sc: Scenario) -> SetupError {
    match Simulation::new(sc) {
        Ok(_) => panic!("the scenario was accepted"),
        Err(e) => e,
    }
}

#[test]
fn an_unknown_offset_coordinate_names_the_scenario_field_and_value() {
    let mut sc = Scenario::load("three_drones_thesis").unwrap();
    sc.q_offset.push(("q9".into(), 0.25));
    let e = refused(sc);
    let SetupError::Offset {
        ref coordinate, value, ..
    } = e
    else {
        panic!("{e:?}")
    };
    assert_eq!((coordinate.as_str(), value), ("q9", 0.25));
    assert_eq!(e.file(), Some("three_drones_thesis"));
    let s = e.to_string();
    assert!(s.contains("initial.q_offset.q9") && s.contains("0.25"), "{s}");
}

#[test]
fn a_bad_controller_table_is_a_load_error_with_the_robot_file() {
    let mut sc = Scenario::load("three_drones_thesis").unwrap();
    sc.robot = Source {
        name: "mine.toml".into(),
        text: sc
            .robot
            .text
            .replace("[controller]", "[controller]\nkind = \"impedance\""),
    };
    let e = refused(sc);
    assert!(matches!(e, SetupError::Load(_)), "{e:?}");
    assert_eq!(e.file(), Some("mine.toml"));
    assert!(e.to_string().contains("controller.kind"), "{e}");
}

#[test]
fn experiment_sensing_on_three_drones_is_refused_by_name() {
    let mut sc = Scenario::load("experiment_54s_low").unwrap();
    let three = Scenario::load("three_drones_thesis").unwrap();
    sc.robot = three.robot;
    sc.trajectory = three.trajectory;
    let e = refused(sc);
    assert!(matches!(e, SetupError::SensingNeedsTwoDrones { .. }), "{e:?}");
    assert_eq!(e.file(), Some("experiment_54s_low"));
}

#[test]
fn the_assembly_tracking_option_is_read_and_a_bad_value_is_named() {
    use fpr_sim::sensing::{AssemblySign, Sensing};
    let dir = fpr_testkit::repo_path("scenarios");
    let text = std::fs::read_to_string(dir.join("experiment_54s_low.toml")).unwrap();
    let with = |v: &str| {
        let t = text.replace("[sensing]\n", &format!("[sensing]\nassembly_tracking = {v}\n"));
        assert_ne!(t, text);
        Scenario::parse(&t, "x.toml", Some(&dir))
    };
    let sign = |sc: &Scenario| match sc.sensing {
        Sensing::Experiment(x) => x.assembly,
        _ => panic!("experiment sensing"),
    };
    assert_eq!(
        sign(&Scenario::load("experiment_54s_low").unwrap()),
        AssemblySign::Inertia
    );
    assert_eq!(sign(&with("\"inertia\"").unwrap()), AssemblySign::Inertia);
    assert_eq!(sign(&with("\"continuity\"").unwrap()), AssemblySign::Continuity);
    assert_eq!(sign(&with("\"plant_sign\"").unwrap()), AssemblySign::PlantSign);
    let e = with("\"oracle\"").unwrap_err().to_string();
    for s in [
        "x.toml",
        "sensing.assembly_tracking",
        "oracle",
        "\"inertia\", \"continuity\" or \"plant_sign\"",
    ] {
        assert!(e.contains(s), "{e} lacks {s}");
    }
    let thesis = text.replace("mode = \"experiment\"", "mode = \"thesis\"");
    let e = Scenario::parse(
        &thesis.replace("[sensing]\n", "[sensing]\nassembly_tracking = \"continuity\"\n"),
        "y.toml",
        Some(&dir),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("sensing.assembly_tracking") && e.contains("experiment"),
        "{e}"
    );
}

/// The k_t drift is a rate per second of flight (issue 14): the former key, a fraction of
/// the flight's length, is refused with the conversion; a rate out of range is named; a
/// rate that would make a k_t vanish within the flight is refused by `Simulation::new`.
#[test]
fn the_kt_drift_is_a_rate_per_second() {
    let dir = fpr_testkit::repo_path("scenarios");
    let text = std::fs::read_to_string(dir.join("experiment_54s_low.toml")).unwrap();
    assert!(text.contains("kt_drift_rate = [-1.05e-3, -0.66e-3]\n"));
    let with = |line: &str| {
        let t = text.replace("kt_drift_rate = [-1.05e-3, -0.66e-3]\n", &format!("{line}\n"));
        Scenario::parse(&t, "x.toml", Some(&dir))
    };
    let e = with("kt_drift = [-0.08, -0.05]").unwrap_err().to_string();
    for s in ["x.toml", "actuators.kt_drift", "kt_drift_rate", "per second"] {
        assert!(e.contains(s), "{e} lacks {s}");
    }
    let e = with("kt_drift_rate = [0.5]").unwrap_err().to_string();
    assert!(e.contains("actuators.kt_drift_rate") && e.contains("0.5"), "{e}");
    // −0.05/s over the 76 s flight: k_t would reach zero at 20 s.
    let e = refused(with("kt_drift_rate = [-0.05]").unwrap());
    let SetupError::KtDrift {
        drone, rate, duration, ..
    } = e
    else {
        panic!("{e:?}")
    };
    assert_eq!((drone, rate, duration), (0, -0.05, 76.0));
    assert!(e.to_string().contains("actuators.kt_drift_rate"), "{e}");
}
