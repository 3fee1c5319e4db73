//! Latency and jitter of `fpr-daemon` through shared memory, on this machine:
//!
//! ```sh
//! cargo run --release -p fpr-sim --example daemon_latency [-- --ticks 10000] [--rt]
//!     [--config DAEMON.toml] [--spin-us N] [--dump FILE.csv] [--foxglove PORT]
//! ```
//! (`-- --help` lists the options.)
//!
//! Spawns the daemon (real time, 1 kHz, `--auto`: it arms and takes off, so every tick
//! runs the EKFs, the robot coordinates and the two-drone controller) and plays the
//! driver in this process: the SITL plant, held at its initial pose, is sampled every
//! millisecond on `CLOCK_MONOTONIC`; for each IMU sample set we measure the time from
//! its publication to the arrival of both motor commands answering it (the daemon's
//! sample-in → command-out latency, including both shared-memory hops), and the jitter
//! of the 1 kHz command stream (`|interval − 1 ms|` between consecutive answered
//! ticks). Statistics over the last `--ticks` flying ticks.
//!
//! `--rt`: run the daemon's control thread with `SCHED_FIFO` priority 50 on the last CPU
//! and locked memory, and the driver with priority 49 on the first CPU (as a flight
//! computer would; needs the permission), so that the measurement shows the loop rather
//! than the scheduler's treatment of two busy processes on a loaded machine.
//! `--config`: a daemon configuration file passed to the daemon, e.g.
//! `crates/fpr-sim/examples/busy_poll.toml` (`loop.wake_margin = 0.00095`: the daemon
//! wakes 0.95 ms before each tick and busy-polls for the samples). `--spin-us`: the
//! driver's busy-wait before each sampling instant. `--dump FILE`: per-tick figures as CSV.
//! `--foxglove PORT`: the daemon streams its log live (`fpr-daemon --foxglove PORT`) and
//! a Foxglove WebSocket client in this process subscribes to every topic and reads
//! everything (the live view's cost on the daemon, with a client that keeps up).

use fpr_daemon::clock::monotonic_ns;
use fpr_daemon::realtime::{self, RealtimeOptions};
use fpr_sim::sitl::{SitlOptions, run};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Options (clap, as the binaries).
#[derive(Debug, clap::Parser)]
#[command(
    name = "daemon_latency",
    about = "Latency and jitter of fpr-daemon through shared memory on this machine"
)]
struct Args {
    /// Flying ticks to measure (the last ones of the run).
    #[arg(long, default_value_t = 10_000)]
    ticks: usize,
    /// Real-time settings: daemon `--fifo 50 --cpu <last> --lock-memory`, driver `--fifo 49`
    /// (and `--cpu <first>` when the machine has more than one CPU).
    #[arg(long)]
    rt: bool,
    /// Daemon configuration file (e.g. crates/fpr-sim/examples/busy_poll.toml).
    #[arg(long, value_name = "DAEMON.toml")]
    config: Option<String>,
    /// The driver's busy-wait before each sampling instant, µs. [default: the driver's]
    #[arg(long, value_name = "N")]
    spin_us: Option<u64>,
    /// Write the per-tick figures as CSV.
    #[arg(long, value_name = "FILE.csv")]
    dump: Option<PathBuf>,
    /// The daemon's live view on PORT, with a client here subscribed to every topic.
    #[arg(long, value_name = "PORT")]
    foxglove: Option<u16>,
}

/// A Foxglove WebSocket client subscribed to every topic of the server on `port`
/// (connects when the server is up); the number of data messages it received, when the
/// server closes.
fn live_client(port: u16) -> std::thread::JoinHandle<u64> {
    use tungstenite::Message;
    use tungstenite::client::IntoClientRequest;
    std::thread::spawn(move || {
        let t0 = Instant::now();
        let mut ws = loop {
            let mut req = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
            req.headers_mut()
                .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
            match tungstenite::connect(req) {
                Ok((ws, _)) => break ws,
                Err(_) if t0.elapsed() < Duration::from_secs(20) => std::thread::sleep(Duration::from_millis(50)),
                Err(_) => return 0,
            }
        };
        let mut n = 0;
        while let Ok(m) = ws.read() {
            match m {
                Message::Text(t) => {
                    let v: serde_json::Value = serde_json::from_str(&t).unwrap_or_default();
                    if v["op"] == "advertise" {
                        let subs: Vec<_> = v["channels"]
                            .as_array()
                            .into_iter()
                            .flatten()
                            .map(|c| serde_json::json!({"id": c["id"], "channelId": c["id"]}))
                            .collect();
                        let s = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                        let _ = ws.send(Message::text(s.to_string()));
                    }
                }
                Message::Binary(b) if b.first() == Some(&1) => n += 1,
                _ => {}
            }
        }
        n
    })
}

fn percentile(v: &mut [u64], p: f64) -> u64 {
    v.sort_unstable();
    let k = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[k.min(v.len() - 1)]
}

/// The machine's own wake-up latency (as `cyclictest` measures it): a thread with the
/// same real-time settings sleeps to each millisecond of `CLOCK_MONOTONIC` for `n`
/// periods and records how late it wakes, ns. No program on this machine can keep
/// deadlines better than this.
fn baseline(rt: RealtimeOptions, n: usize) -> Result<Vec<u64>, String> {
    std::thread::spawn(move || {
        realtime::apply(&rt).map_err(|e| e.to_string())?;
        let mut late = Vec::with_capacity(n);
        let mut t = monotonic_ns() + 1_000_000;
        for _ in 0..n {
            t += 1_000_000;
            realtime::sleep_until_abs(t);
            late.push(monotonic_ns().saturating_sub(t));
        }
        Ok(late)
    })
    .join()
    .map_err(|_| "baseline thread panicked".to_string())?
}

/// The machine's own stalls (as `hwlatdetect` measures them): a thread with the same
/// settings busy-reads `CLOCK_MONOTONIC` for `seconds` (never sleeping, in 0.9 ms bursts
/// so that a `SCHED_FIFO` thread stays within the kernel's real-time budget) and
/// records every gap between two readings above 20 µs: time the CPU was taken away
/// (interrupts, the hypervisor). Returns (gaps > 20 µs, > 200 µs, > 1 ms, total gap
/// time, longest), ns.
fn stalls(rt: RealtimeOptions, seconds: f64) -> Result<[u64; 5], String> {
    std::thread::spawn(move || {
        realtime::apply(&rt).map_err(|e| e.to_string())?;
        let mut out = [0u64; 5];
        let end = monotonic_ns() + (seconds * 1e9) as u64;
        let mut burst = monotonic_ns();
        let mut prev = burst;
        loop {
            let t = monotonic_ns();
            if t > end {
                break;
            }
            let g = t - prev;
            prev = t;
            if g > 20_000 {
                out[0] += 1;
                out[1] += u64::from(g > 200_000);
                out[2] += u64::from(g > 1_000_000);
                out[3] += g;
                out[4] = out[4].max(g);
            }
            if t - burst > 900_000 {
                realtime::sleep_until_abs(t + 100_000);
                burst = monotonic_ns();
                prev = burst;
            }
        }
        Ok(out)
    })
    .join()
    .map_err(|_| "stall probe panicked".to_string())?
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = <Args as clap::Parser>::parse();
    let (ticks, rt, config) = (args.ticks, args.rt, args.config.clone());
    let ws = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let exe_dir = std::env::current_exe()?
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .to_path_buf();
    let release = exe_dir.ends_with("release");
    let mut b = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    b.args(["build", "-q", "-j2", "-p", "fpr-daemon", "--bin", "fpr-daemon"])
        .current_dir(&ws);
    if release {
        b.arg("--release");
    }
    if !b.status()?.success() {
        return Err("cannot build fpr-daemon".into());
    }
    let root = format!("bench{}", std::process::id());
    fpr_daemon::services::cleanup(&root);
    let cpus = realtime::current_cpus();
    let (first, last) = (cpus.first().copied(), cpus.last().copied());
    let daemon_rt = RealtimeOptions {
        fifo_priority: rt.then_some(50),
        cpu: if rt { last } else { None },
        lock_memory: rt,
    };
    let driver_rt = RealtimeOptions {
        fifo_priority: rt.then_some(49),
        cpu: if rt && cpus.len() > 1 { first } else { None },
        lock_memory: rt,
    };
    // The machine first: 3 s of wake-ups with the daemon's settings.
    let mut base = baseline(daemon_rt, 3000)?;
    let gaps = stalls(daemon_rt, 3.0)?;
    let mut cmd = Command::new(exe_dir.join("fpr-daemon"));
    if rt {
        cmd.args(["--fifo", "50", "--lock-memory"]);
        if let Some(c) = last {
            cmd.args(["--cpu", &c.to_string()]);
        }
    }
    let mut daemon = cmd
        .arg("--robot")
        .arg(ws.join("robots/two_drones_prototype.toml"))
        .arg("--trajectory")
        .arg(ws.join("trajectories/experiment_54s.toml"))
        .args(["--root", &root, "--auto", "--quiet"])
        .args(config.iter().flat_map(|c| ["--config", c.as_str()]))
        .args(
            args.foxglove
                .iter()
                .flat_map(|p| ["--foxglove".to_owned(), p.to_string()]),
        )
        .stdout(Stdio::null())
        .spawn()?;
    let client = args.foxglove.map(live_client);
    let warmup = 10.0;
    let t0 = Instant::now();
    let rep = run(&SitlOptions {
        scenario: "experiment_54s_low".into(),
        root: Some(root.clone()),
        duration: Some(warmup + 1.5 * ticks as f64 / 1000.0),
        quiet: true,
        timing: true,
        hold_plant: true,
        realtime: driver_rt,
        spin_us: args.spin_us,
        ..Default::default()
    });
    let _ = Command::new("kill").args(["-TERM", &daemon.id().to_string()]).status();
    let deadline = Instant::now() + Duration::from_secs(20);
    while daemon.try_wait()?.is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = daemon.kill();
    let _ = daemon.wait();
    if let Some(c) = client {
        let n = c.join().unwrap_or(0);
        println!("live view: the client received {n} messages");
    }
    fpr_daemon::services::cleanup(&root);
    let rep = rep?;
    // Flying ticks only (take-off = 2 and after), the last `ticks` of them.
    let fly: Vec<usize> = (0..rep.latency_ns.len())
        .filter(|&k| rep.arrival_mode[k] >= 2)
        .collect();
    let fly = &fly[fly.len().saturating_sub(ticks)..];
    if fly.len() < 100 {
        return Err(format!(
            "only {} flying ticks answered ({} timeouts, {} answered, modes {:?})",
            fly.len(),
            rep.timeouts,
            rep.latency_ns.len(),
            rep.modes
        )
        .into());
    }
    if let Some(path) = &args.dump {
        let mut out = String::from("latency_ns,arrival_ns,loop_ns,jitter_ns\n");
        for &k in fly {
            out += &format!(
                "{},{},{},{}\n",
                rep.latency_ns[k], rep.arrival_ns[k], rep.loop_ns[k], rep.jitter_ns[k]
            );
        }
        std::fs::write(path, out)?;
    }
    let mut lat: Vec<u64> = fly.iter().map(|&k| rep.latency_ns[k]).collect();
    let mut jit: Vec<u64> = fly
        .windows(2)
        .filter(|w| w[1] == w[0] + 1)
        .map(|w| (rep.arrival_ns[w[1]] as i64 - rep.arrival_ns[w[0]] as i64 - 1_000_000).unsigned_abs())
        .collect();
    let us = |v: u64| v as f64 * 1e-3;
    println!(
        "fpr-daemon latency over {} flying ticks ({}; {} s wall, {} ticks without an answer within 0.8 ms, {} samples the stalled driver published late):",
        lat.len(),
        if rt { "SCHED_FIFO" } else { "normal priority" },
        t0.elapsed().as_secs(),
        rep.timeouts,
        rep.late
    );
    println!("  daemon modes seen by the driver: {}", rep.modes.join(" → "));
    let (b50, b99) = (percentile(&mut base, 0.5), percentile(&mut base, 0.99));
    println!(
        "  machine baseline (cyclictest-like: wake-up lateness of a 1 kHz sleep, same settings, 3000 periods before the flight): p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs, {} over 1 ms",
        us(b50),
        us(b99),
        us(*base.last().unwrap()),
        base.iter().filter(|&&v| v > 1_000_000).count()
    );
    println!(
        "  machine stalls (hwlatdetect-like: a busy thread, same settings, 3 s): {} gaps > 20 µs, {} > 200 µs, {} > 1 ms, {:.1} % of the time lost, longest {:.1} ms",
        gaps[0],
        gaps[1],
        gaps[2],
        gaps[3] as f64 / (3e9 * 0.9) * 100.0,
        gaps[4] as f64 * 1e-6
    );
    let (l50, l99) = (percentile(&mut lat, 0.5), percentile(&mut lat, 0.99));
    println!(
        "  sample-in → command-out: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        us(l50),
        us(l99),
        us(*lat.last().unwrap())
    );
    let mut comp: Vec<u64> = fly.iter().map(|&k| rep.loop_ns[k]).collect();
    let (c50, c99) = (percentile(&mut comp, 0.5), percentile(&mut comp, 0.99));
    println!(
        "  daemon tick compute (sample set in → commands sent): p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        us(c50),
        us(c99),
        us(*comp.last().unwrap())
    );
    let mut lj: Vec<u64> = fly.iter().map(|&k| rep.jitter_ns[k]).collect();
    let (lj50, lj99) = (percentile(&mut lj, 0.5), percentile(&mut lj, 0.99));
    println!(
        "  daemon loop jitter |tick start interval − 1 ms|: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        us(lj50),
        us(lj99),
        us(*lj.last().unwrap())
    );
    let (j50, j99) = (percentile(&mut jit, 0.5), percentile(&mut jit, 0.99));
    println!(
        "  1 kHz command jitter |Δt − 1 ms| over {} intervals: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        jit.len(),
        us(j50),
        us(j99),
        us(*jit.last().unwrap())
    );
    Ok(())
}
