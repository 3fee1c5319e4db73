//! Result objects: frozen classes whose attributes are numpy `float64` arrays.
//!
//! A single call (`robot.dynamics(q, qd)`) gives arrays of the documented shapes and
//! Python floats for scalars; a batched call (`robot.dynamics_batch(Q, QD)`) gives the same
//! class with one leading axis of length `N` on every field (scalars become `(N,)` arrays).

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

macro_rules! result_class {
    ($(#[$meta:meta])* $name:ident { $( $(#[$fmeta:meta])* $field:ident ),* $(,)? }) => {
        $(#[$meta])*
        #[pyclass(frozen, module = "fpr._fpr")]
        pub struct $name {
            $( $(#[$fmeta])* #[pyo3(get)] pub(crate) $field: Py<PyAny>, )*
        }

        #[pymethods]
        impl $name {
            /// Names of the fields, in order.
            #[classattr]
            fn fields(py: Python<'_>) -> PyResult<Py<PyTuple>> {
                Ok(PyTuple::new(py, [$(stringify!($field)),*])?.unbind())
            }

            /// The fields as a `dict` (name → array or value).
            fn as_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let d = PyDict::new(py);
                $( d.set_item(stringify!($field), self.$field.bind(py))?; )*
                Ok(d)
            }

            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                let mut parts: Vec<String> = Vec::new();
                $( parts.push(format!("{}={}", stringify!($field), describe(self.$field.bind(py))?)); )*
                Ok(format!("{}({})", stringify!($name), parts.join(", ")))
            }
        }
    };
}

/// `shape=(3, 3)` for arrays, `repr` for anything else.
fn describe(v: &Bound<'_, PyAny>) -> PyResult<String> {
    match v.getattr("shape") {
        Ok(s) => Ok(format!("<array {}>", s.repr()?)),
        Err(_) => Ok(v.repr()?.to_string()),
    }
}

result_class! {
    /// Kinematics of the robot at `q` (and `qd`), world frame `F_o`, SI units.
    ///
    /// Shapes use `n_b` = number of bodies (``Robot.body_names``), `n` = number of drones.
    Kinematics {
        /// Origin of every body frame (DHKK frame), `(n_b, 3)`, m.
        positions,
        /// `⁰R_k` of every body, `(n_b, 3, 3)`; columns are the body axes in `F_o`.
        rotations,
        /// Centre of mass of every body, `(n_b, 3)`, m (the frame origin for massless bodies).
        com_positions,
        /// Joint point `O_i` of every drone (where its force acts on the passive structure), `(n, 3)`, m.
        joint_points,
        /// `J_i` (E2.3): Jacobian of the twist `[v(O_i); ω]` of the body carrying `O_i`, `(n, 6, n_q)`.
        joint_jacobians,
        /// Rotation of each rigid drone's rotor frame `F_d`, `(n, 3, 3)` (NaN for spherical drones,
        /// whose attitude is not a function of `q`).
        rotor_rotations,
        /// Origin `D` (rotor-cross centre) of each rigid drone's rotor frame, `(n, 3)`, m (NaN for spherical drones).
        rotor_origins,
        /// Linear velocity of every body-frame origin, `(n_b, 3)`, m/s (None without `qd`).
        velocities,
        /// Angular velocity of every body, `(n_b, 3)`, rad/s (None without `qd`).
        angular_velocities,
        /// `J̇_i q̇` of every joint point: `[a(O_i); ω̇]` with `q̈ = 0`, no gravity, `(n, 6)` (None without `qd`).
        jdot_qdot,
    }
}

result_class! {
    /// Decoupled model (E2.17, E2.22, E2.25) on the passive coordinates `q_p`:
    /// `M_t q̈_p + c_t = J_pᵀ R_r f_z` and `M_a q̈_a + c_a = m` for the spherical drones.
    ///
    /// Shapes use `n_p` passive coordinates, `n` drones, `n_f = n × len(force_axes)`
    /// force rows and `n_s` spherical drones.
    Dynamics {
        /// `M_t` (E2.17), `(n_p, n_p)`, SI (kg, kg·m, kg·m²): passive structure with the drone masses at `O_i`.
        m_t,
        /// `c_t` (E2.17), `(n_p,)`: gravity, centrifugal and Coriolis terms (N or N·m).
        c_t,
        /// `J_p` (E2.17): force-axis rows of the `J_{v,i}` on `q_p`, `(n_f, n_p)`.
        j_p,
        /// `R_r` (E2.25): force-axis components of each drone's thrust axis, `(n_f, n)`.
        r_r,
        /// `R_i` of each drone, `(n, 3, 3)` (Bryant angles `η` for spherical drones, rotor frame for rigid ones).
        drone_rotations,
        /// `M_p` (E2.10): passive structure alone, `(n_p, n_p)`.
        m_p,
        /// `c_p` (E2.10): passive structure alone, `(n_p,)`.
        c_p,
        /// `M_a` (E2.22) = blockdiag(`I_i T_i`) of the spherical drones, `(3 n_s, 3 n_s)` (not symmetric).
        m_a,
        /// `c_a` (E2.22), `(3 n_s,)`, N·m (drone frames).
        c_a,
    }
}

result_class! {
    /// Full-system model (E3.38–E3.48) with the drones as bodies of the tree:
    /// `M q̈ + c = J_vᵀ f + J_ωᵀ m`, `q̇_a = Ψ q̇`, `A_m = Ψ M⁻¹ J_ωᵀ`.
    ///
    /// `J` rows are the twists `[v(D_i); ω_i]` of each rotor frame `F_d`, expressed in `F_d`,
    /// 6 per drone; `n_a` = number of attitude coordinates.
    FullModel {
        /// `M` (E3.40), `(n_q, n_q)`, symmetric positive definite.
        m,
        /// `c` (E3.40), `(n_q,)`: gravity, centrifugal and Coriolis terms.
        c,
        /// `J` (E3.24): rotor-frame twist Jacobian, `(6 n, n_q)`.
        j,
        /// `J_v`: the linear rows of `J`, `(3 n, n_q)`.
        j_v,
        /// `J_ω`: the angular rows of `J`, `(3 n, n_q)`.
        j_w,
        /// `A_m = Ψ M⁻¹ J_ωᵀ` (E3.45), `(n_a, 3 n)`.
        a_m,
        /// `Ψ` (E3.44), `(n_a, n_q)` (constant; repeated per sample in batches).
        psi,
    }
}

result_class! {
    /// Singularity measures at `q` (§3.1.2, E3.8–E3.9; singular values of `J_p`).
    Singularity {
        /// `det D` of the three-legged platform (m; unit plane normals), None for other robots,
        /// NaN at a configuration where a plane is undefined.
        det_d,
        /// Singular values of `J_p`, descending, `(n_p,)`.
        jp_singular_values,
        /// Condition number `σ_max / σ_min` of `J_p` (inf at rank loss).
        jp_condition,
        /// Right singular vector of the smallest singular value, `(n_p,)`: the direction
        /// `q̇_{p,s}` that the drone forces cannot act on at a singularity.
        jp_kernel,
    }
}

result_class! {
    /// Solution of the two-drone direct geometric model (E3.18–E3.22).
    GeometricSolution {
        /// Configuration in the robot's coordinate order, `(n_q,)` (the pivot angle `q4`
        /// included when the robot has it).
        q,
        /// `q` in the thesis's order `[y, x, z, ψ, θ, φ, q_2, q_3, φ_1]`, `(9,)`.
        q_thesis,
        /// Extra-pivot angle `q_4` of drone 2, rad (≈ 0 for robots without the pivot).
        pivot,
    }
}
