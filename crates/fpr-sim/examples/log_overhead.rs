//! Measures the cost of MCAP logging on whole flights: each scenario flown alternately
//! without and with a log (in memory), best of 3, and the real-time factors.
//!
//! `cargo run --release -p fpr-sim --example log_overhead [SCENARIO...]`

use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use std::io::Cursor;

fn main() {
    let mut names: Vec<String> = std::env::args().skip(1).collect();
    if names.is_empty() {
        names = vec![
            "three_drones_thesis".into(),
            "two_drones_thesis".into(),
            "experiment_54s_low".into(),
        ];
    }
    println!(
        "{:<22} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "scenario", "plain s", "logged s", "overhead", "RTF", "RTF+log"
    );
    for n in names {
        let sc = Scenario::load(&n).expect("scenario");
        let (mut plain, mut logged) = (f64::INFINITY, f64::INFINITY);
        let mut sim_t = 0.0;
        for _ in 0..3 {
            let mut sim = Simulation::new(sc.clone()).expect("setup");
            let f = fpr_sim::run::fly::<Cursor<Vec<u8>>>(&mut sim, None, false).expect("flight");
            plain = plain.min(f.wall);
            sim_t = f.simulated;
            let mut sim = Simulation::new(sc.clone()).expect("setup");
            let f = fpr_sim::run::fly(&mut sim, Some(Cursor::new(Vec::new())), false).expect("flight");
            logged = logged.min(f.wall);
        }
        println!(
            "{n:<22} {plain:>9.3} {logged:>9.3} {:>8.1}% {:>9.1} {:>9.1}",
            100.0 * (logged / plain - 1.0),
            sim_t / plain,
            sim_t / logged
        );
    }
}
