//! The instance prior between the semantic stage and the rest (SPEC, Motion probability;
//! paper §B): the [`Segmenter`] hand-off, the prior in force and its per-pixel MP image.
//!
//! Hand-off: the scheduler decides at each keyframe whether to segment; a request carries the
//! keyframe's frame index, stamp and RGB. A [`Segmenter`] answers with an [`InstancePrior`]
//! (instance ids + COCO class and confidence per id). Today the Python package implements it
//! (YOLO through onnxruntime, mask folders, the generator's masks), called from the semantic
//! thread with the GIL taken only for that call; the edge binary implements it in Rust.
//!
//! Between refreshes the last prior is reused as it is (not warped): every frame is tracked
//! with the newest prior that has arrived when it is tracked, and the keyframe that requested
//! a segmentation gets its own frame's prior before its MP update (the update waits for it).

use crate::error::CoreResult;
use crate::mp::{InstancePrior, MpConfig};

/// What the semantic stage is asked to segment.
#[derive(Debug, Clone, Copy)]
pub struct SegmentationRequest<'a> {
    pub frame_index: usize,
    pub timestamp: f64,
    /// H×W×3 RGB, row-major.
    pub rgb: &'a [u8],
    pub width: usize,
    pub height: usize,
}

/// Serves segmentation requests (module header). Errors name what failed (the model file,
/// the mask file).
pub trait Segmenter: Send {
    fn segment(&mut self, request: &SegmentationRequest<'_>) -> CoreResult<InstancePrior>;
}

/// A prior that arrived, with its per-pixel MP image for tracking.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PriorInForce {
    /// The frame it was segmented from.
    pub frame_index: usize,
    pub instances: InstancePrior,
    /// H×W: μ(class) of the covering instance, μ(bg) elsewhere (the larger of the two).
    pub motion_prior: Vec<f32>,
}

impl PriorInForce {
    pub fn new(frame_index: usize, instances: InstancePrior, mp: &MpConfig) -> Self {
        let motion_prior = motion_prior_image(&instances, mp);
        Self {
            frame_index,
            instances,
            motion_prior,
        }
    }
}

/// The per-pixel MP prior of an instance prior: μ(class) inside each mask, μ(bg) outside
/// (the larger of the two inside), as `dags_slam.tracking.motion_prior_image` computes it.
pub fn motion_prior_image(prior: &InstancePrior, mp: &MpConfig) -> Vec<f32> {
    let background = mp.semantic.background;
    let per_instance: Vec<f32> = prior
        .instances()
        .iter()
        .map(|(_, info)| mp.semantic.class_prior(info.class_id).max(background))
        .collect();
    let (w, h) = (prior.width(), prior.height());
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            out.push(
                prior
                    .instance_at([x as f32, y as f32])
                    .map_or(background, |i| per_instance[i]),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mp::InstanceInfo;

    #[test]
    fn motion_prior_is_the_class_prior_inside_masks_and_background_outside() {
        let mp = MpConfig::default();
        let (w, h) = (5, 3);
        let mut ids = vec![0u16; w * h];
        ids[1] = 7; // person
        ids[w + 3] = 2; // class 61 (a static class: its μ is below... or at μ(bg))
        let table = [
            (
                7,
                InstanceInfo {
                    class_id: 0,
                    confidence: 0.9,
                },
            ),
            (
                2,
                InstanceInfo {
                    class_id: 61,
                    confidence: 0.5,
                },
            ),
        ];
        let prior = InstancePrior::new(w, h, &ids, &table).unwrap();
        let image = motion_prior_image(&prior, &mp);
        let bg = mp.semantic.background;
        assert_eq!(image.len(), w * h);
        assert_eq!(image[1], mp.semantic.class_prior(0));
        assert!(image[1] > bg);
        assert_eq!(image[w + 3], mp.semantic.class_prior(61).max(bg));
        for (i, v) in image.iter().enumerate() {
            if i != 1 && i != w + 3 {
                assert_eq!(*v, bg, "pixel {i}");
            }
        }
    }
}
