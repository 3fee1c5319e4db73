//! MCAP logs truncated, corrupted and concatenated (issue 18) through the Rust reader of
//! `fpr identify`: never a crash (before [`fpr_sim::log_scan`], a flipped byte in a chunk
//! made the `mcap` crate reserve 6.5e18 bytes and abort the process), a
//! [`IdentifyError::Log`] naming the file and the byte offset. The offsets are checked
//! against the cut or the flipped byte, known here independently of the scanner.

use fpr_sim::identify::{IdentifyError, IdentifyOptions, identify};
use fpr_sim::log_scan::first_damage;
use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use fpr_testkit::Rng;

fn log() -> Vec<u8> {
    let mut sc = Scenario::load("pelican_identification").unwrap();
    sc.duration = Some(1.5);
    sc.log_sensors = true;
    let mut sim = Simulation::new(sc).unwrap();
    let mut out = std::io::Cursor::new(Vec::new());
    let r = fpr_sim::run::fly(&mut sim, Some(&mut out), false).unwrap();
    assert!(r.healthy);
    out.into_inner()
}

fn offset_of(message: &str) -> usize {
    let s = message
        .split("at byte ")
        .nth(1)
        .unwrap_or_else(|| panic!("no offset in {message:?}"));
    s.split(':').next().unwrap().parse().unwrap()
}

#[test]
fn damaged_logs_are_errors_naming_the_offset() {
    let data = log();
    assert_eq!(first_damage(&data), None, "the intact log");
    let dir = std::env::temp_dir().join(format!("fpr-log-damage-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.mcap");
    let run = |bytes: &[u8]| {
        std::fs::write(&path, bytes).unwrap();
        identify(&IdentifyOptions::new(&path, "pelican_single"))
    };
    let mut rng = Rng(0x18_2026_1217);
    // A uniform index in [0, n).
    let mut index = |n: usize| (((rng.next() + 1.0) * 0.5 * n as f64) as usize).min(n - 1);
    // Truncations: the first 40 bytes one by one, then 80 random cuts.
    let mut cuts: Vec<usize> = (0..40).collect();
    cuts.extend((0..80).map(|_| 40 + index(data.len() - 40)));
    for cut in cuts {
        match run(&data[..cut]) {
            Err(IdentifyError::Log { file, message }) => {
                assert!(file.ends_with("bad.mcap"));
                let at = offset_of(&message);
                assert!(at <= cut, "cut at {cut}, damage reported at {at}: {message}");
            }
            other => panic!("cut at {cut}: {other:?}"),
        }
    }
    // Flips: 300 random bytes. Every outcome is typed; a damage found by the scanner
    // is at or before the flipped byte (the record holding it).
    let (mut located, mut accepted) = (0, 0);
    for _ in 0..300 {
        let at = index(data.len());
        let mut c = data.clone();
        c[at] ^= 1 << index(8);
        match run(&c) {
            Err(IdentifyError::Log { message, .. }) if message.contains("at byte ") => {
                located += 1;
                assert!(offset_of(&message) <= at, "flip at {at}: {message}");
            }
            Err(_) => {}
            Ok(_) => accepted += 1,
        }
    }
    eprintln!("300 flips: {located} located by offset, {accepted} identified anyway");
    assert!(located >= 200, "{located} of 300 flips located");
    // Two logs concatenated: the second log's start is named.
    let mut two = data.clone();
    two.extend_from_slice(&data);
    match run(&two) {
        Err(IdentifyError::Log { message, .. }) => {
            assert_eq!(offset_of(&message), data.len(), "{message}");
            assert!(message.contains("concatenated"), "{message}");
        }
        other => panic!("concatenated: {other:?}"),
    }
    let _ = std::fs::remove_dir_all(dir);
}
