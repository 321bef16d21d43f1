//! Evaluation metrics of the MP labels (SPEC, Motion probability: flip ratio; Evaluation:
//! scheduling). The engine reports the flip ratio of each update itself; these functions
//! compute it (and label accuracy) from stored labels, e.g. for a ground-truth comparison.

/// Share of Gaussians visible in both keyframes whose label differs; `None` when none is.
pub fn flip_ratio(
    labels_a: &[bool],
    visible_a: &[bool],
    labels_b: &[bool],
    visible_b: &[bool],
) -> Option<f32> {
    let (mut both, mut flips) = (0usize, 0usize);
    for i in 0..labels_a
        .len()
        .min(labels_b.len())
        .min(visible_a.len())
        .min(visible_b.len())
    {
        if visible_a[i] && visible_b[i] {
            both += 1;
            flips += usize::from(labels_a[i] != labels_b[i]);
        }
    }
    (both > 0).then(|| flips as f32 / both as f32)
}

/// Share of visible Gaussians whose dynamic label equals the ground-truth moving state.
pub fn label_accuracy(labels: &[bool], truth: &[bool], visible: &[bool]) -> Option<f32> {
    let (mut n, mut ok) = (0usize, 0usize);
    for i in 0..labels.len().min(truth.len()).min(visible.len()) {
        if visible[i] {
            n += 1;
            ok += usize::from(labels[i] == truth[i]);
        }
    }
    (n > 0).then(|| ok as f32 / n as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flip_ratio_hand_values() {
        // Visible in both: 0, 1, 3; flipped: 1 → 1/3.
        let r = flip_ratio(
            &[true, false, true, false],
            &[true, true, true, true],
            &[true, true, false, false],
            &[true, true, false, true],
        );
        assert_eq!(r, Some(1.0 / 3.0));
        assert_eq!(flip_ratio(&[true], &[false], &[true], &[true]), None);
    }

    #[test]
    fn label_accuracy_hand_values() {
        let a = label_accuracy(
            &[true, false, true],
            &[true, true, true],
            &[true, true, false],
        );
        assert_eq!(a, Some(0.5));
        assert_eq!(label_accuracy(&[], &[], &[]), None);
    }
}
