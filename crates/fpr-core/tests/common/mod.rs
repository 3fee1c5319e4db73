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

/// Standard normal samples (Box–Muller on the shared xorshift).
pub struct Gauss(pub Rng);
impl Gauss {
    /// One sample of N(0, 1).
    pub fn n(&mut self) -> f64 {
        let u1 = (0.5 * (self.0.next() + 1.0)).max(1e-300);
        let u2 = 0.5 * (self.0.next() + 1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
    /// A vector of three N(0, s²) samples.
    pub fn v(&mut self, s: f64) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::new(self.n(), self.n(), self.n()) * s
    }
}

/// A random configuration away from representation singularities:
/// angles within ±`scale` rad, positions within ±1 m.
pub fn random_state(model: &Model, rng: &mut Rng, scale: f64) -> (Vec<f64>, Vec<f64>) {
    let q = (0..model.nq()).map(|_| rng.next() * scale).collect();
    let qd = rng.vec(model.nq(), 1.0);
    (q, qd)
}

/// A singular configuration of three_drones (det D = 0) by bisection on q3, legs q1 = q2 = a.
pub fn three_singular(m: &Model, d: &mut Data, a: f64, mut lo: f64, mut hi: f64) -> [f64; 9] {
    let det_at = |d: &mut Data, q3: f64| {
        let q = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, a, a, q3];
        fpr_core::kinematics::forward_kinematics(m, d, &q).unwrap();
        fpr_core::singularity::platform_det_d(m, d).unwrap()
    };
    let mut f_lo = det_at(d, lo);
    assert!(f_lo * det_at(d, hi) < 0.0, "no sign change of det D in [{lo}, {hi}]");
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let f = det_at(d, mid);
        if f * f_lo > 0.0 {
            lo = mid;
            f_lo = f;
        } else {
            hi = mid;
        }
    }
    [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, a, a, 0.5 * (lo + hi)]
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
