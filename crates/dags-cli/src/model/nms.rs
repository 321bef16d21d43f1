//! Class-aware non-maximum suppression as the Python decoders run it
//! (`onnx_runtime.nms`: OpenCV's `cv2.dnn.NMSBoxesBatched` with score threshold 0, then a
//! stable sort by score and the first `max_det`), plus the box helpers of the decoders.
//!
//! OpenCV's rule, followed step by step: boxes become `Rect2d` (`x, y, w, h` in f64) shifted
//! by `class · (max coordinate + 1)` so different classes never overlap; candidates with score
//! `> 0` are stably sorted by their `f32` score, highest first; a candidate is kept when its
//! overlap with every kept box is `≤` the IoU threshold, overlap being
//! `1 − (float)(1 − inter / (area_a + area_b − inter))` with `Rect2d` areas `w · h` and an empty
//! intersection counted as 0 (two boxes of zero total area overlap fully).

/// `(N, 4)` centre-size boxes → corners (`cxcywh_to_xyxy`).
pub fn cxcywh_to_xyxy(b: [f64; 4]) -> [f64; 4] {
    [
        b[0] - b[2] / 2.0,
        b[1] - b[3] / 2.0,
        b[0] + b[2] / 2.0,
        b[1] + b[3] / 2.0,
    ]
}

/// Intersection over union of two `x1 y1 x2 y2` boxes (`base.box_iou`; 0 for an empty union).
pub fn box_iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

#[derive(Debug, Clone, Copy)]
struct Rect2d {
    x: f64,
    y: f64,
    w: f64,
    h: f64,
}

impl Rect2d {
    fn area(&self) -> f64 {
        self.w * self.h
    }

    /// OpenCV's `Rect_ & Rect_` area: 0 when the intersection is empty.
    fn intersection_area(&self, o: &Rect2d) -> f64 {
        let x1 = self.x.max(o.x);
        let y1 = self.y.max(o.y);
        let w = (self.x + self.w).min(o.x + o.w) - x1;
        let h = (self.y + self.h).min(o.y + o.h) - y1;
        if w <= 0.0 || h <= 0.0 {
            0.0
        } else {
            w * h
        }
    }

    /// `rectOverlap`: `1 − (float) jaccardDistance`.
    fn overlap(&self, o: &Rect2d) -> f32 {
        let (aa, ab) = (self.area(), o.area());
        let distance = if aa + ab <= f64::EPSILON {
            0.0
        } else {
            let inter = self.intersection_area(o);
            1.0 - inter / (aa + ab - inter)
        };
        1.0 - distance as f32
    }
}

/// Indices kept by class-aware NMS, highest score first, at most `max_det`.
///
/// `scores` are the decoder's confidences (f64); OpenCV sorts and thresholds on their `f32`
/// values, the final order is a stable sort on the f64 values, as in Python.
pub fn nms(
    boxes_xyxy: &[[f64; 4]],
    scores: &[f64],
    class_ids: &[i64],
    iou_threshold: f64,
    max_det: usize,
) -> Vec<usize> {
    let n = scores.len();
    if n == 0 {
        return Vec::new();
    }
    let rects: Vec<Rect2d> = boxes_xyxy
        .iter()
        .map(|b| Rect2d {
            x: b[0],
            y: b[1],
            w: b[2] - b[0],
            h: b[3] - b[1],
        })
        .collect();
    let mut max_coord = 0f64;
    for r in &rects {
        max_coord = max_coord.max(r.x).max(r.y).max(r.x + r.w).max(r.y + r.h);
    }
    let shifted: Vec<Rect2d> = rects
        .iter()
        .zip(class_ids)
        .map(|(r, &c)| {
            let offset = (c as i32) as f64 * (max_coord + 1.0);
            Rect2d {
                x: r.x + offset,
                y: r.y + offset,
                w: r.w,
                h: r.h,
            }
        })
        .collect();
    let scores32: Vec<f32> = scores.iter().map(|&s| s as f32).collect();
    let mut order: Vec<usize> = (0..n).filter(|&i| scores32[i] > 0.0).collect();
    order.sort_by(|&a, &b| {
        scores32[b]
            .partial_cmp(&scores32[a])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let threshold = iou_threshold as f32;
    let mut keep: Vec<usize> = Vec::new();
    for &i in &order {
        if keep
            .iter()
            .all(|&k| shifted[i].overlap(&shifted[k]) <= threshold)
        {
            keep.push(i);
        }
    }
    keep.sort_by(|&a, &b| {
        scores[b]
            .partial_cmp(&scores[a])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    keep.truncate(max_det);
    keep
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suppresses_overlaps_within_a_class_only() {
        let boxes = [
            [0.0, 0.0, 10.0, 10.0],
            [1.0, 0.0, 11.0, 10.0], // IoU 9/11 with box 0
            [1.0, 0.0, 11.0, 10.0], // same box, other class
            [20.0, 20.0, 30.0, 30.0],
        ];
        let scores = [0.9, 0.8, 0.7, 0.6];
        let keep = nms(&boxes, &scores, &[0, 0, 1, 0], 0.45, 100);
        assert_eq!(keep, vec![0, 2, 3]);
    }

    #[test]
    fn threshold_is_inclusive_and_float_boxes_are_not_truncated() {
        // IoU = 4.1 * 10 / (200 - 41) = 0.2579 (integer rects would give 0.333).
        let boxes = [[0.0, 0.0, 10.0, 10.0], [5.9, 0.0, 15.9, 10.0]];
        assert_eq!(nms(&boxes, &[0.9, 0.8], &[0, 0], 0.3, 100), vec![0, 1]);
        assert_eq!(nms(&boxes, &[0.9, 0.8], &[0, 0], 0.25, 100), vec![0]);
        // IoU exactly 1/3 at threshold 1/3: kept (overlap <= threshold).
        let boxes = [[0.0, 0.0, 2.0, 1.0], [1.0, 0.0, 3.0, 1.0]];
        assert_eq!(nms(&boxes, &[0.9, 0.8], &[0, 0], 1.0 / 3.0, 100).len(), 2);
    }

    #[test]
    fn ties_keep_index_order_and_max_det_cuts_after_nms() {
        let boxes = [
            [0.0, 0.0, 1.0, 1.0],
            [5.0, 5.0, 6.0, 6.0],
            [9.0, 9.0, 10.0, 10.0],
        ];
        assert_eq!(
            nms(&boxes, &[0.5, 0.7, 0.7], &[0, 0, 0], 0.5, 100),
            vec![1, 2, 0]
        );
        assert_eq!(
            nms(&boxes, &[0.5, 0.7, 0.7], &[0, 0, 0], 0.5, 2),
            vec![1, 2]
        );
        assert!(nms(&[], &[], &[], 0.5, 10).is_empty());
    }

    #[test]
    fn zero_scores_are_dropped() {
        let boxes = [[0.0, 0.0, 1.0, 1.0], [5.0, 5.0, 6.0, 6.0]];
        assert_eq!(nms(&boxes, &[0.0, 0.2], &[0, 0], 0.5, 10), vec![1]);
    }

    #[test]
    fn box_helpers() {
        assert_eq!(cxcywh_to_xyxy([5.0, 5.0, 4.0, 2.0]), [3.0, 4.0, 7.0, 6.0]);
        assert!((box_iou([0.0, 0.0, 2.0, 2.0], [1.0, 0.0, 3.0, 2.0]) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(box_iou([0.0; 4], [0.0; 4]), 0.0);
    }
}
