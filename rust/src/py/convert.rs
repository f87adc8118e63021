//! NumPy input checking and output building shared by every binding.
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyMemoryError, PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyComplex, PyFloat};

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

/// A real number argument. Plain `f64` extraction goes through `__float__`,
/// which for NumPy complex scalars drops the imaginary part with only a
/// warning; here any complex value is a TypeError.
#[derive(Debug, Clone, Copy)]
pub struct Real(pub f64);

impl<'a, 'py> FromPyObject<'a, 'py> for Real {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(f) = obj.cast::<PyFloat>() {
            return Ok(Real(f.value()));
        }
        let complex = obj.is_instance_of::<PyComplex>()
            || obj
                .getattr("dtype")
                .and_then(|d| d.getattr("kind")?.extract::<String>())
                .is_ok_and(|k| k == "c");
        if complex {
            return Err(PyTypeError::new_err(format!(
                "expected a real number, got the complex value {}",
                obj.repr()?
            )));
        }
        obj.extract::<f64>().map(Real)
    }
}

/// A vector of `n` copies of `value`, or a MemoryError: an abort is what
/// `vec!` does when the allocation fails. Sizes are capped before this.
pub fn filled<T: Clone>(n: usize, value: T) -> PyResult<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| {
        PyMemoryError::new_err(format!(
            "cannot allocate {n} x {} bytes for the output",
            std::mem::size_of::<T>()
        ))
    })?;
    v.resize(n, value);
    Ok(v)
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
