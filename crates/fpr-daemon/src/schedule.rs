//! Deadline arithmetic of the 1 kHz loop (pure: instants are `CLOCK_MONOTONIC`
//! nanoseconds passed in).
//!
//! A tick runs as soon as a complete IMU sample set arrives (the IMUs pace the loop,
//! so the command follows the sample within microseconds), or at the deadline
//! `nominal + grace` if it does not (the estimator then predicts without new data).
//! The next nominal instant is one period after the sample-triggered start (after the
//! previous nominal for a deadline tick), so the loop follows the IMU's phase without
//! drifting when the IMU is missing. The loop sleeps until `nominal − margin` and
//! polls from there.
//!
//! A tick whose compute time exceeds the period is an overrun: counted once; if whole
//! periods were missed they are counted as skipped and the schedule re-aligns on the
//! grid after the current instant — missed ticks are never run in a burst to catch up.

/// What started a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// A complete IMU sample set; `early`: it was already waiting at the first poll.
    Sensor {
        /// The samples were there before the loop woke up (the grid is then pulled
        /// earlier by the wake margin so that the loop does not lag the IMU).
        early: bool,
    },
    /// The deadline passed without a complete sample set.
    Deadline,
}

/// The schedule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schedule {
    period: u64,
    grace: u64,
    margin: u64,
    nominal: u64,
    /// Ticks whose compute time exceeded the period.
    pub overruns: u64,
    /// Whole periods skipped after overruns or stalls.
    pub skipped: u64,
}

impl Schedule {
    /// A schedule of `period` ns; a tick waits for its samples until `grace` ns after
    /// its nominal instant; the loop wakes `margin` ns before the nominal instant.
    /// The first nominal instant is `now + period`.
    pub fn new(period: u64, grace: u64, margin: u64, now: u64) -> Self {
        let period = period.max(1);
        Self {
            period,
            grace,
            margin: margin.min(period),
            nominal: now + period,
            overruns: 0,
            skipped: 0,
        }
    }

    /// Period, ns.
    pub fn period(&self) -> u64 {
        self.period
    }

    /// Nominal instant of the next tick, ns.
    pub fn nominal(&self) -> u64 {
        self.nominal
    }

    /// When the loop should wake and start polling, ns.
    pub fn wake_at(&self) -> u64 {
        self.nominal.saturating_sub(self.margin)
    }

    /// The next tick runs at this instant even without samples, ns.
    pub fn deadline(&self) -> u64 {
        self.nominal.saturating_add(self.grace)
    }

    /// Records a tick that started at `start` and ended at `end` (ns); returns whether
    /// it overran. Sets the next nominal instant.
    pub fn complete(&mut self, trigger: Trigger, start: u64, end: u64) -> bool {
        let base = match trigger {
            Trigger::Sensor { early: false } => start,
            Trigger::Sensor { early: true } => start.saturating_sub(self.margin),
            Trigger::Deadline => self.nominal,
        };
        let mut next = base + self.period;
        let overrun = end.saturating_sub(start) > self.period;
        if overrun {
            self.overruns += 1;
        }
        if end > next {
            // Whole periods already gone: skip them (no catch-up burst).
            let missed = (end - next) / self.period + 1;
            self.skipped += missed;
            next += missed * self.period;
        }
        self.nominal = next;
        overrun
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn sensor_ticks_follow_the_imu_phase() {
        let mut s = Schedule::new(MS, MS / 2, MS / 5, 0);
        assert_eq!(s.nominal(), MS);
        assert_eq!(s.wake_at(), MS - MS / 5);
        assert_eq!(s.deadline(), MS + MS / 2);
        // Sample arrives 30 µs after nominal; tick takes 50 µs.
        assert!(!s.complete(Trigger::Sensor { early: false }, MS + 30_000, MS + 80_000));
        assert_eq!(s.nominal(), 2 * MS + 30_000);
        assert_eq!((s.overruns, s.skipped), (0, 0));
    }

    #[test]
    fn early_samples_pull_the_grid_earlier() {
        let mut s = Schedule::new(MS, MS / 2, 200_000, 0);
        let wake = s.wake_at();
        s.complete(Trigger::Sensor { early: true }, wake, wake + 10_000);
        assert_eq!(s.nominal(), wake - 200_000 + MS);
    }

    #[test]
    fn deadline_ticks_keep_the_grid() {
        let mut s = Schedule::new(MS, MS / 2, 0, 0);
        for k in 1..=5 {
            let start = s.deadline();
            assert_eq!(start, k * MS + MS / 2);
            s.complete(Trigger::Deadline, start, start + 20_000);
            assert_eq!(s.nominal(), (k + 1) * MS, "no drift from the grace");
        }
    }

    #[test]
    fn an_overrun_is_counted_once_and_never_accumulated() {
        let mut s = Schedule::new(MS, MS / 2, 0, 0);
        // A 3.5 ms tick.
        assert!(s.complete(Trigger::Sensor { early: false }, MS, MS + 3_500_000));
        assert_eq!(s.overruns, 1);
        // Next nominal is on the grid after the end, not 3 ticks in the past.
        assert!(s.nominal() > MS + 3_500_000);
        assert!(s.nominal() <= MS + 3_500_000 + MS);
        assert_eq!(s.nominal(), MS + 4 * MS);
        assert_eq!(s.skipped, 3);
        // The following tick is normal again.
        let n = s.nominal();
        assert!(!s.complete(Trigger::Sensor { early: false }, n, n + 100_000));
        assert_eq!(s.overruns, 1);
    }

    #[test]
    fn slightly_long_tick_is_an_overrun_without_skips() {
        let mut s = Schedule::new(MS, MS / 2, 0, 0);
        assert!(s.complete(Trigger::Sensor { early: false }, MS, MS + MS + 1));
        assert_eq!((s.overruns, s.skipped), (1, 1));
        assert!(!s.complete(Trigger::Sensor { early: false }, 3 * MS, 3 * MS + MS));
        assert_eq!(s.overruns, 1, "exactly one period is not an overrun");
    }
}
