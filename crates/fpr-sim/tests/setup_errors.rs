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
