//! Conversion of engine errors into Python exceptions, and the shared argument extraction
//! helpers every binding uses so that a bad argument is reported by name.
//!
//! PyO3 reports a failed conversion with the converter's own words ("type mismatch:
//! from=float64, to=uint8", a bare `OverflowError` for −1 into an unsigned int) and at most a
//! note naming the argument; these helpers take the argument as a Python object instead and
//! raise `TypeError` (wrong type or dtype) or `ValueError` (wrong shape or range) whose message
//! starts with the argument's name and says what was expected.

use dags_core::CoreError;
use numpy::ndarray::Dimension;
use numpy::{Element, PyArrayDescrMethods, PyReadonlyArray, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyInt};
use pyo3::PyErr;

/// Maps a [`CoreError`] to `ValueError` carrying the engine's message.
pub fn to_py(err: CoreError) -> PyErr {
    PyValueError::new_err(err.to_string())
}

/// A `ValueError` for a wrongly shaped argument.
pub fn shape_error(name: &str, expected: &str, got: &[usize]) -> PyErr {
    PyValueError::new_err(format!("{name}: expected shape {expected}, got {got:?}"))
}

/// The Python type name of `obj`, for messages.
fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// Argument `name` as a read-only numpy array of element `T` and dimensionality `D`.
/// `shape` describes the expected shape for the message, e.g. `"(H, W, 3)"`.
///
/// Wrong dtype or not an array: `TypeError` "`name`: expected a uint8 numpy array of shape
/// (H, W, 3), got float64 array of shape [2, 2, 3]". Right dtype, wrong number of dimensions:
/// `ValueError` "`name`: expected shape (H, W, 3), got [2, 2]".
pub fn array_arg<'py, T: Element, D: Dimension>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    shape: &str,
) -> PyResult<PyReadonlyArray<'py, T, D>> {
    if let Ok(a) = obj.extract::<PyReadonlyArray<'py, T, D>>() {
        return Ok(a);
    }
    let py = obj.py();
    let want = numpy::dtype::<T>(py).to_string();
    match obj.cast::<PyUntypedArray>() {
        Ok(arr) => {
            let got = arr.dtype();
            if got.is_equiv_to(&numpy::dtype::<T>(py)) {
                Err(shape_error(name, shape, arr.shape()))
            } else {
                Err(PyTypeError::new_err(format!(
                    "{name}: expected a {want} numpy array of shape {shape}, got {got} array of \
                     shape {:?} (convert with np.asarray({name}, dtype=np.{want}))",
                    arr.shape()
                )))
            }
        }
        Err(_) => Err(PyTypeError::new_err(format!(
            "{name}: expected a {want} numpy array of shape {shape}, got {}",
            type_name(obj)
        ))),
    }
}

/// An optional array argument (`None` passes through); see [`array_arg`].
pub fn optional_array_arg<'py, T: Element, D: Dimension>(
    obj: Option<&Bound<'py, PyAny>>,
    name: &str,
    shape: &str,
) -> PyResult<Option<PyReadonlyArray<'py, T, D>>> {
    match obj {
        None => Ok(None),
        Some(o) if o.is_none() => Ok(None),
        Some(o) => array_arg(o, name, shape).map(Some),
    }
}

/// Argument `name` as an integer in `[min, max]` (sizes, counts, indices, seeds).
///
/// Not an integer (a float, a string, a bool): `TypeError` naming the argument; an integer out
/// of range (negative sizes, beyond the engine's type): `ValueError` naming the argument and the
/// valid range, never a bare `OverflowError`.
pub fn int_arg(obj: &Bound<'_, PyAny>, name: &str, min: i128, max: i128) -> PyResult<i128> {
    if obj.cast::<PyBool>().is_ok() || obj.cast::<PyInt>().is_err() {
        // numpy integer scalars are not `int` subclasses but index like one.
        let is_numpy_int = obj
            .getattr("dtype")
            .and_then(|d| d.getattr("kind"))
            .and_then(|k| k.extract::<String>())
            .is_ok_and(|k| k == "i" || k == "u");
        if !is_numpy_int {
            return Err(PyTypeError::new_err(format!(
                "{name}: expected an integer, got {}",
                type_name(obj)
            )));
        }
    }
    let out_of_range = || {
        PyValueError::new_err(format!(
            "{name}: must be an integer in [{min}, {max}], got {obj}"
        ))
    };
    let value: i128 = obj.extract().map_err(|_| out_of_range())?;
    if value < min || value > max {
        return Err(out_of_range());
    }
    Ok(value)
}

/// [`int_arg`] into `usize` with a lower bound (`min = 1` for sizes that must be positive).
pub fn usize_arg(obj: &Bound<'_, PyAny>, name: &str, min: usize) -> PyResult<usize> {
    let v = int_arg(obj, name, min as i128, usize::MAX as i128)?;
    usize::try_from(v).map_err(|_| PyValueError::new_err(format!("{name}: {v} is out of range")))
}

/// [`int_arg`] into `u32` with a lower bound.
pub fn u32_arg(obj: &Bound<'_, PyAny>, name: &str, min: u32) -> PyResult<u32> {
    let v = int_arg(obj, name, i128::from(min), i128::from(u32::MAX))?;
    u32::try_from(v).map_err(|_| PyValueError::new_err(format!("{name}: {v} is out of range")))
}

/// [`int_arg`] into `u64`.
pub fn u64_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<u64> {
    let v = int_arg(obj, name, 0, i128::from(u64::MAX))?;
    u64::try_from(v).map_err(|_| PyValueError::new_err(format!("{name}: {v} is out of range")))
}

/// Argument `name` as a float (ints accepted); `TypeError` naming it otherwise. Range checks
/// are the engine's.
pub fn float_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if obj.cast::<PyBool>().is_ok() {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected a number, got bool"
        )));
    }
    obj.extract::<f64>().map_err(|_| {
        PyTypeError::new_err(format!("{name}: expected a number, got {}", type_name(obj)))
    })
}

/// `ValueError` unless `value` lies in [0, 1] (a probability, a normalised score), checked in
/// f64 before any narrowing to f32 (which could round 1 + 1e-12 into range).
pub fn unit_interval_arg(name: &str, value: f64) -> PyResult<f64> {
    if (0.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(PyValueError::new_err(format!(
            "invalid {name}: must lie in [0, 1], got {value}"
        )))
    }
}
