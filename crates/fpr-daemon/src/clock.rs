//! `CLOCK_MONOTONIC` in nanoseconds: the same clock in every process of this machine
//! (what hardware drivers stamp their samples with).

/// `CLOCK_MONOTONIC`, ns (defined with the messages, in `fpr_msg`).
pub use fpr_msg::clock::monotonic_ns;

/// Sleeps until `deadline_ns` (`CLOCK_MONOTONIC`, absolute `clock_nanosleep`); returns at
/// once if it passed. How late it wakes depends on the thread's timer slack (50 µs by
/// default, 1 ns after [`crate::realtime::apply`]) and scheduler.
pub fn sleep_until(deadline_ns: u64) {
    crate::realtime::sleep_until_abs(deadline_ns);
}

/// Sleeps until `spin_ns` before `deadline_ns`, then busy-waits to it: wakes within
/// about a microsecond of the instant (plus preemption), for the price of `spin_ns`
/// of CPU.
pub fn sleep_then_spin_until(deadline_ns: u64, spin_ns: u64) {
    sleep_until(deadline_ns.saturating_sub(spin_ns));
    while monotonic_ns() < deadline_ns {
        std::hint::spin_loop();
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
