"""The instance-prior interface: a frame in, instances out (paper §A, "instance prior").

A :class:`Segmenter` turns an RGB frame (and optionally its depth) into a
:class:`SegmentationResult`: a list of :class:`Instance` (boolean mask at frame resolution, COCO
class id or -1, confidence, box) and the wall time of the call. Every backend (YOLO-seg model,
detector with depth-refined boxes, mask folder, ground truth) and every corruption wrapper
implements it, so the scheduler's segmentation requests are served the same way whatever the
source of the prior.

Box convention (ultralytics'): ``(x1, y1, x2, y2)`` floats in original-image pixels where pixel
column ``u`` covers ``[u, u + 1)``; a mask pixel ``(u, v)`` lies in the box when
``x1 <= u < x2`` and ``y1 <= v < y2``. A box derived from a mask is therefore
``(u_min, v_min, u_max + 1, v_max + 1)``.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass
class Instance:
    """One detected object: mask (H, W) bool, COCO class id (-1: unclassed), confidence, box."""

    mask: np.ndarray
    class_id: int
    confidence: float
    box: tuple[float, float, float, float]
    instance_id: int = -1
    """Identity when the source has one (mask files, ground truth); -1 for model detections."""

    @property
    def area(self) -> int:
        return int(np.count_nonzero(self.mask))


@dataclass
class SegmentationResult:
    """Instances of one frame, the frame size and the wall time of the call in milliseconds."""

    instances: list[Instance]
    height: int
    width: int
    elapsed_ms: float = 0.0
    extra: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.instances)

    def __iter__(self):
        return iter(self.instances)

    def id_map(self, ids: Optional[list[int]] = None) -> np.ndarray:
        """uint16 (H, W) image: ``ids[k]`` (default ``k + 1``) where instance k's mask is set.

        Where masks overlap, the more confident instance wins (painted last).
        """
        out = np.zeros((self.height, self.width), np.uint16)
        labels = ids if ids is not None else list(range(1, len(self.instances) + 1))
        if len(labels) != len(self.instances):
            raise ValueError("id_map: one id per instance is needed")
        order = sorted(range(len(self.instances)), key=lambda k: self.instances[k].confidence)
        for k in order:
            out[self.instances[k].mask] = labels[k]
        return out

    def to_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Dense form for the engine: (H, W) uint16 map of instance index + 1 (0 = none),
        (K,) int32 class ids and (K,) float32 confidences, indexed by that map minus one."""
        classes = np.array([i.class_id for i in self.instances], np.int32)
        scores = np.array([i.confidence for i in self.instances], np.float32)
        return self.id_map(), classes, scores

    def union_mask(self) -> np.ndarray:
        """(H, W) bool: pixels covered by any instance."""
        out = np.zeros((self.height, self.width), bool)
        for inst in self.instances:
            out |= inst.mask
        return out


class Segmenter(abc.ABC):
    """Frame in, instances out. Subclasses implement :meth:`_segment`; :meth:`segment` times it.

    ``stem`` (the frame's rgb file name without extension) and ``index`` (its position in the
    sequence) identify the frame for providers that read stored masks and for the delay
    corruption; model backends ignore them.
    """

    name: str = "segmenter"

    def segment(
        self,
        rgb: np.ndarray,
        depth: Optional[np.ndarray] = None,
        *,
        stem: Optional[str] = None,
        index: Optional[int] = None,
    ) -> SegmentationResult:
        rgb = check_rgb(rgb)
        if depth is not None:
            depth = check_depth(depth, rgb.shape[:2])
        start = time.perf_counter()
        result = self._segment(rgb, depth, stem=stem, index=index)
        result.elapsed_ms = (time.perf_counter() - start) * 1000.0
        return result

    def segment_frame(self, frame, index: Optional[int] = None) -> SegmentationResult:
        """Segment a :class:`dags_slam.datasets.Frame` (uses its rgb, depth and stem)."""
        return self.segment(frame.rgb, frame.depth, stem=frame.stem, index=index)

    @abc.abstractmethod
    def _segment(
        self,
        rgb: np.ndarray,
        depth: Optional[np.ndarray],
        *,
        stem: Optional[str],
        index: Optional[int],
    ) -> SegmentationResult:
        """Backend work; ``rgb`` and ``depth`` are already validated."""


def check_rgb(rgb: np.ndarray) -> np.ndarray:
    """Validate an (H, W, 3) uint8 RGB frame; ``ValueError`` naming what is wrong."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be uint8, got {rgb.dtype}")
    if rgb.shape[0] == 0 or rgb.shape[1] == 0:
        raise ValueError(f"rgb frame is empty: shape {rgb.shape}")
    return rgb


def check_depth(depth: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Validate an (H, W) depth map in metres matching the frame; NaN/inf/negative -> missing."""
    depth = np.asarray(depth)
    if depth.shape != tuple(shape):
        raise ValueError(f"depth shape {depth.shape} does not match the rgb frame {tuple(shape)}")
    depth = depth.astype(np.float32, copy=False)
    bad = ~np.isfinite(depth) | (depth < 0)
    if bad.any():
        depth = np.where(bad, 0.0, depth).astype(np.float32)
    return depth


def mask_box(mask: np.ndarray) -> tuple[float, float, float, float]:
    """Tight box ``(u_min, v_min, u_max + 1, v_max + 1)`` of a non-empty mask; zeros if empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return (0.0, 0.0, 0.0, 0.0)
    return (float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))


def box_iou(a, b) -> float:
    """Intersection over union of two ``(x1, y1, x2, y2)`` boxes."""
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (0 when both are empty)."""
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 0.0


def box_crop_mask(shape: tuple[int, int], box) -> np.ndarray:
    """(H, W) bool: pixels ``(u, v)`` with ``x1 <= u < x2`` and ``y1 <= v < y2``."""
    h, w = shape
    cols = np.arange(w, dtype=np.float64)
    rows = np.arange(h, dtype=np.float64)
    in_x = (cols >= box[0]) & (cols < box[2])
    in_y = (rows >= box[1]) & (rows < box[3])
    return in_y[:, None] & in_x[None, :]
