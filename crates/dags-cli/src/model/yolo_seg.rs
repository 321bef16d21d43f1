//! YOLO-seg decoding (ultralytics v8/v11 segmentation exports), the rules of
//! `dags_slam.semantics.yolo_seg`: the prediction tensor holds per anchor `cx, cy, w, h`,
//! `nc` class scores and 32 mask coefficients (`(1, 4 + nc + 32, N)` or transposed), the
//! prototypes are `(1, 32, mh, mw)` (or channels-last). Confidence = best class score (no
//! objectness, `f32`), kept above `conf`, class-aware NMS, at most `max_det`. Mask =
//! `sigmoid(coefficients · prototypes)`, bilinearly upsampled (OpenCV `INTER_LINEAR`, `f32`) to
//! the model input, letterbox padding cut off, resized to the frame the same way, thresholded
//! at `mask_threshold` and cropped to the box (`x1 ≤ u < x2`, `y1 ≤ v < y2`).
//!
//! Conventions decided once on the grey probe: box units (all anchor centres ≤ 2 means
//! normalised 0-1, as TFLite exports give) unless `box_format` says, and whether the class
//! scores are probabilities (all within [0, 1] ± 1e-5) or logits (a sigmoid is applied).

use std::path::Path;

use super::checks::{
    check_finite, check_probe_boxes, check_probe_detections, check_unit_scores, SCORE_TOLERANCE,
};
use super::config::YoloSegConfig;
use super::letterbox::Letterbox;
use super::nms::{cxcywh_to_xyxy, nms};
use super::resize::LinearF32;
use super::signature::{ImageInput, IoSignature};
use super::Output;
use crate::error::{EdgeError, EdgeResult};
use crate::instances::Instance;

pub const FAMILY: &str = "YOLO-seg";
/// Mask coefficients per anchor (= prototype channels) of every ultralytics segmentation head.
pub const NUM_COEFFS: usize = 32;

/// Where things are in a YOLO-seg export's outputs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SegLayout {
    pub pred_index: usize,
    pub proto_index: usize,
    pub pred_name: String,
    pub proto_name: String,
    pub num_classes: usize,
    pub num_coeffs: usize,
    pub pred_channels_first: bool,
    pub proto_channels_first: bool,
}

/// The declared prediction (3-D) and prototype (4-D) outputs (`_outputs_by_rank`).
pub fn outputs_by_rank(sig: &IoSignature, path: &Path) -> EdgeResult<(usize, usize)> {
    let rank3: Vec<usize> = (0..sig.outputs.len())
        .filter(|&i| sig.outputs[i].rank() == 3)
        .collect();
    let rank4: Vec<usize> = (0..sig.outputs.len())
        .filter(|&i| sig.outputs[i].rank() == 4)
        .collect();
    if sig.outputs.len() != 2 || rank3.len() != 1 || rank4.len() != 1 {
        return Err(EdgeError::model(
            path,
            format!(
                "not a YOLO-seg export: expected a 3-D prediction output and 4-D mask prototypes, \
                 found {} (detect-only models: use the detector backend)",
                sig.describe()
            ),
        ));
    }
    for &i in rank3.iter().chain(&rank4) {
        let o = &sig.outputs[i];
        if o.dtype != "tensor(float)" {
            return Err(EdgeError::model(
                path,
                format!(
                    "{FAMILY} model expects float32 outputs, got {} of type {}",
                    o.name, o.dtype
                ),
            ));
        }
    }
    Ok((rank3[0], rank4[0]))
}

/// `(1, C, N)` or `(1, N, C)`: the axis that fits `4 + nc + nm` with `nc ≥ 1` and is the
/// smaller.
fn pred_channels_first(shape: &[usize], num_coeffs: usize) -> Option<bool> {
    let (c1, c2) = (shape[1] as i64, shape[2] as i64);
    let fits1 = c1 - 4 - num_coeffs as i64 >= 1;
    let fits2 = c2 - 4 - num_coeffs as i64 >= 1;
    if fits1 && (!fits2 || c1 <= c2) {
        Some(true)
    } else if fits2 {
        Some(false)
    } else {
        None
    }
}

/// Check the concrete output shapes of a probe run (`inspect_seg_layout`).
pub fn inspect_seg_layout(
    sig: &IoSignature,
    path: &Path,
    pred_shape: &[usize],
    proto_shape: &[usize],
) -> EdgeResult<SegLayout> {
    let (pi, qi) = outputs_by_rank(sig, path)?;
    let (pred, proto) = (&sig.outputs[pi], &sig.outputs[qi]);
    let fmt = |s: &[usize]| {
        format!(
            "[{}]",
            s.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    for (name, shape, rank) in [(&pred.name, pred_shape, 3), (&proto.name, proto_shape, 4)] {
        if shape.len() != rank || shape.contains(&0) {
            return Err(EdgeError::model(
                path,
                format!(
                    "YOLO-seg outputs need fixed sizes, found {}",
                    sig.describe()
                ),
            ));
        }
        if shape[0] != 1 {
            return Err(EdgeError::model(
                path,
                format!(
                    "{FAMILY} model expects a batch axis of 1 on {name}, got {}",
                    fmt(shape)
                ),
            ));
        }
    }
    let proto_first = proto_shape[1] <= proto_shape[3];
    let num_coeffs = if proto_first {
        proto_shape[1]
    } else {
        proto_shape[3]
    };
    if num_coeffs != NUM_COEFFS {
        return Err(EdgeError::model(
            path,
            format!(
                "{FAMILY} model expects {NUM_COEFFS} mask prototypes ({} (1, {NUM_COEFFS}, h, w)), got {} \
                 with shape {}",
                proto.name,
                proto.name,
                fmt(proto_shape)
            ),
        ));
    }
    let Some(first) = pred_channels_first(pred_shape, num_coeffs) else {
        return Err(EdgeError::model(
            path,
            format!(
                "not a YOLO-seg export: {} expects a (1, 4 + classes + {num_coeffs}, N) prediction output, \
                 got {} ({num_coeffs} prototypes; {})",
                pred.name,
                fmt(pred_shape),
                sig.describe()
            ),
        ));
    };
    let channels = if first { pred_shape[1] } else { pred_shape[2] };
    Ok(SegLayout {
        pred_index: pi,
        proto_index: qi,
        pred_name: pred.name.clone(),
        proto_name: proto.name.clone(),
        num_classes: channels - 4 - num_coeffs,
        num_coeffs,
        pred_channels_first: first,
        proto_channels_first: proto_first,
    })
}

/// `1 / (1 + exp(−x))` in f32, as numpy on a float32 array.
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Predictions as `(N, C)` rows and prototypes as `(nm, mh, mw)` planes.
#[derive(Debug, Clone)]
pub struct Arranged {
    pub n: usize,
    pub channels: usize,
    pub pred: Vec<f32>,
    pub proto: Vec<f32>,
    pub mh: usize,
    pub mw: usize,
}

/// The YOLO-seg decoder of one model.
#[derive(Debug, Clone)]
pub struct YoloSegDecoder {
    pub path: std::path::PathBuf,
    pub layout: SegLayout,
    pub input: ImageInput,
    pub coco_ids: Vec<i32>,
    pub conf: f64,
    pub config: YoloSegConfig,
    pub scores_are_logits: bool,
    pub boxes_normalized: bool,
}

impl YoloSegDecoder {
    /// Set up from the probe run's outputs and check the probe (`_check_probe`).
    pub fn new(
        path: &Path,
        layout: SegLayout,
        input: ImageInput,
        coco_ids: Vec<i32>,
        conf: f64,
        config: YoloSegConfig,
        probe: &[Output],
    ) -> EdgeResult<Self> {
        let mut d = Self {
            path: path.to_path_buf(),
            boxes_normalized: config.box_format == "normalized",
            layout,
            input,
            coco_ids,
            conf,
            config,
            scores_are_logits: false,
        };
        let when = "on a plain grey probe image";
        let a = d.arrange(probe, when)?;
        let nc = d.layout.num_classes;
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        let mut centre_max = 0f64;
        for r in 0..a.n {
            let row = &a.pred[r * a.channels..(r + 1) * a.channels];
            for &s in &row[4..4 + nc] {
                lo = lo.min(s);
                hi = hi.max(s);
            }
            centre_max = centre_max
                .max((row[0] as f64).abs())
                .max((row[1] as f64).abs());
        }
        let any_scores = a.n > 0 && nc > 0;
        d.scores_are_logits =
            any_scores && ((lo as f64) < -SCORE_TOLERANCE || (hi as f64) > 1.0 + SCORE_TOLERANCE);
        if d.config.box_format == "auto" {
            d.boxes_normalized = a.n > 0 && centre_max <= 2.0;
        }
        let mut xyxy = Vec::with_capacity(a.n);
        let mut confidence = Vec::with_capacity(a.n);
        for r in 0..a.n {
            let row = &a.pred[r * a.channels..(r + 1) * a.channels];
            xyxy.push(cxcywh_to_xyxy(d.to_input_pixels(row)));
            let best = row[4..4 + nc]
                .iter()
                .map(|&s| if d.scores_are_logits { sigmoid(s) } else { s })
                .fold(0f32, f32::max);
            confidence.push(best as f64);
        }
        check_probe_boxes(path, FAMILY, &xyxy, d.input.width, d.input.height)?;
        check_probe_detections(path, FAMILY, &confidence)?;
        Ok(d)
    }

    /// Checked `(N, C)` predictions and `(nm, mh, mw)` prototypes of one run (`_arrange`).
    pub fn arrange(&self, outputs: &[Output], when: &str) -> EdgeResult<Arranged> {
        let (pred, proto) = (
            &outputs[self.layout.pred_index],
            &outputs[self.layout.proto_index],
        );
        check_finite(&self.path, FAMILY, &self.layout.pred_name, &pred.data, when)?;
        check_finite(
            &self.path,
            FAMILY,
            &self.layout.proto_name,
            &proto.data,
            when,
        )?;
        if pred.shape.len() != 3 || proto.shape.len() != 4 {
            return Err(EdgeError::model(
                &self.path,
                format!("{FAMILY} outputs changed rank {when}"),
            ));
        }
        let (n, channels, pred_rows) = if self.layout.pred_channels_first {
            let (c, n) = (pred.shape[1], pred.shape[2]);
            let mut t = vec![0f32; n * c];
            for ci in 0..c {
                for a in 0..n {
                    t[a * c + ci] = pred.data[ci * n + a];
                }
            }
            (n, c, t)
        } else {
            (pred.shape[1], pred.shape[2], pred.data.clone())
        };
        if channels != 4 + self.layout.num_classes + self.layout.num_coeffs {
            return Err(EdgeError::model(
                &self.path,
                format!(
                    "{FAMILY} prediction output changed shape {when}: {:?}",
                    pred.shape
                ),
            ));
        }
        let (nm, mh, mw, planes) = if self.layout.proto_channels_first {
            (
                proto.shape[1],
                proto.shape[2],
                proto.shape[3],
                proto.data.clone(),
            )
        } else {
            let (mh, mw, nm) = (proto.shape[1], proto.shape[2], proto.shape[3]);
            let mut t = vec![0f32; nm * mh * mw];
            for p in 0..mh * mw {
                for k in 0..nm {
                    t[k * mh * mw + p] = proto.data[p * nm + k];
                }
            }
            (nm, mh, mw, t)
        };
        if nm != self.layout.num_coeffs {
            return Err(EdgeError::model(
                &self.path,
                format!(
                    "{FAMILY} prototype output changed shape {when}: {:?}",
                    proto.shape
                ),
            ));
        }
        Ok(Arranged {
            n,
            channels,
            pred: pred_rows,
            proto: planes,
            mh,
            mw,
        })
    }

    fn to_input_pixels(&self, row: &[f32]) -> [f64; 4] {
        let mut b = [row[0] as f64, row[1] as f64, row[2] as f64, row[3] as f64];
        if self.boxes_normalized {
            b[0] *= self.input.width as f64;
            b[2] *= self.input.width as f64;
            b[1] *= self.input.height as f64;
            b[3] *= self.input.height as f64;
        }
        b
    }

    /// Instances of a `w` × `h` frame from one run's outputs (`_segment`), most confident
    /// first.
    pub fn decode(
        &self,
        outputs: &[Output],
        lb: &Letterbox,
        w: usize,
        h: usize,
    ) -> EdgeResult<Vec<Instance>> {
        let a = self.arrange(outputs, "on an input frame")?;
        let nc = self.layout.num_classes;
        let row = |r: usize| &a.pred[r * a.channels..(r + 1) * a.channels];
        if !self.scores_are_logits {
            check_unit_scores(
                &self.path,
                FAMILY,
                "class scores",
                (0..a.n).flat_map(|r| row(r)[4..4 + nc].iter().map(|&s| s as f64)),
                "on a frame",
            )?;
        }
        let conf32 = self.conf as f32;
        let mut candidates = Vec::new();
        let mut xyxy = Vec::new();
        let mut scores = Vec::new();
        let mut classes = Vec::new();
        for r in 0..a.n {
            let p = row(r);
            // argmax (first maximum) and max with initial 0, on the clipped / sigmoid scores
            let (mut best, mut arg) = (f32::NEG_INFINITY, 0usize);
            for (k, &s) in p[4..4 + nc].iter().enumerate() {
                let s = if self.scores_are_logits {
                    sigmoid(s)
                } else {
                    s.clamp(0.0, 1.0)
                };
                if s > best {
                    best = s;
                    arg = k;
                }
            }
            let confidence = best.max(0.0);
            if confidence > conf32 {
                candidates.push(r);
                xyxy.push(cxcywh_to_xyxy(self.to_input_pixels(p)));
                scores.push(confidence as f64);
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
        let plane = a.mh * a.mw;
        let up = LinearF32::new(a.mw, a.mh, self.input.width, self.input.height);
        let (rw, rh) = (lb.resized_w, lb.resized_h);
        let frame = LinearF32::new(rw, rh, w, h);
        let thr = self.config.mask_threshold as f32;
        let mut out = Vec::with_capacity(kept.len());
        for &k in &kept {
            let r = candidates[k];
            let bbox = lb.to_original(xyxy[k], w, h);
            let coeffs = &row(r)[4 + nc..4 + nc + self.layout.num_coeffs];
            let mut probs = vec![0f32; plane];
            for (c, &coef) in coeffs.iter().enumerate() {
                let proto = &a.proto[c * plane..(c + 1) * plane];
                for (p, &v) in probs.iter_mut().zip(proto) {
                    *p += coef * v;
                }
            }
            for p in &mut probs {
                *p = sigmoid(*p);
            }
            // upsample to the input, cut the letterbox padding off
            let mut crop = vec![0f32; rw * rh];
            up.for_each(
                &probs,
                (lb.pad_x, lb.pad_x + rw),
                (lb.pad_y, lb.pad_y + rh),
                |x, y, v| {
                    crop[(y - lb.pad_y) * rw + (x - lb.pad_x)] = v;
                },
            );
            let (u0, u1) = box_span(bbox[0], bbox[2], w);
            let (v0, v1) = box_span(bbox[1], bbox[3], h);
            let mut mask = vec![false; w * h];
            if (rw, rh) == (w, h) {
                for v in v0..v1 {
                    for u in u0..u1 {
                        mask[v * w + u] = crop[v * w + u] > thr;
                    }
                }
            } else {
                frame.for_each(&crop, (u0, u1), (v0, v1), |x, y, val| {
                    mask[y * w + x] = val > thr
                });
            }
            out.push(Instance {
                mask,
                class_id: classes[k] as i32,
                confidence: scores[k],
                bbox,
                instance_id: -1,
            });
        }
        Ok(out)
    }
}

/// Pixels `u` with `lo ≤ u < hi` within `0..len` (`box_crop_mask` along one axis).
pub fn box_span(lo: f64, hi: f64, len: usize) -> (usize, usize) {
    let a = lo.ceil().clamp(0.0, len as f64) as usize;
    let b = hi.ceil().clamp(0.0, len as f64) as usize;
    (a, b.max(a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::signature::{Dim, TensorInfo};

    fn sig() -> IoSignature {
        let t = |name: &str, shape: &[usize]| TensorInfo {
            name: name.into(),
            shape: shape.iter().map(|&d| Dim::Fixed(d)).collect(),
            dtype: "tensor(float)".into(),
        };
        IoSignature {
            inputs: vec![t("images", &[1, 3, 32, 32])],
            outputs: vec![
                t("output0", &[1, 4 + 2 + 32, 5]),
                t("output1", &[1, 32, 8, 8]),
            ],
        }
    }

    #[test]
    fn layout_is_read_from_the_shapes() {
        let p = Path::new("m.onnx");
        // Channels-first prototypes when shape[1] <= shape[3] (as Python decides).
        let l = inspect_seg_layout(&sig(), p, &[1, 38, 5], &[1, 32, 40, 40]).unwrap();
        assert_eq!(
            (l.num_classes, l.pred_channels_first, l.proto_channels_first),
            (2, true, true)
        );
        let l = inspect_seg_layout(&sig(), p, &[1, 500, 38], &[1, 80, 80, 32]).unwrap();
        assert_eq!(
            (l.num_classes, l.pred_channels_first, l.proto_channels_first),
            (2, false, false)
        );
        let e = inspect_seg_layout(&sig(), p, &[1, 38, 5], &[1, 16, 40, 40])
            .unwrap_err()
            .to_string();
        assert!(e.contains("32 mask prototypes"), "{e}");
        let e = inspect_seg_layout(&sig(), p, &[1, 30, 20], &[1, 32, 40, 40])
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a YOLO-seg export"), "{e}");
        let mut one = sig();
        one.outputs.truncate(1);
        let e = outputs_by_rank(&one, p).unwrap_err().to_string();
        assert!(e.contains("use the detector backend"), "{e}");
    }

    #[test]
    fn box_span_follows_the_half_open_convention() {
        assert_eq!(box_span(1.0, 3.0, 10), (1, 3));
        assert_eq!(box_span(0.5, 2.5, 10), (1, 3));
        assert_eq!(box_span(-4.0, 20.0, 10), (0, 10));
        assert_eq!(box_span(5.0, 5.0, 10), (5, 5));
    }
}
