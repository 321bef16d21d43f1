//! Conversion of engine errors into Python exceptions.

use dags_core::CoreError;
use pyo3::exceptions::PyValueError;
use pyo3::PyErr;

/// Maps a [`CoreError`] to `ValueError` carrying the engine's message.
pub fn to_py(err: CoreError) -> PyErr {
    PyValueError::new_err(err.to_string())
}

/// A `ValueError` for a wrongly shaped argument.
pub fn shape_error(name: &str, expected: &str, got: &[usize]) -> PyErr {
    PyValueError::new_err(format!("{name}: expected shape {expected}, got {got:?}"))
}
