//! Tracking bindings: the tracking configuration (`TrackingConfig`), the frame-to-map RGB-D
//! tracker (`Tracker`) and the epipolar
//! verification entry points (`fundamental_from_pose`, `fundamental_ransac`,
//! `epipolar_verify`). Arrays are copied in, the GIL is released while Rust works.

use std::borrow::Cow;

use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::se3::Pose;
use dags_core::map::MapConfig;
use dags_core::pipeline::SlamPipeline;
use dags_core::raster::CpuRasterizer;
use dags_core::system::{FrontState, Session, SystemStats};
use dags_core::tracking::epipolar::{
    self, EpipolarConfig, GaussianObservation, VerificationMethod,
};
use dags_core::tracking::{FrameInput, TrackingConfig};
use nalgebra::{Matrix3, Matrix4, Vector2};
use numpy::ndarray::{Array1, Array2, Ix1, Ix2, Ix3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyAttributeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::config_tree;
use crate::errors::{
    array_arg, optional_array_arg, shape_error, to_py, u32_arg, u64_arg, usize_arg,
};
use crate::mapping::{report_dict, PyMappingConfig};
use crate::mp::{instance_prior_arg, InstanceTable, PyMpConfig};

pub(crate) fn pose_to_array(pose: &Pose) -> Array2<f64> {
    let m = pose.to_homogeneous();
    Array2::from_shape_fn((4, 4), |(r, c)| m[(r, c)])
}

pub(crate) fn pose_from_array(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Pose> {
    let a = array_arg::<f64, Ix2>(obj, name, "(4, 4)")?;
    let m = a.as_array();
    if m.shape() != [4, 4] {
        return Err(shape_error(name, "(4, 4)", m.shape()));
    }
    let m = Matrix4::from_fn(|r, c| m[[r, c]]);
    dags_core::geometry::validate::pose_from_matrix(name, &m).map_err(to_py)
}

fn uv_rows(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<Vector2<f64>>> {
    let a = array_arg::<f64, Ix2>(obj, name, "(N, 2)")?;
    let m = a.as_array();
    if m.ncols() != 2 {
        return Err(shape_error(name, "(N, 2)", m.shape()));
    }
    Ok(m.rows()
        .into_iter()
        .map(|r| Vector2::new(r[0], r[1]))
        .collect())
}

/// The per-frame tracking result's entries (Tracker.track and System's `tracked` events).
pub(crate) fn fill_frame_result(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    result: &dags_core::tracking::FrameResult,
) -> PyResult<()> {
    d.set_item("timestamp", result.timestamp)?;
    d.set_item(
        "camera_from_world",
        pose_to_array(&result.camera_from_world).into_pyarray(py),
    )?;
    d.set_item(
        "world_from_camera",
        pose_to_array(&result.camera_from_world.inverse()).into_pyarray(py),
    )?;
    d.set_item("state", result.state.name())?;
    d.set_item("is_keyframe", result.is_keyframe)?;
    d.set_item("n_features", result.n_features)?;
    d.set_item("n_projected", result.n_projected)?;
    d.set_item("n_matches", result.n_matches)?;
    d.set_item("n_inliers", result.n_inliers)?;
    d.set_item("inlier_support", result.inlier_support)?;
    d.set_item("n_rejected_dynamic", result.n_rejected_dynamic)?;
    d.set_item("tau", result.tau)?;
    d.set_item("mean_verified_error_px", result.mean_verified_error_px)?;
    d.set_item("inconsistency", result.inconsistency)?;
    d.set_item("features_ms", result.features_ms)?;
    d.set_item("matching_ms", result.matching_ms)?;
    d.set_item("pose_ms", result.pose_ms)?;
    d.set_item("total_ms", result.total_ms)?;
    let uv_array = |rows: &[[f32; 2]]| {
        Array2::from_shape_fn((rows.len(), 2), |(i, j)| rows[i][j]).into_pyarray(py)
    };
    d.set_item("keypoints", uv_array(&result.keypoints))?;
    d.set_item("correspondence_uv", uv_array(&result.correspondence_uv))?;
    d.set_item(
        "correspondence_inlier",
        result.correspondence_inlier.clone().into_pyarray(py),
    )?;
    Ok(())
}

/// A keyframe's MP-loop report as a dict.
pub(crate) fn mp_report_dict<'py>(
    py: Python<'py>,
    r: &dags_core::pipeline::KeyframeReport,
) -> PyResult<Bound<'py, PyDict>> {
    let m = PyDict::new(py);
    m.set_item("keyframe", r.update.keyframe)?;
    m.set_item("tau", r.update.tau)?;
    m.set_item("median_uncertainty", r.update.median_uncertainty)?;
    m.set_item("visible", r.update.visible)?;
    m.set_item("observed", r.update.observed)?;
    m.set_item("visible_dynamic", r.update.visible_dynamic)?;
    m.set_item("flip_ratio", r.update.flip_ratio)?;
    m.set_item("gaussians_before", r.gaussians_before)?;
    m.set_item("seeded", r.seeded)?;
    m.set_item("linked_points", r.linked_points)?;
    m.set_item("unlinked_points", r.unlinked_points)?;
    m.set_item("render_ms", r.render_ms)?;
    m.set_item("mp_ms", r.mp_ms)?;
    m.set_item("seed_ms", r.seed_ms)?;
    m.set_item("link_ms", r.link_ms)?;
    m.set_item("recovery_checked", r.recovery_checked)?;
    m.set_item("recovery_passed", r.recovery_passed)?;
    m.set_item("recovered", r.recovered)?;
    m.set_item("recovery_densified", r.recovery_densified)?;
    m.set_item("uncovered_in_front", r.uncovered_in_front)?;
    Ok(m)
}

fn camera(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> PyResult<PinholeCamera> {
    PinholeCamera::new(fx, fy, cx, cy, width, height).map_err(to_py)
}

/// Tracking configuration (SPEC defaults; `configs/tracking.yaml`), the serde config of the
/// engine: YAML in and out, dotted-path get/set, sections and fields as attributes.
#[pyclass(name = "TrackingConfig", module = "dags_slam._core", from_py_object)]
#[derive(Clone)]
pub struct PyTrackingConfig {
    pub inner: TrackingConfig,
}

#[pymethods]
impl PyTrackingConfig {
    /// The defaults (identical to `configs/tracking.yaml`).
    #[new]
    fn new() -> Self {
        Self {
            inner: TrackingConfig::default(),
        }
    }

    /// Reads and validates a YAML file; missing fields keep the defaults, unknown fields,
    /// wrong types and out-of-range values raise ValueError naming the file and the field.
    #[staticmethod]
    fn from_yaml(path: std::path::PathBuf) -> PyResult<Self> {
        Ok(Self {
            inner: TrackingConfig::from_yaml_file(&path).map_err(to_py)?,
        })
    }

    /// Parses and validates YAML text; `origin` names the source in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_yaml_str(text: &str, origin: &str) -> PyResult<Self> {
        Ok(Self {
            inner: TrackingConfig::from_yaml_str(text, origin).map_err(to_py)?,
        })
    }

    /// The whole configuration as YAML text.
    fn to_yaml(&self) -> PyResult<String> {
        self.inner.to_yaml_string().map_err(to_py)
    }

    /// The value at a dotted path, e.g. `"pose.use_motion_prob"` or `"orb"` (a dict).
    fn get(&self, py: Python<'_>, key: &str) -> PyResult<Py<PyAny>> {
        config_tree::get_path(py, &self.inner, "tracking config", key)
    }

    /// Sets the value at a dotted path, e.g. `set("pose.use_motion_prob", False)`; the result
    /// is validated (ValueError naming the field on a wrong type or range, KeyError on an
    /// unknown field).
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner = config_tree::set_path(
            &self.inner,
            "tracking config",
            key,
            value,
            None,
            |c: &TrackingConfig| c.validate().map_err(to_py),
        )?;
        Ok(())
    }

    /// A top-level field or section as an attribute: `config.min_inliers`, `config.pose`
    /// (a dict copy; change values with `set`).
    fn __getattr__(&self, py: Python<'_>, name: &str) -> PyResult<Py<PyAny>> {
        if name.contains('.') {
            return Err(PyAttributeError::new_err(name.to_string()));
        }
        config_tree::get_path(py, &self.inner, "tracking config", name)
            .map_err(|_| PyAttributeError::new_err(format!("no tracking config field `{name}`")))
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!("TrackingConfig({:?})", self.inner)
    }
}

/// Frame-to-map RGB-D tracker (ORB, guided matching, MP-weighted LM pose, keyframes,
/// relocalisation) with a `TrackingConfig` (the defaults when None), over the map model
/// (keyframe store, sparse points, Gaussian map). Under `map_config.feature_mp` "map" or
/// "map_and_prior" every
/// keyframe also runs the MP loop (render → MP update from the keyframe packet → Gaussians
/// seeded from depth → feature links) with `mp_config`. Given a `mapping_config`, every
/// keyframe also runs the MP loop and then the mapping back-end (L_G iterations, pose
/// refinement, densification, the Gaussian budget) on the same map.
#[pyclass(name = "Tracker", module = "dags_slam._core")]
pub struct PyTracker {
    /// In a Mutex only so the class is Sync (a rasteriser need not be); `&mut self` calls
    /// reach it through `get_mut` without locking.
    pipeline: std::sync::Mutex<SlamPipeline>,
    width: usize,
    height: usize,
    /// The scheduler / prior state and counters of the system run that produced it (what a
    /// saved session continues from); None for a plain `Tracker`.
    front: Option<(FrontState, SystemStats)>,
}

/// The pipeline `Tracker(...)` and `System(...)` build from their arguments (intrinsics
/// fx, fy, cx, cy; size; the subsystem configs, defaults where None).
pub(crate) fn pipeline_arg(
    [fx, fy, cx, cy]: [f64; 4],
    width: &Bound<'_, PyAny>,
    height: &Bound<'_, PyAny>,
    config: Option<PyTrackingConfig>,
    map_config: Option<PyMapConfig>,
    mp_config: Option<PyMpConfig>,
    mapping_config: Option<PyMappingConfig>,
) -> PyResult<SlamPipeline> {
    let (width, height) = (u32_arg(width, "width", 1)?, u32_arg(height, "height", 1)?);
    SlamPipeline::new(
        camera(fx, fy, cx, cy, width, height)?,
        config.map(|c| c.inner).unwrap_or_default(),
        map_config.map(|c| c.inner).unwrap_or_default(),
        mp_config.map(|c| c.inner).unwrap_or_default(),
        mapping_config.map(|c| c.inner),
    )
    .map_err(to_py)
}

impl PyTracker {
    /// A tracker over a finished system's pipeline.
    pub(crate) fn from_pipeline(pipeline: SlamPipeline) -> Self {
        let camera = *pipeline.tracker().camera();
        Self {
            pipeline: std::sync::Mutex::new(pipeline),
            width: camera.width as usize,
            height: camera.height as usize,
            front: None,
        }
    }

    /// A finished system run's pipeline, with what a saved session needs to continue it.
    pub(crate) fn from_finished(
        pipeline: SlamPipeline,
        front: FrontState,
        stats: SystemStats,
    ) -> Self {
        Self {
            front: Some((front, stats)),
            ..Self::from_pipeline(pipeline)
        }
    }
}

fn unlocked<T>(m: &mut std::sync::Mutex<T>) -> &mut T {
    m.get_mut()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn cow<T: Copy + numpy::Element, D: numpy::ndarray::Dimension>(
    a: &numpy::PyReadonlyArray<'_, T, D>,
) -> Cow<'static, [T]> {
    Cow::Owned(a.as_array().iter().copied().collect())
}

#[pymethods]
impl PyTracker {
    #[new]
    #[pyo3(signature = (fx, fy, cx, cy, width, height, config = None, map_config = None,
        mp_config = None, mapping_config = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: &Bound<'_, PyAny>,
        height: &Bound<'_, PyAny>,
        config: Option<PyTrackingConfig>,
        map_config: Option<PyMapConfig>,
        mp_config: Option<PyMpConfig>,
        mapping_config: Option<PyMappingConfig>,
    ) -> PyResult<Self> {
        let pipeline = pipeline_arg(
            [fx, fy, cx, cy],
            width,
            height,
            config,
            map_config,
            mp_config,
            mapping_config,
        )?;
        Ok(Self::from_pipeline(pipeline))
    }

    /// The configuration in use (a copy).
    #[getter]
    fn config(&self) -> PyTrackingConfig {
        PyTrackingConfig {
            inner: self.locked().tracker().config().clone(),
        }
    }

    /// The map configuration in use (a copy).
    #[getter]
    fn map_config(&self) -> PyMapConfig {
        PyMapConfig {
            inner: self.locked().map().config().clone(),
        }
    }

    /// Tracks one frame: rgb (H, W, 3) uint8, depth (H, W) float32 metres (0 = missing),
    /// motion_prior (H, W) float32 in [0, 1] or None (the `prior` feature-MP source);
    /// instance_ids (H, W) uint16 with instances {id: (COCO class, confidence)} (the MP
    /// engine's instance prior, stored with the keyframe), prior_refreshed whether
    /// segmentation ran for this frame. Returns a dict of per-frame results; at keyframes
    /// also `keyframe_id`, `covisible_keyframe`, `feature_errors` (F,) float32 e(p) (NaN
    /// without) and, when the MP loop runs, `mp` (a dict of the keyframe's MP update), when
    /// mapping runs `mapping` (its report). `camera_from_world` (4, 4), if given, is the
    /// frame's known pose: the front-end runs as usual but reports and stores this pose.
    #[pyo3(signature = (timestamp, rgb, depth, motion_prior = None, instance_ids = None,
        instances = None, prior_refreshed = true, camera_from_world = None))]
    #[allow(clippy::too_many_arguments)]
    fn track<'py>(
        &mut self,
        py: Python<'py>,
        timestamp: f64,
        rgb: &Bound<'py, PyAny>,
        depth: &Bound<'py, PyAny>,
        motion_prior: Option<&Bound<'py, PyAny>>,
        instance_ids: Option<&Bound<'py, PyAny>>,
        instances: Option<InstanceTable>,
        prior_refreshed: bool,
        camera_from_world: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (w, h) = (self.width, self.height);
        let known = camera_from_world
            .map(|p| pose_from_array("camera_from_world", p))
            .transpose()?;
        let rgb = array_arg::<u8, Ix3>(rgb, "rgb", &format!("({h}, {w}, 3)"))?;
        let depth = array_arg::<f32, Ix2>(depth, "depth", &format!("({h}, {w})"))?;
        let motion_prior =
            optional_array_arg::<f32, Ix2>(motion_prior, "motion_prior", &format!("({h}, {w})"))?;
        if rgb.shape() != [h, w, 3] {
            return Err(shape_error("rgb", &format!("({h}, {w}, 3)"), rgb.shape()));
        }
        if depth.shape() != [h, w] {
            return Err(shape_error("depth", &format!("({h}, {w})"), depth.shape()));
        }
        if let Some(p) = &motion_prior {
            if p.shape() != [h, w] {
                return Err(shape_error(
                    "motion_prior",
                    &format!("({h}, {w})"),
                    p.shape(),
                ));
            }
        }
        let instance_prior = instance_prior_arg(instance_ids, instances, w, h)?;
        let rgb: Cow<[u8]> = match rgb.as_slice() {
            Ok(s) => Cow::Borrowed(s),
            Err(_) => cow(&rgb),
        };
        let depth: Cow<[f32]> = match depth.as_slice() {
            Ok(s) => Cow::Borrowed(s),
            Err(_) => cow(&depth),
        };
        let prior: Option<Cow<[f32]>> = motion_prior.as_ref().map(|p| match p.as_slice() {
            Ok(s) => Cow::Borrowed(s),
            Err(_) => cow(p),
        });
        let pipeline = unlocked(&mut self.pipeline);
        let (result, report, mapped) = py
            .detach(|| {
                let outcome = pipeline.process(&FrameInput {
                    timestamp,
                    rgb: &rgb,
                    depth: &depth,
                    motion_prior: prior.as_deref(),
                    instance_prior: instance_prior.as_ref(),
                    prior_refreshed: prior_refreshed && instance_prior.is_some(),
                    known_camera_from_world: known,
                })?;
                if outcome.mapping.is_some() {
                    crate::heap::release_free_pages();
                }
                Ok::<_, dags_core::CoreError>((outcome.tracking, outcome.mp, outcome.mapping))
            })
            .map_err(to_py)?;
        let d = PyDict::new(py);
        fill_frame_result(py, &d, &result)?;
        if let Some(packet) = &result.keyframe {
            d.set_item("keyframe_id", packet.keyframe)?;
            d.set_item("covisible_keyframe", packet.covisible_keyframe)?;
            let e: Vec<f32> = packet
                .features
                .iter()
                .map(|f| f.reprojection_error.unwrap_or(f32::NAN))
                .collect();
            d.set_item("feature_errors", e.into_pyarray(py))?;
        }
        // The frame is tracked and its keyframe stored whatever the MP loop did: a loop error
        // is reported with the result (`mp_error`), not raised, so nothing tracked is lost.
        let report = match report {
            Some(Err(e)) => {
                d.set_item("mp_error", e.to_string())?;
                None
            }
            Some(Ok(r)) => Some(r),
            None => None,
        };
        if let Some(r) = report {
            d.set_item("mp", mp_report_dict(py, &r)?)?;
        }
        match mapped {
            Some(Ok(r)) => d.set_item("mapping", report_dict(py, &r)?)?,
            Some(Err(e)) => d.set_item("mapping_error", e.to_string())?,
            None => {}
        }
        Ok(d)
    }

    /// Whether the mapping back-end runs (a `mapping_config` was given).
    #[getter]
    fn mapping(&self) -> bool {
        self.locked().mapping().is_some()
    }

    /// The rasteriser backend mapping runs on ("cpu" or "wgpu"; `backend: auto` resolved),
    /// None without mapping.
    #[getter]
    fn mapping_backend(&self) -> Option<&'static str> {
        self.locked().mapping().map(|m| m.backend())
    }

    /// τ of the MP engine's last update: the static map holds the Gaussians with M ≤ τ.
    #[getter]
    fn tau(&self) -> f32 {
        self.locked().tau()
    }

    /// Renders the map at `camera_from_world` (4, 4) with the tracker's intrinsics divided by
    /// `downscale`: the static map only (M ≤ τ; every Gaussian under the hard-mask
    /// comparator) unless `static_only` is False. Returns {"color" (H, W, 3) float32 in
    /// [0, 1], "depth" (H, W) float32 expected depth (0 where alpha is 0), "alpha" (H, W)}.
    #[pyo3(signature = (camera_from_world, static_only = true, downscale = 1))]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        camera_from_world: &Bound<'py, PyAny>,
        static_only: bool,
        downscale: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let pose = pose_from_array("camera_from_world", camera_from_world)?;
        if downscale == 0 || downscale > 16 {
            return Err(PyValueError::new_err(format!(
                "downscale: must be in 1..=16, got {downscale}"
            )));
        }
        let camera = *self.locked().tracker().camera();
        let cam = dags_core::pipeline::downscaled_camera(&camera, downscale).map_err(to_py)?;
        let gaussians = self.map_gaussians(static_only);
        let out = py
            .detach(|| {
                let mut r = CpuRasterizer::new();
                dags_core::raster::Rasterizer::forward(
                    &mut r,
                    &gaussians,
                    &dags_core::raster::RenderCamera::new(cam, pose),
                    &dags_core::raster::RenderOptions::default(),
                )
            })
            .map_err(to_py)?;
        let (w, h) = (cam.width as usize, cam.height as usize);
        let depth: Vec<f32> = out
            .depth
            .iter()
            .zip(&out.alpha)
            .map(|(&d, &a)| if a > 0.0 { d / a } else { 0.0 })
            .collect();
        let color: Vec<f32> = out.color.iter().flatten().copied().collect();
        let d = PyDict::new(py);
        d.set_item(
            "color",
            numpy::ndarray::Array3::from_shape_vec((h, w, 3), color)
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .into_pyarray(py),
        )?;
        d.set_item(
            "depth",
            Array2::from_shape_vec((h, w), depth)
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .into_pyarray(py),
        )?;
        d.set_item(
            "alpha",
            Array2::from_shape_vec((h, w), out.alpha)
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .into_pyarray(py),
        )?;
        Ok(d)
    }

    /// The closing refinement of the mapping back-end: `iterations` optimisation steps
    /// (default the mapping config's `final_iterations`) cycling through every keyframe that
    /// still holds images, Gaussians only, no densification. Returns its report (the keys of a
    /// keyframe's `mapping` report); an error if the tracker has no mapping back-end.
    #[pyo3(signature = (iterations = None))]
    fn refine_map<'py>(
        &mut self,
        py: Python<'py>,
        iterations: Option<usize>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let pipeline = unlocked(&mut self.pipeline);
        let iterations = iterations.unwrap_or_else(|| {
            pipeline
                .mapping()
                .map_or(0, |m| m.config().final_iterations)
        });
        let report = py
            .detach(|| pipeline.refine_map(iterations))
            .ok_or_else(|| {
                pyo3::exceptions::PyRuntimeError::new_err(
                    "refine_map: this tracker has no mapping back-end (pass mapping_config)",
                )
            })?
            .map_err(to_py)?;
        crate::mapping::report_dict(py, &report)
    }

    /// The map's Gaussians in the layout `dags_slam.raster.render` and
    /// `dags_slam.io.write_ply` take; the static map only unless `static_only` is False.
    #[pyo3(signature = (static_only = true))]
    fn gaussians<'py>(&self, py: Python<'py>, static_only: bool) -> PyResult<Bound<'py, PyDict>> {
        crate::io::gaussians_dict(py, self.map_gaussians(static_only))
    }

    /// Writes the map as an INRIA 3DGS PLY (+ `motion_prob`): the static map unless
    /// `static_only` is False. Returns the number of Gaussians written.
    #[pyo3(signature = (path, static_only = true))]
    fn write_ply(&self, path: std::path::PathBuf, static_only: bool) -> PyResult<usize> {
        let g = self.map_gaussians(static_only);
        dags_core::io::ply::write_gaussians_ply(&path, &g).map_err(to_py)?;
        Ok(g.len())
    }

    /// Prior-source MP of map points by id (an external MP source); returns how many ids
    /// exist.
    fn set_motion_probabilities(
        &mut self,
        ids: &Bound<'_, PyAny>,
        motion_prob: &Bound<'_, PyAny>,
    ) -> PyResult<usize> {
        let ids = array_arg::<u64, Ix1>(ids, "ids", "(N,)")?;
        let motion_prob = array_arg::<f64, Ix1>(motion_prob, "motion_prob", "(N,)")?;
        let ids = ids.as_array();
        let mp = motion_prob.as_array();
        if ids.len() != mp.len() {
            return Err(shape_error(
                "motion_prob",
                &format!("({},)", ids.len()),
                mp.shape(),
            ));
        }
        let updates: Vec<(u64, f64)> = ids.iter().copied().zip(mp.iter().copied()).collect();
        unlocked(&mut self.pipeline)
            .map_mut()
            .keyframes
            .set_point_motion_probabilities(&updates)
            .map_err(to_py)
    }

    /// Map points as (ids (N,) uint64, positions_world (N, 3) float64, motion_prob (N,)): the
    /// MP tracking uses under the configured feature-MP source.
    #[allow(clippy::type_complexity)]
    fn map_points<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, PyArray1<u64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
    ) {
        let pipeline = self.locked();
        let map = pipeline.map();
        let pts: Vec<_> = map.keyframes.points().collect();
        let ids = Array1::from_iter(pts.iter().map(|p| p.id));
        let pos = Array2::from_shape_fn((pts.len(), 3), |(i, c)| pts[i].position_world[c]);
        let mp = Array1::from_iter(pts.iter().map(|p| map.point_motion_prob(p)));
        (
            ids.into_pyarray(py),
            pos.into_pyarray(py),
            mp.into_pyarray(py),
        )
    }

    /// Number of keyframes created so far.
    #[getter]
    fn keyframe_count(&self) -> usize {
        self.locked().map().keyframes.len()
    }

    /// The keyframes (snapshots: pose, features, images where still kept).
    fn keyframes(&self) -> Vec<PyKeyframe> {
        self.locked()
            .map()
            .keyframes
            .keyframes()
            .iter()
            .map(PyKeyframe::from_core)
            .collect()
    }

    /// Bytes held by keyframe images, and how many keyframes hold them.
    #[getter]
    fn keyframe_image_bytes(&self) -> usize {
        self.locked().map().keyframes.image_bytes()
    }

    #[getter]
    fn keyframes_with_images(&self) -> usize {
        self.locked().map().keyframes.keyframes_with_images()
    }

    /// Heap bytes held by keyframes, map points, images, Gaussians and mapping targets.
    fn memory_report(&self) -> PyMemoryReport {
        let pipeline = self.locked();
        let m = pipeline.map().memory();
        let (target_keyframes, target_bytes) = pipeline
            .mapping()
            .map_or((0, 0), |l| (l.target_keyframes(), l.target_bytes()));
        PyMemoryReport {
            keyframes: m.keyframes,
            keyframes_with_images: m.keyframes_with_images,
            features: m.features,
            keyframe_bytes: m.keyframe_bytes,
            points: m.points,
            point_bytes: m.point_bytes,
            image_bytes: m.image_bytes,
            gaussians: m.gaussians,
            gaussian_bytes: m.gaussian_bytes,
            mapping_target_keyframes: target_keyframes,
            mapping_target_bytes: target_bytes,
            total_bytes: m.total_bytes() + target_bytes,
        }
    }

    /// A snapshot of the Gaussian map (numpy copies; M included).
    fn gaussian_map(&self) -> PyGaussianMapView {
        PyGaussianMapView::from_core(&self.locked().map().gaussians)
    }

    /// Saves the whole state (tracker, map, MP and mapping state, and for a system run's
    /// tracker the scheduler and prior in force) to `path`, with `extra` bytes kept beside
    /// it; `System.load` continues from it. The GIL is released while writing.
    #[pyo3(signature = (path, extra = None))]
    fn save_session(
        &mut self,
        py: Python<'_>,
        path: std::path::PathBuf,
        extra: Option<Vec<u8>>,
    ) -> PyResult<()> {
        let (front, stats) = self.front.clone().unwrap_or_default();
        let pipeline = unlocked(&mut self.pipeline);
        let mut session = Session::from_pipeline(pipeline, front, stats);
        session.extra = extra.unwrap_or_default();
        py.detach(|| session.write(&path)).map_err(to_py)
    }

    /// Mapping's write-back of a refined keyframe pose (4, 4) camera_from_world; the points
    /// the keyframe created move with it. Returns how many moved.
    fn set_keyframe_pose(
        &mut self,
        keyframe_id: usize,
        camera_from_world: &Bound<'_, PyAny>,
    ) -> PyResult<usize> {
        let pose = pose_from_array("camera_from_world", camera_from_world)?;
        unlocked(&mut self.pipeline)
            .map_mut()
            .keyframes
            .set_pose(keyframe_id, pose)
            .map_err(to_py)
    }

    /// Sorts the Gaussians by Morton order of their means and remaps the map points' links;
    /// returns old → new indices (N,) uint32 for indices held outside.
    fn reorder_gaussians<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u32>>> {
        Ok(unlocked(&mut self.pipeline)
            .map_mut()
            .reorder_gaussians()
            .map_err(to_py)?
            .old_to_new
            .into_pyarray(py))
    }
}

/// One keyframe of the store (a snapshot).
#[pyclass(name = "Keyframe", module = "dags_slam._core", frozen)]
pub struct PyKeyframe {
    #[pyo3(get)]
    id: usize,
    #[pyo3(get)]
    timestamp: f64,
    pose: Pose,
    feature_uv: Vec<[f32; 2]>,
    feature_point_ids: Vec<i64>,
    images: Option<dags_core::map::KeyframeImages>,
    #[pyo3(get)]
    had_prior: bool,
}

impl PyKeyframe {
    fn from_core(k: &dags_core::map::Keyframe) -> Self {
        Self {
            id: k.id,
            timestamp: k.timestamp,
            pose: k.camera_from_world,
            feature_uv: k.features.iter().map(|f| f.uv).collect(),
            feature_point_ids: k
                .features
                .iter()
                .map(|f| f.point_id.map_or(-1, |id| id as i64))
                .collect(),
            images: k.images.clone(),
            had_prior: k.had_prior,
        }
    }
}

#[pymethods]
impl PyKeyframe {
    #[getter]
    fn camera_from_world<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        pose_to_array(&self.pose).into_pyarray(py)
    }

    #[getter]
    fn world_from_camera<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        pose_to_array(&self.pose.inverse()).into_pyarray(py)
    }

    /// (F, 2) float32 keypoints, level-0 pixels.
    #[getter]
    fn feature_uv<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let r = &self.feature_uv;
        Array2::from_shape_fn((r.len(), 2), |(i, j)| r[i][j]).into_pyarray(py)
    }

    /// (F,) int64 map point per feature, −1 for none.
    #[getter]
    fn feature_point_ids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        self.feature_point_ids.clone().into_pyarray(py)
    }

    #[getter]
    fn has_images(&self) -> bool {
        self.images.is_some()
    }

    /// (H, W, 3) uint8, or None once dropped by the retention rule.
    #[getter]
    fn rgb<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, numpy::PyArray3<u8>>>> {
        self.images
            .as_ref()
            .map(|i| {
                numpy::ndarray::Array3::from_shape_vec((i.height, i.width, 3), i.rgb.clone())
                    .map(|a| a.into_pyarray(py))
                    .map_err(|e| PyValueError::new_err(e.to_string()))
            })
            .transpose()
    }

    /// (H, W) uint8 grey, or None.
    #[getter]
    fn gray<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<u8>>>> {
        self.images
            .as_ref()
            .map(|i| {
                Array2::from_shape_vec((i.height, i.width), i.gray.clone())
                    .map(|a| a.into_pyarray(py))
                    .map_err(|e| PyValueError::new_err(e.to_string()))
            })
            .transpose()
    }

    /// (H, W) float32 metres, or None.
    #[getter]
    fn depth<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        self.images
            .as_ref()
            .map(|i| {
                Array2::from_shape_vec((i.height, i.width), i.depth.clone())
                    .map(|a| a.into_pyarray(py))
                    .map_err(|e| PyValueError::new_err(e.to_string()))
            })
            .transpose()
    }

    fn __repr__(&self) -> String {
        format!(
            "Keyframe(id={}, timestamp={}, features={}, images={})",
            self.id,
            self.timestamp,
            self.feature_uv.len(),
            self.images.is_some()
        )
    }
}

/// Heap bytes the tracker's state holds, by component (capacities; allocator overhead and
/// the Python side not counted).
#[pyclass(name = "MemoryReport", module = "dags_slam._core", frozen, get_all)]
#[derive(Debug, Clone)]
pub struct PyMemoryReport {
    keyframes: usize,
    keyframes_with_images: usize,
    features: usize,
    keyframe_bytes: usize,
    points: usize,
    point_bytes: usize,
    image_bytes: usize,
    gaussians: usize,
    gaussian_bytes: usize,
    mapping_target_keyframes: usize,
    mapping_target_bytes: usize,
    total_bytes: usize,
}

#[pymethods]
impl PyMemoryReport {
    fn __repr__(&self) -> String {
        format!(
            "MemoryReport(total={:.1} MiB, keyframes={} ({:.1} MiB), points={} ({:.1} MiB), \
             images={:.1} MiB, gaussians={} ({:.1} MiB), mapping targets={:.1} MiB)",
            mib(self.total_bytes),
            self.keyframes,
            mib(self.keyframe_bytes),
            self.points,
            mib(self.point_bytes),
            mib(self.image_bytes),
            self.gaussians,
            mib(self.gaussian_bytes),
            mib(self.mapping_target_bytes),
        )
    }
}

fn mib(bytes: usize) -> f64 {
    bytes as f64 / (1024.0 * 1024.0)
}

/// A snapshot of the Gaussian map: parameters, M and MP state, origins.
#[pyclass(name = "GaussianMapView", module = "dags_slam._core", frozen)]
pub struct PyGaussianMapView {
    params: dags_core::raster::Gaussians,
    motion_prob: Vec<f32>,
    dynamic: Vec<bool>,
    uncertainty: Vec<f32>,
    origin_keyframe: Vec<u32>,
    origin_pixel: Vec<[u32; 2]>,
}

impl PyGaussianMapView {
    pub(crate) fn from_core(g: &dags_core::map::GaussianMap) -> Self {
        Self {
            params: g.params().clone(),
            motion_prob: g.motion_prob().to_vec(),
            dynamic: g.mp().dynamic.clone(),
            uncertainty: g.mp().uncertainty.clone(),
            origin_keyframe: g.origin().iter().map(|o| o.keyframe).collect(),
            origin_pixel: g.origin().iter().map(|o| o.pixel).collect(),
        }
    }
}

fn rows<'py, const N: usize, T: Copy + numpy::Element>(
    py: Python<'py>,
    v: &[[T; N]],
) -> Bound<'py, PyArray2<T>> {
    Array2::from_shape_fn((v.len(), N), |(i, j)| v[i][j]).into_pyarray(py)
}

#[pymethods]
impl PyGaussianMapView {
    fn __len__(&self) -> usize {
        self.params.means.len()
    }

    /// (N, 3) float32 world means.
    #[getter]
    fn means<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        rows(py, &self.params.means)
    }

    #[getter]
    fn log_scales<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        rows(py, &self.params.log_scales)
    }

    /// (N, 4) float32 (w, x, y, z).
    #[getter]
    fn quats<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        rows(py, &self.params.quats)
    }

    #[getter]
    fn opacity_logits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.params.opacity_logits.clone().into_pyarray(py)
    }

    /// (N, K, 3) float32 SH coefficients (K = 1 at degree 0).
    #[getter]
    fn sh<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray3<f32>>> {
        let n = self.params.means.len();
        let k = self.params.sh.len().checked_div(n).unwrap_or(1);
        let flat: Vec<f32> = self.params.sh.iter().flatten().copied().collect();
        numpy::ndarray::Array3::from_shape_vec((n, k, 3), flat)
            .map(|a| a.into_pyarray(py))
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// (N,) float32 M ∈ [0, 1].
    #[getter]
    fn motion_prob<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.motion_prob.clone().into_pyarray(py)
    }

    /// (N,) bool dynamic labels (M > τ) after the last MP update.
    #[getter]
    fn dynamic<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.dynamic.clone().into_pyarray(py)
    }

    #[getter]
    fn uncertainty<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.uncertainty.clone().into_pyarray(py)
    }

    /// (N,) uint32 keyframe each Gaussian was created at.
    #[getter]
    fn origin_keyframe<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        self.origin_keyframe.clone().into_pyarray(py)
    }

    /// (N, 2) uint32 pixel (u, v) it was seeded from.
    #[getter]
    fn origin_pixel<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<u32>> {
        rows(py, &self.origin_pixel)
    }

    fn __repr__(&self) -> String {
        format!("GaussianMapView({} Gaussians)", self.params.means.len())
    }
}

impl PyTracker {
    /// The map's Gaussians with M (the static map under the mapping rule unless `static_only`
    /// is false).
    fn map_gaussians(&self, static_only: bool) -> dags_core::raster::Gaussians {
        self.locked().map_gaussians(static_only)
    }

    /// The pipeline for a `&self` call (a poisoned lock is taken over: the pipeline holds no
    /// invariant a panic elsewhere could have broken halfway).
    fn locked(&self) -> std::sync::MutexGuard<'_, SlamPipeline> {
        self.pipeline
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// Map-model configuration (`configs/map.yaml`): feature-MP source, t* baseline, keyframe
/// image retention, seeding.
#[pyclass(name = "MapConfig", module = "dags_slam._core", from_py_object)]
#[derive(Clone)]
pub struct PyMapConfig {
    pub inner: MapConfig,
}

#[pymethods]
impl PyMapConfig {
    /// The defaults (identical to `configs/map.yaml`).
    #[new]
    fn new() -> Self {
        Self {
            inner: MapConfig::default(),
        }
    }

    /// Reads and validates a YAML file (errors name the file and the field).
    #[staticmethod]
    fn from_yaml(path: std::path::PathBuf) -> PyResult<Self> {
        Ok(Self {
            inner: MapConfig::from_yaml_file(&path).map_err(to_py)?,
        })
    }

    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_yaml_str(text: &str, origin: &str) -> PyResult<Self> {
        Ok(Self {
            inner: MapConfig::from_yaml_str(text, origin).map_err(to_py)?,
        })
    }

    fn to_yaml(&self) -> PyResult<String> {
        self.inner.to_yaml_string().map_err(to_py)
    }

    /// The value at a dotted path, e.g. `"feature_mp"` or `"images.window"`.
    fn get(&self, py: Python<'_>, key: &str) -> PyResult<Py<PyAny>> {
        config_tree::get_path(py, &self.inner, "map config", key)
    }

    /// Sets the value at a dotted path; the result is validated.
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner = config_tree::set_path(
            &self.inner,
            "map config",
            key,
            value,
            None,
            |c: &MapConfig| c.validate().map_err(to_py),
        )?;
        Ok(())
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!("MapConfig({:?})", self.inner)
    }
}

/// F = K⁻ᵀ [t]ₓ R K⁻¹ for (R, t) = camera2_from_camera1 (4, 4).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn fundamental_from_pose<'py>(
    py: Python<'py>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    camera2_from_camera1: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let cam = camera(fx, fy, cx, cy, 1, 1)?;
    let rel = pose_from_array("camera2_from_camera1", camera2_from_camera1)?;
    let f = epipolar::fundamental_from_pose(&cam, &cam, &rel).map_err(to_py)?;
    Ok(Array2::from_shape_fn((3, 3), |(r, c)| f[(r, c)]).into_pyarray(py))
}

type RansacF<'py> = Option<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>)>;

/// RANSAC 8-point F from matches uv1, uv2 (N, 2): (F (3, 3), inliers (N,)) or None.
#[pyfunction]
#[pyo3(signature = (uv1, uv2, threshold_px = 1.0, iterations = None, seed = None))]
fn fundamental_ransac<'py>(
    py: Python<'py>,
    uv1: &Bound<'py, PyAny>,
    uv2: &Bound<'py, PyAny>,
    threshold_px: f64,
    iterations: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
) -> PyResult<RansacF<'py>> {
    // Defaults 200 and 0 (taken as objects so that a negative value is a named ValueError).
    let iterations = iterations.map_or(Ok(200), |v| usize_arg(v, "iterations", 1))?;
    let seed = seed.map_or(Ok(0), |v| u64_arg(v, "seed"))?;
    let p1 = uv_rows("uv1", uv1)?;
    let p2 = uv_rows("uv2", uv2)?;
    let cfg = EpipolarConfig {
        ransac_threshold_px: threshold_px,
        ransac_iterations: iterations,
        ..EpipolarConfig::default()
    };
    let out = py
        .detach(|| epipolar::ransac_fundamental(&p1, &p2, &cfg, seed))
        .map_err(to_py)?;
    Ok(out.map(|(f, inl)| {
        (
            Array2::from_shape_fn((3, 3), |(r, c)| f[(r, c)]).into_pyarray(py),
            Array1::from_vec(inl).into_pyarray(py),
        )
    }))
}

type Verdicts<'py> = (
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray1<bool>>,
    &'static str,
);

/// Per-Gaussian epipolar verification (paper §C): gaussian_ids (N,), uv1/uv2 (N, 2) matches
/// between frame 1 and frame 2, depth1 (N,) metres at uv1 (NaN or 0 = missing). Returns
/// (ids, median distance px, match count, is_static, method) per distinct id.
#[pyfunction]
#[pyo3(signature = (fx, fy, cx, cy, camera2_from_camera1, gaussian_ids, uv1, uv2, depth1 = None,
    threshold_px = 1.0, min_baseline_m = 0.01, fundamental = None))]
#[allow(clippy::too_many_arguments)]
fn epipolar_verify<'py>(
    py: Python<'py>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    camera2_from_camera1: &Bound<'py, PyAny>,
    gaussian_ids: &Bound<'py, PyAny>,
    uv1: &Bound<'py, PyAny>,
    uv2: &Bound<'py, PyAny>,
    depth1: Option<&Bound<'py, PyAny>>,
    threshold_px: f64,
    min_baseline_m: f64,
    fundamental: Option<&Bound<'py, PyAny>>,
) -> PyResult<Verdicts<'py>> {
    let cam = camera(fx, fy, cx, cy, 1, 1)?;
    let rel = pose_from_array("camera2_from_camera1", camera2_from_camera1)?;
    let gaussian_ids = array_arg::<u64, Ix1>(gaussian_ids, "gaussian_ids", "(N,)")?;
    let ids = gaussian_ids.as_array();
    let p1 = uv_rows("uv1", uv1)?;
    let p2 = uv_rows("uv2", uv2)?;
    let depth1 = optional_array_arg::<f64, Ix1>(depth1, "depth1", "(N,)")?;
    let fundamental = optional_array_arg::<f64, Ix2>(fundamental, "fundamental", "(3, 3)")?;
    let n = ids.len();
    if p1.len() != n || p2.len() != n {
        return Err(PyValueError::new_err(format!(
            "uv1/uv2: expected {n} rows (as gaussian_ids), got {} and {}",
            p1.len(),
            p2.len()
        )));
    }
    let depths: Vec<Option<f64>> = match &depth1 {
        Some(d) => {
            let d = d.as_array();
            if d.len() != n {
                return Err(shape_error("depth1", &format!("({n},)"), d.shape()));
            }
            d.iter()
                .map(|&z| (z.is_finite() && z > 0.0).then_some(z))
                .collect()
        }
        None => vec![None; n],
    };
    let f: Option<Matrix3<f64>> = match &fundamental {
        Some(a) => {
            let m = a.as_array();
            if m.shape() != [3, 3] {
                return Err(shape_error("fundamental", "(3, 3)", m.shape()));
            }
            Some(Matrix3::from_fn(|r, c| m[[r, c]]))
        }
        None => None,
    };
    let obs: Vec<GaussianObservation> = (0..n)
        .map(|i| GaussianObservation {
            gaussian_id: ids[i],
            uv1: p1[i],
            uv2: p2[i],
            depth1: depths[i],
        })
        .collect();
    let cfg = EpipolarConfig {
        threshold_px,
        min_baseline_m,
        ..EpipolarConfig::default()
    };
    let v = py
        .detach(|| epipolar::verify_gaussians(&cam, &rel, &obs, f.as_ref(), &cfg))
        .map_err(to_py)?;
    let method = match v.method {
        VerificationMethod::Epipolar => "epipolar",
        VerificationMethod::DepthTransfer => "depth_transfer",
    };
    Ok((
        Array1::from_iter(v.verdicts.iter().map(|x| x.gaussian_id)).into_pyarray(py),
        Array1::from_iter(v.verdicts.iter().map(|x| x.median_distance_px)).into_pyarray(py),
        Array1::from_iter(v.verdicts.iter().map(|x| x.n_matches as u64)).into_pyarray(py),
        Array1::from_iter(v.verdicts.iter().map(|x| x.is_static)).into_pyarray(py),
        method,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTrackingConfig>()?;
    m.add_class::<PyTracker>()?;
    m.add_class::<PyMapConfig>()?;
    crate::mapping::register(m)?;
    m.add_class::<PyKeyframe>()?;
    m.add_class::<PyGaussianMapView>()?;
    m.add_class::<PyMemoryReport>()?;
    m.add_function(wrap_pyfunction!(fundamental_from_pose, m)?)?;
    m.add_function(wrap_pyfunction!(fundamental_ransac, m)?)?;
    m.add_function(wrap_pyfunction!(epipolar_verify, m)?)?;
    Ok(())
}
