//! The daemon's flight core in process against the plant, fed by the simulator's sensor
//! models as the SITL driver feeds it (no shared memory). Shared with `#[path]` by
//! `tests/flight.rs` and `benches/daemon_tick.rs`.
#![allow(dead_code)]

use fpr_daemon::config::DaemonConfig;
use fpr_daemon::flight::Flight;
use fpr_daemon::messages::{ImuSample, MocapPose, ModeRequest, Request};
use fpr_sim::actuator::Actuators;
use fpr_sim::scenario::Scenario;
use fpr_sim::sensors::{SensorParams, Sensors};
use fpr_sim::sim::Simulation;
use nalgebra::UnitQuaternion;

/// Plant, actuators and sensors of `experiment_54s_low` around a [`Flight`] of the
/// prototype with the default configuration.
pub struct Rig {
    /// The flight core.
    pub flight: Flight,
    /// The plant.
    pub plant: fpr_sim::Plant,
    /// Its actuators.
    pub actuators: Actuators,
    /// Sensor models (default figures, seed 3).
    pub sensors: Sensors,
    /// Ticks run.
    pub k: u64,
}

/// The messages of one tick.
pub struct Samples {
    /// One IMU sample per drone.
    pub imu: [ImuSample; 2],
    /// The motion-capture poses delivered at this tick.
    pub mocap: Vec<MocapPose>,
}

impl Rig {
    /// A rig whose actuator models cover `duration` s.
    pub fn new(duration: f64) -> Self {
        let sim = Simulation::new(Scenario::load("experiment_54s_low").unwrap()).unwrap();
        let robot = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/two_drones_prototype.toml");
        let (model, file) = fpr_core::parse::load(&robot).unwrap();
        let params = fpr_core::parse::two_drone_params(&file, &model, 0.001, "prototype").unwrap();
        let flight = Flight::new(model, params, None, DaemonConfig::default()).unwrap();
        let actuators = Actuators::new(
            &sim.plant,
            sim.scenario.actuators.clone(),
            0.001,
            duration,
            &[[0.0; 4]; 2],
        );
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

    /// Samples the sensors at this tick: the messages a driver would publish
    /// (sensor clock: 1 s + k ms).
    pub fn sample(&mut self) -> Samples {
        self.sensors.sample(&self.plant, if self.k == 0 { 0.0 } else { 0.001 });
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
        let mocap = self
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
        Samples { imu, mocap }
    }

    /// Applies the flight core's commands and steps the plant 1 ms.
    pub fn advance(&mut self) {
        self.flight.clear_changes();
        let c = *self.flight.commands();
        self.actuators.apply(&mut self.plant, self.k as f64 * 0.001, &c);
        self.plant.step(0.001);
        self.k += 1;
    }

    /// A pilot's request.
    pub fn request(&mut self, r: Request) -> bool {
        self.flight.on_request(&ModeRequest {
            request: r as u32,
            ..Default::default()
        })
    }
}
