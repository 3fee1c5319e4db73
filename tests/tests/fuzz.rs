//! A deterministic mutation fuzzer over every input file format of fpr: robot files,
//! scenario files, trajectory files and daemon configurations (issue 18, "fuzzing every
//! input"). Each shipped file is mutated a few hundred times — numbers replaced by NaN,
//! infinities, zero, negatives, huge values or other types; lines deleted, duplicated or
//! swapped; the text truncated; bytes inserted — and parsed. Every outcome must be a
//! typed error whose message names the file, or a valid result with finite values
//! (a robot: its mass matrix and Coriolis terms at rest; a scenario: the simulation
//! built and stepped; a daemon configuration: its validated numbers). A panic fails
//! with the mutant written to `target/fuzz-failures/` for replay.
//!
//! The seed is fixed (reproducible in CI); `FPR_FUZZ_SEED` and `FPR_FUZZ_MUTANTS`
//! (per file, default 150) run other or longer campaigns locally.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

/// xorshift64*, no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const REPLACEMENTS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "0",
    "0.0",
    "-1",
    "-1e-9",
    "1e308",
    "-1e308",
    "1e-320",
    "1e20",
    "\"x\"",
    "[]",
    "true",
    "[1, 2]",
    "{}",
    "\"\"",
    "1_000_000_000_000",
    "9223372036854775807",
    "-0.0",
];

/// Byte ranges of the number tokens of `text`.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit() || (b[i] == b'-' && i + 1 < b.len() && b[i + 1].is_ascii_digit());
        let after_word = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if starts && !after_word {
            let s = i;
            i += 1;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b"._-+".contains(&b[i])) {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

/// One mutant of `text`.
fn mutate(text: &str, rng: &mut Rng) -> String {
    let lines: Vec<&str> = text.lines().collect();
    match rng.below(8) {
        0..=2 => {
            let nums = numbers(text);
            if nums.is_empty() {
                return text.to_owned();
            }
            let (s, e) = nums[rng.below(nums.len())];
            let r = REPLACEMENTS[rng.below(REPLACEMENTS.len())];
            format!("{}{}{}", &text[..s], r, &text[e..])
        }
        3 => {
            let k = rng.below(lines.len());
            lines
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != k)
                .map(|(_, l)| *l)
                .collect::<Vec<_>>()
                .join("\n")
        }
        4 => {
            let k = rng.below(lines.len());
            let mut v = lines.clone();
            v.insert(k, lines[k]);
            v.join("\n")
        }
        5 => {
            let (a, b) = (rng.below(lines.len()), rng.below(lines.len()));
            let mut v = lines.clone();
            v.swap(a, b);
            v.join("\n")
        }
        6 => {
            let mut k = rng.below(text.len());
            while !text.is_char_boundary(k) {
                k -= 1;
            }
            text[..k].to_owned()
        }
        _ => {
            let mut k = rng.below(text.len());
            while !text.is_char_boundary(k) {
                k -= 1;
            }
            let c = ["=", "[", "]", "\"", "\n", ",", "#", "\u{0}", "é", "[[body]]\n", "-"][rng.below(11)];
            format!("{}{}{}", &text[..k], c, &text[k..])
        }
    }
}

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

fn shipped(dir: &str) -> Vec<(PathBuf, String)> {
    let mut v: Vec<_> = std::fs::read_dir(repo(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| {
            let t = std::fs::read_to_string(&p).unwrap();
            (p, t)
        })
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no files in {dir}");
    v
}

fn settings() -> (u64, usize) {
    let seed = std::env::var("FPR_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5eed_f00d);
    let n = std::env::var("FPR_FUZZ_MUTANTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(150);
    (seed, n)
}

/// Runs `check` on `n` mutants of every file; a panic or a returned complaint fails,
/// with the mutant saved. Returns (accepted, refused) counts.
fn campaign(
    kind: &str,
    files: &[(PathBuf, String)],
    per_file: f64,
    check: impl Fn(&Path, &str) -> Result<bool, String>,
) -> (usize, usize) {
    let (seed, n) = settings();
    let n = (n as f64 * per_file).ceil() as usize;
    let (mut ok, mut refused) = (0, 0);
    let mut failures = Vec::new();
    for (fi, (path, text)) in files.iter().enumerate() {
        let mut rng = Rng(seed ^ (fi as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        // The file as shipped must pass.
        match check(path, text) {
            Ok(true) => {}
            Ok(false) => panic!("{}: the shipped file is refused", path.display()),
            Err(e) => panic!("{}: {e}", path.display()),
        }
        for k in 0..n {
            let mutant = mutate(text, &mut rng);
            let r = catch_unwind(AssertUnwindSafe(|| check(path, &mutant)));
            let problem = match r {
                Ok(Ok(true)) => {
                    ok += 1;
                    None
                }
                Ok(Ok(false)) => {
                    refused += 1;
                    None
                }
                Ok(Err(e)) => Some(e),
                Err(p) => Some(format!(
                    "panic: {}",
                    p.downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default()
                )),
            };
            if let Some(e) = problem {
                let dir = repo("target/fuzz-failures");
                let _ = std::fs::create_dir_all(&dir);
                let out = dir.join(format!(
                    "{kind}-{}-{k}.toml",
                    path.file_stem().unwrap().to_string_lossy()
                ));
                let _ = std::fs::write(&out, &mutant);
                failures.push(format!("{} mutant {k} ({}): {e}", path.display(), out.display()));
            }
        }
    }
    eprintln!(
        "{kind}: {} files × {n} mutants (seed {seed:#x}): {ok} accepted, {refused} refused",
        files.len()
    );
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(
        refused > 0,
        "{kind}: no mutant was refused: the mutations do not reach the validation"
    );
    (ok, refused)
}

/// An error message must name the file it is about.
fn names_file(msg: &str, file: &str) -> Result<bool, String> {
    if msg.contains(file) {
        Ok(false)
    } else {
        Err(format!("error without the file name `{file}`: {msg}"))
    }
}

#[test]
fn robot_files_survive_mutation() {
    use fpr_core::{Data, decoupled, full_model};
    campaign("robot", &shipped("robots"), 1.0, |path, text| {
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        match fpr_core::parse::load_str(text, &file) {
            Err(e) => names_file(&e.to_string(), &file),
            Ok((m, rf)) => {
                let mut d = Data::new(&m);
                let q = vec![0.0; m.nq()];
                let ns = 3 * m.n_spherical();
                let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
                if m.n_spherical() == m.n_drones() {
                    decoupled::evaluate(&m, &mut d, &q, &q, &vec![0.0; ns], &vec![0.0; ns])
                        .map_err(|e| e.to_string())?;
                    if !finite(d.m_t.as_slice()) || !finite(d.c_t.as_slice()) {
                        return Err("accepted, but M_t or c_t is not finite at rest".into());
                    }
                } else if m.n_spherical() == 0 {
                    full_model::evaluate(&m, &mut d, &q, &q).map_err(|e| e.to_string())?;
                    if !finite(d.m.as_slice()) || !finite(d.c.as_slice()) {
                        return Err("accepted, but M or c is not finite at rest".into());
                    }
                }
                for dr in &m.drones {
                    let r = &dr.rotors.params;
                    if !(dr.mass.is_finite() && r.speed_max.is_finite() && r.speed_min.is_finite()) {
                        return Err(format!(
                            "accepted, but drone {} has non-finite mass or rotor limits",
                            dr.name
                        ));
                    }
                }
                // The controller table too: a law or a typed error.
                let dt = 1e-3;
                match fpr_core::parse::controller(&rf, &m, dt, &file) {
                    Ok(_) => Ok(true),
                    Err(e) => names_file(&e.to_string(), &file),
                }
            }
        }
    });
}

#[test]
fn trajectory_files_survive_mutation() {
    campaign("trajectory", &shipped("trajectories"), 1.0, |path, text| {
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        match fpr_core::parse::parse_trajectory(text, &file) {
            Err(e) => names_file(&e.to_string(), &file),
            Ok(t) => {
                let (t0, t1) = t.trajectory.span();
                if !(t0.is_finite() && t1.is_finite() && t1 >= t0) {
                    return Err(format!("accepted, but its span is [{t0}, {t1}]"));
                }
                let mut out = vec![[0.0; 6]; t.coordinates.len()];
                for k in 0..=20 {
                    t.trajectory.eval(t0 + (t1 - t0) * k as f64 / 20.0, &mut out);
                    if out.iter().flatten().any(|x| !x.is_finite()) {
                        return Err(format!("accepted, but evaluates to non-finite values at step {k}"));
                    }
                }
                Ok(true)
            }
        }
    });
}

#[test]
fn scenario_files_survive_mutation() {
    use fpr_sim::scenario::Scenario;
    use fpr_sim::sim::Simulation;
    let base = repo("scenarios");
    let files = shipped("scenarios");
    // Fewer mutants per scenario (60 by default): each accepted one builds a rapier
    // plant and steps it, ~0.1 s in the test profile.
    campaign("scenario", &files, 0.4, |path, text| {
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        match Scenario::parse(text, &file, Some(&base)) {
            Err(e) => names_file(&e.to_string(), &file),
            Ok(mut sc) => {
                sc.duration = Some(0.01);
                match Simulation::new(sc) {
                    Err(e) => {
                        let m = e.to_string();
                        if m.is_empty() {
                            Err("empty set-up error".into())
                        } else {
                            Ok(false)
                        }
                    }
                    Ok(mut sim) => {
                        while !sim.done() {
                            sim.step();
                        }
                        let s = sim.plant.state();
                        if s.q.iter().chain(&s.qd).all(|x| x.is_finite()) {
                            Ok(true)
                        } else {
                            Err("accepted, but 10 ms of flight give a non-finite state".into())
                        }
                    }
                }
            }
        }
    });
}

/// The configuration example in `crates/fpr-daemon/src/config.rs`'s documentation, as
/// a file: it must parse, and its values are the defaults it claims to show.
fn documented_daemon_config() -> String {
    let src = std::fs::read_to_string(repo("crates/fpr-daemon/src/config.rs")).unwrap();
    let mut out = String::new();
    let mut inside = false;
    for l in src.lines() {
        let l = l.strip_prefix("//!").map(|s| s.strip_prefix(' ').unwrap_or(s));
        let Some(l) = l else { break };
        if l.starts_with("```") {
            if inside {
                break;
            }
            inside = l.trim() == "```toml";
            continue;
        }
        if inside {
            out.push_str(l);
            out.push('\n');
        }
    }
    assert!(out.contains("[failsafe]"), "no toml example in config.rs");
    out
}

#[test]
fn the_documented_daemon_configuration_is_the_default() {
    let text = documented_daemon_config();
    let c = fpr_daemon::config::DaemonConfig::parse(&text, "config.rs example", None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        format!("{c:?}"),
        format!("{:?}", fpr_daemon::config::DaemonConfig::default()),
        "the documented defaults differ from DaemonConfig::default()"
    );
}

#[test]
fn daemon_configurations_survive_mutation() {
    let files = vec![
        (
            repo("crates/fpr-daemon/src/config.rs.example.toml"),
            documented_daemon_config(),
        ),
        (
            repo("crates/fpr-sim/examples/busy_poll.toml"),
            std::fs::read_to_string(repo("crates/fpr-sim/examples/busy_poll.toml")).unwrap(),
        ),
    ];
    campaign("daemon-config", &files, 1.0, |path, text| {
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        match fpr_daemon::config::DaemonConfig::parse(text, &file, None) {
            Err(e) => names_file(&e.to_string(), &file),
            Ok(c) => {
                let s = &c.schedule;
                let f = &c.failsafe;
                let nums = [
                    s.period,
                    s.grace,
                    s.wake_margin,
                    f.mocap_timeout,
                    f.driver_timeout,
                    f.setpoint_timeout,
                    f.hold_time,
                    f.max_distance,
                    f.max_speed,
                ];
                if nums.iter().all(|x| x.is_finite() && *x >= 0.0) && s.period > 0.0 {
                    Ok(true)
                } else {
                    Err(format!("accepted with schedule {s:?}, failsafe {f:?}"))
                }
            }
        }
    });
}
