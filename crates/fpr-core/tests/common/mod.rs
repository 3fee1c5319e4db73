//! Shared helpers of the fpr-core integration tests.
#![allow(dead_code, unsafe_code)]

use fpr_core::{Data, Model};
use std::path::PathBuf;

/// Loads `robots/<name>.toml` of the repository.
pub fn robot(name: &str) -> Model {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../robots")
        .join(format!("{name}.toml"));
    match fpr_core::parse::load(&p) {
        Ok((m, _)) => m,
        Err(e) => panic!("{e}"),
    }
}

/// Deterministic pseudo-random numbers in [-1, 1) (xorshift), no dependency.
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    pub fn vec(&mut self, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| self.next() * scale).collect()
    }
}

/// A random configuration away from representation singularities:
/// angles within ±`scale` rad, positions within ±1 m.
pub fn random_state(model: &Model, rng: &mut Rng, scale: f64) -> (Vec<f64>, Vec<f64>) {
    let q = (0..model.nq()).map(|_| rng.next() * scale).collect();
    let qd = rng.vec(model.nq(), 1.0);
    (q, qd)
}

pub fn data(model: &Model) -> Data {
    Data::new(model)
}

/// Counting global allocator of every test binary (calls on the current thread), so
/// tests can prove that a piece of code does not allocate.
#[path = "../../../../tests/support/counting_alloc.rs"]
mod counting_alloc;
#[allow(unused_imports)]
pub use counting_alloc::allocations;
