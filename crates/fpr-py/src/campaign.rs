//! `fpr.CampaignRunner`: fpr-sim's Monte Carlo campaign ([`fpr_sim::campaign`]) one
//! indexed run at a time, for `fpr.campaign` (the Python driver: workers, Parquet, resume)
//! — the same code, seeds, draws and rows as `fpr campaign`.

use crate::errors::Error;
use fpr_sim::campaign::{Campaign, CampaignError, CampaignOptions, Cell, run_seed};
use fpr_sim::dispersion::{Dispersion, DispersionError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use std::sync::Arc;

fn dispersion_err(e: DispersionError) -> Error {
    let value = match &e {
        DispersionError::Syntax { text }
        | DispersionError::UnknownParameter { text, .. }
        | DispersionError::Qualifier { text, .. }
        | DispersionError::UnknownDistribution { text, .. }
        | DispersionError::Arguments { text, .. }
        | DispersionError::Number { text, .. }
        | DispersionError::NegativeStd { text, .. }
        | DispersionError::Bounds { text, .. }
        | DispersionError::EmptyWindow { text, .. } => Some(text.clone()),
        DispersionError::Duplicate { name } => Some(name.clone()),
    };
    Error::Parameter {
        message: e.to_string(),
        field: "dispersions".into(),
        value,
    }
}

fn campaign_err(e: CampaignError) -> Error {
    let message = e.to_string();
    match e {
        CampaignError::Scenario(s) => Error::Scenario {
            message,
            file: Some(s.file),
        },
        CampaignError::Robot(l) => Error::Load(l),
        CampaignError::UnknownDrone { dispersion, .. }
        | CampaignError::UnknownCoordinate { dispersion, .. }
        | CampaignError::NotApplicable { dispersion, .. }
        | CampaignError::NonPositive { dispersion, .. } => Error::Parameter {
            message,
            field: "dispersions".into(),
            value: Some(dispersion),
        },
        CampaignError::Draw { draws, .. } => Error::Parameter {
            message,
            field: "dispersions".into(),
            value: Some(draws),
        },
        CampaignError::Setup { error, .. } => Error::Scenario {
            message,
            file: error.file().map(str::to_owned),
        },
        _ => Error::Value(message),
    }
}

/// A validated campaign (every run's draws checked, the first flight set up) that flies
/// one run per :meth:`run` call, the GIL released. Pickles (by its arguments), so a
/// process pool or Ray can ship it to workers.
#[pyclass(module = "fpr", frozen)]
pub struct CampaignRunner {
    inner: Arc<Campaign>,
    scenario: String,
    dispersions: Vec<String>,
    duration: Option<f64>,
}

#[pymethods]
impl CampaignRunner {
    #[new]
    #[pyo3(signature = (scenario, runs, dispersions = Vec::new(), seed = 1, duration = None))]
    fn new(
        py: Python<'_>,
        scenario: std::path::PathBuf,
        runs: u64,
        dispersions: Vec<String>,
        seed: u64,
        duration: Option<f64>,
    ) -> PyResult<Self> {
        if let Some(d) = duration
            && !(d.is_finite() && d > 0.0)
        {
            return Err(
                Error::parameter("duration", Some(d.to_string()), "expected a positive number of seconds").into(),
            );
        }
        let ds = Dispersion::parse_all(&dispersions).map_err(dispersion_err)?;
        let name = scenario.display().to_string();
        let options = CampaignOptions {
            scenario: name.clone(),
            runs,
            dispersions: ds,
            seed,
            duration,
        };
        let c = py.detach(move || Campaign::new(options)).map_err(campaign_err)?;
        Ok(Self {
            inner: Arc::new(c),
            scenario: name,
            dispersions,
            duration,
        })
    }

    /// The scenario as given.
    #[getter]
    fn scenario(&self) -> String {
        self.scenario.clone()
    }

    /// The scenario's name.
    #[getter]
    fn scenario_name(&self) -> String {
        self.inner.scenario_name().to_owned()
    }

    /// Number of runs.
    #[getter]
    fn runs(&self) -> u64 {
        self.inner.options.runs
    }

    /// Campaign seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.options.seed
    }

    /// The dispersions, ``NAME=DIST``.
    #[getter]
    fn dispersions(&self) -> Vec<String> {
        self.dispersions.clone()
    }

    /// Flight duration of every run, s (``None``: the scenario's).
    #[getter]
    fn duration(&self) -> Option<f64> {
        self.duration
    }

    /// The table's columns (those of ``fpr campaign``'s CSV).
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.inner.columns()
    }

    /// The seed of run ``index`` (its noise seed and the seed of its draws).
    fn run_seed(&self, index: u64) -> u64 {
        run_seed(self.inner.options.seed, index)
    }

    /// The draws of run ``index``, in the order of :attr:`dispersions`.
    fn draws(&self, index: u64) -> Vec<f64> {
        let seed = run_seed(self.inner.options.seed, index);
        self.inner.options.dispersions.iter().map(|d| d.draw(seed)).collect()
    }

    /// Flies run ``index`` (GIL released) and returns its row, in the order of
    /// :attr:`columns` (ints, the version string, bools, floats, ``None`` for no value).
    fn run<'py>(&self, py: Python<'py>, index: u64) -> PyResult<Bound<'py, PyTuple>> {
        if index >= self.inner.options.runs {
            return Err(Error::Value(format!(
                "run {index}: the campaign has {} runs",
                self.inner.options.runs
            ))
            .into());
        }
        let c = Arc::clone(&self.inner);
        let row = py.detach(move || c.run(index)).map_err(campaign_err)?;
        let cells: Vec<Bound<'py, PyAny>> = row
            .cells()
            .into_iter()
            .map(|c| {
                Ok(match c {
                    Cell::Int(v) => v.into_pyobject(py)?.into_any(),
                    Cell::Text(v) => v.into_pyobject(py)?.into_any(),
                    Cell::Bool(v) => v.into_pyobject(py)?.to_owned().into_any(),
                    Cell::Float(v) => v.into_pyobject(py)?.into_any(),
                    Cell::Missing => py.None().into_bound(py),
                })
            })
            .collect::<PyResult<_>>()?;
        PyTuple::new(py, cells)
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let s = slf.get();
        let args = (
            s.scenario.clone(),
            s.inner.options.runs,
            s.dispersions.clone(),
            s.inner.options.seed,
            s.duration,
        )
            .into_pyobject(py)?;
        Ok((slf.get_type().into_any(), args))
    }

    fn __repr__(&self) -> String {
        format!(
            "CampaignRunner(scenario={:?}, runs={}, dispersions={:?}, seed={}, duration={:?})",
            self.scenario, self.inner.options.runs, self.dispersions, self.inner.options.seed, self.duration
        )
    }
}
