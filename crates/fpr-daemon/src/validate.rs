//! Sensor sample validation: every IMU and motion-capture sample is checked before it
//! reaches the estimator; rejected samples are counted per reason
//! ([`crate::messages::reject`]) and dropped, the flight goes on.
//!
//! Checks, in order: index of the drone/body, finiteness, plausible range, timestamp
//! order per drone (a repeat of the last accepted timestamp is a duplicate, an older one
//! is out of order), and freshness against the IMU clock: a motion-capture pose older
//! than [`Limits::mocap_max_age`] or ahead of the newest IMU sample by more than
//! [`Limits::max_ahead`] is stale; an IMU sample jumping more than
//! [`Limits::imu_max_jump`] ahead of the last one is stale (a bogus future stamp must
//! not lock out the genuine stream) — unless [`JUMP_CONFIRMATIONS`] consecutive samples
//! confirm the jump (each newer than the previous rejected one, within `imu_max_jump`
//! of it, with no accepted sample in between): the stream really moved on (a driver
//! paused), and the confirming sample is accepted.

use crate::messages::{ImuSample, MAX_DRONES, MocapPose, reject};

/// Consecutive samples that confirm an IMU time jump (see the module documentation).
pub const JUMP_CONFIRMATIONS: u32 = 5;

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
    jump: [Option<(u64, u32)>; MAX_DRONES],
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
            jump: [None; MAX_DRONES],
            counters: Counters::default(),
        }
    }

    /// Forgets the timestamps (a driver re-attached with a new clock); keeps the counters.
    pub fn reset(&mut self) {
        self.last = [None; MAX_DRONES];
        self.jump = [None; MAX_DRONES];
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
                self.last[i] = Some(ts);
                Ok(())
            }
            Err(k) => {
                self.counters.rejected[k] += 1;
                Err(k)
            }
        }
    }

    /// Checks an IMU sample; on success it becomes the drone's last sample. `Err` holds
    /// the [`reject`] reason (already counted).
    pub fn imu(&mut self, s: &ImuSample) -> Result<(), usize> {
        let i = s.drone as usize;
        if i >= self.n {
            self.counters.rejected[reject::OUT_OF_RANGE] += 1;
            return Err(reject::OUT_OF_RANGE);
        }
        let mut r = self.check_imu(i, s);
        let ts = s.timestamp_ns;
        if r == Err(reject::STALE) {
            let max = ns(self.limits.imu_max_jump);
            self.jump[i] = match self.jump[i] {
                Some((j, n)) if ts > j && ts - j <= max => Some((ts, n + 1)),
                _ => Some((ts, 1)),
            };
            if self.jump[i].is_some_and(|(_, n)| n > JUMP_CONFIRMATIONS) {
                r = Ok(());
            }
        }
        if r.is_ok() {
            self.jump[i] = None;
        }
        self.count(r, i, ts)
    }

    fn check_imu(&self, i: usize, s: &ImuSample) -> Result<(), usize> {
        let l = &self.limits;
        if !s.gyro_rad_s.iter().chain(&s.accel_m_s2).all(|v| v.is_finite()) {
            return Err(reject::NON_FINITE);
        }
        if s.gyro_rad_s.iter().any(|v| v.abs() > l.gyro_max) || s.accel_m_s2.iter().any(|v| v.abs() > l.accel_max) {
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
    pub fn mocap(&mut self, s: &MocapPose, imu_now_ns: Option<u64>) -> Result<(), usize> {
        let i = s.body as usize;
        if i >= self.n {
            self.counters.rejected[reject::OUT_OF_RANGE] += 1;
            return Err(reject::OUT_OF_RANGE);
        }
        let r = self.check_mocap(i, s, imu_now_ns);
        self.count(r, i, s.timestamp_ns)
    }

    fn check_mocap(&self, i: usize, s: &MocapPose, imu_now_ns: Option<u64>) -> Result<(), usize> {
        let l = &self.limits;
        if !s.position_m.iter().chain(&s.orientation_xyzw).all(|v| v.is_finite()) {
            return Err(reject::NON_FINITE);
        }
        let norm = s.orientation_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
        if s.position_m.iter().map(|v| v * v).sum::<f64>().sqrt() > l.position_max
            || (norm - 1.0).abs() > l.quaternion_tolerance
        {
            return Err(reject::OUT_OF_RANGE);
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
        assert_eq!(v.imu(&imu(0, 1)), Ok(()));
        assert_eq!(v.imu(&imu(1, 1)), Ok(()));
        let mut s = imu(0, 2);
        s.gyro_rad_s[1] = f64::NAN;
        assert_eq!(v.imu(&s), Err(reject::NON_FINITE));
        let mut s = imu(0, 2);
        s.accel_m_s2[2] = 1e6;
        assert_eq!(v.imu(&s), Err(reject::OUT_OF_RANGE));
        assert_eq!(v.imu(&imu(2, 2)), Err(reject::OUT_OF_RANGE), "no drone 2");
        assert_eq!(v.imu(&imu(0, 1)), Err(reject::DUPLICATE));
        assert_eq!(v.imu(&imu(0, 2)), Ok(()));
        assert_eq!(v.imu(&imu(0, 1)), Err(reject::OUT_OF_ORDER));
        assert_eq!(v.imu(&imu(0, 2 + 600)), Err(reject::STALE), "jump of 0.6 s");
        assert_eq!(v.imu(&imu(0, 3)), Ok(()), "the genuine stream goes on");
        assert_eq!(v.counters.accepted, 4);
        assert_eq!(v.counters.rejected, [1, 2, 1, 1, 1]);
        assert_eq!(v.counters.rejected_total(), 6);
    }

    #[test]
    fn a_confirmed_jump_is_accepted() {
        let mut v = Validator::new(Limits::default(), 1);
        v.imu(&imu(0, 10)).unwrap();
        // The driver paused 0.2 s: the first samples after are refused, then the
        // stream is believed.
        for t in 210..210 + JUMP_CONFIRMATIONS as u64 {
            assert_eq!(v.imu(&imu(0, t)), Err(reject::STALE));
        }
        assert_eq!(v.imu(&imu(0, 215)), Ok(()));
        assert_eq!(v.imu(&imu(0, 216)), Ok(()));
        // Forged future samples interleaved with the genuine stream never open the gate.
        for k in 0..20 {
            assert_eq!(v.imu(&imu(0, 900 + k)), Err(reject::STALE));
            assert_eq!(v.imu(&imu(0, 217 + k)), Ok(()));
        }
    }

    #[test]
    fn flood_of_duplicates_is_all_rejected() {
        let mut v = Validator::new(Limits::default(), 1);
        v.imu(&imu(0, 10)).unwrap();
        for _ in 0..1000 {
            assert_eq!(v.imu(&imu(0, 10)), Err(reject::DUPLICATE));
        }
        assert_eq!(v.counters.rejected[reject::DUPLICATE], 1000);
        assert_eq!(v.imu(&imu(0, 11)), Ok(()));
    }

    #[test]
    fn mocap_freshness_against_the_imu_clock() {
        let mut v = Validator::new(Limits::default(), 2);
        let now = Some(1_000 * 1_000_000);
        assert_eq!(v.mocap(&pose(0, 992), now), Ok(()));
        assert_eq!(v.mocap(&pose(1, 850), now), Err(reject::STALE), "150 ms old");
        assert_eq!(v.mocap(&pose(1, 1_030), now), Err(reject::STALE), "30 ms ahead");
        assert_eq!(v.mocap(&pose(1, 1_010), now), Ok(()));
        let mut p = pose(0, 996);
        p.orientation_xyzw = [0.0, 0.0, 0.0, 2.0];
        assert_eq!(v.mocap(&p, now), Err(reject::OUT_OF_RANGE));
        let mut p = pose(0, 996);
        p.position_m[0] = f64::INFINITY;
        assert_eq!(v.mocap(&p, now), Err(reject::NON_FINITE));
        let mut p = pose(0, 996);
        p.position_m[0] = 1e4;
        assert_eq!(v.mocap(&p, now), Err(reject::OUT_OF_RANGE));
        assert_eq!(v.mocap(&pose(0, 992), now), Err(reject::DUPLICATE));
        assert_eq!(v.mocap(&pose(0, 990), now), Err(reject::OUT_OF_ORDER));
        assert_eq!(v.counters.accepted, 2);
        assert_eq!(v.counters.rejected_total(), 7);
    }

    #[test]
    fn reset_accepts_a_new_clock() {
        let mut v = Validator::new(Limits::default(), 1);
        v.imu(&imu(0, 5_000)).unwrap();
        assert_eq!(v.imu(&imu(0, 1)), Err(reject::OUT_OF_ORDER));
        v.reset();
        assert_eq!(v.imu(&imu(0, 1)), Ok(()));
    }
}
