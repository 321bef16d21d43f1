//! The engine's segmentation requests served from a sequence folder: the request names a
//! frame; the prior source (stored masks or a model) segments that frame, or with a delay d
//! the frame d earlier (none while the frame index is below d), and the corruption's dropout
//! and dilation follow (`make_segmenter` + `CorruptedSegmenter` of the Python side, whose
//! delay is frame-exact when it is given the sequence, as `dags-slam run` does).

use std::sync::Arc;

use dags_core::mp::InstancePrior;
use dags_core::system::{SegmentationRequest, Segmenter};
use dags_core::{CoreError, CoreResult};

use crate::dataset::Sequence;
use crate::error::EdgeResult;
use crate::instances::Instances;
use crate::model::ModelSegmenter;

use super::corruption::Corruption;
use super::masks::MaskFolder;

/// Where instances come from.
pub enum PriorSource {
    Masks(MaskFolder),
    Model(Box<ModelSegmenter>),
}

impl PriorSource {
    /// `masks`, `gt-masks` or `seg-model` (metrics.json's `prior`).
    pub fn describe(&self) -> &'static str {
        match self {
            Self::Masks(m) if m.is_ground_truth() => "gt-masks",
            Self::Masks(_) => "masks",
            Self::Model(_) => "seg-model",
        }
    }
}

/// A [`Segmenter`] over one sequence (module header).
pub struct SequenceSegmenter {
    sequence: Arc<Sequence>,
    source: PriorSource,
    corruption: Option<Corruption>,
}

impl SequenceSegmenter {
    pub fn new(
        sequence: Arc<Sequence>,
        source: PriorSource,
        corruption: Option<Corruption>,
    ) -> Self {
        let corruption = corruption.filter(|c| !c.config.is_identity());
        Self {
            sequence,
            source,
            corruption,
        }
    }

    /// The instances served for frame `index` (`rgb`: that frame's colour, when at hand).
    pub fn instances(&mut self, index: usize, rgb: Option<&[u8]>) -> EdgeResult<Instances> {
        let (w, h) = (
            self.sequence.intrinsics.width as usize,
            self.sequence.intrinsics.height as usize,
        );
        let delay = self.corruption.as_ref().map_or(0, |c| c.config.delay);
        let source = if index < delay {
            Instances::empty(w, h)
        } else {
            let at = index - delay;
            self.segment_frame(at, if at == index { rgb } else { None })?
        };
        Ok(match self.corruption.as_mut() {
            Some(c) => c.apply(source),
            None => source,
        })
    }

    fn segment_frame(&mut self, index: usize, rgb: Option<&[u8]>) -> EdgeResult<Instances> {
        let seq = &self.sequence;
        let (w, h) = (
            seq.intrinsics.width as usize,
            seq.intrinsics.height as usize,
        );
        match &mut self.source {
            PriorSource::Masks(folder) => {
                let stem = seq.frames[index].stem();
                folder.instances(&stem, w, h, |ids| seq.undistort_labels(ids))
            }
            PriorSource::Model(model) => {
                let owned;
                let rgb = match rgb {
                    Some(rgb) => rgb,
                    None => {
                        owned = seq.rgb(index)?;
                        &owned
                    }
                };
                // The Python side passes every frame's depth (the detector refines its box
                // masks with it; YOLO-seg ignores it).
                let depth = seq.depth(index)?;
                model.segment(rgb, Some(&depth), w, h)
            }
        }
    }
}

impl Segmenter for SequenceSegmenter {
    fn segment(&mut self, request: &SegmentationRequest<'_>) -> CoreResult<InstancePrior> {
        let stage = |reason: String| CoreError::Stage {
            stage: format!("segmenter (frame {})", request.frame_index),
            reason,
        };
        if request.frame_index >= self.sequence.frames.len() {
            return Err(stage(format!(
                "frame {} is not in the sequence ({} frames)",
                request.frame_index,
                self.sequence.frames.len()
            )));
        }
        let instances = self
            .instances(request.frame_index, Some(request.rgb))
            .map_err(|e| stage(e.to_string()))?;
        instances.to_prior().map_err(|e| stage(e.to_string()))
    }
}
