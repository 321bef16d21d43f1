//! Sparse map points (paper §System Overview, tracking's local map): RGB-D points created at
//! keyframes, fused by inverse depth variance when later keyframes observe them again, and
//! linked to the Gaussians they see so that their MP is read from the one M of the Gaussian map
//! (SPEC, Tracking: feature MP, the Gaussian → feature direction).
//!
//! Anchoring: a point is **re-expressed**, not stored relative to its keyframe. It remembers the
//! keyframe that created it (`anchor_keyframe`); when mapping refines that keyframe's pose,
//! [`super::keyframes::KeyframeStore::set_pose`] moves the point rigidly with it
//! (p ← T_wc,new · T_cw,old · p) and re-poses its patch reference.

use nalgebra::Vector3;

use crate::geometry::se3::Pose;
use crate::tracking::features::Descriptor;

/// One Gaussian a map point is linked to, and the weight of the link: the association weight
/// exp(−d²/2σ_s²) when the Gaussian's projected mean lies within r_s of the keypoint, else the
/// Gaussian's blending weight at the keypoint (so the weighted mean of M is 1 − w(u)).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaussianLink {
    pub gaussian: u32,
    pub weight: f32,
}

/// A 3D point of the map with its descriptor and motion probability.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapPoint {
    pub id: u64,
    pub position_world: Vector3<f64>,
    pub descriptor: Descriptor,
    pub octave: u8,
    /// MP from the per-pixel prior (the `prior` feature-MP source): the prior at the
    /// keyframe that created the point, then at its latest verified keyframe observation.
    pub motion_prob: f64,
    /// Index (in creation order) of the last keyframe that observed it.
    pub last_keyframe: usize,
    /// The keyframe that created it (its anchor for pose refinement).
    pub anchor_keyframe: usize,
    /// Sum of the inverse-variance weights of the keyframe observations fused into
    /// `position_world`.
    pub fusion_weight: f64,
    /// Grey patch and viewpoint of the keypoint that created the point, for sub-pixel
    /// alignment (kept while the point is in the local window; boxed so that the points
    /// outside it, most of a long run's, do not carry its size).
    pub reference: Option<Box<PatchReference>>,
    /// Gaussians seen at the point's latest keyframe observation (the `map` feature-MP
    /// source); indices into the Gaussian map, remapped by its `reorder` / `retain`.
    pub gaussian_links: Vec<GaussianLink>,
}

impl MapPoint {
    /// Feature MP from the Gaussian map: Σ w·M / Σ w over the links, 0 without links (a point
    /// no Gaussian explains carries no motion evidence). Links to indices past `motion_prob`
    /// are ignored.
    pub fn linked_motion_prob(&self, motion_prob: &[f32]) -> f64 {
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for link in &self.gaussian_links {
            if let Some(&m) = motion_prob.get(link.gaussian as usize) {
                num += f64::from(link.weight) * f64::from(m);
                den += f64::from(link.weight);
            }
        }
        if den > 0.0 {
            (num / den).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

/// Where a map point was first seen: the reference of its sub-pixel alignment.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PatchReference {
    pub camera_from_world: Pose,
    /// Keypoint (level-0 px) and its sensor depth (m) in that view.
    pub uv: [f64; 2],
    pub depth: f64,
    /// `subpixel::PATCH_LEN` grey values around `uv`.
    pub patch: Box<[f32]>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linked_motion_prob_is_the_weighted_mean_of_m() {
        let mut p = MapPoint {
            id: 0,
            position_world: Vector3::zeros(),
            descriptor: [0; 32],
            octave: 0,
            motion_prob: 0.3,
            last_keyframe: 0,
            anchor_keyframe: 0,
            fusion_weight: 1.0,
            reference: None,
            gaussian_links: Vec::new(),
        };
        let m = [0.2f32, 0.8, 1.0];
        assert_eq!(p.linked_motion_prob(&m), 0.0);
        p.gaussian_links = vec![
            GaussianLink {
                gaussian: 0,
                weight: 1.0,
            },
            GaussianLink {
                gaussian: 1,
                weight: 3.0,
            },
            GaussianLink {
                gaussian: 7,
                weight: 5.0,
            },
        ];
        let expected = (0.2 * 1.0 + 0.8 * 3.0) / 4.0;
        assert!((p.linked_motion_prob(&m) - expected).abs() < 1e-7);
    }
}
