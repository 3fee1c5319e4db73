//! `fpr report RUN.mcap`: one flight's page — its error table (thesis T4.6 format,
//! recomputed from the log's `/error`) and its figures in the thesis's layout (tracking
//! errors as Fig. 3.7–3.8 and 4.16, rotor speeds, thrusts and the adaptation estimates as
//! Fig. 4.20) — as one self-contained HTML file with inline SVG.
//!
//! The figures are drawn by `plotters` (SVG backend, its built-in text layout: no fonts or
//! system libraries needed). The page around them is a table and a few headings, written
//! here directly: no template engine would make it shorter.
//!
//! The table is computed at the log's rate (`[log] every`, 10 ticks in most scenarios):
//! its means are those of the logged samples, its maxima those of the logged samples (the
//! `fpr fly` table uses every tick; with `every = 1` both agree exactly).

use crate::log_read::{LogRead, Topic};
use plotters::prelude::*;
use std::fmt::Write as _;

/// One row of the error table.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorRow {
    /// Coordinate name (an `/error` field).
    pub name: String,
    /// Unit (`m`, `rad`; `?` for a log written before the units were recorded).
    pub unit: String,
    /// Mean |e| over the logged samples from `metrics_from`.
    pub mean: f64,
    /// Max |e| over the same samples.
    pub max: f64,
}

/// A flight's report.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Scenario, robot and seed (the log's `fpr` metadata), as `key = value` lines.
    pub about: Vec<(String, String)>,
    /// Start of the statistics, s.
    pub metrics_from: f64,
    /// The error table.
    pub errors: Vec<ErrorRow>,
    /// Figures: (title, SVG document).
    pub figures: Vec<(String, String)>,
}

/// Why a report could not be made.
#[derive(Debug, Clone, PartialEq)]
pub enum ReportError {
    /// The log could not be read.
    Read(crate::log_read::ReadError),
    /// The log has no topic this report needs (names it): not a log of `fpr fly`.
    Missing(&'static str),
    /// A figure could not be drawn.
    Draw(String),
}

impl std::fmt::Display for ReportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Read(e) => write!(f, "{e}"),
            Self::Missing(t) => write!(f, "the log has no {t} channel (is it a log of `fpr fly`?)"),
            Self::Draw(e) => write!(f, "drawing a figure: {e}"),
        }
    }
}

impl std::error::Error for ReportError {}

/// The error table of `/error` from `metrics_from` (s), with `units` in field order.
pub fn error_table(error: &Topic, units: &[String], metrics_from: f64) -> Vec<ErrorRow> {
    let keep: Vec<usize> = (0..error.t.len())
        .filter(|&k| error.t[k] >= metrics_from - 1e-9)
        .collect();
    error
        .fields()
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let col = error.field(name).unwrap_or(&[]);
            let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
            for &k in &keep {
                let e = col[k].abs();
                if e.is_finite() {
                    sum += e;
                    max = max.max(e);
                    n += 1;
                }
            }
            ErrorRow {
                name: name.clone(),
                unit: units.get(c).cloned().unwrap_or_else(|| "?".to_owned()),
                mean: if n > 0 { sum / n as f64 } else { f64::NAN },
                max,
            }
        })
        .collect()
}

/// The report of a log read by [`crate::log_read::read`].
pub fn report(log: &LogRead) -> Result<Report, ReportError> {
    let meta = log.metadata("fpr").cloned().unwrap_or_default();
    let error = log.topic("/error").ok_or(ReportError::Missing("/error"))?;
    let units: Vec<String> = meta
        .get("error_units")
        .map(|u| u.split(',').map(str::to_owned).collect())
        .unwrap_or_default();
    let metrics_from = meta.get("metrics_from").and_then(|v| v.parse().ok()).unwrap_or(0.0);
    let errors = error_table(error, &units, metrics_from);
    let mut figures = Vec::new();
    for unit in ["m", "rad"] {
        let series: Vec<(String, &[f64])> = errors
            .iter()
            .filter(|r| r.unit == unit)
            .filter_map(|r| error.field(&r.name).map(|c| (r.name.clone(), c)))
            .collect();
        if !series.is_empty() {
            let title = format!("tracking errors ({unit})");
            let svg = panel(&title, &format!("error ({unit})"), &error.t, &series)?;
            figures.push((title, svg));
        }
    }
    if let Some(rotors) = log.topic("/rotors") {
        let drones: Vec<String> = match meta.get("drones") {
            Some(d) => d.split(',').map(str::to_owned).collect(),
            None => rotors
                .fields()
                .iter()
                .filter_map(|f| f.strip_suffix("_omega_1").map(str::to_owned))
                .collect(),
        };
        for d in drones {
            let series: Vec<(String, &[f64])> = (1..=4)
                .filter_map(|j| {
                    rotors
                        .field(&format!("{d}_omega_{j}"))
                        .map(|c| (format!("rotor {j}"), c))
                })
                .collect();
            if !series.is_empty() {
                let title = format!("{d}: rotor speeds");
                figures.push((title.clone(), panel(&title, "ω (rad/s)", &rotors.t, &series)?));
            }
        }
    }
    if let Some(status) = log.topic("/status") {
        for (base, title, label) in [
            ("thrust_", "thrusts after saturation", "thrust (N)"),
            ("alpha_hat_", "adaptation estimates α̂ (Fig. 4.20)", "α̂"),
        ] {
            let series: Vec<(String, &[f64])> = status
                .fields()
                .iter()
                .filter(|f| f.strip_prefix(base).is_some_and(|r| r.parse::<u32>().is_ok()))
                .filter_map(|f| status.field(f).map(|c| (f.clone(), c)))
                .collect();
            if !series.is_empty() {
                figures.push((title.to_owned(), panel(title, label, &status.t, &series)?));
            }
        }
    }
    let about = ["scenario", "robot", "seed"]
        .iter()
        .filter_map(|k| meta.get(*k).map(|v| ((*k).to_owned(), v.clone())))
        .collect();
    Ok(Report {
        about,
        metrics_from,
        errors,
        figures,
    })
}

/// One axes: `series` against `t` (s), a legend, `y_label` on the y axis, `t (s)` on x.
fn panel(title: &str, y_label: &str, t: &[f64], series: &[(String, &[f64])]) -> Result<String, ReportError> {
    let draw = |e: &dyn std::fmt::Display| ReportError::Draw(format!("{title}: {e}"));
    let finite = |v: &f64| v.is_finite();
    let (t0, t1) = (t.first().copied().unwrap_or(0.0), t.last().copied().unwrap_or(1.0));
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, c) in series {
        for v in c.iter().filter(|v| finite(v)) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 300)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1.max(t0 + 1e-9), (lo - pad)..(hi + pad))
            .map_err(|e| draw(&e))?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(y_label)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| draw(&e))?;
        for (k, (name, c)) in series.iter().enumerate() {
            let color = Palette99::pick(k).to_rgba();
            let points = t.iter().zip(c.iter()).filter(|(_, v)| finite(v)).map(|(a, b)| (*a, *b));
            chart
                .draw_series(LineSeries::new(points, color.stroke_width(1)))
                .map_err(|e| draw(&e))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| draw(&e))?;
        root.present().map_err(|e| draw(&e))?;
    }
    Ok(svg)
}

/// `s` with `&`, `<`, `>` and `"` escaped for HTML text and attributes.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

impl Report {
    /// The page: a title, the metadata, the error table (mean and max |e| per coordinate,
    /// `id="errors"`, one `<tr>` per coordinate), then each figure as an inline SVG under
    /// its heading. `source` names the log in the title.
    pub fn html(&self, source: &str) -> String {
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>fpr report: {0}</title>\n\
             <style>body{{font-family:sans-serif;max-width:960px;margin:auto}}\
             table{{border-collapse:collapse}}td,th{{padding:2px 10px;border-bottom:1px solid #ddd;text-align:right}}\
             td:first-child,th:first-child{{text-align:left}}</style></head><body>\n<h1>fpr report: {0}</h1>\n<ul>\n",
            escape(source)
        );
        for (k, v) in &self.about {
            let _ = writeln!(h, "<li>{}: {}</li>", escape(k), escape(v));
        }
        let _ = write!(
            h,
            "</ul>\n<h2>Tracking errors from t = {} s (mean and max |error|, thesis T4.6 format, at the log's rate)</h2>\n\
             <table id=\"errors\"><tr><th>coordinate</th><th>unit</th><th>mean |e|</th><th>max |e|</th></tr>\n",
            self.metrics_from
        );
        for r in &self.errors {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{:.5}</td><td>{:.5}</td></tr>",
                escape(&r.name),
                escape(&r.unit),
                r.mean,
                r.max
            );
        }
        h.push_str("</table>\n");
        for (title, svg) in &self.figures {
            let body = svg.find("<svg").map_or(svg.as_str(), |k| &svg[k..]);
            let _ = write!(h, "<h2>{}</h2>\n{}\n", escape(title), body);
        }
        h.push_str("</body></html>\n");
        h
    }
}
