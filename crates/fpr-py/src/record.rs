//! Named signals recorded sample by sample, returned as a `dict` of numpy arrays
//! (controller status, simulation runs). Floats are `float64`, flags `bool`; a single
//! sample (no leading axis) gives Python floats and bools for scalars.

use crate::convert::Buf;
use numpy::IntoPyArray;
use numpy::ndarray::{ArrayD, IxDyn};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};

enum Field {
    Float(Buf),
    Flag { shape: Vec<usize>, data: Vec<bool> },
}

/// Signals of many samples (or one), in insertion order.
pub(crate) struct Record {
    samples: Option<usize>,
    fields: Vec<(&'static str, Field)>,
    /// Index of the next field within the current sample.
    k: usize,
}

impl Record {
    /// A record for `samples` samples (`None`: one sample, no leading axis).
    pub(crate) fn new(samples: Option<usize>) -> Self {
        Self {
            samples,
            fields: Vec::new(),
            k: 0,
        }
    }

    /// Starts the next sample (fields must be put in the same order every sample).
    pub(crate) fn begin(&mut self) {
        self.k = 0;
    }

    /// Appends the values of float field `name` of item shape `shape`.
    pub(crate) fn put(&mut self, name: &'static str, shape: &[usize], values: &[f64]) {
        if self.k == self.fields.len() {
            self.fields.push((name, Field::Float(Buf::new(self.samples, shape))));
        }
        if let Field::Float(b) = &mut self.fields[self.k].1 {
            b.extend(values);
        }
        self.k += 1;
    }

    /// Appends a scalar float.
    pub(crate) fn scalar(&mut self, name: &'static str, v: f64) {
        self.put(name, &[], &[v]);
    }

    /// Appends the values of boolean field `name` of item shape `shape`.
    pub(crate) fn flags(&mut self, name: &'static str, shape: &[usize], values: &[bool]) {
        if self.k == self.fields.len() {
            let mut s: Vec<usize> = self.samples.into_iter().collect();
            s.extend_from_slice(shape);
            self.fields.push((
                name,
                Field::Flag {
                    shape: s,
                    data: Vec::new(),
                },
            ));
        }
        if let Field::Flag { data, .. } = &mut self.fields[self.k].1 {
            data.extend_from_slice(values);
        }
        self.k += 1;
    }

    /// Appends a scalar flag.
    pub(crate) fn flag(&mut self, name: &'static str, v: bool) {
        self.flags(name, &[], &[v]);
    }

    /// Keeps the first `n` samples.
    pub(crate) fn truncate_samples(&mut self, n: usize) {
        self.samples = Some(n);
        for (_, f) in &mut self.fields {
            match f {
                Field::Float(b) => b.truncate_samples(n),
                Field::Flag { shape, data } => {
                    let item: usize = shape[1..].iter().product();
                    shape[0] = n;
                    data.truncate(n * item);
                }
            }
        }
    }

    /// The record as a `dict` (name → array, float or bool).
    pub(crate) fn into_dict(self, py: Python<'_>) -> PyResult<Py<PyDict>> {
        let d = PyDict::new(py);
        for (name, f) in self.fields {
            match f {
                Field::Float(b) => d.set_item(name, b.into_py(py)?)?,
                Field::Flag { shape, data } => {
                    if shape.is_empty() && data.len() == 1 {
                        d.set_item(name, PyBool::new(py, data[0]))?;
                    } else {
                        let a = ArrayD::from_shape_vec(IxDyn(&shape), data).map_err(|e| {
                            pyo3::exceptions::PyRuntimeError::new_err(format!("internal error: {name}: {e}"))
                        })?;
                        let arr = a.into_pyarray(py);
                        d.set_item(name, arr)?;
                    }
                }
            }
        }
        Ok(d.unbind())
    }
}
