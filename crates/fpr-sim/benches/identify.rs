//! Identification benchmark (issue 12: "a 60 s log at 1 kHz, TLS and consistent, well
//! under 1 s"): the stages of `fpr identify` timed separately on one log, generated once
//! in the setup by flying `pelican_identification` (60 s, 1 kHz IMU, 250 Hz motion
//! capture, rotor speeds at every tick):
//! (a) reading the MCAP log ([`read_log`]), (b) the pipeline ([`prepare`]: alignment,
//! filters, derivatives, E4.10, decimation), for the motion-capture and the IMU
//! routes, (c) the TLS estimate ([`estimate`]: structure, essential parameters,
//! residuals), (d) the physically consistent one (clarabel), and the whole command for
//! both methods.
//!
//! Run with `cargo bench -p fpr-sim --bench identify` (with `FPR_BENCH_TABLES=1` it
//! also prints the tables of the four runs it times, to compare two builds).

use criterion::{Criterion, criterion_group, criterion_main};
use fpr_sim::identify::{DataSource, IdentMethod, IdentifyOptions, estimate, identify, load_drone, prepare, read_log};
use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

/// Flies the 60 s identification scenario with the sensor channels logged (to
/// `$FPR_BENCH_LOG` when set, and not again if that file exists: for profiling the
/// stages without the flight).
fn log_once() -> PathBuf {
    if let Some(p) = std::env::var_os("FPR_BENCH_LOG").map(PathBuf::from) {
        if !p.exists() {
            fly(&p);
        }
        return p;
    }
    let dir = std::env::temp_dir().join(format!("fpr-bench-identify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("pelican_identification.mcap");
    fly(&path);
    path
}

fn fly(path: &std::path::Path) {
    let mut sc = Scenario::load("pelican_identification").expect("shipped scenario");
    sc.log_sensors = true;
    let mut sim = Simulation::new(sc).expect("scenario");
    let f = std::io::BufWriter::new(std::fs::File::create(path).expect("log file"));
    let r = fpr_sim::run::fly(&mut sim, Some(f), false).expect("flight");
    assert!(r.healthy, "the identification flight diverged");
}

fn bench(c: &mut Criterion) {
    let path = log_once();
    let mut g = c.benchmark_group("identify_60s");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    let tls = IdentifyOptions::new(&path, "pelican_single");
    let consistent = IdentifyOptions {
        method: IdentMethod::Consistent,
        ..tls.clone()
    };
    let imu = IdentifyOptions {
        source: DataSource::Imu,
        ..tls.clone()
    };
    // The results the timings are of (compare runs: the optimisations keep them).
    if std::env::var_os("FPR_BENCH_TABLES").is_some() {
        let wtls = IdentifyOptions {
            method: IdentMethod::Wtls,
            ..tls.clone()
        };
        for o in [&tls, &consistent, &wtls, &imu] {
            eprintln!(
                "{:?} {:?}\n{}",
                o.source,
                o.method,
                identify(o).expect("identify").tables()
            );
        }
    }
    let setup = load_drone(&tls).expect("robot");
    g.bench_function("a_read_log", |b| b.iter(|| black_box(read_log(&path).expect("log"))));
    let log = read_log(&path).expect("log");
    g.bench_function("b_pipeline_mocap", |b| {
        b.iter(|| black_box(prepare(&setup, &log, &tls).expect("pipeline")))
    });
    g.bench_function("b_pipeline_imu", |b| {
        b.iter(|| black_box(prepare(&setup, &log, &imu).expect("pipeline")))
    });
    let flight = prepare(&setup, &log, &tls).expect("pipeline");
    g.bench_function("c_tls", |b| {
        b.iter(|| black_box(estimate(&setup, &log, &flight, &tls).expect("tls")))
    });
    g.bench_function("d_consistent", |b| {
        b.iter(|| black_box(estimate(&setup, &log, &flight, &consistent).expect("consistent")))
    });
    g.bench_function("total_tls", |b| b.iter(|| black_box(identify(&tls).expect("tls"))));
    g.bench_function("total_consistent", |b| {
        b.iter(|| black_box(identify(&consistent).expect("consistent")))
    });
    g.finish();
    if std::env::var_os("FPR_BENCH_LOG").is_none() {
        let _ = std::fs::remove_dir_all(path.parent().expect("dir"));
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
