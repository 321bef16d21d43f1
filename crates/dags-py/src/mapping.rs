//! Mapping bindings: the mapping back-end's configuration (`MappingConfig`,
//! `configs/mapping.yaml`) and the per-keyframe report as a dict. The back-end itself runs
//! inside `Tracker` (given a `mapping_config`), on the tracker's map.

use dags_core::mapping::losses::{
    edge_loss, motion_regulariser, photometric_and_depth, pixel_weights, EdgeSamples, FrameTargets,
};
use dags_core::mapping::{EdgeDepthReference, EdgeNormalisation, MappingConfig, StaticWeighting};
use dags_core::pipeline::MappingReport;
use dags_core::raster::{CpuRasterizer, OutputGrads, RenderOptions};
use numpy::ndarray::{Ix2, Ix3};
use numpy::PyUntypedArrayMethods;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::config_tree;
use crate::errors::{array_arg, optional_array_arg, shape_error, to_py};
use crate::raster::{camera_from_dict, gaussians_from_dict};

/// Mapping back-end configuration (`configs/mapping.yaml`): loss weights, Adam learning rates,
/// window, iterations and resolution, densification, backend. YAML in and out, dotted-path
/// get/set (validated).
#[pyclass(name = "MappingConfig", module = "dags_slam._core", from_py_object)]
#[derive(Clone)]
pub struct PyMappingConfig {
    pub inner: MappingConfig,
}

#[pymethods]
impl PyMappingConfig {
    /// The defaults (identical to `configs/mapping.yaml`).
    #[new]
    fn new() -> Self {
        Self {
            inner: MappingConfig::default(),
        }
    }

    /// Reads and validates a YAML file (errors name the file and the field).
    #[staticmethod]
    fn from_yaml(path: std::path::PathBuf) -> PyResult<Self> {
        Ok(Self {
            inner: MappingConfig::from_yaml_file(&path).map_err(to_py)?,
        })
    }

    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_yaml_str(text: &str, origin: &str) -> PyResult<Self> {
        Ok(Self {
            inner: MappingConfig::from_yaml_str(text, origin).map_err(to_py)?,
        })
    }

    fn to_yaml(&self) -> PyResult<String> {
        self.inner.to_yaml_string().map_err(to_py)
    }

    /// The value at a dotted path, e.g. `"iterations"` or `"loss.weighting"`.
    fn get(&self, py: Python<'_>, key: &str) -> PyResult<Py<PyAny>> {
        config_tree::get_path(py, &self.inner, "mapping config", key)
    }

    /// Sets the value at a dotted path; the result is validated.
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner = config_tree::set_path(
            &self.inner,
            "mapping config",
            key,
            value,
            None,
            |c: &MappingConfig| c.validate().map_err(to_py),
        )?;
        Ok(())
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!("MappingConfig({:?})", self.inner)
    }
}

/// A keyframe's mapping report as a dict (keys documented in `_core.pyi`).
pub fn report_dict<'py>(py: Python<'py>, r: &MappingReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("keyframe", r.keyframe)?;
    d.set_item("iterations", r.iterations)?;
    d.set_item("window", r.window.clone())?;
    d.set_item("loss_pho", r.loss.pho)?;
    d.set_item("loss_depth", r.loss.depth)?;
    d.set_item("loss_mp", r.loss.mp)?;
    d.set_item("loss_edge", r.loss.edge)?;
    d.set_item("loss_total", r.loss.total)?;
    d.set_item("edge_samples", r.loss.edge_samples)?;
    d.set_item("carved", r.carved)?;
    d.set_item("gaussians", r.gaussians)?;
    d.set_item("max_pose_update_m", r.max_pose_update_m)?;
    d.set_item("ms", r.ms)?;
    d.set_item("ms_per_iteration", r.ms_per_iteration)?;
    if let Some(dr) = &r.densify {
        let x = PyDict::new(py);
        x.set_item("pruned", dr.pruned)?;
        x.set_item("cloned", dr.cloned)?;
        x.set_item("split", dr.split)?;
        x.set_item("relocated", dr.relocated)?;
        d.set_item("densify", x)?;
    }
    Ok(d)
}

fn parse_enum<T: serde::de::DeserializeOwned>(what: &str, text: &str) -> PyResult<T> {
    serde_norway::from_str(text)
        .map_err(|_| PyValueError::new_err(format!("{what}: unknown value {text:?}")))
}

/// The mapping loss L_G of one view (SPEC, Mapping), as the back-end computes it: renders
/// `gaussians` at `camera` (CPU, default options) against `target_rgb` (H, W, 3) float32 in
/// [0, 1] and `target_depth` (H, W) float32 metres (0 = missing). L_MP needs
/// `previous_means` (N, 3); L_edge needs keyframe i's `edge_gray` (H, W) uint8,
/// `edge_depth` (H, W) float32 and `camera_j_from_i` (4, 4); `edge_normalisation` is
/// `pixels` (the back-end's default) or `samples`. Returns the terms, `total`
/// (with `lambdas` = λ1..λ4) and the sample counts.
#[pyfunction]
#[pyo3(signature = (gaussians, camera, target_rgb, target_depth, weighting = "mp",
    instance_mask = None, previous_means = None, edge_gray = None, edge_depth = None,
    camera_j_from_i = None, edge_reference = "transferred", edge_normalisation = "pixels", lambdas = (0.9, 0.1, 500.0, 300.0),
    huber_delta = 0.02, canny = (50.0, 150.0), depth_min_alpha = 0.5))]
#[allow(clippy::too_many_arguments)]
fn mapping_loss<'py>(
    py: Python<'py>,
    gaussians: &Bound<'py, PyDict>,
    camera: &Bound<'py, PyDict>,
    target_rgb: &Bound<'py, PyAny>,
    target_depth: &Bound<'py, PyAny>,
    weighting: &str,
    instance_mask: Option<&Bound<'py, PyAny>>,
    previous_means: Option<&Bound<'py, PyAny>>,
    edge_gray: Option<&Bound<'py, PyAny>>,
    edge_depth: Option<&Bound<'py, PyAny>>,
    camera_j_from_i: Option<&Bound<'py, PyAny>>,
    edge_reference: &str,
    edge_normalisation: &str,
    lambdas: (f64, f64, f64, f64),
    huber_delta: f64,
    canny: (f64, f64),
    depth_min_alpha: f64,
) -> PyResult<Bound<'py, PyDict>> {
    if !(0.0..=1.0).contains(&depth_min_alpha) {
        return Err(PyValueError::new_err(format!(
            "depth_min_alpha: must be in [0, 1], got {depth_min_alpha}"
        )));
    }
    if !(huber_delta.is_finite() && huber_delta > 0.0) {
        return Err(PyValueError::new_err(format!(
            "huber_delta: must be a positive finite number, got {huber_delta}"
        )));
    }
    let (l1, l2, l3, l4) = lambdas;
    if [l1, l2, l3, l4]
        .iter()
        .any(|l| !(l.is_finite() && *l >= 0.0))
    {
        return Err(PyValueError::new_err(format!(
            "lambdas: must be finite and non-negative, got {lambdas:?}"
        )));
    }
    let g = gaussians_from_dict(gaussians)?;
    let cam = camera_from_dict(camera)?;
    let (w, h) = (cam.width() as usize, cam.height() as usize);
    let weighting: StaticWeighting = parse_enum("weighting", weighting)?;
    let reference: EdgeDepthReference = parse_enum("edge_reference", edge_reference)?;
    let normalisation: EdgeNormalisation = parse_enum("edge_normalisation", edge_normalisation)?;
    let rgb = array_arg::<f32, Ix3>(target_rgb, "target_rgb", &format!("({h}, {w}, 3)"))?;
    if rgb.shape() != [h, w, 3] {
        return Err(shape_error(
            "target_rgb",
            &format!("({h}, {w}, 3)"),
            rgb.shape(),
        ));
    }
    let depth = array_arg::<f32, Ix2>(target_depth, "target_depth", &format!("({h}, {w})"))?;
    if depth.shape() != [h, w] {
        return Err(shape_error(
            "target_depth",
            &format!("({h}, {w})"),
            depth.shape(),
        ));
    }
    let mask = optional_array_arg::<bool, Ix2>(instance_mask, "instance_mask", "(H, W)")?;
    if let Some(m) = &mask {
        if m.shape() != [h, w] {
            return Err(shape_error(
                "instance_mask",
                &format!("({h}, {w})"),
                m.shape(),
            ));
        }
    }
    let rgb_flat: Vec<f32> = rgb.as_array().iter().copied().collect();
    let targets = FrameTargets {
        width: w,
        height: h,
        rgb: rgb_flat
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect(),
        depth: depth.as_array().iter().copied().collect(),
        instance_mask: mask.map_or_else(Vec::new, |m| m.as_array().iter().copied().collect()),
    };
    let previous: Option<Vec<[f32; 3]>> = previous_means
        .map(|p| {
            let a = array_arg::<f32, Ix2>(p, "previous_means", "(N, 3)")?;
            if a.shape() != [g.len(), 3] {
                return Err(shape_error(
                    "previous_means",
                    &format!("({}, 3)", g.len()),
                    a.shape(),
                ));
            }
            Ok(a.as_array()
                .rows()
                .into_iter()
                .map(|r| [r[0], r[1], r[2]])
                .collect())
        })
        .transpose()?;
    let edges = match (edge_gray, edge_depth, camera_j_from_i) {
        (Some(gray), Some(d), Some(pose)) => {
            let gray = array_arg::<u8, Ix2>(gray, "edge_gray", &format!("({h}, {w})"))?;
            let d = array_arg::<f32, Ix2>(d, "edge_depth", &format!("({h}, {w})"))?;
            for (name, shape) in [("edge_gray", gray.shape()), ("edge_depth", d.shape())] {
                if shape != [h, w] {
                    return Err(shape_error(name, &format!("({h}, {w})"), shape));
                }
            }
            let gray: Vec<u8> = gray.as_array().iter().copied().collect();
            let d: Vec<f32> = d.as_array().iter().copied().collect();
            let samples = EdgeSamples::from_images(&cam.intrinsics, &gray, &d, canny.0, canny.1)
                .map_err(to_py)?;
            let a = array_arg::<f64, Ix2>(pose, "camera_j_from_i", "(4, 4)")?;
            if a.shape() != [4, 4] {
                return Err(shape_error("camera_j_from_i", "(4, 4)", a.shape()));
            }
            let v = a.as_array();
            let m = nalgebra::Matrix4::from_fn(|r, c| v[[r, c]]);
            let pose = dags_core::geometry::validate::pose_from_matrix("camera_j_from_i", &m)
                .map_err(to_py)?;
            Some((samples, pose))
        }
        (None, None, None) => None,
        _ => {
            return Err(PyValueError::new_err(
                "edge_gray, edge_depth and camera_j_from_i: give all three or none",
            ))
        }
    };
    let out = py
        .detach(|| -> dags_core::CoreResult<_> {
            let mut r = CpuRasterizer::new();
            let render = r.forward(&g, &cam, &RenderOptions::default())?;
            let wts = pixel_weights(&render, &targets, weighting);
            let mut grads = OutputGrads::default();
            let (pho, depth, depth_pixels) = photometric_and_depth(
                &render,
                &targets,
                &wts,
                depth_min_alpha,
                l1,
                l2,
                &mut grads,
            )?;
            let mp = match &previous {
                Some(prev) => {
                    let mut gm = vec![[0.0f32; 3]; g.len()];
                    motion_regulariser(&g.means, prev, &g.motion_prob, l3, &mut gm)?
                }
                None => 0.0,
            };
            let (edge, edge_samples) = match &edges {
                Some((samples, pose)) => edge_loss(
                    &render,
                    &cam.intrinsics,
                    pose,
                    samples,
                    &wts,
                    reference,
                    normalisation,
                    huber_delta,
                    depth_min_alpha,
                    l4,
                    &mut grads,
                )?,
                None => (0.0, 0),
            };
            let n_edge_points = edges.as_ref().map_or(0, |(s, _)| s.len());
            Ok((
                pho,
                depth,
                depth_pixels,
                mp,
                edge,
                edge_samples,
                n_edge_points,
            ))
        })
        .map_err(to_py)?;
    let (pho, depth, depth_pixels, mp, edge, edge_samples, n_edge_points) = out;
    let d = PyDict::new(py);
    d.set_item("pho", pho)?;
    d.set_item("depth", depth)?;
    d.set_item("mp", mp)?;
    d.set_item("edge", edge)?;
    d.set_item("total", l1 * pho + l2 * depth + l3 * mp + l4 * edge)?;
    d.set_item("depth_pixels", depth_pixels)?;
    d.set_item("edge_samples", edge_samples)?;
    d.set_item("edge_points", n_edge_points)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMappingConfig>()?;
    m.add_function(wrap_pyfunction!(mapping_loss, m)?)?;
    Ok(())
}
