//! `fpr report`: the page's error table against the simulation's own statistics (taken at
//! every tick, not from the log), and figures with the content a reader relies on — the
//! axes' labels with units, one drawn line per coordinate with its name.

use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use std::process::Command;

fn tmp(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("fpr-report-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `(figure title, SVG)` of the report with that title.
fn figure<'a>(r: &'a fpr_sim::report::Report, title: &str) -> &'a str {
    &r.figures
        .iter()
        .find(|(t, _)| t == title)
        .unwrap_or_else(|| panic!("no figure {title}"))
        .1
}

/// The texts of an SVG's `<text>` elements.
fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|s| {
            s.split_once('>')
                .and_then(|(_, r)| r.split_once("</text>"))
                .map(|(t, _)| t.trim().to_owned())
        })
        .collect()
}

/// Polylines not drawn in black (the axes and ticks are): data lines and legend swatches.
fn coloured_lines(svg: &str) -> usize {
    svg.split("<polyline")
        .skip(1)
        .filter(|p| !p.split('>').next().unwrap_or("").contains("stroke=\"#000000\""))
        .count()
}

#[test]
fn report_table_is_the_flights_table_and_figures_label_their_lines() {
    let d = tmp("table");
    for name in ["two_drones_thesis", "three_drones_thesis"] {
        let mut sc = Scenario::load(name).unwrap();
        sc.duration = Some(1.0);
        sc.log_every = 1;
        sc.metrics_from = 0.2;
        let mut sim = Simulation::new(sc).unwrap();
        let path = d.join(format!("{name}.mcap"));
        let mut file = std::fs::File::create(&path).unwrap();
        fpr_sim::run::fly(&mut sim, Some(&mut file), false).unwrap();
        drop(file);
        let log = fpr_sim::log_read::read(&path, false, "").unwrap();
        let r = fpr_sim::report::report(&log).unwrap();
        // The table: the simulation's statistics (every tick from metrics_from, accumulated
        // in flight) against the report's (from the logged /error, 1e-9 resolution).
        let (mean, m) = (sim.metrics.mean(), &sim.metrics);
        assert_eq!(r.errors.len(), m.names.len(), "{name}");
        for (k, row) in r.errors.iter().enumerate() {
            assert_eq!(
                (row.name.as_str(), row.unit.as_str()),
                (m.names[k].as_str(), m.units[k]),
                "{name}"
            );
            assert!(
                (row.mean - mean[k]).abs() < 2e-9 && (row.max - m.max[k]).abs() < 2e-9,
                "{name} {}: report {} / {}, flight {} / {}",
                row.name,
                row.mean,
                row.max,
                mean[k],
                m.max[k]
            );
        }
        assert_eq!(r.metrics_from, 0.2);
        // Figures: the error axes carry their unit, time in s, one line per coordinate
        // (plus its legend swatch) and the coordinate's name in the legend.
        for unit in ["m", "rad"] {
            let svg = figure(&r, &format!("tracking errors ({unit})"));
            let t = texts(svg);
            assert!(
                t.iter().any(|s| s == &format!("error ({unit})")) && t.iter().any(|s| s == "t (s)"),
                "{t:?}"
            );
            let names: Vec<&str> = r
                .errors
                .iter()
                .filter(|e| e.unit == unit)
                .map(|e| e.name.as_str())
                .collect();
            for n in &names {
                assert!(t.iter().any(|s| s == n), "{name}: {n} not in the {unit} legend");
            }
            assert_eq!(coloured_lines(svg), 2 * names.len(), "{name} ({unit})");
        }
        for drone in &sim.model.drones {
            let svg = figure(&r, &format!("{}: rotor speeds", drone.name));
            assert!(texts(svg).iter().any(|s| s == "ω (rad/s)"));
            assert_eq!(coloured_lines(svg), 8, "4 rotors and their swatches");
        }
        let html = r.html(name);
        assert_eq!(html.matches("<tr><td>").count(), m.names.len());
        assert_eq!(html.matches("<svg").count(), r.figures.len());
        eprintln!(
            "{name}: {} coordinates, {} figures, {} bytes",
            r.errors.len(),
            r.figures.len(),
            html.len()
        );
    }
}

/// The command as a user types it: `fpr report RUN.mcap` writes `RUN.html` beside it; a
/// file that is not a log is refused with its name.
#[test]
fn fpr_report_writes_the_page_beside_the_log() {
    let d = tmp("cli");
    let fpr = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_fpr"))
            .args(args)
            .current_dir(&d)
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (ok, _, err) = fpr(&[
        "fly",
        "--scenario",
        "two_drones_thesis",
        "--duration",
        "0.5",
        "--quiet",
        "--out",
        "run.mcap",
    ]);
    assert!(ok, "{err}");
    let (ok, out, err) = fpr(&["report", "run.mcap"]);
    assert!(ok && out.contains("run.html"), "{out}{err}");
    let html = std::fs::read_to_string(d.join("run.html")).unwrap();
    assert!(html.contains("<table id=\"errors\">") && html.contains("two_drones_thesis") && html.contains("<svg"));
    std::fs::write(d.join("not.mcap"), b"hello").unwrap();
    let (ok, _, err) = fpr(&["report", "not.mcap"]);
    assert!(!ok && err.contains("not.mcap"), "{err}");
}
