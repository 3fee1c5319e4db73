//! Arrays in and out: shape checks of array-like arguments, and row-major (C order)
//! output buffers that become numpy `float64` arrays without a copy.

use crate::errors::{Error, Len, Result};
use numpy::nalgebra::{Dim, Matrix, RawStorage};
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// An array-like argument (numpy array of any dtype castable to float64, or a sequence).
pub(crate) type ArrayArg<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

/// The values of `arr` in C order after checking its shape against `expected`
/// (`Len::Any` matches any length). Returns the shape too.
pub(crate) fn values(arr: &ArrayArg<'_>, argument: &str, expected: &[Len]) -> Result<(Vec<usize>, Vec<f64>)> {
    let shape = arr.shape().to_vec();
    let ok = shape.len() == expected.len()
        && shape.iter().zip(expected).all(|(&g, e)| match e {
            Len::Any => true,
            Len::Is(n) => g == *n,
        });
    if !ok {
        return Err(Error::dimension(argument, expected.to_vec(), &shape));
    }
    let view = arr.as_array();
    let data = match view.as_slice() {
        Some(s) => s.to_vec(),
        None => view.iter().copied().collect(),
    };
    Ok((shape, data))
}

/// A vector argument of length `n`.
pub(crate) fn vector(arr: &ArrayArg<'_>, argument: &str, n: usize) -> Result<Vec<f64>> {
    Ok(values(arr, argument, &[Len::Is(n)])?.1)
}

/// An optional vector argument of length `n` (zeros when absent).
pub(crate) fn vector_or_zeros(arr: Option<&ArrayArg<'_>>, argument: &str, n: usize) -> Result<Vec<f64>> {
    match arr {
        Some(a) => vector(a, argument, n),
        None => Ok(vec![0.0; n]),
    }
}

/// A batch argument of shape `(N, n)`; returns `(N, values)`. When `rows` is given the
/// batch size must match it.
pub(crate) fn batch(arr: &ArrayArg<'_>, argument: &str, n: usize, rows: Option<usize>) -> Result<(usize, Vec<f64>)> {
    let first = rows.map_or(Len::Any, Len::Is);
    let (shape, data) = values(arr, argument, &[first, Len::Is(n)])?;
    Ok((shape[0], data))
}

/// An optional batch argument (zeros of shape `(rows, n)` when absent).
pub(crate) fn batch_or_zeros(arr: Option<&ArrayArg<'_>>, argument: &str, n: usize, rows: usize) -> Result<Vec<f64>> {
    match arr {
        Some(a) => Ok(batch(a, argument, n, Some(rows))?.1),
        None => Ok(vec![0.0; rows * n]),
    }
}

/// A row-major output buffer for one result field, filled one sample at a time.
#[derive(Debug, Clone)]
pub(crate) struct Buf {
    shape: Vec<usize>,
    data: Vec<f64>,
}

impl Buf {
    /// Buffer for `samples` results of shape `item` (no leading axis when `samples` is `None`).
    pub(crate) fn new(samples: Option<usize>, item: &[usize]) -> Self {
        let mut shape = Vec::with_capacity(item.len() + 1);
        shape.extend(samples);
        shape.extend_from_slice(item);
        let len = shape.iter().product();
        Self {
            shape,
            data: Vec::with_capacity(len),
        }
    }

    /// Appends one value.
    #[inline]
    pub(crate) fn push(&mut self, x: f64) {
        self.data.push(x);
    }

    /// Appends values.
    #[inline]
    pub(crate) fn extend(&mut self, xs: &[f64]) {
        self.data.extend_from_slice(xs);
    }

    /// Keeps the first `n` samples (the leading axis becomes `n`).
    pub(crate) fn truncate_samples(&mut self, n: usize) {
        if !self.shape.is_empty() {
            let item: usize = self.shape[1..].iter().product();
            self.shape[0] = n;
            self.data.truncate(n * item);
        }
    }

    /// Appends `n` NaNs (a value that is not defined for this sample).
    pub(crate) fn nan(&mut self, n: usize) {
        self.data.extend(std::iter::repeat_n(f64::NAN, n));
    }

    /// Appends a (column-major) nalgebra matrix in row-major order.
    pub(crate) fn matrix<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(&mut self, m: &Matrix<f64, R, C, S>) {
        for r in 0..m.nrows() {
            for c in 0..m.ncols() {
                self.data.push(m[(r, c)]);
            }
        }
    }

    /// The numpy array (moves the buffer; no copy); a Python float for a scalar
    /// (empty shape).
    pub(crate) fn into_py(self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        if self.shape.is_empty() && self.data.len() == 1 {
            return Ok(pyo3::types::PyFloat::new(py, self.data[0]).into_any().unbind());
        }
        let expected: usize = self.shape.iter().product();
        if self.data.len() != expected {
            return Err(pyo3::exceptions::PyRuntimeError::new_err(format!(
                "internal error: output buffer of shape {:?} holds {} values",
                self.shape,
                self.data.len()
            )));
        }
        let a = ArrayD::from_shape_vec(IxDyn(&self.shape), self.data)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("internal error: {e}")))?;
        Ok(a.into_pyarray(py).into_any().unbind())
    }
}

/// A nalgebra matrix as a new 2-D numpy array.
pub(crate) fn matrix_to_py<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
    py: Python<'_>,
    m: &Matrix<f64, R, C, S>,
) -> PyResult<Py<PyAny>> {
    let mut b = Buf::new(None, &[m.nrows(), m.ncols()]);
    b.matrix(m);
    b.into_py(py)
}

/// A slice as a new 1-D numpy array.
pub(crate) fn slice_to_py(py: Python<'_>, v: &[f64]) -> PyResult<Py<PyAny>> {
    let mut b = Buf::new(None, &[v.len()]);
    b.extend(v);
    b.into_py(py)
}
