//! `CLOCK_MONOTONIC` in nanoseconds: the same clock in every process of this machine
//! (what hardware drivers stamp their samples with).

use iceoryx2_bb_posix::clock::{ClockType, Time};

/// `CLOCK_MONOTONIC`, ns (0 if the clock cannot be read, which POSIX excludes).
pub fn monotonic_ns() -> u64 {
    match Time::now_with_clock(ClockType::Monotonic) {
        Ok(t) => t.seconds() * 1_000_000_000 + u64::from(t.nanoseconds()),
        Err(_) => 0,
    }
}

/// Sleeps until `deadline_ns` (`CLOCK_MONOTONIC`); returns at once if it passed.
pub fn sleep_until(deadline_ns: u64) {
    let now = monotonic_ns();
    if deadline_ns > now {
        std::thread::sleep(std::time::Duration::from_nanos(deadline_ns - now));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_and_consistent_with_std_sleep() {
        let a = monotonic_ns();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = monotonic_ns();
        assert!(a > 0 && b - a >= 5_000_000, "{a} {b}");
        let t = b + 2_000_000;
        sleep_until(t);
        assert!(monotonic_ns() >= t);
    }
}
