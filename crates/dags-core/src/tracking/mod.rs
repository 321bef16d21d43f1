//! Tracking front-end (SPEC, Tracking; paper §System Overview tracking thread, §C epipolar
//! verification, §Experiments c Levenberg–Marquardt).
//!
//! * [`features`]: ORB on an 8-level pyramid (kornia-imgproc).
//! * [`matching`]: Hamming matching with ratio + mutual checks; guided matching by projection.
//! * [`pose`]: RANSAC initialisation and LM refinement with MP weighting, R_t.
//! * [`subpixel`]: patch alignment that refines guided correspondences below the pyramid grid.
//! * [`config`], [`tracker`]: settings (serde YAML, `configs/tracking.yaml`, every field
//!   range-checked), and the frame-to-map tracker with keyframes and relocalisation.
//! * [`epipolar`]: fundamental matrix from pose or 8-point RANSAC, point-to-line distance,
//!   per-Gaussian verification with the depth-transfer fallback.

pub mod config;
pub mod epipolar;
pub mod features;
pub mod matching;
pub mod pose;
pub mod subpixel;
pub mod tracker;

pub use crate::map::MapPoint;
pub use config::{KeyframeConfig, TrackingConfig};
pub use tracker::{ExtractedFrame, FrameInput, FrameResult, Tracker, TrackerState, TrackingState};

/// Procedural RGB-D test scene (tests and benches only).
#[doc(hidden)]
pub mod test_scene;
