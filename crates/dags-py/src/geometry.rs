//! Geometry bindings: SO(3)/SE(3) maps, Umeyama alignment, pinhole projection and depth
//! back-projection.

use dags_core::geometry::{align, camera::PinholeCamera, se3, so3};
use nalgebra::{Matrix4, Vector3, Vector6};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::errors::{shape_error, to_py};

fn vec3(name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<Vector3<f64>> {
    let v = a.as_array();
    if v.len() != 3 {
        return Err(shape_error(name, "(3,)", v.shape()));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

fn mat4(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Matrix4<f64>> {
    let m = a.as_array();
    if m.shape() != [4, 4] {
        return Err(shape_error(name, "(4, 4)", m.shape()));
    }
    Ok(Matrix4::from_fn(|r, c| m[[r, c]]))
}

fn points(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<Vector3<f64>>> {
    let m = a.as_array();
    if m.ncols() != 3 {
        return Err(shape_error(name, "(N, 3)", m.shape()));
    }
    Ok(m.rows()
        .into_iter()
        .map(|r| Vector3::new(r[0], r[1], r[2]))
        .collect())
}

type AlignmentResult<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, f64);
type CloudResult<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<i64>>);

fn to_array2<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Array2<f64> {
    Array2::from_shape_fn((R, C), |(r, c)| m[(r, c)])
}

/// Rotation matrix exp(φ) of a rotation vector φ (3,).
#[pyfunction]
fn so3_exp<'py>(
    py: Python<'py>,
    phi: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let phi = vec3("phi", &phi)?;
    Ok(to_array2(so3::exp(&phi).matrix()).into_pyarray(py))
}

/// Rotation vector log(R) of a 3×3 rotation matrix.
#[pyfunction]
fn so3_log<'py>(
    py: Python<'py>,
    rotation: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m = rotation.as_array();
    if m.shape() != [3, 3] {
        return Err(shape_error("rotation", "(3, 3)", m.shape()));
    }
    let r = nalgebra::Matrix3::from_fn(|i, j| m[[i, j]]);
    let rot = nalgebra::Rotation3::from_matrix(&r);
    let phi = so3::log(&rot);
    Ok(Array1::from_vec(phi.iter().copied().collect()).into_pyarray(py))
}

/// 4×4 transform exp(ξ) of a twist ξ = (ρ, φ) (6,), translation first.
#[pyfunction]
fn se3_exp<'py>(
    py: Python<'py>,
    xi: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let v = xi.as_array();
    if v.len() != 6 {
        return Err(shape_error("xi", "(6,)", v.shape()));
    }
    let xi = Vector6::from_iterator(v.iter().copied());
    Ok(to_array2(&se3::exp(&xi).to_homogeneous()).into_pyarray(py))
}

/// Twist log(T) (6,), translation first, of a 4×4 rigid transform.
#[pyfunction]
fn se3_log<'py>(
    py: Python<'py>,
    transform: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m = mat4("transform", &transform)?;
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    let t = m.fixed_view::<3, 1>(0, 3).into_owned();
    let pose = se3::from_rt(&nalgebra::Rotation3::from_matrix(&r).into_inner(), &t);
    Ok(Array1::from_vec(se3::log(&pose).iter().copied().collect()).into_pyarray(py))
}

/// Umeyama alignment: returns (R (3,3), t (3,), s) with dst ≈ s R src + t.
#[pyfunction]
#[pyo3(signature = (src, dst, with_scale = false))]
fn umeyama<'py>(
    py: Python<'py>,
    src: PyReadonlyArray2<'py, f64>,
    dst: PyReadonlyArray2<'py, f64>,
    with_scale: bool,
) -> PyResult<AlignmentResult<'py>> {
    let src = points("src", &src)?;
    let dst = points("dst", &dst)?;
    let sim = py
        .detach(|| align::umeyama(&src, &dst, with_scale))
        .map_err(to_py)?;
    Ok((
        to_array2(sim.rotation.matrix()).into_pyarray(py),
        Array1::from_vec(sim.translation.iter().copied().collect()).into_pyarray(py),
        sim.scale,
    ))
}

/// Projects camera-frame points (N, 3) to pixels (N, 2); points with z ≤ 0 give NaN.
#[pyfunction]
fn project_points<'py>(
    py: Python<'py>,
    points_camera: PyReadonlyArray2<'py, f64>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let pts = points("points_camera", &points_camera)?;
    let cam = PinholeCamera::new(fx, fy, cx, cy, 1, 1).map_err(to_py)?;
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
/// their flat pixel indices (N,), keeping depths in [min_depth, max_depth].
#[pyfunction]
#[pyo3(signature = (depth, fx, fy, cx, cy, min_depth = 0.0, max_depth = f32::INFINITY))]
#[allow(clippy::too_many_arguments)]
fn backproject_depth<'py>(
    py: Python<'py>,
    depth: PyReadonlyArray2<'py, f32>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    min_depth: f32,
    max_depth: f32,
) -> PyResult<CloudResult<'py>> {
    let d = depth.as_array();
    let (h, w) = (d.nrows(), d.ncols());
    let cam = PinholeCamera::new(fx, fy, cx, cy, w as u32, h as u32).map_err(to_py)?;
    let flat: Vec<f32> = d.iter().copied().collect();
    let pts = py
        .detach(|| cam.backproject_depth(&flat, min_depth, max_depth))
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
