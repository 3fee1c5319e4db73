//! Python bindings of fpr, module `fpr._fpr` (the pure-Python package `fpr` re-exports it).
//!
//! Layout, meant to grow with the stack (controllers and the simulator get modules of
//! their own next to [`robot`]):
//! * [`errors`] — the exception hierarchy rooted at `fpr.FprError`;
//! * [`convert`] — array-like arguments in, numpy `float64` arrays out (C order);
//! * [`eval`] — evaluation loops in plain Rust (run with the GIL released for batches);
//! * [`results`] — frozen result classes (`Kinematics`, `Dynamics`, `FullModel`, …);
//! * [`robot`] — `fpr.Robot` and `fpr.Drone`;
//! * [`params`] — keyword overrides of a robot file's `[controller]` table;
//! * [`record`] — named signals recorded per sample (controller status, runs);
//! * [`controller`] — `fpr.Controller` (chapter-2 cascade, two-drone controller);
//! * [`plant`] — `fpr.Plant`, `fpr.PlantBatch` (fpr-sim's plant stepped from Python);
//! * [`sim`] — `fpr.simulate` and `fpr.Run` (fpr-sim's closed loop, GIL released);
//! * [`campaign`] — `fpr.CampaignRunner` (fpr-sim's Monte Carlo campaign one run at a time, for `fpr.campaign`);
//! * [`cli`] — `python -m fpr`: the `fpr` command line of fpr-sim, the same code;
//! * [`mcap_read`] — `fpr.read_mcap` and `fpr.McapLog`;
//! * [`messages`] — the shared-memory messages of `fpr_msg::messages` (re-exported as `fpr_daemon::messages`) seen from Rust
//!   (layouts, wire values, byte codec) for `fpr.messages` to be checked against;
//! * [`daemon`] — `fpr.daemon.Client`, a pilot of `fpr-daemon` over iceoryx2.
//!
//! Every fallible path returns a Python exception; nothing here panics on user input.

use pyo3::prelude::*;

pub mod campaign;
pub mod cli;
pub mod controller;
pub mod convert;
pub mod daemon;
pub mod errors;
pub mod eval;
pub mod identify;
pub mod mcap_read;
pub mod messages;
pub mod params;
pub mod plant;
pub mod record;
pub mod results;
pub mod robot;
pub mod sim;
pub mod wrench;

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
    m.add_class::<controller::Controller>()?;
    m.add_class::<controller::Status>()?;
    m.add_class::<sim::Run>()?;
    m.add_class::<campaign::CampaignRunner>()?;
    m.add_class::<wrench::WrenchObserver>()?;
    m.add_class::<plant::Plant>()?;
    m.add_class::<plant::PlantBatch>()?;
    m.add_class::<mcap_read::McapLog>()?;
    m.add_class::<identify::Identification>()?;
    m.add_function(wrap_pyfunction!(identify::identify, m)?)?;
    m.add_class::<identify::WholeIdentification>()?;
    m.add_function(wrap_pyfunction!(identify::identify_whole, m)?)?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(cli::cli, m)?)?;
    m.add_function(wrap_pyfunction!(mcap_read::read_mcap, m)?)?;
    m.add_class::<daemon::DaemonClient>()?;
    m.add_function(wrap_pyfunction!(daemon::cleanup, m)?)?;
    m.add_function(wrap_pyfunction!(messages::message_layouts, m)?)?;
    m.add_function(wrap_pyfunction!(messages::message_constants, m)?)?;
    m.add_function(wrap_pyfunction!(messages::message_decode, m)?)?;
    m.add_function(wrap_pyfunction!(messages::message_encode, m)?)?;
    Ok(())
}
