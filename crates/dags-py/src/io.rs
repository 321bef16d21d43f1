//! PLY bindings (`dags_core::io::ply`; the Python API is `dags_slam.io`): the Gaussian map in
//! the INRIA 3DGS layout plus `motion_prob`, as the dict of float32 arrays that
//! `dags_slam.raster.render` takes, and `x y z` point clouds as (N, 3) float32 arrays. PNG
//! decoding (`dags_core::io::png`) for the sequence readers (`dags_slam.datasets.images`).
//!
//! A file that cannot be opened, read or written raises `OSError` (`FileNotFoundError`,
//! `PermissionError`); malformed content or bad arrays raise `ValueError`. Both messages start
//! with the file's path. The GIL is released while Rust reads or writes.

use std::path::PathBuf;

use dags_core::io::{self as core_io, PlyEncoding};
use dags_core::raster::Gaussians;
use dags_core::CoreError;
use numpy::ndarray::{Array1, Array2, Array3, Ix2};
use numpy::{IntoPyArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyPermissionError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{array_arg, shape_error};
use crate::raster::gaussians_from_dict;

/// `OSError` subclasses for file-system failures, `ValueError` for everything else.
fn to_py(err: CoreError) -> PyErr {
    let msg = err.to_string();
    match err {
        CoreError::Io { kind, .. } => match kind {
            std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
            std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(msg),
            _ => PyOSError::new_err(msg),
        },
        _ => PyValueError::new_err(msg),
    }
}

fn encoding_arg(encoding: &str) -> PyResult<PlyEncoding> {
    match encoding {
        "binary_little_endian" => Ok(PlyEncoding::BinaryLittleEndian),
        "binary_big_endian" => Ok(PlyEncoding::BinaryBigEndian),
        "ascii" => Ok(PlyEncoding::Ascii),
        other => Err(PyValueError::new_err(format!(
            "encoding: expected 'binary_little_endian', 'binary_big_endian' or 'ascii', got \
             {other:?}"
        ))),
    }
}

fn flat<const C: usize>(v: &[[f32; C]]) -> Vec<f32> {
    v.iter().flatten().copied().collect()
}

fn array2<const C: usize>(v: &[[f32; C]]) -> PyResult<Array2<f32>> {
    Array2::from_shape_vec((v.len(), C), flat(v)).map_err(|e| PyValueError::new_err(e.to_string()))
}

pub(crate) fn gaussians_dict(py: Python<'_>, g: Gaussians) -> PyResult<Bound<'_, PyDict>> {
    let n = g.len();
    let k = g.sh_coeffs();
    let d = PyDict::new(py);
    d.set_item("means", array2(&g.means)?.into_pyarray(py))?;
    d.set_item("log_scales", array2(&g.log_scales)?.into_pyarray(py))?;
    d.set_item("quats", array2(&g.quats)?.into_pyarray(py))?;
    d.set_item(
        "opacity_logits",
        Array1::from_vec(g.opacity_logits).into_pyarray(py),
    )?;
    let sh = Array3::from_shape_vec((n, k, 3), flat(&g.sh))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    d.set_item("sh", sh.into_pyarray(py))?;
    d.set_item(
        "motion_prob",
        Array1::from_vec(g.motion_prob).into_pyarray(py),
    )?;
    Ok(d)
}

/// Reads a Gaussian map PLY (INRIA 3DGS layout, `motion_prob` optional) into the dict of
/// float32 arrays `dags_slam.raster.render` takes.
#[pyfunction]
fn read_ply(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyDict>> {
    let g = py
        .detach(|| core_io::read_gaussians_ply(&path))
        .map_err(to_py)?;
    gaussians_dict(py, g)
}

/// Writes a dict of float32 Gaussian arrays (the `dags_slam.raster.render` layout) as an
/// INRIA 3DGS PLY with `motion_prob`.
#[pyfunction]
#[pyo3(signature = (path, gaussians, encoding = "binary_little_endian"))]
fn write_ply(
    py: Python<'_>,
    path: PathBuf,
    gaussians: &Bound<'_, PyDict>,
    encoding: &str,
) -> PyResult<()> {
    let encoding = encoding_arg(encoding)?;
    let g = gaussians_from_dict(gaussians)?;
    py.detach(|| core_io::write_gaussians_ply_as(&path, &g, encoding))
        .map_err(to_py)
}

/// Reads the `x y z` of every vertex of a PLY file as an (N, 3) float32 array.
#[pyfunction]
fn read_points_ply(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyAny>> {
    let points = py
        .detach(|| core_io::read_points_ply(&path))
        .map_err(to_py)?;
    Ok(array2(&points)?.into_pyarray(py).into_any())
}

/// Writes an (N, 3) float32 array as a PLY with `float x y z`.
#[pyfunction]
#[pyo3(signature = (path, points, encoding = "binary_little_endian"))]
fn write_points_ply(
    py: Python<'_>,
    path: PathBuf,
    points: &Bound<'_, PyAny>,
    encoding: &str,
) -> PyResult<()> {
    let encoding = encoding_arg(encoding)?;
    let arr = array_arg::<f32, Ix2>(points, "points", "(N, 3)")?;
    if arr.shape()[1] != 3 {
        return Err(shape_error("points", "(N, 3)", arr.shape()));
    }
    let pts: Vec<[f32; 3]> = arr
        .as_array()
        .rows()
        .into_iter()
        .map(|r| [r[0], r[1], r[2]])
        .collect();
    py.detach(|| core_io::write_points_ply_as(&path, &pts, encoding))
        .map_err(to_py)
}

/// Decodes the PNG at `path`: uint8 or uint16 (native order), shape (H, W) for grey and
/// (H, W, C) otherwise, channels as stored (grey + alpha, RGB, RGBA); palettes and sub-byte
/// depths expand to uint8.
#[pyfunction]
fn read_png(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyAny>> {
    let img = py.detach(|| core_io::read_png(&path)).map_err(to_py)?;
    let shape = (img.height, img.width, img.channels);
    match img.samples {
        core_io::PngSamples::U8(v) => image_array(py, shape, v),
        core_io::PngSamples::U16(v) => image_array(py, shape, v),
    }
}

/// `samples` as an (H, W) array for one channel, else (H, W, C).
fn image_array<T: numpy::Element>(
    py: Python<'_>,
    (h, w, c): (usize, usize, usize),
    samples: Vec<T>,
) -> PyResult<Bound<'_, PyAny>> {
    let shape_err = |e: numpy::ndarray::ShapeError| PyValueError::new_err(e.to_string());
    Ok(if c == 1 {
        Array2::from_shape_vec((h, w), samples)
            .map_err(shape_err)?
            .into_pyarray(py)
            .into_any()
    } else {
        Array3::from_shape_vec((h, w, c), samples)
            .map_err(shape_err)?
            .into_pyarray(py)
            .into_any()
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read_png, m)?)?;
    m.add_function(wrap_pyfunction!(read_ply, m)?)?;
    m.add_function(wrap_pyfunction!(write_ply, m)?)?;
    m.add_function(wrap_pyfunction!(read_points_ply, m)?)?;
    m.add_function(wrap_pyfunction!(write_points_ply, m)?)?;
    Ok(())
}
