//! Rigid-body and camera geometry used by every subsystem.
//!
//! Conventions (SPEC, Conventions): OpenCV camera frame (x right, y down, z forward), poses named
//! by what they map (`world_from_camera`), twists ξ = (ρ, φ) with translation first, and pose
//! updates by left perturbation `T ← exp(ξ) T`.

pub mod align;
pub mod camera;
pub mod distortion;
pub mod se3;
pub mod so3;
pub mod validate;

pub use align::{umeyama, Similarity3};
pub use camera::PinholeCamera;
pub use se3::{Pose, Twist};
pub use validate::{pose_from_matrix, rotation_from_matrix, ROTATION_TOLERANCE};

#[cfg(test)]
mod proptests;
