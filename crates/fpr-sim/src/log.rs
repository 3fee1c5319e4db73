//! MCAP logs of a flight, readable by Foxglove.
//!
//! Channels (log time = simulated time). A record is written after tick `k` (which runs
//! at `t_k = k dt`): the channels of the tick — `/reference`, `/measurement`, `/error`,
//! `/status`, `/rotors` — are stamped `t_k`; the plant and estimator after the step —
//! `/tf`, `/scene`, `/truth`, `/estimator` — are stamped `t_k + dt`, the instant they
//! describe. So `/error` at `τ` is `/truth` at `τ` minus `/reference` at `τ`.
//! * `/tf` — `foxglove.FrameTransforms` (protobuf schema of the foxglove crate): the
//!   pose of every built body of the robot (`world` → body name), each drone's rotor
//!   frame (`<drone>_rotors`) and the reference frame `reference` (platform or
//!   joint ①), for the 3D panel;
//! * `/scene` — `foxglove.SceneUpdate` in `world`, for the 3D panel. Entity `robot`
//!   (every update) draws the plant's robot ([`Simulation::plant_model`]) from
//!   [`fpr_core::geometry::robot_geometry`] (the segments the URDF export draws): every
//!   body from its joint to its children's joints and to every drone attachment point
//!   (spherical joint, a rigid drone's centre of mass and rotor frame) as one grey line
//!   list; each drone's rotor arms (a line list in the drone's colour); one disc per
//!   rotor (`CylinderPrimitive` at the rotor centre, flat faces normal to `z_d`, radius
//!   [`fpr_core::geometry::ROTOR_DISC_RADIUS_RATIO`] × `d`), cyan
//!   ([`SPIN_DIRECT_COLOR`]) for a rotor spinning counter-clockwise about `z_d` (spin
//!   `+1`), orange ([`SPIN_OPPOSITE_COLOR`]) for spin `−1`; each drone's thrust
//!   ([`drone_thrust`], the step the update shows, i.e. the `/rotors` record one tick
//!   earlier) as an `ArrowPrimitive` from the rotor-frame origin `D` along `z_d`, of
//!   length [`THRUST_ARROW_SCALE`] (m/N) × thrust; the reference point(s) of the tick
//!   as green spheres ([`reference_points`]: the platform or joint ① position, or the
//!   two-drone joint points); the floor. Entity `reference_path` (the first update,
//!   then every [`PATH_REPEAT_PERIOD`] of log time): the reference over the whole
//!   flight as one green `LineStrip` per reference point — the same points as the
//!   spheres, not the drone centres — sampled every [`PATH_SAMPLE_PERIOD`] from 0 to
//!   the duration ([`Simulation::reference_at`], the controller's reference). Entity
//!   `reference_pose` (every update, when it has a configuration): the reference pose
//!   as a translucent green ghost ([`GHOST_COLOR`]) — every segment of the robot
//!   (mechanism and rotor arms) at the configuration of [`ghost_configuration`]. Entity
//!   `rotor_thrust` (every update, last): each rotor's thrust `s_i k_t ω_j²` as a thin
//!   arrow from its disc centre along `z_d`, at the same [`THRUST_ARROW_SCALE`] (a
//!   drone's four add up to its arrow), coloured by spin as the discs;
//! * JSON channels (JSON schema) for the Plot panel, one named number per field:
//!   `/reference` (setpoint), `/measurement` (what the controller saw), `/truth` (the
//!   plant's state), `/error` (true tracking errors, T4.6 names), `/status`
//!   (controller signals: thrusts, α̂, handover, flags…), `/rotors` (commanded and
//!   applied rotor speeds, thrust scales); with experiment sensing also `/estimator`
//!   ([`ESTIMATOR_TOPIC`]: each drone's EKF state, biases, position σ, motion-capture
//!   age and NIS, the refusal counters and the health flag).
//! * with a scenario `[observer]` or `[[push]]` ([`crate::wrench`]):
//!   [`EXTERNAL_WRENCH_TOPIC`], stamped at the tick: the observer's estimate τ̂_e
//!   (`tau_<coordinate>`, N or N·m, on `q_p` for the decoupled model, on `q` for the full
//!   one), with `[observer] point` the wrench at the point (`force_x..z`, N, and
//!   `moment_x..z` about the point, N·m, world frame; `rank` and `residual` of
//!   [`fpr_core::estimation::wrench_observer::PointWrench`]; NaN before the first tick) and
//!   `refused` (ticks the observer refused); then the plant's truth, the push applied
//!   over the step that ended at the tick: `true_force_x..z` (N, world),
//!   `true_moment_x..z` (about the observer's point, N·m, world; with a point) and
//!   `true_tau_<coordinate>` (`J_vᵀ F` at the true `q`, on the estimate's coordinates).
//! * with `[log] sensors = true` (identification logs, [`Logger::record_sensors`] at
//!   every tick): [`IMU_TOPIC`] (each drone's IMU sample `<drone>_gyro_x..z` (rad/s) and
//!   `<drone>_accel_x..z` (specific force, m/s²), `F_d`, stamped at the end of the step
//!   it measures), [`MOCAP_TOPIC`] (one record per delivered pose: `drone` index, `stamp`
//!   (s, the instant the pose was true), `x, y, z` of `D` (m, `F_o`) and `psi, theta,
//!   phi` of `R_d = R_z(ψ)R_y(θ)R_x(φ)` (rad); logged at its delivery time, i.e. after
//!   the latency), [`COMMANDS_TOPIC`] (the `/rotors` fields at every tick, stamped at
//!   the tick: commands and applied speeds, rad/s, thrust scale), and the metadata
//!   record [`TRUTH_METADATA`]: the plant's true parameters per drone (`<drone>.mass`
//!   (kg), `.MX .MY .MZ` (kg·m) and `.XX .YY .ZZ .XY .XZ .YZ` (kg·m²) of the drone body
//!   at `D` in `F_d` (Khalil), `.k_t` (the model's, N·s²), `.kt_scale` (true over the
//!   model's at `t = 0`), `.kt_drift_rate` (relative change per second, linear up to
//!   `duration`), `.k_d`
//!   (N·m·s²), `.motor_tau`, `.motor_delay` (s)) and `duration` (s).
//!
//! Every log has the metadata record `fpr`: `scenario`, `robot`, `seed`, `error_units`
//! (the `/error` fields' units, `m` or `rad`, comma-separated in field order),
//! `metrics_from` (s, the start of the flight's error statistics) and `drones` (names).
//!
//! JSON numbers are written as `<integer>e-9` (absolute resolution 1e-9 in SI units).
//! Logging only reads the simulation: results are bitwise identical with and without it.

use crate::sim::Simulation;
use foxglove::Encode;
use foxglove::messages::line_primitive::Type;
use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, LinePrimitive, Point3,
    Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use fpr_core::control::Signal;
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::f64::consts::FRAC_PI_2;
use std::fmt::Write as _;
use std::io::{Seek, Write};

/// Topics of the JSON channels.
pub const JSON_TOPICS: [&str; 6] = ["/reference", "/measurement", "/truth", "/error", "/status", "/rotors"];
/// Topic of the 3D scene (`foxglove.SceneUpdate`).
pub const SCENE_TOPIC: &str = "/scene";
/// Topic of the external-wrench channel (scenarios with `[observer]` or `[[push]]`).
pub const EXTERNAL_WRENCH_TOPIC: &str = "/external_wrench";
/// Topic of the estimator channel (experiment sensing only).
pub const ESTIMATOR_TOPIC: &str = "/estimator";
/// IMU samples at every tick (`[log] sensors = true`).
pub const IMU_TOPIC: &str = "/imu";
/// Motion-capture poses as delivered (`[log] sensors = true`).
pub const MOCAP_TOPIC: &str = "/mocap";
/// Rotor commands and speeds at every tick (`[log] sensors = true`).
pub const COMMANDS_TOPIC: &str = "/rotor_commands";
/// Name of the metadata record of the plant's true parameters (`[log] sensors = true`).
pub const TRUTH_METADATA: &str = "fpr_truth";

struct JsonChannel {
    id: u16,
    /// `"name":` of each field, ready to append.
    keys: Vec<String>,
    seq: u32,
}

/// Appends `v` as a JSON number: `<integer>e-9` (absolute resolution 1e-9, integer
/// formatting is several times cheaper than shortest-round-trip float formatting),
/// plain float formatting for huge values, `null` when not finite.
fn push_number(s: &mut String, v: f64) {
    if !v.is_finite() {
        s.push_str("null");
    } else if v.abs() < 9e9 {
        let n = (v * 1e9).round() as i64;
        if n == 0 {
            s.push('0');
        } else {
            let _ = write!(s, "{n}e-9");
        }
    } else {
        let _ = write!(s, "{v}");
    }
}

/// One channel of a log, as its MCAP records declare it.
#[derive(Debug, Clone, PartialEq)]
pub struct LogChannel {
    /// MCAP channel id.
    pub id: u16,
    /// Topic, e.g. `/tf`.
    pub topic: String,
    /// Message encoding: `protobuf` or `json`.
    pub encoding: String,
    /// Schema name, e.g. `foxglove.FrameTransforms`.
    pub schema_name: String,
    /// Schema encoding: `protobuf` (a file descriptor set) or `jsonschema`.
    pub schema_encoding: String,
    /// Schema data.
    pub schema: Vec<u8>,
}

/// An MCAP log being written.
pub struct Logger<W: Write + Seek> {
    writer: mcap::Writer<W>,
    tf: u16,
    tf_seq: u32,
    scene: u16,
    scene_seq: u32,
    /// What the scene draws, in body and rotor frames (one source with the URDF export).
    geometry: fpr_core::geometry::Geometry,
    /// The reference path (line strips, world), written when `path_due` is reached.
    path: Vec<LinePrimitive>,
    /// Simulated time of the next `/scene` update carrying the path, s.
    path_due: f64,
    /// Forward kinematics of the reference-pose ghost.
    ghost: fpr_core::Data,
    /// The two-drone layout of the plant's robot (`None`: not a two-drone robot).
    ghost_layout: Option<fpr_core::two_drone::Layout>,
    json: Vec<JsonChannel>,
    buf: Vec<u8>,
    text: String,
    values: Vec<f64>,
    body_names: Vec<(usize, String)>,
    /// `[log] sensors`: indices in `json` of the IMU, motion-capture and command channels.
    sensor_channels: Option<[usize; 3]>,
    /// Index in `json` of [`EXTERNAL_WRENCH_TOPIC`].
    wrench_channel: Option<usize>,
    /// Messages written (to the file; the live view gets the same).
    pub messages: u64,
    /// The channels written ([`Logger::channels`]).
    advertised: Vec<LogChannel>,
    /// The live view the messages are also streamed to ([`Logger::with_live`]).
    #[cfg(feature = "live")]
    live: Option<crate::live::Live>,
}

fn schema_for(names: &[String]) -> String {
    let mut s = String::from(r#"{"type":"object","properties":{"#);
    for (k, n) in names.iter().enumerate() {
        if k > 0 {
            s.push(',');
        }
        let _ = write!(s, r#""{n}":{{"type":"number"}}"#);
    }
    s.push_str("}}");
    s
}

fn status_names(sim: &Simulation) -> Vec<String> {
    let mut v = Vec::new();
    let per = |v: &mut Vec<String>, base: &str, k: usize| {
        for i in 0..k {
            v.push(format!("{base}{}", i + 1));
        }
    };
    sim.controller.signals(&mut |sig| match sig {
        Signal::Scalar(name, _) => v.push(name.into()),
        Signal::Vector(base, x) => per(&mut v, base, x.len()),
    });
    for f in ["flag_saturated", "flag_near_singular", "flag_clamped", "flag_invalid"] {
        v.push(f.into());
    }
    v
}

fn state_names(sim: &Simulation) -> Vec<String> {
    let mut v: Vec<String> = sim.model.coordinates.clone();
    v.extend(sim.model.coordinates.iter().map(|c| format!("{c}_dot")));
    for d in &sim.model.drones[..sim.model.n_spherical()] {
        for a in ["phi", "theta", "psi"] {
            v.push(format!("{a}_{}", d.name));
        }
    }
    for d in &sim.model.drones[..sim.model.n_spherical()] {
        for a in ["phi", "theta", "psi"] {
            v.push(format!("{a}_{}_dot", d.name));
        }
    }
    v
}

fn rotor_names(sim: &Simulation) -> Vec<String> {
    let mut v = Vec::new();
    for d in &sim.model.drones {
        for j in 1..=4 {
            v.push(format!("{}_cmd_{j}", d.name));
        }
        for j in 1..=4 {
            v.push(format!("{}_omega_{j}", d.name));
        }
        v.push(format!("{}_kt_scale", d.name));
    }
    v
}

/// Fields of [`EXTERNAL_WRENCH_TOPIC`] (see the module documentation).
fn wrench_names(sim: &Simulation) -> Vec<String> {
    let mut v = Vec::new();
    let coords = match &sim.observer {
        Some(o) => o.names(&sim.model),
        None => sim
            .model
            .passive_coordinates
            .iter()
            .map(|&c| format!("tau_{}", sim.model.coordinates[c]))
            .collect(),
    };
    let point = sim.observer.as_ref().is_some_and(|o| o.point.is_some());
    if let Some(o) = &sim.observer {
        v.extend(coords.iter().cloned());
        if o.point.is_some() {
            for f in [
                "force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z", "rank", "residual",
            ] {
                v.push(f.to_owned());
            }
        }
        v.push("refused".to_owned());
    }
    for f in ["true_force_x", "true_force_y", "true_force_z"] {
        v.push(f.to_owned());
    }
    if point {
        for f in ["true_moment_x", "true_moment_y", "true_moment_z"] {
            v.push(f.to_owned());
        }
    }
    v.extend(coords.iter().map(|c| format!("true_{c}")));
    v
}

fn estimator_names(sim: &Simulation) -> Vec<String> {
    let mut v = Vec::new();
    for d in &sim.model.drones {
        let n = &d.name;
        for f in [
            "x", "y", "z", "vx", "vy", "vz", "psi", "theta", "phi", "bg_x", "bg_y", "bg_z", "ba_x", "ba_y", "ba_z",
        ] {
            v.push(format!("{n}_{f}"));
        }
        for f in ["position_std", "mocap_age", "nis", "rejected_outliers"] {
            v.push(format!("{n}_{f}"));
        }
    }
    for f in ["refused_poses", "geometry_failures", "rates_singular", "healthy"] {
        v.push(f.into());
    }
    v
}

/// The plant's true parameters ([`TRUTH_METADATA`]; see the module documentation), from
/// the plant's robot ([`Simulation::plant_model`]).
fn truth_metadata(sim: &Simulation) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    let a = &sim.scenario.actuators;
    let per = |v: &[f64], i: usize, d: f64| match v.len() {
        0 => d,
        1 => v[0],
        _ => v.get(i).copied().unwrap_or(d),
    };
    for (i, d) in sim.plant_model.drones.iter().enumerate() {
        let n = &d.name;
        let mut put = |k: &str, v: f64| {
            m.insert(format!("{n}.{k}"), format!("{v:e}"));
        };
        put("k_t", d.rotors.params.k_t);
        put("k_d", d.rotors.params.k_d);
        put("kt_scale", per(&a.kt_scale, i, 1.0));
        put("kt_drift_rate", per(&a.kt_drift_rate, i, 0.0));
        put("motor_tau", a.tau);
        put("motor_delay", a.delay);
        let p = crate::identify::drone_parameters(&sim.plant_model, i);
        put("mass", p.mass);
        for (k, v) in fpr_core::identification::drone::DRONE_PARAMETERS
            .iter()
            .zip(p.chi)
            .skip(2)
        {
            put(k, v);
        }
    }
    m.insert("duration".into(), format!("{:e}", sim.duration));
    m
}

fn b(x: bool) -> f64 {
    if x { 1.0 } else { 0.0 }
}

/// Length of a drone's thrust arrow in `/scene` per newton of thrust, m/N (0.34 m for
/// the 17 N a 1.7 kg drone hovers with).
pub const THRUST_ARROW_SCALE: f64 = 0.02;
/// Time between two samples of the reference path in `/scene`, s (rounded to a whole
/// number of ticks, at least one).
pub const PATH_SAMPLE_PERIOD: f64 = 0.02;
/// The reference path is written in the first `/scene` update and again every this
/// much log time, s (Foxglove keeps an entity until it is replaced; after a seek the
/// path is back within this time).
pub const PATH_REPEAT_PERIOD: f64 = 1.0;
/// Colour (r, g, b) of a rotor disc spinning in the direct sense about `z_d` (spin `+1`,
/// counter-clockwise seen from `+z_d`): cyan.
pub const SPIN_DIRECT_COLOR: (f64, f64, f64) = (0.1, 0.75, 0.9);
/// Colour (r, g, b) of a rotor disc spinning in the opposite sense (spin `−1`,
/// clockwise seen from `+z_d`): orange.
pub const SPIN_OPPOSITE_COLOR: (f64, f64, f64) = (0.95, 0.5, 0.1);
/// Thickness of a rotor disc along `z_d`, m (a drawing choice).
pub const ROTOR_DISC_THICKNESS: f64 = 0.01;

/// The points a reference names, world frame, m: `(x, y, z)` from the coordinates named
/// `x`, `y`, `z` (a missing one is 0: the platform or joint ① of a free root); then, for
/// `k = 1, 2, …`, the point `(x_k, y_k, z_k)` from coordinates `x<k>`, `y<k>`, `z<k>`
/// (the two-drone joint points `y1 z1 y2 z2` of [`fpr_core::two_drone::Q_X`], in the
/// plane `x = 0`). Other coordinates (angles) are not drawn.
pub fn reference_points(names: &[String], q: &[f64]) -> Vec<nalgebra::Vector3<f64>> {
    let get = |n: &str| names.iter().position(|m| m == n).map(|k| q[k]);
    let point = |suffix: &str| {
        let c: Vec<Option<f64>> = ["x", "y", "z"].iter().map(|a| get(&format!("{a}{suffix}"))).collect();
        c.iter()
            .any(Option::is_some)
            .then(|| nalgebra::Vector3::new(c[0].unwrap_or(0.0), c[1].unwrap_or(0.0), c[2].unwrap_or(0.0)))
    };
    let mut v: Vec<_> = point("").into_iter().collect();
    for k in 1.. {
        match point(&k.to_string()) {
            Some(p) => v.push(p),
            None => break,
        }
    }
    v
}

/// Thrust of drone `i` on the plant, N: `Σ_j s_i k_t ω_j²` with the plant's `k_t`, the
/// applied rotor speeds and thrust scale `s_i` (the `/rotors` fields of the tick).
pub fn drone_thrust(sim: &Simulation, i: usize) -> f64 {
    let k_t = sim.plant_model.drones[i].rotors.params.k_t;
    let w2: f64 = sim.actuators.speeds[i].iter().map(|w| w * w).sum();
    sim.actuators.thrust_scale[i] * k_t * w2
}

fn point3(v: &nalgebra::Vector3<f64>) -> Point3 {
    Point3 {
        x: v[0],
        y: v[1],
        z: v[2],
    }
}

fn pose(v: &nalgebra::Vector3<f64>, q: &nalgebra::UnitQuaternion<f64>) -> Pose {
    Pose {
        position: Some(Vector3 {
            x: v[0],
            y: v[1],
            z: v[2],
        }),
        orientation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

/// World position of point `v` of a frame at `pose`.
fn world(pose: &nalgebra::Isometry3<f64>, v: &nalgebra::Vector3<f64>) -> nalgebra::Vector3<f64> {
    (pose * nalgebra::Point3::from(*v)).coords
}

/// A line primitive in world coordinates.
fn line(kind: Type, thickness: f64, points: Vec<Point3>, color: Option<Color>) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: Some(pose(&nalgebra::Vector3::zeros(), &nalgebra::UnitQuaternion::identity())),
        thickness,
        scale_invariant: false,
        points,
        color,
        colors: vec![],
        indices: vec![],
    }
}

/// The reference path over the flight: one line strip per [`reference_points`] point,
/// sampled every [`PATH_SAMPLE_PERIOD`] (whole ticks) from 0 to the duration.
fn reference_path(sim: &Simulation) -> Vec<LinePrimitive> {
    let every = ((PATH_SAMPLE_PERIOD / sim.dt).round() as u64).max(1);
    let ticks = sim.ticks();
    let mut strips: Vec<Vec<Point3>> = Vec::new();
    let mut k = 0;
    while k <= ticks {
        let r = sim.reference_at(k as f64 * sim.dt);
        for (j, p) in reference_points(&r.names, &r.q).iter().enumerate() {
            if strips.len() <= j {
                strips.push(Vec::new());
            }
            strips[j].push(point3(p));
        }
        k += every;
    }
    strips
        .into_iter()
        .map(|pts| {
            line(
                Type::LineStrip,
                0.006,
                pts,
                Some(Color {
                    r: 0.1,
                    g: 0.8,
                    b: 0.2,
                    a: 0.8,
                }),
            )
        })
        .collect()
}

/// The reference pose drawn as a ghost: the plant's current configuration with the
/// reference put on it — coordinates named by the reference (`q_p`: the platform pose
/// and legs, a drone's position) take their reference values; for a two-drone
/// reference on the joint points `q_x` ([`fpr_core::two_drone::Q_X`]) the geometric
/// model (E3.18–E3.22) places joints ① and ③ at the reference points (x and the drone
/// attitudes as flown, the current assembly mode). Spherical drones keep their current
/// attitudes. `layout`: [`fpr_core::two_drone::Layout::from_model`] of the plant's
/// robot (needed for `q_x` references). Returns `q` (`None` when the geometric model
/// has no solution or `layout` is missing).
pub fn ghost_configuration(sim: &Simulation, layout: Option<&fpr_core::two_drone::Layout>) -> Option<Vec<f64>> {
    use fpr_core::two_drone::{AssemblyMode, Q_X, geometric_model};
    let m = &sim.plant_model;
    let r = &sim.reference;
    let mut q = sim.plant.state().q.clone();
    if r.names.iter().map(String::as_str).eq(Q_X) {
        let layout = layout?;
        let f = [sim.plant.rotor_frame(0), sim.plant.rotor_frame(1)];
        let rot = |k: usize| f[k].rotation.to_rotation_matrix().into_inner();
        let mut poses =
            layout.poses_from_rotor_frames(&rot(0), &f[0].translation.vector, &rot(1), &f[1].translation.vector);
        poses.r1[1] = r.q[0];
        poses.r1[2] = r.q[1];
        poses.r2[1] = r.q[2];
        poses.r2[2] = r.q[3];
        let mode = match m.coordinate_index("q2").map(|c| q[c]) {
            Some(q2) if q2 < 0.0 => AssemblyMode::Negative,
            _ => AssemblyMode::Positive,
        };
        let sol = geometric_model(&layout.geometry, &poses, mode).ok()?;
        let names = ["y", "x", "z", "psi", "theta", "phi", "q2", "q3", "phi1"];
        for (n, v) in names.iter().zip(sol.q).chain([(&"q4", sol.pivot)]) {
            if let Some(c) = m.coordinate_index(n) {
                q[c] = v;
            }
        }
    } else {
        for (n, v) in r.names.iter().zip(&r.q) {
            if let Some(c) = m.coordinate_index(n) {
                q[c] = *v;
            }
        }
    }
    Some(q)
}

/// Colour of the reference-pose ghost (translucent green).
pub const GHOST_COLOR: Color = Color {
    r: 0.1,
    g: 0.8,
    b: 0.2,
    a: 0.35,
};

impl<W: Write + Seek> Logger<W> {
    /// Starts a log of `sim` on `w` (schemas and channels written now).
    pub fn new(w: W, sim: &Simulation) -> Result<Self, mcap::McapError> {
        // LZ4 chunks: several times cheaper to write than zstd, files ~1.5x larger.
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .create(w)?;
        let schema = FrameTransforms::get_schema().ok_or(mcap::McapError::UnexpectedEof)?;
        let sid = writer.add_schema(&schema.name, &schema.encoding, &schema.data)?;
        let mut meta = BTreeMap::new();
        let mut advertised = Vec::new();
        let mut advertise = |id: u16, topic: &str, encoding: &str, schema: (&str, &str, &[u8])| {
            advertised.push(LogChannel {
                id,
                topic: topic.into(),
                encoding: encoding.into(),
                schema_name: schema.0.into(),
                schema_encoding: schema.1.into(),
                schema: schema.2.to_vec(),
            })
        };
        let tf = writer.add_channel(sid, "/tf", "protobuf", &meta)?;
        advertise(tf, "/tf", "protobuf", (&schema.name, &schema.encoding, &schema.data));
        let scene_schema = SceneUpdate::get_schema().ok_or(mcap::McapError::UnexpectedEof)?;
        let scid = writer.add_schema(&scene_schema.name, &scene_schema.encoding, &scene_schema.data)?;
        let scene = writer.add_channel(scid, SCENE_TOPIC, "protobuf", &meta)?;
        advertise(
            scene,
            SCENE_TOPIC,
            "protobuf",
            (&scene_schema.name, &scene_schema.encoding, &scene_schema.data),
        );
        let mut groups: Vec<(&str, Vec<String>)> = JSON_TOPICS
            .iter()
            .copied()
            .zip([
                sim.reference.names.clone(),
                state_names(sim),
                state_names(sim),
                sim.metrics.names.clone(),
                status_names(sim),
                rotor_names(sim),
            ])
            .collect();
        if sim.sensor.experiment.is_some() {
            groups.push((ESTIMATOR_TOPIC, estimator_names(sim)));
        }
        let wrench_channel = sim.push_truth.is_some().then(|| {
            groups.push((EXTERNAL_WRENCH_TOPIC, wrench_names(sim)));
            groups.len() - 1
        });
        let sensor_channels = sim.log_sensors.is_some().then(|| {
            let k = groups.len();
            let mut imu = Vec::new();
            for d in &sim.model.drones {
                for f in ["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"] {
                    imu.push(format!("{}_{f}", d.name));
                }
            }
            groups.push((IMU_TOPIC, imu));
            groups.push((
                MOCAP_TOPIC,
                ["drone", "stamp", "x", "y", "z", "psi", "theta", "phi"]
                    .iter()
                    .map(|s| s.to_string())
                    .collect(),
            ));
            groups.push((COMMANDS_TOPIC, rotor_names(sim)));
            [k, k + 1, k + 2]
        });
        let mut json = Vec::new();
        for (topic, names) in groups {
            let schema = schema_for(&names);
            let s = writer.add_schema(&topic[1..], "jsonschema", schema.as_bytes())?;
            let id = writer.add_channel(s, topic, "json", &meta)?;
            advertise(id, topic, "json", (&topic[1..], "jsonschema", schema.as_bytes()));
            json.push(JsonChannel {
                id,
                keys: names.iter().map(|n| format!("\"{n}\":")).collect(),
                seq: 0,
            });
        }
        meta.insert("scenario".to_owned(), sim.scenario.name.clone());
        meta.insert("robot".to_owned(), sim.model.name.clone());
        meta.insert("seed".to_owned(), sim.scenario.seed.to_string());
        // What `fpr report` needs to redo the flight's error table from `/error`.
        meta.insert("error_units".to_owned(), sim.metrics.units.join(","));
        meta.insert("metrics_from".to_owned(), sim.scenario.metrics_from.to_string());
        meta.insert(
            "drones".to_owned(),
            sim.model
                .drones
                .iter()
                .map(|d| d.name.as_str())
                .collect::<Vec<_>>()
                .join(","),
        );
        writer.write_metadata(&mcap::records::Metadata {
            name: "fpr".into(),
            metadata: meta,
        })?;
        if sensor_channels.is_some() {
            writer.write_metadata(&mcap::records::Metadata {
                name: TRUTH_METADATA.into(),
                metadata: truth_metadata(sim),
            })?;
        }
        let body_names = (0..sim.model.bodies.len())
            .filter(|&k| sim.plant.body_pose(k).is_some())
            .map(|k| (k, sim.model.bodies[k].name.clone()))
            .collect();
        // The plant's robot: the scene draws what the plant flies (same structure as the
        // controller's robot, possibly other numbers: `plant_robot`).
        let geometry = fpr_core::geometry::robot_geometry(&sim.plant_model);
        let path = reference_path(sim);
        Ok(Self {
            writer,
            tf,
            tf_seq: 0,
            scene,
            scene_seq: 0,
            geometry,
            path,
            path_due: f64::NEG_INFINITY,
            ghost: fpr_core::Data::new(&sim.plant_model),
            ghost_layout: fpr_core::two_drone::Layout::from_model(&sim.plant_model),
            json,
            buf: Vec::with_capacity(4096),
            text: String::with_capacity(4096),
            values: Vec::with_capacity(256),
            body_names,
            sensor_channels,
            wrench_channel,
            messages: 0,
            advertised,
            #[cfg(feature = "live")]
            live: None,
        })
    }

    /// [`Logger::new`], every message also streamed to `live` (its channels advertised
    /// now, the same topics, schemas and bytes as the file's; `live` stops when the log
    /// is finished or dropped).
    #[cfg(feature = "live")]
    pub fn with_live(w: W, sim: &Simulation, mut live: crate::live::Live) -> Result<Self, Box<dyn std::error::Error>> {
        let mut l = Self::new(w, sim)?;
        for c in &l.advertised {
            live.add_channel(
                c.id,
                &c.topic,
                &c.encoding,
                (&c.schema_name, &c.schema_encoding, &c.schema),
            )?;
        }
        l.live = Some(live);
        Ok(l)
    }

    /// The live view the messages are streamed to, if any.
    #[cfg(feature = "live")]
    pub fn live(&self) -> Option<&crate::live::Live> {
        self.live.as_ref()
    }

    /// The channels of the log: id, topic, message encoding, schema.
    pub fn channels(&self) -> &[LogChannel] {
        &self.advertised
    }

    /// Writes the identification channels of the tick that just ran (call after every
    /// [`Simulation::step`]; nothing without `[log] sensors = true`).
    pub fn record_sensors(&mut self, sim: &Simulation) -> Result<(), mcap::McapError> {
        let (Some([imu, mocap, cmd]), Some(sensors)) = (self.sensor_channels, &sim.log_sensors) else {
            return Ok(());
        };
        let t = sim.time();
        let tk = (t - sim.dt).max(0.0);
        self.values.clear();
        for s in sensors.imu() {
            self.values.extend(s.gyro.iter());
            self.values.extend(s.accel.iter());
        }
        self.write_json(imu, t)?;
        for r in sensors.mocap() {
            let a = fpr_core::rotation::zyx_angles(&r.pose.rotation);
            self.values.clear();
            self.values.extend([r.drone as f64, r.pose.time]);
            self.values.extend(r.pose.position.iter());
            self.values.extend(a.iter());
            self.write_json(mocap, r.arrival)?;
        }
        self.values.clear();
        for i in 0..sim.model.n_drones() {
            self.values.extend_from_slice(&sim.commands[i]);
            self.values.extend_from_slice(&sim.actuators.speeds[i]);
            self.values.push(sim.actuators.thrust_scale[i]);
        }
        self.write_json(cmd, tk)
    }

    fn header(channel_id: u16, sequence: u32, t: f64) -> MessageHeader {
        let ns = (t * 1e9).round().max(0.0) as u64;
        MessageHeader {
            channel_id,
            sequence,
            log_time: ns,
            publish_time: ns,
        }
    }

    fn write_json(&mut self, k: usize, t: f64) -> Result<(), mcap::McapError> {
        let ch = &mut self.json[k];
        self.text.clear();
        self.text.push('{');
        for (i, (key, v)) in ch.keys.iter().zip(&self.values).enumerate() {
            if i > 0 {
                self.text.push(',');
            }
            self.text.push_str(key);
            push_number(&mut self.text, *v);
        }
        self.text.push('}');
        let h = Self::header(ch.id, ch.seq, t);
        ch.seq += 1;
        self.writer.write_to_known_channel(&h, self.text.as_bytes())?;
        #[cfg(feature = "live")]
        if let Some(l) = &self.live {
            l.log(h.channel_id, self.text.as_bytes(), h.log_time);
        }
        self.messages += 1;
        Ok(())
    }

    /// Records the simulation's current tick (call after [`Simulation::step`]).
    pub fn record(&mut self, sim: &Simulation) -> Result<(), mcap::McapError> {
        let t = sim.time();
        // The tick that just ran (see the module documentation).
        let tk = (t - sim.dt).max(0.0);
        let ns = (t * 1e9).round() as u64;
        let stamp = Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32);
        let tf = |parent: &str, child: String, p: &nalgebra::Isometry3<f64>| {
            let q = p.rotation;
            FrameTransform {
                timestamp: Some(stamp),
                parent_frame_id: parent.to_owned(),
                child_frame_id: child,
                translation: Some(Vector3 {
                    x: p.translation.vector[0],
                    y: p.translation.vector[1],
                    z: p.translation.vector[2],
                }),
                rotation: Some(Quaternion {
                    x: q.i,
                    y: q.j,
                    z: q.k,
                    w: q.w,
                }),
            }
        };
        let mut transforms = Vec::with_capacity(self.body_names.len() + sim.model.n_drones() + 1);
        for (k, name) in &self.body_names {
            if let Some(p) = sim.plant.body_pose(*k) {
                transforms.push(tf("world", name.clone(), &p));
            }
        }
        for (i, d) in sim.model.drones.iter().enumerate() {
            transforms.push(tf("world", format!("{}_rotors", d.name), &sim.plant.rotor_frame(i)));
        }
        let msg = FrameTransforms { transforms };
        self.buf.clear();
        msg.encode(&mut self.buf).map_err(|_| mcap::McapError::UnexpectedEof)?;
        let h = Self::header(self.tf, self.tf_seq, t);
        self.tf_seq += 1;
        #[cfg(feature = "live")]
        if let Some(l) = &self.live {
            l.time(h.log_time);
            l.log(h.channel_id, &self.buf, h.log_time);
        }
        self.writer.write_to_known_channel(&h, &self.buf)?;
        self.messages += 1;
        // /scene
        let scene = self.scene(sim, stamp);
        self.buf.clear();
        scene
            .encode(&mut self.buf)
            .map_err(|_| mcap::McapError::UnexpectedEof)?;
        let h = Self::header(self.scene, self.scene_seq, t);
        self.scene_seq += 1;
        #[cfg(feature = "live")]
        if let Some(l) = &self.live {
            l.log(h.channel_id, &self.buf, h.log_time);
        }
        self.writer.write_to_known_channel(&h, &self.buf)?;
        self.messages += 1;

        // /reference
        self.values.clear();
        self.values.extend_from_slice(&sim.reference.q);
        self.write_json(0, tk)?;
        // /measurement
        let m = &sim.sensor.measurement;
        self.values.clear();
        for v in [&m.q, &m.qd, &m.eta, &m.eta_dot] {
            self.values.extend_from_slice(v);
        }
        self.write_json(1, tk)?;
        // /truth
        let s = sim.plant.state();
        self.values.clear();
        for v in [&s.q, &s.qd, &s.eta, &s.eta_dot] {
            self.values.extend_from_slice(v);
        }
        self.write_json(2, t)?;
        // /error
        self.values.clear();
        self.values.extend_from_slice(&sim.errors);
        self.write_json(3, tk)?;
        // /status
        self.values.clear();
        let values = &mut self.values;
        sim.controller.signals(&mut |sig| match sig {
            Signal::Scalar(_, x) => values.push(x),
            Signal::Vector(_, x) => values.extend_from_slice(x),
        });
        let f = sim.controller.flags();
        self.values.extend([
            b(f.rotor_saturated),
            b(f.near_singular),
            b(f.setpoint_clamped || f.vertical_thrust_clamped),
            b(f.invalid_input),
        ]);
        self.write_json(4, tk)?;
        // /rotors
        self.values.clear();
        for i in 0..sim.model.n_drones() {
            self.values.extend_from_slice(&sim.commands[i]);
            self.values.extend_from_slice(&sim.actuators.speeds[i]);
            self.values.push(sim.actuators.thrust_scale[i]);
        }
        self.write_json(5, tk)?;
        // /estimator
        if let Some(p) = &sim.sensor.experiment {
            self.values.clear();
            let est = &p.estimator;
            let h = est.health();
            for i in 0..2 {
                let e = est.ekf(i);
                let a = e.angles_zyx();
                self.values.extend(e.position().iter());
                self.values.extend(e.velocity().iter());
                self.values.extend(a.iter());
                self.values.extend(e.gyro_bias().iter());
                self.values.extend(e.accel_bias().iter());
                self.values.extend([
                    h.position_std[i],
                    h.mocap_age[i],
                    e.status().last_nis,
                    e.status().rejected_outliers as f64,
                ]);
            }
            self.values.extend([
                p.refused_poses as f64,
                p.geometry_failures as f64,
                b(h.rates_singular),
                b(h.ok()),
            ]);
            self.write_json(6, t)?;
        }
        if let (Some(k), Some(truth)) = (self.wrench_channel, &sim.push_truth) {
            self.values.clear();
            if let Some(o) = &sim.observer {
                self.values.extend_from_slice(o.state.external());
                if o.point.is_some() {
                    match &o.at_point {
                        Some(w) => {
                            self.values.extend(w.force.iter().chain(w.moment.iter()));
                            self.values.extend([w.rank as f64, w.residual]);
                        }
                        None => self.values.extend([f64::NAN; 8]),
                    }
                }
                self.values.push(o.refused as f64);
            }
            self.values.extend(truth.force.iter());
            if sim.observer.as_ref().is_some_and(|o| o.point.is_some()) {
                self.values.extend(truth.moment.iter());
            }
            self.values.extend_from_slice(&truth.tau);
            self.write_json(k, tk)?;
        }
        Ok(())
    }

    /// The scene of the current tick: entity `robot` (replaced at every update) and,
    /// when due, entity `reference_path` (see the module documentation).
    fn scene(&mut self, sim: &Simulation, stamp: Timestamp) -> SceneUpdate {
        use fpr_core::geometry::{GeometryFrame, SegmentKind};
        let color = |r: f64, g: f64, b: f64| Some(Color { r, g, b, a: 1.0 });
        // World pose of the frame a primitive is fixed in (`None`: a body of the virtual
        // chain, which the plant does not build and which has no drawn segment).
        let frame_pose = |f: GeometryFrame| match f {
            GeometryFrame::Body(k) => sim.plant.body_pose(k),
            GeometryFrame::Rotors(i) => Some(sim.plant.rotor_frame(i)),
        };
        let mut mechanism = Vec::with_capacity(2 * self.geometry.segments.len());
        for sg in self
            .geometry
            .segments
            .iter()
            .filter(|s| s.kind != SegmentKind::RotorArm)
        {
            if let Some(pose) = frame_pose(sg.frame) {
                mechanism.push(point3(&world(&pose, &sg.from)));
                mechanism.push(point3(&world(&pose, &sg.to)));
            }
        }
        let mut lines = vec![line(Type::LineList, 0.015, mechanism, color(0.6, 0.6, 0.6))];
        let palette = [(0.9, 0.2, 0.2), (0.2, 0.4, 0.9), (0.9, 0.6, 0.1), (0.6, 0.2, 0.8)];
        let (mut spheres, mut cylinders, mut arrows) = (Vec::new(), Vec::new(), Vec::new());
        for (i, d) in sim.plant_model.drones.iter().enumerate() {
            let (r, g, b) = palette[i % palette.len()];
            let f = sim.plant.rotor_frame(i);
            let mut arms = Vec::with_capacity(8);
            for sg in self.geometry.segments.iter() {
                if sg.kind == SegmentKind::RotorArm && sg.frame == GeometryFrame::Rotors(i) {
                    arms.push(point3(&world(&f, &sg.from)));
                    arms.push(point3(&world(&f, &sg.to)));
                }
            }
            lines.push(line(Type::LineList, 0.01, arms, color(r, g, b)));
            for disc in self.geometry.rotors.iter().filter(|c| c.drone == i) {
                let (cr, cg, cb) = if d.rotors.params.spin[disc.rotor] > 0 {
                    SPIN_DIRECT_COLOR
                } else {
                    SPIN_OPPOSITE_COLOR
                };
                cylinders.push(CylinderPrimitive {
                    pose: Some(pose(&world(&f, &disc.centre), &f.rotation)),
                    size: Some(Vector3 {
                        x: 2.0 * disc.radius,
                        y: 2.0 * disc.radius,
                        z: ROTOR_DISC_THICKNESS,
                    }),
                    bottom_scale: 1.0,
                    top_scale: 1.0,
                    color: Some(Color {
                        r: cr,
                        g: cg,
                        b: cb,
                        a: 0.6,
                    }),
                });
            }
            // Thrust along z_d: the arrow's +x axis is z_d (R_d R_y(−π/2) maps x to z_d).
            let length = THRUST_ARROW_SCALE * drone_thrust(sim, i);
            let along_z = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::y_axis(), -FRAC_PI_2);
            arrows.push(ArrowPrimitive {
                pose: Some(pose(&f.translation.vector, &(f.rotation * along_z))),
                shaft_length: 0.8 * length,
                shaft_diameter: 0.012,
                head_length: 0.2 * length,
                head_diameter: 0.03,
                color: color(r, g, b),
            });
        }
        let identity = nalgebra::UnitQuaternion::identity();
        for v in reference_points(&sim.reference.names, &sim.reference.q) {
            spheres.push(SpherePrimitive {
                pose: Some(pose(&v, &identity)),
                size: Some(Vector3 {
                    x: 0.04,
                    y: 0.04,
                    z: 0.04,
                }),
                color: color(0.1, 0.8, 0.2),
            });
        }
        let cubes = match sim.scenario.floor {
            Some(fl) => vec![CubePrimitive {
                pose: Some(pose(&nalgebra::Vector3::new(0.0, 0.0, fl.height - 0.005), &identity)),
                size: Some(Vector3 {
                    x: 4.0,
                    y: 4.0,
                    z: 0.01,
                }),
                color: Some(Color {
                    r: 0.5,
                    g: 0.5,
                    b: 0.45,
                    a: 0.6,
                }),
            }],
            None => vec![],
        };
        let entity = |id: &str| SceneEntity {
            timestamp: Some(stamp),
            frame_id: "world".into(),
            id: id.into(),
            lifetime: None,
            frame_locked: false,
            metadata: vec![],
            arrows: vec![],
            cubes: vec![],
            spheres: vec![],
            cylinders: vec![],
            lines: vec![],
            triangles: vec![],
            texts: vec![],
            models: vec![],
        };
        let mut entities = vec![SceneEntity {
            arrows,
            cubes,
            spheres,
            cylinders,
            lines,
            ..entity("robot")
        }];
        if let Some(q) = ghost_configuration(sim, self.ghost_layout.as_ref())
            && fpr_core::kinematics::forward_kinematics(&sim.plant_model, &mut self.ghost, &q).is_ok()
        {
            let d = &self.ghost;
            let eta = &sim.plant.state().eta;
            let mut spherical = 0;
            let rotor_frames: Vec<nalgebra::Isometry3<f64>> = sim
                .plant_model
                .drones
                .iter()
                .map(|dr| {
                    let (r, o) = match &dr.attachment {
                        fpr_core::model::Attachment::Rigid {
                            body, rotation, origin, ..
                        } => (
                            d.rotations[*body] * rotation,
                            d.positions[*body] + d.rotations[*body] * origin,
                        ),
                        fpr_core::model::Attachment::Spherical { .. } => {
                            let e = nalgebra::Vector3::new(
                                eta[3 * spherical],
                                eta[3 * spherical + 1],
                                eta[3 * spherical + 2],
                            );
                            spherical += 1;
                            (
                                fpr_core::rotation::bryant_xyz(&e),
                                d.positions[dr.joint_body] + d.rotations[dr.joint_body] * dr.joint_point,
                            )
                        }
                    };
                    let rot = nalgebra::UnitQuaternion::from_matrix(&r);
                    nalgebra::Isometry3::from_parts(o.into(), rot)
                })
                .collect();
            let mut points = Vec::with_capacity(2 * self.geometry.segments.len());
            for sg in &self.geometry.segments {
                let f = match sg.frame {
                    GeometryFrame::Body(k) => nalgebra::Isometry3::from_parts(
                        d.positions[k].into(),
                        nalgebra::UnitQuaternion::from_matrix(&d.rotations[k]),
                    ),
                    GeometryFrame::Rotors(i) => rotor_frames[i],
                };
                points.push(point3(&world(&f, &sg.from)));
                points.push(point3(&world(&f, &sg.to)));
            }
            entities.push(SceneEntity {
                lines: vec![line(Type::LineList, 0.012, points, Some(GHOST_COLOR))],
                ..entity("reference_pose")
            });
        }
        let t = sim.time();
        if t >= self.path_due {
            self.path_due = t + PATH_REPEAT_PERIOD;
            entities.push(SceneEntity {
                lines: self.path.clone(),
                ..entity("reference_path")
            });
        }
        // Each rotor's thrust `s_i k_t ω_j²` as an arrow from its disc along `z_d`, at the
        // drones' scale (the four of a drone add up to its arrow's length), coloured by spin.
        let mut rotor_arrows = Vec::with_capacity(self.geometry.rotors.len());
        for (i, d) in sim.plant_model.drones.iter().enumerate() {
            let f = sim.plant.rotor_frame(i);
            let along_z = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::y_axis(), -FRAC_PI_2);
            let k = sim.actuators.thrust_scale[i] * d.rotors.params.k_t;
            for disc in self.geometry.rotors.iter().filter(|c| c.drone == i) {
                let w = sim.actuators.speeds[i][disc.rotor];
                let length = THRUST_ARROW_SCALE * k * w * w;
                let (cr, cg, cb) = if d.rotors.params.spin[disc.rotor] > 0 {
                    SPIN_DIRECT_COLOR
                } else {
                    SPIN_OPPOSITE_COLOR
                };
                rotor_arrows.push(ArrowPrimitive {
                    pose: Some(pose(&world(&f, &disc.centre), &(f.rotation * along_z))),
                    shaft_length: 0.8 * length,
                    shaft_diameter: 0.006,
                    head_length: 0.2 * length,
                    head_diameter: 0.015,
                    color: color(cr, cg, cb),
                });
            }
        }
        entities.push(SceneEntity {
            arrows: rotor_arrows,
            ..entity("rotor_thrust")
        });
        SceneUpdate {
            deletions: vec![],
            entities,
        }
    }

    /// Finishes the file (summary, indexes) and returns the writer's sink.
    pub fn finish(mut self) -> Result<(), mcap::McapError> {
        self.writer.finish()?;
        #[cfg(feature = "live")]
        if let Some(mut l) = self.live.take() {
            l.stop();
        }
        Ok(())
    }
}
