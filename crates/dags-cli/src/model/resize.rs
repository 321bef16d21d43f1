//! Image resampling as OpenCV's `cv2.resize` computes it, which the Python decoders call:
//! `INTER_LINEAR` on uint8 (fixed point, 11-bit weights, OpenCV's SIMD rounding), `INTER_AREA`
//! when shrinking uint8 images (integer factors: block means; otherwise the fractional-coverage
//! tables of `computeResizeAreaTab`, accumulated in `f32`), and `INTER_LINEAR` on `f32` planes
//! (mask probabilities). Pixel centres are half-pixel aligned
//! (`src = (dst + 0.5) · src_len / dst_len − 0.5`), borders replicate.
//!
//! How close: the uint8 paths follow OpenCV's arithmetic operation by operation (the linear
//! vertical pass with the truncating rounding of its vectorised kernel, which the PyPI wheels
//! apply to whole rows) and are bit-exact against opencv-python-headless 5.1: on the synthetic
//! cases of `tests/integration/models.rs` and on both letterboxes (320 area, 416 bilinear) of the shared
//! bus.jpg and zidane.jpg. The f32 path can differ from OpenCV's in the last float bit where
//! OpenCV hands the image to IPP or fuses multiply-adds (1e-5 on the test planes).

/// One output index of a bilinear axis: the source index (clamped) and its two weights.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tap {
    /// First source sample (already clamped to `0..len`).
    src: usize,
    /// Second source sample (clamped; equal to `src` at the borders).
    next: usize,
    /// Weights of `src` and `next` as OpenCV computes them (`1 − f`, `f`, in `f32`).
    w0: f32,
    w1: f32,
}

/// OpenCV's `scale_x = 1 / (dst / src)` (computed the same way: both divisions in f64).
fn cv_scale(src_len: usize, dst_len: usize) -> f64 {
    1.0 / (dst_len as f64 / src_len as f64)
}

/// `(sx, fx)` for destination index `d`: `fx = (float)((d + 0.5)·scale − 0.5)`, `sx = ⌊fx⌋`,
/// `fx −= sx` (in f32, as OpenCV).
fn raw_tap(d: usize, scale: f64) -> (i64, f32) {
    let f = ((d as f64 + 0.5) * scale - 0.5) as f32;
    let s = f.floor();
    (s as i64, f - s)
}

/// Column taps: outside the image the fraction is zeroed and the index clamped.
fn column_taps(src_len: usize, dst_len: usize) -> Vec<Tap> {
    let scale = cv_scale(src_len, dst_len);
    let last = src_len as i64 - 1;
    (0..dst_len)
        .map(|d| {
            let (mut s, mut f) = raw_tap(d, scale);
            if s < 0 {
                s = 0;
                f = 0.0;
            }
            if s >= last {
                s = last;
                f = 0.0;
            }
            let s = s as usize;
            Tap {
                src: s,
                next: (s + 1).min(src_len - 1),
                w0: 1.0 - f,
                w1: f,
            }
        })
        .collect()
}

/// Row taps: the fraction is kept and both rows are clipped into the image (OpenCV clips the
/// row pointers, not the weights).
fn row_taps(src_len: usize, dst_len: usize) -> Vec<Tap> {
    let scale = cv_scale(src_len, dst_len);
    let clip = |r: i64| r.clamp(0, src_len as i64 - 1) as usize;
    (0..dst_len)
        .map(|d| {
            let (s, f) = raw_tap(d, scale);
            Tap {
                src: clip(s),
                next: clip(s + 1),
                w0: 1.0 - f,
                w1: f,
            }
        })
        .collect()
}

/// `saturate_cast<short>(w · 2048)` (round half to even).
fn fixed_weight(w: f32) -> i32 {
    ((w * 2048.0).round_ties_even() as i32).clamp(i16::MIN as i32, i16::MAX as i32)
}

fn saturate_u8(v: i64) -> u8 {
    v.clamp(0, 255) as u8
}

/// `saturate_cast<uchar>(float)`: round half to even, clamp.
fn saturate_u8_f32(v: f32) -> u8 {
    v.round_ties_even().clamp(0.0, 255.0) as u8
}

/// Interleaved uint8 image (`cn` channels) resized with OpenCV's `INTER_LINEAR`.
///
/// An exact 2× shrink on both axes is OpenCV's `INTER_AREA` (it switches there too).
pub fn resize_linear_u8(
    src: &[u8],
    sw: usize,
    sh: usize,
    cn: usize,
    dw: usize,
    dh: usize,
) -> Vec<u8> {
    if let (Some(2), Some(2)) = (integer_factor(sw, dw), integer_factor(sh, dh)) {
        return area_fast_u8(src, sw, cn, dw, dh, 2, 2);
    }
    let cols = column_taps(sw, dw);
    let rows = row_taps(sh, dh);
    let cols_fixed: Vec<(usize, usize, i32, i32)> = cols
        .iter()
        .map(|t| (t.src, t.next, fixed_weight(t.w0), fixed_weight(t.w1)))
        .collect();
    let width = dw * cn;
    let horizontal = |r: usize| -> Vec<i32> {
        let row = &src[r * sw * cn..(r + 1) * sw * cn];
        let mut out = vec![0i32; width];
        for (dx, &(s, n, a0, a1)) in cols_fixed.iter().enumerate() {
            for k in 0..cn {
                out[dx * cn + k] = if n == s {
                    row[s * cn + k] as i32 * 2048
                } else {
                    row[s * cn + k] as i32 * a0 + row[n * cn + k] as i32 * a1
                };
            }
        }
        out
    };
    let mut out = vec![0u8; width * dh];
    let mut rows_h: Vec<Option<Vec<i32>>> = vec![None; sh];
    for (dy, t) in rows.iter().enumerate() {
        let (b0, b1) = (fixed_weight(t.w0), fixed_weight(t.w1));
        for r in [t.src, t.next] {
            if rows_h[r].is_none() {
                rows_h[r] = Some(horizontal(r));
            }
        }
        let (Some(s0), Some(s1)) = (&rows_h[t.src], &rows_h[t.next]) else {
            continue;
        };
        let dst = &mut out[dy * width..(dy + 1) * width];
        // OpenCV's vectorised vertical pass (the PyPI wheel uses it for the whole row,
        // tails included): ((S0 >> 4) · b0 >> 16) + ((S1 >> 4) · b1 >> 16), then (v + 2) >> 2,
        // in saturating 16-bit lanes.
        for (x, d) in dst.iter_mut().enumerate() {
            let p0 = ((s0[x] >> 4).clamp(i16::MIN as i32, i16::MAX as i32) * b0) >> 16;
            let p1 = ((s1[x] >> 4).clamp(i16::MIN as i32, i16::MAX as i32) * b1) >> 16;
            let sum = (p0 + p1).clamp(i16::MIN as i32, i16::MAX as i32);
            *d = saturate_u8(((sum + 2) >> 2) as i64);
        }
    }
    out
}

/// `Some(k)` when OpenCV treats `src / dst` as the integer factor `k` (`|1/(dst/src) − k| <
/// ε`, and `src = k · dst`).
fn integer_factor(src_len: usize, dst_len: usize) -> Option<usize> {
    let scale = cv_scale(src_len, dst_len);
    let k = scale.round();
    if (scale - k).abs() < f64::EPSILON && k >= 1.0 && (k as usize) * dst_len == src_len {
        Some(k as usize)
    } else {
        None
    }
}

/// OpenCV's `INTER_AREA` for an interleaved uint8 image that shrinks on both axes (the only
/// case the decoders use it for; anything else falls back to [`resize_linear_u8`]).
pub fn resize_area_u8(
    src: &[u8],
    sw: usize,
    sh: usize,
    cn: usize,
    dw: usize,
    dh: usize,
) -> Vec<u8> {
    if dw > sw || dh > sh {
        return resize_linear_u8(src, sw, sh, cn, dw, dh);
    }
    if let (Some(kx), Some(ky)) = (integer_factor(sw, dw), integer_factor(sh, dh)) {
        return area_fast_u8(src, sw, cn, dw, dh, kx, ky);
    }
    let xtab = area_table(sw, dw, cv_scale(sw, dw));
    let ytab = area_table(sh, dh, cv_scale(sh, dh));
    let width = dw * cn;
    let mut out = vec![0u8; width * dh];
    let mut buf = vec![0f32; width];
    let mut sum = vec![0f32; width];
    let mut prev_dy = ytab.first().map(|e| e.dst).unwrap_or(0);
    for e in &ytab {
        let row = &src[e.src * sw * cn..(e.src + 1) * sw * cn];
        buf.iter_mut().for_each(|b| *b = 0.0);
        for x in &xtab {
            for k in 0..cn {
                buf[x.dst * cn + k] += row[x.src * cn + k] as f32 * x.alpha;
            }
        }
        if e.dst != prev_dy {
            let d = &mut out[prev_dy * width..(prev_dy + 1) * width];
            for i in 0..width {
                d[i] = saturate_u8_f32(sum[i]);
                sum[i] = e.alpha * buf[i];
            }
            prev_dy = e.dst;
        } else {
            for i in 0..width {
                sum[i] += e.alpha * buf[i];
            }
        }
    }
    let d = &mut out[prev_dy * width..(prev_dy + 1) * width];
    for i in 0..width {
        d[i] = saturate_u8_f32(sum[i]);
    }
    out
}

/// Block means for integer factors `kx`, `ky` (OpenCV's `resizeAreaFast_`): `(Σ + 2) >> 2` for
/// 2×2 blocks of 1, 3 or 4 channels, `round(Σ · (1/area))` otherwise.
fn area_fast_u8(
    src: &[u8],
    sw: usize,
    cn: usize,
    dw: usize,
    dh: usize,
    kx: usize,
    ky: usize,
) -> Vec<u8> {
    let area = kx * ky;
    let scale = 1.0f32 / area as f32;
    let two_by_two = kx == 2 && ky == 2 && matches!(cn, 1 | 3 | 4);
    let mut out = vec![0u8; dw * dh * cn];
    for dy in 0..dh {
        for dx in 0..dw {
            for k in 0..cn {
                let mut s = 0i32;
                for yy in 0..ky {
                    let row = (dy * ky + yy) * sw * cn;
                    for xx in 0..kx {
                        s += src[row + (dx * kx + xx) * cn + k] as i32;
                    }
                }
                out[(dy * dw + dx) * cn + k] = if two_by_two {
                    saturate_u8(((s + 2) >> 2) as i64)
                } else {
                    saturate_u8_f32(s as f32 * scale)
                };
            }
        }
    }
    out
}

/// One entry of OpenCV's `computeResizeAreaTab`: source sample `src` adds `alpha` of itself
/// to destination sample `dst`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AreaEntry {
    dst: usize,
    src: usize,
    alpha: f32,
}

fn area_table(src_len: usize, dst_len: usize, scale: f64) -> Vec<AreaEntry> {
    let mut tab = Vec::with_capacity(src_len * 2);
    for dx in 0..dst_len {
        let fsx1 = dx as f64 * scale;
        let fsx2 = fsx1 + scale;
        let cell = scale.min(src_len as f64 - fsx1);
        let mut sx1 = fsx1.ceil() as i64;
        let sx2 = (fsx2.floor() as i64).min(src_len as i64 - 1);
        sx1 = sx1.min(sx2);
        if sx1 as f64 - fsx1 > 1e-3 {
            tab.push(AreaEntry {
                dst: dx,
                src: (sx1 - 1).max(0) as usize,
                alpha: ((sx1 as f64 - fsx1) / cell) as f32,
            });
        }
        for sx in sx1..sx2 {
            tab.push(AreaEntry {
                dst: dx,
                src: sx.max(0) as usize,
                alpha: (1.0 / cell) as f32,
            });
        }
        if fsx2 - sx2 as f64 > 1e-3 {
            tab.push(AreaEntry {
                dst: dx,
                src: sx2.max(0) as usize,
                alpha: ((fsx2 - sx2 as f64).min(1.0).min(cell) / cell) as f32,
            });
        }
    }
    tab
}

/// A single-channel `f32` plane resized with OpenCV's `INTER_LINEAR`, evaluated only on the
/// destination window `x0..x1` × `y0..y1` (returned row-major, `(x1 − x0) · (y1 − y0)`
/// values): bilinear weights are local, so a window equals the same crop of the full resize.
pub struct LinearF32 {
    sw: usize,
    sh: usize,
    cols: Vec<Tap>,
    rows: Vec<Tap>,
}

impl LinearF32 {
    pub fn new(sw: usize, sh: usize, dw: usize, dh: usize) -> Self {
        Self {
            sw,
            sh,
            cols: column_taps(sw, dw),
            rows: row_taps(sh, dh),
        }
    }

    pub fn dst_width(&self) -> usize {
        self.cols.len()
    }

    pub fn dst_height(&self) -> usize {
        self.rows.len()
    }

    /// Resample `src` (`sw · sh` values) on the window; `f` receives `(x, y, value)` for
    /// each destination pixel of it.
    pub fn for_each(
        &self,
        src: &[f32],
        (x0, x1): (usize, usize),
        (y0, y1): (usize, usize),
        mut f: impl FnMut(usize, usize, f32),
    ) {
        debug_assert_eq!(src.len(), self.sw * self.sh);
        let x1 = x1.min(self.cols.len());
        let y1 = y1.min(self.rows.len());
        if x0 >= x1 || y0 >= y1 {
            return;
        }
        let cols = &self.cols[x0..x1];
        let horizontal = |r: usize, out: &mut Vec<f32>| {
            let row = &src[r * self.sw..(r + 1) * self.sw];
            out.clear();
            out.extend(cols.iter().map(|t| {
                if t.next == t.src {
                    row[t.src]
                } else {
                    row[t.src] * t.w0 + row[t.next] * t.w1
                }
            }));
        };
        let mut rows_h: Vec<Option<Vec<f32>>> = vec![None; self.sh];
        for y in y0..y1 {
            let t = self.rows[y];
            for r in [t.src, t.next] {
                if rows_h[r].is_none() {
                    let mut v = Vec::with_capacity(cols.len());
                    horizontal(r, &mut v);
                    rows_h[r] = Some(v);
                }
            }
            let (Some(h0), Some(h1)) = (&rows_h[t.src], &rows_h[t.next]) else {
                continue;
            };
            for (i, (a, b)) in h0.iter().zip(h1).enumerate() {
                f(x0 + i, y, a * t.w0 + b * t.w1);
            }
        }
    }

    /// The whole destination plane.
    pub fn resize(&self, src: &[f32]) -> Vec<f32> {
        let (dw, dh) = (self.cols.len(), self.rows.len());
        let mut out = vec![0f32; dw * dh];
        self.for_each(src, (0, dw), (0, dh), |x, y, v| out[y * dw + x] = v);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_size_is_a_copy() {
        let src: Vec<u8> = (0..4 * 3 * 3).map(|v| (v * 7 % 256) as u8).collect();
        assert_eq!(resize_linear_u8(&src, 4, 3, 3, 4, 3), src);
        let plane: Vec<f32> = (0..12).map(|v| v as f32 * 0.25).collect();
        assert_eq!(LinearF32::new(4, 3, 4, 3).resize(&plane), plane);
    }

    #[test]
    fn linear_upscale_of_two_pixels_has_half_pixel_centres() {
        // 2 -> 4 columns: source positions -0.25, 0.25, 0.75, 1.25 -> clamped, 1/4, 3/4, clamped.
        let plane = [0.0f32, 4.0];
        let out = LinearF32::new(2, 1, 4, 1).resize(&plane);
        assert_eq!(out, vec![0.0, 1.0, 3.0, 4.0]);
        let out8 = resize_linear_u8(&[0, 200], 2, 1, 1, 4, 1);
        assert_eq!(out8, vec![0, 50, 150, 200]);
    }

    #[test]
    fn area_shrink_by_integer_factor_is_the_block_mean() {
        // 4x1 -> 1x1: mean of 10, 20, 30, 41 = 25.25 -> 25; a 2x2 block uses (sum + 2) >> 2.
        assert_eq!(resize_area_u8(&[10, 20, 30, 41], 4, 1, 1, 1, 1), vec![25]);
        assert_eq!(resize_area_u8(&[1, 2, 3, 4], 2, 2, 1, 1, 1), vec![3]); // (10 + 2) >> 2
                                                                           // An exact 2x linear shrink is OpenCV's area shrink.
        assert_eq!(resize_linear_u8(&[1, 2, 3, 4], 2, 2, 1, 1, 1), vec![3]);
    }

    #[test]
    fn area_shrink_by_fractional_factor_weights_partial_cells() {
        // 3 -> 2: cells [0, 1.5) and [1.5, 3): (a + b/2) / 1.5 and (b/2 + c) / 1.5.
        let out = resize_area_u8(&[30, 60, 90], 3, 1, 1, 2, 1);
        assert_eq!(out, vec![40, 80]);
    }

    #[test]
    fn window_equals_crop_of_full_resize() {
        let plane: Vec<f32> = (0..35).map(|v| ((v * 37) % 11) as f32 / 10.0).collect();
        let r = LinearF32::new(7, 5, 17, 13);
        let full = r.resize(&plane);
        let mut seen = 0;
        r.for_each(&plane, (3, 11), (2, 9), |x, y, v| {
            assert_eq!(v, full[y * 17 + x]);
            seen += 1;
        });
        assert_eq!(seen, 8 * 7);
    }
}
