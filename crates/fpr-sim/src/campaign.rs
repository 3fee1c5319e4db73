//! Monte Carlo campaigns (`fpr campaign`): many ordinary flights of one scenario, each
//! with its own draws of the [`crate::dispersion`]s and its own noise seed, one table
//! row per run.
//!
//! # Seeds
//! Run `i` of a campaign seeded `S` has the seed [`run_seed`]`(S, i)`: the scenario's
//! noise seed of that flight and the seed of its dispersion draws. Nothing else enters a
//! run, so its row is the same whatever the number of workers, the order the runs
//! finish in, or a resume.
//!
//! # The table
//! CSV with a header line, one row per run (columns in [`Campaign::columns`]):
//! `run`, `seed`, `fpr_version`, the draw of each dispersion (column = its `NAME`: the
//! relative `x` of a robot parameter, the value of a scenario parameter), then
//! `simulated_s` (the flight's simulated time: shorter than the scenario's when it
//! diverged), the failure flags `diverged` (state non-finite or 100 m from the origin:
//! the flight stops), `hit_floor` (the mechanism's own joint spheres came within 1 mm
//! of the floor — landing on the gear is not a hit; never without a floor),
//! `left_workspace` (a tracking error in metres above [`WORKSPACE_M`]), `failed` (any
//! of the three), `saturation_s` (time with a rotor limit active, from the scenario's
//! `metrics_from`), `mechanism_clearance_min_m` (empty without a floor), then
//! `mean_C`, `max_C` of the true tracking error of every coordinate `C` of the
//! flight's error table (thesis T4.6, as `fpr fly` prints it), then, where the scenario
//! has an estimator (sensing `experiment` or `drone_poses`), `est_mean_C`, `est_max_C`
//! of the estimation error `q̂ − q`, `q̂̇ − q̇`. Numbers are written in Rust's shortest
//! round-trip form (the same bits read back).
//!
//! Why CSV and not Parquet: no Parquet writer is among this workspace's dependencies
//! (the `parquet` crate would be the largest dependency of `fpr-sim` to build on CI's
//! two cores), and a Parquet file is readable only once its footer is written: a
//! campaign killed mid-way would leave nothing readable, where CSV keeps every
//! finished row. Rows are appended and flushed as runs finish (a Ctrl-C or a kill loses
//! no finished run; a half-written last line is dropped on resume); when every run is
//! in, the file is rewritten in run order, so a campaign's file is the same bytes
//! however it was run. Python's `pandas.read_csv` or `pyarrow.csv` read it.

use crate::dispersion::{Dispersion, RobotParameter, Target};
use crate::scenario::{Scenario, ScenarioError, Source};
use crate::sim::{SetupError, Simulation};
use fpr_core::Model;
use fpr_core::description::{AttachmentDescription, InertialParameters, RobotDescription};
use std::collections::BTreeMap;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

/// The fpr version written in every row.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// A tracking error in metres above this flags the run as having left the workspace, m
/// (ours: far above the few centimetres of the shipped flights, far below the 100 m at
/// which a flight counts as diverged).
pub const WORKSPACE_M: f64 = 1.0;

/// The mechanism's clearance below which a run has hit the floor, m.
pub const HIT_FLOOR_M: f64 = 1e-3;

/// The seed of run `index` of a campaign seeded `seed` (SplitMix64's finaliser of both):
/// the run's noise seed and the seed of its draws.
pub fn run_seed(seed: u64, index: u64) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    mix(mix(seed) ^ index)
}

/// Why a campaign could not be set up or run.
#[derive(Debug)]
pub enum CampaignError {
    /// The scenario file.
    Scenario(ScenarioError),
    /// The robot file of the plant.
    Robot(fpr_core::parse::LoadError),
    /// A dispersion names a drone the robot does not have.
    UnknownDrone {
        /// The dispersion's name.
        dispersion: String,
        /// The drone named.
        drone: String,
        /// The robot's drones.
        drones: Vec<String>,
    },
    /// `q_offset.COORD` names a coordinate the robot does not have.
    UnknownCoordinate {
        /// The dispersion's name.
        dispersion: String,
        /// The coordinate named.
        coordinate: String,
        /// The robot's coordinates.
        coordinates: Vec<String>,
    },
    /// A dispersion of something the scenario's robot does not have (`drone_tilt`,
    /// `drone_yaw` without spherical drones).
    NotApplicable {
        /// The dispersion's name.
        dispersion: String,
        /// Why.
        reason: String,
    },
    /// A draw makes a robot parameter zero or negative (`1 + x ≤ 0`).
    NonPositive {
        /// The run.
        run: u64,
        /// The dispersion's name.
        dispersion: String,
        /// Its draw `x`.
        draw: f64,
    },
    /// A run's draws make a scenario or robot the files' checks refuse.
    Draw {
        /// The run.
        run: u64,
        /// The draws, `NAME = value`.
        draws: String,
        /// The check's message (names the field and value).
        message: String,
    },
    /// The flight could not be set up.
    Setup {
        /// The run.
        run: u64,
        /// Why.
        error: SetupError,
    },
    /// `runs` is zero, `jobs` is zero.
    Options(String),
    /// The output file.
    Io {
        /// The file.
        file: PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// The output file exists and `resume` was not asked for.
    Exists(PathBuf),
    /// `resume`: the file's rows are not this campaign's.
    Resume {
        /// The file.
        file: PathBuf,
        /// The line (1-based).
        line: usize,
        /// What differs.
        message: String,
    },
}

impl fmt::Display for CampaignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Scenario(e) => e.fmt(f),
            Self::Robot(e) => e.fmt(f),
            Self::UnknownDrone {
                dispersion,
                drone,
                drones,
            } => write!(
                f,
                "dispersion `{dispersion}`: the robot has no drone `{drone}` (drones: {})",
                drones.join(", ")
            ),
            Self::UnknownCoordinate {
                dispersion,
                coordinate,
                coordinates,
            } => write!(
                f,
                "dispersion `{dispersion}`: the robot has no coordinate `{coordinate}` ({})",
                coordinates.join(", ")
            ),
            Self::NotApplicable { dispersion, reason } => write!(f, "dispersion `{dispersion}`: {reason}"),
            Self::NonPositive { run, dispersion, draw } => write!(
                f,
                "dispersion `{dispersion}`: run {run} draws x = {draw}, which makes the parameter zero or negative (1 + x <= 0)"
            ),
            Self::Draw { run, draws, message } => write!(f, "run {run} ({draws}): {message}"),
            Self::Setup { run, error } => write!(f, "run {run}: {error}"),
            Self::Options(m) => f.write_str(m),
            Self::Io { file, error } => write!(f, "{}: {error}", file.display()),
            Self::Exists(p) => write!(
                f,
                "{}: exists (give --resume to run only its missing runs, or remove it)",
                p.display()
            ),
            Self::Resume { file, line, message } => {
                write!(f, "{}:{line}: not a row of this campaign: {message}", file.display())
            }
        }
    }
}

impl std::error::Error for CampaignError {}

impl From<ScenarioError> for CampaignError {
    fn from(e: ScenarioError) -> Self {
        Self::Scenario(e)
    }
}

/// What a campaign flies.
#[derive(Debug, Clone)]
pub struct CampaignOptions {
    /// Scenario file, or the name of a shipped scenario.
    pub scenario: String,
    /// Number of runs.
    pub runs: u64,
    /// The dispersions.
    pub dispersions: Vec<Dispersion>,
    /// Campaign seed.
    pub seed: u64,
    /// Flight duration, s (`None`: the scenario's).
    pub duration: Option<f64>,
}

/// One run, ready to fly: its seed, draws, scenario and plant.
#[derive(Debug, Clone)]
pub struct PreparedRun {
    /// Run index.
    pub run: u64,
    /// [`run_seed`].
    pub seed: u64,
    /// The draw of each dispersion, in the campaign's order.
    pub draws: Vec<f64>,
    /// The scenario with the scenario draws and the run's seed.
    pub scenario: Scenario,
    /// The dispersed plant (`None`: no robot dispersion, the scenario's plant).
    pub plant: Option<Model>,
}

/// A validated campaign: every run's draws checked, the first run's flight set up.
#[derive(Debug)]
pub struct Campaign {
    /// The options.
    pub options: CampaignOptions,
    source: Source,
    base: Option<PathBuf>,
    nominal: Scenario,
    plant: RobotDescription,
    drones: Vec<String>,
    tracking: Vec<String>,
    estimation: Vec<String>,
    duration: f64,
}

/// A run's row (see the [module documentation](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Run index.
    pub run: u64,
    /// [`run_seed`].
    pub seed: u64,
    /// The draws, in the campaign's order.
    pub draws: Vec<f64>,
    /// Simulated time, s.
    pub simulated_s: f64,
    /// The state became non-finite or left 100 m around the origin.
    pub diverged: bool,
    /// The mechanism came within [`HIT_FLOOR_M`] of the floor.
    pub hit_floor: bool,
    /// A tracking error in metres above [`WORKSPACE_M`].
    pub left_workspace: bool,
    /// Time with a rotor limit active, s.
    pub saturation_s: f64,
    /// The mechanism's smallest floor clearance, m (`None`: no floor).
    pub mechanism_clearance_min_m: Option<f64>,
    /// Mean and max |true tracking error| per coordinate.
    pub tracking: Vec<(f64, f64)>,
    /// Mean and max |estimation error| per coordinate (empty without an estimator).
    pub estimation: Vec<(f64, f64)>,
}

/// One value of a [`Row`], in the order of [`Campaign::columns`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell {
    /// `run`, `seed`.
    Int(u64),
    /// `fpr_version`.
    Text(&'static str),
    /// A flag.
    Bool(bool),
    /// A number.
    Float(f64),
    /// No value (`mechanism_clearance_min_m` without a floor).
    Missing,
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Int(v) => write!(f, "{v}"),
            Self::Text(v) => f.write_str(v),
            Self::Bool(v) => write!(f, "{v}"),
            Self::Float(v) => write!(f, "{v}"),
            Self::Missing => Ok(()),
        }
    }
}

impl Row {
    /// Any failure flag.
    pub fn failed(&self) -> bool {
        self.diverged || self.hit_floor || self.left_workspace
    }

    /// The row's values, in the order of [`Campaign::columns`] (the one layout of the
    /// CSV line and of Python's table).
    pub fn cells(&self) -> Vec<Cell> {
        let mut v = vec![Cell::Int(self.run), Cell::Int(self.seed), Cell::Text(VERSION)];
        v.extend(self.draws.iter().map(|&x| Cell::Float(x)));
        v.push(Cell::Float(self.simulated_s));
        for b in [self.diverged, self.hit_floor, self.left_workspace, self.failed()] {
            v.push(Cell::Bool(b));
        }
        v.push(Cell::Float(self.saturation_s));
        v.push(self.mechanism_clearance_min_m.map_or(Cell::Missing, Cell::Float));
        for &(m, x) in self.tracking.iter().chain(&self.estimation) {
            v.push(Cell::Float(m));
            v.push(Cell::Float(x));
        }
        v
    }

    /// The row as a CSV line (no newline).
    pub fn csv(&self) -> String {
        self.cells().iter().map(Cell::to_string).collect::<Vec<_>>().join(",")
    }
}

impl Campaign {
    /// Loads the scenario and the robot, checks the dispersions against them, draws
    /// every run and checks its scenario and plant, and sets up the first run's flight:
    /// an invalid dispersion is refused before any run flies.
    pub fn new(options: CampaignOptions) -> Result<Self, CampaignError> {
        if options.runs == 0 {
            return Err(CampaignError::Options("--runs 0: expected at least one run".into()));
        }
        let (source, base) = crate::scenario::scenario_source(&options.scenario)?;
        let nominal = Scenario::parse(&source.text, &source.name, base.as_deref())?;
        let plant_src = nominal.plant_robot.as_ref().unwrap_or(&nominal.robot);
        let (model, file) =
            fpr_core::parse::load_str(&plant_src.text, &plant_src.name).map_err(CampaignError::Robot)?;
        let drones: Vec<String> = model.drones.iter().map(|d| d.name.clone()).collect();
        for d in &options.dispersions {
            let drone = match &d.target {
                Target::Robot { drone, .. } => drone.as_ref(),
                Target::Scenario {
                    key: "kt_drift_rate",
                    qualifier,
                    ..
                } => qualifier.as_ref(),
                Target::Scenario {
                    key: "q_offset",
                    qualifier: Some(c),
                    ..
                } => {
                    if model.coordinate_index(c).is_none() {
                        return Err(CampaignError::UnknownCoordinate {
                            dispersion: d.name.clone(),
                            coordinate: c.clone(),
                            coordinates: model.coordinates.clone(),
                        });
                    }
                    None
                }
                Target::Scenario {
                    key: k @ ("drone_tilt" | "drone_yaw"),
                    ..
                } if model.n_spherical() == 0 => {
                    return Err(CampaignError::NotApplicable {
                        dispersion: d.name.clone(),
                        reason: format!(
                            "robot {} has no spherical drone (`initial.{k}` tilts spherical drones only)",
                            model.name
                        ),
                    });
                }
                Target::Scenario { .. } => None,
            };
            if let Some(n) = drone
                && !drones.contains(n)
            {
                return Err(CampaignError::UnknownDrone {
                    dispersion: d.name.clone(),
                    drone: n.clone(),
                    drones,
                });
            }
        }
        let mut c = Self {
            options,
            source,
            base,
            nominal,
            plant: file.description,
            drones,
            tracking: Vec::new(),
            estimation: Vec::new(),
            duration: f64::INFINITY,
        };
        let first = c.prepare(0)?;
        let sim = c.simulation(first)?;
        c.tracking = sim.metrics.names.clone();
        c.estimation = sim.estimation_metrics.as_ref().map_or(Vec::new(), |m| m.names.clone());
        c.duration = sim.duration;
        for i in 1..c.options.runs {
            c.prepare(i)?;
        }
        Ok(c)
    }

    /// The scenario's name.
    pub fn scenario_name(&self) -> &str {
        &self.nominal.name
    }

    /// The table's columns (see the [module documentation](self)).
    pub fn columns(&self) -> Vec<String> {
        let mut v: Vec<String> = ["run", "seed", "fpr_version"].iter().map(|s| s.to_string()).collect();
        v.extend(self.options.dispersions.iter().map(|d| d.name.clone()));
        for s in [
            "simulated_s",
            "diverged",
            "hit_floor",
            "left_workspace",
            "failed",
            "saturation_s",
            "mechanism_clearance_min_m",
        ] {
            v.push(s.into());
        }
        for n in &self.tracking {
            v.push(format!("mean_{n}"));
            v.push(format!("max_{n}"));
        }
        for n in &self.estimation {
            v.push(format!("est_mean_{n}"));
            v.push(format!("est_max_{n}"));
        }
        v
    }

    /// The header line (no newline).
    pub fn header(&self) -> String {
        self.columns().join(",")
    }

    /// Run `run`'s seed, draws, scenario and plant, checked (no flight).
    pub fn prepare(&self, run: u64) -> Result<PreparedRun, CampaignError> {
        let seed = run_seed(self.options.seed, run);
        let ds = &self.options.dispersions;
        let draws: Vec<f64> = ds.iter().map(|d| d.draw(seed)).collect();
        let listed = || {
            ds.iter()
                .zip(&draws)
                .map(|(d, x)| format!("{} = {x}", d.name))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let refused = |message: String| CampaignError::Draw {
            run,
            draws: listed(),
            message,
        };
        // Scenario parameters: into the scenario file's table, through its own checks.
        let mut scenario = if ds.iter().any(|d| matches!(d.target, Target::Scenario { .. })) {
            let mut table: toml::Table = self
                .source
                .text
                .parse()
                .map_err(|e: toml::de::Error| refused(e.to_string()))?;
            // Unqualified before qualified: `kt_drift_rate.D1` replaces one drone's rate
            // of `kt_drift_rate`.
            let mut order: Vec<usize> = (0..ds.len()).collect();
            order.sort_by_key(|&k| matches!(&ds[k].target, Target::Scenario { qualifier: Some(_), .. }));
            for k in order {
                if let Target::Scenario {
                    table: t,
                    key,
                    qualifier,
                } = &ds[k].target
                {
                    self.set_field(&mut table, t, key, qualifier.as_deref(), draws[k]);
                }
            }
            let text = toml::to_string(&table).map_err(|e| refused(e.to_string()))?;
            Scenario::parse(&text, &self.source.name, self.base.as_deref()).map_err(|e| refused(e.to_string()))?
        } else {
            self.nominal.clone()
        };
        scenario.seed = seed;
        if let Some(d) = self.options.duration {
            scenario.duration = Some(d);
        }
        for (drone, &rate) in scenario.actuators.kt_drift_rate.iter().enumerate() {
            if self.duration.is_finite() && 1.0 + rate * self.duration <= 0.0 {
                return Err(refused(format!(
                    "field `actuators.kt_drift_rate` = {rate} (drone {drone}): the thrust coefficient would reach zero within the {} s flight",
                    self.duration
                )));
            }
        }
        // Robot parameters: factors per drone, on the plant's description.
        let n = self.drones.len();
        let mut factor = [vec![1.0; n], vec![1.0; n], vec![1.0; n], vec![1.0; n]];
        let mut any = false;
        for (d, &x) in ds.iter().zip(&draws) {
            if let Target::Robot { parameter, drone } = &d.target {
                if !(1.0 + x > 0.0) {
                    return Err(CampaignError::NonPositive {
                        run,
                        dispersion: d.name.clone(),
                        draw: x,
                    });
                }
                let p = *parameter as usize;
                for (i, f) in factor[p].iter_mut().enumerate() {
                    if drone.as_ref().is_none_or(|n| *n == self.drones[i]) {
                        *f *= 1.0 + x;
                    }
                }
                any = true;
            }
        }
        let plant = if any {
            let mut desc = self.plant.clone();
            scale_drones(&mut desc, &factor).map_err(&refused)?;
            let m = Model::from_description(&desc).map_err(|e| refused(format!("plant robot: {e}")))?;
            Some(m)
        } else {
            None
        };
        Ok(PreparedRun {
            run,
            seed,
            draws,
            scenario,
            plant,
        })
    }

    fn set_field(&self, t: &mut toml::Table, table: &str, key: &str, qualifier: Option<&str>, x: f64) {
        let sub = t.entry(table).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let Some(sub) = sub.as_table_mut() else { return };
        match (key, qualifier) {
            ("kt_drift_rate", q) => {
                let n = self.drones.len();
                let mut rates: Vec<f64> = match sub.get(key).and_then(|v| v.as_array()) {
                    Some(a) => a.iter().filter_map(|v| v.as_float()).collect(),
                    None => Vec::new(),
                };
                match rates.len() {
                    0 => rates = vec![0.0; n],
                    1 => rates = vec![rates[0]; n],
                    _ => rates.resize(n, 0.0),
                }
                match q.and_then(|q| self.drones.iter().position(|d| d == q)) {
                    Some(i) => rates[i] = x,
                    None => rates.fill(x),
                }
                sub.insert(
                    key.into(),
                    toml::Value::Array(rates.into_iter().map(toml::Value::Float).collect()),
                );
            }
            ("q_offset", Some(c)) => {
                let o = sub.entry(key).or_insert_with(|| toml::Value::Table(toml::Table::new()));
                if let Some(o) = o.as_table_mut() {
                    o.insert(c.into(), toml::Value::Float(x));
                }
            }
            _ => {
                sub.insert(key.into(), toml::Value::Float(x));
            }
        }
    }

    fn simulation(&self, p: PreparedRun) -> Result<Simulation, CampaignError> {
        let run = p.run;
        match p.plant {
            Some(m) => Simulation::with_plant_model(p.scenario, m),
            None => Simulation::new(p.scenario),
        }
        .map_err(|error| CampaignError::Setup { run, error })
    }

    /// Flies run `run` and returns its row.
    pub fn run(&self, run: u64) -> Result<Row, CampaignError> {
        let p = self.prepare(run)?;
        let (seed, draws) = (p.seed, p.draws.clone());
        let mut sim = self.simulation(p)?;
        let mut clearance = sim.plant.mechanism_floor_clearance();
        let mut healthy = true;
        while !sim.done() {
            sim.step();
            if let (Some(c), Some(now)) = (&mut clearance, sim.plant.mechanism_floor_clearance()) {
                *c = c.min(now);
            }
            if sim.tick.is_multiple_of(1000) && !sim.healthy() {
                healthy = false;
                break;
            }
        }
        let healthy = healthy && sim.healthy();
        let m = &sim.metrics;
        let mean = m.mean();
        let tracking: Vec<(f64, f64)> = mean.iter().copied().zip(m.max.iter().copied()).collect();
        let left_workspace = m
            .units
            .iter()
            .zip(&m.max)
            .any(|(u, x)| *u == "m" && !(*x <= WORKSPACE_M));
        let estimation = sim.estimation_metrics.as_ref().map_or(Vec::new(), |e| {
            e.mean().into_iter().zip(e.max.iter().copied()).collect()
        });
        Ok(Row {
            run,
            seed,
            draws,
            simulated_s: sim.time(),
            diverged: !healthy,
            hit_floor: clearance.is_some_and(|c| !(c > HIT_FLOOR_M)),
            left_workspace,
            saturation_s: sim.peaks.saturated_ticks as f64 * sim.dt,
            mechanism_clearance_min_m: clearance,
            tracking,
            estimation,
        })
    }
}

/// Scales the drones of `desc`: `factor[p][i]` for parameter `p` (as
/// [`RobotParameter`]'s order) of drone `i`.
fn scale_drones(desc: &mut RobotDescription, factor: &[Vec<f64>; 4]) -> Result<(), String> {
    let (fm, fi, fkt, fkd) = (
        &factor[RobotParameter::Mass as usize],
        &factor[RobotParameter::Inertia as usize],
        &factor[RobotParameter::Kt as usize],
        &factor[RobotParameter::Kd as usize],
    );
    for i in 0..desc.drones.len() {
        let d = &mut desc.drones[i];
        d.rotors.k_t *= fkt[i];
        d.rotors.k_d *= fkd[i];
        match &mut d.attachment {
            AttachmentDescription::Spherical { mass, inertia, .. } => {
                *mass *= fm[i];
                for v in inertia.iter_mut() {
                    *v *= fi[i];
                }
            }
            AttachmentDescription::Rigid { body, .. } => {
                let body = body.clone();
                let b = desc
                    .bodies
                    .iter_mut()
                    .find(|b| b.name == body)
                    .ok_or_else(|| format!("drone {}: no body `{body}`", desc.drones[i].name))?;
                let p = b.inertia;
                if !(p.mass > 0.0) {
                    return Err(format!("drone body {body} has mass {}: nothing to scale", p.mass));
                }
                // Centre of mass and inertia about it (Huygens–Steiner back from the origin).
                let c = p.first_moment.map(|v| v / p.mass);
                let [x, y, z] = c;
                let m = p.mass;
                let [xx, yy, zz, xy, xz, yz] = p.inertia;
                let at_com = [
                    xx - m * (y * y + z * z),
                    yy - m * (x * x + z * z),
                    zz - m * (x * x + y * y),
                    xy + m * x * y,
                    xz + m * x * z,
                    yz + m * y * z,
                ];
                b.inertia = InertialParameters::from_com(m * fm[i], c, at_com.map(|v| v * fi[i]));
            }
        }
    }
    Ok(())
}

/// What [`run_campaign`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Runs in the file.
    pub runs: u64,
    /// Runs flown by this call (the others were in the file already).
    pub flown: u64,
    /// Failed runs in the file.
    pub failures: u64,
    /// Wall-clock time of this call's runs, s.
    pub wall_s: f64,
}

/// Runs the campaign's runs missing from `out` (all of them for a new file) on `jobs`
/// threads, appending each row as it finishes, then rewrites `out` in run order.
/// `resume`: `out` may exist (its rows are checked to be this campaign's and kept);
/// without it an existing `out` is refused. `progress`: a bar on stderr (runs done,
/// failures, ETA) when stderr is a terminal.
pub fn run_campaign(
    c: &Campaign,
    out: &Path,
    jobs: usize,
    resume: bool,
    progress: bool,
) -> Result<Summary, CampaignError> {
    if jobs == 0 {
        return Err(CampaignError::Options("--jobs 0: expected at least one worker".into()));
    }
    let io = |error| CampaignError::Io {
        file: out.to_path_buf(),
        error,
    };
    let header = c.header();
    let mut rows: BTreeMap<u64, String> = BTreeMap::new();
    if out.exists() {
        if !resume {
            return Err(CampaignError::Exists(out.to_path_buf()));
        }
        rows = read_rows(c, out, &header)?;
    } else {
        std::fs::write(out, format!("{header}\n")).map_err(io)?;
    }
    let missing: Vec<u64> = (0..c.options.runs).filter(|i| !rows.contains_key(i)).collect();
    let mut file = std::fs::OpenOptions::new().append(true).open(out).map_err(io)?;
    let bar = if progress {
        let b = indicatif::ProgressBar::new(c.options.runs);
        b.set_style(
            indicatif::ProgressStyle::with_template("[{bar:25}] {pos}/{len} runs, {msg}, eta {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("#>."),
        );
        b.set_position(rows.len() as u64);
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut failures = rows.values().filter(|l| failed_field(c, l)).count() as u64;
    bar.set_message(format!("{failures} failed"));
    let start = Instant::now();
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let mut first_error = None;
    let mut flown = 0;
    std::thread::scope(|s| {
        let (tx, rx) = std::sync::mpsc::channel();
        for _ in 0..jobs.min(missing.len()) {
            let tx = tx.clone();
            let (next, stop, missing) = (&next, &stop, &missing);
            s.spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&run) = missing.get(k) else { break };
                    if tx.send(c.run(run)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for r in rx {
            match r {
                Ok(row) => {
                    let line = row.csv();
                    if let Err(e) = writeln!(file, "{line}").and_then(|_| file.flush()) {
                        first_error.get_or_insert(io(e));
                        stop.store(true, Ordering::Relaxed);
                        continue;
                    }
                    failures += u64::from(row.failed());
                    flown += 1;
                    rows.insert(row.run, line);
                    bar.inc(1);
                    bar.set_message(format!("{failures} failed"));
                }
                Err(e) => {
                    first_error.get_or_insert(e);
                    stop.store(true, Ordering::Relaxed);
                }
            }
        }
    });
    bar.finish_and_clear();
    if let Some(e) = first_error {
        return Err(e);
    }
    let wall_s = start.elapsed().as_secs_f64();
    // Every run in: the file in run order (the same bytes however it was run).
    let mut text = format!("{header}\n");
    for l in rows.values() {
        text.push_str(l);
        text.push('\n');
    }
    let tmp = out.with_extension("csv.partial");
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, out).map_err(io)?;
    Ok(Summary {
        runs: rows.len() as u64,
        flown,
        failures,
        wall_s,
    })
}

fn failed_field(c: &Campaign, line: &str) -> bool {
    let k = 3 + c.options.dispersions.len() + 4;
    line.split(',').nth(k) == Some("true")
}

/// The rows of an existing table, checked to be `c`'s: same header, each run's seed and
/// draws as `c` gives them. A last line without its newline (a write cut by a kill) is
/// dropped from the file.
fn read_rows(c: &Campaign, out: &Path, header: &str) -> Result<BTreeMap<u64, String>, CampaignError> {
    let io = |error| CampaignError::Io {
        file: out.to_path_buf(),
        error,
    };
    let text = std::fs::read_to_string(out).map_err(io)?;
    let bad = |line: usize, message: String| CampaignError::Resume {
        file: out.to_path_buf(),
        line,
        message,
    };
    let complete = match text.rfind('\n') {
        Some(k) => k + 1,
        None => 0,
    };
    if complete < text.len() {
        let f = std::fs::OpenOptions::new().write(true).open(out).map_err(io)?;
        f.set_len(complete as u64).map_err(io)?;
    }
    let mut lines = text[..complete].lines();
    match lines.next() {
        None => {
            std::fs::write(out, format!("{header}\n")).map_err(io)?;
            return Ok(BTreeMap::new());
        }
        Some(h) if h == header => {}
        Some(h) => {
            let (a, b): (Vec<&str>, Vec<&str>) = (h.split(',').collect(), header.split(',').collect());
            let k = a
                .iter()
                .zip(&b)
                .position(|(x, y)| x != y)
                .unwrap_or(a.len().min(b.len()));
            return Err(bad(
                1,
                format!(
                    "header column {} is `{}`, this campaign's is `{}`",
                    k + 1,
                    a.get(k).unwrap_or(&""),
                    b.get(k).unwrap_or(&"")
                ),
            ));
        }
    }
    let n = header.split(',').count();
    let mut rows = BTreeMap::new();
    for (k, l) in lines.enumerate() {
        let line = k + 2;
        let f: Vec<&str> = l.split(',').collect();
        if f.len() != n {
            return Err(bad(line, format!("{} fields, the header has {n}", f.len())));
        }
        let run: u64 = f[0]
            .parse()
            .map_err(|_| bad(line, format!("run `{}` is not an index", f[0])))?;
        if run >= c.options.runs {
            return Err(bad(
                line,
                format!("run {run}: the campaign has {} runs", c.options.runs),
            ));
        }
        let seed = run_seed(c.options.seed, run);
        if f[1] != seed.to_string() {
            return Err(bad(
                line,
                format!(
                    "run {run} has seed {}, this campaign gives it {seed} (another --seed?)",
                    f[1]
                ),
            ));
        }
        for (j, d) in c.options.dispersions.iter().enumerate() {
            let x = d.draw(seed).to_string();
            if f[3 + j] != x {
                return Err(bad(
                    line,
                    format!(
                        "run {run}: {} = {}, this campaign draws {x} (another dispersion?)",
                        d.name,
                        f[3 + j]
                    ),
                ));
            }
        }
        if rows.insert(run, l.to_owned()).is_some() {
            return Err(bad(line, format!("run {run} twice")));
        }
    }
    Ok(rows)
}
