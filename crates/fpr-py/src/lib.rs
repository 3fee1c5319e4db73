//! Python bindings of fpr, module `fpr._fpr` (the pure-Python package `fpr` re-exports it).
//!
//! Layout, meant to grow with the stack (controllers and the simulator get modules of
//! their own next to [`robot`]):
//! * [`errors`] — the exception hierarchy rooted at `fpr.FprError`;
//! * [`convert`] — array-like arguments in, numpy `float64` arrays out (C order);
//! * [`eval`] — evaluation loops in plain Rust (run with the GIL released for batches);
//! * [`results`] — frozen result classes (`Kinematics`, `Dynamics`, `FullModel`, …);
//! * [`robot`] — `fpr.Robot` and `fpr.Drone`.
//!
//! Every fallible path returns a Python exception; nothing here panics on user input.

use pyo3::prelude::*;

pub mod convert;
pub mod errors;
pub mod eval;
pub mod results;
pub mod robot;

/// The `fpr._fpr` extension module.
#[pymodule]
fn _fpr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    m.add_class::<robot::Robot>()?;
    m.add_class::<robot::Drone>()?;
    m.add_class::<results::Kinematics>()?;
    m.add_class::<results::Dynamics>()?;
    m.add_class::<results::FullModel>()?;
    m.add_class::<results::Singularity>()?;
    m.add_class::<results::GeometricSolution>()?;
    Ok(())
}
