//! `fpr identify LOG --robot FILE --whole`: the whole robot's base parameters and every
//! drone's rotor coefficients from one flight log (issue 12 §1, thesis §4.2 generalised
//! from one drone to the robot).
//!
//! # Pipeline
//! 1. **Coordinates.** The log's motion capture of *both* drones ([`MOCAP_TOPIC`], the
//!    poses of `D` in `F_o`, paired by their stamp) gives `q` by the geometric model of
//!    §3.2 ([`TwoDroneEstimator::coordinates`], in the assembly mode given by
//!    [`IdentifyOptions::assembly`]: the operator knows it; our logs do not carry the
//!    sign sensor of q2) — so `--whole` is for two-drone robots (another robot needs
//!    its own geometric model, or joint encoders in the log).
//! 2. **Derivatives** of `q` by [`flight_data::robot_from_mocap`] (zero-phase
//!    Butterworth at [`CUTOFF_HZ`] + central differences, twice; angles unwrapped), the
//!    rotor speeds of both drones held at each pose time and filtered the same way.
//! 3. **Base parameters** of the robot file ([`RobotRegressor`] over its massive bodies,
//!    masses known (5.), stacked at 40 random states, [`base_parameters`] with Khalil's
//!    ordered pivoting, tolerance 1e-8): the standard parameters identifiable alone, in
//!    groups, or not at all (printed).
//! 4. **Data system** `[W_b  −W_k] [χ_b; k] ≈ 0` over the samples
//!    ([`RobotRegressor::stack_observations`], base columns kept), rows grouped by
//!    coordinate, decimated block by block (zero-phase low-pass at [`CUTOFF_HZ`], rows
//!    every [`ROW_PERIOD`]).
//! 5. **Scale**: every body's mass is known (weighed, as the thesis's drones, §4.2.5),
//!    at the robot file's value: the mass columns go to the known side ([`split_known`],
//!    E4.12's scale of the homogeneous problem) and the base parameters are those of the
//!    other nine standard parameters of each body. (With the total mass as the only
//!    known value, each drone's subtree rows are homogeneous in its own parameters and
//!    `k_t`; the base's force rows then fix the drones' thrusts mostly through their sum.)
//! 6. **Rows**: a first TLS on every row; the coordinates it explains within
//!    [`ROW_LIMIT_PCT`] are used (the rotors drive them); the others — in a planar flight
//!    the base's out-of-plane `x`, `ψ` and drone 2's pivot `q4` — are left out: their
//!    rows are the noise of `q̈` reconstructed from the poses, errors in the regressor
//!    that bias TLS (measured: the yaw inertias came out negative with them).
//! 7. **Estimate**: the data's own structure (columns zero or dependent on this flight:
//!    "not excited" / "grouped"), the essential parameters (§4.2.4, TLS, `r_σ`) and TLS
//!    on the kept columns (E4.14–E4.22) with σ, on unit-norm columns (TLS is not
//!    scale-invariant and the rotor columns are ~1e6 times the inertias').
//!    **The parameters not identified are held at the robot file's values** (ours,
//!    [`Unidentified::File`], the default; [`essential_parameters_held`]): their
//!    contribution moves to the known side. The thesis's rule drops them (zero,
//!    `--unidentified zero`); for the whole robot they are not negligible — 22 base
//!    parameters of the prototype, `B1.XX + D1.YY + B2.YY` = 0.204 kg·m² among them —
//!    and zero biased the ones kept (B1.MX −4…−8 % over six seeds; −1…−4.8 % held at
//!    the file, and within 5 % still with a file 20 % off: `tests/identify.rs`).
//!
//! The table gives, per base parameter (its expression in standard parameters) and per
//! rotor coefficient, the estimate, σ, %σ, the status and the robot file's value (the
//! truth when the file is the one the plant flew, except the rotors' `k_t` scale — the
//! log's `fpr_truth` gives it).

use crate::identify::{
    HoldAt, IdentifyError, IdentifyOptions, LogData, RotorSignal, Status, Unidentified, columns, condition, hold, pct,
    read_log,
};
use crate::log::{COMMANDS_TOPIC, MOCAP_TOPIC, TRUTH_METADATA};
use fpr_core::Model;
use fpr_core::control::butterworth::Butterworth;
use fpr_core::description::JointKind;
use fpr_core::estimation::two_drone::{DroneEstimate, TwoDroneEstimator};
use fpr_core::identification::base::{BaseParameters, Pivoting, base_parameters};
use fpr_core::identification::drone::LinearSystem;
use fpr_core::identification::estimation::{
    BlockResidual, Method, block_residuals, essential_parameters_held, split_known,
};
use fpr_core::identification::flight_data::{self, DerivativeParams, decimate_system};
use fpr_core::identification::robot::{BodySelection, RobotRegressor};
use nalgebra::{DMatrix, DVector, Vector3};
use std::fmt::Write as _;

/// One row of the whole-robot table: a base parameter or a rotor coefficient.
#[derive(Debug, Clone, PartialEq)]
pub struct WholeRow {
    /// Name: the base parameter's expression (`B1.M + 1.000000*B2.M + …`) or
    /// `<drone>.k_t` / `<drone>.k_d`.
    pub name: String,
    /// The robot file's value (base values of its standard parameters; its `k_t`, `k_d`).
    pub file_value: f64,
    /// Identified value, σ and %σ.
    pub estimate: Option<(f64, f64, f64)>,
    /// Status on this flight ([`Status`]; the known scale is `Identified` with σ = 0).
    pub status: Status,
    /// Whether this is the known parameter (the scale).
    pub known: bool,
}

/// The result of [`identify_whole`].
#[derive(Debug, Clone)]
pub struct WholeIdentification {
    /// Robot name.
    pub robot: String,
    /// Options used.
    pub options: IdentifyOptions,
    /// The base parameters of the robot file (the map of standard to base parameters).
    pub base: BaseParameters,
    /// The columns of [`RobotRegressor`] (massive bodies) that [`Self::base`] maps: every
    /// standard parameter but the masses (known).
    pub standard_columns: Vec<usize>,
    /// Names of those standard parameters.
    pub standard_names: Vec<String>,
    /// Rows: the `n_b` base parameters, the `2 n_d` rotor coefficients, then the known
    /// masses.
    pub rows: Vec<WholeRow>,
    /// Residuals per coordinate row (generalized forces, N or N·m), effort = the rotors'.
    pub residuals: Vec<BlockResidual>,
    /// Whether each coordinate's rows were used (see [`ROW_LIMIT_PCT`]).
    pub rows_used: Vec<bool>,
    /// Residuals per coordinate row of the robot file's own values on these data.
    pub file_residuals: Vec<BlockResidual>,
    /// Condition number of the kept, column-normalised regressor.
    pub condition: f64,
    /// Poses used, rows after decimation.
    pub samples: (usize, usize),
    /// The log's true `k_t` of each drone (model's × `kt_scale`), when recorded.
    pub truth_kt: Option<Vec<f64>>,
    /// The coordinate names (the blocks of [`Self::residuals`]).
    pub coordinates: Vec<String>,
    /// Time of each decimated row, s (the rows of [`Self::measured`], [`Self::predicted`]).
    pub time: Vec<f64>,
    /// Per row and coordinate (`time.len() × coordinates.len()`, N or N·m): the
    /// generalized force of the rotors, `W_k k` with the identified `k_t`, `k_d` (the
    /// effort of [`Self::residuals`]).
    pub measured: DMatrix<f64>,
    /// The same rows: what the identified model (`W χ` with the identified base
    /// parameters and the known masses) needs for the measured motion; `predicted −
    /// measured` is the residual of [`Self::residuals`] (its RMS per coordinate).
    pub predicted: DMatrix<f64>,
}

/// `(measured, predicted)` of `A x − b` split per row (see
/// [`WholeIdentification::measured`]): measured `= −Σ_{c ∈ effort} A[r, c] x_c`,
/// predicted `= Σ_{c ∉ effort} A[r, c] x_c − b[r]`, as `rows per block × blocks`
/// (`blocks` contiguous and equally long, as [`decimate_system`] leaves them).
fn block_series(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    x: &DVector<f64>,
    blocks: &[usize],
    effort: &[usize],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let nblocks = blocks.iter().max().map_or(0, |m| m + 1);
    let len = a.nrows().checked_div(nblocks).unwrap_or(0);
    let mut measured = DMatrix::zeros(len, nblocks);
    let mut predicted = DMatrix::zeros(len, nblocks);
    for (r, &blk) in blocks.iter().enumerate() {
        let i = r - blk * len;
        let (mut m, mut p) = (0.0, -b[r]);
        for c in 0..a.ncols() {
            if effort.contains(&c) {
                m -= a[(r, c)] * x[c];
            } else {
                p += a[(r, c)] * x[c];
            }
        }
        measured[(i, blk)] = m;
        predicted[(i, blk)] = p;
    }
    (measured, predicted)
}

/// Cut-off of the derivative filter and of the decimation, Hz (ours): the exciting
/// trajectory's content is below ~1.5 Hz (2 s rest-to-rest segments); the base angles
/// reconstructed from the drones' poses carry their 5 mrad noise, twice differentiated.
/// Measured on two_drones_prototype_identification (before the row selection of
/// [`ROW_LIMIT_PCT`]): at 10 Hz (the one-drone route's) the two drones' k_t came out
/// +10 % / −10 %, at 4 Hz +4 % / −4 %, at 2 Hz within 0.3 %.
pub const CUTOFF_HZ: f64 = 2.0;

/// Row period after decimation, s (5 Hz rows: just above the Nyquist rate of the 2 Hz
/// filter, rows nearly uncorrelated as TLS's σ assume).
pub const ROW_PERIOD: f64 = 0.2;

/// A coordinate's rows are used when a first TLS fit on every row explains its
/// generalized force within this relative residual, % (ours; see [`identify_whole`]).
pub const ROW_LIMIT_PCT: f64 = 25.0;

/// Independent columns of `a` (column-normalised, relative tolerance 1e-6), ascending.
fn independent_columns(a: &DMatrix<f64>) -> Result<Vec<usize>, String> {
    let mut m = a.clone();
    for mut c in m.column_iter_mut() {
        let nn = c.norm();
        if nn > 0.0 {
            c /= nn;
        }
    }
    let bp = base_parameters(&m, Pivoting::Ordered, 1e-6).map_err(|e| e.to_string())?;
    let mut v = bp.independent;
    v.sort_unstable();
    Ok(v)
}

/// `A D`, `b/‖b‖` with unit-norm columns, and `x_j = y_j · unscale_j` back.
fn scaled(a: &DMatrix<f64>, b: &DVector<f64>) -> (DMatrix<f64>, DVector<f64>, Vec<f64>) {
    let bn = b.norm().max(1e-300);
    let mut a_s = a.clone();
    let mut unscale = vec![1.0; a.ncols()];
    for (j, mut c) in a_s.column_iter_mut().enumerate() {
        let nn = c.norm();
        if nn > 0.0 {
            c /= nn;
            unscale[j] = bn / nn;
        }
    }
    (a_s, b / bn, unscale)
}

/// TLS on the scaled problem, back in the original units: `(x, σ)`.
fn scaled_tls(a: &DMatrix<f64>, b: &DVector<f64>) -> Result<(DVector<f64>, DVector<f64>), String> {
    let (a_s, b_s, u) = scaled(a, b);
    let t = fpr_core::identification::estimation::tls(&a_s, &b_s).map_err(|e| e.to_string())?;
    Ok((
        DVector::from_iterator(u.len(), t.x.iter().zip(&u).map(|(x, u)| x * u)),
        DVector::from_iterator(u.len(), t.sigma.iter().zip(&u).map(|(x, u)| x * u)),
    ))
}

fn robot_error(robot: &str, message: String) -> IdentifyError {
    IdentifyError::Robot {
        robot: robot.to_owned(),
        message,
    }
}

/// Both drones' poses paired by stamp → `(times, q rows)`.
fn coordinates_from_mocap(
    log: &LogData,
    model: &Model,
    est: &mut TwoDroneEstimator,
    log_index: [usize; 2],
) -> Result<(Vec<f64>, Vec<Vec<f64>>), IdentifyError> {
    let fields: Vec<String> = ["x", "y", "z", "psi", "theta", "phi"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut per = Vec::new();
    for &idx in &log_index {
        let i = idx as f64;
        per.push(log.rows(MOCAP_TOPIC, &fields, Some("stamp"), Some(("drone", i)))?);
    }
    let (a, b) = (&per[0], &per[1]);
    let pose = |v: &[f64]| DroneEstimate {
        position: Vector3::new(v[0], v[1], v[2]),
        rotation: fpr_core::rotation::zyx(v[3], v[4], v[5]),
        velocity: Vector3::zeros(),
        angular_velocity: Vector3::zeros(),
    };
    let (mut times, mut q) = (Vec::new(), Vec::new());
    let mut k = 0;
    for (row, (&t, v)) in a.t.iter().zip(&a.v).enumerate() {
        while k < b.t.len() && b.t[k] < t - 1e-6 {
            k += 1;
        }
        if k >= b.t.len() || (b.t[k] - t).abs() > 1e-6 {
            continue; // no pose of the other drone at this instant (a dropped frame)
        }
        let qv = est
            .coordinates(&pose(v), &pose(&b.v[k]))
            .map_err(|e| IdentifyError::BadRecord {
                file: log.file.clone(),
                topic: MOCAP_TOPIC,
                row,
                message: format!(
                    "the two drones' poses at t = {t} s give no coordinates of robot {}: {e}",
                    model.name
                ),
            })?;
        times.push(t);
        q.push(qv.to_vec());
    }
    Ok((times, q))
}

/// `fpr identify --whole`: runs [`identify_whole`], prints the tables and writes `--out`
/// ([`WholeIdentification::robot_file`], checked to load).
pub fn run_whole(opts: &IdentifyOptions, out: Option<&std::path::Path>) -> Result<WholeIdentification, IdentifyError> {
    let start = std::time::Instant::now();
    let id = identify_whole(opts)?;
    print!("{}", id.tables());
    println!("\nidentify: {:.2} s", start.elapsed().as_secs_f64());
    if let Some(path) = out {
        let file = path.display().to_string();
        let werr = |message: String| IdentifyError::Write {
            file: file.clone(),
            message,
        };
        let src = crate::scenario::robot_source(&opts.robot).map_err(|e| robot_error(&opts.robot, e.to_string()))?;
        let (model, _) =
            fpr_core::parse::load_str(&src.text, &src.name).map_err(|e| robot_error(&opts.robot, e.to_string()))?;
        let (text, limited) = id.robot_file(&src.text, &model).map_err(werr)?;
        for (name, a) in &limited {
            println!(
                "{name}: its identified value is not physically consistent with the rest of its body; written {:.1} % of the way from the input file's (see the comment)",
                100.0 * a
            );
        }
        fpr_core::parse::load_str(&text, &file)
            .map_err(|e| werr(format!("the identified robot does not load: {e}")))?;
        std::fs::write(path, text).map_err(|e| werr(format!("cannot write: {e}")))?;
        println!("identified robot written to {file}");
    }
    Ok(id)
}

/// Runs the whole-robot identification (see the [module documentation](self)).
pub fn identify_whole(opts: &IdentifyOptions) -> Result<WholeIdentification, IdentifyError> {
    let src = crate::scenario::robot_source(&opts.robot).map_err(|e| robot_error(&opts.robot, e.to_string()))?;
    let (model, _) =
        fpr_core::parse::load_str(&src.text, &src.name).map_err(|e| robot_error(&opts.robot, e.to_string()))?;
    let mode = opts.assembly;
    let mut est = TwoDroneEstimator::new(&model, mode).map_err(|e| {
        robot_error(
            &opts.robot,
            format!("--whole reconstructs q from the motion capture of two drones by the geometric model of §3.2: {e}"),
        )
    })?;
    let log = read_log(&opts.log)?;
    log.topic(COMMANDS_TOPIC)?;
    log.topic(MOCAP_TOPIC)?;
    let log_drones = log.drones();
    let mut log_index = [0usize; 2];
    for (i, d) in model.drones.iter().enumerate() {
        log_index[i] = log_drones
            .iter()
            .position(|n| *n == d.name)
            .ok_or_else(|| IdentifyError::DroneNotInLog {
                file: log.file.clone(),
                drone: d.name.clone(),
                log_drones: log_drones.clone(),
                log_robot: log.metadata.get("fpr").and_then(|m| m.get("robot").cloned()),
            })?;
    }
    let (times, q) = coordinates_from_mocap(&log, &model, &mut est, log_index)?;
    let key = match opts.rotors {
        RotorSignal::Command => "cmd",
        RotorSignal::Measured => "omega",
    };
    let cmd_fields: Vec<String> = model
        .drones
        .iter()
        .flat_map(|d| (1..=4).map(move |j| format!("{}_{key}_{j}", d.name)))
        .collect();
    let cmd = log.rows(COMMANDS_TOPIC, &cmd_fields, None, None)?;
    let held = hold(&cmd, &times, HoldAt::InForce);
    let nq = model.nq();
    let n_rot = cmd_fields.len();
    let (mut t_use, mut x, mut w) = (Vec::new(), Vec::new(), Vec::new());
    for ((t, qv), h) in times.iter().zip(&q).zip(held) {
        if let Some(h) = h {
            t_use.push(*t);
            x.extend_from_slice(qv);
            w.extend_from_slice(h);
        }
    }
    let angles: Vec<usize> = model
        .bodies
        .iter()
        .filter(|b| b.joint == JointKind::Revolute)
        .filter_map(|b| b.coordinate)
        .collect();
    let data_err = |error| IdentifyError::Data {
        file: log.file.clone(),
        error,
    };
    let dp = DerivativeParams {
        cutoff_hz: CUTOFF_HZ,
        ..DerivativeParams::mocap()
    };
    let fl = flight_data::robot_from_mocap(&t_use, &x, nq, &angles, &w, n_rot, &dp).map_err(data_err)?;
    // Base parameters of the robot file.
    let mut rr = RobotRegressor::new(&model, BodySelection::Massive);
    let est_err = |m: String| IdentifyError::Estimation {
        file: log.file.clone(),
        message: m,
    };
    let ws = rr.stack_random(&model, 40, 1).map_err(|e| est_err(e.to_string()))?;
    // The masses are known (weighed, as the thesis's drones: §4.2.5): their columns go
    // to the known side; the base parameters are those of the other standard parameters.
    let np = rr.n_parameters();
    let mass_cols: Vec<usize> = (0..np).filter(|&c| rr.parameters[c].kind == 9).collect();
    let std_cols: Vec<usize> = (0..np).filter(|&c| rr.parameters[c].kind != 9).collect();
    if mass_cols.is_empty() {
        return Err(robot_error(
            &opts.robot,
            "--whole: the robot has no massive body".into(),
        ));
    }
    let bp = base_parameters(&columns(&ws, &std_cols), Pivoting::Ordered, 1e-8).map_err(|e| est_err(e.to_string()))?;
    let names: Vec<String> = std_cols.iter().map(|&c| rr.parameters[c].name.clone()).collect();
    let chi_file = rr.model_parameters(&model);
    let chi_u = DVector::from_iterator(std_cols.len(), std_cols.iter().map(|&c| chi_file[c]));
    let base_file = bp.base_values(&chi_u).expect("sizes of the same regressor");
    let k_file = rr.model_inputs(&model);
    let (m, blocks) = rr
        .stack_observations(&model, &fl.samples())
        .map_err(|e| est_err(e.to_string()))?;
    let nb = bp.n_base();
    let nk = k_file.len();
    let mut cols: Vec<usize> = bp.independent.iter().map(|&i| std_cols[i]).collect();
    cols.extend(np..np + nk);
    cols.extend(&mass_cols);
    let sys = LinearSystem {
        a: columns(&m, &cols),
        b: DVector::zeros(m.nrows()),
        blocks,
    };
    let filt = Butterworth::new(4, CUTOFF_HZ, fl.dt).map_err(|e| IdentifyError::Data {
        file: log.file.clone(),
        error: flight_data::FlightDataError::Filter(e),
    })?;
    let factor = ((ROW_PERIOD / fl.dt).round() as usize).max(1);
    let dec = decimate_system(&sys, &filt, factor).map_err(data_err)?;
    let known: Vec<(usize, f64)> = mass_cols
        .iter()
        .enumerate()
        .map(|(i, &c)| (nb + nk + i, chi_file[c]))
        .collect();
    let split = split_known(&dec.a, &known).map_err(|e| est_err(e.to_string()))?;
    let (a_all, b_all) = (&split.a, &split.b);
    let n = a_all.ncols();
    let is_input = |u: usize| split.unknown[u] >= nb;
    // Rows used: a first TLS on every row; the coordinates whose generalized force the
    // fit explains within ROW_LIMIT_PCT are driven by the rotors; the others (in a planar
    // flight the base's x, ψ, θ and drone 2's pivot q4, measured 40–100 %) are the noise
    // of q̈ reconstructed from the drones' poses, errors in the regressor that bias the
    // fit (the yaw inertias came out negative with them).
    let first_cols = independent_columns(a_all).map_err(&est_err)?;
    let first = scaled_tls(&columns(a_all, &first_cols), b_all).map_err(&est_err)?;
    let first_effort: Vec<usize> = (0..first_cols.len()).filter(|&i| is_input(first_cols[i])).collect();
    let first_res = block_residuals(
        &columns(a_all, &first_cols),
        b_all,
        &first.0,
        &dec.blocks,
        &first_effort,
    )
    .map_err(|e| est_err(e.to_string()))?;
    let used_blocks: Vec<bool> = first_res.iter().map(|r| r.relative_pct < ROW_LIMIT_PCT).collect();
    let rows_used: Vec<usize> = (0..a_all.nrows()).filter(|&i| used_blocks[dec.blocks[i]]).collect();
    let a = &a_all.select_rows(rows_used.iter());
    let b = &b_all.select_rows(rows_used.iter());
    // This flight's structure on those rows (as the one-drone route).
    let sp = {
        let mut scaled = a.clone();
        for mut c in scaled.column_iter_mut() {
            let nn = c.norm();
            if nn > 0.0 {
                c /= nn;
            }
        }
        base_parameters(&scaled, Pivoting::Ordered, 1e-6).map_err(|e| est_err(e.to_string()))?
    };
    let row_name = |u: usize| -> String {
        let c = split.unknown[u]; // = u: the known columns are the last ones
        if c < nb {
            bp.expression(c, &names).unwrap_or_default()
        } else {
            rr.input_names[c - nb].clone()
        }
    };
    let mut status = vec![Status::Identified; n];
    for &z in &sp.zero {
        status[z] = Status::NotExcited;
    }
    for &dcol in &sp.dependent {
        status[dcol] = Status::Grouped(Vec::new());
    }
    let mut independent = sp.independent.clone();
    independent.sort_unstable();
    // Essential parameters and TLS on the scaled problem (unit-norm columns and known
    // side: TLS is not scale-invariant; the rotor columns are ~1e6 times the inertias').
    // The robot file's values on the same data (every unknown; its k_t unscaled).
    let x_file = DVector::from_iterator(
        n,
        split
            .unknown
            .iter()
            .map(|&c| if c < nb { base_file[c] } else { k_file[c - nb] }),
    );
    // The values of the parameters this flight does not identify (--unidentified).
    let x_held = match opts.unidentified {
        Unidentified::File => x_file.clone(),
        Unidentified::Zero => DVector::zeros(n),
    };
    // Columns not independent on this flight (not excited, grouped) are held too: they
    // leave the unknowns, their contribution goes to the known side.
    let mut b_ind = b.clone();
    for u in (0..n).filter(|u| !independent.contains(u)) {
        b_ind.axpy(-x_held[u], &a.column(u), 1.0);
    }
    let (a_s, b_s, unscale) = scaled(&columns(a, &independent), &b_ind);
    let held_s = DVector::from_iterator(
        independent.len(),
        independent.iter().zip(&unscale).map(|(&u, s)| x_held[u] / s),
    );
    let ess = essential_parameters_held(&a_s, &b_s, opts.r_sigma, Method::Tls, Some(&held_s))
        .map_err(|e| est_err(e.to_string()))?;
    let kept: Vec<usize> = ess.kept.iter().map(|&i| independent[i]).collect();
    for &(i, p) in &ess.removed {
        status[independent[i]] = Status::NotIdentifiable(p);
    }
    let t = &ess.estimate;
    let xk = DVector::from_iterator(
        kept.len(),
        ess.kept.iter().enumerate().map(|(p, &i)| t.x[p] * unscale[i]),
    );
    let sk = DVector::from_iterator(
        kept.len(),
        ess.kept.iter().enumerate().map(|(p, &i)| t.sigma[p] * unscale[i]),
    );
    let a_k = columns(a, &kept);
    let cond = condition(&a_k);
    // Every unknown: the estimates, and the held values of the others.
    let mut x_all = x_held.clone();
    for (p, &k) in kept.iter().enumerate() {
        x_all[k] = xk[p];
    }
    let effort_all: Vec<usize> = (0..n).filter(|&u| is_input(u)).collect();
    // Residuals on every row (the rows not used show how little the model explains them).
    let residuals =
        block_residuals(a_all, b_all, &x_all, &dec.blocks, &effort_all).map_err(|e| est_err(e.to_string()))?;
    let (measured, predicted) = block_series(a_all, b_all, &x_all, &dec.blocks, &effort_all);
    let file_residuals =
        block_residuals(a_all, b_all, &x_file, &dec.blocks, &effort_all).map_err(|e| est_err(e.to_string()))?;
    // Rows: base parameters in order, the rotor coefficients, then the known masses.
    let mut rows = Vec::with_capacity(nb + nk + mass_cols.len());
    for u in 0..nb + nk {
        let file_value = if u < nb { base_file[u] } else { k_file[u - nb] };
        let estimate = kept
            .iter()
            .position(|&k| k == u)
            .map(|p| (xk[p], sk[p], t.sigma_pct[p]));
        rows.push(WholeRow {
            name: row_name(u),
            file_value,
            estimate,
            status: status[u].clone(),
            known: false,
        });
    }
    for &c in &mass_cols {
        rows.push(WholeRow {
            name: rr.parameters[c].name.clone(),
            file_value: chi_file[c],
            estimate: Some((chi_file[c], 0.0, 0.0)),
            status: Status::Identified,
            known: true,
        });
    }
    let truth_kt = log.metadata.get(TRUTH_METADATA).and_then(|md| {
        model
            .drones
            .iter()
            .map(|d| {
                let g = |k: &str| md.get(&format!("{}.{k}", d.name)).and_then(|s| s.parse::<f64>().ok());
                Some(g("k_t")? * g("kt_scale")?)
            })
            .collect::<Option<Vec<f64>>>()
    });
    Ok(WholeIdentification {
        robot: model.name.clone(),
        options: opts.clone(),
        base: bp,
        standard_columns: std_cols,
        standard_names: names,
        rows,
        residuals,
        file_residuals,
        rows_used: used_blocks,
        condition: cond,
        samples: (fl.len(), dec.a.nrows()),
        truth_kt,
        coordinates: model.coordinates.clone(),
        time: fl.times.iter().step_by(factor).copied().collect(),
        measured,
        predicted,
    })
}

impl WholeIdentification {
    /// The robot file (`robot_text`, the one `model` was loaded from) with the identified
    /// values (`--out`), commented. A base parameter is a combination
    /// `χ_b = χ_i + Σ β_j χ_j` of standard parameters; its identified value goes to its
    /// leading standard parameter `χ_i`, `χ_i = χ_b − Σ β_j χ_j` with the others at the
    /// file's values — every standard set with the same base values has the same
    /// dynamics, so the file flies the identified model exactly. The bodies touched are
    /// written in Khalil's form (`first_moment`, `inertia` at the frame origin); the
    /// identified `k_t`, `k_d` go to the drones' rotors. The parameters not identified keep
    /// the file's values.
    ///
    /// A body whose identified set is not physically consistent (the pseudo-inertia of
    /// Wensing et al. not positive definite: a rod's `ZZ` identified below `YY − XX`, say)
    /// cannot be written as identified: its parameters are applied best-determined first,
    /// each moved from the file's value towards the identified one by the largest
    /// fraction that keeps the body consistent (bisection), said in the file's comment and
    /// returned with the standard parameter's name (`(name, fraction)`).
    pub fn robot_file(&self, robot_text: &str, model: &Model) -> Result<(String, Vec<(String, f64)>), String> {
        use fpr_core::identification::rigid_body::{N_STANDARD, consistency_margin};
        use fpr_core::identification::robot::ParameterOwner;
        let rr = RobotRegressor::new(model, BodySelection::Massive);
        let chi_file = rr.model_parameters(model);
        let mut chi = chi_file.clone();
        if self.standard_columns.len() != self.base.n_standard
            || self.standard_columns.iter().any(|&c| c >= chi.len())
            || self.rows.len() < self.base.n_base() + rr.input_names.len()
            || rr.input_names.len() != 2 * model.n_drones()
        {
            return Err(format!(
                "--out: the robot file {} is not the one identified",
                model.name
            ));
        }
        let std = &self.standard_columns;
        let nb = self.base.n_base();
        // Per body: (%σ, standard column, note) of each identified lead parameter.
        let mut notes: Vec<Vec<(f64, usize, String)>> = vec![Vec::new(); model.bodies.len()];
        for (c, row) in self.rows.iter().enumerate().take(nb) {
            let Some((v, sg, sp)) = row.estimate else { continue };
            let lead = std[self.base.independent[c]];
            let rest: f64 = (0..self.base.dependent.len())
                .map(|j| self.base.beta[(c, j)] * chi[std[self.base.dependent[j]]])
                .sum();
            chi[lead] = v - rest;
            let p = &rr.parameters[lead];
            let ParameterOwner::Body(k) = p.owner else {
                return Err(format!("--out: {} belongs to a spherical drone (not written)", p.name));
            };
            let how = if (0..self.base.dependent.len()).all(|j| self.base.beta[(c, j)] == 0.0) {
                format!("{} identified, sigma {sg:.2e} ({sp:.2} %)", p.name)
            } else {
                format!(
                    "{} from the identified {} = {v:e} (sigma {sg:.2e}, {sp:.2} %), the others of the group kept",
                    p.name, row.name
                )
            };
            notes[k].push((sp, lead, how));
        }
        let mut inertia = Vec::new();
        let mut limited = Vec::new();
        for (k, body_notes) in notes.iter_mut().enumerate() {
            if body_notes.is_empty() {
                continue;
            }
            let Some(c0) = rr.body_column[k] else { continue };
            let mut p: [f64; N_STANDARD] = core::array::from_fn(|j| chi_file[c0 + j]);
            let scale = p[..6].iter().map(|x| x.abs()).sum::<f64>() + p[9];
            let physical = |p: &[f64; N_STANDARD]| consistency_margin(p) > 1e-9 * scale;
            if !physical(&p) {
                return Err(format!(
                    "--out: body {} of the input file is not physically consistent",
                    model.bodies[k].name
                ));
            }
            // The best-determined first; each moved as far towards its identified value
            // as the body stays consistent (bisection on the fraction).
            body_notes.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (_, lead, note) in body_notes.iter_mut() {
                let j = *lead - c0;
                let (from, to) = (p[j], chi[*lead]);
                let with = |a: f64, p: &[f64; N_STANDARD]| {
                    let mut q = *p;
                    q[j] = from + a * (to - from);
                    q
                };
                if physical(&with(1.0, &p)) {
                    p[j] = to;
                    continue;
                }
                let (mut lo, mut hi) = (0.0, 1.0);
                for _ in 0..50 {
                    let mid = 0.5 * (lo + hi);
                    if physical(&with(mid, &p)) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                p[j] = from + lo * (to - from);
                note.push_str(&format!(
                    "; NOT PHYSICAL as identified (pseudo-inertia not positive definite): written {:e}, {:.1} % of the way from the input file's {from:e}, the farthest consistent",
                    p[j],
                    100.0 * lo
                ));
                limited.push((rr.parameters[*lead].name.clone(), lo));
            }
            let v = |kind: usize| p[kind];
            let header = format!(
                "# Identified by `fpr identify --whole` from {} (Khalil, at the frame origin; the rest kept from the input file):\n{}",
                self.options.log.display(),
                body_notes.iter().map(|n| format!("#   {}\n", n.2)).collect::<String>()
            );
            inertia.push((
                model.bodies[k].name.clone(),
                format!(
                    "{header}first_moment = [{:e}, {:e}, {:e}]\ninertia = [{:e}, {:e}, {:e}, {:e}, {:e}, {:e}]\n",
                    v(6),
                    v(7),
                    v(8),
                    v(0),
                    v(3),
                    v(5),
                    v(1),
                    v(2),
                    v(4)
                ),
            ));
        }
        let rotors = model
            .drones
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let line = |j: usize, key: &str| {
                    let r = &self.rows[nb + 2 * i + j];
                    r.estimate.map(|(v, sg, sp)| {
                        format!("{key} = {v:e}  # identified by `fpr identify --whole`, sigma {sg:.2e} ({sp:.2} %)\n")
                    })
                };
                (d.name.clone(), line(0, "k_t"), line(1, "k_d"))
            })
            .collect();
        let text = crate::identify::FileEdits { inertia, rotors }.apply(robot_text)?;
        Ok((text, limited))
    }

    /// The tables: the base-parameter structure of the robot file, then the estimates
    /// and the residuals per coordinate.
    pub fn tables(&self) -> String {
        let mut s = format!(
            "robot {} (whole, assembly {:?}): {} poses of both drones, {} rows after decimation, condition number {:.1}\n\n",
            self.robot, self.options.assembly, self.samples.0, self.samples.1, self.condition
        );
        s.push_str("base parameters of the robot file (standard parameters of its massive bodies):\n");
        s.push_str(&self.base.report(&self.standard_names));
        s.push('\n');
        let _ = writeln!(
            s,
            "{:>3} {:>12} {:>10} {:>8}  {:<28} {:>12}  base parameter",
            "#", "value", "sigma", "sigma%", "status", "file"
        );
        s.push_str(&"-".repeat(110));
        s.push('\n');
        let _ = writeln!(
            s,
            "(the parameters not identified are {} in the estimate and the residuals)",
            match self.options.unidentified {
                Unidentified::File => "held at the robot file's values",
                Unidentified::Zero => "set to zero (--unidentified zero)",
            }
        );
        for (i, r) in self.rows.iter().enumerate() {
            let (v, sg, sp) = match r.estimate {
                Some((v, sg, sp)) => (format!("{v:.4e}"), format!("{sg:.2e}"), pct(sp)),
                None => ("-".into(), "-".into(), "-".into()),
            };
            let st = if r.known {
                "known (weighed)".to_owned()
            } else {
                match &r.status {
                    Status::Identified => "identifiable".to_owned(),
                    Status::NotIdentifiable(p) => format!("not identifiable (%sigma {})", pct(*p)),
                    Status::NotExcited => "not excited".to_owned(),
                    Status::Grouped(_) => "dependent on this flight".to_owned(),
                }
            };
            let _ = writeln!(
                s,
                "{i:>3} {v:>12} {sg:>10} {sp:>8}  {st:<28} {:>12.4e}  {}",
                r.file_value, r.name
            );
        }
        if let Some(kt) = &self.truth_kt {
            let kt: Vec<String> = kt.iter().map(|k| format!("{k:.4e}")).collect();
            let _ = writeln!(s, "\nthe log's true k_t (model's x kt_scale): {}", kt.join(", "));
        }
        let _ = writeln!(
            s,
            "\nresiduals per coordinate (generalized forces; N or N.m)\n{:<8} {:>12} {:>12} {:>10}   {:>12} {:>10}",
            "coord", "residual", "effort rms", "relative%", "file's", "relative%"
        );
        for (((c, r), f), used) in self
            .coordinates
            .iter()
            .zip(&self.residuals)
            .zip(&self.file_residuals)
            .zip(&self.rows_used)
        {
            let _ = writeln!(
                s,
                "{c:<8} {:>12.4e} {:>12.4e} {:>10}   {:>12.4e} {:>10}  {}",
                r.rms,
                r.effort_rms,
                pct(r.relative_pct),
                f.rms,
                pct(f.relative_pct),
                if *used { "used" } else { "not used (noise)" }
            );
        }
        s
    }
}
