//! Shared helpers of the fpr-sim integration tests.
#![allow(dead_code)]

use fpr_core::Model;

/// The three robot files of the repository.
pub const ROBOTS: [&str; 3] = ["three_drones", "two_drones_sim", "two_drones_prototype"];

/// Loads `robots/<name>.toml` of the repository.
pub fn robot(name: &str) -> Model {
    let p = fpr_testkit::repo_path(&format!("robots/{name}.toml"));
    match fpr_core::parse::load(&p) {
        Ok((m, _)) => m,
        Err(e) => panic!("{e}"),
    }
}

pub use fpr_testkit::Rng;

/// A random state away from representation singularities: positions within ±1 m,
/// angles within ±`scale` rad, rates within ±`rate`; Bryant angles/rates of the
/// spherical drones likewise.
pub fn random_state(model: &Model, rng: &mut Rng, scale: f64, rate: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let q = (0..model.nq()).map(|_| rng.next() * scale).collect();
    let qd = rng.vec(model.nq(), rate);
    let ns = 3 * model.n_spherical();
    (q, qd, rng.vec(ns, scale), rng.vec(ns, rate))
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Hover reference configuration of each robot: 1 m up, legs bent down (three drones,
/// `q_i = −0.5`), arms in a "low" V for the two-drone robots (`q2 = 1`, `q3 = −1`).
pub fn reference_q(model: &Model) -> Vec<f64> {
    model
        .coordinates
        .iter()
        .map(|c| match c.as_str() {
            "z" => 1.0,
            "q1" | "q3" if model.n_spherical() == 3 => -0.5,
            "q2" if model.n_spherical() == 3 => -0.5,
            "q2" => 1.0,
            "q3" => -1.0,
            _ => 0.0,
        })
        .collect()
}
