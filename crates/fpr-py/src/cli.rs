//! `python -m fpr …`: the `fpr` command line ([`fpr_sim::cli::run`]), the same code and
//! options as the `fpr` binary (`fpr fly`, `fpr scenarios`, `fpr robots`).

use pyo3::prelude::*;

/// Runs the `fpr` command line with `argv` (the program name first, used in the usage
/// lines) and returns its exit code (0 success, 1 failure, 2 bad usage). Writes to the
/// process's stdout and stderr (file descriptors 1 and 2, not `sys.stdout`). The GIL is
/// released during the flight.
#[pyfunction]
#[pyo3(name = "_cli")]
pub fn cli(py: Python<'_>, argv: Vec<String>) -> i32 {
    i32::from(py.detach(move || fpr_sim::cli::run(argv)))
}
