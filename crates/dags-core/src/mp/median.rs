//! Exact median of the non-negative values of a masked array, in linear time and in parallel
//! (for τ = max(median M, 0.5) and Ū = median Ũ over the visible Gaussians).
//!
//! Two steps. (1) A histogram of the values over [`BINS`] equal bins of [0, 1] (values above 1
//! fall into the last bin), which the engine accumulates inside its per-Gaussian pass, locates
//! the bin(s) holding the two middle order statistics. (2) One pass copies the values of those
//! bins into a reused buffer and `select_nth_unstable` picks the two middle values from it. The
//! bin map is monotone, so the result is the exact median. When the located bins hold more than
//! a quarter of the values (heavy ties or a very concentrated distribution, where the copy and
//! selection would cost more), a three-round radix select on the 32-bit keys (11 + 11 + 10 bits;
//! non-negative IEEE floats order like their bit patterns) finds them instead, with three
//! parallel histogram passes and no copy. Written here because no maintained crate offers a
//! parallel masked selection.

use rayon::prelude::*;

const CHUNK: usize = 1 << 16;
const ROUNDS: [(u32, u32); 3] = [(21, 11), (10, 11), (0, 10)];

/// Values tested together when copying a median's candidates.
const RUN: usize = 64;

/// Number of histogram bins over [0, 1].
pub const BINS: usize = 1024;

/// Histogram bin of a non-negative value (monotone in the value; values > 1 share the last bin).
#[inline]
pub fn bin_of(x: f32) -> usize {
    // The clamp first makes the conversion a plain truncation of a value in [0, BINS − 1].
    (x * BINS as f32).min((BINS - 1) as f32) as u32 as usize
}

/// Whether `x` is a selected value of the median (masked in, not NaN, not negative).
#[inline]
fn selected(x: f32, mask: bool) -> bool {
    // Non-short-circuit `&`: one predictable branch per value for the callers.
    mask & (x >= 0.0)
}

/// A value histogram over [`BINS`] bins.
pub type Histogram = [u32; BINS];

/// Adds histogram `b` into `a`.
pub fn add_histogram(a: &mut Histogram, b: &Histogram) {
    a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
}

/// Buffers reused by the exact median across calls.
#[derive(Debug, Clone, Default)]
pub struct MedianScratch {
    candidates: Vec<f32>,
    parts: Vec<Vec<f32>>,
}

/// Median (mean of the two middle values for an even count) of `values[i]` over `mask[i]`;
/// values must be non-negative (NaN is treated as absent). `None` when the mask selects nothing.
pub fn masked_median(values: &[f32], mask: &[bool]) -> Option<f32> {
    let hist = values
        .par_chunks(CHUNK)
        .zip(mask.par_chunks(CHUNK))
        .map(|(v, m)| {
            let mut h = [0u32; BINS];
            for (&x, &k) in v.iter().zip(m) {
                h[bin_of(x)] += u32::from(selected(x, k));
            }
            h
        })
        .reduce(
            || [0u32; BINS],
            |mut a, b| {
                add_histogram(&mut a, &b);
                a
            },
        );
    masked_median_from_histogram(values, mask, &hist, &mut MedianScratch::default())
}

/// [`masked_median`] given the histogram ([`bin_of`]) of exactly the selected non-negative
/// values, with reused buffers.
pub fn masked_median_from_histogram(
    values: &[f32],
    mask: &[bool],
    hist: &Histogram,
    scratch: &mut MedianScratch,
) -> Option<f32> {
    let n: usize = hist.iter().map(|&c| c as usize).sum();
    if n == 0 {
        return None;
    }
    let ranks = [(n - 1) / 2, n / 2];
    // Bins of the two ranks, and how many values lie below the first.
    let (mut first, mut last, mut below) = (None, None, 0usize);
    let mut cumulative = 0usize;
    for (b, &c) in hist.iter().enumerate() {
        let next = cumulative + c as usize;
        if first.is_none() && ranks[0] < next {
            first = Some(b);
            below = cumulative;
        }
        if ranks[1] < next {
            last = Some(b);
            break;
        }
        cumulative = next;
    }
    let (Some(first), Some(last)) = (first, last) else {
        return None;
    };
    let inside: usize = hist[first..=last].iter().map(|&c| c as usize).sum();
    let [lo, hi] = if inside <= n / 4 {
        select_in_bins(values, mask, (first, last), ranks, below, scratch)
    } else {
        kth_smallest_pair(values, mask, ranks)
    };
    Some(0.5 * (lo + hi))
}

/// The two ranked values from a copy of the values of bins `first..=last` (`below` values lie
/// in lower bins).
fn select_in_bins(
    values: &[f32],
    mask: &[bool],
    (first, last): (usize, usize),
    ranks: [usize; 2],
    below: usize,
    scratch: &mut MedianScratch,
) -> [f32; 2] {
    let chunks = values.len().div_ceil(CHUNK);
    scratch.parts.resize_with(chunks, Vec::new);
    values
        .par_chunks(CHUNK)
        .zip(mask.par_chunks(CHUNK))
        .zip(scratch.parts.par_iter_mut())
        .for_each(|((v, m), part)| {
            part.clear();
            // bin_of(x) ∈ [first, last] ⇔ first ≤ x·BINS < last + 1 (x·BINS is exact, and the
            // last bin also takes everything above): float comparisons only, tested on short
            // runs with a vectorisable `|`-fold, and copied from the rare runs with a hit.
            let lo = first as f32;
            let hi = if last == BINS - 1 {
                f32::INFINITY
            } else {
                (last + 1) as f32
            };
            let scale = BINS as f32;
            let wanted = |x: f32, k: bool| k & (x * scale >= lo) & (x * scale < hi);
            for (vr, mr) in v.chunks(RUN).zip(m.chunks(RUN)) {
                if vr
                    .iter()
                    .zip(mr)
                    .fold(false, |acc, (&x, &k)| acc | wanted(x, k))
                {
                    part.extend(
                        vr.iter()
                            .zip(mr)
                            .filter(|(&x, &k)| wanted(x, k))
                            .map(|(&x, _)| x),
                    );
                }
            }
        });
    let candidates = &mut scratch.candidates;
    candidates.clear();
    for part in &scratch.parts {
        candidates.extend_from_slice(part);
    }
    let r = ranks[0] - below;
    let (_, &mut lo, rest) = candidates.select_nth_unstable_by(r, f32::total_cmp);
    let hi = if ranks[1] == ranks[0] {
        lo
    } else {
        rest.iter().copied().fold(f32::INFINITY, f32::min)
    };
    [lo, hi]
}

/// The k-th smallest selected values for two ranks at once (one pass per radix round).
fn kth_smallest_pair(values: &[f32], mask: &[bool], ranks: [usize; 2]) -> [f32; 2] {
    let mut rank = ranks;
    let mut prefix = [0u32; 2];
    let mut prefix_mask: u32 = 0;
    for (shift, bits) in ROUNDS {
        let bins = 1usize << bits;
        let digit_mask = (bins as u32 - 1) << shift;
        let same = prefix[0] == prefix[1];
        let hist = values
            .par_chunks(CHUNK)
            .zip(mask.par_chunks(CHUNK))
            .map(|(v, m)| {
                let mut h = vec![0u32; 2 * bins];
                for (x, &k) in v.iter().zip(m) {
                    if k && *x >= 0.0 {
                        // + 0.0 turns −0.0 into 0.0 (whose key is 0, not 2³¹).
                        let key = (*x + 0.0).to_bits();
                        let digit = ((key & digit_mask) >> shift) as usize;
                        let masked = key & prefix_mask;
                        if masked == prefix[0] {
                            h[digit] += 1;
                        }
                        if !same && masked == prefix[1] {
                            h[bins + digit] += 1;
                        }
                    }
                }
                h
            })
            .reduce(
                || vec![0u32; 2 * bins],
                |mut a, b| {
                    a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                    a
                },
            );
        for r in 0..2 {
            let h = if same {
                &hist[..bins]
            } else {
                &hist[r * bins..(r + 1) * bins]
            };
            let mut digit = 0;
            for (d, &c) in h.iter().enumerate() {
                let c = c as usize;
                if rank[r] < c {
                    digit = d;
                    break;
                }
                rank[r] -= c;
            }
            prefix[r] |= (digit as u32) << shift;
        }
        prefix_mask |= digit_mask;
    }
    [f32::from_bits(prefix[0]), f32::from_bits(prefix[1])]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_hand_values() {
        let v = [0.3, 0.9, 0.1, 0.5, 0.7];
        assert_eq!(masked_median(&v, &[true; 5]), Some(0.5));
        assert_eq!(
            masked_median(&v, &[true, true, true, true, false]),
            Some(0.4)
        );
        assert_eq!(masked_median(&v, &[false; 5]), None);
        assert_eq!(masked_median(&[0.05; 7], &[true; 7]), Some(0.05));
        assert_eq!(masked_median(&[0.0, 1.0], &[true; 2]), Some(0.5));
    }

    #[test]
    fn median_matches_sort_on_large_input() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let v: Vec<f32> = (0..100_001).map(|_| rng.random::<f32>().powi(3)).collect();
        let m: Vec<bool> = (0..v.len()).map(|_| rng.random_bool(0.6)).collect();
        let mut sel: Vec<f32> = v
            .iter()
            .zip(&m)
            .filter(|(_, &k)| k)
            .map(|(x, _)| *x)
            .collect();
        sel.sort_by(f32::total_cmp);
        let n = sel.len();
        let expected = if n % 2 == 1 {
            sel[n / 2]
        } else {
            0.5 * (sel[n / 2 - 1] + sel[n / 2])
        };
        assert_eq!(masked_median(&v, &m), Some(expected));
    }

    /// Median by sorting the selected values (the reference).
    fn sorted_median(v: &[f32], m: &[bool]) -> Option<f32> {
        let mut sel: Vec<f32> = v
            .iter()
            .zip(m)
            .filter(|(x, &k)| k && **x >= 0.0)
            .map(|(x, _)| *x)
            .collect();
        sel.sort_by(f32::total_cmp);
        let n = sel.len();
        (n > 0).then(|| 0.5 * (sel[(n - 1) / 2] + sel[n / 2]))
    }

    #[test]
    fn median_middle_values_in_different_bins() {
        // Even count with a gap around the middle: the two middle values lie in bins 409 and
        // 614, with empty bins between them (the copy-and-select path over two bins).
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mut v: Vec<f32> = (0..20_000).map(|_| rng.random_range(0.0..0.4)).collect();
        v.extend((0..20_000).map(|_| rng.random_range(0.6..1.0)));
        let m = vec![true; v.len()];
        let expected = sorted_median(&v, &m);
        assert_eq!(masked_median(&v, &m), expected);
        assert!(expected.unwrap() > 0.45 && expected.unwrap() < 0.55);
    }

    #[test]
    fn median_with_heavy_ties_and_values_above_one() {
        // 60 % of the values tie at 0.05 (their bin holds more than a quarter: the radix
        // path), then values above 1 sharing the last bin, NaN and negatives left out.
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let mut v: Vec<f32> = (0..30_001)
            .map(|i| {
                if i % 5 < 3 {
                    0.05
                } else {
                    rng.random_range(0.0..3.0)
                }
            })
            .collect();
        v.push(f32::NAN);
        v.push(-1.0);
        let m: Vec<bool> = (0..v.len()).map(|i| i % 11 != 0).collect();
        assert_eq!(masked_median(&v, &m), sorted_median(&v, &m));
        assert_eq!(masked_median(&v, &m), Some(0.05));
        // Above 1 only: everything in the last bin.
        let high: Vec<f32> = (0..1001).map(|i| 1.0 + i as f32 * 0.01).collect();
        assert_eq!(masked_median(&high, &[true; 1001]), Some(6.0));
        // Every selected value in one of many occupied bins, odd and even counts.
        for n in [1usize, 2, 3, 10, 4097] {
            let v: Vec<f32> = (0..n).map(|_| rng.random::<f32>()).collect();
            let m = vec![true; n];
            assert_eq!(masked_median(&v, &m), sorted_median(&v, &m), "n = {n}");
        }
    }
}
