//! Sensor sample validation: every IMU and motion-capture sample is checked before it
//! reaches the estimator; rejected samples are counted per reason
//! ([`crate::messages::reject`]) and dropped, the flight goes on.
//!
//! Checks, in order: index of the drone/body, finiteness, plausible range, timestamp
//! order per drone (a repeat of the last accepted timestamp is a duplicate, an older one
//! is out of order), and freshness: a motion-capture pose older than
//! [`Limits::mocap_max_age`] or ahead of the newest IMU sample by more than
//! [`Limits::max_ahead`] is stale; an IMU sample is stale if it is stamped ahead of the
//! daemon's clock, or jumps too far ahead of the last one (rules below).
//!
//! # A forged future stamp must not lock out the genuine IMU stream
//! Once a sample is accepted, older ones are out of order; a bogus sample stamped ahead
//! of the genuine stream would therefore make every genuine sample look out of order
//! until the stream caught up with the bogus stamp. Three rules bound that:
//!
//! 1. **Daemon clock (real time).** Hardware drivers and real-time SITL stamp with this
//!    machine's `CLOCK_MONOTONIC` ([`crate::messages`], "Clocks"), the daemon's own
//!    clock: a sample cannot be measured after it is received. The daemon passes its
//!    clock at reception (`now_ns` of [`Validator::imu`]); a sample stamped more than
//!    [`Limits::imu_max_ahead`] (default 0.5 ms, half a 1 kHz period) ahead of it is
//!    stale, and never becomes the last sample. A forged stamp that passes is at most
//!    `imu_max_ahead` in the future: it hides at most the next genuine sample (one
//!    tick). The same holds for motion capture ([`Validator::mocap`]: a pose is the
//!    instant it was true, in the past). Lock-step SITL stamps with the simulated time,
//!    unrelated to the daemon's clock: there `now_ns` is `None` and this rule is off.
//! 2. **Jump.** A sample more than [`Limits::imu_max_jump`] ahead of the last accepted
//!    one is stale — unless [`JUMP_CONFIRMATIONS`] consecutive samples confirm the jump
//!    (each newer than the previous rejected one, within `imu_max_jump` of it, with no
//!    accepted sample in between): the stream really moved on (a driver paused), and the
//!    confirming sample is accepted.
//! 3. **Re-synchronisation (any clock).** A forged stamp within `imu_max_jump` that got
//!    through (lock-step, or within rule 1's tolerance) is followed by genuine samples
//!    older than it but newer than the sample accepted before it. [`RESYNC_CONFIRMATIONS`]
//!    consecutive such samples (each newer than the previous one, within
//!    `imu_max_jump` of it, with no accepted sample in between) show that the last
//!    accepted sample was not part of the stream: the confirming sample is accepted
//!    ([`Accepted::Resync`]) and the stream goes on from it. At most
//!    `RESYNC_CONFIRMATIONS − 1` genuine samples are lost. Without a daemon clock
//!    (lock-step), a forger that keeps publishing ahead of the genuine stream cannot be
//!    told from it: only rule 1 defends against that.
//!
//! Sequence numbers are not used: a forger can set them as consistently as the stamps.

use crate::messages::{ImuSample, MAX_DRONES, MocapPose, reject};

/// Consecutive samples that confirm an IMU time jump (see the module documentation).
pub const JUMP_CONFIRMATIONS: u32 = 5;

/// Consecutive samples behind the last accepted one (and newer than the one before)
/// that re-synchronise the IMU stream on them (see the module documentation).
pub const RESYNC_CONFIRMATIONS: u32 = 2;

/// How an accepted IMU sample relates to the stream ([`Validator::imu`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted {
    /// Newer than the last accepted sample (within the jump limit, or a confirmed jump).
    InOrder,
    /// Older than the last accepted sample, which is thereby disowned (rule 3 of the
    /// module documentation): the stream goes on from this one.
    Resync,
}

/// Plausibility limits (defaults: the prototype's sensors, §4.1.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest plausible angular rate per axis, rad/s (default 35, about 2000 °/s).
    pub gyro_max: f64,
    /// Largest plausible specific force per axis, m/s² (default 160, 16 g).
    pub accel_max: f64,
    /// Largest plausible distance of a tracked body from the origin, m (default 50).
    pub position_max: f64,
    /// Largest deviation of a quaternion's norm from 1 (default 0.05).
    pub quaternion_tolerance: f64,
    /// Oldest accepted motion-capture pose relative to the newest IMU sample, s
    /// (default 0.1: the estimator's history covers the latency).
    pub mocap_max_age: f64,
    /// How far a pose may be ahead of the newest IMU sample, s (default 0.02).
    pub max_ahead: f64,
    /// Largest forward jump between two IMU samples of one drone, s (default 0.05).
    pub imu_max_jump: f64,
    /// Real time only: how far an IMU sample (or a motion-capture pose) may be stamped
    /// ahead of the daemon's `CLOCK_MONOTONIC` at its reception, s (default 0.0005; see
    /// the module documentation, rule 1).
    pub imu_max_ahead: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            gyro_max: 35.0,
            accel_max: 160.0,
            position_max: 50.0,
            quaternion_tolerance: 0.05,
            mocap_max_age: 0.1,
            max_ahead: 0.02,
            imu_max_jump: 0.05,
            imu_max_ahead: 0.0005,
        }
    }
}

/// Counters of one stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Samples accepted.
    pub accepted: u64,
    /// Samples rejected, per [`reject`] reason.
    pub rejected: [u64; reject::COUNT],
}

impl Counters {
    /// All rejections.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }
}

/// Timestamp bookkeeping and counters of one stream (IMU or motion capture).
#[derive(Debug, Clone, PartialEq)]
pub struct Validator {
    limits: Limits,
    n: usize,
    last: [Option<u64>; MAX_DRONES],
    /// The accepted timestamp before `last`.
    prev: [Option<u64>; MAX_DRONES],
    jump: [Option<(u64, u32)>; MAX_DRONES],
    /// Consecutive samples in `(prev, last)`: (newest, count).
    behind: [Option<(u64, u32)>; MAX_DRONES],
    /// Counters.
    pub counters: Counters,
}

fn ns(s: f64) -> u64 {
    (s * 1e9) as u64
}

impl Validator {
    /// A validator for `n_drones` drones (at most [`MAX_DRONES`]).
    pub fn new(limits: Limits, n_drones: usize) -> Self {
        Self {
            limits,
            n: n_drones.min(MAX_DRONES),
            last: [None; MAX_DRONES],
            prev: [None; MAX_DRONES],
            jump: [None; MAX_DRONES],
            behind: [None; MAX_DRONES],
            counters: Counters::default(),
        }
    }

    /// Forgets the timestamps (a driver re-attached with a new clock); keeps the counters.
    pub fn reset(&mut self) {
        self.last = [None; MAX_DRONES];
        self.prev = [None; MAX_DRONES];
        self.jump = [None; MAX_DRONES];
        self.behind = [None; MAX_DRONES];
    }

    /// Last accepted timestamp of drone `i`, ns.
    pub fn last(&self, i: usize) -> Option<u64> {
        self.last.get(i).copied().flatten()
    }

    fn order(&self, i: usize, ts: u64) -> Result<(), usize> {
        match self.last[i] {
            Some(l) if ts == l => Err(reject::DUPLICATE),
            Some(l) if ts < l => Err(reject::OUT_OF_ORDER),
            _ => Ok(()),
        }
    }

    fn count(&mut self, r: Result<(), usize>, i: usize, ts: u64) -> Result<(), usize> {
        match r {
            Ok(()) => {
                self.counters.accepted += 1;
                self.prev[i] = self.last[i];
                self.last[i] = Some(ts);
                Ok(())
            }
            Err(k) => {
                self.counters.rejected[k] += 1;
                Err(k)
            }
        }
    }

    /// Checks an IMU sample; on success it becomes the drone's last sample. `now_ns`: the
    /// daemon's `CLOCK_MONOTONIC` at reception, ns, when the driver stamps with that
    /// clock (real time); `None` when the sensor clock is not the daemon's (lock-step
    /// SITL: simulated time). `Err` holds the [`reject`] reason (already counted).
    pub fn imu(&mut self, s: &ImuSample, now_ns: Option<u64>) -> Result<Accepted, usize> {
        let i = s.drone as usize;
        if i >= self.n {
            self.counters.rejected[reject::OUT_OF_RANGE] += 1;
            return Err(reject::OUT_OF_RANGE);
        }
        let ts = s.timestamp_ns;
        let max = ns(self.limits.imu_max_jump);
        let mut r = self.check_imu(i, s).map(|()| Accepted::InOrder);
        let ahead = now_ns.is_some_and(|now| ts > now.saturating_add(ns(self.limits.imu_max_ahead)));
        if ahead && matches!(r, Ok(_) | Err(reject::STALE)) {
            // Rule 1: stamped after its reception (never confirms a jump either).
            r = Err(reject::STALE);
        } else if r == Err(reject::STALE) {
            // Rule 2: a jump, confirmed by consecutive samples.
            self.jump[i] = match self.jump[i] {
                Some((j, n)) if ts > j && ts - j <= max => Some((ts, n + 1)),
                _ => Some((ts, 1)),
            };
            if self.jump[i].is_some_and(|(_, n)| n > JUMP_CONFIRMATIONS) {
                r = Ok(Accepted::InOrder);
            }
        } else if r == Err(reject::OUT_OF_ORDER) {
            // Rule 3: the genuine stream behind a disowned last sample.
            let between = matches!((self.prev[i], self.last[i]), (Some(p), Some(l)) if ts > p && ts < l);
            self.behind[i] = match self.behind[i] {
                _ if !between => None,
                Some((b, n)) if ts > b && ts - b <= max => Some((ts, n + 1)),
                _ => Some((ts, 1)),
            };
            if self.behind[i].is_some_and(|(_, n)| n >= RESYNC_CONFIRMATIONS) {
                r = Ok(Accepted::Resync);
            }
        }
        if r.is_ok() {
            self.jump[i] = None;
            self.behind[i] = None;
        }
        let a = r.unwrap_or(Accepted::InOrder);
        self.count(r.map(|_| ()), i, ts).map(|()| a)
    }

    fn check_imu(&self, i: usize, s: &ImuSample) -> Result<(), usize> {
        let l = &self.limits;
        if !s.gyro_rad_s.iter().chain(&s.accel_m_s2).all(|v| v.is_finite()) {
            return Err(reject::NON_FINITE);
        }
        // `reserved` must be 0 (the contract): another value is a sample this version
        // cannot read.
        if s.gyro_rad_s.iter().any(|v| v.abs() > l.gyro_max)
            || s.accel_m_s2.iter().any(|v| v.abs() > l.accel_max)
            || s.reserved != 0
        {
            return Err(reject::OUT_OF_RANGE);
        }
        self.order(i, s.timestamp_ns)?;
        if let Some(last) = self.last[i]
            && s.timestamp_ns - last > ns(l.imu_max_jump)
        {
            return Err(reject::STALE);
        }
        Ok(())
    }

    /// Checks a motion-capture pose against the newest accepted IMU timestamp
    /// `imu_now_ns` (`None`: no IMU yet, the freshness check is skipped).
    ///
    /// `now_ns`: the daemon's `CLOCK_MONOTONIC` at reception in real time (`None` in
    /// lock-step): a pose stamped more than [`Limits::imu_max_ahead`] ahead of it is
    /// stale and never becomes the body's last pose (rule 1 of the module documentation:
    /// a pose is the instant it was true, always in the past for genuine motion capture,
    /// so a forged future pose cannot hide the genuine ones behind it).
    pub fn mocap(&mut self, s: &MocapPose, imu_now_ns: Option<u64>, now_ns: Option<u64>) -> Result<(), usize> {
        let i = s.body as usize;
        if i >= self.n {
            self.counters.rejected[reject::OUT_OF_RANGE] += 1;
            return Err(reject::OUT_OF_RANGE);
        }
        let r = self.check_mocap(i, s, imu_now_ns, now_ns);
        self.count(r, i, s.timestamp_ns)
    }

    fn check_mocap(&self, i: usize, s: &MocapPose, imu_now_ns: Option<u64>, now_ns: Option<u64>) -> Result<(), usize> {
        let l = &self.limits;
        if !s.position_m.iter().chain(&s.orientation_xyzw).all(|v| v.is_finite()) {
            return Err(reject::NON_FINITE);
        }
        let norm = s.orientation_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
        if s.position_m.iter().map(|v| v * v).sum::<f64>().sqrt() > l.position_max
            || (norm - 1.0).abs() > l.quaternion_tolerance
            || s.reserved != 0
        {
            return Err(reject::OUT_OF_RANGE);
        }
        if now_ns.is_some_and(|now| s.timestamp_ns > now.saturating_add(ns(l.imu_max_ahead))) {
            return Err(reject::STALE);
        }
        self.order(i, s.timestamp_ns)?;
        if let Some(now) = imu_now_ns {
            let ts = s.timestamp_ns;
            if (now > ts && now - ts > ns(l.mocap_max_age)) || (ts > now && ts - now > ns(l.max_ahead)) {
                return Err(reject::STALE);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn imu(drone: u32, t_ms: u64) -> ImuSample {
        ImuSample {
            timestamp_ns: t_ms * 1_000_000,
            seq: t_ms,
            drone,
            gyro_rad_s: [0.1, 0.0, 0.0],
            accel_m_s2: [0.0, 0.0, 9.81],
            ..Default::default()
        }
    }

    fn pose(body: u32, t_ms: u64) -> MocapPose {
        MocapPose {
            timestamp_ns: t_ms * 1_000_000,
            body,
            position_m: [0.0, 0.5, 1.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            ..Default::default()
        }
    }

    #[test]
    fn imu_rejections_per_reason() {
        let mut v = Validator::new(Limits::default(), 2);
        assert_eq!(v.imu(&imu(0, 1), None), Ok(Accepted::InOrder));
        assert_eq!(v.imu(&imu(1, 1), None), Ok(Accepted::InOrder));
        let mut s = imu(0, 2);
        s.gyro_rad_s[1] = f64::NAN;
        assert_eq!(v.imu(&s, None), Err(reject::NON_FINITE));
        let mut s = imu(0, 2);
        s.accel_m_s2[2] = 1e6;
        assert_eq!(v.imu(&s, None), Err(reject::OUT_OF_RANGE));
        assert_eq!(v.imu(&imu(2, 2), None), Err(reject::OUT_OF_RANGE), "no drone 2");
        assert_eq!(v.imu(&imu(0, 1), None), Err(reject::DUPLICATE));
        assert_eq!(v.imu(&imu(0, 2), None), Ok(Accepted::InOrder));
        assert_eq!(v.imu(&imu(0, 1), None), Err(reject::OUT_OF_ORDER));
        assert_eq!(v.imu(&imu(0, 2 + 600), None), Err(reject::STALE), "jump of 0.6 s");
        assert_eq!(
            v.imu(&imu(0, 3), None),
            Ok(Accepted::InOrder),
            "the genuine stream goes on"
        );
        assert_eq!(v.counters.accepted, 4);
        assert_eq!(v.counters.rejected, [1, 2, 1, 1, 1]);
        assert_eq!(v.counters.rejected_total(), 6);
    }

    #[test]
    fn a_confirmed_jump_is_accepted() {
        let mut v = Validator::new(Limits::default(), 1);
        v.imu(&imu(0, 10), None).unwrap();
        // The driver paused 0.2 s: the first samples after are refused, then the
        // stream is believed.
        for t in 210..210 + JUMP_CONFIRMATIONS as u64 {
            assert_eq!(v.imu(&imu(0, t), None), Err(reject::STALE));
        }
        assert_eq!(v.imu(&imu(0, 215), None), Ok(Accepted::InOrder));
        assert_eq!(v.imu(&imu(0, 216), None), Ok(Accepted::InOrder));
        // Forged future samples interleaved with the genuine stream never open the gate.
        for k in 0..20 {
            assert_eq!(v.imu(&imu(0, 900 + k), None), Err(reject::STALE));
            assert_eq!(v.imu(&imu(0, 217 + k), None), Ok(Accepted::InOrder));
        }
    }

    #[test]
    fn flood_of_duplicates_is_all_rejected() {
        let mut v = Validator::new(Limits::default(), 1);
        v.imu(&imu(0, 10), None).unwrap();
        for _ in 0..1000 {
            assert_eq!(v.imu(&imu(0, 10), None), Err(reject::DUPLICATE));
        }
        assert_eq!(v.counters.rejected[reject::DUPLICATE], 1000);
        assert_eq!(v.imu(&imu(0, 11), None), Ok(Accepted::InOrder));
    }

    #[test]
    fn mocap_freshness_against_the_imu_clock() {
        let mut v = Validator::new(Limits::default(), 2);
        let now = Some(1_000 * 1_000_000);
        assert_eq!(v.mocap(&pose(0, 992), now, None), Ok(()));
        assert_eq!(v.mocap(&pose(1, 850), now, None), Err(reject::STALE), "150 ms old");
        assert_eq!(v.mocap(&pose(1, 1_030), now, None), Err(reject::STALE), "30 ms ahead");
        assert_eq!(v.mocap(&pose(1, 1_010), now, None), Ok(()));
        let mut p = pose(0, 996);
        p.orientation_xyzw = [0.0, 0.0, 0.0, 2.0];
        assert_eq!(v.mocap(&p, now, None), Err(reject::OUT_OF_RANGE));
        let mut p = pose(0, 996);
        p.position_m[0] = f64::INFINITY;
        assert_eq!(v.mocap(&p, now, None), Err(reject::NON_FINITE));
        let mut p = pose(0, 996);
        p.position_m[0] = 1e4;
        assert_eq!(v.mocap(&p, now, None), Err(reject::OUT_OF_RANGE));
        assert_eq!(v.mocap(&pose(0, 992), now, None), Err(reject::DUPLICATE));
        assert_eq!(v.mocap(&pose(0, 990), now, None), Err(reject::OUT_OF_ORDER));
        assert_eq!(v.counters.accepted, 2);
        assert_eq!(v.counters.rejected_total(), 7);
    }

    #[test]
    fn reset_accepts_a_new_clock() {
        let mut v = Validator::new(Limits::default(), 1);
        v.imu(&imu(0, 5_000), None).unwrap();
        assert_eq!(v.imu(&imu(0, 1), None), Err(reject::OUT_OF_ORDER));
        v.reset();
        assert_eq!(v.imu(&imu(0, 1), None), Ok(Accepted::InOrder));
    }

    const MS: u64 = 1_000_000;

    /// A genuine sample of drone 0 at `t0 + k` ms.
    fn genuine(t0_ms: u64, k: u64) -> ImuSample {
        imu(0, t0_ms + k)
    }

    /// A forged sample stamped `ahead_ns` after `t_ns`, with a plausible sequence number.
    /// Motion capture at 250 Hz, 8 ms latency, received by the daemon (real time) with
    /// forged poses stamped 1–19 ms in the future interleaved: every genuine pose is
    /// accepted, every forged one refused as stale. Without the daemon clock (what the
    /// IMU-clock check alone allows: up to `max_ahead`, 20 ms) a forged pose hides the
    /// genuine ones behind it.
    #[test]
    fn forged_future_poses_do_not_hide_genuine_motion_capture() {
        let run = |with_clock: bool| {
            let mut v = Validator::new(Limits::default(), 1);
            let (mut genuine_ok, mut forged_ok) = (0, 0);
            for k in 1..=100u64 {
                let recv = 1_000_000_000 + k * 4_000_000; // daemon clock at reception
                let imu_now = recv; // the newest IMU sample, same clock
                let now = with_clock.then_some(recv);
                let mut p = pose(0, 0);
                p.timestamp_ns = recv - 8_000_000;
                genuine_ok += usize::from(v.mocap(&p, Some(imu_now), now).is_ok());
                let mut f = pose(0, 0);
                f.timestamp_ns = recv + (1 + k % 19) * 1_000_000;
                let r = v.mocap(&f, Some(imu_now), now);
                forged_ok += usize::from(r.is_ok());
                if with_clock {
                    assert_eq!(r, Err(reject::STALE), "forged pose {k}");
                }
            }
            (genuine_ok, forged_ok, v.counters.rejected[reject::STALE])
        };
        assert_eq!(run(true), (100, 0, 100));
        let (genuine, forged, _) = run(false);
        assert!(
            forged > 0 && genuine < 100,
            "IMU clock alone: {genuine} genuine, {forged} forged accepted"
        );
    }

    fn forged(t_ns: u64, ahead_ns: u64, seq: u64) -> ImuSample {
        ImuSample {
            timestamp_ns: t_ns + ahead_ns,
            seq,
            drone: 0,
            gyro_rad_s: [3.0, -3.0, 3.0],
            accel_m_s2: [40.0, 0.0, 0.0],
            ..Default::default()
        }
    }

    #[test]
    fn real_time_forged_future_stamps_are_refused_and_the_genuine_stream_goes_on() {
        // 1 kHz genuine stream, received 0.2 ms after its stamp (daemon clock); after
        // each genuine sample a forged one stamped 1 to 49 ms ahead (all within
        // imu_max_jump = 50 ms), received at the same instant.
        let mut v = Validator::new(Limits::default(), 1);
        let t0 = 1_000_000;
        for k in 0..200 {
            let g = genuine(t0, k);
            let now = g.timestamp_ns + MS / 5;
            assert_eq!(v.imu(&g, Some(now)), Ok(Accepted::InOrder), "genuine sample {k}");
            let f = forged(g.timestamp_ns, (1 + k % 49) * MS, g.seq + 1);
            assert_eq!(v.imu(&f, Some(now)), Err(reject::STALE), "forged sample {k}");
        }
        assert_eq!(v.counters.accepted, 200);
        assert_eq!(v.counters.rejected[reject::STALE], 200);
        assert_eq!(v.counters.rejected_total(), 200);
        assert_eq!(v.last(0), Some((t0 + 199) * MS));
    }

    #[test]
    fn real_time_a_forged_stamp_within_the_tolerance_costs_at_most_one_sample() {
        // The forger stamps exactly at the tolerance, received anywhere within a period
        // after a genuine sample: at most one genuine sample is hidden.
        let tol = ns(Limits::default().imu_max_ahead);
        for phase_us in (0..1000).step_by(50) {
            let mut v = Validator::new(Limits::default(), 1);
            let t0 = 2_000_000;
            let mut lost = 0;
            for k in 0..20 {
                let g = genuine(t0, k);
                let rx = g.timestamp_ns + 30_000;
                if v.imu(&g, Some(rx)).is_err() {
                    lost += 1;
                }
                if k == 10 {
                    let now = g.timestamp_ns + phase_us * 1_000;
                    assert_eq!(
                        v.imu(&forged(now, tol, g.seq + 1), Some(now)),
                        Ok(Accepted::InOrder),
                        "within the tolerance: accepted"
                    );
                    assert_eq!(v.imu(&forged(now, tol + 1, g.seq + 1), Some(now)), Err(reject::STALE));
                }
            }
            assert!(lost <= 1, "phase {phase_us} µs: {lost} genuine samples lost");
            assert_eq!(v.last(0), Some((t0 + 19) * MS), "phase {phase_us} µs");
        }
    }

    #[test]
    fn real_time_a_burst_of_future_stamps_never_confirms_a_jump() {
        let mut v = Validator::new(Limits::default(), 1);
        let g = genuine(5_000, 0);
        v.imu(&g, Some(g.timestamp_ns)).unwrap();
        for k in 0..50 {
            let f = forged(g.timestamp_ns, 10_000 * MS + k * MS, 2 + k);
            assert_eq!(v.imu(&f, Some(g.timestamp_ns + 1_000)), Err(reject::STALE), "{k}");
        }
        let g1 = genuine(5_000, 1);
        assert_eq!(v.imu(&g1, Some(g1.timestamp_ns)), Ok(Accepted::InOrder));
        // A real pause of the driver (its stamps are not ahead of the clock) is still
        // believed after the confirmations.
        for k in 0..JUMP_CONFIRMATIONS as u64 {
            let g = genuine(5_200, k);
            assert_eq!(v.imu(&g, Some(g.timestamp_ns + 100_000)), Err(reject::STALE));
        }
        let g = genuine(5_200, JUMP_CONFIRMATIONS as u64);
        assert_eq!(v.imu(&g, Some(g.timestamp_ns + 100_000)), Ok(Accepted::InOrder));
    }

    #[test]
    fn without_a_daemon_clock_the_genuine_stream_resynchronises() {
        // Lock-step (no daemon clock): a forged sample 40 ms ahead is indistinguishable
        // and accepted; the genuine samples behind it re-synchronise the stream after
        // RESYNC_CONFIRMATIONS of them.
        let mut v = Validator::new(Limits::default(), 1);
        let t0 = 3_000;
        let mut k = 0;
        for _ in 0..10 {
            for _ in 0..5 {
                assert_eq!(v.imu(&genuine(t0, k), None), Ok(Accepted::InOrder), "sample {k}");
                k += 1;
            }
            let last = genuine(t0, k - 1).timestamp_ns;
            assert_eq!(v.imu(&forged(last, 40 * MS, k), None), Ok(Accepted::InOrder));
            for _ in 1..RESYNC_CONFIRMATIONS {
                assert_eq!(v.imu(&genuine(t0, k), None), Err(reject::OUT_OF_ORDER), "sample {k}");
                k += 1;
            }
            assert_eq!(v.imu(&genuine(t0, k), None), Ok(Accepted::Resync), "sample {k}");
            k += 1;
        }
        assert_eq!(v.last(0), Some((t0 + k - 1) * MS));
        // One genuine sample lost per forged one.
        assert_eq!(RESYNC_CONFIRMATIONS, 2);
        assert_eq!(v.counters.rejected[reject::OUT_OF_ORDER], 10);
    }

    #[test]
    fn replayed_old_samples_never_resynchronise() {
        let mut v = Validator::new(Limits::default(), 1);
        for k in 0..20 {
            v.imu(&genuine(7_000, k), None).unwrap();
        }
        // Older than the sample before the last one: plain out of order, however many.
        for k in 0..18 {
            assert_eq!(v.imu(&genuine(7_000, k), None), Err(reject::OUT_OF_ORDER), "{k}");
        }
        // Between the last two accepted samples, but not newer than each other.
        let mut s = genuine(7_000, 18);
        s.timestamp_ns += MS / 2;
        for _ in 0..10 {
            assert_eq!(v.imu(&s, None), Err(reject::OUT_OF_ORDER));
        }
        assert_eq!(v.imu(&genuine(7_000, 20), None), Ok(Accepted::InOrder));
        assert_eq!(v.counters.rejected[reject::OUT_OF_ORDER], 28);
    }
}
