//! The daemon's flight core in process (no shared memory), on a flying robot fed by the
//! simulator's sensor models: the cost of the **critical path** (both IMU samples →
//! [`Flight::on_imu`] → [`Flight::tick`] → commands), and of the **deferred** work (a
//! motion-capture pose → [`Flight::on_mocap`]: the EKF's delayed-measurement correction
//! with its 8 ms re-integration), which the daemon runs after the commands are out.
//!
//! Run with `cargo bench -p fpr-sim --bench daemon_tick`. The latency through shared
//! memory is measured by `cargo run --release -p fpr-sim --example daemon_latency`.

use criterion::{Criterion, criterion_group, criterion_main};
use fpr_daemon::config::DaemonConfig;
use fpr_daemon::flight::Flight;
use fpr_daemon::messages::{ImuSample, MocapPose, ModeRequest, Request};
use fpr_daemon::mode::Mode;
use fpr_sim::actuator::Actuators;
use fpr_sim::scenario::Scenario;
use fpr_sim::sensors::{SensorParams, Sensors};
use fpr_sim::sim::Simulation;
use nalgebra::UnitQuaternion;
use std::time::{Duration, Instant};

struct Rig {
    flight: Flight,
    plant: fpr_sim::Plant,
    actuators: Actuators,
    sensors: Sensors,
    k: u64,
}

/// Time spent in the timed parts of one tick.
#[derive(Default)]
struct Spent {
    critical: Duration,
    mocap: Duration,
    poses: u64,
}

impl Rig {
    fn new() -> Self {
        let sim = Simulation::new(Scenario::load("experiment_54s_low").unwrap()).unwrap();
        let robot = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/two_drones_prototype.toml");
        let (model, file) = fpr_core::parse::load(&robot).unwrap();
        let params = fpr_core::parse::two_drone_params(&file, &model, 0.001, "prototype").unwrap();
        let flight = Flight::new(model, params, None, DaemonConfig::default()).unwrap();
        let actuators = Actuators::new(&sim.plant, sim.scenario.actuators.clone(), 0.001, 1e4, &[[0.0; 4]; 2]);
        let sensors = Sensors::new(
            2,
            SensorParams {
                seed: 3,
                ..Default::default()
            },
            0.0,
        )
        .unwrap();
        Self {
            flight,
            plant: sim.plant,
            actuators,
            sensors,
            k: 0,
        }
    }

    fn step(&mut self, spent: &mut Spent) {
        let dt = 0.001;
        self.sensors.sample(&self.plant, if self.k == 0 { 0.0 } else { dt });
        let ts = 1_000_000_000 + self.k * 1_000_000;
        let mut imu = [ImuSample::default(); 2];
        for (i, s) in self.sensors.imu().iter().enumerate() {
            imu[i] = ImuSample {
                timestamp_ns: ts,
                seq: self.k + 1,
                drone: i as u32,
                reserved: 0,
                gyro_rad_s: s.gyro.into(),
                accel_m_s2: s.accel.into(),
            };
        }
        let mocap: Vec<MocapPose> = self
            .sensors
            .mocap()
            .iter()
            .map(|m| {
                let q = UnitQuaternion::from_matrix(&m.pose.rotation);
                MocapPose {
                    timestamp_ns: 1_000_000_000 + (m.pose.time * 1e9).round() as u64,
                    seq: self.k + 1,
                    body: m.drone as u32,
                    reserved: 0,
                    position_m: m.pose.position.into(),
                    orientation_xyzw: [q.i, q.j, q.k, q.w],
                }
            })
            .collect();
        let t0 = Instant::now();
        for s in &imu {
            self.flight.on_imu(s);
        }
        self.flight.tick(false, false);
        let c = *self.flight.commands();
        let t1 = Instant::now();
        for m in &mocap {
            self.flight.on_mocap(m);
        }
        let t2 = Instant::now();
        spent.critical += t1 - t0;
        spent.mocap += t2 - t1;
        spent.poses += mocap.len() as u64;
        self.flight.clear_changes();
        self.actuators.apply(&mut self.plant, self.k as f64 * dt, &c);
        self.plant.step(dt);
        self.k += 1;
    }

    fn request(&mut self, r: Request) {
        self.flight.on_request(&ModeRequest {
            request: r as u32,
            ..Default::default()
        });
    }

    /// Ground phase, arm, take-off: the robot ends up tracking its hold point.
    fn fly(&mut self) {
        let mut s = Spent::default();
        for _ in 0..1000 {
            self.step(&mut s);
        }
        self.request(Request::Arm);
        for _ in 0..500 {
            self.step(&mut s);
        }
        self.request(Request::TakeOff);
        for _ in 0..4000 {
            self.step(&mut s);
        }
        assert!(self.flight.mode().flying(), "{:?}", self.flight.mode());
        assert_ne!(
            self.flight.mode(),
            Mode::Hold,
            "failsafe: {:#x}",
            self.flight.status.failsafe
        );
    }
}

fn benches(c: &mut Criterion) {
    let mut rig = Rig::new();
    rig.fly();
    let mut g = c.benchmark_group("daemon_tick");
    g.bench_function("critical path (2 IMU samples, tick, commands)", |b| {
        b.iter_custom(|iters| {
            let mut s = Spent::default();
            for _ in 0..iters {
                rig.step(&mut s);
            }
            s.critical
        })
    });
    g.bench_function("deferred: one mocap pose (EKF correction, 8 ms re-integration)", |b| {
        b.iter_custom(|iters| {
            let mut s = Spent::default();
            while s.poses < iters {
                rig.step(&mut s);
            }
            s.mocap.mul_f64(iters as f64 / s.poses as f64)
        })
    });
    g.finish();
}

criterion_group!(daemon, benches);
criterion_main!(daemon);
