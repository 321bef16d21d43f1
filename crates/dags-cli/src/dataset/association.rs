//! Timestamp association of two streams, exactly as TUM's `associate.py` and
//! `dags_slam.datasets.association` compute it.
//!
//! [`associate`]: all pairs `(a, b)` with `|a − (b + offset)| < max_difference` (strict) are
//! candidates; they are taken greedily by increasing time difference, ties broken by the first
//! stamp and then the second (Python sorts the tuples `(diff, a, b)`), each stamp used at most
//! once; the pairs come out sorted by the first stream's stamp. Candidates are found with the
//! same sorted search as the Python code (window `[a − d, a + d]`, then the strict test), so the
//! same floating-point comparisons decide.
//!
//! [`nearest_within`]: for each query stamp the nearest reference stamp (the earlier one on a
//! tie), or none when it is `max_difference` or more away; not one-to-one (100 Hz ground truth
//! against 30 Hz frames).

use std::cmp::Ordering;

fn cmp(a: f64, b: f64) -> Ordering {
    // Stamps are finite; −0.0 and 0.0 compare equal, as numpy's sorts treat them.
    a.partial_cmp(&b).unwrap_or(Ordering::Equal)
}

/// Indices sorting `values` ascending, stable (numpy `argsort(kind="stable")`).
fn argsort(values: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&i, &j| cmp(values[i], values[j]));
    order
}

/// One-to-one greedy association with offset 0: index vectors `(i, j)` into `first` / `second`
/// with `|first[i] − second[j]| < max_difference`, sorted by `first[i]`.
pub fn associate(first: &[f64], second: &[f64], max_difference: f64) -> (Vec<usize>, Vec<usize>) {
    associate_with_offset(first, second, max_difference, 0.0)
}

/// [`associate`] comparing `first` with `second + offset`.
pub fn associate_with_offset(
    first: &[f64],
    second: &[f64],
    max_difference: f64,
    offset: f64,
) -> (Vec<usize>, Vec<usize>) {
    if first.is_empty() || second.is_empty() {
        return (Vec::new(), Vec::new());
    }
    let second: Vec<f64> = second.iter().map(|s| s + offset).collect();
    let order = argsort(&second);
    let sorted: Vec<f64> = order.iter().map(|&k| second[k]).collect();
    // Candidates in numpy's order: by first index, then by position in the sorted second stream.
    let mut candidates: Vec<(usize, usize, f64)> = Vec::new();
    for (i, &a) in first.iter().enumerate() {
        let lo = sorted.partition_point(|&s| s < a - max_difference);
        let hi = sorted.partition_point(|&s| s <= a + max_difference);
        for &j in &order[lo..hi.max(lo)] {
            let diff = (a - second[j]).abs();
            if diff < max_difference {
                candidates.push((i, j, diff));
            }
        }
    }
    // numpy lexsort((second, first, diff)): stable, by diff, then first stamp, then second stamp.
    candidates.sort_by(|x, y| {
        cmp(x.2, y.2)
            .then_with(|| cmp(first[x.0], first[y.0]))
            .then_with(|| cmp(second[x.1], second[y.1]))
    });
    let mut used_first = vec![false; first.len()];
    let mut used_second = vec![false; second.len()];
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for (i, j, _) in candidates {
        if !used_first[i] && !used_second[j] {
            used_first[i] = true;
            used_second[j] = true;
            pairs.push((i, j));
        }
    }
    pairs.sort_by(|x, y| cmp(first[x.0], first[y.0]));
    pairs.into_iter().unzip()
}

/// For each query stamp, the index of the nearest reference stamp, or `None` when the nearest
/// is `max_difference` or more away (an exact tie picks the smaller reference stamp).
pub fn nearest_within(query: &[f64], reference: &[f64], max_difference: f64) -> Vec<Option<usize>> {
    if reference.is_empty() {
        return vec![None; query.len()];
    }
    let order = argsort(reference);
    let sorted: Vec<f64> = order.iter().map(|&k| reference[k]).collect();
    let last = sorted.len() - 1;
    query
        .iter()
        .map(|&q| {
            let right = sorted.partition_point(|&s| s < q).min(last);
            let left = right.saturating_sub(1);
            let pick = if (sorted[left] - q).abs() <= (sorted[right] - q).abs() {
                left
            } else {
                right
            };
            let index = order[pick];
            ((reference[index] - q).abs() < max_difference).then_some(index)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_differences_prefer_the_smaller_second_stamp() {
        // 0.0078125 = 2^-7: every difference below is exact, so the ties are real ties.
        let first = [10.0];
        let second = [10.0078125, 9.9921875];
        assert_eq!(associate(&first, &second, 0.02), (vec![0], vec![1]));
        let second = [9.9921875, 10.0078125];
        assert_eq!(associate(&first, &second, 0.02), (vec![0], vec![0]));
    }

    #[test]
    fn equal_differences_prefer_the_smaller_first_stamp() {
        let first = [10.0078125, 9.9921875];
        let second = [10.0];
        assert_eq!(associate(&first, &second, 0.02), (vec![1], vec![0]));
    }

    #[test]
    fn greedy_by_difference_not_by_time() {
        // a0 = 1.0 is closest to b0 = 1.0078125 only at 2^-7; a1 = 1.0078125 matches it exactly,
        // so a1 takes b0 first and a0 falls back to b1 = 0.9921875.
        let first = [1.0, 1.0078125];
        let second = [1.0078125, 0.9921875];
        assert_eq!(associate(&first, &second, 0.02), (vec![0, 1], vec![1, 0]));
    }

    #[test]
    fn strict_limit_and_sorted_output() {
        let first = [3.0, 1.0, 2.0];
        let second = [2.015625, 1.0, 3.03125];
        // |2 − 2.015625| < 0.02 pairs; |3 − 3.03125| = 0.03125 is out; a difference of exactly
        // the limit is out too.
        assert_eq!(associate(&first, &second, 0.02), (vec![1, 2], vec![1, 0]));
        assert_eq!(associate(&[1.0], &[1.015625], 0.015625), (vec![], vec![]));
        assert_eq!(associate(&[], &[1.0], 0.02), (vec![], vec![]));
        assert_eq!(
            associate_with_offset(&[1.0], &[0.5], 0.02, 0.5),
            (vec![0], vec![0])
        );
    }

    #[test]
    fn nearest_within_ties_and_limits() {
        let reference = [2.0, 1.0, 3.0];
        let query = [1.5, 2.25, 0.0, 3.5, 2.0];
        assert_eq!(
            nearest_within(&query, &reference, 0.75),
            vec![Some(1), Some(0), None, Some(2), Some(0)]
        );
        assert_eq!(nearest_within(&[1.0], &[], 0.1), vec![None]);
        assert_eq!(nearest_within(&[1.5], &[1.0, 2.0], 0.5), vec![None]);
    }
}
