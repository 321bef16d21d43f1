//! Instances of one frame (the Python side's `SegmentationResult`): full-frame boolean masks
//! with a COCO class, a confidence and a box, and their dense form for the engine
//! ([`Instances::to_prior`]: the instance-index image and the class / confidence table).
//!
//! Box convention (ultralytics'): `(x1, y1, x2, y2)` in image pixels where pixel column `u`
//! covers `[u, u + 1)`; a box derived from a mask is `(u_min, v_min, u_max + 1, v_max + 1)`.

use dags_core::mp::{InstanceInfo, InstancePrior};

use crate::error::EdgeResult;

/// One object: mask (row-major, width × height), COCO class id (−1: unclassed), confidence,
/// box, and its identity when the source has one (mask files; −1 for model detections).
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    pub mask: Vec<bool>,
    pub class_id: i32,
    pub confidence: f64,
    pub bbox: [f64; 4],
    pub instance_id: i32,
}

impl Instance {
    pub fn area(&self) -> usize {
        self.mask.iter().filter(|&&m| m).count()
    }
}

/// The instances of one width × height frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Instances {
    pub width: usize,
    pub height: usize,
    pub items: Vec<Instance>,
}

impl Instances {
    pub fn empty(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            items: Vec::new(),
        }
    }

    /// H×W instance index + 1 (0 = none); where masks overlap the more confident instance
    /// wins (ties: the later one), as `SegmentationResult.id_map`.
    pub fn id_map(&self) -> Vec<u16> {
        let mut out = vec![0u16; self.width * self.height];
        let mut order: Vec<usize> = (0..self.items.len()).collect();
        order.sort_by(|&a, &b| {
            self.items[a]
                .confidence
                .total_cmp(&self.items[b].confidence)
        });
        for k in order {
            let label = (k + 1).min(u16::MAX as usize) as u16;
            for (o, &m) in out.iter_mut().zip(&self.items[k].mask) {
                if m {
                    *o = label;
                }
            }
        }
        out
    }

    /// The engine's instance prior (classes as i32, confidences as f32, as the Python
    /// binding converts them).
    pub fn to_prior(&self) -> EdgeResult<InstancePrior> {
        let table: Vec<(u16, InstanceInfo)> = self
            .items
            .iter()
            .enumerate()
            .map(|(k, i)| {
                (
                    (k + 1).min(u16::MAX as usize) as u16,
                    InstanceInfo {
                        class_id: i.class_id,
                        confidence: i.confidence as f32,
                    },
                )
            })
            .collect();
        Ok(InstancePrior::new(
            self.width,
            self.height,
            &self.id_map(),
            &table,
        )?)
    }
}

/// Tight box of a non-empty mask, zeros when empty (`mask_box` of the Python side).
pub fn mask_box(mask: &[bool], width: usize, height: usize) -> [f64; 4] {
    let (mut u0, mut v0, mut u1, mut v1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    for v in 0..height {
        for u in 0..width {
            if mask[v * width + u] {
                u0 = u0.min(u);
                v0 = v0.min(v);
                u1 = u1.max(u);
                v1 = v1.max(v);
            }
        }
    }
    if u0 == usize::MAX {
        return [0.0; 4];
    }
    [u0 as f64, v0 as f64, (u1 + 1) as f64, (v1 + 1) as f64]
}
