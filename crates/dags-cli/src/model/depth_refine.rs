//! Depth-refined box masks: the object's depth cluster inside a detector's box, the rules of
//! `dags_slam.semantics.depth_refine` (`refine_box_mask`), with NumPy's and OpenCV's arithmetic
//! where the result depends on it.
//!
//! 1. Candidate reference depths: the median valid depth of the box's central window
//!    (`centre_fraction` of its width and height), then the mean depths of the nearest peaks of
//!    a `peak_bin_m` histogram of the box's valid depths holding at least `min_peak_fraction`.
//! 2. Per candidate the depth range grows from it over a `bin_m` histogram both ways while bins
//!    are populated (a run of empty bins longer than `gap_m` ends it), at most `max_extent_m`
//!    either side; in-range pixels, with missing-depth holes bridged by an elliptic
//!    `close_px` closing and components under `min_component_fraction` of the box dropped, form
//!    the candidate mask.
//! 3. Score = IoU(mask's tight box, detection box) − share of the valid depths in a band just
//!    outside the box (`ring_fraction`) that fall in the range. The nearest candidate scoring at
//!    least `accept_score` wins, else the best score (first on ties).
//!
//! `method = "centre"` keeps the central-window candidate and the 8-connected components
//! touching that window. Pixels already claimed by a more confident instance are not valid
//! depth. Without usable depth (under `min_valid` of the box valid) the box itself, minus
//! claimed pixels, is the mask.
//!
//! Float details kept from NumPy: depths and histogram edges are `f32` (edges from
//! `linspace` in f64), bin indices as `np.histogram` computes them, means by NumPy's pairwise
//! `f32` summation, the start bin by `searchsorted` in f64. Component labels are numbered in
//! raster order of their first pixel (only the `centre` method's fallback — the largest
//! component, first on ties — can see the numbering; OpenCV's block-based labelling orders
//! equal-sized ties the same way except in rare stripe cases).

use super::config::DepthRefineConfig;
use super::nms::box_iou;
use crate::error::{EdgeError, EdgeResult};
use crate::instances::mask_box;

/// The mask (`w` × `h`, row-major) of the object in `bbox`, and whether depth was used.
pub fn refine_box_mask(
    depth: &[f32],
    w: usize,
    h: usize,
    bbox: [f64; 4],
    config: &DepthRefineConfig,
    claimed: Option<&[bool]>,
) -> EdgeResult<(Vec<bool>, bool)> {
    if config.method != "fit" && config.method != "centre" {
        return Err(EdgeError::invalid(
            "depth refinement method",
            format!("must be 'fit' or 'centre', got {:?}", config.method),
        ));
    }
    if depth.len() != w * h {
        return Err(EdgeError::invalid(
            "depth",
            format!("{} values for a {w}x{h} frame", depth.len()),
        ));
    }
    let mut mask = vec![false; w * h];
    let u0 = (bbox[0].ceil().max(0.0) as usize).min(w);
    let v0 = (bbox[1].ceil().max(0.0) as usize).min(h);
    let u1 = bbox[2].ceil().clamp(0.0, w as f64) as usize;
    let v1 = bbox[3].ceil().clamp(0.0, h as f64) as usize;
    if u1 <= u0 || v1 <= v0 {
        return Ok((mask, false));
    }
    let (bw, bh) = (u1 - u0, v1 - v0);
    let mut crop = Vec::with_capacity(bw * bh);
    let mut valid = Vec::with_capacity(bw * bh);
    for v in v0..v1 {
        for u in u0..u1 {
            let d = depth[v * w + u];
            crop.push(d);
            valid.push(d > 0.0 && !claimed.is_some_and(|c| c[v * w + u]));
        }
    }
    let n_valid = valid.iter().filter(|&&b| b).count();
    if (n_valid as f64 / (bw * bh) as f64) < config.min_valid {
        for v in v0..v1 {
            for u in u0..u1 {
                mask[v * w + u] = !claimed.is_some_and(|c| c[v * w + u]);
            }
        }
        return Ok((mask, false));
    }
    let cw = ((bw as f64 * config.centre_fraction).round_ties_even() as usize).clamp(1, bw);
    let ch = ((bh as f64 * config.centre_fraction).round_ties_even() as usize).clamp(1, bh);
    let (cu, cv) = ((bw - cw) / 2, (bh - ch) / 2);
    let in_centre = |i: usize| {
        let (x, y) = (i % bw, i / bw);
        x >= cu && x < cu + cw && y >= cv && y < cv + ch
    };
    let values: Vec<f32> = (0..bw * bh)
        .filter(|&i| valid[i])
        .map(|i| crop[i])
        .collect();
    let centre_depths: Vec<f32> = (0..bw * bh)
        .filter(|&i| valid[i] && in_centre(i))
        .map(|i| crop[i])
        .collect();
    let centre_ref = median_f32(if centre_depths.is_empty() {
        &values
    } else {
        &centre_depths
    }) as f64;
    let paste = |mask: &mut Vec<bool>, inside: &[bool]| {
        for y in 0..bh {
            for x in 0..bw {
                mask[(v0 + y) * w + u0 + x] = inside[y * bw + x];
            }
        }
    };
    let in_range = |low: f32, high: f32| -> Vec<bool> {
        (0..bw * bh)
            .map(|i| valid[i] && crop[i] >= low && crop[i] <= high)
            .collect()
    };
    if config.method == "centre" {
        let (low, high) = grow_range(&values, centre_ref, config);
        let inside = close(&in_range(low, high), &valid, bw, bh, config.close_px);
        let centre: Vec<bool> = (0..bw * bh).map(in_centre).collect();
        paste(&mut mask, &components_touching(&inside, &centre, bw, bh));
        return Ok((mask, true));
    }
    let ring = ring_values(depth, w, h, (u0, v0, u1, v1), config.ring_fraction);
    let mut candidates = candidate_depths(&values, centre_ref, config);
    candidates.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    let mut seen: Vec<(f32, f32)> = Vec::new();
    let mut scored: Vec<(f64, Vec<bool>)> = Vec::new();
    let box_area_px = config.min_component_fraction * bh as f64 * bw as f64;
    for d_ref in candidates {
        let (low, high) = grow_range(&values, d_ref, config);
        if seen.contains(&(low, high)) {
            continue;
        }
        seen.push((low, high));
        let inside = close(&in_range(low, high), &valid, bw, bh, config.close_px);
        let inside = drop_specks(&inside, bw, bh, box_area_px);
        if !inside.iter().any(|&b| b) {
            continue;
        }
        let fit = box_iou(mask_box(&inside, bw, bh), [0.0, 0.0, bw as f64, bh as f64]);
        let spill = if ring.is_empty() {
            0.0
        } else {
            ring.iter().filter(|&&d| d >= low && d <= high).count() as f64 / ring.len() as f64
        };
        scored.push((fit - spill, inside));
    }
    if scored.is_empty() {
        return Ok((mask, true));
    }
    let chosen = match scored.iter().position(|c| c.0 >= config.accept_score) {
        Some(k) => k,
        None => {
            let mut best = 0;
            for (k, c) in scored.iter().enumerate() {
                if c.0 > scored[best].0 {
                    best = k;
                }
            }
            best
        }
    };
    paste(&mut mask, &scored[chosen].1);
    Ok((mask, true))
}

/// NumPy's float32 pairwise sum (`add.reduce` of a contiguous array).
pub fn pairwise_sum_f32(a: &[f32]) -> f32 {
    let n = a.len();
    if n < 8 {
        let mut r = -0.0f32;
        for &x in a {
            r += x;
        }
        r
    } else if n <= 128 {
        let mut r = [0f32; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - n % 8 {
            for j in 0..8 {
                r[j] += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += a[i];
            i += 1;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum_f32(&a[..n2]) + pairwise_sum_f32(&a[n2..])
    }
}

/// `np.mean` of a float32 array (pairwise f32 sum, divided in f64, rounded to f32).
pub fn mean_f32(a: &[f32]) -> f32 {
    ((0.0f32 + pairwise_sum_f32(a)) as f64 / a.len() as f64) as f32
}

/// `np.median` of a float32 array (the middle value, or the f32 mean of the middle two).
pub fn median_f32(a: &[f32]) -> f32 {
    if a.is_empty() {
        return f32::NAN;
    }
    let mut v = a.to_vec();
    v.sort_by(|x, y| x.partial_cmp(y).unwrap_or(std::cmp::Ordering::Equal));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        ((v[n / 2 - 1] + v[n / 2]) as f64 / 2.0) as f32
    }
}

/// `np.histogram(values, bins, range=(first, last))` of float32 values with Python-float
/// range: counts and the float32 edges.
pub fn histogram_f32(values: &[f32], bins: usize, first: f64, last: f64) -> (Vec<usize>, Vec<f32>) {
    let (first, last) = if first == last {
        (first - 0.5, last + 0.5)
    } else {
        (first, last)
    };
    // linspace in f64, cast to f32
    let delta = last - first;
    let step = delta / bins as f64;
    let mut edges: Vec<f32> = (0..=bins)
        .map(|i| {
            if i == bins {
                last as f32
            } else {
                (i as f64 * step + first) as f32
            }
        })
        .collect();
    if bins == 0 {
        edges.truncate(1);
    }
    let (first32, last32) = (first as f32, last as f32);
    let denom = last - first;
    let mut counts = vec![0usize; bins];
    for &x in values {
        if !(x >= first32 && x <= last32) {
            continue;
        }
        let f = ((x - first32) as f64 / denom) * bins as f64;
        let mut k = f as i64;
        if k == bins as i64 {
            k -= 1;
        }
        let mut k = k.clamp(0, bins as i64 - 1) as usize;
        if x < edges[k] && k > 0 {
            k -= 1;
        }
        if x >= edges[k + 1] && k != bins - 1 {
            k += 1;
        }
        counts[k] += 1;
    }
    (counts, edges)
}

/// The centre median first, then the nearest histogram peaks holding enough of the box
/// (`_candidate_depths`).
fn candidate_depths(values: &[f32], centre_ref: f64, config: &DepthRefineConfig) -> Vec<f64> {
    let lo = values.iter().copied().fold(f32::INFINITY, f32::min) as f64;
    let hi = values.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
    let bins = (((hi - lo) / config.peak_bin_m).ceil() as usize + 1).max(1);
    let (counts, edges) = histogram_f32(values, bins, lo, lo + bins as f64 * config.peak_bin_m);
    let padded = |k: usize| {
        if k == 0 || k > counts.len() {
            0
        } else {
            counts[k - 1]
        }
    };
    let need = config.min_peak_fraction * values.len() as f64;
    let peaks: Vec<usize> = (0..counts.len())
        .filter(|&k| {
            padded(k + 1) >= padded(k) && padded(k + 1) > padded(k + 2) && counts[k] as f64 >= need
        })
        .collect();
    let mut out = vec![centre_ref];
    for &k in peaks.iter().take(config.max_candidates) {
        let in_bin: Vec<f32> = values
            .iter()
            .copied()
            .filter(|&v| v >= edges[k] && v < edges[k + 1])
            .collect();
        out.push(if in_bin.is_empty() {
            (edges[k] + edges[k + 1]) as f64 / 2.0
        } else {
            mean_f32(&in_bin) as f64
        });
    }
    out
}

/// The depth range grown from `d_ref` (`_grow_range`): lower and upper edge (f32 values).
fn grow_range(values: &[f32], d_ref: f64, config: &DepthRefineConfig) -> (f32, f32) {
    let bins = ((2.0 * config.max_extent_m / config.bin_m).ceil() as usize).max(1);
    let lo_edge = d_ref - bins as f64 * config.bin_m / 2.0;
    let (counts, edges) =
        histogram_f32(values, bins, lo_edge, lo_edge + bins as f64 * config.bin_m);
    let need = (config.min_bin_fraction * values.len() as f64).max(1.0);
    let populated: Vec<bool> = counts.iter().map(|&c| c as f64 >= need).collect();
    // searchsorted(edges, d_ref, side="right") - 1, in f64
    let right = edges.iter().filter(|&&e| (e as f64) <= d_ref).count() as i64;
    let start = (right - 1).clamp(0, counts.len() as i64 - 1) as usize;
    let max_gap = ((config.gap_m / config.bin_m).round_ties_even() as usize).max(1);
    let walk = |step: i64| -> usize {
        let (mut last, mut empty, mut k) = (start, 0usize, start as i64);
        while k + step >= 0 && k + step < counts.len() as i64 {
            k += step;
            if populated[k as usize] {
                last = k as usize;
                empty = 0;
            } else {
                empty += 1;
                if empty > max_gap {
                    break;
                }
            }
        }
        last
    };
    (edges[walk(-1)], edges[walk(1) + 1])
}

/// Valid depths in a band just outside the box (`_ring`).
fn ring_values(
    depth: &[f32],
    w: usize,
    h: usize,
    (u0, v0, u1, v1): (usize, usize, usize, usize),
    fraction: f64,
) -> Vec<f32> {
    let mu = (((u1 - u0) as f64 * fraction).round_ties_even() as usize).max(2);
    let mv = (((v1 - v0) as f64 * fraction).round_ties_even() as usize).max(2);
    let (uu0, vv0) = (u0.saturating_sub(mu), v0.saturating_sub(mv));
    let (uu1, vv1) = ((u1 + mu).min(w), (v1 + mv).min(h));
    let mut out = Vec::new();
    for v in vv0..vv1 {
        for u in uu0..uu1 {
            let inside = u >= u0 && u < u1 && v >= v0 && v < v1;
            let d = depth[v * w + u];
            if !inside && d > 0.0 {
                out.push(d);
            }
        }
    }
    out
}

/// OpenCV's `getStructuringElement(MORPH_ELLIPSE, (k, k))` as `(dx, dy)` offsets from the
/// anchor (the centre).
pub fn ellipse_offsets(k: usize) -> Vec<(i64, i64)> {
    let (r, c) = ((k / 2) as i64, (k / 2) as i64);
    let inv_r2 = if r > 0 { 1.0 / (r * r) as f64 } else { 0.0 };
    let mut out = Vec::new();
    for i in 0..k as i64 {
        let dy = i - r;
        let (j1, j2) = if k == 1 {
            (0, 1)
        } else if dy.abs() <= r {
            let dx =
                (c as f64 * (((r * r - dy * dy) as f64) * inv_r2).sqrt()).round_ties_even() as i64;
            ((c - dx).max(0), (c + dx + 1).min(k as i64))
        } else {
            (0, 0)
        };
        for j in j1..j2 {
            out.push((j - c, i - r));
        }
    }
    out
}

/// Binary dilation (`max`) or erosion (`min`) with outside pixels ignored (OpenCV's default
/// constant border for morphology).
fn morph(src: &[bool], w: usize, h: usize, offsets: &[(i64, i64)], dilate: bool) -> Vec<bool> {
    let mut out = vec![false; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let mut acc = !dilate;
            for &(dx, dy) in offsets {
                let (sx, sy) = (x + dx, y + dy);
                if sx < 0 || sy < 0 || sx >= w as i64 || sy >= h as i64 {
                    continue;
                }
                let s = src[sy as usize * w + sx as usize];
                if dilate && s {
                    acc = true;
                    break;
                }
                if !dilate && !s {
                    acc = false;
                    break;
                }
            }
            out[y as usize * w + x as usize] = acc;
        }
    }
    out
}

/// `_close`: a `close_px` elliptic closing that only fills pixels without depth.
fn close(inside: &[bool], valid: &[bool], w: usize, h: usize, close_px: i32) -> Vec<bool> {
    if close_px <= 1 {
        return inside.to_vec();
    }
    let k = ellipse_offsets(close_px as usize);
    let closed = morph(&morph(inside, w, h, &k, true), w, h, &k, false);
    (0..w * h)
        .map(|i| inside[i] || (closed[i] && !valid[i]))
        .collect()
}

/// 8-connected component labels (1.., raster order of first pixel; 0 = background) and the
/// area of each label.
pub fn components(inside: &[bool], w: usize, h: usize) -> (Vec<u32>, Vec<usize>) {
    let mut labels = vec![0u32; w * h];
    let mut areas = vec![0usize];
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !inside[start] || labels[start] != 0 {
            continue;
        }
        let label = areas.len() as u32;
        areas.push(0);
        labels[start] = label;
        stack.push(start);
        while let Some(p) = stack.pop() {
            areas[label as usize] += 1;
            let (x, y) = ((p % w) as i64, (p / w) as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let q = ny as usize * w + nx as usize;
                    if inside[q] && labels[q] == 0 {
                        labels[q] = label;
                        stack.push(q);
                    }
                }
            }
        }
    }
    (labels, areas)
}

/// `_drop_specks`: components smaller than `max(1, min_size)` pixels removed.
fn drop_specks(inside: &[bool], w: usize, h: usize, min_size: f64) -> Vec<bool> {
    let (labels, areas) = components(inside, w, h);
    let need = min_size.max(1.0);
    labels
        .iter()
        .map(|&l| l > 0 && areas[l as usize] as f64 >= need)
        .collect()
}

/// `_components_touching`: the components meeting the centre window, else the largest.
fn components_touching(inside: &[bool], centre: &[bool], w: usize, h: usize) -> Vec<bool> {
    let (labels, areas) = components(inside, w, h);
    let mut keep = vec![false; areas.len()];
    let mut any = false;
    for i in 0..w * h {
        if centre[i] && inside[i] && labels[i] > 0 {
            keep[labels[i] as usize] = true;
            any = true;
        }
    }
    if !any && areas.len() > 1 {
        let mut best = 1;
        for l in 2..areas.len() {
            if areas[l] > areas[best] {
                best = l;
            }
        }
        keep[best] = true;
    }
    labels.iter().map(|&l| l > 0 && keep[l as usize]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::config::SemanticsDefaults;

    fn config() -> DepthRefineConfig {
        SemanticsDefaults::builtin().unwrap().depth_refine
    }

    #[test]
    fn ellipse_kernel_matches_opencv() {
        // cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)): rows 1-3 full, rows 0 and 4
        // only their centre cell (17 cells); (3, 3) is a plus (5 cells).
        let k = ellipse_offsets(5);
        assert_eq!(k.len(), 1 + 5 + 5 + 5 + 1);
        assert!(k.contains(&(0, -2)) && !k.contains(&(1, -2)) && k.contains(&(-2, -1)));
        assert_eq!(ellipse_offsets(3).len(), 5);
    }

    #[test]
    fn numpy_float_helpers() {
        assert_eq!(median_f32(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median_f32(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        // Pairwise f32 sum (numpy.add.reduce) of 300 values differs from a running sum.
        let v: Vec<f32> = (0..300)
            .map(|i| ((i * 7919 % 19000 + 1000) as f32) / 5000.0)
            .collect();
        let running = v.iter().fold(0f32, |a, &b| a + b);
        let pw = pairwise_sum_f32(&v);
        assert!((pw - running).abs() < 1e-2);
        assert_eq!(mean_f32(&[1.0, 2.0]), 1.5);
    }

    #[test]
    fn histogram_like_numpy() {
        let (counts, edges) = histogram_f32(&[0.1, 0.15, 0.2, 0.399, 0.4, 0.5], 3, 0.1, 0.4);
        assert_eq!(counts, vec![2, 1, 2]); // 0.4 (the last edge) goes to the last bin
        assert_eq!(edges.len(), 4);
        assert_eq!(edges[3], 0.4f32);
    }

    #[test]
    fn components_and_specks() {
        #[rustfmt::skip]
        let m = [
            true,  true,  false, false,
            false, false, false, true,
            false, false, true,  false,
        ];
        let (labels, areas) = components(&m, 4, 3);
        assert_eq!(areas, vec![0, 2, 2]); // the diagonal pair is one 8-connected component
        assert_eq!(labels[0], 1);
        assert_eq!(labels[10], 2);
        assert_eq!(drop_specks(&m, 4, 3, 3.0), vec![false; 12]);
        assert_eq!(drop_specks(&m, 4, 3, 0.5), m.to_vec());
    }

    /// A person 1 m away in front of a wall at 3 m: the mask is the person's pixels.
    #[test]
    fn person_in_front_of_a_wall() {
        let (w, h) = (40, 60);
        let mut depth = vec![3.0f32; w * h];
        for v in 10..50 {
            for u in 12..28 {
                depth[v * w + u] = 1.0 + 0.001 * (v as f32);
            }
        }
        let bbox = [10.0, 8.0, 30.0, 52.0];
        let (mask, used) = refine_box_mask(&depth, w, h, bbox, &config(), None).unwrap();
        assert!(used);
        for v in 0..h {
            for u in 0..w {
                let person = (10..50).contains(&v) && (12..28).contains(&u);
                assert_eq!(mask[v * w + u], person, "pixel ({u}, {v})");
            }
        }
        // Without depth the box is the mask, minus claimed pixels.
        let mut claimed = vec![false; w * h];
        claimed[20 * w + 15] = true;
        let (mask, used) =
            refine_box_mask(&vec![0.0; w * h], w, h, bbox, &config(), Some(&claimed)).unwrap();
        assert!(!used);
        assert_eq!(mask.iter().filter(|&&m| m).count(), 20 * 44 - 1);
        // An empty box gives an empty mask.
        let (mask, used) =
            refine_box_mask(&depth, w, h, [5.0, 5.0, 5.0, 9.0], &config(), None).unwrap();
        assert!(!used && !mask.iter().any(|&m| m));
    }

    #[test]
    fn centre_method_keeps_components_touching_the_centre() {
        let (w, h) = (20, 20);
        let mut depth = vec![2.0f32; w * h];
        for v in 5..15 {
            for u in 5..15 {
                depth[v * w + u] = 1.0;
            }
        }
        let mut cfg = config();
        cfg.method = "centre".into();
        let (mask, used) =
            refine_box_mask(&depth, w, h, [4.0, 4.0, 16.0, 16.0], &cfg, None).unwrap();
        assert!(used);
        assert_eq!(mask.iter().filter(|&&m| m).count(), 100);
        cfg.method = "nope".into();
        assert!(refine_box_mask(&depth, w, h, [4.0, 4.0, 16.0, 16.0], &cfg, None).is_err());
    }
}
