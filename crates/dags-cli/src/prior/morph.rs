//! Dilation and erosion of a boolean mask by a Euclidean radius (the corrupted-prior
//! protocol's rule, `morph_mask` of the Python side, which uses scipy's exact
//! `distance_transform_edt`): a pixel joins the mask when its distance to the mask is at most
//! r; it leaves when its distance to the background is at most |r|. The image border is not
//! background.
//!
//! Exact squared distances by the separable lower-envelope transform (Felzenszwalb and
//! Huttenlocher, 2012) in integers, on the mask's box grown by r: every pixel that can change
//! lies there, and clamping a point into a box containing p moves it no farther from p, so
//! the crop's distances are the full image's.

const FAR: i64 = i64::MAX / 4;

/// Squared distance of each sample to the nearest zero-cost sample along one line
/// (`f[i]` = 0 at sources, FAR elsewhere, or the previous pass's squared distances).
fn line_transform(f: &[i64], out: &mut [i64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let sources: Vec<usize> = (0..n).filter(|&i| f[i] < FAR).collect();
    if sources.is_empty() {
        out.iter_mut().for_each(|o| *o = FAR);
        return;
    }
    let mut k = 0usize;
    v[0] = sources[0];
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let intersect = |q: usize, p: usize| -> f64 {
        let (q_, p_) = (q as i64, p as i64);
        ((f[q] + q_ * q_) - (f[p] + p_ * p_)) as f64 / (2 * (q_ - p_)) as f64
    };
    for &q in &sources[1..] {
        let mut s = intersect(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = intersect(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as i64 - v[k] as i64;
        *o = d * d + f[v[k]];
    }
}

/// Squared Euclidean distance of every pixel of a width × height grid to the nearest source.
fn squared_distances(sources: &[bool], width: usize, height: usize) -> Vec<i64> {
    let mut grid: Vec<i64> = sources.iter().map(|&s| if s { 0 } else { FAR }).collect();
    let n = width.max(height);
    let (mut line, mut out) = (vec![0i64; n], vec![0i64; n]);
    let (mut v, mut z) = (vec![0usize; n], vec![0f64; n + 1]);
    for x in 0..width {
        for y in 0..height {
            line[y] = grid[y * width + x];
        }
        line_transform(&line[..height], &mut out[..height], &mut v, &mut z);
        for y in 0..height {
            grid[y * width + x] = out[y];
        }
    }
    for y in 0..height {
        let row = &mut grid[y * width..(y + 1) * width];
        line[..width].copy_from_slice(row);
        line_transform(&line[..width], &mut out[..width], &mut v, &mut z);
        row.copy_from_slice(&out[..width]);
    }
    grid
}

/// The mask dilated (`radius_px > 0`) or eroded (`radius_px < 0`) by |radius_px| pixels.
pub fn morph_mask(mask: &[bool], width: usize, height: usize, radius_px: i32) -> Vec<bool> {
    let box_ = crate::instances::mask_box(mask, width, height);
    if radius_px == 0 || box_ == [0.0; 4] {
        return mask.to_vec();
    }
    let r = radius_px.unsigned_abs() as usize;
    let grow = if radius_px > 0 { r } else { 1 };
    let (u0, v0) = (box_[0] as usize, box_[1] as usize);
    let (u1, v1) = (box_[2] as usize, box_[3] as usize);
    let (x0, y0) = (u0.saturating_sub(grow), v0.saturating_sub(grow));
    let (x1, y1) = ((u1 + grow).min(width), (v1 + grow).min(height));
    let (cw, ch) = (x1 - x0, y1 - y0);
    let crop = |y: usize, x: usize| mask[(y0 + y) * width + x0 + x];
    let r2 = (r * r) as i64;
    let mut out = mask.to_vec();
    if radius_px > 0 {
        let sources: Vec<bool> = (0..ch * cw).map(|i| crop(i / cw, i % cw)).collect();
        let d2 = squared_distances(&sources, cw, ch);
        for (i, &d) in d2.iter().enumerate() {
            if d <= r2 {
                out[(y0 + i / cw) * width + x0 + i % cw] = true;
            }
        }
    } else {
        let sources: Vec<bool> = (0..ch * cw).map(|i| !crop(i / cw, i % cw)).collect();
        if !sources.iter().any(|&s| s) {
            // No background within reach (the mask fills the image up to its border).
            return out;
        }
        let d2 = squared_distances(&sources, cw, ch);
        for (i, &d) in d2.iter().enumerate() {
            if d <= r2 {
                out[(y0 + i / cw) * width + x0 + i % cw] = false;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: the definition, pixel by pixel.
    fn brute(mask: &[bool], w: usize, h: usize, r: i32) -> Vec<bool> {
        let r2 = i64::from(r) * i64::from(r);
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                let want = r < 0; // erosion looks for background, dilation for mask
                let mut best = i64::MAX;
                for (j, &m) in mask.iter().enumerate() {
                    if m != want {
                        let (a, b) = ((j % w) as i64, (j / w) as i64);
                        best = best.min((a - x).pow(2) + (b - y).pow(2));
                    }
                }
                if r > 0 {
                    mask[i] || best <= r2
                } else {
                    mask[i] && best > r2
                }
            })
            .collect()
    }

    #[test]
    fn equals_the_definition_on_random_masks() {
        let (w, h) = (23, 17);
        let mut state = 12345u64;
        for trial in 0..40 {
            let mask: Vec<bool> = (0..w * h)
                .map(|i| {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let (x, y) = (i % w, i / w);
                    let blob = (x as i64 - 11).pow(2) + (y as i64 - 8).pow(2) < 30 + trial;
                    blob || (state >> 60) == 0
                })
                .collect();
            for r in [-3, -1, 1, 2, 5] {
                assert_eq!(
                    morph_mask(&mask, w, h, r),
                    brute(&mask, w, h, r),
                    "trial {trial} r {r}"
                );
            }
        }
    }

    #[test]
    fn the_border_is_not_background_and_empty_masks_stay_empty() {
        let (w, h) = (6, 5);
        let full = vec![true; w * h];
        assert_eq!(morph_mask(&full, w, h, -2), full);
        let mut corner = vec![false; w * h];
        corner[0] = true;
        corner[1] = true;
        corner[w] = true;
        corner[w + 1] = true;
        // The 2x2 block in the corner: eroding by 1 removes the pixels next to the inner
        // background only, and the corner pixel has background at distance sqrt(2) > 1.
        let eroded = morph_mask(&corner, w, h, -1);
        assert_eq!(eroded.iter().filter(|&&m| m).count(), 1);
        assert!(eroded[0]);
        let empty = vec![false; w * h];
        assert_eq!(morph_mask(&empty, w, h, 3), empty);
    }
}
