//! Rotor actuators and aerodynamics applied around the [`Plant`](crate::Plant):
//!
//! * **motor model** per rotor: the command is clamped to the rotor's speed limits
//!   (robot file), optionally quantised to the motor controller's command levels
//!   (`command_levels` equally spaced speeds from `speed_min` to `speed_max`, rounded
//!   to the nearest: the AscTec Pelican's low-level processor takes one byte per motor,
//!   0..200, `rpm = 1075 + 37.625 · cmd`, i.e. 201 levels from 112.6 to 900.6 rad/s,
//!   3.94 rad/s apart — AscTec HL SDK `sdk.h`, `WO_DIRECT_INDIVIDUAL_MOTOR_CONTROL`,
//!   "range: 0..200 = 0..100 %", and AscTec's list of predefined variables), held in a
//!   transport delay of `delay` seconds (whole ticks), then
//!   passed through a first-order lag `τ ω̇ = ω_c − ω` (exact discretisation at each
//!   tick). The prototype showed about 50 ms between command and effect (§4.3):
//!   e.g. `delay = 0.02`, `tau = 0.03`.
//! * **thrust-coefficient drift** (battery): the true `k_t` of drone `i` is
//!   `k_t,i (1 + r_i t)`, `r_i` a rate per second of flight (thesis §4.3: `k_t`
//!   decreases with the battery, drone 1 faster — it carries the computer; the rates
//!   are ours), `t` held at the flight's end after it.
//! * **aerodynamic drag** `f_a = −A v` in each drone frame (E3.15): `A = diag(A_x, A_y,
//!   A_z)` in `F_i`, `v` the velocity of the drone's centre of mass.

use crate::Plant;
use nalgebra::{Matrix3, Vector3};

/// Options of the actuator and aerodynamic models (all off by default).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ActuatorOptions {
    /// Time constant of the rotor speed lag, s (0: none).
    pub tau: f64,
    /// Transport delay between command and rotor, s (0: none).
    pub delay: f64,
    /// Rate of change of each drone's thrust coefficient, relative, per second of flight
    /// (e.g. −1.5e-3: −8 % in 54 s, as a battery drains); empty: none; one value: all
    /// drones.
    pub kt_drift_rate: Vec<f64>,
    /// Initial true thrust coefficient over the model's, per drone (empty: 1).
    pub kt_scale: Vec<f64>,
    /// Drag coefficients `[A_x, A_y, A_z]` in the drone frame, kg/s (zeros: none).
    pub drag: [f64; 3],
    /// Number of command levels of the motor controllers, equally spaced over each
    /// rotor's `[speed_min, speed_max]` (0: continuous commands; the Pelican: 201).
    pub command_levels: u32,
}

#[derive(Debug, Clone)]
struct Motor {
    /// Ring buffer of delayed commands.
    queue: Vec<f64>,
    head: usize,
    speed: f64,
}

/// State of the actuators of every rotor of a robot.
#[derive(Debug, Clone)]
pub struct Actuators {
    options: ActuatorOptions,
    motors: Vec<[Motor; 4]>,
    limits: Vec<(f64, f64)>,
    alpha: f64,
    duration: f64,
    /// Rotor speeds applied at the last tick, rad/s.
    pub speeds: Vec<[f64; 4]>,
    /// Thrust scale of each drone at the last tick.
    pub thrust_scale: Vec<f64>,
    /// Drag force on each drone at the last tick (world), N.
    pub drag_force: Vec<Vector3<f64>>,
}

impl Actuators {
    /// Actuators of `plant`'s robot at tick `dt`, rotors initially at `speeds`, for a
    /// flight of `duration` seconds (the drift stops at its end).
    pub fn new(plant: &Plant, options: ActuatorOptions, dt: f64, duration: f64, speeds: &[[f64; 4]]) -> Self {
        let model = plant.model();
        let n = model.n_drones();
        let steps = (options.delay / dt).round().max(0.0) as usize;
        let motors = (0..n)
            .map(|i| {
                core::array::from_fn(|j| Motor {
                    queue: vec![speeds[i][j]; steps],
                    head: 0,
                    speed: speeds[i][j],
                })
            })
            .collect();
        let alpha = if options.tau > 0.0 {
            1.0 - (-dt / options.tau).exp()
        } else {
            1.0
        };
        let limits = model
            .drones
            .iter()
            .map(|d| (d.rotors.params.speed_min, d.rotors.params.speed_max))
            .collect();
        Self {
            options,
            motors,
            limits,
            alpha,
            duration: duration.max(1e-9),
            speeds: speeds.to_vec(),
            thrust_scale: vec![1.0; n],
            drag_force: vec![Vector3::zeros(); n],
        }
    }

    fn per_drone(v: &[f64], i: usize, default: f64) -> f64 {
        match v.len() {
            0 => default,
            1 => v[0],
            _ => v.get(i).copied().unwrap_or(default),
        }
    }

    /// Applies the commands `commands[i]` (rad/s) at time `t`: motor dynamics, thrust
    /// drift and drag forces are set on the plant for its next step.
    pub fn apply(&mut self, plant: &mut Plant, t: f64, commands: &[[f64; 4]]) {
        for i in 0..self.motors.len() {
            let (lo, hi) = self.limits[i];
            for j in 0..4 {
                let m = &mut self.motors[i][j];
                let mut c = commands[i][j].clamp(lo, hi);
                if self.options.command_levels >= 2 {
                    let step = (hi - lo) / f64::from(self.options.command_levels - 1);
                    c = lo + ((c - lo) / step).round() * step;
                }
                let delayed = if m.queue.is_empty() {
                    c
                } else {
                    let out = m.queue[m.head];
                    m.queue[m.head] = c;
                    m.head = (m.head + 1) % m.queue.len();
                    out
                };
                m.speed += self.alpha * (delayed - m.speed);
                self.speeds[i][j] = m.speed;
            }
            plant.set_rotor_speeds(i, self.speeds[i]);
            let s0 = Self::per_drone(&self.options.kt_scale, i, 1.0);
            let rate = Self::per_drone(&self.options.kt_drift_rate, i, 0.0);
            let s = s0 * (1.0 + rate * t.clamp(0.0, self.duration));
            self.thrust_scale[i] = s;
            plant.set_thrust_scale(i, s);
            let a = self.options.drag;
            if a != [0.0; 3] {
                let r: Matrix3<f64> = plant.rotor_frame(i).rotation.to_rotation_matrix().into_inner();
                let (v, _) = plant.drone_twist(i);
                let f = -(r * Matrix3::from_diagonal(&Vector3::from(a)) * r.transpose() * v);
                self.drag_force[i] = f;
                plant.set_drone_external_wrench(i, f, Vector3::zeros());
            }
        }
    }
}
