//! The daemon's flight core ([`fpr_daemon::flight::Flight`]) in process against the
//! plant (no shared memory): the setpoint-stream path and its loss failsafe, and no
//! heap allocation in any of its per-tick calls.

#[path = "../../../tests/support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::count as allocs;

use fpr_daemon::config::DaemonConfig;
use fpr_daemon::flight::Flight;
use fpr_daemon::messages::{ImuSample, MocapPose, ModeRequest, Request, Setpoint, SetpointKind, failsafe};
use fpr_daemon::mode::Mode;
use fpr_sim::actuator::Actuators;
use fpr_sim::scenario::Scenario;
use fpr_sim::sensors::{SensorParams, Sensors};
use fpr_sim::sim::Simulation;
use nalgebra::UnitQuaternion;

struct Rig {
    flight: Flight,
    plant: fpr_sim::Plant,
    actuators: Actuators,
    sensors: Sensors,
    k: u64,
    /// Heap allocations inside the flight core's calls.
    flight_allocs: u64,
}

impl Rig {
    fn new() -> Self {
        let sim = Simulation::new(Scenario::load("experiment_54s_low").unwrap()).unwrap();
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/two_drones_prototype.toml");
        let (model, file) = fpr_core::parse::load(&root).unwrap();
        let params = fpr_core::parse::two_drone_params(&file, &model, 0.001, "prototype").unwrap();
        let flight = Flight::new(model, params, None, DaemonConfig::default()).unwrap();
        let actuators = Actuators::new(&sim.plant, sim.scenario.actuators.clone(), 0.001, 60.0, &[[0.0; 4]; 2]);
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
            flight_allocs: 0,
        }
    }

    /// One tick of the SITL loop, in process.
    fn step(&mut self) {
        let dt = 0.001;
        self.sensors.sample(&self.plant, if self.k == 0 { 0.0 } else { dt });
        let ts = 1_000_000_000 + self.k * 1_000_000;
        let imu = self.sensors.imu().to_vec();
        let mocap = self.sensors.mocap().to_vec();
        let a0 = allocs();
        for (i, s) in imu.iter().enumerate() {
            assert!(self.flight.on_imu(&ImuSample {
                timestamp_ns: ts,
                seq: self.k + 1,
                drone: i as u32,
                reserved: 0,
                gyro_rad_s: s.gyro.into(),
                accel_m_s2: s.accel.into(),
            }));
        }
        for m in mocap {
            let q = UnitQuaternion::from_matrix(&m.pose.rotation);
            assert!(self.flight.on_mocap(&MocapPose {
                timestamp_ns: 1_000_000_000 + (m.pose.time * 1e9).round() as u64,
                seq: self.k + 1,
                body: m.drone as u32,
                reserved: 0,
                position_m: m.pose.position.into(),
                orientation_xyzw: [q.i, q.j, q.k, q.w],
            }));
        }
        self.flight.tick(false, false);
        self.flight.clear_changes();
        let c = *self.flight.commands();
        self.flight_allocs += allocs() - a0;
        self.actuators.apply(&mut self.plant, self.k as f64 * dt, &c);
        self.plant.step(dt);
        self.k += 1;
    }

    fn run(&mut self, seconds: f64) {
        for _ in 0..(seconds * 1000.0).round() as u64 {
            self.step();
        }
    }

    fn request(&mut self, r: Request) -> bool {
        let a0 = allocs();
        let ok = self.flight.on_request(&ModeRequest {
            request: r as u32,
            ..Default::default()
        });
        self.flight_allocs += allocs() - a0;
        ok
    }
}

#[test]
fn a_lost_setpoint_stream_holds_position_and_tracking_resumes_with_it() {
    let mut rig = Rig::new();
    assert!(!rig.request(Request::Arm), "not ready before any sample");
    rig.run(1.0);
    assert!(rig.request(Request::Arm));
    rig.run(0.5);
    let start = rig.flight.q_x();
    let target = [start[0], start[1] + 0.4, start[2], start[3] + 0.4];
    let mut seq = 0;
    let mut stream = |rig: &mut Rig| {
        seq += 1;
        let a0 = allocs();
        let ok = rig.flight.on_setpoint(&Setpoint {
            seq,
            kind: SetpointKind::Stream as u32,
            q_x_m: target,
            ..Default::default()
        });
        rig.flight_allocs += allocs() - a0;
        ok
    };
    assert!(stream(&mut rig));
    assert!(rig.request(Request::TakeOff));
    // Stream at 100 Hz for 5 s: take-off to the streamed point, then tracking.
    for _ in 0..500 {
        assert!(stream(&mut rig));
        rig.run(0.01);
    }
    assert_eq!(rig.flight.mode(), Mode::Tracking);
    let q = rig.flight.q_x();
    for k in 0..4 {
        assert!(
            (q[k] - target[k]).abs() < 0.03,
            "at the streamed point: {q:?} vs {target:?}"
        );
    }
    // The stream stops: hold within the 0.2 s timeout, at the last reference.
    rig.run(0.15);
    assert_eq!(rig.flight.mode(), Mode::Tracking);
    rig.run(0.1);
    assert_eq!(rig.flight.mode(), Mode::Hold);
    assert_ne!(rig.flight.status.failsafe & failsafe::SETPOINT_LOST, 0);
    rig.run(3.0);
    assert_eq!(rig.flight.mode(), Mode::Hold, "a setpoint loss holds, it does not land");
    let q = rig.flight.q_x();
    for k in 0..4 {
        assert!((q[k] - target[k]).abs() < 0.03, "holding: {q:?} vs {target:?}");
    }
    // A repeated (old) setpoint is refused; a new one resumes tracking.
    assert!(!rig.flight.on_setpoint(&Setpoint {
        seq: 1,
        kind: SetpointKind::Stream as u32,
        q_x_m: target,
        ..Default::default()
    }));
    assert!(stream(&mut rig));
    rig.run(0.01);
    assert_eq!(rig.flight.mode(), Mode::Tracking);
    assert_eq!(rig.flight.status.failsafe, 0);
    // Land on request: down to the take-off height, then disarmed.
    assert!(rig.request(Request::Land));
    for _ in 0..1000 {
        stream(&mut rig);
        rig.run(0.01);
        if rig.flight.mode() == Mode::Disarmed {
            break;
        }
    }
    assert_eq!(rig.flight.mode(), Mode::Disarmed);
    let q = rig.flight.q_x();
    assert!(
        (q[1] - start[1]).abs() < 0.05 && (q[3] - start[3]).abs() < 0.05,
        "landed: {q:?} vs {start:?}"
    );
    // Every command stayed within the rotor limits (checked on the last flight tick by
    // construction; here: disarmed means stopped).
    assert_eq!(*rig.flight.commands(), [[0.0; 4]; 2]);
    assert!(allocs() > 0, "the counting allocator is in use");
    assert_eq!(rig.flight_allocs, 0, "the flight core allocated in a tick");
}

/// The flight core refuses what it cannot fly, with the error naming why.
#[test]
fn the_flight_core_refuses_other_robots_and_trajectories() {
    use fpr_daemon::flight::FlightError;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../");
    let (model, file) = fpr_core::parse::load(dir.join("robots/two_drones_prototype.toml")).unwrap();
    let params = fpr_core::parse::two_drone_params(&file, &model, 0.001, "prototype").unwrap();
    let (three, _) = fpr_core::parse::load(dir.join("robots/three_drones.toml")).unwrap();
    let e = Flight::new(three, params.clone(), None, DaemonConfig::default())
        .err()
        .unwrap();
    assert_eq!(e, FlightError::DroneCount("three_drones".into(), 3));
    assert!(e.to_string().contains("3 drones"), "{e}");
    let t = fpr_core::parse::load_trajectory(dir.join("trajectories/three_drones_17s.toml")).unwrap();
    let e = Flight::new(model, params, Some(t.trajectory), DaemonConfig::default())
        .err()
        .unwrap();
    assert!(matches!(e, FlightError::TrajectoryDimension(n) if n != 4), "{e:?}");
}
