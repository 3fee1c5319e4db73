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

use fpr_sim::rig as flight_rig;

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
        Self::with(DaemonConfig::default())
    }

    fn with(cfg: DaemonConfig) -> Self {
        Self {
            rig: flight_rig::Rig::experiment_replica_with(cfg, 60.0).expect("the experiment replica rig"),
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
        // Every command within the rotor limits, or all stopped (disarmed).
        let c = *self.rig.flight.commands();
        let model = self.rig.flight.model();
        for (i, w) in c.iter().enumerate() {
            let r = &model.drones[i].rotors.params;
            assert!(
                w.iter().all(|x| *x == 0.0) || w.iter().all(|x| (r.speed_min..=r.speed_max).contains(x)),
                "tick {}: drone {i} commands {w:?} outside [{}, {}] rad/s",
                self.rig.k,
                r.speed_min,
                r.speed_max
            );
        }
        self.rig.advance();
    }

    /// The plant's true `q_x = [y_1 z_1 y_2 z_2]`: forward kinematics of the plant's
    /// state (not the daemon's estimate), the joint points `O_i` of the robot file.
    fn true_q_x(&self) -> [f64; 4] {
        let model = self.rig.flight.model();
        let mut d = fpr_core::Data::new(model);
        fpr_core::kinematics::forward_kinematics(model, &mut d, &self.rig.plant.state().q).unwrap();
        let o: Vec<_> = (0..2)
            .map(|i| fpr_core::kinematics::body_point(&d, model.drones[i].joint_body, &model.drones[i].joint_point))
            .collect();
        [o[0][1], o[0][2], o[1][1], o[1][2]]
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
    let start = rig.true_q_x();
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
    let q = rig.true_q_x();
    for k in 0..4 {
        assert!(
            (q[k] - target[k]).abs() < 0.03,
            "at the streamed point (plant truth): {q:?} vs {target:?}"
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
    let q = rig.true_q_x();
    for k in 0..4 {
        assert!(
            (q[k] - target[k]).abs() < 0.03,
            "holding (plant truth): {q:?} vs {target:?}"
        );
    }
    // A repeated (old) setpoint is refused; a new one resumes tracking.
    assert!(!rig.flight.on_setpoint(&Setpoint {
        seq: 1,
        kind: SetpointKind::Stream as u32,
        q_x_m: target,
        ..Default::default()
    }));
    // The sequence is per publisher: one publisher's forged seq = u64::MAX does not lock
    // out another (a restarted pilot starting again at a low seq); within one publisher
    // an older seq is still refused.
    let sp = |seq| Setpoint {
        seq,
        kind: SetpointKind::Stream as u32,
        q_x_m: target,
        ..Default::default()
    };
    assert!(rig.flight.on_setpoint_from(&sp(u64::MAX), 7));
    assert!(!rig.flight.on_setpoint_from(&sp(5), 7), "same publisher, older seq");
    assert!(
        rig.flight.on_setpoint_from(&sp(2), 9),
        "another publisher: its own sequence"
    );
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
    let q = rig.true_q_x();
    assert!(
        (q[1] - start[1]).abs() < 0.05 && (q[3] - start[3]).abs() < 0.05,
        "landed (plant truth): {q:?} vs {start:?}"
    );
    // Every command stayed within the rotor limits (checked at every tick in `step`);
    // disarmed means stopped.
    assert_eq!(*rig.flight.commands(), [[0.0; 4]; 2]);
    assert!(allocs() > 0, "the counting allocator is in use");
    assert_eq!(rig.flight_allocs, 0, "the flight core allocated in a tick");
}

/// The estimator-divergence failsafe on distance (README: "an estimate farther than
/// `failsafe.max_distance` … is a divergence"): with the bound set 0.15 m beyond where
/// the drones take off, a streamed point 0.4 m higher carries the estimate past it; the
/// flight must raise `ESTIMATOR_DIVERGED` and land (not hold, not keep tracking) before
/// the robot's true height passes the bound by more than a few centimetres. Removing
/// the distance check from `Flight::tick` makes the robot reach the point and fails.
#[test]
fn an_estimate_beyond_max_distance_is_a_divergence_and_lands() {
    let mut probe = Rig::new();
    probe.run(0.01);
    let o: Vec<_> = (0..2).map(|i| probe.rig.sensors.truth(i).position.norm()).collect();
    let bound = o.iter().cloned().fold(0.0, f64::max) + 0.15;
    drop(probe);
    let mut cfg = DaemonConfig::default();
    cfg.failsafe.max_distance = bound;
    let mut rig = Rig::with(cfg);
    rig.run(1.0);
    assert!(rig.request(Request::Arm));
    rig.run(0.5);
    let start = rig.true_q_x();
    let target = [start[0], start[1] + 0.4, start[2], start[3] + 0.4];
    let mut landed_at = None;
    for k in 0..800u64 {
        rig.flight.on_setpoint(&Setpoint {
            seq: k + 1,
            kind: SetpointKind::Stream as u32,
            q_x_m: target,
            ..Default::default()
        });
        if k == 0 {
            assert!(rig.request(Request::TakeOff));
        }
        rig.run(0.01);
        if rig.flight.mode() == Mode::Landing && landed_at.is_none() {
            landed_at = Some(rig.true_q_x());
        }
    }
    let fs = rig.flight.status.failsafe;
    assert_ne!(
        fs & failsafe::ESTIMATOR_DIVERGED,
        0,
        "failsafe bits {fs:#b}: no divergence raised"
    );
    let at = landed_at.expect("the divergence did not make the robot land");
    let far = (0..2)
        .map(|i| rig.rig.sensors.truth(i).position.norm())
        .fold(0.0, f64::max);
    eprintln!(
        "max_distance {bound:.3} m: landing entered at q_x {at:?}; drones now at most {far:.3} m from the origin"
    );
    assert!(
        at[1] < target[1] - 0.05 && at[3] < target[3] - 0.05,
        "landing began only at {at:?}, near the point {target:?}"
    );
    assert!(
        matches!(rig.flight.mode(), Mode::Landing | Mode::Disarmed),
        "{:?}",
        rig.flight.mode()
    );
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

/// Deterministic bit patterns for the message fuzzer.
struct Bits(u64);

impl Bits {
    /// An IMU sample with every field random bits.
    fn imu(&mut self) -> fpr_daemon::messages::ImuSample {
        fpr_daemon::messages::ImuSample {
            timestamp_ns: self.next(),
            seq: self.next(),
            drone: self.next() as u32,
            reserved: self.next() as u32,
            gyro_rad_s: [self.f64(), self.f64(), self.f64()],
            accel_m_s2: [self.f64(), self.f64(), self.f64()],
        }
    }

    /// A pose with every field random bits (`reserved` too, unless `reserved_zero`).
    fn pose(&mut self, reserved_zero: bool) -> fpr_daemon::messages::MocapPose {
        fpr_daemon::messages::MocapPose {
            timestamp_ns: self.next(),
            seq: self.next(),
            body: self.next() as u32,
            reserved: if reserved_zero { 0 } else { self.next() as u32 },
            position_m: [self.f64(), self.f64(), self.f64()],
            orientation_xyzw: [self.f64(), self.f64(), self.f64(), self.f64()],
        }
    }

    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// Any f64 bit pattern, or one of the values that break naive checks.
    fn f64(&mut self) -> f64 {
        const SPECIAL: [f64; 8] = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.0,
            -0.0,
            1e308,
            -1e-310,
            36.0,
        ];
        match self.next() % 3 {
            0 => SPECIAL[(self.next() % 8) as usize],
            _ => f64::from_bits(self.next()),
        }
    }
}

/// Message bytes fuzzed on the sensor services, in flight (issue 18): every message type
/// is plain integers and floats (`#[repr(C)]`, no enum or bool field), so any payload
/// bytes the shared memory can deliver are some bit pattern of these fields — generated
/// here directly. Each tick, beside the genuine samples, the flight core receives
/// random IMU samples and poses (every field random) and mutants of the genuine ones
/// (one field replaced, sent *before* the genuine sample). Every refused message must be
/// counted in `rejected_imu`/`rejected_mocap` (the status published at the tick: one
/// count per refusal, the genuine samples' own refusals included); an accepted one must be
/// plausible (finite, a known drone, within the configured limits); nothing panics; and
/// the flight, judged by the plant's truth, still holds its point with every command
/// within the rotor limits.
#[test]
fn fuzzed_sensor_messages_are_rejected_and_counted_and_the_flight_holds() {
    let mut rig = Rig::new();
    rig.run(1.0);
    assert!(rig.request(Request::Arm));
    rig.run(0.5);
    let start = rig.true_q_x();
    let target = [start[0], start[1] + 0.3, start[2], start[3] + 0.3];
    let mut seq = 0;
    let mut bits = Bits(0x0dd_ba11);
    let lim = DaemonConfig::default().limits;
    let (mut sent, mut refused, mut accepted_garbage) = (0u64, 0u64, 0u64);
    let rejected = |r: &Rig| -> u64 {
        let s = &r.flight.status;
        s.rejected_imu.iter().chain(&s.rejected_mocap).sum()
    };
    for k in 0..6000 {
        if k % 10 == 0 {
            seq += 1;
            rig.flight.on_setpoint(&Setpoint {
                seq,
                kind: SetpointKind::Stream as u32,
                q_x_m: target,
                ..Default::default()
            });
            if k == 0 {
                assert!(rig.request(Request::TakeOff));
            }
        }
        let s = rig.rig.sample();
        // Garbage first: random messages and mutants of this tick's genuine ones.
        let mut garbage_imu = vec![bits.imu()];
        let mut m = s.imu[(k % 2) as usize];
        match bits.next() % 4 {
            0 => m.gyro_rad_s[(bits.next() % 3) as usize] = bits.f64(),
            1 => m.accel_m_s2[(bits.next() % 3) as usize] = bits.f64(),
            2 => m.timestamp_ns = bits.next(),
            _ => m.drone = 2 + (bits.next() % 1000) as u32,
        }
        garbage_imu.push(m);
        let mut garbage_pose = vec![bits.pose(true)];
        if let Some(p) = s.mocap.first() {
            let mut p = *p;
            match bits.next() % 3 {
                0 => p.position_m[(bits.next() % 3) as usize] = bits.f64(),
                1 => p.orientation_xyzw[(bits.next() % 4) as usize] = bits.f64(),
                _ => p.body = 2 + (bits.next() % 1000) as u32,
            }
            garbage_pose.push(p);
        }
        let before = rejected(&rig);
        let mut refused_now = 0;
        for g in &garbage_imu {
            sent += 1;
            if rig.flight.on_imu(g) {
                accepted_garbage += 1;
                let ok = (g.drone as usize) < 2
                    && g.gyro_rad_s.iter().all(|v| v.is_finite() && v.abs() <= lim.gyro_max)
                    && g.accel_m_s2.iter().all(|v| v.is_finite() && v.abs() <= lim.accel_max);
                assert!(ok, "tick {k}: implausible IMU sample accepted: {g:?}");
            } else {
                refused += 1;
                refused_now += 1;
            }
        }
        for g in &garbage_pose {
            sent += 1;
            if rig.flight.on_mocap(g) {
                accepted_garbage += 1;
                let n = g.orientation_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
                let ok = (g.body as usize) < 2
                    && g.position_m
                        .iter()
                        .all(|v| v.is_finite() && v.abs() <= lim.position_max)
                    && (n - 1.0).abs() <= lim.quaternion_tolerance;
                assert!(ok, "tick {k}: implausible pose accepted: {g:?}");
            } else {
                refused += 1;
                refused_now += 1;
            }
        }
        // Then the genuine samples (a mutant that took a genuine sample's place makes
        // it a duplicate: refused, counted).
        for m in &s.imu {
            refused_now += u64::from(!rig.flight.on_imu(m));
        }
        for m in &s.mocap {
            refused_now += u64::from(!rig.flight.on_mocap(m));
        }
        rig.rig.flight.tick(false, false);
        assert_eq!(
            rejected(&rig),
            before + refused_now,
            "tick {k}: {refused_now} refusals, the status counts {}",
            rejected(&rig) - before
        );
        let c = *rig.flight.commands();
        let model = rig.flight.model();
        for (i, w) in c.iter().enumerate() {
            let r = &model.drones[i].rotors.params;
            assert!(
                w.iter().all(|x| *x == 0.0) || w.iter().all(|x| (r.speed_min..=r.speed_max).contains(x)),
                "tick {k}: drone {i} commands {w:?}"
            );
        }
        rig.rig.advance();
    }
    let q = rig.true_q_x();
    eprintln!(
        "{sent} fuzzed sensor messages: {refused} refused and counted, {accepted_garbage} accepted as plausible; \
         failsafe {:#b}, mode {:?}; true q_x {q:?} vs target {target:?}",
        rig.flight.status.failsafe,
        rig.flight.mode()
    );
    assert!(
        refused * 10 > sent * 8,
        "most garbage must be refused: {refused} of {sent}"
    );
    assert_eq!(
        rig.flight.mode(),
        Mode::Tracking,
        "failsafe {:#b}",
        rig.flight.status.failsafe
    );
    for k in 0..4 {
        assert!(
            (q[k] - target[k]).abs() < 0.03,
            "holding under fuzz (plant truth): {q:?} vs {target:?}"
        );
    }
}

/// A refused message leaves no trace (issue 18, fuzzing in flight): two flights of the
/// experiment replica side by side, the same seed, the same genuine samples and setpoints,
/// one of them also fed, every tick, messages the contract refuses — random IMU samples
/// and poses (every field random bits), mutants of the tick's genuine samples made
/// implausible (a NaN, an infinity or a value beyond the configured limits in one field, or
/// an unknown drone index), mode requests with unknown codes or `reserved ≠ 0` (a `Land`
/// among them), setpoints with `reserved ≠ 0`, an unknown kind, a NaN or a position beyond
/// `failsafe.max_distance` (each with the *next* sequence number, so a refusal that
/// consumed it would lose the following genuine setpoint). Every one of them must be
/// refused, and the two flights must stay identical bit for bit — the motor commands, the
/// estimate `q`, `q̇`, the mode, failsafe, estimator and controller flags — through
/// take-off and streamed tracking: a refusal that touched the estimator, a watchdog, the
/// sequence or the mode machine would make them differ. The refusals are counted
/// (the fuzzed flight's counters exceed the clean one's by exactly their number).
///
/// Deliberate bugs it caught (2026-12-18, then reverted): a refused setpoint recording its
/// sequence number (`Flight::on_setpoint_from`: the next genuine setpoint refused at
/// 1.5 s); a refused IMU sample moving its drone's filter clock (`Flight::on_imu_at`:
/// the estimates differ from tick 8).
#[test]
fn refused_messages_leave_no_trace_in_the_flight() {
    use fpr_daemon::messages::ModeRequest;
    let (mut clean, mut fuzzed) = (Rig::new(), Rig::new());
    let lim = DaemonConfig::default().limits;
    let max_distance = DaemonConfig::default().failsafe.max_distance;
    let mut bits = Bits(0x5eed_f1e5);
    // An implausible value for a field bounded by `max`.
    let bad = |b: &mut Bits, max: f64| match b.next() % 4 {
        0 => f64::NAN,
        1 => f64::INFINITY * if b.next().is_multiple_of(2) { 1.0 } else { -1.0 },
        _ => max * (1.01 + (b.next() % 1000) as f64) * if b.next().is_multiple_of(2) { 1.0 } else { -1.0 },
    };
    let mut seq = 0u64;
    let (mut injected, mut refused) = (0u64, 0u64);
    let mut target = [0.0; 4];
    let ticks = 8000u64;
    for k in 0..ticks {
        // The pilot: arm at 1 s, take off at 1.5 s, stream a point 0.3 m up from 1.5 s.
        if k == 1000 {
            assert!(clean.request(Request::Arm) && fuzzed.request(Request::Arm));
        }
        if k >= 1500 && k % 10 == 0 {
            if k == 1500 {
                let q = clean.true_q_x();
                target = [q[0], q[1] + 0.3, q[2], q[3] + 0.3];
            }
            seq += 1;
            let sp = Setpoint {
                seq,
                kind: SetpointKind::Stream as u32,
                q_x_m: target,
                ..Default::default()
            };
            assert!(
                clean.flight.on_setpoint(&sp) && fuzzed.flight.on_setpoint(&sp),
                "tick {k}"
            );
            if k == 1500 {
                assert!(clean.request(Request::TakeOff) && fuzzed.request(Request::TakeOff));
            }
        }
        let (a, b) = (clean.rig.sample(), fuzzed.rig.sample());
        assert_eq!(a.imu, b.imu, "tick {k}: the two plants were fed the same commands");
        assert_eq!(a.mocap, b.mocap, "tick {k}");
        // The fuzz, into one flight only, before the genuine samples.
        let mut refuse = |ok: bool, what: &dyn std::fmt::Debug| {
            injected += 1;
            refused += u64::from(!ok);
            assert!(!ok, "tick {k}: accepted {what:?}");
        };
        let g = bits.imu();
        refuse(fuzzed.flight.on_imu(&g), &g);
        let mut m = b.imu[(k % 2) as usize];
        match bits.next() % 3 {
            0 => m.gyro_rad_s[(bits.next() % 3) as usize] = bad(&mut bits, lim.gyro_max),
            1 => m.accel_m_s2[(bits.next() % 3) as usize] = bad(&mut bits, lim.accel_max),
            _ => m.drone = 2 + (bits.next() % 1000) as u32,
        }
        refuse(fuzzed.flight.on_imu(&m), &m);
        let g = bits.pose(false);
        refuse(fuzzed.flight.on_mocap(&g), &g);
        if let Some(p) = b.mocap.first() {
            let mut p = *p;
            match bits.next() % 3 {
                0 => p.position_m[(bits.next() % 3) as usize] = bad(&mut bits, lim.position_max),
                1 => p.orientation_xyzw[(bits.next() % 4) as usize] = bad(&mut bits, 2.0),
                _ => p.body = 2 + (bits.next() % 1000) as u32,
            }
            refuse(fuzzed.flight.on_mocap(&p), &p);
        }
        if k % 7 == 0 {
            let r = if bits.next().is_multiple_of(2) {
                ModeRequest {
                    request: 5 + (bits.next() % 1000) as u32,
                    ..Default::default()
                }
            } else {
                ModeRequest {
                    request: Request::Land as u32,
                    reserved: 1 + (bits.next() % 1000) as u32,
                    ..Default::default()
                }
            };
            refuse(fuzzed.flight.on_request(&r), &r);
        }
        if k % 5 == 0 {
            let mut sp = Setpoint {
                seq: seq + 1,
                kind: SetpointKind::Stream as u32,
                q_x_m: target,
                ..Default::default()
            };
            match bits.next() % 4 {
                0 => sp.reserved = 1 + (bits.next() % 1000) as u32,
                1 => sp.kind = 3 + (bits.next() % 1000) as u32,
                2 => sp.qd_x_m_s[(bits.next() % 4) as usize] = f64::NAN,
                _ => sp.q_x_m[(bits.next() % 4) as usize] = max_distance * 1.5,
            }
            refuse(fuzzed.flight.on_setpoint(&sp), &sp);
        }
        for (r, s) in [(&mut clean, &a), (&mut fuzzed, &b)] {
            for m in &s.imu {
                assert!(r.rig.flight.on_imu(m), "tick {k}: genuine IMU sample refused");
            }
            for m in &s.mocap {
                assert!(r.rig.flight.on_mocap(m), "tick {k}: genuine pose refused");
            }
            r.rig.flight.tick(false, false);
        }
        let (fa, fb) = (&clean.flight, &fuzzed.flight);
        let same = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(u, v)| u.to_bits() == v.to_bits());
        assert!(
            fa.commands().iter().zip(fb.commands()).all(|(x, y)| same(x, y)),
            "tick {k}: commands differ: {:?} vs {:?}",
            fa.commands(),
            fb.commands()
        );
        assert!(
            same(fa.q().0, fb.q().0) && same(fa.q().1, fb.q().1),
            "tick {k}: estimates differ"
        );
        let (sa, sb) = (&fa.status, &fb.status);
        assert_eq!(
            (sa.mode, sa.failsafe, sa.estimator, sa.controller, sa.assembly),
            (sb.mode, sb.failsafe, sb.estimator, sb.controller, sb.assembly),
            "tick {k}"
        );
        let counted = |s: &fpr_daemon::messages::DaemonStatus| {
            s.rejected_imu.iter().chain(&s.rejected_mocap).sum::<u64>() + s.rejected_requests
        };
        assert_eq!(
            counted(sb),
            counted(sa) + refused,
            "tick {k}: every refusal counted once"
        );
        clean.rig.advance();
        fuzzed.rig.advance();
    }
    let q = fuzzed.true_q_x();
    eprintln!(
        "{injected} refusable messages over {ticks} ticks: {refused} refused, the two flights identical bit for bit; \
         mode {:?}, true q_x {q:?} vs target {target:?}",
        fuzzed.flight.mode()
    );
    assert_eq!(fuzzed.flight.mode(), Mode::Tracking);
    for k in 0..4 {
        assert!(
            (q[k] - target[k]).abs() < 0.03,
            "holding (plant truth): {q:?} vs {target:?}"
        );
    }
}

/// The daemon publishes its status after the tick's deferred input (motion capture,
/// requests, setpoints, read after the motor commands are out): a pose refused there must
/// be in the status it publishes next, not one tick later. [`Flight::sync_counters`] is
/// what the daemon calls before publishing (`Daemon::publish_status`); without it the
/// counters are those of the tick's start.
#[test]
fn poses_received_after_the_tick_are_counted_in_the_status_published_after_them() {
    use fpr_daemon::messages::MocapPose;
    let mut rig = Rig::new();
    rig.run(0.5);
    let before = (rig.flight.status.accepted_mocap, rig.flight.status.rejected_mocap);
    let s = rig.rig.sample();
    let good = *s.mocap.first().expect("a pose this tick");
    let bad = MocapPose {
        position_m: [f64::NAN; 3],
        ..good
    };
    assert!(!rig.flight.on_mocap(&bad));
    for m in &s.mocap {
        assert!(rig.flight.on_mocap(m));
    }
    // Not yet in the status (it was filled at the last tick) …
    assert_eq!(
        (rig.flight.status.accepted_mocap, rig.flight.status.rejected_mocap),
        before
    );
    rig.flight.sync_counters();
    // … and counted once synchronised, as the daemon publishes it.
    let s2 = &rig.flight.status;
    assert_eq!(s2.accepted_mocap, before.0 + s.mocap.len() as u64);
    assert_eq!(s2.rejected_mocap.iter().sum::<u64>(), before.1.iter().sum::<u64>() + 1);
}

/// Pilot messages fuzzed on the ground: random request codes are refused and counted;
/// random setpoints are accepted only when plausible — finite, within
/// `failsafe.max_distance`, velocities within `failsafe.max_speed` and accelerations
/// within `limits.accel_max` — and each refusal is counted once.
#[test]
fn fuzzed_pilot_messages_are_refused_and_counted() {
    use fpr_daemon::messages::ModeRequest;
    let mut rig = Rig::new();
    rig.run(0.5);
    let cfg = DaemonConfig::default();
    let mut bits = Bits(0xfeed);
    let (mut refused, mut accepted) = (0u64, 0u64);
    for k in 0..20000u64 {
        let before = rig.flight.status.rejected_requests;
        let code = bits.next() as u32;
        if Request::from_u32(code).is_none() {
            assert!(!rig.flight.on_request(&ModeRequest {
                timestamp_ns: bits.next(),
                seq: bits.next(),
                request: code,
                reserved: bits.next() as u32,
            }));
            assert_eq!(rig.flight.status.rejected_requests, before + 1);
        }
        let before = rig.flight.status.rejected_requests;
        let mut sp = Setpoint {
            timestamp_ns: bits.next(),
            // Fresh sequence numbers: the values are what is fuzzed here.
            seq: k + 1,
            kind: if bits.next().is_multiple_of(4) {
                bits.next() as u32
            } else {
                SetpointKind::Stream as u32
            },
            reserved: 0,
            ..Default::default()
        };
        for v in sp.q_x_m.iter_mut().chain(&mut sp.qd_x_m_s).chain(&mut sp.qdd_x_m_s2) {
            *v = if bits.next().is_multiple_of(2) {
                bits.f64()
            } else {
                (bits.next() % 2000) as f64 * 0.01 - 10.0
            };
        }
        if rig.flight.on_setpoint(&sp) {
            accepted += 1;
            let plausible = SetpointKind::from_u32(sp.kind) == Some(SetpointKind::Stream)
                && sp
                    .q_x_m
                    .iter()
                    .all(|v| v.is_finite() && v.abs() < cfg.failsafe.max_distance)
                && sp
                    .qd_x_m_s
                    .iter()
                    .all(|v| v.is_finite() && v.abs() <= cfg.failsafe.max_speed)
                && sp
                    .qdd_x_m_s2
                    .iter()
                    .all(|v| v.is_finite() && v.abs() <= cfg.limits.accel_max);
            assert!(plausible, "implausible setpoint accepted: {sp:?}");
        } else {
            refused += 1;
            assert_eq!(rig.flight.status.rejected_requests, before + 1, "{sp:?}");
        }
    }
    eprintln!("pilot fuzz: {accepted} setpoints accepted, {refused} refused and counted");
    assert!(accepted > 0 && refused > 0);
    assert_eq!(rig.flight.mode(), Mode::Disarmed);
    assert_eq!(*rig.flight.commands(), [[0.0; 4]; 2]);
}

/// What a real-time IMU gap of `gap` s from `start` s into a streamed hover does to the
/// robot, judged by the plant's truth: `(largest drone tilt after the gap starts, rad;
/// lowest clearance of a drone's rotor frame over its take-off height, m; the final
/// mode; the failsafe bits)`. The daemon's real-time order per tick: samples received
/// with the daemon clock (`on_imu_at`/`on_mocap_at`, arrival 0.2 ms after the stamp),
/// then, if `bridge`, [`Flight::bridge_imu_gap`], then the tick with the driver lost
/// once the newest IMU sample is older than `failsafe.driver_timeout` (50 ms).
fn real_time_imu_gap(start: f64, gap: f64, bridge: bool) -> (f64, f64, Mode, u32) {
    let mut rig = Rig::new();
    let timeout = (DaemonConfig::default().failsafe.driver_timeout * 1e9) as u64;
    let mut last_imu = None;
    let mut tilt: f64 = 0.0;
    let mut low = f64::INFINITY;
    let mut z0 = [0.0; 2];
    let target = std::cell::Cell::new(None);
    let ticks = ((start + gap + 9.0) * 1000.0) as u64;
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        if k == 1000 {
            assert!(rig.request(Request::Arm));
        }
        if k == 1500 {
            let s = rig.true_q_x();
            target.set(Some([s[0], s[1] + 0.4, s[2], s[3] + 0.4]));
        }
        if let Some(q) = target.get() {
            rig.rig.flight.on_setpoint(&Setpoint {
                seq: k + 1,
                kind: SetpointKind::Stream as u32,
                q_x_m: q,
                ..Default::default()
            });
            if k == 1500 {
                assert!(rig.request(Request::TakeOff));
            }
        }
        let s = rig.rig.sample();
        let withheld = t >= start && t < start + gap;
        let arrival = |ts: u64| ts + 200_000;
        let now = arrival(s.imu[0].timestamp_ns);
        if !withheld {
            for m in &s.imu {
                // (A tumbling drone's samples beyond the plausible range are refused.)
                rig.rig.flight.on_imu_at(m, Some(arrival(m.timestamp_ns)));
            }
            last_imu = Some(now);
        }
        for m in &s.mocap {
            rig.rig.flight.on_mocap_at(m, Some(now));
        }
        if bridge {
            rig.rig.flight.bridge_imu_gap(now);
        }
        let lost = last_imu.is_some_and(|l| now - l > timeout);
        rig.rig.flight.tick(lost, false);
        rig.rig.advance();
        if k == 10 {
            z0 = [0, 1].map(|i| rig.rig.sensors.truth(i).position[2]);
        }
        if t >= start {
            for i in 0..2 {
                let d = rig.rig.sensors.truth(i);
                tilt = tilt.max(d.rotation[(2, 2)].clamp(-1.0, 1.0).acos());
                low = low.min(d.position[2] - z0[i]);
            }
        }
    }
    (tilt, low, rig.rig.flight.mode(), rig.rig.flight.status.failsafe)
}

/// A 0.5 s IMU gap in flight in real time (README: "no IMU within 50 ms → driver lost →
/// hold, land"): the failsafe holds then lands, and the robot must stay upright and
/// land on its stands, judged by the plant's truth. Before [`Flight::bridge_imu_gap`]
/// the estimate froze at the last sample and the hold flew the robot on it: the same gap
/// tipped a drone over (2.9 rad) and crashed it. Removing the bridging (the run with
/// `bridge = false`, printed for comparison) fails the bounds.
#[test]
fn a_half_second_imu_gap_in_real_time_is_bridged_on_motion_capture_and_the_robot_lands_upright() {
    let (tilt0, low0, mode0, fs0) = real_time_imu_gap(5.0, 0.5, false);
    eprintln!(
        "without bridging: largest tilt {tilt0:.3} rad, lowest {low0:+.3} m, final mode {mode0:?}, failsafe {fs0:#x}"
    );
    let (tilt, low, mode, fs) = real_time_imu_gap(5.0, 0.5, true);
    eprintln!("bridged: largest tilt {tilt:.3} rad, lowest {low:+.3} m, final mode {mode:?}, failsafe {fs:#x}");
    assert_ne!(fs & failsafe::DRIVER_LOST, 0, "the gap trips the driver-lost failsafe");
    assert_eq!(mode, Mode::Disarmed, "held, landed and disarmed");
    // Bounds, 1.5x of today's flight: the hold and the landing on the bridged estimate
    // tilt the drones by at most 0.068 rad, and no drone goes below its take-off stand
    // (today -0.000 m; the gear's contact compresses by under a millimetre).
    assert!(tilt < 0.1, "a drone tilted {tilt:.3} rad");
    assert!(low > -0.003, "a drone went {low:.3} m below its take-off height");
}

/// The daemon's estimator through the singularity crossing (issue 13): the flight core
/// reads, from 15 s on, the sensors (IMU 1 kHz, motion capture 250 Hz, default figures) of
/// the plant of `singularity_two_drones` flown by the simulator's crossing law (the
/// scenario as written, thesis sensing: the daemon cannot fly that law — it is not a
/// `q_x` tracker — so it stays disarmed and only estimates: the same plant for every
/// rule). With `flight.assembly_tracking = "inertia"` its `q̂_2` has the plant's sign
/// after the crossing (wherever the plant is out of the tracking zone), follows `q_2`, and
/// does not jump at the switch; the default `"continuity"` has the sign right too but
/// jumps by the branch gap after the crossing; with `"fixed"` it is the
/// mirror image (`q̂_2 = −|q_2|`). Judged on the plant's truth. The crossing is at about
/// 21.5 s; 0–24 s is flown (the law needs its trajectory from the start), the daemon's
/// filters run for the last 9 s.
///
/// Bounds for the inertia rule, where the plant is inside the zone's exit edge: the
/// largest per-tick `|Δq̂_2|` within the plant's own largest per-tick motion there plus
/// the measured branch's one-tick noise at the exit edge (5√2 σ_q, `σ_q = σ_y/(2 sin(1.5 zone))`,
/// `σ_y = 4 sin²(zone/2)/K` from the raw motion-capture figures — the EKF's poses are
/// less noisy: conservative); `|q̂_2 − q_2|` within zone/2 (the analytic crossings' bound).
#[test]
fn the_daemons_estimator_follows_the_assembly_mode_through_the_crossing() {
    use fpr_core::estimation::ModeTracking;
    use fpr_sim::scenario::Scenario;
    use fpr_sim::sensors::{SensorParams, Sensors};
    use fpr_sim::sim::Simulation;
    let mut sc = Scenario::load("singularity_two_drones").unwrap();
    sc.duration = Some(24.0);
    let mut sim = Simulation::new(sc).unwrap();
    let robot = fpr_testkit::repo_path("robots/two_drones_sim.toml");
    let flight = |tracking: Option<&str>| {
        let (model, file) = fpr_core::parse::load(&robot).unwrap();
        let ctrl = fpr_core::parse::controller(&file, &model, flight_rig::PERIOD, "two_drones_sim").unwrap();
        let mut cfg = DaemonConfig::default();
        cfg.flight.assembly = "high".into();
        if let Some(t) = tracking {
            cfg.flight.assembly_tracking = t.into();
        }
        Flight::with_controller(model, ctrl, None, cfg).unwrap()
    };
    let mut cores = [
        flight(Some("inertia")),
        flight(Some("continuity")),
        flight(Some("fixed")),
    ];
    let names = ["inertia", "continuity", "fixed"];
    let ModeTracking::Inertia(p) = cores[0].estimator().tracking() else {
        panic!("inertia")
    };
    // The daemon's default is the inertia tracking (as the simulator's).
    assert_eq!(flight(None).estimator().tracking(), ModeTracking::Inertia(p));
    assert_eq!(cores[1].estimator().tracking(), ModeTracking::Continuity(p));
    assert_eq!(cores[2].estimator().tracking(), ModeTracking::Fixed);
    // Judged where the plant is beyond the zone's entry edge after the crossing (the robot
    // reaches 0.27 rad at 24 s, short of the exit edge 1.5 · zone).
    let out = p.zone;
    let edge = fpr_core::estimation::assembly::HYSTERESIS * p.zone;
    let k2 = sim.model.coordinate_index("q2").unwrap();
    let mut sensors = Sensors::new(
        2,
        SensorParams {
            seed: 9,
            ..Default::default()
        },
        0.0,
    )
    .unwrap();
    #[derive(Default, Clone, Copy)]
    struct Fig {
        switched_at: Option<f64>,
        jump_at_switch: f64,
        rate_jump_at_switch: f64,
        jump_near: f64,
        worst_near: f64,
        judged: u64,
        wrong: u64,
        // `DaemonStatus.v2`'s assembly against the plant's sign of q2 (|q2| > zone, after
        // the crossing and before it), and the switches it reports at each tick.
        status_judged: u64,
        status_wrong: u64,
        status_switches: u64,
        worst: f64,
        end_error: f64,
        prev: (f64, f64),
    }
    let mut fig = [Fig::default(); 3];
    let (mut k, mut crossed_at, mut motion_near, mut prev_truth) = (0u64, None, 0.0f64, f64::NAN);
    let mut allocs_in_flight = 0;
    while !sim.done() {
        sim.step();
        let t = sim.time();
        if t < 15.0 {
            continue;
        }
        sensors.sample_at(
            &sim.plant,
            if k == 0 { 0.0 } else { flight_rig::PERIOD },
            k as f64 * flight_rig::PERIOD,
        );
        let s = flight_rig::messages(&sensors, k);
        k += 1;
        for f in &mut cores {
            let a0 = allocs();
            for m in &s.imu {
                assert!(f.on_imu(m));
            }
            for m in &s.mocap {
                assert!(f.on_mocap(m));
            }
            f.tick(false, false);
            allocs_in_flight += allocs() - a0;
        }
        let truth = sim.plant.state().q[k2];
        if crossed_at.is_none() && truth > 0.0 {
            crossed_at = Some(t);
        }
        let near = t >= 16.0 && truth.abs() < edge;
        if near {
            motion_near = motion_near.max((truth - prev_truth).abs());
        }
        prev_truth = truth;
        for (f, c) in fig.iter_mut().zip(&cores) {
            let (est, rate) = (c.q().0[k2], c.q().1[k2]);
            if f.switched_at.is_none() && c.estimator().health().mode_switches > 0 {
                f.switched_at = Some(t);
                f.jump_at_switch = (est - f.prev.0).abs();
                f.rate_jump_at_switch = (rate - f.prev.1).abs();
            }
            if t >= 16.0 {
                // (the filters converge before)
                if near {
                    f.jump_near = f.jump_near.max((est - f.prev.0).abs());
                    f.worst_near = f.worst_near.max((est - truth).abs());
                }
                if crossed_at.is_some() && truth.abs() > out {
                    f.judged += 1;
                    f.wrong += u64::from(est.signum() != truth.signum());
                    f.end_error = (est - truth).abs();
                }
                if truth.abs() > out {
                    f.worst = f.worst.max((est - truth).abs());
                    f.status_judged += 1;
                    f.status_wrong += u64::from(f64::from(c.status.assembly) != truth.signum());
                }
            }
            f.status_switches = c.status.mode_switches;
            f.prev = (est, rate);
        }
    }
    for (i, f) in fig.iter().enumerate() {
        let h = cores[i].estimator().health();
        eprintln!(
            "daemon estimator, {} (zone {:.3} rad): {} switch(es), first at {:?} s (plant crosses at {crossed_at:?} s), \
             jump there |Δq̂2| {:.4} rad, |Δq̂̇2| {:.3} rad/s; where |q2| < {edge:.3}: largest |Δq̂2| {:.4} rad/tick (plant {motion_near:.4}), \
             max |q̂2 − q2| {:.4} rad; after the crossing, wrong sign at {} of {} ticks with |q2| > {out:.3}; max |q̂2 − q2| there \
             {:.4} rad; final q2 {:.3}, estimate {:.3}; geometry failures {}, failsafe bits {:#x}",
            names[i],
            p.zone,
            h.mode_switches,
            f.switched_at,
            f.jump_at_switch,
            f.rate_jump_at_switch,
            f.jump_near,
            f.worst_near,
            f.wrong,
            f.judged,
            f.worst,
            sim.plant.state().q[k2],
            cores[i].q().0[k2],
            h.geometry_failures,
            cores[i].status.failsafe
        );
    }
    assert!(sim.healthy(), "the scenario's flight");
    assert!(sim.plant.state().q[k2] > 0.25, "the plant crossed");
    for i in 0..2 {
        let (f, c) = (&fig[i], &cores[i]);
        let h = c.estimator().health();
        assert!(h.mode_switches % 2 == 1, "{}: {}", names[i], h.mode_switches);
        assert_eq!(
            c.estimator().mode(),
            fpr_core::two_drone::AssemblyMode::Positive,
            "{}",
            names[i]
        );
        assert!(
            f.judged > 1000 && f.wrong == 0,
            "{}: {} of {}",
            names[i],
            f.wrong,
            f.judged
        );
        assert!(f.worst < 0.05, "{}: {}", names[i], f.worst);
        // The status the pilot reads says the same, tick by tick (DaemonStatus.v2).
        assert!(
            f.status_judged > f.judged && f.status_wrong == 0,
            "{}: status assembly wrong at {} of {} ticks",
            names[i],
            f.status_wrong,
            f.status_judged
        );
        assert!(
            f.status_switches % 2 == 1,
            "{}: status switches {}",
            names[i],
            f.status_switches
        );
    }
    // The fixed mode's status stays in the high mode through the crossing: wrong after it.
    assert!(fig[2].status_wrong == fig[2].judged && fig[2].status_switches == 0);
    let sigma_y = 4.0 * (0.5 * p.zone).sin().powi(2) / fpr_core::estimation::assembly::ZONE_SIGMAS;
    let noise = 5.0 * 2f64.sqrt() * sigma_y / (2.0 * edge.sin());
    let [a, b, _] = fig;
    eprintln!(
        "daemon, continuity → inertia: jump at the switch {:.4} → {:.4} rad; max |q̂2 − q2| near the crossing {:.4} → {:.4} rad; \
         switch − plant crossing {:+.3} → {:+.3} s; per-tick bound {:.4} rad",
        b.jump_at_switch,
        a.jump_at_switch,
        b.worst_near,
        a.worst_near,
        b.switched_at.unwrap() - crossed_at.unwrap(),
        a.switched_at.unwrap() - crossed_at.unwrap(),
        motion_near + noise
    );
    assert!(
        a.jump_near < motion_near + noise,
        "inertia: q̂2 jumps {} rad in a tick",
        a.jump_near
    );
    assert!(
        a.worst_near < 0.5 * p.zone,
        "inertia: |q̂2 − q2| {} near the crossing",
        a.worst_near
    );
    assert!(
        fig[2].end_error > 0.45,
        "the fixed mode mirrors q2 after the crossing: {}",
        fig[2].end_error
    );
    assert_eq!(cores[2].estimator().health().mode_switches, 0);
    assert_eq!(allocs_in_flight, 0, "the flight core allocated in a tick");
}

/// One landing of the replica's flight core from 0.4 m above its stands, with
/// `flight.ground_z` at `ground_offset` m from the true take-off height (`None`: the
/// default, the height at take-off). Judged on the plant's truth (the drones' frames, the
/// height of each above where it stood at take-off): the higher of the two drones'
/// heights above their stands when the flight core disarmed, the largest vertical speed while a
/// drone was within 2 mm of its stand (the touch-down), the largest tilt, the time from
/// the touch-down to the disarm, and whether the landing timed out.
struct Landing {
    height_at_disarm: f64,
    touch_speed: f64,
    tilt: f64,
    disarm_after_touch: f64,
    timed_out: bool,
}

fn land_from_hover(ground_offset: Option<f64>, cfg: impl FnOnce(&mut DaemonConfig)) -> Landing {
    // The stand height: where the plant's drones rest before arming.
    let mut probe = Rig::new();
    probe.run(0.01);
    let q0 = probe.true_q_x();
    let z0 = [0, 1].map(|i| probe.rig.sensors.truth(i).position[2]);
    drop(probe);
    let mut c = DaemonConfig::default();
    c.flight.ground_z = ground_offset.map(|d| q0[1] + d);
    cfg(&mut c);
    let mut rig = Rig::with(c);
    rig.run(0.5);
    assert!(rig.request(Request::Arm));
    rig.run(0.5);
    let target = [q0[0], q0[1] + 0.4, q0[2], q0[3] + 0.4];
    let (mut touch, mut touch_speed, mut tilt) = (None, 0.0f64, 0.0f64);
    let mut disarm = None;
    for k in 0..30_000u64 {
        rig.flight.on_setpoint(&Setpoint {
            seq: k + 1,
            kind: SetpointKind::Stream as u32,
            q_x_m: target,
            ..Default::default()
        });
        if k == 0 {
            assert!(rig.request(Request::TakeOff));
        }
        if k == 6000 {
            assert_eq!(rig.flight.mode(), Mode::Tracking);
            assert!(rig.request(Request::Land));
        }
        let before = rig.flight.mode();
        rig.step();
        let t = rig.rig.k as f64 * 1e-3;
        let d = [0, 1].map(|i| rig.rig.sensors.truth(i));
        let h = [0, 1].map(|i| d[i].position[2] - z0[i]);
        if k > 6000 {
            for i in 0..2 {
                tilt = tilt.max(d[i].rotation[(2, 2)].clamp(-1.0, 1.0).acos());
                if h[i] < 0.002 {
                    touch_speed = touch_speed.max(d[i].velocity[2].abs());
                    touch.get_or_insert(t);
                }
            }
        }
        if before == Mode::Landing && rig.flight.mode() == Mode::Disarmed {
            disarm = Some((t, h[0].max(h[1])));
            break;
        }
    }
    let (t_disarm, height) = disarm.expect("the landing never disarmed in 24 s");
    Landing {
        height_at_disarm: height,
        touch_speed,
        tilt,
        disarm_after_touch: touch.map_or(f64::NAN, |t| t_disarm - t),
        timed_out: rig.flight.land_detector().timed_out(),
    }
}

/// The landing ends on the land detector (`fpr_daemon::land`: the reference continues
/// below the ground height, contact shows as low thrust without vertical motion), so the
/// robot is disarmed on its stands wherever `flight.ground_z` says the ground is: at the
/// take-off height (the default), 5 cm and 15 cm too high (a user's error, a landing pad
/// that is not there), 5 cm too low. Judged on the plant's truth: both drones within
/// 1 mm of their stands at the disarm, touch-down no faster than the 0.2 m/s creep
/// (+10 %), upright. Before the detector the daemon disarmed 0.5 s after its ramp reached
/// `ground_z`: the default then disarmed the robot hovering 4–6 mm above its stands (the
/// estimate read 8 mm high), +5 cm dropped it from 5 cm (this test fails on that rule:
/// checked by restoring it, heights 0.005 and 0.05 m). The disarm comes 2.7–3.6 s after
/// the touch-down (the outer loop's integral winds the thrust down to 0.8 × the weight).
#[test]
fn the_landing_disarms_on_the_stands_wherever_ground_z_says_the_ground_is() {
    for offset in [None, Some(0.05), Some(0.15), Some(-0.05)] {
        let l = land_from_hover(offset, |_| {});
        eprintln!(
            "ground_z offset {offset:?}: disarmed {:.2} s after the touch-down, {:+.2} mm above the stands; touch-down {:.3} m/s, tilt {:.3} rad",
            l.disarm_after_touch,
            l.height_at_disarm * 1e3,
            l.touch_speed,
            l.tilt
        );
        assert!(!l.timed_out, "{offset:?}: the detector timed out");
        assert!(
            l.height_at_disarm.abs() < 1e-3,
            "{offset:?}: disarmed {} m above the stands",
            l.height_at_disarm
        );
        assert!(
            l.touch_speed < 0.22,
            "{offset:?}: touched down at {} m/s",
            l.touch_speed
        );
        assert!(l.tilt < 0.1, "{offset:?}: tilted {} rad", l.tilt);
        assert!(
            l.disarm_after_touch > 0.3 && l.disarm_after_touch < 5.0,
            "{offset:?}: {}",
            l.disarm_after_touch
        );
    }
}

/// A detector that can never see the touch-down (contact thrust 0.05 × the weight,
/// unreachable) ends the landing on its time-out, 2 s here after the reference reached
/// the ground, and says so; the robot is then on its stands too (the creep took it there).
#[test]
fn a_landing_that_never_detects_its_touch_down_ends_on_the_time_out() {
    let l = land_from_hover(None, |c| {
        c.flight.land_contact_thrust = 0.05;
        c.flight.land_landed_thrust = 0.05;
        c.flight.landing_timeout = 2.0;
    });
    assert!(l.timed_out);
    assert!(l.height_at_disarm.abs() < 1e-3, "{}", l.height_at_disarm);
}

/// A motor failure in flight (every rotor of drone 1 stops at 3 s into the hover, the
/// plant's actuators fed zeros for it whatever the flight core commands): the robot
/// falls and tips over; the tilt failsafe (`failsafe.max_tilt` 1 rad for 0.3 s on the
/// estimated attitude, PX4's attitude failure detector) disarms it, from whatever mode
/// it is in (here the landing: the failing drone first trips the divergence failsafe),
/// 0.3 s (−0.05, +0.1: the estimate's lag) after the plant's true tilt went past 1 rad
/// for good (the falling robot swings past it and back once before), with `TILTED`
/// raised. Judged on the plant's truth. Without the
/// failsafe the flight core went on commanding the other drone's rotors on the robot
/// lying on the floor (the landing's time-out, 10 s, ends it at best).
#[test]
fn a_drone_that_tips_over_disarms_the_robot() {
    let cfg = DaemonConfig::default();
    let (max_tilt, tilt_time) = (cfg.failsafe.max_tilt, cfg.failsafe.tilt_time);
    let mut rig = Rig::with(cfg);
    rig.run(0.5);
    assert!(rig.request(Request::Arm));
    rig.run(0.5);
    let q0 = rig.true_q_x();
    let target = [q0[0], q0[1] + 0.4, q0[2], q0[3] + 0.4];
    let (mut tipped, mut disarmed) = (None, None);
    for k in 0..12_000u64 {
        rig.flight.on_setpoint(&Setpoint {
            seq: k + 1,
            kind: SetpointKind::Stream as u32,
            q_x_m: target,
            ..Default::default()
        });
        if k == 0 {
            assert!(rig.request(Request::TakeOff));
        }
        let failed = k >= 6000;
        if k == 6000 {
            assert_eq!(rig.flight.mode(), Mode::Tracking, "hovering at the point");
            assert_eq!(rig.flight.status.failsafe, 0);
        }
        // One tick, with drone 1's rotors stopped in the plant once failed.
        let s = rig.rig.sample();
        for m in &s.imu {
            rig.rig.flight.on_imu(m);
        }
        for m in &s.mocap {
            rig.rig.flight.on_mocap(m);
        }
        let before = rig.rig.flight.mode();
        rig.rig.flight.tick(false, false);
        if before != Mode::Disarmed && rig.rig.flight.mode() == Mode::Disarmed && disarmed.is_none() {
            disarmed = Some((rig.rig.k as f64 * 1e-3, before));
        }
        rig.rig.flight.clear_changes();
        let mut c = *rig.rig.flight.commands();
        if failed {
            c[0] = [0.0; 4];
        }
        let t = rig.rig.k as f64 * flight_rig::PERIOD;
        rig.rig.actuators.apply(&mut rig.rig.plant, t, &c);
        rig.rig.plant.step(flight_rig::PERIOD);
        rig.rig.k += 1;
        let tilt = (0..2)
            .map(|i| rig.rig.sensors.truth(i).rotation[(2, 2)].clamp(-1.0, 1.0).acos())
            .fold(0.0, f64::max);
        // Start of the present run of true tilts beyond the limit (a drone swinging
        // past it and back, as the falling robot does, restarts it).
        if tilt <= max_tilt && disarmed.is_none() {
            tipped = None;
        } else if tipped.is_none() {
            tipped = Some(t);
        }
        if std::env::var("VERBOSE").is_ok() && failed && k % 50 == 0 {
            let est = (0..2)
                .map(|i| {
                    rig.rig.flight.estimator().ekf(i).rotation()[(2, 2)]
                        .clamp(-1.0, 1.0)
                        .acos()
                })
                .fold(0.0, f64::max);
            eprintln!(
                "t {t:.3} truth tilt {tilt:.3} est {est:.3} mode {:?} fs {:#x} rej imu {:?}",
                rig.rig.flight.mode(),
                rig.rig.flight.status.failsafe,
                rig.rig.flight.status.rejected_imu
            );
        }
        if disarmed.is_some() && k > 6000 + 500 {
            break;
        }
    }
    let tipped = tipped.expect("the robot did not tip over");
    let (at, from) = disarmed.expect("the tilted robot was not disarmed");
    eprintln!(
        "drone 1 failed at {:.3} s: the plant tilted past {max_tilt} rad at {tipped:.3} s, disarmed from {from:?} at {at:.3} s",
        1.0 + 6.0
    );
    assert_ne!(
        rig.flight.status.failsafe & failsafe::TILTED,
        0,
        "{:#x}",
        rig.flight.status.failsafe
    );
    assert!(
        at >= tipped + tilt_time - 0.05,
        "disarmed before the tilt lasted: {at} vs {tipped}"
    );
    assert!(at <= tipped + tilt_time + 0.1, "disarmed late: {at} vs {tipped}");
    assert_eq!(*rig.flight.commands(), [[0.0; 4]; 2]);
}

/// What [`push_under_the_daemon`] measured, N (world frame).
struct PushFigures {
    /// Mean estimated force at the point over the free second before the push.
    free_mean: nalgebra::Vector3<f64>,
    /// Largest deviation from that mean over the same second.
    free_spread: f64,
    /// Mean over [8.3, 10) s less the free mean.
    step: nalgebra::Vector3<f64>,
}

/// The flight core hovers the prototype (streamed setpoint) in the replica's plant with
/// `actuators`; a push `push` (N, world) on body `B1` from 8 s to 10 s
/// (`Plant::set_body_push`); `[observer] body = "B1"` at the push's point.
fn push_under_the_daemon(actuators: fpr_sim::actuator::ActuatorOptions, push: nalgebra::Vector3<f64>) -> PushFigures {
    use fpr_daemon::messages::observer as bit;
    use nalgebra::Vector3;
    let mut c = DaemonConfig::default();
    c.observer.body = Some("B1".into());
    let robot = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/two_drones_prototype.toml");
    let mut scenario = fpr_sim::scenario::Scenario::load("experiment_54s_low").unwrap();
    scenario.actuators = actuators;
    let mut rig = Rig {
        rig: flight_rig::Rig::new(scenario, &robot, c, 3, 12.0).unwrap_or_else(|e| panic!("{e}")),
        flight_allocs: 0,
    };
    let b1 = rig.flight.model().body_index("B1").unwrap();
    let nq = rig.flight.model().nq();
    rig.run(0.5);
    assert!(rig.request(Request::Arm));
    rig.run(0.5);
    let q0 = rig.true_q_x();
    let target = [q0[0], q0[1] + 0.4, q0[2], q0[3] + 0.4];
    let (mut free, mut pushed) = (vec![], vec![]);
    for k in 0..10_000u64 {
        rig.flight.on_setpoint(&Setpoint {
            seq: k + 1,
            kind: SetpointKind::Stream as u32,
            q_x_m: target,
            ..Default::default()
        });
        if k == 0 {
            assert!(rig.request(Request::TakeOff));
        }
        let t = rig.rig.k as f64 * 1e-3;
        if (t - 8.0).abs() < 1e-9 {
            rig.rig.plant.set_body_push(b1, Vector3::zeros(), push).unwrap();
        }
        if (t - 10.0).abs() < 1e-9 {
            rig.rig.plant.clear_body_push();
        }
        rig.step();
        let s = rig.flight.status;
        assert_eq!(s.external_len as usize, nq, "the full model: one entry per coordinate");
        assert!(s.observer & bit::RUNNING != 0);
        if t > 2.0 {
            assert_eq!(s.observer, bit::RUNNING | bit::VALID | bit::POINT, "t = {t:.3} s");
            assert!(s.external_tau[nq..].iter().all(|v| *v == 0.0));
        }
        let f = Vector3::from(s.external_force_n);
        if (7.0..8.0).contains(&t) {
            free.push(f);
        }
        if (8.3..10.0).contains(&t) {
            pushed.push(f);
        }
    }
    assert_eq!(rig.flight.mode(), Mode::Tracking);
    assert_eq!(rig.flight.status.observer_refused, 0);
    assert_eq!(rig.flight_allocs, 0, "the flight core allocated");
    // The observer's tick (the daemon's deferred work; the rig runs it in `advance`,
    // outside the counted calls) allocates nothing either.
    let a0 = allocs();
    for _ in 0..100 {
        rig.flight.observe();
    }
    assert_eq!(allocs() - a0, 0, "Flight::observe allocated");
    let mean = |v: &[Vector3<f64>]| v.iter().sum::<Vector3<f64>>() / v.len() as f64;
    let (f0, f1) = (mean(&free), mean(&pushed));
    PushFigures {
        free_mean: f0,
        free_spread: free.iter().map(|f| (f - f0).norm()).fold(0.0, f64::max),
        step: f1 - f0,
    }
}

/// The daemon's wrench observer (`[observer]`, `DaemonStatus.v3`) on the experiment's
/// sensing, judged by the force the plant applies: a 5 N push along `y` on the
/// mechanism's body `B1` while the flight core hovers, the observer's point at the push's
/// point. What is judged is the step the push makes in the estimated force — the mean
/// over [8.3, 10) s less the mean over the free second before — and the status's bits
/// and sizes.
/// * Ideal actuators (the controller's model is the plant's): the step within 5 % of the
///   push in `y` and 0.25 N across it, the free-flight mean within 0.3 N of zero.
/// * The replica's actuators (motor lag 30 ms and delay 20 ms, k_t 3 % high and
///   drifting, drag): the observer runs on the commanded rotor speeds, so their errors
///   are external force to it, as on the robot. Measured 2026-12-18: free-flight mean
///   (−0.06, 0.02, 0.55) N, deviations up to 1.34 N, step (0.09, 4.68, −0.33) N; bounded
///   here at 10 % in `y`, 0.5 N across, 0.85 N mean (about 1.5× those).
///
/// Off, the status carries nothing; a body the robot does not have is refused. (Deliberate
/// bug: the held wrenches rotated by the transposed rotor frames — the step then is far
/// from the push.)
#[test]
fn the_daemons_observer_estimates_a_push_on_the_mechanism() {
    use fpr_sim::actuator::ActuatorOptions;
    use nalgebra::Vector3;
    let push = Vector3::new(0.0, 5.0, 0.0);
    let ideal = push_under_the_daemon(ActuatorOptions::default(), push);
    let replica = push_under_the_daemon(
        fpr_sim::scenario::Scenario::load("experiment_54s_low")
            .unwrap()
            .actuators,
        push,
    );
    for (name, f) in [("ideal actuators", &ideal), ("the replica's actuators", &replica)] {
        println!(
            "daemon observer, {name}: free-flight mean force {:.3?} N (largest deviation {:.3} N), \
             step at the push {:.3?} N for {push:?} N",
            f.free_mean, f.free_spread, f.step
        );
    }
    let f = &ideal;
    assert!((f.step.y - push.y).abs() < 0.05 * push.y, "ideal: step {:?} N", f.step);
    assert!(
        f.step.x.abs() < 0.25 && f.step.z.abs() < 0.25,
        "ideal: step {:?} N",
        f.step
    );
    assert!(f.free_mean.norm() < 0.3, "ideal: free-flight mean {:?} N", f.free_mean);
    let f = &replica;
    assert!((f.step.y - push.y).abs() < 0.1 * push.y, "replica: step {:?} N", f.step);
    assert!(
        f.step.x.abs() < 0.5 && f.step.z.abs() < 0.5,
        "replica: step {:?} N",
        f.step
    );
    assert!(
        f.free_mean.norm() < 0.85,
        "replica: free-flight mean {:?} N",
        f.free_mean
    );
    // Off: nothing in the status.
    let mut c = DaemonConfig::default();
    c.observer.model = "off".into();
    let mut off = Rig::with(c);
    off.run(0.5);
    assert_eq!((off.flight.status.observer, off.flight.status.external_len), (0, 0));
    // A body the robot does not have is refused, naming the field and the bodies.
    let mut c = DaemonConfig::default();
    c.observer.body = Some("tool".into());
    let e = match flight_rig::Rig::experiment_replica_with(c, 1.0) {
        Ok(_) => panic!("a body the robot does not have was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("observer.body") && e.contains("\"tool\"") && e.contains("B1"),
        "{e}"
    );
}
