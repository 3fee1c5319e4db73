//! `CLOCK_MONOTONIC` in nanoseconds: the same clock in every process of this machine
//! (what hardware drivers stamp their samples with, and every other message's sender).

use iceoryx2_bb_posix::clock::{ClockType, Time};

/// `CLOCK_MONOTONIC`, ns (0 if the clock cannot be read, which POSIX excludes).
pub fn monotonic_ns() -> u64 {
    match Time::now_with_clock(ClockType::Monotonic) {
        Ok(t) => t.seconds() * 1_000_000_000 + u64::from(t.nanoseconds()),
        Err(_) => 0,
    }
}
