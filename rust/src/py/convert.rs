//! NumPy input checking and output building shared by every binding.
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError};
use pyo3::prelude::*;

use super::ShadowmapError;
use crate::error::Error;

pub fn err(e: Error) -> PyErr {
    ShadowmapError::new_err(e.to_string())
}

pub fn value_err(msg: impl Into<String>) -> PyErr {
    ShadowmapError::new_err(msg.into())
}

/// Runs `f` with the GIL released and turns a panic into an exception, so
/// that no Rust panic crosses into Python.
pub fn detached<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> PyResult<T> {
    py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)))
        .map_err(|_| {
            PyRuntimeError::new_err("internal error in shadowmap core (a bug: please report it)")
        })
}

/// A float64, C-contiguous copy-free view of any real array-like, with its shape.
pub struct F64Array<'py> {
    pub array: Bound<'py, PyArrayDyn<f64>>,
    pub shape: Vec<usize>,
}

impl<'py> F64Array<'py> {
    pub fn slice(&self) -> PyResult<&[f64]> {
        // Safe: the array is C-contiguous (made so below) and only read while borrowed here.
        unsafe { self.array.as_slice() }
            .map_err(|e| value_err(format!("array not contiguous: {e}")))
    }
}

/// Converts `obj` (`name` in messages) to float64; rejects non-real dtypes
/// and NaN/inf with a message that names the argument and position.
pub fn f64_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<F64Array<'py>> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let arr = np
        .getattr("asarray")?
        .call1((obj,))
        .map_err(|e| PyTypeError::new_err(format!("{name}: cannot be read as an array: {e}")))?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u") {
        let dt = arr.getattr("dtype")?.str()?.to_string();
        return Err(PyTypeError::new_err(format!(
            "{name}: expected a real-valued numeric array, got dtype {dt}"
        )));
    }
    let arr = np.getattr("ascontiguousarray")?.call1((arr, "float64"))?;
    let array = arr.cast_into::<PyArrayDyn<f64>>()?;
    let shape = array.shape().to_vec();
    let out = F64Array { array, shape };
    if let Some(i) = out.slice()?.iter().position(|v| !v.is_finite()) {
        let idx = unravel(i, &out.shape);
        return Err(value_err(format!(
            "{name} contains NaN or inf at index {idx:?}"
        )));
    }
    Ok(out)
}

/// Multi-index of flat position `i` in a C-ordered array of `shape`.
pub fn unravel(mut i: usize, shape: &[usize]) -> Vec<usize> {
    let mut idx = vec![0; shape.len()];
    for (k, &n) in shape.iter().enumerate().rev() {
        if n > 0 {
            idx[k] = i % n;
            i /= n;
        }
    }
    idx
}

/// Splits an array of shape (..., n) or (n,) into rows: (batch dims, rows).
pub fn rows_of(shape: &[usize], n: usize, name: &str, what: &str) -> PyResult<(Vec<usize>, usize)> {
    match shape.split_last() {
        Some((&last, lead)) if last == n && lead.len() <= 1 => {
            Ok((lead.to_vec(), lead.iter().product()))
        }
        _ => Err(value_err(format!(
            "{name}: expected shape ({n},) or (N, {n}) ({what}), got {shape:?}"
        ))),
    }
}

/// Wraps a Vec as a NumPy array of `shape` without copying.
pub fn to_numpy<'py, T: numpy::Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let arr = ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| value_err(e.to_string()))?;
    Ok(arr.into_pyarray(py))
}
