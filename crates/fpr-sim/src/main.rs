//! The `fpr` command: `fpr fly [ROBOT] [--scenario S] [--out run.mcap] [--duration T] [--seed N]`.

use fpr_sim::scenario::{self, Scenario};
use fpr_sim::sim::Simulation;
use std::process::ExitCode;

const USAGE: &str =
    "usage: fpr fly [ROBOT] [--scenario S] [--out FILE.mcap] [--no-log] [--duration T] [--seed N] [--metrics-from T] [--quiet]

  ROBOT        robot file or embedded robot name (three_drones, two_drones_sim,
               two_drones_prototype); without --scenario, flies that robot's default scenario
  --scenario   scenario file or shipped scenario name (default: three_drones_thesis)
  --out        MCAP log file (default: <scenario>.mcap in the current directory)
  --no-log     do not write a log
  --duration   flight duration, s (default: the scenario's)
  --seed       noise seed (default: the scenario's)
  --metrics-from  start of the error statistics, s (default: the scenario's)
  --quiet      no progress indication

shipped scenarios: ";

struct Args {
    robot: Option<String>,
    scenario: Option<String>,
    out: Option<String>,
    no_log: bool,
    duration: Option<f64>,
    seed: Option<u64>,
    metrics_from: Option<f64>,
    quiet: bool,
}

fn usage() -> String {
    format!(
        "{USAGE}{}",
        scenario::shipped_scenarios().collect::<Vec<_>>().join(", ")
    )
}

fn parse_args(args: &[String]) -> Result<Args, String> {
    let mut a = Args {
        robot: None,
        scenario: None,
        out: None,
        no_log: false,
        duration: None,
        seed: None,
        metrics_from: None,
        quiet: false,
    };
    let mut it = args.iter();
    while let Some(x) = it.next() {
        let mut value = |name: &str| it.next().cloned().ok_or(format!("{name} needs a value"));
        match x.as_str() {
            "--scenario" | "-s" => a.scenario = Some(value("--scenario")?),
            "--out" | "-o" => a.out = Some(value("--out")?),
            "--no-log" => a.no_log = true,
            "--quiet" | "-q" => a.quiet = true,
            "--duration" | "-d" => {
                let v = value("--duration")?;
                let d: f64 = v.parse().map_err(|_| format!("--duration {v}: not a number"))?;
                if !(d.is_finite() && d > 0.0) {
                    return Err(format!("--duration {v}: expected a positive number of seconds"));
                }
                a.duration = Some(d);
            }
            "--metrics-from" => {
                let v = value("--metrics-from")?;
                let d: f64 = v.parse().map_err(|_| format!("--metrics-from {v}: not a number"))?;
                if !(d.is_finite() && d >= 0.0) {
                    return Err(format!("--metrics-from {v}: expected a time >= 0 s"));
                }
                a.metrics_from = Some(d);
            }
            "--seed" => {
                let v = value("--seed")?;
                a.seed = Some(
                    v.parse()
                        .map_err(|_| format!("--seed {v}: expected a non-negative integer"))?,
                );
            }
            s if s.starts_with('-') => return Err(format!("unknown option {s}")),
            s => {
                if a.robot.is_some() {
                    return Err(format!("unexpected argument {s}"));
                }
                a.robot = Some(s.to_owned());
            }
        }
    }
    Ok(a)
}

fn fly(a: Args) -> Result<(), String> {
    let robot = a
        .robot
        .as_deref()
        .map(scenario::robot_source)
        .transpose()
        .map_err(|e| e.to_string())?;
    let scenario_name = match (&a.scenario, &robot) {
        (Some(s), _) => s.clone(),
        (None, Some(r)) => {
            let (m, _) = fpr_sim::core::parse::load_str(&r.text, &r.name).map_err(|e| e.to_string())?;
            Scenario::default_for_robot(&m.name)
                .ok_or(format!(
                    "{}: no shipped scenario for robot `{}`: give one with --scenario",
                    r.name, m.name
                ))?
                .to_owned()
        }
        (None, None) => "three_drones_thesis".to_owned(),
    };
    let mut sc = Scenario::load(&scenario_name).map_err(|e| e.to_string())?;
    if let Some(r) = robot {
        sc.robot = r;
    }
    if a.duration.is_some() {
        sc.duration = a.duration;
    }
    if let Some(s) = a.seed {
        sc.seed = s;
    }
    if let Some(t) = a.metrics_from {
        sc.metrics_from = t;
    }
    let mut sim = Simulation::new(sc).map_err(|e| e.to_string())?;
    let out = if a.no_log {
        None
    } else {
        Some(a.out.unwrap_or_else(|| format!("{}.mcap", sim.scenario.name)))
    };
    eprintln!(
        "fpr fly: scenario {} — robot {} ({}), trajectory {}, {:.1} s, seed {}",
        sim.scenario.name,
        sim.model.name,
        sim.scenario.robot.name,
        sim.scenario.trajectory.name,
        sim.duration,
        sim.scenario.seed
    );
    let flight = match &out {
        Some(path) => {
            let f = std::fs::File::create(path).map_err(|e| format!("{path}: cannot create: {e}"))?;
            fpr_sim::run::fly(&mut sim, Some(std::io::BufWriter::new(f)), !a.quiet)
        }
        None => fpr_sim::run::fly::<std::io::Cursor<Vec<u8>>>(&mut sim, None, !a.quiet),
    }
    .map_err(|e| format!("flight failed: {e}"))?;
    println!(
        "scenario {} ({}), {:.1} s simulated in {:.2} s ({:.0}x real time)",
        sim.scenario.name,
        sim.model.name,
        flight.simulated,
        flight.wall,
        flight.real_time_factor()
    );
    println!(
        "tracking errors from t = {:.1} s (mean and max |error|, thesis T4.6 format):",
        sim.scenario.metrics_from
    );
    print!("{}", sim.metrics.table());
    if let (Some(em), Some(p)) = (&sim.estimation_metrics, &sim.sensor.experiment) {
        println!(
            "estimation errors q̂ − q (IMU + motion capture + EKF; {} poses refused, {} geometry failures):",
            p.refused_poses, p.geometry_failures
        );
        print!("{}", em.table());
    }
    if let Some(p) = out {
        println!("log: {p} ({} messages)", flight.messages);
    }
    if !flight.healthy {
        return Err(format!("the robot diverged at t = {:.2} s", sim.time()));
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let res = match args.first().map(String::as_str) {
        Some("fly") => parse_args(&args[1..]).and_then(fly),
        Some("-h" | "--help" | "help") => {
            println!("{}", usage());
            return ExitCode::SUCCESS;
        }
        Some(c) => Err(format!("unknown command `{c}`\n{}", usage())),
        None => Err(usage()),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fpr: {e}");
            ExitCode::FAILURE
        }
    }
}
