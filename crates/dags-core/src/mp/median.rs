//! Exact median of the non-negative values of a masked array, in linear time and in parallel
//! (for τ = max(median M, 0.5) and Ū = median Ũ over the visible Gaussians).
//!
//! Non-negative IEEE floats order like their bit patterns, so the k-th smallest value is found by
//! a three-round radix select on the 32-bit keys (11 + 11 + 10 bits), each round one parallel
//! histogram pass. Sorting or `select_nth_unstable` would need a copy of up to a million values
//! per keyframe; this needs none and is unaffected by ties. Written here because no maintained
//! crate offers a parallel masked selection.

use rayon::prelude::*;

const CHUNK: usize = 1 << 16;
const ROUNDS: [(u32, u32); 3] = [(21, 11), (10, 11), (0, 10)];

/// Median (mean of the two middle values for an even count) of `values[i]` over `mask[i]`;
/// values must be non-negative (NaN is treated as absent). `None` when the mask selects nothing.
pub fn masked_median(values: &[f32], mask: &[bool]) -> Option<f32> {
    let n: usize = values
        .par_chunks(CHUNK)
        .zip(mask.par_chunks(CHUNK))
        .map(|(v, m)| v.iter().zip(m).filter(|(x, &k)| k && **x >= 0.0).count())
        .sum();
    masked_median_of_count(values, mask, n)
}

/// [`masked_median`] when the number `n` of selected non-negative values is already known.
pub fn masked_median_of_count(values: &[f32], mask: &[bool], n: usize) -> Option<f32> {
    if n == 0 {
        return None;
    }
    let [lo, hi] = kth_smallest_pair(values, mask, [(n - 1) / 2, n / 2]);
    Some(0.5 * (lo + hi))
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
                        let key = x.to_bits();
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
}
