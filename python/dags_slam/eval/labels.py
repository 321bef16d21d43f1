"""Dynamic/static labels of Gaussians: the flip ratio between adjacent keyframes (SPEC, Motion
probability table) and the label accuracy against ground-truth moving pixels.

* :func:`flip_ratio`: the share of Gaussians visible in both keyframes whose dynamic/static
  label differs. Arrays are indexed by Gaussian id; when the map grew between the keyframes the
  shorter arrays are padded with "not visible" (new Gaussians cannot flip).
* :func:`keyframe_label_counts` / :class:`LabelCounts`: at a keyframe, the Gaussians on the
  visible surface (mean within 5 cm of the noise-free depth at its pixel) scored against the
  generator's ``dynamic/`` mask: accuracy, the recall of each state and their mean.
"""

from __future__ import annotations

from dataclasses import dataclass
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


# ---------------------------------------------------------------------------------------------
# Label accuracy against the generator's moving-pixel masks (paper, temporal-MP and fusion
# ablations: "label accuracy"; docs/mp.md's scenario measure, here on real runs).
# ---------------------------------------------------------------------------------------------

#: A Gaussian is "on" a pixel's surface when its camera depth is within this of the noise-free
#: depth there (the 5 cm of benches/static_people.py).
SURFACE_TOLERANCE_M = 0.05


@dataclass
class LabelCounts:
    """Gaussians on the visible surface of keyframes, by ground-truth state and label."""

    dynamic_total: int = 0  #: on a ``dynamic/`` pixel
    dynamic_labelled_dynamic: int = 0  #: ... with M > tau
    static_total: int = 0  #: on a static pixel
    static_labelled_static: int = 0  #: ... with M <= tau
    keyframes: int = 0  #: keyframes scored

    def add(self, other: LabelCounts) -> None:
        for name in ("dynamic_total", "dynamic_labelled_dynamic", "static_total",
                     "static_labelled_static", "keyframes"):
            setattr(self, name, getattr(self, name) + getattr(other, name))

    @property
    def accuracy(self) -> float:
        """Share of scored Gaussians whose label equals their ground-truth state (NaN if none)."""
        total = self.dynamic_total + self.static_total
        correct = self.dynamic_labelled_dynamic + self.static_labelled_static
        return correct / total if total else float("nan")

    @property
    def dynamic_recall(self) -> float:
        """Share of the Gaussians on moving pixels labelled dynamic (NaN if none)."""
        return (self.dynamic_labelled_dynamic / self.dynamic_total if self.dynamic_total
                else float("nan"))

    @property
    def static_recall(self) -> float:
        """Share of the Gaussians on static pixels labelled static (NaN if none)."""
        return (self.static_labelled_static / self.static_total if self.static_total
                else float("nan"))

    @property
    def balanced_accuracy(self) -> float:
        """Mean of the two recalls: the moving share of a scene (often < 15 %) does not let
        "everything static" score high."""
        return 0.5 * (self.dynamic_recall + self.static_recall)


def keyframe_label_counts(means: np.ndarray, motion_prob: np.ndarray, tau: float,
                          camera_from_world: np.ndarray, fx: float, fy: float, cx: float,
                          cy: float, moving: np.ndarray, depth_clean: np.ndarray,
                          tolerance_m: float = SURFACE_TOLERANCE_M) -> LabelCounts:
    """One keyframe: every Gaussian whose mean projects (nearest pixel) inside the image in
    front of the camera, within ``tolerance_m`` of the noise-free depth there (so it lies on
    the visible surface), is scored against ``moving`` (True = a moving actor's pixel): dynamic
    when M > tau. ``means`` are in the estimated world that ``camera_from_world`` maps from."""
    means = np.asarray(means, np.float64).reshape(-1, 3)
    motion_prob = np.asarray(motion_prob, np.float64).ravel()
    if motion_prob.size != len(means):
        raise ValueError(f"{len(means)} means but {motion_prob.size} motion probabilities")
    moving = np.asarray(moving, bool)
    depth_clean = np.asarray(depth_clean, np.float64)
    if moving.shape != depth_clean.shape:
        raise ValueError(f"moving mask {moving.shape} and depth {depth_clean.shape} differ")
    pose = np.asarray(camera_from_world, np.float64)
    pc = means @ pose[:3, :3].T + pose[:3, 3]
    z = pc[:, 2]
    front = z > 1e-3
    safe = np.where(front, z, 1.0)
    u = np.round(fx * pc[:, 0] / safe + cx)
    v = np.round(fy * pc[:, 1] / safe + cy)
    height, width = moving.shape
    inside = front & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    idx = np.nonzero(inside)[0]
    ui, vi = u[idx].astype(np.int64), v[idx].astype(np.int64)
    surface = depth_clean[vi, ui]
    on = (surface > 0) & (np.abs(surface - z[idx]) < tolerance_m)
    idx, ui, vi = idx[on], ui[on], vi[on]
    on_mover = moving[vi, ui]
    dynamic = motion_prob[idx] > tau
    return LabelCounts(
        dynamic_total=int(on_mover.sum()),
        dynamic_labelled_dynamic=int((dynamic & on_mover).sum()),
        static_total=int((~on_mover).sum()),
        static_labelled_static=int((~dynamic & ~on_mover).sum()),
        keyframes=1,
    )
