//! Rasteriser bindings: `raster_render` / `raster_render_backward` over dicts of numpy arrays
//! (SPEC, Rasteriser; the Python API is `dags_slam.raster.render / render_backward`).
//!
//! One rasteriser per backend choice is kept for the process (a GPU backend's device and
//! buffers are expensive to create); calls hold it under a mutex with the GIL released.

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

use dags_core::geometry::{camera::PinholeCamera, validate};
use dags_core::raster::{
    create_rasterizer, BackendChoice, Gaussians, OutputGrads, ParamGrads, Rasterizer, RenderCamera,
    RenderOptions, RenderOutput,
};
use dags_core::CoreError;
use nalgebra::Matrix4;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::to_py;

type Cache = Mutex<HashMap<BackendChoice, Box<dyn Rasterizer>>>;

fn cache() -> &'static Cache {
    static CACHE: OnceLock<Cache> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

/// Runs `f` with the process-wide rasteriser of `choice`, creating it on first use.
fn with_rasterizer<R>(
    choice: BackendChoice,
    f: impl FnOnce(&mut dyn Rasterizer) -> Result<R, CoreError>,
) -> Result<R, CoreError> {
    let mut map = cache()
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let r = match map.entry(choice) {
        std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
        std::collections::hash_map::Entry::Vacant(e) => e.insert(create_rasterizer(choice)?),
    };
    f(r.as_mut())
}

fn value_error(msg: String) -> PyErr {
    PyValueError::new_err(msg)
}

/// A float32 array under `key` of `dict` (named `dict_name` in messages), `None` if absent.
fn get_array<'py>(
    dict: &Bound<'py, PyDict>,
    dict_name: &str,
    key: &str,
) -> PyResult<Option<PyReadonlyArrayDyn<'py, f32>>> {
    match dict.get_item(key)? {
        None => Ok(None),
        Some(obj) => obj
            .extract::<PyReadonlyArrayDyn<'py, f32>>()
            .map(Some)
            .map_err(|_| {
                value_error(format!(
                    "{dict_name}['{key}']: expected a float32 numpy array, got {}",
                    obj.get_type()
                        .name()
                        .map(|n| n.to_string())
                        .unwrap_or_else(|_| "?".into())
                ))
            }),
    }
}

fn require<'py>(
    dict: &Bound<'py, PyDict>,
    dict_name: &str,
    key: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, f32>> {
    get_array(dict, dict_name, key)?
        .ok_or_else(|| value_error(format!("{dict_name}: missing key '{key}'")))
}

fn check_shape(name: &str, got: &[usize], expected: &[Option<usize>], text: &str) -> PyResult<()> {
    let ok = got.len() == expected.len()
        && got
            .iter()
            .zip(expected)
            .all(|(g, e)| e.is_none_or(|e| *g == e));
    if ok {
        Ok(())
    } else {
        Err(value_error(format!(
            "{name}: expected shape {text}, got {got:?}"
        )))
    }
}

fn rows<const C: usize>(a: &PyReadonlyArrayDyn<'_, f32>) -> Vec<[f32; C]> {
    let v = a.as_array();
    let flat: Vec<f32> = v.iter().copied().collect();
    flat.chunks_exact(C)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect()
}

pub(crate) fn gaussians_from_dict(d: &Bound<'_, PyDict>) -> PyResult<Gaussians> {
    for key in d.keys() {
        let k: String = key.extract()?;
        if ![
            "means",
            "log_scales",
            "quats",
            "opacity_logits",
            "sh",
            "motion_prob",
        ]
        .contains(&k.as_str())
        {
            return Err(value_error(format!("gaussians: unknown key '{k}'")));
        }
    }
    let means = require(d, "gaussians", "means")?;
    let n = means.shape().first().copied().unwrap_or(0);
    check_shape(
        "gaussians['means']",
        means.shape(),
        &[None, Some(3)],
        "(N, 3)",
    )?;
    let log_scales = require(d, "gaussians", "log_scales")?;
    check_shape(
        "gaussians['log_scales']",
        log_scales.shape(),
        &[Some(n), Some(3)],
        "(N, 3)",
    )?;
    let quats = require(d, "gaussians", "quats")?;
    check_shape(
        "gaussians['quats']",
        quats.shape(),
        &[Some(n), Some(4)],
        "(N, 4)",
    )?;
    let opacity = require(d, "gaussians", "opacity_logits")?;
    check_shape(
        "gaussians['opacity_logits']",
        opacity.shape(),
        &[Some(n)],
        "(N,)",
    )?;
    let sh = require(d, "gaussians", "sh")?;
    check_shape(
        "gaussians['sh']",
        sh.shape(),
        &[Some(n), None, Some(3)],
        "(N, K, 3)",
    )?;
    let motion_prob = match get_array(d, "gaussians", "motion_prob")? {
        Some(m) => {
            check_shape("gaussians['motion_prob']", m.shape(), &[Some(n)], "(N,)")?;
            m.as_array().iter().copied().collect()
        }
        None => vec![0.0; n],
    };
    let g = Gaussians {
        means: rows::<3>(&means),
        log_scales: rows::<3>(&log_scales),
        quats: rows::<4>(&quats),
        opacity_logits: opacity.as_array().iter().copied().collect(),
        sh: rows::<3>(&sh),
        motion_prob,
    };
    if n > 0 && g.sh_degree().is_err() {
        return Err(value_error(format!(
            "gaussians['sh']: K = {} is not (degree + 1)^2 for a degree 0..3 (1, 4, 9 or 16)",
            sh.shape()[1]
        )));
    }
    Ok(g)
}

pub(crate) fn camera_from_dict(d: &Bound<'_, PyDict>) -> PyResult<RenderCamera> {
    let num = |key: &str| -> PyResult<f64> {
        d.get_item(key)?
            .ok_or_else(|| value_error(format!("camera: missing key '{key}'")))?
            .extract::<f64>()
            .map_err(|_| value_error(format!("camera['{key}']: expected a number")))
    };
    let size = |key: &str| -> PyResult<u32> {
        let v = num(key)?;
        if v.fract() != 0.0 || !(1.0..=65536.0).contains(&v) {
            return Err(value_error(format!(
                "camera['{key}']: expected a positive integer, got {v}"
            )));
        }
        Ok(v as u32)
    };
    let k = PinholeCamera::new(
        num("fx")?,
        num("fy")?,
        num("cx")?,
        num("cy")?,
        size("width")?,
        size("height")?,
    )
    .map_err(to_py)?;
    let obj = d
        .get_item("world_from_camera")?
        .ok_or_else(|| value_error("camera: missing key 'world_from_camera'".into()))?;
    let m: PyReadonlyArrayDyn<'_, f64> = obj.extract().map_err(|_| {
        value_error("camera['world_from_camera']: expected a float64 (4, 4) numpy array".into())
    })?;
    check_shape(
        "camera['world_from_camera']",
        m.shape(),
        &[Some(4), Some(4)],
        "(4, 4)",
    )?;
    let a = m.as_array();
    let matrix = Matrix4::from_fn(|r, c| a[[r, c]]);
    let world_from_camera =
        validate::pose_from_matrix("camera['world_from_camera']", &matrix).map_err(to_py)?;
    Ok(RenderCamera::from_world_from_camera(k, &world_from_camera))
}

fn grads_from_dict(d: &Bound<'_, PyDict>, width: usize, height: usize) -> PyResult<OutputGrads> {
    for key in d.keys() {
        let k: String = key.extract()?;
        if !["color", "depth", "alpha"].contains(&k.as_str()) {
            return Err(value_error(format!(
                "grads: unknown key '{k}' (expected color, depth, alpha; static_weight has no \
                 gradient)"
            )));
        }
    }
    let mut out = OutputGrads::default();
    if let Some(c) = get_array(d, "grads", "color")? {
        check_shape(
            "grads['color']",
            c.shape(),
            &[Some(height), Some(width), Some(3)],
            "(H, W, 3)",
        )?;
        out.color = rows::<3>(&c);
    }
    for (key, dst) in [("depth", &mut out.depth), ("alpha", &mut out.alpha)] {
        if let Some(a) = get_array(d, "grads", key)? {
            check_shape(
                &format!("grads['{key}']"),
                a.shape(),
                &[Some(height), Some(width)],
                "(H, W)",
            )?;
            *dst = a.as_array().iter().copied().collect();
        }
    }
    Ok(out)
}

fn image<'py>(py: Python<'py>, v: Vec<f32>, h: usize, w: usize) -> PyResult<Bound<'py, PyAny>> {
    let a = Array2::from_shape_vec((h, w), v).map_err(|e| value_error(e.to_string()))?;
    Ok(a.into_pyarray(py).into_any())
}

fn flat3<const C: usize>(v: &[[f32; C]]) -> Vec<f32> {
    v.iter().flatten().copied().collect()
}

fn output_dict<'py>(py: Python<'py>, out: RenderOutput) -> PyResult<Bound<'py, PyDict>> {
    let (h, w) = (out.height as usize, out.width as usize);
    let d = PyDict::new(py);
    let color = Array3::from_shape_vec((h, w, 3), flat3(&out.color))
        .map_err(|e| value_error(e.to_string()))?;
    d.set_item("color", color.into_pyarray(py))?;
    d.set_item("depth", image(py, out.depth, h, w)?)?;
    d.set_item("alpha", image(py, out.alpha, h, w)?)?;
    d.set_item("static_weight", image(py, out.static_weight, h, w)?)?;
    d.set_item(
        "gaussian_weight",
        Array1::from_vec(out.gaussian_weight).into_pyarray(py),
    )?;
    Ok(d)
}

fn grads_dict<'py>(py: Python<'py>, g: ParamGrads, k: usize) -> PyResult<Bound<'py, PyDict>> {
    let n = g.means.len();
    let d = PyDict::new(py);
    let arr2 = |v: Vec<f32>, c: usize| {
        Array2::from_shape_vec((n, c), v).map_err(|e| value_error(e.to_string()))
    };
    d.set_item("means", arr2(flat3(&g.means), 3)?.into_pyarray(py))?;
    d.set_item(
        "log_scales",
        arr2(flat3(&g.log_scales), 3)?.into_pyarray(py),
    )?;
    d.set_item("quats", arr2(flat3(&g.quats), 4)?.into_pyarray(py))?;
    d.set_item(
        "opacity_logits",
        Array1::from_vec(g.opacity_logits).into_pyarray(py),
    )?;
    let sh =
        Array3::from_shape_vec((n, k, 3), flat3(&g.sh)).map_err(|e| value_error(e.to_string()))?;
    d.set_item("sh", sh.into_pyarray(py))?;
    d.set_item("motion_prob", Array1::<f32>::zeros(n).into_pyarray(py))?;
    d.set_item("means2d", arr2(flat3(&g.means2d), 2)?.into_pyarray(py))?;
    d.set_item("pose", Array1::from_vec(g.pose.to_vec()).into_pyarray(py))?;
    Ok(d)
}

/// Renders `gaussians` (dict of float32 arrays) from `camera` (dict); see `dags_slam.raster`.
#[pyfunction]
#[pyo3(signature = (gaussians, camera, backend = "auto"))]
fn raster_render<'py>(
    py: Python<'py>,
    gaussians: &Bound<'py, PyDict>,
    camera: &Bound<'py, PyDict>,
    backend: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let choice: BackendChoice = backend.parse().map_err(to_py)?;
    let g = gaussians_from_dict(gaussians)?;
    let cam = camera_from_dict(camera)?;
    let out = py
        .detach(|| with_rasterizer(choice, |r| r.forward(&g, &cam, &RenderOptions::default())))
        .map_err(to_py)?;
    output_dict(py, out)
}

/// Gradients of a loss given its gradients `grads` with respect to the render outputs.
#[pyfunction]
#[pyo3(signature = (gaussians, camera, grads, backend = "auto"))]
fn raster_render_backward<'py>(
    py: Python<'py>,
    gaussians: &Bound<'py, PyDict>,
    camera: &Bound<'py, PyDict>,
    grads: &Bound<'py, PyDict>,
    backend: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let choice: BackendChoice = backend.parse().map_err(to_py)?;
    let g = gaussians_from_dict(gaussians)?;
    let cam = camera_from_dict(camera)?;
    let dl = grads_from_dict(grads, cam.width() as usize, cam.height() as usize)?;
    let k = g.sh_coeffs();
    let opts = RenderOptions::default();
    let out = py
        .detach(|| {
            with_rasterizer(choice, |r| {
                r.forward(&g, &cam, &opts)?;
                r.backward(&g, &cam, &opts, &dl)
            })
        })
        .map_err(to_py)?;
    grads_dict(py, out, k)
}

/// Name of the backend `backend` resolves to ("cpu" or "wgpu"), creating it if needed.
#[pyfunction]
#[pyo3(signature = (backend = "auto"))]
fn raster_backend_name(py: Python<'_>, backend: &str) -> PyResult<String> {
    let choice: BackendChoice = backend.parse().map_err(to_py)?;
    py.detach(|| with_rasterizer(choice, |r| Ok(r.name().to_string())))
        .map_err(to_py)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // Makes "wgpu" and "auto" find the wgpu compute backend (dags-raster-wgpu).
    dags_raster_wgpu::register();
    m.add_function(wrap_pyfunction!(raster_render, m)?)?;
    m.add_function(wrap_pyfunction!(raster_render_backward, m)?)?;
    m.add_function(wrap_pyfunction!(raster_backend_name, m)?)?;
    Ok(())
}
