//! # fpr-testkit — helpers of the fpr test suites
//!
//! Used as a dev-dependency by `fpr-core` and `fpr-sim` (as `iceoryx2-bb-testing` serves
//! iceoryx2 without depending on it, this crate depends on no fpr crate):
//!
//! * [`Rng`] — deterministic pseudo-random numbers, no dependency;
//! * [`Counting`] — a global allocator that counts the allocations of the current
//!   thread, so a test can prove that a control tick does not allocate; a test binary
//!   installs it with `#[global_allocator] static A: fpr_testkit::Counting = fpr_testkit::Counting;`
//!   and measures with [`allocations`] or [`count`];
//! * [`repo_path`] — a path in the repository (robots, scenarios, trajectories);
//! * [`angle_error`] — the difference of two angles wrapped to `(−π, π]`, written here
//!   (not the crate's own `wrap_angle`) so that angle tests do not trust the code tested.
#![allow(unsafe_code)]

use std::path::PathBuf;

/// Deterministic pseudo-random numbers in `[-1, 1)` (xorshift64), no dependency.
#[derive(Debug, Clone)]
pub struct Rng(pub u64);

impl Rng {
    /// The next number, in `[-1, 1)`.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// `n` numbers in `[-scale, scale)`.
    pub fn vec(&mut self, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| self.next() * scale).collect()
    }
}

/// A global allocator that forwards to the system allocator and counts `alloc` and
/// `realloc` calls made on the current thread.
#[derive(Debug, Clone, Copy, Default)]
pub struct Counting;

thread_local! {
    static ALLOCS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts calls on this thread.
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: std::alloc::Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { std::alloc::System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: std::alloc::Layout, n: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { std::alloc::System.realloc(p, l, n) }
    }
}

/// Allocations made on this thread so far (through [`Counting`], when it is the global
/// allocator).
pub fn count() -> u64 {
    ALLOCS.with(|c| c.get())
}

/// Number of allocations `f` makes on this thread.
pub fn allocations<F: FnMut()>(mut f: F) -> u64 {
    let before = count();
    f();
    count() - before
}

/// `a − b` wrapped to `(−π, π]`, rad: the error between two angles that may differ by
/// whole turns. Unlike `(a − b).sin()`, it is `π`, not `0`, for angles half a turn apart
/// (the flip between assembly modes a geometric model can make).
pub fn angle_error(a: f64, b: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let d = (a - b).rem_euclid(TAU);
    if d > PI { d - TAU } else { d }
}

/// `rel` in the repository (e.g. `"robots/three_drones.toml"`).
pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(rel)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_error_wraps_to_the_half_open_interval() {
        use std::f64::consts::PI;
        for (a, b, e) in [
            (0.1, 0.0, 0.1),
            (PI, 0.0, PI),
            (-PI, 0.0, PI),
            (0.0, 2.0 * PI + 0.2, -0.2),
            (3.0, -3.0, 6.0 - 2.0 * PI),
        ] {
            assert!(
                (angle_error(a, b) - e).abs() < 1e-12,
                "{a} - {b}: {} vs {e}",
                angle_error(a, b)
            );
        }
        // Half a turn apart is an error of π, which sin() would report as 0.
        assert!((angle_error(1.0 + PI, 1.0).abs() - PI).abs() < 1e-12);
    }

    #[global_allocator]
    static GLOBAL: Counting = Counting;

    #[test]
    fn the_counter_counts_and_the_numbers_stay_in_range() {
        assert!(allocations(|| drop(std::hint::black_box(vec![1u8; 8]))) >= 1);
        assert_eq!(
            allocations(|| {
                std::hint::black_box(1 + 1);
            }),
            0
        );
        let mut r = Rng(7);
        let v = r.vec(1000, 2.0);
        assert!(v.iter().all(|x| (-2.0..2.0).contains(x)));
        assert!(v.iter().any(|x| *x > 1.0) && v.iter().any(|x| *x < -1.0));
        assert!(repo_path("robots/three_drones.toml").is_file());
    }
}
