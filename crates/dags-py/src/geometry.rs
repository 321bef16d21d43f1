//! Geometry bindings: SO(3)/SE(3) maps, Umeyama alignment, pinhole projection and depth
//! back-projection.

use dags_core::geometry::{align, camera::PinholeCamera, se3, so3, validate};
use nalgebra::{Matrix3, Matrix4, Vector3, Vector6};
use numpy::ndarray::{Array1, Array2, Ix1, Ix2};
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::errors::{array_arg, float_arg, shape_error, to_py};

/// A finite float64 vector of length `N` from argument `name`.
fn vector<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; N]> {
    let a = array_arg::<f64, Ix1>(obj, name, &format!("({N},)"))?;
    let v = a.as_array();
    if v.len() != N {
        return Err(shape_error(name, &format!("({N},)"), v.shape()));
    }
    let out: [f64; N] = std::array::from_fn(|i| v[i]);
    validate::check_finite(name, &out).map_err(to_py)?;
    Ok(out)
}

/// A float64 (R, C) matrix from argument `name`, row-major (finiteness is checked by the
/// validators it goes to).
fn matrix<const R: usize, const C: usize>(
    obj: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<nalgebra::SMatrix<f64, R, C>> {
    let a = array_arg::<f64, Ix2>(obj, name, &format!("({R}, {C})"))?;
    let m = a.as_array();
    if m.shape() != [R, C] {
        return Err(shape_error(name, &format!("({R}, {C})"), m.shape()));
    }
    Ok(nalgebra::SMatrix::<f64, R, C>::from_fn(|r, c| m[[r, c]]))
}

/// Finite (N, 3) float64 points from argument `name`.
fn points(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Vector3<f64>>> {
    let a = array_arg::<f64, Ix2>(obj, name, "(N, 3)")?;
    let m = a.as_array();
    if m.ncols() != 3 {
        return Err(shape_error(name, "(N, 3)", m.shape()));
    }
    let flat: Vec<f64> = m.iter().copied().collect();
    validate::check_finite(name, &flat).map_err(to_py)?;
    Ok(m.rows()
        .into_iter()
        .map(|r| Vector3::new(r[0], r[1], r[2]))
        .collect())
}

/// Intrinsics from four float arguments, validated (positive finite focal lengths, finite
/// principal point).
fn intrinsics(
    fx: &Bound<'_, PyAny>,
    fy: &Bound<'_, PyAny>,
    cx: &Bound<'_, PyAny>,
    cy: &Bound<'_, PyAny>,
    width: u32,
    height: u32,
) -> PyResult<PinholeCamera> {
    PinholeCamera::new(
        float_arg(fx, "fx")?,
        float_arg(fy, "fy")?,
        float_arg(cx, "cx")?,
        float_arg(cy, "cy")?,
        width,
        height,
    )
    .map_err(to_py)
}

/// `ValueError` when a computed result overflowed f64 (finite but extreme input).
fn finite_result(name: &str, values: &[f64]) -> PyResult<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name}: too large, the result overflows float64"
        )))
    }
}

type AlignmentResult<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, f64);
type CloudResult<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<i64>>);

fn to_array2<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Array2<f64> {
    Array2::from_shape_fn((R, C), |(r, c)| m[(r, c)])
}

/// Rotation matrix exp(φ) of a rotation vector φ (3,), any finite φ.
#[pyfunction]
fn so3_exp<'py>(py: Python<'py>, phi: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let phi = Vector3::from(vector::<3>(phi, "phi")?);
    Ok(to_array2(so3::exp(&phi).matrix()).into_pyarray(py))
}

/// Rotation vector log(R) (3,), ‖φ‖ ∈ [0, π], of a 3×3 rotation matrix (validated: finite,
/// orthonormal and det +1 within `ROTATION_TOLERANCE`).
#[pyfunction]
fn so3_log<'py>(
    py: Python<'py>,
    rotation: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m: Matrix3<f64> = matrix::<3, 3>(rotation, "rotation")?;
    let rot = validate::rotation_from_matrix("rotation", &m).map_err(to_py)?;
    let phi = so3::log(&rot);
    Ok(Array1::from_vec(phi.iter().copied().collect()).into_pyarray(py))
}

/// 4×4 transform exp(ξ) of a twist ξ = (ρ, φ) (6,), translation first.
#[pyfunction]
fn se3_exp<'py>(py: Python<'py>, xi: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let xi = Vector6::from(vector::<6>(xi, "xi")?);
    let m = se3::exp(&xi).to_homogeneous();
    finite_result("xi", m.as_slice())?;
    Ok(to_array2(&m).into_pyarray(py))
}

/// Twist log(T) (6,), translation first, of a 4×4 rigid transform (validated like
/// `so3_log`, last row [0, 0, 0, 1]).
#[pyfunction]
fn se3_log<'py>(
    py: Python<'py>,
    transform: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m: Matrix4<f64> = matrix::<4, 4>(transform, "transform")?;
    let pose = validate::pose_from_matrix("transform", &m).map_err(to_py)?;
    let xi = se3::log(&pose);
    finite_result("transform", xi.as_slice())?;
    Ok(Array1::from_vec(xi.iter().copied().collect()).into_pyarray(py))
}

/// Umeyama alignment: returns (R (3,3), t (3,), s) with dst ≈ s R src + t.
#[pyfunction]
#[pyo3(signature = (src, dst, with_scale = false))]
fn umeyama<'py>(
    py: Python<'py>,
    src: &Bound<'py, PyAny>,
    dst: &Bound<'py, PyAny>,
    with_scale: bool,
) -> PyResult<AlignmentResult<'py>> {
    let src = points(src, "src")?;
    let dst = points(dst, "dst")?;
    let sim = py
        .detach(|| align::umeyama(&src, &dst, with_scale))
        .map_err(to_py)?;
    Ok((
        to_array2(sim.rotation.matrix()).into_pyarray(py),
        Array1::from_vec(sim.translation.iter().copied().collect()).into_pyarray(py),
        sim.scale,
    ))
}

/// Projects camera-frame points (N, 3) to pixels (N, 2); points behind the camera (z ≤ 0) or
/// whose pixel position overflows float64 give NaN rows.
#[pyfunction]
fn project_points<'py>(
    py: Python<'py>,
    points_camera: &Bound<'py, PyAny>,
    fx: &Bound<'py, PyAny>,
    fy: &Bound<'py, PyAny>,
    cx: &Bound<'py, PyAny>,
    cy: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let pts = points(points_camera, "points_camera")?;
    let cam = intrinsics(fx, fy, cx, cy, 1, 1)?;
    let mut out = Array2::from_elem((pts.len(), 2), f64::NAN);
    for (i, p) in pts.iter().enumerate() {
        if let Some(uv) = cam.project(p) {
            out[[i, 0]] = uv.x;
            out[[i, 1]] = uv.y;
        }
    }
    Ok(out.into_pyarray(py))
}

/// Back-projects a depth image (H, W) float32 metres to camera-frame points (N, 3) float32 and
/// their flat pixel indices (N,), keeping depths in [min_depth, max_depth] (0 or NaN = missing).
#[pyfunction]
#[pyo3(signature = (depth, fx, fy, cx, cy, min_depth = 0.0, max_depth = f64::INFINITY))]
#[allow(clippy::too_many_arguments)]
fn backproject_depth<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    fx: &Bound<'py, PyAny>,
    fy: &Bound<'py, PyAny>,
    cx: &Bound<'py, PyAny>,
    cy: &Bound<'py, PyAny>,
    min_depth: f64,
    max_depth: f64,
) -> PyResult<CloudResult<'py>> {
    let depth = array_arg::<f32, Ix2>(depth, "depth", "(H, W)")?;
    let d = depth.as_array();
    let (h, w) = (d.nrows(), d.ncols());
    let size = |n: usize, what: &str| {
        u32::try_from(n).ok().filter(|&v| v > 0).ok_or_else(|| {
            shape_error(
                "depth",
                &format!("(H, W) with {what} in 1..=2^32-1"),
                d.shape(),
            )
        })
    };
    let (w32, h32) = (size(w, "W")?, size(h, "H")?);
    let cam = intrinsics(fx, fy, cx, cy, w32, h32)?;
    let flat: Vec<f32> = d.iter().copied().collect();
    let (lo, hi) = (min_depth as f32, max_depth as f32);
    let pts = py
        .detach(|| cam.backproject_depth(&flat, lo, hi))
        .map_err(to_py)?;
    let mut xyz = Array2::zeros((pts.len(), 3));
    let mut idx = Array1::zeros(pts.len());
    for (i, (pix, p)) in pts.iter().enumerate() {
        idx[i] = *pix as i64;
        for c in 0..3 {
            xyz[[i, c]] = p[c];
        }
    }
    Ok((xyz.into_pyarray(py), idx.into_pyarray(py)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(so3_exp, m)?)?;
    m.add_function(wrap_pyfunction!(so3_log, m)?)?;
    m.add_function(wrap_pyfunction!(se3_exp, m)?)?;
    m.add_function(wrap_pyfunction!(se3_log, m)?)?;
    m.add_function(wrap_pyfunction!(umeyama, m)?)?;
    m.add_function(wrap_pyfunction!(project_points, m)?)?;
    m.add_function(wrap_pyfunction!(backproject_depth, m)?)?;
    Ok(())
}
