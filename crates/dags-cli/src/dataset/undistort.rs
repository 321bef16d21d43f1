//! Undistortion of a distorted sequence's images (TUM fr1/fr2, BONN, `distortion:` in
//! `intrinsics.yaml`), as `dags_slam.datasets.undistort.FrameUndistorter` does it: the engine's
//! Brown–Conrady remap table (`dags_core::geometry::distortion::UndistortMap`) is built once
//! per sequence from the stored camera's K, size and (k1, k2, p1, p2, k3), exactly as the Python
//! binding `dags_slam._core.Undistorter` builds it, so the pixels are the same. Colour is sampled
//! bilinearly, depth and labels (instance ids, dynamic masks) by nearest neighbour; output pixels
//! whose source lies outside the stored image are 0. The undistorted camera keeps the stored K.

use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::distortion::{BrownConrady, UndistortMap};

use super::intrinsics::Intrinsics;
use crate::error::{EdgeError, EdgeResult};

/// The remap of one distorted camera.
#[derive(Debug, Clone)]
pub struct FrameUndistorter {
    map: UndistortMap,
}

impl FrameUndistorter {
    /// The table of `intrinsics` (which must carry a distortion); `source` (the intrinsics file
    /// or folder-name calibration) prefixes errors about the coefficients.
    pub fn new(intrinsics: &Intrinsics, source: &str) -> EdgeResult<Self> {
        let Some(distortion) = intrinsics.distortion else {
            return Err(EdgeError::invalid("intrinsics", "no distortion to undo"));
        };
        let fail = |err: dags_core::CoreError| EdgeError::invalid(source, err.to_string());
        let camera = PinholeCamera::new(
            intrinsics.fx,
            intrinsics.fy,
            intrinsics.cx,
            intrinsics.cy,
            intrinsics.width,
            intrinsics.height,
        )
        .map_err(fail)?;
        let model = BrownConrady::from_slice(&distortion).map_err(fail)?;
        let map = UndistortMap::new(&camera, model).map_err(fail)?;
        Ok(Self { map })
    }

    /// The engine's table.
    pub fn map(&self) -> &UndistortMap {
        &self.map
    }

    /// H×W×3 `u8` colour, bilinear.
    pub fn rgb(&self, image: &[u8]) -> EdgeResult<Vec<u8>> {
        Ok(self.map.remap_colour(image, 3)?)
    }

    /// H×W `f32` metres, nearest; 0 stays 0.
    pub fn depth(&self, depth: &[f32]) -> EdgeResult<Vec<f32>> {
        Ok(self.map.remap_depth(depth)?)
    }

    /// H×W `u16` ids, nearest.
    pub fn labels(&self, labels: &[u16]) -> EdgeResult<Vec<u16>> {
        Ok(self.map.remap_labels(labels)?)
    }

    /// H×W mask, nearest (Python: `labels(mask.astype(uint16)) > 0`).
    pub fn mask(&self, mask: &[bool]) -> EdgeResult<Vec<bool>> {
        let labels: Vec<u16> = mask.iter().map(|&m| u16::from(m)).collect();
        Ok(self.labels(&labels)?.into_iter().map(|v| v > 0).collect())
    }
}
