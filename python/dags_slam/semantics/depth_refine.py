"""Depth-refined box masks: the foreground depth cluster inside a detector's box.

A detect-only model gives boxes; a box mask would label the wall and furniture behind a person as
the person. With RGB-D input the object is the depth cluster the box is centred on:

1. reference depth ``d_ref`` = median valid depth of the box's central window
   (``centre_fraction`` of its width and height);
2. the depth range grows from ``d_ref`` over a 2 cm histogram of the box's valid depths, both
   ways, while bins are populated (a run of empty bins wider than ``gap`` ends it), at most
   ``max_extent`` metres on either side (a person is well under a metre deep; the cap stops the
   range from running along a floor or a wall that touches the object in depth);
3. pixels in range form the mask; a morphological closing bridges small holes (missing depth,
   thin gaps), and only connected components that touch the central window are kept.

Written here because no library offers "segment the object a box points at from depth"; the
pieces (histogram, closing, connected components) are numpy and OpenCV.
Without usable depth (no depth or under ``min_valid`` of the box valid) the box itself is the mask.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np


@dataclass(frozen=True)
class DepthRefineConfig:
    centre_fraction: float = 0.4
    bin_m: float = 0.02
    gap_m: float = 0.10
    max_extent_m: float = 0.4
    min_bin_fraction: float = 0.002
    close_px: int = 5
    min_valid: float = 0.1


def refine_box_mask(
    depth: np.ndarray, box, config: Optional[DepthRefineConfig] = None
) -> tuple[np.ndarray, bool]:
    """(H, W) bool mask of the foreground depth cluster in ``box``; and whether depth was used.

    ``box`` is ``(x1, y1, x2, y2)`` in pixels (pixel u inside when x1 <= u < x2).
    """
    config = config or DepthRefineConfig()
    h, w = depth.shape
    u0, v0 = max(0, int(np.ceil(box[0]))), max(0, int(np.ceil(box[1])))
    u1, v1 = min(w, int(np.ceil(box[2]))), min(h, int(np.ceil(box[3])))
    mask = np.zeros((h, w), bool)
    if u1 <= u0 or v1 <= v0:
        return mask, False
    crop = depth[v0:v1, u0:u1]
    valid = crop > 0
    if valid.mean() < config.min_valid:
        mask[v0:v1, u0:u1] = True
        return mask, False
    bh, bw = crop.shape
    cw = max(1, int(round(bw * config.centre_fraction)))
    ch = max(1, int(round(bh * config.centre_fraction)))
    cu, cv = (bw - cw) // 2, (bh - ch) // 2
    centre = np.zeros_like(valid)
    centre[cv : cv + ch, cu : cu + cw] = True
    centre_depths = crop[centre & valid]
    values = crop[valid]
    d_ref = float(np.median(centre_depths if centre_depths.size else values))
    low, high = _grow_range(values, d_ref, config)
    inside = valid & (crop >= low) & (crop <= high)
    if config.close_px > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (config.close_px, config.close_px))
        closed = cv2.morphologyEx(inside.astype(np.uint8), cv2.MORPH_CLOSE, kernel) > 0
        # closing may only fill pixels that are not clearly of another depth
        inside = inside | (closed & ~valid)
    count, labels = cv2.connectedComponents(inside.astype(np.uint8), connectivity=8)
    touching = np.unique(labels[centre & inside])
    touching = touching[touching > 0]
    if touching.size == 0 and count > 1:
        sizes = np.bincount(labels.ravel())[1:]
        touching = np.array([1 + int(np.argmax(sizes))])
    mask[v0:v1, u0:u1] = np.isin(labels, touching)
    return mask, True


def _grow_range(values: np.ndarray, d_ref: float, config: DepthRefineConfig) -> tuple[float, float]:
    lo_edge = d_ref - config.max_extent_m
    edges = np.arange(lo_edge, d_ref + config.max_extent_m + config.bin_m, config.bin_m)
    counts, edges = np.histogram(values, bins=edges)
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
