//! Defaults of the model backends, read from the Python package's own
//! `python/dags_slam/configs/semantics.yaml` (compiled in), so both sides share one source:
//! the YOLO-seg and detector thresholds (confidence, class-aware NMS IoU, mask threshold,
//! instances per frame, box units) and the detector's depth-refinement settings.

use serde::Deserialize;

use crate::error::{EdgeError, EdgeResult};

/// The YAML text the defaults come from (the Python package's file, byte for byte).
pub const SEMANTICS_YAML: &str =
    include_str!("../../../../python/dags_slam/configs/semantics.yaml");

/// `yolo_seg:` of semantics.yaml (`YoloSegSegmenter`'s keyword defaults).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YoloSegConfig {
    pub conf: f64,
    pub iou: f64,
    pub mask_threshold: f64,
    pub max_det: usize,
    /// `auto` (decided on the probe), `pixel` or `normalized`.
    pub box_format: String,
}

/// `detector:` of semantics.yaml (`DetectorSegmenter`'s keyword defaults).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    pub conf: f64,
    pub iou: f64,
    pub max_det: usize,
}

/// `depth_refine:` of semantics.yaml (`DepthRefineConfig`); meaning of each field in
/// [`crate::model::depth_refine`].
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthRefineConfig {
    /// `fit` or `centre`.
    pub method: String,
    pub centre_fraction: f64,
    pub bin_m: f64,
    pub gap_m: f64,
    pub max_extent_m: f64,
    pub min_bin_fraction: f64,
    pub close_px: i32,
    pub min_valid: f64,
    pub peak_bin_m: f64,
    pub min_peak_fraction: f64,
    pub max_candidates: usize,
    pub ring_fraction: f64,
    pub min_component_fraction: f64,
    pub accept_score: f64,
}

/// The sections of semantics.yaml the model backends use (others, e.g. `corruption`, are the
/// Python side's alone).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SemanticsDefaults {
    pub yolo_seg: YoloSegConfig,
    pub detector: DetectorConfig,
    pub depth_refine: DepthRefineConfig,
}

impl SemanticsDefaults {
    /// The compiled-in defaults ([`SEMANTICS_YAML`]).
    pub fn builtin() -> EdgeResult<Self> {
        Self::from_yaml(SEMANTICS_YAML)
    }

    /// Parse and check a semantics.yaml text.
    pub fn from_yaml(text: &str) -> EdgeResult<Self> {
        let parsed: Self = serde_norway::from_str(text)
            .map_err(|e| EdgeError::invalid("semantics.yaml", e.to_string()))?;
        parsed.check()?;
        Ok(parsed)
    }

    fn check(&self) -> EdgeResult<()> {
        let unit = |what: &str, v: f64, open_low: bool| -> EdgeResult<()> {
            let ok = v.is_finite() && v <= 1.0 && if open_low { v > 0.0 } else { v >= 0.0 };
            if ok {
                Ok(())
            } else {
                Err(EdgeError::invalid(
                    format!("semantics.yaml {what}"),
                    format!(
                        "must be a finite number in {}0, 1], got {v}",
                        if open_low { "(" } else { "[" }
                    ),
                ))
            }
        };
        unit("yolo_seg.conf", self.yolo_seg.conf, false)?;
        unit("yolo_seg.iou", self.yolo_seg.iou, true)?;
        unit("detector.conf", self.detector.conf, false)?;
        unit("detector.iou", self.detector.iou, true)?;
        let m = self.yolo_seg.mask_threshold;
        if !(m.is_finite() && m > 0.0 && m < 1.0) {
            return Err(EdgeError::invalid(
                "semantics.yaml yolo_seg.mask_threshold",
                format!("must be a finite number in (0, 1), got {m}"),
            ));
        }
        if self.yolo_seg.max_det < 1 || self.detector.max_det < 1 {
            return Err(EdgeError::invalid(
                "semantics.yaml max_det",
                "must be an integer >= 1",
            ));
        }
        if !["auto", "pixel", "normalized"].contains(&self.yolo_seg.box_format.as_str()) {
            return Err(EdgeError::invalid(
                "semantics.yaml yolo_seg.box_format",
                format!(
                    "must be auto, pixel or normalized, got {:?}",
                    self.yolo_seg.box_format
                ),
            ));
        }
        if !["fit", "centre"].contains(&self.depth_refine.method.as_str()) {
            return Err(EdgeError::invalid(
                "semantics.yaml depth_refine.method",
                format!(
                    "must be 'fit' or 'centre', got {:?}",
                    self.depth_refine.method
                ),
            ));
        }
        Ok(())
    }
}
