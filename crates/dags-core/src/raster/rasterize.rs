//! Stage 4: per-tile front-to-back alpha blending (forward) and its backward pass, rayon over
//! tiles (SPEC, Rasteriser).
//!
//! A Gaussian contributes to pixel centre p when its Mahalanobis distance is within
//! `extent_sigma` (power = −½ dᵀΣ'⁻¹d ≥ −½k²) and α = min(α_max, o·exp(power)) ≥ α_min; a
//! Gaussian that would bring T below `transmittance_min` is not blended and ends the pixel.
//! Weights wᵢ = αᵢ Tᵢ give C = Σ wᵢ cᵢ, D_acc = Σ wᵢ zᵢ, A = Σ wᵢ and Σ wᵢ (1 − Mᵢ).
//!
//! The backward pass walks each pixel front to back again, recomputing Tᵢ, and takes the
//! contributions behind Gaussian i as the final output minus the running sum, so
//! ∂L/∂αᵢ = Tᵢ (g·xᵢ) − g·(X − X≤ᵢ)/(1 − αᵢ) for each output X with gradient g. That repeats
//! the forward decisions (skips, termination) exactly and needs no per-pixel lists. Per-
//! intersection gradient records (one slot per tile entry, so tiles never share writes) are
//! summed per Gaussian afterwards.

use rayon::prelude::*;

use super::project::{ProjectedGaussian, ProjectedGrads, TILE_SIZE};
use super::real::Real;
use super::tiles::TileBins;
use super::types::{PixelContributors, RenderOptions};

/// Per-pixel forward accumulators.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PixelSums<T: Real> {
    pub color: [T; 3],
    pub depth: T,
    pub alpha: T,
    /// Σ wᵢ (1 − Mᵢ) (divide by `alpha` for the static weight).
    pub static_sum: T,
}

/// The blending thresholds in the working scalar.
#[derive(Debug, Clone, Copy)]
pub struct Thresholds<T: Real> {
    pub alpha_min: T,
    pub alpha_max: T,
    pub transmittance_min: T,
    /// −½ k² for the extent test.
    pub power_extent: T,
    alpha_min_f64: f64,
}

impl<T: Real> Thresholds<T> {
    pub fn new(options: &RenderOptions) -> Self {
        Self {
            alpha_min: T::from_f64(options.alpha_min),
            alpha_max: T::from_f64(options.alpha_max),
            transmittance_min: T::from_f64(options.transmittance_min),
            power_extent: T::from_f64(-0.5 * options.extent_sigma * options.extent_sigma),
            alpha_min_f64: options.alpha_min,
        }
    }

    /// Lowest power worth an exp() for a Gaussian of opacity `o`: below it either the extent
    /// test fails or α < α_min (the explicit α test still follows, so this is only a filter).
    #[inline(always)]
    pub fn power_floor(&self, opacity: T) -> T {
        if self.alpha_min_f64 > 0.0 {
            // Slightly below ln(α_min / o) so rounding never drops a Gaussian the α test keeps.
            let lo = (self.alpha_min / opacity).ln() - T::from_f64(1e-4);
            lo.max(self.power_extent)
        } else {
            self.power_extent
        }
    }
}

/// power = −½(a dx² + c dy²) − b dx dy at offset (dx, dy) = pixel − mean.
#[inline(always)]
pub fn gaussian_power<T: Real>(conic: &[T; 3], dx: T, dy: T) -> T {
    -T::from_f64(0.5) * (conic[0] * dx * dx + conic[2] * dy * dy) - conic[1] * dx * dy
}

/// What blending Gaussian `pg` at a pixel decides, given the pixel's transmittance `trans`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Blend<T: Real> {
    /// No contribution (outside the extent or α < α_min).
    Skip,
    /// Would bring T below the minimum: not blended, the pixel ends.
    Stop,
    /// Blended with this α; `clamped` when α hit α_max (no gradient through o·G then).
    Blend { alpha: T, gauss: T, clamped: bool },
}

/// The per-pixel blending rule shared by the forward, backward and contribution passes.
#[inline(always)]
pub fn blend_decision<T: Real>(
    pg: &ProjectedGaussian<T>,
    thr: &Thresholds<T>,
    floor: T,
    px: T,
    py: T,
    trans: T,
) -> Blend<T> {
    let dx = px - pg.mean2d[0];
    let dy = py - pg.mean2d[1];
    let power = gaussian_power(&pg.conic, dx, dy);
    if power < floor || power < thr.power_extent {
        return Blend::Skip;
    }
    let gauss = power.exp();
    let raw = pg.opacity * gauss;
    let clamped = raw > thr.alpha_max;
    let alpha = if clamped { thr.alpha_max } else { raw };
    if alpha < thr.alpha_min {
        return Blend::Skip;
    }
    if trans * (T::ONE - alpha) < thr.transmittance_min {
        return Blend::Stop;
    }
    Blend::Blend {
        alpha,
        gauss,
        clamped,
    }
}

/// Pixel bounds (inclusive) of tile `t`.
#[inline(always)]
fn tile_bounds(t: usize, tiles_x: u32, width: u32, height: u32) -> [u32; 4] {
    let tx = t as u32 % tiles_x;
    let ty = t as u32 / tiles_x;
    let x0 = tx * TILE_SIZE;
    let y0 = ty * TILE_SIZE;
    [
        x0,
        y0,
        (x0 + TILE_SIZE).min(width) - 1,
        (y0 + TILE_SIZE).min(height) - 1,
    ]
}

/// Splits `buf` into the per-tile slices of `bins` (so tiles can write in parallel).
fn split_by_tiles<'a, X>(bins: &TileBins, mut buf: &'a mut [X]) -> Vec<&'a mut [X]> {
    let mut out = Vec::with_capacity(bins.tile_count());
    for t in 0..bins.tile_count() {
        let (head, tail) = buf.split_at_mut(bins.range(t).len());
        out.push(head);
        buf = tail;
    }
    out
}

const TILE_PIXELS: usize = (TILE_SIZE * TILE_SIZE) as usize;

/// Forward over all tiles. Writes the row-major per-pixel sums into `pixels` (resized) and
/// each intersection's summed blending weight into `entry_weight` (aligned with `bins.ids`).
pub fn rasterize_forward<T: Real>(
    projected: &[ProjectedGaussian<T>],
    bins: &TileBins,
    width: u32,
    height: u32,
    options: &RenderOptions,
    pixels: &mut Vec<PixelSums<T>>,
    entry_weight: &mut Vec<T>,
) {
    let thr = Thresholds::<T>::new(options);
    let tiles = bins.tile_count();
    entry_weight.clear();
    entry_weight.resize(bins.intersection_count(), T::ZERO);
    let mut tile_out = vec![PixelSums::<T>::default(); tiles * TILE_PIXELS];
    let weight_slices = split_by_tiles(bins, entry_weight);
    tile_out
        .par_chunks_mut(TILE_PIXELS)
        .zip(weight_slices)
        .enumerate()
        .for_each(|(t, (out, weights))| {
            forward_tile(t, projected, bins, width, height, &thr, out, weights)
        });
    pixels.clear();
    pixels.resize(width as usize * height as usize, PixelSums::default());
    pixels
        .par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(y, row)| {
            let ty = y / TILE_SIZE as usize;
            let ly = y % TILE_SIZE as usize;
            for (x, p) in row.iter_mut().enumerate() {
                let t = ty * bins.tiles_x as usize + x / TILE_SIZE as usize;
                *p = tile_out[t * TILE_PIXELS + ly * TILE_SIZE as usize + x % TILE_SIZE as usize];
            }
        });
}

#[allow(clippy::too_many_arguments)]
fn forward_tile<T: Real>(
    t: usize,
    projected: &[ProjectedGaussian<T>],
    bins: &TileBins,
    width: u32,
    height: u32,
    thr: &Thresholds<T>,
    out: &mut [PixelSums<T>],
    weights: &mut [T],
) {
    let [bx0, by0, bx1, by1] = tile_bounds(t, bins.tiles_x, width, height);
    let n_pixels = ((bx1 - bx0 + 1) * (by1 - by0 + 1)) as usize;
    let mut trans = [T::ONE; TILE_PIXELS];
    let mut done = [false; TILE_PIXELS];
    let mut n_done = 0usize;
    let ts = TILE_SIZE as usize;
    for (slot, &id) in bins.tile(t).iter().enumerate() {
        let pg = &projected[id as usize];
        let floor = thr.power_floor(pg.opacity);
        let x_lo = pg.pixel_rect[0].max(bx0);
        let x_hi = pg.pixel_rect[2].min(bx1);
        let y_lo = pg.pixel_rect[1].max(by0);
        let y_hi = pg.pixel_rect[3].min(by1);
        let mut wsum = T::ZERO;
        for py in y_lo..=y_hi {
            let pyf = T::from_f64(py as f64);
            let row = (py - by0) as usize * ts;
            for px in x_lo..=x_hi {
                let li = row + (px - bx0) as usize;
                if done[li] {
                    continue;
                }
                match blend_decision(pg, thr, floor, T::from_f64(px as f64), pyf, trans[li]) {
                    Blend::Skip => {}
                    Blend::Stop => {
                        done[li] = true;
                        n_done += 1;
                    }
                    Blend::Blend { alpha, .. } => {
                        let w = alpha * trans[li];
                        let o = &mut out[li];
                        for c in 0..3 {
                            o.color[c] += w * pg.color[c];
                        }
                        o.depth += w * pg.depth;
                        o.alpha += w;
                        o.static_sum += w * pg.static_prob;
                        trans[li] *= T::ONE - alpha;
                        wsum += w;
                    }
                }
            }
        }
        weights[slot] = wsum;
        if n_done == n_pixels {
            break;
        }
    }
}

/// Backward over all tiles. `finals` are the forward's row-major sums; `grad_*` the loss
/// gradients per pixel (empty = zero). Writes per-intersection gradients into `entry_grads`.
#[allow(clippy::too_many_arguments)]
pub fn rasterize_backward<T: Real>(
    projected: &[ProjectedGaussian<T>],
    bins: &TileBins,
    width: u32,
    height: u32,
    options: &RenderOptions,
    finals: &[PixelSums<T>],
    grad_color: &[[T; 3]],
    grad_depth: &[T],
    grad_alpha: &[T],
    entry_grads: &mut Vec<ProjectedGrads<T>>,
) {
    let thr = Thresholds::<T>::new(options);
    entry_grads.clear();
    entry_grads.resize(bins.intersection_count(), ProjectedGrads::default());
    let slices = split_by_tiles(bins, entry_grads);
    let inputs = BackwardInputs {
        projected,
        bins,
        width,
        height,
        thr,
        finals,
        grad_color,
        grad_depth,
        grad_alpha,
    };
    slices
        .into_par_iter()
        .enumerate()
        .for_each(|(t, grads)| backward_tile(t, &inputs, grads));
}

struct BackwardInputs<'a, T: Real> {
    projected: &'a [ProjectedGaussian<T>],
    bins: &'a TileBins,
    width: u32,
    height: u32,
    thr: Thresholds<T>,
    finals: &'a [PixelSums<T>],
    grad_color: &'a [[T; 3]],
    grad_depth: &'a [T],
    grad_alpha: &'a [T],
}

/// Per-pixel state of the backward walk.
#[derive(Clone, Copy, Default)]
struct BackPixel<T: Real> {
    trans: T,
    /// Running sums of colour, depth and alpha through the current Gaussian.
    acc: [T; 5],
    /// Final colour, depth, alpha of the forward pass.
    fin: [T; 5],
    /// Loss gradients for colour, depth, alpha.
    grad: [T; 5],
    done: bool,
}

fn backward_tile<T: Real>(t: usize, inp: &BackwardInputs<'_, T>, grads: &mut [ProjectedGrads<T>]) {
    let [bx0, by0, bx1, by1] = tile_bounds(t, inp.bins.tiles_x, inp.width, inp.height);
    let n_pixels = ((bx1 - bx0 + 1) * (by1 - by0 + 1)) as usize;
    let ts = TILE_SIZE as usize;
    let mut state = [BackPixel::<T>::default(); TILE_PIXELS];
    let mut any_grad = false;
    for py in by0..=by1 {
        for px in bx0..=bx1 {
            let gi = py as usize * inp.width as usize + px as usize;
            let li = (py - by0) as usize * ts + (px - bx0) as usize;
            let f = &inp.finals[gi];
            let gc = inp.grad_color.get(gi).copied().unwrap_or([T::ZERO; 3]);
            let gd = inp.grad_depth.get(gi).copied().unwrap_or(T::ZERO);
            let ga = inp.grad_alpha.get(gi).copied().unwrap_or(T::ZERO);
            let grad = [gc[0], gc[1], gc[2], gd, ga];
            any_grad |= grad.iter().any(|&g| g != T::ZERO);
            state[li] = BackPixel {
                trans: T::ONE,
                acc: [T::ZERO; 5],
                fin: [f.color[0], f.color[1], f.color[2], f.depth, f.alpha],
                grad,
                done: false,
            };
        }
    }
    if !any_grad {
        return;
    }
    let thr = &inp.thr;
    let mut n_done = 0usize;
    let half = T::from_f64(0.5);
    for (slot, &id) in inp.bins.tile(t).iter().enumerate() {
        let pg = &inp.projected[id as usize];
        let floor = thr.power_floor(pg.opacity);
        let x_lo = pg.pixel_rect[0].max(bx0);
        let x_hi = pg.pixel_rect[2].min(bx1);
        let y_lo = pg.pixel_rect[1].max(by0);
        let y_hi = pg.pixel_rect[3].min(by1);
        let values = [pg.color[0], pg.color[1], pg.color[2], pg.depth, T::ONE];
        let mut g = ProjectedGrads::<T>::default();
        for py in y_lo..=y_hi {
            let pyf = T::from_f64(py as f64);
            let row = (py - by0) as usize * ts;
            for px in x_lo..=x_hi {
                let li = row + (px - bx0) as usize;
                let s = &mut state[li];
                if s.done {
                    continue;
                }
                let pxf = T::from_f64(px as f64);
                match blend_decision(pg, thr, floor, pxf, pyf, s.trans) {
                    Blend::Skip => {}
                    Blend::Stop => {
                        s.done = true;
                        n_done += 1;
                    }
                    Blend::Blend {
                        alpha,
                        gauss,
                        clamped,
                    } => {
                        let w = alpha * s.trans;
                        // ∂L/∂α = T (g·x) − g·(X − X≤ᵢ)/(1 − α).
                        let mut front = T::ZERO;
                        let mut behind = T::ZERO;
                        for c in 0..5 {
                            s.acc[c] += w * values[c];
                            front += s.grad[c] * values[c];
                            behind += s.grad[c] * (s.fin[c] - s.acc[c]);
                        }
                        let dl_dalpha = s.trans * front - behind / (T::ONE - alpha);
                        for c in 0..3 {
                            g.color[c] += w * s.grad[c];
                        }
                        g.depth += w * s.grad[3];
                        s.trans *= T::ONE - alpha;
                        if !clamped {
                            g.opacity += dl_dalpha * gauss;
                            // α = o exp(power): ∂α/∂power = α.
                            let dp = dl_dalpha * alpha;
                            let dx = pxf - pg.mean2d[0];
                            let dy = pyf - pg.mean2d[1];
                            g.conic[0] -= half * dx * dx * dp;
                            g.conic[1] -= dx * dy * dp;
                            g.conic[2] -= half * dy * dy * dp;
                            g.mean2d[0] += (pg.conic[0] * dx + pg.conic[1] * dy) * dp;
                            g.mean2d[1] += (pg.conic[1] * dx + pg.conic[2] * dy) * dp;
                        }
                    }
                }
            }
        }
        grads[slot] = g;
        if n_done == n_pixels {
            break;
        }
    }
}

/// The blending weights of every Gaussian at pixel (px, py), in blending order (the
/// contribution records; also what the naive reference is compared with).
pub fn pixel_weights<T: Real>(
    projected: &[ProjectedGaussian<T>],
    bins: &TileBins,
    options: &RenderOptions,
    px: u32,
    py: u32,
) -> Vec<(u32, T)> {
    let thr = Thresholds::<T>::new(options);
    let t = (py / TILE_SIZE) as usize * bins.tiles_x as usize + (px / TILE_SIZE) as usize;
    let (pxf, pyf) = (T::from_f64(px as f64), T::from_f64(py as f64));
    let mut trans = T::ONE;
    let mut out = Vec::new();
    for &id in bins.tile(t) {
        let pg = &projected[id as usize];
        let r = pg.pixel_rect;
        if px < r[0] || px > r[2] || py < r[1] || py > r[3] {
            continue;
        }
        match blend_decision(pg, &thr, thr.power_floor(pg.opacity), pxf, pyf, trans) {
            Blend::Skip => {}
            Blend::Stop => break,
            Blend::Blend { alpha, .. } => {
                out.push((id, alpha * trans));
                trans *= T::ONE - alpha;
            }
        }
    }
    out
}

/// Top-`k` contributors of a pixel, largest weight first (ties: lower id first).
pub fn pixel_contributors<T: Real>(
    projected: &[ProjectedGaussian<T>],
    bins: &TileBins,
    options: &RenderOptions,
    pixel: [u32; 2],
) -> PixelContributors<T> {
    let mut w = pixel_weights(projected, bins, options, pixel[0], pixel[1]);
    w.sort_by(|a, b| {
        b.1.partial_cmp(&a.1)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.0.cmp(&b.0))
    });
    w.truncate(options.top_k);
    PixelContributors {
        pixel,
        ids: w.iter().map(|e| e.0).collect(),
        weights: w.iter().map(|e| e.1).collect(),
    }
}
