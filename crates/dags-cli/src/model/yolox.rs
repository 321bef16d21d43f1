//! YOLOX-layout detector decoding, the rules of `dags_slam.semantics.detector`: one output
//! `(1, N, 5 + nc)` holding per anchor `x, y, log w, log h`, objectness and class scores
//! (probabilities). A raw head (decided on the grey probe: median anchor x ≤ 8) is decoded on
//! the stride 8/16/32 grids as `(x + grid_x) · stride`, `exp(min(log w, 20)) · stride`;
//! otherwise the boxes are already in input pixels. Confidence = objectness × best class score
//! (f64, clipped to [0, 1]), kept above `conf`, class-aware NMS, at most `max_det`, boxes
//! mapped back through the top-left letterbox. The input is BGR 0-255.

use std::path::Path;

use super::checks::{check_finite, check_probe_boxes, check_probe_detections, check_unit_scores};
use super::config::DetectorConfig;
use super::letterbox::Letterbox;
use super::nms::{cxcywh_to_xyxy, nms};
use super::signature::{ImageInput, IoSignature};
use super::Output;
use crate::error::{EdgeError, EdgeResult};

pub const FAMILY: &str = "YOLOX";
pub const STRIDES: [usize; 3] = [8, 16, 32];

/// Grid cell offsets `(x, y)` and per-anchor strides in YOLOX's anchor order (`yolox_grid`).
pub fn yolox_grid(height: usize, width: usize) -> (Vec<[f64; 2]>, Vec<f64>) {
    let mut grid = Vec::new();
    let mut strides = Vec::new();
    for s in STRIDES {
        for gy in 0..height / s {
            for gx in 0..width / s {
                grid.push([gx as f64, gy as f64]);
                strides.push(s as f64);
            }
        }
    }
    (grid, strides)
}

/// The declared `(1, N, 5 + classes)` output (`_single_output`).
pub fn single_output(sig: &IoSignature, path: &Path) -> EdgeResult<()> {
    if sig.outputs.len() != 1 || sig.outputs[0].rank() != 3 {
        let hint = if sig.outputs.len() == 2 {
            " (two outputs: a YOLO-seg export? use the yolo-seg backend)"
        } else {
            ""
        };
        return Err(EdgeError::model(
            path,
            format!(
                "not a YOLOX-layout detector: expected one (1, N, 5 + classes) output, found {}{hint}",
                sig.describe()
            ),
        ));
    }
    let out = &sig.outputs[0];
    if out.dtype != "tensor(float)" {
        return Err(EdgeError::model(
            path,
            format!(
                "{FAMILY} model expects a float32 output, got {} of type {}",
                out.name, out.dtype
            ),
        ));
    }
    Ok(())
}

/// Check the probe's concrete output shape; the number of classes (`inspect_detector_layout`).
pub fn inspect_detector_layout(
    sig: &IoSignature,
    path: &Path,
    shape: &[usize],
) -> EdgeResult<usize> {
    single_output(sig, path)?;
    let name = &sig.outputs[0].name;
    if shape.len() != 3 || shape[2] < 6 {
        return Err(EdgeError::model(
            path,
            format!(
                "not a YOLOX-layout detector: last output axis must hold x, y, w, h, objectness and \
                 class scores, found {}",
                sig.describe()
            ),
        ));
    }
    if shape[0] != 1 {
        return Err(EdgeError::model(
            path,
            format!("{FAMILY} model expects a (1, N, 5 + classes) output, got {name} with shape {shape:?}"),
        ));
    }
    Ok(shape[2] - 5)
}

/// Detections of one frame: boxes in original pixels, COCO ids, confidences, best first.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Detections {
    pub boxes: Vec<[f64; 4]>,
    pub class_ids: Vec<i32>,
    pub confidence: Vec<f64>,
}

/// The YOLOX decoder of one model.
#[derive(Debug, Clone)]
pub struct YoloxDecoder {
    pub path: std::path::PathBuf,
    pub output_name: String,
    pub input: ImageInput,
    pub num_classes: usize,
    pub coco_ids: Vec<i32>,
    pub conf: f64,
    pub config: DetectorConfig,
    pub grid: Vec<[f64; 2]>,
    pub strides: Vec<f64>,
    pub raw_head: bool,
}

/// `np.median` of f64 values (mean of the middle two for an even count).
fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

impl YoloxDecoder {
    /// Set up from the probe run and check it (`_check_probe`).
    pub fn new(
        path: &Path,
        sig: &IoSignature,
        input: ImageInput,
        conf: f64,
        config: DetectorConfig,
        probe: &[Output],
    ) -> EdgeResult<Self> {
        let num_classes = inspect_detector_layout(sig, path, &probe[0].shape)?;
        let coco_ids = super::signature::coco_ids_for_classes(path, FAMILY, num_classes, None)?;
        let (grid, strides) = yolox_grid(input.height, input.width);
        let mut d = Self {
            path: path.to_path_buf(),
            output_name: sig.outputs[0].name.clone(),
            input,
            num_classes,
            coco_ids,
            conf,
            config,
            grid,
            strides,
            raw_head: true,
        };
        let (n, pred) = d.checked(&probe[0], "on a plain grey probe image")?;
        let c = 5 + d.num_classes;
        d.raw_head = median((0..n).map(|r| pred[r * c]).collect()) <= 8.0;
        if d.raw_head && n != d.grid.len() {
            return Err(EdgeError::model(
                path,
                format!(
                    "raw YOLOX head has {n} anchors, the stride 8/16/32 grids of a {}x{} input have {}",
                    d.input.width,
                    d.input.height,
                    d.grid.len()
                ),
            ));
        }
        let boxes = d.boxes(n, &pred)?;
        let xyxy: Vec<[f64; 4]> = boxes.iter().map(|&b| cxcywh_to_xyxy(b)).collect();
        check_probe_boxes(path, FAMILY, &xyxy, d.input.width, d.input.height)?;
        let scores: Vec<f64> = (0..n)
            .map(|r| {
                let p = &pred[r * c..(r + 1) * c];
                p[5..].iter().map(|&s| s * p[4]).fold(0f64, f64::max)
            })
            .collect();
        check_probe_detections(path, FAMILY, &scores)?;
        Ok(d)
    }

    /// `(N, 5 + nc)` f64 predictions of one run, finite, scores in [0, 1] (`_checked`).
    fn checked(&self, out: &Output, when: &str) -> EdgeResult<(usize, Vec<f64>)> {
        check_finite(&self.path, FAMILY, &self.output_name, &out.data, when)?;
        let c = 5 + self.num_classes;
        if out.shape.len() != 3 || out.shape[2] != c {
            return Err(EdgeError::model(
                &self.path,
                format!("{FAMILY} output changed shape {when}: {:?}", out.shape),
            ));
        }
        let n = out.shape[1];
        let pred: Vec<f64> = out.data.iter().map(|&v| v as f64).collect();
        check_unit_scores(
            &self.path,
            FAMILY,
            "objectness and class scores",
            (0..n).flat_map(|r| pred[r * c + 4..(r + 1) * c].iter().copied()),
            when,
        )?;
        Ok((n, pred))
    }

    /// `(N, 4)` cx cy w h in input pixels (`_boxes`).
    fn boxes(&self, n: usize, pred: &[f64]) -> EdgeResult<Vec<[f64; 4]>> {
        let c = 5 + self.num_classes;
        if self.raw_head && n != self.grid.len() {
            return Err(EdgeError::model(
                &self.path,
                format!(
                    "raw YOLOX head gave {n} anchors, expected {}",
                    self.grid.len()
                ),
            ));
        }
        Ok((0..n)
            .map(|r| {
                let p = &pred[r * c..r * c + 4];
                if self.raw_head {
                    let (g, s) = (self.grid[r], self.strides[r]);
                    [
                        (p[0] + g[0]) * s,
                        (p[1] + g[1]) * s,
                        p[2].min(20.0).exp() * s,
                        p[3].min(20.0).exp() * s,
                    ]
                } else {
                    [p[0], p[1], p[2], p[3]]
                }
            })
            .collect())
    }

    /// Boxes (original pixels), COCO ids and confidences of a `w` × `h` frame (`detect`).
    pub fn detect(
        &self,
        outputs: &[Output],
        lb: &Letterbox,
        w: usize,
        h: usize,
    ) -> EdgeResult<Detections> {
        let (n, pred) = self.checked(&outputs[0], "on an input frame")?;
        let boxes = self.boxes(n, &pred)?;
        let c = 5 + self.num_classes;
        let mut xyxy = Vec::new();
        let mut scores = Vec::new();
        let mut classes = Vec::new();
        for (r, b) in boxes.iter().enumerate() {
            let p = &pred[r * c..(r + 1) * c];
            let (mut best, mut arg) = (f64::NEG_INFINITY, 0usize);
            for (k, &s) in p[5..].iter().enumerate() {
                let s = (s * p[4]).clamp(0.0, 1.0);
                if s > best {
                    best = s;
                    arg = k;
                }
            }
            let confidence = best.max(0.0);
            if confidence > self.conf {
                xyxy.push(cxcywh_to_xyxy(*b));
                scores.push(confidence);
                classes.push(self.coco_ids[arg] as i64);
            }
        }
        let kept = nms(
            &xyxy,
            &scores,
            &classes,
            self.config.iou,
            self.config.max_det,
        );
        Ok(Detections {
            boxes: kept
                .iter()
                .map(|&k| lb.to_original(xyxy[k], w, h))
                .collect(),
            class_ids: kept.iter().map(|&k| classes[k] as i32).collect(),
            confidence: kept.iter().map(|&k| scores[k]).collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_order_and_size() {
        let (grid, strides) = yolox_grid(416, 416);
        assert_eq!(grid.len(), 52 * 52 + 26 * 26 + 13 * 13);
        assert_eq!(grid.len(), 3549);
        assert_eq!(grid[1], [1.0, 0.0]);
        assert_eq!(grid[52], [0.0, 1.0]);
        assert_eq!((grid[2704], strides[2704]), ([0.0, 0.0], 16.0));
        assert_eq!(strides[3548], 32.0);
    }

    #[test]
    fn median_like_numpy() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
