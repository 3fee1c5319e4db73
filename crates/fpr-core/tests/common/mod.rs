//! Shared helpers of the fpr-core integration tests.
#![allow(dead_code)]

use fpr_core::{Data, Model};

/// Loads `robots/<name>.toml` of the repository.
pub fn robot(name: &str) -> Model {
    let p = fpr_testkit::repo_path(&format!("robots/{name}.toml"));
    match fpr_core::parse::load(&p) {
        Ok((m, _)) => m,
        Err(e) => panic!("{e}"),
    }
}

pub use fpr_testkit::Rng;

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
#[global_allocator]
static GLOBAL: fpr_testkit::Counting = fpr_testkit::Counting;
#[allow(unused_imports)]
pub use fpr_testkit::allocations;
