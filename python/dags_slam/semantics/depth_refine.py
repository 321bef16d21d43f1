"""Depth-refined box masks: the object's depth cluster inside a detector's box.

A detect-only model gives boxes; a box mask would label the wall and furniture behind a person as
the person. With RGB-D input the object is the depth cluster inside the box that fits the box:

1. candidate reference depths: the median valid depth of the box's central window
   (``centre_fraction`` of its width and height), then the mean depths of the nearest peaks of
   a 5 cm histogram of the box's valid depths holding at least ``min_peak_fraction`` of them;
2. per candidate, the depth range grows from it over a 2 cm histogram, both ways, while bins are
   populated (a run of empty bins wider than ``gap_m`` ends it), at most ``max_extent_m`` either
   side (a person is well under a metre deep; the cap stops the range running along a floor or
   a wall that touches the object in depth); in-range pixels, with missing-depth holes bridged
   by a ``close_px`` closing and specks dropped, form the candidate mask;
3. each candidate scores (IoU of the mask's tight box with the detection box) minus (share of
   the valid depths in a band just outside the box that fall in its range): the object fills
   its box and stops at it, an occluder in front fills only part of it, the wall behind spills
   past it. The nearest candidate scoring at least ``accept_score`` wins (a shelf seen around a
   person also spans the box, but lies behind the person); failing that, the best score.

``method="centre"`` keeps only the central-window candidate and the components touching that
window (the first version; people_photo mask recall 0.62 against 0.83 for ``"fit"``).
Pixels already claimed by a more confident instance are left out. Written here because no
library offers "segment the object a box points at from depth"; the pieces (histograms,
closing, connected components) are numpy and OpenCV. Without usable depth (no depth, or under
``min_valid`` of the box valid) the box itself is the mask.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from dags_slam.semantics.base import box_iou, mask_box


@dataclass(frozen=True)
class DepthRefineConfig:
    method: str = "fit"
    centre_fraction: float = 0.4
    bin_m: float = 0.02
    gap_m: float = 0.10
    max_extent_m: float = 0.4
    min_bin_fraction: float = 0.005
    close_px: int = 5
    min_valid: float = 0.1
    peak_bin_m: float = 0.05
    min_peak_fraction: float = 0.05
    max_candidates: int = 5
    ring_fraction: float = 0.08
    min_component_fraction: float = 0.02
    accept_score: float = 0.5


def refine_box_mask(
    depth: np.ndarray,
    box,
    config: Optional[DepthRefineConfig] = None,
    claimed: Optional[np.ndarray] = None,
) -> tuple[np.ndarray, bool]:
    """(H, W) bool mask of the object's depth cluster in ``box``; and whether depth was used.

    ``box`` is ``(x1, y1, x2, y2)`` in pixels (pixel u inside when x1 <= u < x2). ``claimed``
    marks pixels already given to other (more confident) instances; they are left out.
    """
    config = config or DepthRefineConfig()
    if config.method not in ("fit", "centre"):
        raise ValueError(
            f"depth refinement method must be 'fit' or 'centre', got {config.method!r}"
        )
    h, w = depth.shape
    u0, v0 = max(0, int(np.ceil(box[0]))), max(0, int(np.ceil(box[1])))
    u1, v1 = min(w, int(np.ceil(box[2]))), min(h, int(np.ceil(box[3])))
    mask = np.zeros((h, w), bool)
    if u1 <= u0 or v1 <= v0:
        return mask, False
    crop = depth[v0:v1, u0:u1]
    valid = crop > 0
    if claimed is not None:
        valid &= ~claimed[v0:v1, u0:u1]
    if valid.mean() < config.min_valid:
        mask[v0:v1, u0:u1] = True
        if claimed is not None:
            mask &= ~claimed
        return mask, False
    bh, bw = crop.shape
    cw = max(1, int(round(bw * config.centre_fraction)))
    ch = max(1, int(round(bh * config.centre_fraction)))
    cu, cv = (bw - cw) // 2, (bh - ch) // 2
    centre = np.zeros_like(valid)
    centre[cv : cv + ch, cu : cu + cw] = True
    centre_depths = crop[centre & valid]
    values = crop[valid]
    centre_ref = float(np.median(centre_depths if centre_depths.size else values))
    if config.method == "centre":
        low, high = _grow_range(values, centre_ref, config)
        inside = _close(valid & (crop >= low) & (crop <= high), valid, config)
        mask[v0:v1, u0:u1] = _components_touching(inside, centre)
        return mask, True
    ring = _ring(depth, (u0, v0, u1, v1), config.ring_fraction)
    scored = []  # (reference depth, score, mask)
    seen = set()
    for d_ref in sorted(_candidate_depths(values, centre_ref, config)):
        low, high = _grow_range(values, d_ref, config)
        if (low, high) in seen:
            continue
        seen.add((low, high))
        inside = _close(valid & (crop >= low) & (crop <= high), valid, config)
        inside = _drop_specks(inside, config.min_component_fraction * bh * bw)
        if not inside.any():
            continue
        fit = box_iou(mask_box(inside), (0, 0, bw, bh))
        spill = float(np.mean((ring >= low) & (ring <= high))) if ring.size else 0.0
        scored.append((d_ref, fit - spill, inside))
    if not scored:
        return mask, True
    # nearest acceptable cluster: what is seen around an object lies behind it
    accepted = [c for c in scored if c[1] >= config.accept_score]
    chosen = accepted[0] if accepted else max(scored, key=lambda c: c[1])
    mask[v0:v1, u0:u1] = chosen[2]
    return mask, True


def _candidate_depths(values: np.ndarray, centre_ref: float, config: DepthRefineConfig):
    """The centre median first, then the nearest histogram peaks holding enough of the box."""
    lo, hi = float(values.min()), float(values.max())
    bins = max(1, int(np.ceil((hi - lo) / config.peak_bin_m)) + 1)
    counts, edges = np.histogram(values, bins=bins, range=(lo, lo + bins * config.peak_bin_m))
    padded = np.concatenate([[0], counts, [0]])
    peaks = [
        k
        for k in range(len(counts))
        if padded[k + 1] >= padded[k]
        and padded[k + 1] > padded[k + 2]
        and counts[k] >= config.min_peak_fraction * values.size
    ]
    out = [centre_ref]
    for k in peaks[: config.max_candidates]:  # nearest first
        in_bin = values[(values >= edges[k]) & (values < edges[k + 1])]
        out.append(float(in_bin.mean()) if in_bin.size else float(edges[k] + edges[k + 1]) / 2)
    return out


def _ring(depth: np.ndarray, box, fraction: float) -> np.ndarray:
    """Valid depths in a band just outside the box (an object's cluster should not spill there)."""
    h, w = depth.shape
    u0, v0, u1, v1 = box
    mu = max(2, int(round((u1 - u0) * fraction)))
    mv = max(2, int(round((v1 - v0) * fraction)))
    U0, V0, U1, V1 = max(0, u0 - mu), max(0, v0 - mv), min(w, u1 + mu), min(h, v1 + mv)
    outer = depth[V0:V1, U0:U1]
    band = np.ones(outer.shape, bool)
    band[v0 - V0 : v1 - V0, u0 - U0 : u1 - U0] = False
    values = outer[band]
    return values[values > 0]


def _close(inside: np.ndarray, valid: np.ndarray, config: DepthRefineConfig) -> np.ndarray:
    if config.close_px <= 1:
        return inside
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (config.close_px, config.close_px))
    closed = cv2.morphologyEx(inside.astype(np.uint8), cv2.MORPH_CLOSE, kernel) > 0
    return inside | (closed & ~valid)  # closing only fills pixels without depth


def _components_touching(inside: np.ndarray, centre: np.ndarray) -> np.ndarray:
    count, labels = cv2.connectedComponents(inside.astype(np.uint8), connectivity=8)
    touching = np.unique(labels[centre & inside])
    touching = touching[touching > 0]
    if touching.size == 0 and count > 1:
        sizes = np.bincount(labels.ravel())[1:]
        touching = np.array([1 + int(np.argmax(sizes))])
    return np.isin(labels, touching)


def _drop_specks(inside: np.ndarray, min_size: float) -> np.ndarray:
    count, labels, stats, _ = cv2.connectedComponentsWithStats(inside.astype(np.uint8), 8)
    keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= max(1.0, min_size)) + 1
    return np.isin(labels, keep)


def _grow_range(values: np.ndarray, d_ref: float, config: DepthRefineConfig) -> tuple[float, float]:
    bins = int(np.ceil(2 * config.max_extent_m / config.bin_m))
    lo_edge = d_ref - bins * config.bin_m / 2
    counts, edges = np.histogram(values, bins=bins, range=(lo_edge, lo_edge + bins * config.bin_m))
    populated = counts >= max(1.0, config.min_bin_fraction * values.size)
    start = int(np.clip(np.searchsorted(edges, d_ref, side="right") - 1, 0, len(counts) - 1))
    max_gap = max(1, int(round(config.gap_m / config.bin_m)))

    def walk(step: int) -> int:
        last, empty, k = start, 0, start
        while 0 <= k + step < len(counts):
            k += step
            if populated[k]:
                last, empty = k, 0
            else:
                empty += 1
                if empty > max_gap:
                    break
        return last

    return float(edges[walk(-1)]), float(edges[walk(+1) + 1])
