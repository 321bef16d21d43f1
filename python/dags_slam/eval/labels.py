"""Label flip ratio between adjacent keyframes (SPEC, Motion probability table: flip ratio).

The share of Gaussians visible in both keyframes whose dynamic/static label differs. Arrays are
indexed by Gaussian id; when the map grew between the keyframes the shorter arrays are padded
with "not visible" (new Gaussians cannot flip).
"""

from __future__ import annotations

from typing import Sequence, Tuple

import numpy as np


def _pad(array: np.ndarray, size: int) -> np.ndarray:
    out = np.zeros(size, dtype=bool)
    out[: array.size] = array
    return out


def flip_ratio(
    labels_a: np.ndarray, visible_a: np.ndarray, labels_b: np.ndarray, visible_b: np.ndarray
) -> Tuple[float, int]:
    """``(ratio, visible_in_both)``; the ratio is NaN when no Gaussian is visible in both."""
    arrays = [np.asarray(x, dtype=bool).ravel() for x in (labels_a, visible_a, labels_b, visible_b)]
    if arrays[0].size != arrays[1].size or arrays[2].size != arrays[3].size:
        raise ValueError("labels and visibility of a keyframe must have the same length")
    size = max(a.size for a in arrays)
    la, va, lb, vb = (_pad(a, size) for a in arrays)
    both = va & vb
    count = int(both.sum())
    if count == 0:
        return float("nan"), 0
    return float((la[both] != lb[both]).sum() / count), count


def mean_flip_ratio(
    labels: Sequence[np.ndarray], visible: Sequence[np.ndarray]
) -> Tuple[float, int]:
    """Mean flip ratio over consecutive keyframe pairs (pairs with no common Gaussian skipped)
    and the number of pairs used."""
    if len(labels) != len(visible):
        raise ValueError("one visibility array per keyframe is needed")
    ratios = []
    for k in range(1, len(labels)):
        ratio, count = flip_ratio(labels[k - 1], visible[k - 1], labels[k], visible[k])
        if count:
            ratios.append(ratio)
    if not ratios:
        return float("nan"), 0
    return float(np.mean(ratios)), len(ratios)
