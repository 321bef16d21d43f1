//! Stages 2–3: tile intersection lists and per-tile front-to-back depth order.
//!
//! Every visible Gaussian is listed in each 16 × 16 tile its pixel rectangle touches
//! (counting pass, exclusive prefix sum, fill pass). Each tile's list is then sorted by the
//! key (depth rounded to f32, Gaussian id): positive f32 bit patterns order like the values,
//! so one u64 `depth_bits << 32 | id` sorts both at once, ties broken by id. The buffers grow
//! as needed (no fixed intersection capacity) and are reused across frames.

use rayon::prelude::*;

use super::project::ProjectedGaussian;
use super::real::Real;

/// Sorted per-tile Gaussian lists in CSR form: tile `t` (row-major over tiles) owns
/// `ids[offsets[t]..offsets[t + 1]]`, nearest first.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TileBins {
    pub tiles_x: u32,
    pub tiles_y: u32,
    pub offsets: Vec<u32>,
    pub ids: Vec<u32>,
    keys: Vec<u64>,
    footprints: Vec<Footprint>,
}

impl TileBins {
    pub fn tile_count(&self) -> usize {
        self.tiles_x as usize * self.tiles_y as usize
    }

    /// Total number of (tile, Gaussian) intersections.
    pub fn intersection_count(&self) -> usize {
        self.ids.len()
    }

    /// The sorted Gaussian ids of tile `t`.
    pub fn tile(&self, t: usize) -> &[u32] {
        &self.ids[self.offsets[t] as usize..self.offsets[t + 1] as usize]
    }

    /// Range of tile `t` in `ids`.
    pub fn range(&self, t: usize) -> std::ops::Range<usize> {
        self.offsets[t] as usize..self.offsets[t + 1] as usize
    }
}

/// The sort key of a Gaussian: (depth as f32) bits in the high word, id in the low word.
#[inline(always)]
pub fn depth_key<T: Real>(depth: T, id: u32) -> u64 {
    ((depth.to_f32().to_bits() as u64) << 32) | id as u64
}

/// A visible Gaussian's tile rectangle and sort key, compact for the banded passes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Footprint {
    rect: [u32; 4],
    key: u64,
}

/// Consecutive disjoint sub-slices of `data` with the given lengths (their sum ≤ `data.len()`),
/// so that parallel workers can each own one.
fn split_by_lengths<T>(mut data: &mut [T], lengths: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::with_capacity(lengths.size_hint().0);
    for len in lengths {
        let (head, tail) = std::mem::take(&mut data).split_at_mut(len);
        out.push(head);
        data = tail;
    }
    out
}

/// Builds the sorted tile lists for `projected` on a `tiles_x × tiles_y` grid.
///
/// Parallel without shared writes: the tile rows are cut into horizontal bands, whose tiles
/// are contiguous in the CSR arrays; each band counts and then fills its own tiles from the
/// compact footprint list, in Gaussian-id order, so the result is the same as a serial pass.
pub fn bin_gaussians<T: Real>(
    projected: &[ProjectedGaussian<T>],
    tiles_x: u32,
    tiles_y: u32,
    bins: &mut TileBins,
) {
    let tiles = tiles_x as usize * tiles_y as usize;
    bins.tiles_x = tiles_x;
    bins.tiles_y = tiles_y;
    let mut footprints = std::mem::take(&mut bins.footprints);
    footprints.clear();
    footprints.par_extend(
        projected
            .par_iter()
            .enumerate()
            .with_min_len(4096)
            .filter(|(_, p)| p.is_visible())
            .map(|(id, p)| Footprint {
                rect: p.tile_rect,
                key: depth_key(p.depth, id as u32),
            }),
    );
    // One band per thread: each band scans every footprint, so more bands cost more scans.
    let band_rows = (tiles_y as usize)
        .div_ceil(rayon::current_num_threads())
        .max(1);
    let bands: Vec<(usize, usize)> = (0..tiles_y as usize)
        .step_by(band_rows)
        .map(|y0| (y0, (y0 + band_rows).min(tiles_y as usize)))
        .collect();
    let tx = tiles_x as usize;
    // Counts per tile, band by band (each band writes only its own tiles' counters).
    bins.offsets.clear();
    bins.offsets.resize(tiles + 1, 0);
    {
        let count_slices = split_by_lengths(
            &mut bins.offsets[1..],
            bands.iter().map(|&(y0, y1)| (y1 - y0) * tx),
        );
        count_slices
            .into_par_iter()
            .zip(&bands)
            .for_each(|(counts, &(y0, y1))| {
                for f in &footprints {
                    let [x0, fy0, x1, fy1] = f.rect.map(|v| v as usize);
                    for ty in fy0.max(y0)..fy1.min(y1) {
                        let row = (ty - y0) * tx;
                        for c in &mut counts[row + x0..row + x1] {
                            *c += 1;
                        }
                    }
                }
            });
    }
    let mut acc = 0u32;
    for o in bins.offsets.iter_mut() {
        acc += *o;
        *o = acc;
    }
    let total = acc as usize;
    bins.keys.clear();
    bins.keys.resize(total, 0);
    {
        let offsets = &bins.offsets;
        let key_slices = split_by_lengths(
            &mut bins.keys,
            bands
                .iter()
                .map(|&(y0, y1)| (offsets[y1 * tx] - offsets[y0 * tx]) as usize),
        );
        key_slices
            .into_par_iter()
            .zip(&bands)
            .for_each(|(keys, &(y0, y1))| {
                let base = offsets[y0 * tx];
                let mut cursor: Vec<u32> = offsets[y0 * tx..y1 * tx]
                    .iter()
                    .map(|&o| o - base)
                    .collect();
                for f in &footprints {
                    let [x0, fy0, x1, fy1] = f.rect.map(|v| v as usize);
                    for ty in fy0.max(y0)..fy1.min(y1) {
                        let row = (ty - y0) * tx;
                        for c in &mut cursor[row + x0..row + x1] {
                            keys[*c as usize] = f.key;
                            *c += 1;
                        }
                    }
                }
            });
    }
    // Sort each tile's slice in parallel.
    let offsets = &bins.offsets;
    let mut slices = split_by_lengths(
        &mut bins.keys,
        offsets.windows(2).map(|w| (w[1] - w[0]) as usize),
    );
    slices.par_iter_mut().for_each(|s| s.sort_unstable());
    bins.ids.clear();
    bins.ids.resize(total, 0);
    bins.ids
        .par_iter_mut()
        .zip(bins.keys.par_iter())
        .with_min_len(8192)
        .for_each(|(id, &k)| *id = k as u32);
    bins.footprints = footprints;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pg(depth: f32, rect: [u32; 4]) -> ProjectedGaussian<f32> {
        ProjectedGaussian {
            depth,
            tile_rect: rect,
            ..Default::default()
        }
    }

    #[test]
    fn lists_are_complete_and_sorted_against_a_brute_force_sort() {
        // 3 × 2 tiles; Gaussians with overlapping rectangles and shuffled depths.
        let projected = vec![
            pg(3.0, [0, 0, 3, 2]),
            pg(1.0, [1, 0, 2, 1]),
            pg(2.0, [0, 1, 3, 2]),
            pg(0.5, [0, 0, 0, 0]), // culled
            pg(2.0, [2, 0, 3, 2]), // same depth as id 2: id breaks the tie
            pg(0.25, [0, 0, 1, 1]),
        ];
        let mut bins = TileBins::default();
        bin_gaussians(&projected, 3, 2, &mut bins);
        assert_eq!(bins.intersection_count(), 6 + 1 + 3 + 2 + 1);
        for ty in 0..2u32 {
            for tx in 0..3u32 {
                let mut expected: Vec<(f32, u32)> = projected
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| {
                        p.is_visible()
                            && (p.tile_rect[0]..p.tile_rect[2]).contains(&tx)
                            && (p.tile_rect[1]..p.tile_rect[3]).contains(&ty)
                    })
                    .map(|(i, p)| (p.depth, i as u32))
                    .collect();
                expected.sort_by(|a, b| a.partial_cmp(b).unwrap());
                let ids: Vec<u32> = expected.iter().map(|e| e.1).collect();
                assert_eq!(bins.tile((ty * 3 + tx) as usize), ids.as_slice());
            }
        }
    }

    #[test]
    fn buffers_grow_past_any_previous_size_and_shrink_back() {
        let mut bins = TileBins::default();
        let small = vec![pg(1.0, [0, 0, 1, 1])];
        bin_gaussians(&small, 40, 30, &mut bins);
        assert_eq!(bins.intersection_count(), 1);
        // 5000 Gaussians each covering all 1200 tiles: 6 million intersections.
        let big: Vec<_> = (0..5000)
            .map(|i| pg(1.0 + i as f32, [0, 0, 40, 30]))
            .collect();
        bin_gaussians(&big, 40, 30, &mut bins);
        assert_eq!(bins.intersection_count(), 6_000_000);
        assert_eq!(bins.tile(1199).len(), 5000);
        assert!(bins.tile(1199).windows(2).all(|w| w[0] < w[1]));
        bin_gaussians(&small, 40, 30, &mut bins);
        assert_eq!(bins.intersection_count(), 1);
    }
}
