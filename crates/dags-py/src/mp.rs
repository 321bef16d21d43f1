//! Motion-probability bindings: `MpConfig` (YAML in and out, dotted-path get/set), `MpEngine`
//! (per-Gaussian MP state and the per-keyframe update on numpy arrays, GIL released) and
//! `MpScheduler` (semantic-on-demand decisions with their log).

use dags_core::mp::{
    self, FeatureObservation, GaussianViews, InstanceInfo, InstancePrior, KeyframeInput, MpConfig,
    MpState, MpWorkspace, Scheduler,
};
use numpy::ndarray::{Ix1, Ix2};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::config_tree;
use crate::errors::{
    array_arg, optional_array_arg, shape_error, to_py, u32_arg, unit_interval_arg, usize_arg,
};

/// Configuration of the MP engine and scheduler (SPEC defaults; `configs/mp.yaml`).
#[pyclass(name = "MpConfig", module = "dags_slam._core", from_py_object)]
#[derive(Clone)]
pub struct PyMpConfig {
    pub inner: MpConfig,
}

#[pymethods]
impl PyMpConfig {
    /// The SPEC defaults (identical to `configs/mp.yaml`).
    #[new]
    fn new() -> Self {
        Self {
            inner: MpConfig::default(),
        }
    }

    /// Reads and validates a YAML file; missing fields keep the defaults, unknown fields and
    /// out-of-range values raise ValueError naming the field.
    #[staticmethod]
    fn from_yaml(path: std::path::PathBuf) -> PyResult<Self> {
        Ok(Self {
            inner: MpConfig::from_yaml_file(&path).map_err(to_py)?,
        })
    }

    /// Parses and validates YAML text; `origin` names the source in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_yaml_str(text: &str, origin: &str) -> PyResult<Self> {
        Ok(Self {
            inner: MpConfig::from_yaml_str(text, origin).map_err(to_py)?,
        })
    }

    /// The whole configuration as YAML text.
    fn to_yaml(&self) -> PyResult<String> {
        self.inner.to_yaml_string().map_err(to_py)
    }

    /// The value at a dotted path, e.g. `"temporal.alpha_min"` or `"scheduler"` (a dict).
    fn get(&self, py: Python<'_>, key: &str) -> PyResult<Py<PyAny>> {
        config_tree::get_path(py, &self.inner, "mp config", key)
    }

    /// Sets the value at a dotted path; the result is validated (ValueError naming the field
    /// on a wrong type or range, KeyError on an unknown field).
    fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner = config_tree::set_path(
            &self.inner,
            "mp config",
            key,
            value,
            Some("semantic.class_overrides."),
            |c: &MpConfig| c.validate().map_err(to_py),
        )?;
        Ok(())
    }

    /// μ(cls) of MP_ins for a 0-based COCO class id: the class override or the class's
    /// motion-group value from `semantic`; class −1 and ids outside the table take
    /// `semantic.unknown_class`.
    fn class_prior(&self, class_id: i32) -> f32 {
        self.inner.semantic.class_prior(class_id)
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!("MpConfig({:?})", self.inner)
    }
}

/// Instance table as Python passes it: instance id → (COCO class id, confidence).
pub type InstanceTable = std::collections::BTreeMap<u16, (i32, f32)>;

/// An [`InstancePrior`] from an (H, W) uint16 id image and its table (both or neither).
pub fn instance_prior_arg(
    instance_ids: Option<&Bound<'_, PyAny>>,
    instances: Option<InstanceTable>,
    width: usize,
    height: usize,
) -> PyResult<Option<InstancePrior>> {
    let instance_ids = optional_array_arg::<u16, Ix2>(
        instance_ids,
        "instance_ids",
        &format!("({height}, {width})"),
    )?;
    match (instance_ids, instances) {
        (None, None) => Ok(None),
        (Some(ids), table) => {
            let a = ids.as_array();
            if a.shape() != [height, width] {
                return Err(shape_error(
                    "instance_ids",
                    &format!("({height}, {width})"),
                    a.shape(),
                ));
            }
            let flat: Vec<u16> = a.iter().copied().collect();
            let table: Vec<(u16, InstanceInfo)> = table
                .unwrap_or_default()
                .into_iter()
                .map(|(id, (class_id, confidence))| {
                    (
                        id,
                        InstanceInfo {
                            class_id,
                            confidence,
                        },
                    )
                })
                .collect();
            Ok(Some(
                InstancePrior::new(width, height, &flat, &table).map_err(to_py)?,
            ))
        }
        (None, Some(_)) => Err(PyValueError::new_err(
            "instances given without instance_ids",
        )),
    }
}

/// Per-Gaussian MP state and the per-keyframe update.
#[pyclass(name = "MpEngine", module = "dags_slam._core")]
pub struct PyMpEngine {
    config: MpConfig,
    state: MpState,
    /// Scratch memory reused across updates (no effect on results).
    workspace: MpWorkspace,
}

fn f32_pairs(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f32; 2]>> {
    let a: PyReadonlyArray2<'_, f32> = array_arg::<f32, Ix2>(obj, name, "(N, 2)")?;
    let v = a.as_array();
    if v.ncols() != 2 {
        return Err(shape_error(name, "(N, 2)", v.shape()));
    }
    Ok(v.rows().into_iter().map(|r| [r[0], r[1]]).collect())
}

#[pymethods]
impl PyMpEngine {
    /// State for `num_gaussians` Gaussians at M = `temporal.initial_motion_prob`.
    #[new]
    fn new(config: PyMpConfig, num_gaussians: &Bound<'_, PyAny>) -> PyResult<Self> {
        let n = usize_arg(num_gaussians, "num_gaussians", 0)?;
        let state = MpState::new(n, config.inner.temporal.initial_motion_prob).map_err(to_py)?;
        Ok(Self {
            config: config.inner,
            state,
            workspace: MpWorkspace::new(),
        })
    }

    /// One keyframe's MP update. `gaussian_uv` (N, 2) float32 level-0 pixels, `visible` (N,)
    /// bool; `feature_uv` (F, 2) float32, `feature_level` (F,) uint8, `feature_error` (F,)
    /// float32 e(p) in pixels (NaN = no match in t*); `instance_ids` (H, W) uint16 (0 =
    /// background) with `instances` {id: (coco_class_id, confidence)}, or None for no prior.
    /// Returns a dict: keyframe, tau, median_uncertainty, visible, observed, visible_dynamic,
    /// flip_ratio (None when undefined), feature_mp (F,) float32.
    #[pyo3(signature = (gaussian_uv, visible, feature_uv, feature_level, feature_error,
        image_width, image_height, instance_ids=None, instances=None, prior_refreshed=true))]
    #[allow(clippy::too_many_arguments)]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        gaussian_uv: &Bound<'py, PyAny>,
        visible: &Bound<'py, PyAny>,
        feature_uv: &Bound<'py, PyAny>,
        feature_level: &Bound<'py, PyAny>,
        feature_error: &Bound<'py, PyAny>,
        image_width: &Bound<'py, PyAny>,
        image_height: &Bound<'py, PyAny>,
        instance_ids: Option<&Bound<'py, PyAny>>,
        instances: Option<InstanceTable>,
        prior_refreshed: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let image_width = usize_arg(image_width, "image_width", 1)?;
        let image_height = usize_arg(image_height, "image_height", 1)?;
        let uv = f32_pairs("gaussian_uv", gaussian_uv)?;
        let visible = array_arg::<bool, Ix1>(visible, "visible", "(N,)")?;
        let visible: Vec<bool> = visible.as_array().iter().copied().collect();
        let fuv = f32_pairs("feature_uv", feature_uv)?;
        let feature_level = array_arg::<u8, Ix1>(feature_level, "feature_level", "(F,)")?;
        let feature_error = array_arg::<f32, Ix1>(feature_error, "feature_error", "(F,)")?;
        let levels = feature_level.as_array();
        let errors = feature_error.as_array();
        if levels.len() != fuv.len() || errors.len() != fuv.len() {
            return Err(PyValueError::new_err(format!(
                "feature_level ({}) and feature_error ({}) must have one entry per feature_uv \
                 row ({})",
                levels.len(),
                errors.len(),
                fuv.len()
            )));
        }
        let features: Vec<FeatureObservation> = fuv
            .iter()
            .zip(levels.iter().zip(errors.iter()))
            .map(|(uv, (&level, &e))| FeatureObservation {
                uv: *uv,
                level,
                reprojection_error: (!e.is_nan()).then_some(e),
            })
            .collect();
        let prior = instance_prior_arg(instance_ids, instances, image_width, image_height)?;
        let config = &self.config;
        let state = &mut self.state;
        let workspace = &mut self.workspace;
        let report = py
            .detach(|| {
                mp::update_with_workspace(
                    config,
                    state,
                    &KeyframeInput {
                        image_width,
                        image_height,
                        features: &features,
                        prior: prior.as_ref(),
                        prior_refreshed,
                        gaussians: GaussianViews {
                            uv: &uv,
                            visible: &visible,
                        },
                    },
                    workspace,
                )
            })
            .map_err(to_py)?;
        let d = PyDict::new(py);
        d.set_item("keyframe", report.keyframe)?;
        d.set_item("tau", report.tau)?;
        d.set_item("median_uncertainty", report.median_uncertainty)?;
        d.set_item("visible", report.visible)?;
        d.set_item("observed", report.observed)?;
        d.set_item("visible_dynamic", report.visible_dynamic)?;
        d.set_item("flip_ratio", report.flip_ratio)?;
        let fm: Vec<f32> = report.features.iter().map(|f| f.m).collect();
        d.set_item("feature_mp", fm.into_pyarray(py))?;
        Ok(d)
    }

    /// Number of Gaussians.
    fn __len__(&self) -> usize {
        self.state.len()
    }

    /// Appends `n` Gaussians with M = `motion_prob` in [0, 1] (mapping densified).
    fn extend(&mut self, n: &Bound<'_, PyAny>, motion_prob: f64) -> PyResult<()> {
        let n = usize_arg(n, "n", 0)?;
        let m = unit_interval_arg("motion_prob", motion_prob)?;
        self.state.extend(n, m as f32).map_err(to_py)
    }

    /// Keeps the Gaussians where `keep` (N,) bool is true (mapping pruned).
    fn retain(&mut self, keep: &Bound<'_, PyAny>) -> PyResult<()> {
        let keep = array_arg::<bool, Ix1>(keep, "keep", "(N,)")?;
        let keep: Vec<bool> = keep.as_array().iter().copied().collect();
        self.state.retain(&keep).map_err(to_py)
    }

    /// M (N,) float32 (a copy).
    #[getter]
    fn motion_prob<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.state.motion_prob.clone().into_pyarray(py)
    }

    /// Replaces M; values must lie in [0, 1].
    #[setter]
    fn set_motion_prob(&mut self, values: &Bound<'_, PyAny>) -> PyResult<()> {
        let values = array_arg::<f32, Ix1>(values, "motion_prob", "(N,)")?;
        let v = values.as_array();
        if v.len() != self.state.len() {
            return Err(shape_error(
                "motion_prob",
                &format!("({},)", self.state.len()),
                v.shape(),
            ));
        }
        if let Some(i) = v.iter().position(|m| !(0.0..=1.0).contains(m)) {
            return Err(PyValueError::new_err(format!(
                "motion_prob[{i}] = {} is outside [0, 1]",
                v[i]
            )));
        }
        self.state.motion_prob = v.iter().copied().collect();
        Ok(())
    }

    /// Ũ (N,) float32 at each Gaussian's last visible keyframe.
    #[getter]
    fn uncertainty<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.state.uncertainty.clone().into_pyarray(py)
    }

    /// α' (N,) float32 of each Gaussian's last observation.
    #[getter]
    fn alpha<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.state.alpha.clone().into_pyarray(py)
    }

    /// Last observation M̂ (N,) float32 (NaN before the first).
    #[getter]
    fn last_observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.state.last_observation.clone().into_pyarray(py)
    }

    /// Dynamic labels M > τ (N,) bool.
    #[getter]
    fn dynamic<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.state.dynamic.clone().into_pyarray(py)
    }

    /// The engine's configuration (a copy).
    #[getter]
    fn config(&self) -> PyMpConfig {
        PyMpConfig {
            inner: self.config.clone(),
        }
    }
}

/// Semantic-on-demand scheduler (policy and thresholds from the config's `scheduler`).
#[pyclass(name = "MpScheduler", module = "dags_slam._core")]
pub struct PyMpScheduler {
    inner: Scheduler,
}

pub(crate) fn decision_dict<'py>(
    py: Python<'py>,
    d: &mp::Decision,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("keyframe", d.keyframe)?;
    out.set_item("score", d.score)?;
    out.set_item("u_bar", d.u_bar)?;
    out.set_item("r_t", d.r_t)?;
    out.set_item("staleness", d.staleness)?;
    out.set_item("keyframes_since_refresh", d.keyframes_since_refresh)?;
    out.set_item("segment", d.segment)?;
    let reason = serde_norway::to_string(&d.reason)
        .map(|s| s.trim().to_string())
        .unwrap_or_default();
    out.set_item("reason", reason)?;
    Ok(out)
}

#[pymethods]
impl PyMpScheduler {
    #[new]
    fn new(config: PyMpConfig) -> Self {
        Self {
            inner: Scheduler::new(config.inner.scheduler),
        }
    }

    /// Decision for a keyframe from Ū of the last MP update (None without MP), R_t and the
    /// last update's staleness signal (None: not known).
    #[pyo3(signature = (keyframe, u_bar, r_t, staleness = None))]
    fn decide<'py>(
        &mut self,
        py: Python<'py>,
        keyframe: &Bound<'py, PyAny>,
        u_bar: Option<f64>,
        r_t: f64,
        staleness: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let keyframe = u32_arg(keyframe, "keyframe", 0)?;
        let u_bar = u_bar.map(|u| unit_interval_arg("u_bar", u)).transpose()?;
        let r_t = unit_interval_arg("r_t", r_t)?;
        let staleness = staleness
            .map(|s| unit_interval_arg("staleness", s))
            .transpose()?;
        let d = self
            .inner
            .decide(
                keyframe,
                u_bar.map(|u| u as f32),
                r_t as f32,
                staleness.map(|s| s as f32),
            )
            .map_err(to_py)?;
        decision_dict(py, &d)
    }

    /// Segmentation calls so far.
    #[getter]
    fn calls(&self) -> u32 {
        self.inner.calls()
    }

    /// Every decision so far, as dicts.
    fn decisions<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner
            .decisions()
            .iter()
            .map(|d| decision_dict(py, d))
            .collect()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMpConfig>()?;
    m.add_class::<PyMpEngine>()?;
    m.add_class::<PyMpScheduler>()?;
    Ok(())
}
