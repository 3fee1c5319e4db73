//! What the controller sees of the plant.
//!
//! [`Sensing`] is chosen per scenario; every mode turns the plant's true state into a
//! [`Measurement`] in fpr-core's coordinates (the controllers' input) once per tick:
//!
//! * [`Sensing::Perfect`] — the true state;
//! * [`Sensing::Thesis`] — the thesis's simulation mode (§3.1.3): the full state measured
//!   at 1 kHz with independent uniform noise `±noise` on every coordinate (m, rad, m/s,
//!   rad/s; thesis `1e-2`).
//!
//! The experiment mode (motion capture at 250 Hz + IMUs fused by the EKF of annex B.2,
//! `fpr_core::estimation`) plugs in as another variant producing the same
//! [`Measurement`].

use crate::PlantState;
use crate::rng::Rng;

/// Sensing mode of a scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sensing {
    /// The true state.
    Perfect,
    /// Full state with uniform noise `±noise` on every coordinate (§3.1.3).
    Thesis {
        /// Half-width of the uniform noise (thesis: 1e-2).
        noise: f64,
    },
}

/// The controller's view of the state.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Measurement {
    /// Time of the measurement, s.
    pub time: f64,
    /// `q`.
    pub q: Vec<f64>,
    /// `q̇`.
    pub qd: Vec<f64>,
    /// Spherical drones' Bryant angles `η`.
    pub eta: Vec<f64>,
    /// `η̇`.
    pub eta_dot: Vec<f64>,
}

/// A sensor: a [`Sensing`] mode with its own noise generator.
#[derive(Debug, Clone)]
pub struct Sensor {
    mode: Sensing,
    rng: Rng,
    /// The last measurement.
    pub measurement: Measurement,
}

impl Sensor {
    /// A sensor in `mode` with noise seeded by `seed`.
    pub fn new(mode: Sensing, seed: u64) -> Self {
        Self {
            mode,
            rng: Rng::new(seed),
            measurement: Measurement::default(),
        }
    }

    /// The mode.
    pub fn mode(&self) -> Sensing {
        self.mode
    }

    /// Measures `truth` (no allocation after the first call).
    pub fn measure(&mut self, truth: &PlantState) -> &Measurement {
        let m = &mut self.measurement;
        m.time = truth.time;
        copy(&mut m.q, &truth.q);
        copy(&mut m.qd, &truth.qd);
        copy(&mut m.eta, &truth.eta);
        copy(&mut m.eta_dot, &truth.eta_dot);
        if let Sensing::Thesis { noise } = self.mode
            && noise > 0.0
        {
            {
                for v in m.q.iter_mut().chain(&mut m.qd).chain(&mut m.eta).chain(&mut m.eta_dot) {
                    *v += self.rng.uniform(noise);
                }
            }
        }
        &self.measurement
    }
}

fn copy(dst: &mut Vec<f64>, src: &[f64]) {
    dst.clear();
    dst.extend_from_slice(src);
}
