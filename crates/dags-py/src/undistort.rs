//! Undistortion bindings: `Undistorter`, the Brown–Conrady remap table of one camera
//! (`dags_core::geometry::distortion::UndistortMap`), built once per sequence and applied to
//! colour (bilinear), depth and label images (nearest). Arrays are copied in, the GIL is released
//! while Rust remaps.

use std::borrow::Cow;

use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::distortion::{BrownConrady, UndistortMap};
use numpy::ndarray::{Array2, Array3, ArrayD, IxDyn};
use numpy::{
    Element, IntoPyArray, PyArray2, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::errors::to_py;

/// `name` as a contiguous `T` array, or a `ValueError` naming the argument, the dtype wanted and
/// the dtype and shape given.
fn array_arg<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    dtype: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    obj.extract::<PyReadonlyArrayDyn<'py, T>>().map_err(|_| {
        let got = match (obj.getattr("dtype"), obj.getattr("shape")) {
            (Ok(d), Ok(s)) => format!("{} array of shape {}", d, s),
            _ => obj
                .get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "?".into()),
        };
        PyValueError::new_err(format!("{name}: expected a {dtype} numpy array, got {got}"))
    })
}

fn contiguous<'a, T: Element + Copy>(a: &'a PyReadonlyArrayDyn<'_, T>) -> Cow<'a, [T]> {
    match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().iter().copied().collect()),
    }
}

/// Brown–Conrady undistortion of one camera: the remap table is computed once from the
/// distorted camera's K, size and (k1, k2, p1, p2, k3); the undistorted camera has the same K.
#[pyclass(name = "Undistorter", module = "dags_slam._core", frozen)]
pub struct PyUndistorter {
    inner: UndistortMap,
}

impl PyUndistorter {
    fn size(&self) -> (usize, usize) {
        let cam = self.inner.camera();
        (cam.height as usize, cam.width as usize)
    }

    fn check_shape(&self, name: &str, shape: &[usize], channels: bool) -> PyResult<()> {
        let (h, w) = self.size();
        let ok = if channels {
            shape.len() == 3 && shape[0] == h && shape[1] == w && shape[2] >= 1 || shape == [h, w]
        } else {
            shape == [h, w]
        };
        if ok {
            return Ok(());
        }
        let expected = if channels {
            format!("({h}, {w}, C) or ({h}, {w})")
        } else {
            format!("({h}, {w})")
        };
        Err(PyValueError::new_err(format!(
            "{name}: expected shape {expected}, got {shape:?}"
        )))
    }
}

#[pymethods]
impl PyUndistorter {
    #[new]
    #[pyo3(signature = (fx, fy, cx, cy, width, height, distortion))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: u32,
        height: u32,
        distortion: Vec<f64>,
    ) -> PyResult<Self> {
        let cam = PinholeCamera::new(fx, fy, cx, cy, width, height).map_err(to_py)?;
        let model = BrownConrady::from_slice(&distortion).map_err(to_py)?;
        let inner = py
            .detach(|| UndistortMap::new(&cam, model))
            .map_err(to_py)?;
        Ok(Self { inner })
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.camera().width
    }

    /// Image height in pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.camera().height
    }

    /// The coefficients (k1, k2, p1, p2, k3).
    #[getter]
    fn distortion(&self) -> Vec<f64> {
        self.inner.distortion().coefficients().to_vec()
    }

    /// Undistorted colour image: (H, W, C) or (H, W) uint8, bilinear; 0 where the source is
    /// outside the stored image.
    fn colour<'py>(
        &self,
        py: Python<'py>,
        image: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        let a = array_arg::<u8>(image, "image", "uint8")?;
        let shape = a.shape().to_vec();
        self.check_shape("image", &shape, true)?;
        let channels = if shape.len() == 3 { shape[2] } else { 1 };
        let data = contiguous(&a);
        let map = &self.inner;
        let out = py
            .detach(|| map.remap_colour(&data, channels))
            .map_err(to_py)?;
        let array = ArrayD::from_shape_vec(IxDyn(&shape), out)
            .map_err(|e| PyValueError::new_err(format!("image: {e}")))?;
        Ok(array.into_pyarray(py))
    }

    /// Undistorted depth image: (H, W) float32 metres, nearest source pixel, 0 (invalid) where
    /// the source is outside the image; an invalid source stays invalid.
    fn depth<'py>(
        &self,
        py: Python<'py>,
        depth: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let a = array_arg::<f32>(depth, "depth", "float32")?;
        self.check_shape("depth", a.shape(), false)?;
        let (h, w) = self.size();
        let data = contiguous(&a);
        let map = &self.inner;
        let out = py.detach(|| map.remap_depth(&data)).map_err(to_py)?;
        let array = Array2::from_shape_vec((h, w), out)
            .map_err(|e| PyValueError::new_err(format!("depth: {e}")))?;
        Ok(array.into_pyarray(py))
    }

    /// Undistorted label image (instance ids, masks): (H, W) uint16, nearest source pixel, 0
    /// where the source is outside the image.
    fn labels<'py>(
        &self,
        py: Python<'py>,
        labels: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<u16>>> {
        let a = array_arg::<u16>(labels, "labels", "uint16")?;
        self.check_shape("labels", a.shape(), false)?;
        let (h, w) = self.size();
        let data = contiguous(&a);
        let map = &self.inner;
        let out = py.detach(|| map.remap_labels(&data)).map_err(to_py)?;
        let array = Array2::from_shape_vec((h, w), out)
            .map_err(|e| PyValueError::new_err(format!("labels: {e}")))?;
        Ok(array.into_pyarray(py))
    }

    /// The remap table: (H, W, 2) float32 distorted source (x, y) of every undistorted pixel.
    fn source_map<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f32>> {
        let (h, w) = self.size();
        let (sx, sy) = self.inner.source_coordinates();
        let table = Array3::from_shape_fn((h, w, 2), |(v, u, c)| {
            if c == 0 {
                sx[v * w + u]
            } else {
                sy[v * w + u]
            }
        });
        table.into_dyn().into_pyarray(py)
    }

    fn __repr__(&self) -> String {
        let cam = self.inner.camera();
        format!(
            "Undistorter(fx={}, fy={}, cx={}, cy={}, width={}, height={}, distortion={:?})",
            cam.fx,
            cam.fy,
            cam.cx,
            cam.cy,
            cam.width,
            cam.height,
            self.inner.distortion().coefficients()
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyUndistorter>()
}
