//! Stage 4: per-tile front-to-back alpha blending (forward) and its backward pass, rayon over
//! tiles (SPEC, Rasteriser).
//!
//! A Gaussian contributes to pixel centre p when its Mahalanobis distance is within
//! `extent_sigma` (power = −½ dᵀΣ'⁻¹d ≥ −½k²) and α = min(α_max, o·exp(power)) ≥ α_min; a
//! Gaussian that would bring T below `transmittance_min` is not blended and ends the pixel.
//! Weights wᵢ = αᵢ Tᵢ give C = Σ wᵢ cᵢ, D_acc = Σ wᵢ zᵢ, A = Σ wᵢ and Σ wᵢ (1 − Mᵢ).
//!
//! The backward pass walks each pixel front to back again, recomputing Tᵢ. With g the loss
//! gradients of the outputs X = (r, g, b, D_acc, A), G = g·X_final and the running
//! S = g·X≤ᵢ, ∂L/∂αᵢ = Tᵢ (g·xᵢ) − (G − S)/(1 − αᵢ): one running scalar per pixel instead of a
//! copy of every output, and the forward decisions (skips, termination) are repeated exactly
//! with no per-pixel lists. Per-intersection gradient records (one slot per tile entry, so
//! tiles never share writes) are summed per Gaussian afterwards.
//!
//! Kernel layout: each tile keeps its pixels' state in structure-of-arrays rows of 2 × 8 lanes;
//! a Gaussian visits only the rows its ellipse crosses and, per row, only the 8-lane groups its
//! chord touches, with exact lane masks and selects instead of branches, so the compiler
//! vectorises the lane loops. On x86-64 an AVX2 + FMA build is chosen at run time.

use rayon::prelude::*;

use super::project::{ProjectedGaussian, ProjectedGrads, TILE_SIZE};
use super::real::{Fused, MulAdd, Real, Unfused};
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

pub const TILE_PIXELS: usize = (TILE_SIZE * TILE_SIZE) as usize;

/// Forward over all tiles. Writes the per-pixel sums tile-major into `tile_sums` (tile t's
/// pixel (lx, ly) at `t·256 + ly·16 + lx`, resized and reused) and each intersection's summed
/// blending weight into `entry_weight` (aligned with `bins.ids`).
pub fn rasterize_forward<T: Real>(
    projected: &[ProjectedGaussian<T>],
    bins: &TileBins,
    width: u32,
    height: u32,
    options: &RenderOptions,
    tile_sums: &mut Vec<PixelSums<T>>,
    entry_weight: &mut Vec<T>,
) {
    let thr = Thresholds::<T>::new(options);
    let tiles = bins.tile_count();
    entry_weight.clear();
    entry_weight.resize(bins.intersection_count(), T::ZERO);
    // Every pixel of every tile is overwritten below: no clearing needed.
    tile_sums.resize(tiles * TILE_PIXELS, PixelSums::default());
    let weight_slices = split_by_tiles(bins, entry_weight);
    tile_sums
        .par_chunks_mut(TILE_PIXELS)
        .zip(weight_slices)
        .enumerate()
        .for_each(|(t, (out, weights))| {
            dispatch_forward_tile(t, projected, bins, width, height, &thr, out, weights)
        });
}

/// Index of pixel (x, y) in a tile-major buffer with `tiles_x` tiles per row.
#[inline(always)]
pub fn tile_major_index(x: usize, y: usize, tiles_x: usize) -> usize {
    let t = (y / TILE_SIZE as usize) * tiles_x + x / TILE_SIZE as usize;
    t * TILE_PIXELS + (y % TILE_SIZE as usize) * TILE_SIZE as usize + x % TILE_SIZE as usize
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

    /// Marks the pixels of row `ly` whose bits are set in `ended` as finished.
    #[inline(always)]
    fn finish(&mut self, ly: usize, ended: u16) {
        let r = &mut self.rows[ly];
        let was_open = *r != u16::MAX;
        *r |= ended;
        if was_open && *r == u16::MAX {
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
    /// rounding never drops a pixel (each pixel is still tested exactly). The scalar form of
    /// [`Self::row_masks`], kept as its test reference.
    #[cfg(test)]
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

    /// [`Self::row_bits`] for the tile rows `y_lo..=y_hi` (tile-local row r is pixel row
    /// `by0 + r`; other rows get 0), all 16 rows at once: everything stays in float until the
    /// final small-integer conversion, so the loop vectorises.
    #[inline(always)]
    fn row_masks(&self, by0: u32, y_lo: u32, y_hi: u32) -> [u16; LANES] {
        let f = |v: u32| T::from_f64(v as f64);
        let (r_lo, r_hi) = (f(y_lo - by0), f(y_hi - by0));
        let (x_lo, x_hi) = (f(self.x_lo as u32), f(self.x_hi as u32));
        let bx0 = f(self.bx0 as u32);
        let dy0 = f(by0) - self.mean[1];
        let slack = T::from_f64(1e-3);
        let rows: [T; LANES] = std::array::from_fn(|r| T::from_f64(r as f64));
        let mut out = [0u16; LANES];
        for (o, &rf) in out.iter_mut().zip(rows.iter()) {
            let dy = dy0 + rf;
            let disc = self.a_r2 - self.det * dy * dy;
            let half = disc.max(T::ZERO).sqrt() * self.inv_a + slack;
            let centre = self.mean[0] - self.b_over_a * dy;
            // Integers in float: lo ∈ [x_lo, x_hi + 1], hi ∈ [x_lo − 1, x_hi].
            let lo = (centre - half).ceil().max(x_lo).min(x_hi + T::ONE);
            let hi = (centre + half).floor().min(x_hi).max(x_lo - T::ONE);
            let width = small_uint((hi - lo + T::ONE).max(T::ZERO));
            let shift = small_uint(lo - bx0);
            let inside = (disc >= T::ZERO) & (rf >= r_lo) & (rf <= r_hi);
            let bits = ((1u32 << width) - 1) << shift;
            *o = if inside { bits as u16 } else { 0 };
        }
        out
    }
}

/// A float holding an integer in [0, 2²²) as u32, by the 1.5·2²³ bit trick (vectorises,
/// unlike the saturating `as` conversion).
#[inline(always)]
fn small_uint<T: Real>(x: T) -> u32 {
    const MAGIC: f32 = 12_582_912.0;
    (x.to_f32() + MAGIC).to_bits().wrapping_sub(0x4B40_0000)
}

const LANES: usize = TILE_SIZE as usize;
/// Half a tile row: the blending loops run over groups of 8 pixels with masks and selects
/// instead of branches, so the compiler vectorises them; a row span touches one or two groups.
const GROUP: usize = 8;
type Group<T> = [T; GROUP];
type Row<T> = [Group<T>; LANES / GROUP];
/// Bit l of a group's slice of the row mask belongs to lane l.
const LANE_BITS: [u32; GROUP] = [1, 2, 4, 8, 16, 32, 64, 128];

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

    /// The row's constants of the power −½a dx² − b dx dy − ½c dy²: (−b dy, −½c dy²).
    #[inline(always)]
    fn row_terms(&self, dy: T) -> (T, T) {
        (-(self.b * dy), self.neg_half_c * dy * dy)
    }
}

/// What blending one Gaussian at one lane decides.
struct LaneBlend<T> {
    gauss: T,
    alpha: T,
    clamped: bool,
    blend: bool,
    stop: bool,
}

/// Lane decision shared by the forward and backward kernels (the vectorised form of
/// [`blend_decision`]).
#[inline(always)]
fn lane_eval<T: Real, M: MulAdd>(
    k: &LaneKernel<T>,
    dx: T,
    (b_dy, c_dy2): (T, T),
    on: bool,
    trans: T,
) -> LaneBlend<T> {
    let power = M::madd(k.neg_half_a * dx, dx, M::madd(b_dy, dx, c_dy2));
    let above = power >= k.floor;
    // Lanes below the floor get exp = 0: their far-off powers would otherwise produce
    // subnormal products, which cost ~100 cycles each on x86.
    let gauss = if above {
        power.fast_exp_with::<M>()
    } else {
        T::ZERO
    };
    let raw = k.opacity * gauss;
    let clamped = raw > k.alpha_max;
    let alpha = if clamped { k.alpha_max } else { raw };
    let inside = on & above & (alpha >= k.alpha_min);
    let low = trans * (T::ONE - alpha) < k.transmittance_min;
    LaneBlend {
        gauss,
        alpha,
        clamped,
        blend: inside & !low,
        stop: inside & low,
    }
}

/// The lanes of group `gi` that row mask `todo` selects.
#[inline(always)]
fn group_mask(todo: u16, gi: usize) -> u32 {
    ((todo as u32) >> (gi * GROUP)) & 0xff
}

/// Tile-local forward accumulators, structure of arrays: transmittance and the sums of
/// w·(r, g, b, z, 1 − M). A = 1 − T_final needs no sum of its own. Aligned so every 8-lane
/// group is one aligned vector load/store (unaligned 32-byte accesses get split in two).
#[repr(C, align(64))]
struct ForwardState<T: Real> {
    trans: [Row<T>; LANES],
    sums: [[Row<T>; LANES]; 5],
}

// Runtime dispatch to an AVX2 + FMA build of the tile kernels (8-wide instead of 4-wide
// vectors, fused multiply-adds). The two builds agree to f32 rounding (tested).
fn use_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static AVX2: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *AVX2.get_or_init(|| {
            std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn forward_tile_avx2<T: Real>(
    t: usize,
    projected: &[ProjectedGaussian<T>],
    bins: &TileBins,
    width: u32,
    height: u32,
    thr: &Thresholds<T>,
    out: &mut [PixelSums<T>],
    weights: &mut [T],
) {
    forward_tile::<T, Fused>(t, projected, bins, width, height, thr, out, weights)
}

#[allow(clippy::too_many_arguments)]
fn dispatch_forward_tile<T: Real>(
    t: usize,
    projected: &[ProjectedGaussian<T>],
    bins: &TileBins,
    width: u32,
    height: u32,
    thr: &Thresholds<T>,
    out: &mut [PixelSums<T>],
    weights: &mut [T],
) {
    #[cfg(target_arch = "x86_64")]
    if use_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked at run time just above).
        return unsafe { forward_tile_avx2(t, projected, bins, width, height, thr, out, weights) };
    }
    forward_tile::<T, Unfused>(t, projected, bins, width, height, thr, out, weights)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn backward_tile_avx2<T: Real>(
    t: usize,
    inp: &BackwardInputs<'_, T>,
    grads: &mut [ProjectedGrads<T>],
) {
    backward_tile::<T, Fused>(t, inp, grads)
}

fn dispatch_backward_tile<T: Real>(
    t: usize,
    inp: &BackwardInputs<'_, T>,
    grads: &mut [ProjectedGrads<T>],
) {
    #[cfg(target_arch = "x86_64")]
    if use_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked at run time just above).
        return unsafe { backward_tile_avx2(t, inp, grads) };
    }
    backward_tile::<T, Unfused>(t, inp, grads)
}

/// Lane l's bit as a float (a select of these and a tree sum gives a lane mask exactly, and
/// stays in vector registers, unlike an array of bools).
#[inline(always)]
fn lane_bit<T: Real>(l: usize) -> T {
    T::from_f64(LANE_BITS[l] as f64)
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn forward_tile<T: Real, M: MulAdd>(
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
        sums: [[[[T::ZERO; GROUP]; 2]; LANES]; 5],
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
                pg.static_prob,
            ];
            let dx0 = T::from_f64(bx0 as f64) - k.mean[0];
            let y_lo = pg.pixel_rect[1].max(by0);
            let y_hi = pg.pixel_rect[3].min(by1);
            let mut wlanes: Group<T> = [zero; GROUP];
            let masks = span.row_masks(by0, y_lo, y_hi);
            for py in y_lo..=y_hi {
                let ly = (py - by0) as usize;
                let todo = masks[ly] & !done.rows[ly];
                if todo == 0 {
                    continue;
                }
                let pyf = T::from_f64(py as f64);
                let row = k.row_terms(pyf - k.mean[1]);
                let mut ended = 0u16;
                for gi in 0..LANES / GROUP {
                    let mask = group_mask(todo, gi);
                    if mask == 0 {
                        continue;
                    }
                    let gx0 = dx0 + T::from_f64((gi * GROUP) as f64);
                    let trans = &mut st.trans[ly][gi];
                    let mut w_grp: Group<T> = [zero; GROUP];
                    let mut stops: Group<T> = [zero; GROUP];
                    for l in 0..GROUP {
                        let on = mask & LANE_BITS[l] != 0;
                        let t_old = trans[l];
                        let e = lane_eval::<T, M>(&k, gx0 + lanes[l], row, on, t_old);
                        let w = if e.blend { e.alpha * t_old } else { zero };
                        w_grp[l] = w;
                        trans[l] = t_old - w;
                        stops[l] = if e.stop { lane_bit(l) } else { zero };
                    }
                    for (c, v) in values.iter().enumerate() {
                        let sums = &mut st.sums[c][ly][gi];
                        for l in 0..GROUP {
                            sums[l] = M::madd(w_grp[l], *v, sums[l]);
                        }
                    }
                    for l in 0..GROUP {
                        wlanes[l] += w_grp[l];
                    }
                    ended |= (small_uint(lane_sum(&stops)) << (gi * GROUP)) as u16;
                }
                if ended != 0 {
                    done.finish(ly, ended);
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
            o.alpha = T::ONE - st.trans[ly][g][l];
            o.static_sum = s[4][ly][g][l];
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

/// Backward over all tiles. `tile_sums` are the forward's tile-major sums; `grad_*` the loss
/// gradients per pixel, row-major (empty = zero). Writes per-intersection gradients into
/// `entry_grads`.
#[allow(clippy::too_many_arguments)]
pub fn rasterize_backward<T: Real>(
    projected: &[ProjectedGaussian<T>],
    bins: &TileBins,
    width: u32,
    height: u32,
    options: &RenderOptions,
    tile_sums: &[PixelSums<T>],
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
        tile_sums,
        grad_color,
        grad_depth,
        grad_alpha,
    };
    slices
        .into_par_iter()
        .enumerate()
        .with_min_len(4)
        .for_each(|(t, grads)| dispatch_backward_tile(t, &inputs, grads));
}

struct BackwardInputs<'a, T: Real> {
    projected: &'a [ProjectedGaussian<T>],
    bins: &'a TileBins,
    width: u32,
    height: u32,
    thr: Thresholds<T>,
    tile_sums: &'a [PixelSums<T>],
    grad_color: &'a [[T; 3]],
    grad_depth: &'a [T],
    grad_alpha: &'a [T],
}

/// Per-pixel state of the backward walk: transmittance, the loss gradients of the outputs
/// (r, g, b, D_acc, A), G = Σ g·X over the final outputs X, and the running S = Σ g·X≤ᵢ, so
/// the behind-term g·(X − X≤ᵢ) is G − S with one running scalar instead of five sums.
#[repr(C, align(64))]
struct BackwardState<T: Real> {
    trans: [Row<T>; LANES],
    grad: [[Row<T>; LANES]; 5],
    total: [Row<T>; LANES],
    running: [Row<T>; LANES],
}

#[inline(always)]
fn backward_tile<T: Real, M: MulAdd>(
    t: usize,
    inp: &BackwardInputs<'_, T>,
    grads: &mut [ProjectedGrads<T>],
) {
    let [bx0, by0, bx1, by1] = tile_bounds(t, inp.bins.tiles_x, inp.width, inp.height);
    let zero = T::ZERO;
    let mut st = BackwardState {
        trans: [[[T::ONE; GROUP]; 2]; LANES],
        grad: [[[[zero; GROUP]; 2]; LANES]; 5],
        total: [[[zero; GROUP]; 2]; LANES],
        running: [[[zero; GROUP]; 2]; LANES],
    };
    let sums = &inp.tile_sums[t * TILE_PIXELS..(t + 1) * TILE_PIXELS];
    let mut any_grad = false;
    for py in by0..=by1 {
        for px in bx0..=bx1 {
            let gi = py as usize * inp.width as usize + px as usize;
            let (ly, lx) = ((py - by0) as usize, (px - bx0) as usize);
            let (g_, l_) = (lx / GROUP, lx % GROUP);
            let f = &sums[ly * LANES + lx];
            let gc = inp.grad_color.get(gi).copied().unwrap_or([zero; 3]);
            let gd = inp.grad_depth.get(gi).copied().unwrap_or(zero);
            let ga = inp.grad_alpha.get(gi).copied().unwrap_or(zero);
            let g = [gc[0], gc[1], gc[2], gd, ga];
            let v = [f.color[0], f.color[1], f.color[2], f.depth, f.alpha];
            let mut total = zero;
            for c in 0..5 {
                st.grad[c][ly][g_][l_] = g[c];
                total += g[c] * v[c];
            }
            st.total[ly][g_][l_] = total;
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
            let masks = span.row_masks(by0, y_lo, y_hi);
            for py in y_lo..=y_hi {
                let ly = (py - by0) as usize;
                let todo = masks[ly] & !done.rows[ly];
                if todo == 0 {
                    continue;
                }
                let dy = T::from_f64(py as f64) - k.mean[1];
                let row = k.row_terms(dy);
                let mut ended = 0u16;
                for g_ in 0..LANES / GROUP {
                    let mask = group_mask(todo, g_);
                    if mask == 0 {
                        continue;
                    }
                    let gx0 = dx0 + T::from_f64((g_ * GROUP) as f64);
                    let mut stops: Group<T> = [zero; GROUP];
                    for l in 0..GROUP {
                        let on = mask & LANE_BITS[l] != 0;
                        let dx = gx0 + lanes[l];
                        let t_old = st.trans[ly][g_][l];
                        let e = lane_eval::<T, M>(&k, dx, row, on, t_old);
                        let w = if e.blend { e.alpha * t_old } else { zero };
                        let g: [T; 5] = std::array::from_fn(|c| st.grad[c][ly][g_][l]);
                        // g·xᵢ, then S ← S + wᵢ g·xᵢ and ∂L/∂α = T (g·xᵢ) − (G − S)/(1 − α).
                        let mut front = g[4];
                        for c in 0..4 {
                            front = M::madd(g[c], values[c], front);
                        }
                        let running = M::madd(w, front, st.running[ly][g_][l]);
                        st.running[ly][g_][l] = running;
                        let behind = st.total[ly][g_][l] - running;
                        let dl_dalpha = t_old * front - behind / (T::ONE - e.alpha);
                        let dl_dalpha = if e.blend & !e.clamped {
                            dl_dalpha
                        } else {
                            zero
                        };
                        for c in 0..4 {
                            gl[c][l] = M::madd(w, g[c], gl[c][l]);
                        }
                        gl[4][l] = M::madd(dl_dalpha, e.gauss, gl[4][l]);
                        // α = o exp(power): ∂α/∂power = α.
                        let dp = dl_dalpha * e.alpha;
                        let hdp = half * dp;
                        gl[5][l] -= hdp * dx * dx;
                        gl[6][l] -= dp * dx * dy;
                        gl[7][l] -= hdp * dy * dy;
                        gl[8][l] = M::madd(M::madd(ca, dx, cb * dy), dp, gl[8][l]);
                        gl[9][l] = M::madd(M::madd(cb, dx, cc * dy), dp, gl[9][l]);
                        st.trans[ly][g_][l] = t_old - w;
                        stops[l] = if e.stop { lane_bit(l) } else { zero };
                    }
                    ended |= (small_uint(lane_sum(&stops)) << (g_ * GROUP)) as u16;
                }
                if ended != 0 {
                    done.finish(ly, ended);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raster::project::{project_gaussians, CameraParams};
    use crate::raster::synthetic::slam_scene;
    use crate::raster::tiles::bin_gaussians;

    /// A 96×80 SLAM-like scene of `n` Gaussians, projected and binned.
    fn binned_scene(n: usize, opts: &RenderOptions) -> (Vec<ProjectedGaussian<f32>>, TileBins) {
        let (g, cam) = slam_scene(n, 96, 80);
        let params = CameraParams::<f32>::new(&cam);
        let mut projected = Vec::new();
        project_gaussians(&g, &params, opts, &mut projected);
        let mut bins = TileBins::default();
        bin_gaussians(&projected, params.tiles_x(), params.tiles_y(), &mut bins);
        (projected, bins)
    }

    /// The vectorised row masks equal the scalar per-row chord, and every pixel that passes
    /// the power floor lies inside them.
    #[test]
    fn row_masks_match_scalar_chords_and_cover_the_ellipse() {
        let opts = RenderOptions::default();
        let (projected, bins) = binned_scene(3000, &opts);
        let mut checked = 0;
        for t in 0..bins.tile_count() {
            let [bx0, by0, bx1, by1] = tile_bounds(t, bins.tiles_x, 96, 80);
            for &id in bins.tile(t) {
                let pg = &projected[id as usize];
                let span = SpanParams::new(pg, bx0, bx1);
                let (y_lo, y_hi) = (pg.pixel_rect[1].max(by0), pg.pixel_rect[3].min(by1));
                let masks = span.row_masks(by0, y_lo, y_hi);
                for r in 0..LANES as u32 {
                    let py = by0 + r;
                    let expected = if py >= y_lo && py <= y_hi {
                        span.row_bits(py as f32)
                    } else {
                        0
                    };
                    assert_eq!(masks[r as usize], expected, "tile {t} id {id} row {r}");
                    for lx in 0..=(bx1 - bx0) {
                        let (px, pyf) = ((bx0 + lx) as f32, py as f32);
                        let p = gaussian_power(&pg.conic, px - pg.mean2d[0], pyf - pg.mean2d[1]);
                        let in_rect = (pg.pixel_rect[0]..=pg.pixel_rect[2]).contains(&(bx0 + lx))
                            && (pg.pixel_rect[1]..=pg.pixel_rect[3]).contains(&py);
                        if in_rect && p >= pg.power_floor && py <= by1 {
                            assert!(masks[r as usize] & (1 << lx) != 0, "pixel dropped");
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert!(checked > 10_000, "{checked}");
    }

    /// The blending fields of an f32 record share one cache line.
    #[test]
    fn projected_record_keeps_blending_fields_in_one_cache_line() {
        use std::mem::{align_of, offset_of, size_of};
        type P = ProjectedGaussian<f32>;
        assert_eq!(align_of::<P>(), 64);
        assert!(offset_of!(P, pixel_rect) + size_of::<[u32; 4]>() <= 64);
        for field_end in [
            offset_of!(P, mean2d) + 8,
            offset_of!(P, conic) + 12,
            offset_of!(P, power_floor) + 4,
            offset_of!(P, depth) + 4,
            offset_of!(P, opacity) + 4,
            offset_of!(P, color) + 12,
            offset_of!(P, static_prob) + 4,
        ] {
            assert!(field_end <= 64);
        }
    }

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() <= 2e-5 * (1.0 + a.abs().max(b.abs()))
    }

    /// The AVX2 + FMA and baseline builds of the tile kernels agree to f32 rounding, and the
    /// tile-major sums match the naive per-pixel walk.
    #[test]
    fn avx2_and_baseline_kernels_agree() {
        let opts = RenderOptions::default();
        let (projected, bins) = binned_scene(4000, &opts);
        let thr = Thresholds::<f32>::new(&opts);
        let mut sums = Vec::new();
        let mut weights = Vec::new();
        rasterize_forward(&projected, &bins, 96, 80, &opts, &mut sums, &mut weights);
        assert!(sums.iter().any(|p| p.alpha > 0.5));
        for (x, y) in [(0u32, 0u32), (17, 5), (50, 40), (95, 79), (33, 63)] {
            let w = pixel_weights(&projected, &bins, &opts, x, y);
            let alpha: f32 = w.iter().map(|e| e.1).sum();
            let p = sums[tile_major_index(x as usize, y as usize, bins.tiles_x as usize)];
            assert!(close(p.alpha, alpha), "({x}, {y}): {} vs {alpha}", p.alpha);
        }
        let grad_color = vec![[0.3f32, -0.2, 0.1]; 96 * 80];
        let grad_depth = vec![0.05f32; 96 * 80];
        let grad_alpha = vec![-0.1f32; 96 * 80];
        let inputs = BackwardInputs {
            projected: &projected,
            bins: &bins,
            width: 96,
            height: 80,
            thr,
            tile_sums: &sums,
            grad_color: &grad_color,
            grad_depth: &grad_depth,
            grad_alpha: &grad_alpha,
        };
        for t in 0..bins.tile_count() {
            let n = bins.range(t).len();
            let mut out_a = vec![PixelSums::default(); TILE_PIXELS];
            let mut out_b = out_a.clone();
            let (mut w_a, mut w_b) = (vec![0.0; n], vec![0.0; n]);
            forward_tile::<f32, Unfused>(t, &projected, &bins, 96, 80, &thr, &mut out_a, &mut w_a);
            dispatch_forward_tile(t, &projected, &bins, 96, 80, &thr, &mut out_b, &mut w_b);
            for (a, b) in out_a.iter().zip(&out_b) {
                let pairs = [
                    (a.alpha, b.alpha),
                    (a.depth, b.depth),
                    (a.static_sum, b.static_sum),
                    (a.color[0], b.color[0]),
                    (a.color[1], b.color[1]),
                    (a.color[2], b.color[2]),
                ];
                assert!(
                    pairs.iter().all(|&(x, y)| close(x, y)),
                    "tile {t}: {a:?} vs {b:?}"
                );
            }
            assert!(w_a.iter().zip(&w_b).all(|(&x, &y)| close(x, y)));
            let mut g_a = vec![ProjectedGrads::default(); n];
            let mut g_b = g_a.clone();
            backward_tile::<f32, Unfused>(t, &inputs, &mut g_a);
            dispatch_backward_tile(t, &inputs, &mut g_b);
            for (a, b) in g_a.iter().zip(&g_b) {
                // Gradients are sums of terms of both signs over a tile's pixels: compare
                // relative to the gradient scale, not to a (possibly cancelled) total.
                let near = |x: f32, y: f32| (x - y).abs() <= 2e-5 + 1e-3 * x.abs().max(y.abs());
                let ok = near(a.opacity, b.opacity)
                    && near(a.depth, b.depth)
                    && (0..2).all(|i| near(a.mean2d[i], b.mean2d[i]))
                    && (0..3).all(|i| near(a.conic[i], b.conic[i]) && near(a.color[i], b.color[i]));
                assert!(ok, "tile {t}: {a:?} vs {b:?}");
            }
        }
    }
}
