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
}

impl<T: Real> Thresholds<T> {
    pub fn new(options: &RenderOptions) -> Self {
        Self {
            alpha_min: T::from_f64(options.alpha_min),
            alpha_max: T::from_f64(options.alpha_max),
            transmittance_min: T::from_f64(options.transmittance_min),
            power_extent: T::from_f64(-0.5 * options.extent_sigma * options.extent_sigma),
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
    px: T,
    py: T,
    trans: T,
) -> Blend<T> {
    let dx = px - pg.mean2d[0];
    let dy = py - pg.mean2d[1];
    let power = gaussian_power(&pg.conic, dx, dy);
    if power < pg.power_floor || power < thr.power_extent {
        return Blend::Skip;
    }
    let gauss = power.fast_exp();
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

/// Per-tile bookkeeping of finished pixels: bit x of `rows[y]` is set when pixel (x, y) of the
/// tile has ended (or lies outside the image), so a Gaussian's row span skips them in O(1).
struct DoneMask {
    rows: [u16; TILE_SIZE as usize],
    open_rows: u32,
}

impl DoneMask {
    fn new(cols: u32, rows: u32) -> Self {
        let full = if cols >= 16 {
            0u16
        } else {
            !((1u16 << cols) - 1)
        };
        let mut m = [u16::MAX; TILE_SIZE as usize];
        for r in m.iter_mut().take(rows as usize) {
            *r = full;
        }
        Self {
            rows: m,
            open_rows: rows,
        }
    }

    #[inline(always)]
    fn finish(&mut self, lx: u32, ly: u32) {
        let r = &mut self.rows[ly as usize];
        *r |= 1 << lx;
        if *r == u16::MAX {
            self.open_rows -= 1;
        }
    }
}

/// Per-Gaussian constants of the row-span computation.
struct SpanParams<T: Real> {
    mean: [T; 2],
    b_over_a: T,
    inv_a: T,
    a_r2: T,
    det: T,
    x_lo: i32,
    x_hi: i32,
    bx0: i32,
}

impl<T: Real> SpanParams<T> {
    #[inline(always)]
    fn new(pg: &ProjectedGaussian<T>, bx0: u32, bx1: u32) -> Self {
        let [a, b, c] = pg.conic;
        let inv_a = T::ONE / a;
        Self {
            mean: pg.mean2d,
            b_over_a: b * inv_a,
            inv_a,
            a_r2: -T::from_f64(2.0) * pg.power_floor * a,
            det: a * c - b * b,
            x_lo: pg.pixel_rect[0].max(bx0) as i32,
            x_hi: pg.pixel_rect[2].min(bx1) as i32,
            bx0: bx0 as i32,
        }
    }

    /// Tile-local column bits of row `py` where the Gaussian can pass its power floor: the
    /// chord of the ellipse a dx² + 2b dx dy + c dy² ≤ −2·floor, widened by a hair so
    /// rounding never drops a pixel (each pixel is still tested exactly).
    #[inline(always)]
    fn row_bits(&self, py: T) -> u16 {
        let dy = py - self.mean[1];
        let disc = self.a_r2 - self.det * dy * dy;
        if !(disc >= T::ZERO) {
            return 0;
        }
        let half = disc.sqrt() * self.inv_a + T::from_f64(1e-3);
        let centre = self.mean[0] - self.b_over_a * dy;
        let lo = (centre - half).ceil_i32().max(self.x_lo);
        let hi = (centre + half).floor_i32().min(self.x_hi);
        if lo > hi {
            return 0;
        }
        let width = (hi - lo + 1) as u32;
        let bits = if width >= 16 {
            u16::MAX
        } else {
            (1u16 << width) - 1
        };
        bits << (lo - self.bx0) as u32
    }
}

const LANES: usize = TILE_SIZE as usize;
/// Half a tile row: the blending loops run over groups of 8 pixels with masks and selects
/// instead of branches, so the compiler vectorises them; a row span touches one or two groups.
const GROUP: usize = 8;
type Group<T> = [T; GROUP];
type Row<T> = [Group<T>; LANES / GROUP];

/// Per-Gaussian constants of the lane kernels.
struct LaneKernel<T: Real> {
    neg_half_a: T,
    b: T,
    neg_half_c: T,
    floor: T,
    opacity: T,
    alpha_max: T,
    alpha_min: T,
    transmittance_min: T,
    mean: [T; 2],
}

impl<T: Real> LaneKernel<T> {
    #[inline(always)]
    fn new(pg: &ProjectedGaussian<T>, thr: &Thresholds<T>) -> Self {
        let h = T::from_f64(-0.5);
        Self {
            neg_half_a: h * pg.conic[0],
            b: pg.conic[1],
            neg_half_c: h * pg.conic[2],
            floor: pg.power_floor.max(thr.power_extent),
            opacity: pg.opacity,
            alpha_max: thr.alpha_max,
            alpha_min: thr.alpha_min,
            transmittance_min: thr.transmittance_min,
            mean: pg.mean2d,
        }
    }
}

/// Lane decision shared by the forward and backward kernels (the vectorised form of
/// [`blend_decision`]): returns (power, exp(power), α, whether α was clamped, blend, stop).
#[inline(always)]
fn lane_eval<T: Real>(
    k: &LaneKernel<T>,
    dx: T,
    dy: T,
    on: bool,
    trans: T,
) -> (T, T, bool, bool, bool) {
    let power = k.neg_half_a * dx * dx + k.neg_half_c * dy * dy - k.b * dx * dy;
    let above = power >= k.floor;
    // Lanes below the floor get exp = 0: their far-off powers would otherwise produce
    // subnormal products, which cost ~100 cycles each on x86.
    let gauss = if above { power.fast_exp() } else { T::ZERO };
    let raw = k.opacity * gauss;
    let clamped = raw > k.alpha_max;
    let alpha = if clamped { k.alpha_max } else { raw };
    let inside = on & above & (alpha >= k.alpha_min);
    let low = trans * (T::ONE - alpha) < k.transmittance_min;
    (gauss, alpha, clamped, inside & !low, inside & low)
}

/// Tile-local forward accumulators, structure of arrays. A pixel that has ended keeps T = 0,
/// which makes every later Gaussian's weight there exactly zero.
struct ForwardState<T: Real> {
    trans: [Row<T>; LANES],
    sums: [[Row<T>; LANES]; 6],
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
    let mut st = ForwardState {
        trans: [[[T::ONE; GROUP]; 2]; LANES],
        sums: [[[[T::ZERO; GROUP]; 2]; LANES]; 6],
    };
    let mut done = DoneMask::new(bx1 - bx0 + 1, by1 - by0 + 1);
    let lanes: Group<T> = std::array::from_fn(|i| T::from_f64(i as f64));
    let zero = T::ZERO;
    let mut local = [ProjectedGaussian::<T>::default(); GATHER];
    'chunks: for (ci, chunk) in bins.tile(t).chunks(GATHER).enumerate() {
        gather(projected, chunk, &mut local);
        for (j, pg) in local[..chunk.len()].iter().enumerate() {
            let span = SpanParams::new(pg, bx0, bx1);
            let k = LaneKernel::new(pg, thr);
            let values = [
                pg.color[0],
                pg.color[1],
                pg.color[2],
                pg.depth,
                T::ONE,
                pg.static_prob,
            ];
            let dx0 = T::from_f64(bx0 as f64) - k.mean[0];
            let y_lo = pg.pixel_rect[1].max(by0);
            let y_hi = pg.pixel_rect[3].min(by1);
            let mut wlanes: Group<T> = [zero; GROUP];
            for py in y_lo..=y_hi {
                let ly = (py - by0) as usize;
                let pyf = T::from_f64(py as f64);
                let todo = span.row_bits(pyf) & !done.rows[ly];
                if todo == 0 {
                    continue;
                }
                let (lo_i, hi_i) = (
                    todo.trailing_zeros() as usize,
                    15 - todo.leading_zeros() as usize,
                );
                let dy = pyf - k.mean[1];
                let mut any_stop = false;
                for gi in lo_i / GROUP..=hi_i / GROUP {
                    let base = (gi * GROUP) as f64;
                    let lo = T::from_f64(lo_i as f64 - base);
                    let hi = T::from_f64(hi_i as f64 - base);
                    let gx0 = dx0 + T::from_f64(base);
                    let trans = &mut st.trans[ly][gi];
                    let mut w_grp: Group<T> = [zero; GROUP];
                    for l in 0..GROUP {
                        let on = (lanes[l] >= lo) & (lanes[l] <= hi);
                        let t_old = trans[l];
                        let (_, alpha, _, blend, stop) =
                            lane_eval(&k, gx0 + lanes[l], dy, on, t_old);
                        let w = if blend { alpha * t_old } else { zero };
                        w_grp[l] = w;
                        trans[l] = if blend {
                            t_old * (T::ONE - alpha)
                        } else if stop {
                            zero
                        } else {
                            t_old
                        };
                        any_stop |= stop;
                    }
                    for (c, v) in values.iter().enumerate() {
                        let sums = &mut st.sums[c][ly][gi];
                        for l in 0..GROUP {
                            sums[l] += w_grp[l] * *v;
                        }
                    }
                    for l in 0..GROUP {
                        wlanes[l] += w_grp[l];
                    }
                }
                if any_stop {
                    for l in 0..LANES {
                        if st.trans[ly][l / GROUP][l % GROUP] == zero
                            && done.rows[ly] & (1 << l) == 0
                        {
                            done.finish(l as u32, ly as u32);
                        }
                    }
                }
            }
            weights[ci * GATHER + j] = lane_sum(&wlanes);
            if done.open_rows == 0 {
                break 'chunks;
            }
        }
    }
    for ly in 0..=(by1 - by0) as usize {
        for lx in 0..=(bx1 - bx0) as usize {
            let o = &mut out[ly * LANES + lx];
            let s = &st.sums;
            let (g, l) = (lx / GROUP, lx % GROUP);
            o.color = [s[0][ly][g][l], s[1][ly][g][l], s[2][ly][g][l]];
            o.depth = s[3][ly][g][l];
            o.alpha = s[4][ly][g][l];
            o.static_sum = s[5][ly][g][l];
        }
    }
}

/// Sum of the 8 lanes as a fixed tree (vectorisable, deterministic).
#[inline(always)]
fn lane_sum<T: Real>(r: &Group<T>) -> T {
    let q: [T; 4] = std::array::from_fn(|i| r[i] + r[i + 4]);
    (q[0] + q[2]) + (q[1] + q[3])
}

/// Gaussians copied per batch into a tile-local buffer: the copy loop issues independent
/// loads, so the cache misses of the random `projected[id]` accesses overlap instead of
/// stalling the blending loop one by one.
const GATHER: usize = 32;

#[inline(always)]
fn gather<T: Real>(
    projected: &[ProjectedGaussian<T>],
    ids: &[u32],
    local: &mut [ProjectedGaussian<T>],
) {
    for (l, &id) in local.iter_mut().zip(ids) {
        *l = projected[id as usize];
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

fn backward_tile<T: Real>(t: usize, inp: &BackwardInputs<'_, T>, grads: &mut [ProjectedGrads<T>]) {
    let [bx0, by0, bx1, by1] = tile_bounds(t, inp.bins.tiles_x, inp.width, inp.height);
    let zero = T::ZERO;
    // Per pixel: T, running sums (5), forward finals (5) and loss gradients (5).
    let mut trans: [Row<T>; LANES] = [[[T::ONE; GROUP]; 2]; LANES];
    let mut acc: [[Row<T>; LANES]; 5] = [[[[zero; GROUP]; 2]; LANES]; 5];
    let mut fin: [[Row<T>; LANES]; 5] = [[[[zero; GROUP]; 2]; LANES]; 5];
    let mut grad: [[Row<T>; LANES]; 5] = [[[[zero; GROUP]; 2]; LANES]; 5];
    let mut any_grad = false;
    for py in by0..=by1 {
        for px in bx0..=bx1 {
            let gi = py as usize * inp.width as usize + px as usize;
            let (ly, lx) = ((py - by0) as usize, (px - bx0) as usize);
            let (g_, l_) = (lx / GROUP, lx % GROUP);
            let f = &inp.finals[gi];
            let gc = inp.grad_color.get(gi).copied().unwrap_or([zero; 3]);
            let gd = inp.grad_depth.get(gi).copied().unwrap_or(zero);
            let ga = inp.grad_alpha.get(gi).copied().unwrap_or(zero);
            let g = [gc[0], gc[1], gc[2], gd, ga];
            let v = [f.color[0], f.color[1], f.color[2], f.depth, f.alpha];
            for c in 0..5 {
                grad[c][ly][g_][l_] = g[c];
                fin[c][ly][g_][l_] = v[c];
            }
            any_grad |= g.iter().any(|&x| x != zero);
        }
    }
    if !any_grad {
        return;
    }
    let thr = &inp.thr;
    let mut done = DoneMask::new(bx1 - bx0 + 1, by1 - by0 + 1);
    let lanes: Group<T> = std::array::from_fn(|i| T::from_f64(i as f64));
    let half = T::from_f64(0.5);
    let mut local = [ProjectedGaussian::<T>::default(); GATHER];
    'chunks: for (ci, chunk) in inp.bins.tile(t).chunks(GATHER).enumerate() {
        gather(inp.projected, chunk, &mut local);
        for (j, pg) in local[..chunk.len()].iter().enumerate() {
            let span = SpanParams::new(pg, bx0, bx1);
            let k = LaneKernel::new(pg, thr);
            let values = [pg.color[0], pg.color[1], pg.color[2], pg.depth, T::ONE];
            let [ca, cb, cc] = pg.conic;
            let dx0 = T::from_f64(bx0 as f64) - k.mean[0];
            let y_lo = pg.pixel_rect[1].max(by0);
            let y_hi = pg.pixel_rect[3].min(by1);
            // Lane accumulators: colour (3), depth, opacity, conic (3), mean2d (2).
            let mut gl = [[zero; GROUP]; 10];
            for py in y_lo..=y_hi {
                let ly = (py - by0) as usize;
                let pyf = T::from_f64(py as f64);
                let todo = span.row_bits(pyf) & !done.rows[ly];
                if todo == 0 {
                    continue;
                }
                let (lo_i, hi_i) = (
                    todo.trailing_zeros() as usize,
                    15 - todo.leading_zeros() as usize,
                );
                let dy = pyf - k.mean[1];
                let mut any_stop = false;
                for g_ in lo_i / GROUP..=hi_i / GROUP {
                    let base = (g_ * GROUP) as f64;
                    let lo = T::from_f64(lo_i as f64 - base);
                    let hi = T::from_f64(hi_i as f64 - base);
                    let gx0 = dx0 + T::from_f64(base);
                    let tr = &mut trans[ly][g_];
                    for l in 0..GROUP {
                        let on = (lanes[l] >= lo) & (lanes[l] <= hi);
                        let dx = gx0 + lanes[l];
                        let t_old = tr[l];
                        let (gauss, alpha, clamped, blend, stop) = lane_eval(&k, dx, dy, on, t_old);
                        let w = if blend { alpha * t_old } else { zero };
                        // ∂L/∂α = T (g·x) − g·(X − X≤ᵢ)/(1 − α).
                        let mut front = zero;
                        let mut behind = zero;
                        for c in 0..5 {
                            let a = acc[c][ly][g_][l] + w * values[c];
                            acc[c][ly][g_][l] = a;
                            let gr = grad[c][ly][g_][l];
                            front += gr * values[c];
                            behind += gr * (fin[c][ly][g_][l] - a);
                        }
                        let dl_dalpha = t_old * front - behind / (T::ONE - alpha);
                        let dl_dalpha = if blend & !clamped { dl_dalpha } else { zero };
                        for c in 0..4 {
                            gl[c][l] += w * grad[c][ly][g_][l];
                        }
                        gl[4][l] += dl_dalpha * gauss;
                        // α = o exp(power): ∂α/∂power = α.
                        let dp = dl_dalpha * alpha;
                        gl[5][l] -= half * dx * dx * dp;
                        gl[6][l] -= dx * dy * dp;
                        gl[7][l] -= half * dy * dy * dp;
                        gl[8][l] += (ca * dx + cb * dy) * dp;
                        gl[9][l] += (cb * dx + cc * dy) * dp;
                        tr[l] = if blend {
                            t_old * (T::ONE - alpha)
                        } else if stop {
                            zero
                        } else {
                            t_old
                        };
                        any_stop |= stop;
                    }
                }
                if any_stop {
                    for l in 0..LANES {
                        if trans[ly][l / GROUP][l % GROUP] == zero && done.rows[ly] & (1 << l) == 0
                        {
                            done.finish(l as u32, ly as u32);
                        }
                    }
                }
            }
            let s: [T; 10] = std::array::from_fn(|i| lane_sum(&gl[i]));
            grads[ci * GATHER + j] = ProjectedGrads {
                mean2d: [s[8], s[9]],
                conic: [s[5], s[6], s[7]],
                opacity: s[4],
                color: [s[0], s[1], s[2]],
                depth: s[3],
            };
            if done.open_rows == 0 {
                break 'chunks;
            }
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
        match blend_decision(pg, &thr, pxf, pyf, trans) {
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
