//! The sequence reader of the edge binary: TUM-layout RGB-D folders (TUM RGB-D, BONN RGB-D
//! Dynamic, `dags-slam synth`) read exactly as the Python package's `dags_slam.datasets` reads
//! them: the same association of colour and depth, ground-truth poses, camera, undistorted
//! images and error messages, and TUM trajectory files written byte for byte alike.
//!
//! Modules: [`text`] (list files), [`association`] (TUM `associate.py`), [`trajectory`]
//! (`groundtruth.txt` / `trajectory.txt`), [`intrinsics`] (`intrinsics.yaml`, TUM/BONN
//! calibrations), [`images`] (PNG/JPEG readers), [`undistort`] (the engine's Brown–Conrady
//! remap), [`sequence`] (the folder).

pub mod association;
pub mod images;
pub mod intrinsics;
mod pyfmt;
pub use pyfmt::py_split;
pub mod sequence;
#[cfg(test)]
mod testdir;
pub mod text;
pub mod trajectory;
pub mod undistort;
mod yaml;

pub use association::{associate, associate_with_offset, nearest_within};
pub use images::{read_depth, read_dynamic_mask, read_instance_mask, read_rgb};
pub use intrinsics::Intrinsics;
pub use sequence::{FrameEntry, Sequence, MAX_DIFFERENCE};
pub use trajectory::{read_trajectory, write_trajectory, Trajectory};
