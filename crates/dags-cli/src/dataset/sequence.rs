//! RGB-D sequence folders in TUM layout (TUM RGB-D, BONN RGB-D Dynamic, `dags-slam synth`),
//! opened exactly as `dags_slam.datasets.open_sequence` opens them: the same frames, poses,
//! camera, images and error messages.
//!
//! Layout: `rgb.txt`, `depth.txt`, optional `groundtruth.txt`, the image folders they list,
//! optional `intrinsics.yaml`, `masks/`, `dynamic/`, `depth_clean/`, `static/rgb`,
//! `static/depth`, `static/depth_clean`, `static_cloud.ply`.
//!
//! Frames are the colour images that have a depth image: `rgb.txt` and `depth.txt` are
//! associated one-to-one like TUM's `associate.py` (|Δt| < 0.02 s, greedy by time difference,
//! [`super::association`]). A frame's ground-truth pose is the `groundtruth.txt` pose nearest
//! its colour stamp when closer than 0.02 s (no interpolation), otherwise `None`. The camera
//! comes from, in order: the `intrinsics` argument of [`Sequence::open_with`], `intrinsics.yaml`,
//! the folder name (`rgbd_dataset_freiburg{1,2,3}_*`, `rgbd_bonn_*`). Opening checks that every
//! listed file exists (a repeated stamp or a missing file is an error naming the list and line);
//! images are read when asked for.
//!
//! A distorted camera (TUM fr1/fr2, BONN, `distortion:` in the YAML) is undistorted on load
//! ([`super::undistort`]): [`Sequence::intrinsics`] is then the undistorted camera (same K, no
//! distortion) and every image returned is undistorted; [`Sequence::stored_intrinsics`] keeps
//! the calibration as stored. Paths are normalised as pathlib does (`a//./b` is `a/b`), so the
//! messages name files as Python's do; an image error ends with `(listed at <list>:<line>)`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::Matrix4;

use super::association::{associate, nearest_within};
use super::images::{read_depth, read_dynamic_mask, read_instance_mask, read_rgb};
use super::intrinsics::Intrinsics;
use super::pyfmt::{float_repr, path_name, path_stem, pure_path};
use super::text::{line_error, read_stamped_files};
use super::trajectory::{read_trajectory, Trajectory};
use super::undistort::FrameUndistorter;
use crate::error::{EdgeError, EdgeResult};

/// Largest |Δt| (seconds, exclusive) of associated stamps.
pub const MAX_DIFFERENCE: f64 = 0.02;

/// One associated RGB-D frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameEntry {
    /// The colour stamp.
    pub timestamp: f64,
    pub rgb_path: PathBuf,
    pub depth_path: PathBuf,
    /// 1-based lines of `rgb.txt` / `depth.txt` that list the images.
    pub rgb_line: usize,
    pub depth_line: usize,
    /// The nearest ground-truth pose within 0.02 s, when the sequence has ground truth.
    pub world_from_camera: Option<Matrix4<f64>>,
}

impl FrameEntry {
    /// The colour file name without extension: the key of `masks/<stem>.png` etc.
    pub fn stem(&self) -> String {
        path_stem(&self.rgb_path)
    }

    /// The colour file name.
    pub fn rgb_name(&self) -> String {
        path_name(&self.rgb_path)
    }

    /// The depth file name.
    pub fn depth_name(&self) -> String {
        path_name(&self.depth_path)
    }
}

/// An opened sequence folder.
#[derive(Debug, Clone)]
pub struct Sequence {
    pub path: PathBuf,
    /// The camera of the images returned (undistorted: `distortion` None).
    pub intrinsics: Intrinsics,
    /// The calibration of the stored files (with `distortion` for TUM fr1/fr2, BONN).
    pub stored_intrinsics: Intrinsics,
    pub frames: Vec<FrameEntry>,
    /// `groundtruth.txt`, when the folder has one.
    pub groundtruth: Option<Trajectory>,
    undistorter: Option<FrameUndistorter>,
}

/// The stored camera and where it came from (named in errors about it).
fn resolve_intrinsics(
    root: &Path,
    intrinsics: Option<Intrinsics>,
) -> EdgeResult<(Intrinsics, String)> {
    if let Some(k) = intrinsics {
        return Ok((k, format!("{}: intrinsics argument", root.display())));
    }
    let yaml_path = root.join("intrinsics.yaml");
    if yaml_path.exists() {
        let k = Intrinsics::from_yaml(&yaml_path)?;
        return Ok((k, yaml_path.display().to_string()));
    }
    let name = path_name(root);
    if let Some(k) = Intrinsics::from_folder_name(&name) {
        let source = format!(
            "{}: calibration of folder name {}",
            root.display(),
            super::pyfmt::str_repr(&name)
        );
        return Ok((k, source));
    }
    Err(EdgeError::file(
        root,
        "cannot tell the camera: add intrinsics.yaml (fx fy cx cy width height depth_scale) or \
         name the folder rgbd_dataset_freiburg{1,2,3}_* / rgbd_bonn_*",
    ))
}

/// Stamps, image paths and list lines of `root/name`.
type ImageList = (Vec<f64>, Vec<PathBuf>, Vec<usize>);

fn image_list(root: &Path, name: &str) -> EdgeResult<ImageList> {
    let list_path = root.join(name);
    let rows = read_stamped_files(&list_path)?;
    if rows.is_empty() {
        return Err(EdgeError::file(&list_path, "lists no images"));
    }
    let mut stamps = Vec::with_capacity(rows.len());
    let mut paths = Vec::with_capacity(rows.len());
    let mut lines = Vec::with_capacity(rows.len());
    // Keyed like a Python dict of floats: −0.0 and 0.0 are the same key.
    let mut seen: HashMap<u64, usize> = HashMap::new();
    for (line, stamp, filename) in rows {
        let key = if stamp == 0.0 { 0 } else { stamp.to_bits() };
        if let Some(first) = seen.get(&key) {
            return Err(line_error(
                &list_path,
                line,
                format!("timestamp {} repeats line {first}", float_repr(stamp)),
            ));
        }
        seen.insert(key, line);
        let image_path = pure_path(&root.join(&filename));
        if !image_path.is_file() {
            let what = if image_path.exists() {
                "is not a file"
            } else {
                "not found"
            };
            return Err(line_error(
                &list_path,
                line,
                format!("listed image {} {what}", image_path.display()),
            ));
        }
        stamps.push(stamp);
        paths.push(image_path);
        lines.push(line);
    }
    Ok((stamps, paths, lines))
}

impl Sequence {
    /// Opens a TUM-layout sequence folder (camera from `intrinsics.yaml` or the folder name).
    pub fn open(path: &Path) -> EdgeResult<Self> {
        Self::open_with(path, None, MAX_DIFFERENCE)
    }

    /// [`Sequence::open`] with an explicit stored camera and association limit (seconds).
    pub fn open_with(
        path: &Path,
        intrinsics: Option<Intrinsics>,
        max_difference: f64,
    ) -> EdgeResult<Self> {
        let root = pure_path(path);
        if !root.is_dir() {
            let what = if root.exists() {
                "is not a folder"
            } else {
                "sequence folder not found"
            };
            return Err(EdgeError::file(&root, what));
        }
        let (stored, source) = resolve_intrinsics(&root, intrinsics)?;
        let undistorter = if stored.is_distorted() {
            Some(FrameUndistorter::new(&stored, &source)?)
        } else {
            None
        };
        let camera = stored.undistorted();
        let (rgb_stamps, rgb_paths, rgb_lines) = image_list(&root, "rgb.txt")?;
        let (depth_stamps, depth_paths, depth_lines) = image_list(&root, "depth.txt")?;
        let (rgb_index, depth_index) = associate(&rgb_stamps, &depth_stamps, max_difference);
        if rgb_index.is_empty() {
            return Err(EdgeError::file(
                &root,
                format!(
                    "no colour image of rgb.txt has a depth image of depth.txt within {} s",
                    float_repr(max_difference)
                ),
            ));
        }
        let mut poses: Vec<Option<Matrix4<f64>>> = vec![None; rgb_index.len()];
        let mut groundtruth = None;
        let gt_path = root.join("groundtruth.txt");
        if gt_path.is_file() {
            let gt = read_trajectory(&gt_path)?;
            let query: Vec<f64> = rgb_index.iter().map(|&i| rgb_stamps[i]).collect();
            poses = nearest_within(&query, &gt.timestamps, max_difference)
                .into_iter()
                .map(|k| k.map(|k| gt.world_from_camera[k]))
                .collect();
            groundtruth = Some(gt);
        }
        let frames = rgb_index
            .iter()
            .zip(&depth_index)
            .zip(poses)
            .map(|((&i, &j), pose)| FrameEntry {
                timestamp: rgb_stamps[i],
                rgb_path: rgb_paths[i].clone(),
                depth_path: depth_paths[j].clone(),
                rgb_line: rgb_lines[i],
                depth_line: depth_lines[j],
                world_from_camera: pose,
            })
            .collect();
        Ok(Self {
            path: root,
            intrinsics: camera,
            stored_intrinsics: stored,
            frames,
            groundtruth,
            undistorter,
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Colour timestamps of the frames.
    pub fn timestamps(&self) -> Vec<f64> {
        self.frames.iter().map(|f| f.timestamp).collect()
    }

    /// The undistortion applied to every image (`None` for an undistorted camera).
    pub fn undistorter(&self) -> Option<&FrameUndistorter> {
        self.undistorter.as_ref()
    }

    fn frame(&self, index: usize) -> EdgeResult<&FrameEntry> {
        self.frames.get(index).ok_or_else(|| {
            EdgeError::invalid(
                "frame index",
                format!("{index} is out of range for {} frames", self.frames.len()),
            )
        })
    }

    fn stored_size(&self) -> (usize, usize) {
        let k = &self.stored_intrinsics;
        (k.width as usize, k.height as usize)
    }

    /// An image error extended with the list line naming the image.
    fn listed(&self, err: EdgeError, list: &str, line: usize) -> EdgeError {
        match err {
            EdgeError::File { path, reason } => EdgeError::File {
                path,
                reason: format!(
                    "{reason} (listed at {}:{line})",
                    self.path.join(list).display()
                ),
            },
            other => other,
        }
    }

    /// Frame `index`'s colour image: H×W×3 `u8` RGB, undistorted when the stored camera is.
    pub fn rgb(&self, index: usize) -> EdgeResult<Vec<u8>> {
        let frame = self.frame(index)?;
        let image = read_rgb(&frame.rgb_path, Some(self.stored_size()))
            .map_err(|e| self.listed(e, "rgb.txt", frame.rgb_line))?;
        self.undistort_rgb(image)
    }

    /// Frame `index`'s depth: H×W `f32` metres (0 = missing), undistorted by nearest neighbour.
    pub fn depth(&self, index: usize) -> EdgeResult<Vec<f32>> {
        let frame = self.frame(index)?;
        let depth = read_depth(&frame.depth_path, &self.stored_intrinsics)
            .map_err(|e| self.listed(e, "depth.txt", frame.depth_line))?;
        self.undistort_depth(depth)
    }

    /// A stored colour image undistorted (identity for an undistorted camera).
    pub fn undistort_rgb(&self, image: Vec<u8>) -> EdgeResult<Vec<u8>> {
        match &self.undistorter {
            Some(u) => u.rgb(&image),
            None => Ok(image),
        }
    }

    /// A stored depth image undistorted (identity for an undistorted camera).
    pub fn undistort_depth(&self, depth: Vec<f32>) -> EdgeResult<Vec<f32>> {
        match &self.undistorter {
            Some(u) => u.depth(&depth),
            None => Ok(depth),
        }
    }

    /// A stored label image (instance ids) undistorted (identity for an undistorted camera).
    pub fn undistort_labels(&self, ids: Vec<u16>) -> EdgeResult<Vec<u16>> {
        match &self.undistorter {
            Some(u) => u.labels(&ids),
            None => Ok(ids),
        }
    }

    /// A stored mask undistorted (identity for an undistorted camera).
    pub fn undistort_mask(&self, mask: Vec<bool>) -> EdgeResult<Vec<bool>> {
        match &self.undistorter {
            Some(u) => u.mask(&mask),
            None => Ok(mask),
        }
    }

    fn optional(&self, parts: &[&str]) -> Option<PathBuf> {
        let path = parts.iter().fold(self.path.clone(), |p, part| p.join(part));
        path.is_file().then_some(path)
    }

    /// `masks/<stem>.png` as undistorted `u16` ids, or `None` when the sequence has none.
    pub fn instance_mask(&self, index: usize) -> EdgeResult<Option<Vec<u16>>> {
        let name = format!("{}.png", self.frame(index)?.stem());
        match self.optional(&["masks", &name]) {
            Some(path) => {
                let ids = read_instance_mask(&path, Some(self.stored_size()))?;
                self.undistort_labels(ids).map(Some)
            }
            None => Ok(None),
        }
    }

    /// `dynamic/<stem>.png` as an undistorted mask (true = moving surface), or `None`.
    pub fn dynamic_mask(&self, index: usize) -> EdgeResult<Option<Vec<bool>>> {
        let name = format!("{}.png", self.frame(index)?.stem());
        match self.optional(&["dynamic", &name]) {
            Some(path) => {
                let mask = read_dynamic_mask(&path, Some(self.stored_size()))?;
                self.undistort_mask(mask).map(Some)
            }
            None => Ok(None),
        }
    }

    /// The actor-free render `static/rgb/<rgb file name>`, or `None`.
    pub fn static_rgb(&self, index: usize) -> EdgeResult<Option<Vec<u8>>> {
        let name = self.frame(index)?.rgb_name();
        match self.optional(&["static", "rgb", &name]) {
            Some(path) => {
                let image = read_rgb(&path, Some(self.stored_size()))?;
                self.undistort_rgb(image).map(Some)
            }
            None => Ok(None),
        }
    }

    fn optional_depth(&self, parts: &[&str]) -> EdgeResult<Option<Vec<f32>>> {
        match self.optional(parts) {
            Some(path) => {
                let depth = read_depth(&path, &self.stored_intrinsics)?;
                self.undistort_depth(depth).map(Some)
            }
            None => Ok(None),
        }
    }

    /// The actor-free depth `static/depth/<depth file name>` in metres, or `None`.
    pub fn static_depth(&self, index: usize) -> EdgeResult<Option<Vec<f32>>> {
        let name = self.frame(index)?.depth_name();
        self.optional_depth(&["static", "depth", &name])
    }

    /// The noise-free depth `depth_clean/<depth file name>` in metres, or `None`.
    pub fn depth_clean(&self, index: usize) -> EdgeResult<Option<Vec<f32>>> {
        let name = self.frame(index)?.depth_name();
        self.optional_depth(&["depth_clean", &name])
    }

    /// The noise-free actor-free depth `static/depth_clean/<depth file name>`, or `None`.
    pub fn static_depth_clean(&self, index: usize) -> EdgeResult<Option<Vec<f32>>> {
        let name = self.frame(index)?.depth_name();
        self.optional_depth(&["static", "depth_clean", &name])
    }

    /// `static_cloud.ply` when the sequence has one.
    pub fn static_cloud_path(&self) -> Option<PathBuf> {
        self.optional(&["static_cloud.ply"])
    }
}
