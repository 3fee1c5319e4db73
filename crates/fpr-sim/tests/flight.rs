//! The daemon's flight core ([`fpr_daemon::flight::Flight`]) in process against the
//! plant (no shared memory): the setpoint-stream path and its loss failsafe, and no
//! heap allocation in any of its per-tick calls.

#[global_allocator]
static GLOBAL: fpr_testkit::Counting = fpr_testkit::Counting;
use fpr_testkit::count as allocs;

use fpr_daemon::config::DaemonConfig;
use fpr_daemon::flight::Flight;
use fpr_daemon::messages::{Request, Setpoint, SetpointKind, failsafe};
use fpr_daemon::mode::Mode;

#[path = "support/flight_rig.rs"]
mod flight_rig;

/// The rig, with the heap allocations counted inside the flight core's calls.
struct Rig {
    rig: flight_rig::Rig,
    flight_allocs: u64,
}

impl std::ops::Deref for Rig {
    type Target = flight_rig::Rig;
    fn deref(&self) -> &flight_rig::Rig {
        &self.rig
    }
}

impl std::ops::DerefMut for Rig {
    fn deref_mut(&mut self) -> &mut flight_rig::Rig {
        &mut self.rig
    }
}

impl Rig {
    fn new() -> Self {
        Self {
            rig: flight_rig::Rig::new(60.0),
            flight_allocs: 0,
        }
    }

    /// One tick of the SITL loop, in process.
    fn step(&mut self) {
        let s = self.rig.sample();
        let a0 = allocs();
        for m in &s.imu {
            assert!(self.rig.flight.on_imu(m));
        }
        for m in &s.mocap {
            assert!(self.rig.flight.on_mocap(m));
        }
        self.rig.flight.tick(false, false);
        self.flight_allocs += allocs() - a0;
        self.rig.advance();
    }

    fn run(&mut self, seconds: f64) {
        for _ in 0..(seconds * 1000.0).round() as u64 {
            self.step();
        }
    }

    fn request(&mut self, r: Request) -> bool {
        let a0 = allocs();
        let ok = self.rig.request(r);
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
