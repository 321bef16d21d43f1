//! System bindings: `SystemConfig` and `System`, the three-stage engine of
//! `dags_core::system` (tracking, semantic and mapping threads, or serialised). A Python
//! callable serves the segmentation requests from the semantic thread, taking the GIL only
//! for that call; every blocking call here releases the GIL.

use std::sync::Mutex;

use dags_core::mp::InstancePrior;
use dags_core::system::{
    FrameData, SegmentationRequest, Segmenter, System, SystemConfig, SystemEvent,
};
use dags_core::system::{FrontState, Session};
use dags_core::CoreError;
use numpy::ndarray::{Array3, Ix2, Ix3};
use numpy::{IntoPyArray, PyUntypedArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{array_arg, shape_error, to_py};
use crate::mapping::{report_dict, PyMappingConfig};
use crate::mp::{decision_dict, instance_prior_arg, InstanceTable, PyMpConfig};
use crate::tracking::PyGaussianMapView;
use crate::tracking::{
    fill_frame_result, mp_report_dict, pipeline_arg, pose_from_array, pose_to_array, PyMapConfig,
    PyTracker, PyTrackingConfig,
};

/// System scheduling (`configs/system.yaml`): `mode` (concurrent | deterministic),
/// `max_mapping_queue`, `input_queue`, `backlog_iterations`, `wait_for_segmentation`,
/// `deterministic_iterations_per_frame`.
#[pyclass(name = "SystemConfig", module = "dags_slam._core", from_py_object)]
#[derive(Clone)]
pub struct PySystemConfig {
    pub inner: SystemConfig,
}

crate::config_methods!(
    PySystemConfig,
    SystemConfig,
    "system config",
    "SystemConfig"
);

/// A Python callable `segment(frame_index, timestamp, rgb) -> (instance_ids, instances)` or
/// None (no instance), called from the semantic thread.
struct PySegmenter {
    callable: Py<PyAny>,
}

fn segmenter_error(py: Python<'_>, frame: usize, e: PyErr) -> CoreError {
    let kind = e
        .get_type(py)
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "Exception".into());
    CoreError::Stage {
        stage: format!("segmenter (frame {frame})"),
        reason: format!("{kind}: {}", e.value(py)),
    }
}

impl Segmenter for PySegmenter {
    fn segment(
        &mut self,
        request: &SegmentationRequest<'_>,
    ) -> dags_core::CoreResult<InstancePrior> {
        let (w, h) = (request.width, request.height);
        Python::attach(|py| {
            let fail = |e: PyErr| segmenter_error(py, request.frame_index, e);
            let rgb = Array3::from_shape_vec((h, w, 3), request.rgb.to_vec()).map_err(|e| {
                CoreError::Shape {
                    what: "segmentation request rgb".into(),
                    expected: format!("{h}x{w}x3"),
                    got: e.to_string(),
                }
            })?;
            let out = self
                .callable
                .call1(
                    py,
                    (request.frame_index, request.timestamp, rgb.into_pyarray(py)),
                )
                .map_err(fail)?;
            let out = out.bind(py);
            let prior = if out.is_none() {
                None
            } else {
                let (ids, table): (Bound<'_, PyAny>, Option<InstanceTable>) =
                    out.extract().map_err(|e: PyErr| {
                        fail(PyErr::new::<pyo3::exceptions::PyTypeError, _>(format!(
                            "must return (instance_ids, instances) or None: {e}"
                        )))
                    })?;
                instance_prior_arg(
                    Some(&ids),
                    table.or_else(|| Some(InstanceTable::new())),
                    w,
                    h,
                )
                .map_err(fail)?
            };
            match prior {
                Some(p) => Ok(p),
                None => InstancePrior::new(w, h, &vec![0; w * h], &[]),
            }
        })
    }
}

/// The DAGS-SLAM system (tracking, semantic and mapping stages) for one RGB-D camera. See
/// `_core.pyi` and `dags_slam.System` (the Python front door).
#[pyclass(name = "System", module = "dags_slam._core")]
pub struct PySystem {
    /// None once finished.
    system: Mutex<Option<System>>,
    width: usize,
    height: usize,
    deterministic: bool,
}

fn finished_error() -> PyErr {
    PyRuntimeError::new_err("the system was finished; start a new one")
}

fn event_dict<'py>(py: Python<'py>, event: &SystemEvent) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match event {
        SystemEvent::Tracked(t) => {
            d.set_item("event", "tracked")?;
            d.set_item("index", t.index)?;
            fill_frame_result(py, &d, &t.result)?;
            d.set_item("keyframe_id", t.keyframe)?;
            match &t.reference {
                Some((id, pose)) => {
                    d.set_item("reference_keyframe", id)?;
                    d.set_item(
                        "camera_from_reference",
                        pose_to_array(pose).into_pyarray(py),
                    )?;
                }
                None => {
                    d.set_item("reference_keyframe", py.None())?;
                    d.set_item("camera_from_reference", py.None())?;
                }
            }
            match &t.decision {
                Some(dec) => d.set_item("decision", decision_dict(py, dec)?)?,
                None => d.set_item("decision", py.None())?,
            }
            d.set_item("segmentation_requested", t.segmentation_requested)?;
            d.set_item("prior_frame", t.prior_frame)?;
            d.set_item("track_ms", t.track_ms)?;
        }
        SystemEvent::Mapped(m) => {
            d.set_item("event", "mapped")?;
            d.set_item("index", m.frame_index)?;
            d.set_item("keyframe_id", m.keyframe)?;
            d.set_item("segmentation_ms", m.segmentation_ms)?;
            d.set_item(
                "segmentation_error",
                m.segmentation_error.as_ref().map(|e| e.to_string()),
            )?;
            match &m.mp {
                Some(Ok(r)) => d.set_item("mp", mp_report_dict(py, r)?)?,
                Some(Err(e)) => d.set_item("mp_error", e.to_string())?,
                None => {}
            }
            match &m.mapping {
                Some(Ok(r)) => d.set_item("mapping", report_dict(py, r)?)?,
                Some(Err(e)) => d.set_item("mapping_error", e.to_string())?,
                None => {}
            }
            d.set_item("u_bar", m.u_bar)?;
            d.set_item("mp_ms", m.mp_ms)?;
            d.set_item("carved", m.carved)?;
            d.set_item("mapping_queue", m.mapping_queue)?;
            d.set_item("stopped_early", m.stopped_early)?;
            d.set_item("latency_ms", m.latency_ms)?;
        }
        SystemEvent::FrameFailed { index, error } => {
            d.set_item("event", "failed")?;
            d.set_item("index", index)?;
            d.set_item("error", error.to_string())?;
        }
    }
    Ok(d)
}

fn events_list<'py>(py: Python<'py>, events: &[SystemEvent]) -> PyResult<Bound<'py, PyList>> {
    let list = PyList::empty(py);
    for e in events {
        list.append(event_dict(py, e)?)?;
    }
    Ok(list)
}

#[pymethods]
impl PySystem {
    #[new]
    #[pyo3(signature = (fx, fy, cx, cy, width, height, config = None, map_config = None,
        mp_config = None, mapping_config = None, system_config = None, segmenter = None))]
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
        system_config: Option<PySystemConfig>,
        segmenter: Option<Py<PyAny>>,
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
        Self::started(pipeline, FrontState::default(), system_config, segmenter)
    }

    /// Whether stages run serialised (the deterministic mode).
    #[getter]
    fn deterministic(&self) -> bool {
        self.deterministic
    }

    /// Feeds frame `index`: rgb (H, W, 3) uint8, depth (H, W) float32 metres (0 = missing),
    /// `camera_from_world` (4, 4) a known pose or None. Deterministic mode processes it
    /// before returning; concurrent mode queues it. The GIL is released meanwhile. Raises
    /// ValueError on wrong shapes, RuntimeError when a stage has stopped (the error says
    /// which); a frame that cannot be tracked is reported by `poll` as a `failed` event.
    #[pyo3(signature = (index, timestamp, rgb, depth, camera_from_world = None))]
    fn push(
        &self,
        py: Python<'_>,
        index: usize,
        timestamp: f64,
        rgb: &Bound<'_, PyAny>,
        depth: &Bound<'_, PyAny>,
        camera_from_world: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let (w, h) = (self.width, self.height);
        let known = camera_from_world
            .map(|p| pose_from_array("camera_from_world", p))
            .transpose()?;
        let rgb = array_arg::<u8, Ix3>(rgb, "rgb", &format!("({h}, {w}, 3)"))?;
        let depth = array_arg::<f32, Ix2>(depth, "depth", &format!("({h}, {w})"))?;
        if rgb.shape() != [h, w, 3] {
            return Err(shape_error("rgb", &format!("({h}, {w}, 3)"), rgb.shape()));
        }
        if depth.shape() != [h, w] {
            return Err(shape_error("depth", &format!("({h}, {w})"), depth.shape()));
        }
        let frame = FrameData {
            index,
            timestamp,
            rgb: rgb.as_array().iter().copied().collect(),
            depth: depth.as_array().iter().copied().collect(),
            known_camera_from_world: known,
        };
        let slot = &self.system;
        py.detach(|| {
            let mut guard = slot
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            match guard.as_mut() {
                Some(s) => s
                    .push(frame)
                    .map_err(|e| PyRuntimeError::new_err(e.to_string())),
                None => Err(finished_error()),
            }
        })
    }

    /// The events since the last call, as dicts with `event` = "tracked" (a frame's
    /// tracking result, its reference keyframe and the scheduler's decision), "mapped" (a
    /// keyframe's segmentation, MP update and mapping report) or "failed" (`error`).
    fn poll<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let events = {
            let mut guard = self
                .system
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            guard.as_mut().ok_or_else(finished_error)?.poll()
        };
        events_list(py, &events)
    }

    /// Gaussians and keyframes in the map now, and τ (read under the map's lock).
    fn map_counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let slot = &self.system;
        let (g, k, tau) = py.detach(|| {
            let guard = slot
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            guard
                .as_ref()
                .map(|s| s.with_map(|m, tau| (m.gaussians.len(), m.keyframes.len(), tau)))
                .ok_or_else(finished_error)
        })?;
        let d = PyDict::new(py);
        d.set_item("gaussians", g)?;
        d.set_item("keyframes", k)?;
        d.set_item("tau", tau)?;
        Ok(d)
    }

    /// A copy of the Gaussian map now (means, M, ...; read under the map's lock), for live
    /// views while the run goes on.
    fn gaussian_map(&self, py: Python<'_>) -> PyResult<PyGaussianMapView> {
        let slot = &self.system;
        py.detach(|| {
            let guard = slot
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            guard
                .as_ref()
                .map(|s| s.with_map(|m, _| PyGaussianMapView::from_core(&m.gaussians)))
                .ok_or_else(finished_error)
        })
    }

    /// Ends input and waits for every queued frame and keyframe (GIL released). Returns
    /// (tracker, remaining events, stats, scheduler decisions); the tracker holds the map for
    /// queries (render, gaussian_map, keyframes, write_ply, refine_map). Raises RuntimeError
    /// when a stage failed.
    #[allow(clippy::type_complexity)]
    fn finish<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        PyTracker,
        Bound<'py, PyList>,
        Bound<'py, PyDict>,
        Bound<'py, PyList>,
    )> {
        let system = self
            .system
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take()
            .ok_or_else(finished_error)?;
        let finished = py
            .detach(|| system.finish())
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let events = events_list(py, &finished.events)?;
        let s = &finished.stats;
        let stats = PyDict::new(py);
        stats.set_item("frames", s.frames)?;
        stats.set_item("keyframes", s.keyframes)?;
        stats.set_item("segmentation_calls", s.segmentation_calls)?;
        stats.set_item("segmentation_ms", s.segmentation_ms)?;
        stats.set_item("max_mapping_queue", s.max_mapping_queue)?;
        stats.set_item("cut_keyframes", s.cut_keyframes)?;
        stats.set_item("rerendered_iterations", s.rerendered_iterations)?;
        let decisions = PyList::empty(py);
        for d in &finished.decisions {
            decisions.append(decision_dict(py, d)?)?;
        }
        Ok((
            PyTracker::from_finished(finished.pipeline, finished.front, finished.stats),
            events,
            stats,
            decisions,
        ))
    }

    /// A system continuing a saved session (`Tracker.save_session`): its tracker, map, MP,
    /// mapping, scheduler and prior state; the subsystem configs are the saved ones, the
    /// system config (mode, queues) is `system_config`. Returns (system, the session's extra
    /// bytes). Errors name the file (missing, not a session, another format version,
    /// truncated).
    #[staticmethod]
    #[pyo3(signature = (path, system_config = None, segmenter = None))]
    fn load(
        py: Python<'_>,
        path: std::path::PathBuf,
        system_config: Option<PySystemConfig>,
        segmenter: Option<Py<PyAny>>,
    ) -> PyResult<(Self, Vec<u8>)> {
        let mut session = py.detach(|| Session::read(&path)).map_err(to_py)?;
        let extra = std::mem::take(&mut session.extra);
        let (pipeline, front, _) = session.into_pipeline().map_err(to_py)?;
        Ok((
            Self::started(pipeline, front, system_config, segmenter)?,
            extra,
        ))
    }
}

impl PySystem {
    /// The engine started on `pipeline`, continuing `front` (default: a fresh run).
    fn started(
        pipeline: dags_core::pipeline::SlamPipeline,
        front: FrontState,
        system_config: Option<PySystemConfig>,
        segmenter: Option<Py<PyAny>>,
    ) -> PyResult<Self> {
        let camera = *pipeline.tracker().camera();
        let system_config = system_config.map(|c| c.inner).unwrap_or_default();
        let deterministic = system_config.mode == dags_core::system::ExecutionMode::Deterministic;
        let segmenter =
            segmenter.map(|callable| Box::new(PySegmenter { callable }) as Box<dyn Segmenter>);
        let system = System::resume(
            pipeline,
            front,
            segmenter,
            system_config,
            Some(crate::heap::release_free_pages),
        )
        .map_err(to_py)?;
        Ok(Self {
            system: Mutex::new(Some(system)),
            width: camera.width as usize,
            height: camera.height as usize,
            deterministic,
        })
    }
}

impl Drop for PySystem {
    fn drop(&mut self) {
        // Dropped unfinished: the threads end without the GIL held (the semantic thread may
        // be waiting for it).
        let system = self
            .system
            .get_mut()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        if let Some(system) = system {
            Python::attach(|py| py.detach(move || drop(system)));
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySystemConfig>()?;
    m.add_class::<PySystem>()?;
    Ok(())
}
