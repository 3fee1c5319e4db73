//! Python bindings of fpr, module `fpr._fpr`.
//!
//! Placeholder: the numpy-based API arrives with its own issue.

use pyo3::prelude::*;

/// The `fpr._fpr` extension module.
#[pymodule]
fn _fpr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
