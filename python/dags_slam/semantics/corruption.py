"""Corrupted instance priors for robustness studies (paper §Robustness, corrupted priors).

The paper corrupts YOLO masks by (1) dilation/erosion, (2) random dropout and (3) temporal delay
at two strengths, Mild and Severe, without giving values; ours (proposed):

=========  ==============  ===========  ================
preset     dilation (px)   dropout      delay (frames)
=========  ==============  ===========  ================
mild       +5              0.10         1
severe     +15             0.30         3
=========  ==============  ===========  ================

Rules, applied in this order by :class:`CorruptedSegmenter` around any segmenter:

- **delay d**: frame t is given the instances of frame t - d (none while t < d). With the frame
  ``index`` and a ``frames`` source (anything indexable giving objects with ``rgb``, ``depth``,
  ``stem``, e.g. a dataset sequence), the inner segmenter is run on frame t - d itself; otherwise
  the result of the d-th previous call is returned (delay counted in calls, i.e. keyframes when
  the scheduler is the caller).
- **dropout p**: each instance is removed independently with probability p; one uniform draw per
  instance, in result order, from ``numpy.random.default_rng(seed)`` (one stream per wrapper).
- **dilation r** (r > 0) / **erosion** (r < 0): a pixel joins a mask when its Euclidean distance
  to the mask is at most r; a pixel leaves it when its distance to the background is at most |r|
  (the image border is not background). Boxes are recomputed from the new masks; a mask eroded
  away drops its instance.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np
from scipy import ndimage

from dags_slam.semantics.base import Instance, SegmentationResult, Segmenter, mask_box
from dags_slam.semantics.checks import check_int, check_number, check_seed


@dataclass(frozen=True)
class CorruptionConfig:
    """Corruption strengths: signed dilation px (negative erodes), dropout, delay, seed."""

    dilation_px: int = 0
    dropout: float = 0.0
    delay: int = 0
    seed: int = 0

    def __post_init__(self):
        check_int("dilation_px", self.dilation_px, -1000, 1000)
        check_number("dropout", self.dropout, 0.0, 1.0)
        check_int("delay", self.delay, 0)
        check_seed("seed", self.seed)

    @property
    def is_identity(self) -> bool:
        return self.dilation_px == 0 and self.dropout == 0.0 and self.delay == 0


PRESETS = {
    "none": CorruptionConfig(),
    "mild": CorruptionConfig(dilation_px=5, dropout=0.10, delay=1),
    "severe": CorruptionConfig(dilation_px=15, dropout=0.30, delay=3),
}


def preset(name: str, seed: int = 0) -> CorruptionConfig:
    """A named preset (``none``, ``mild``, ``severe``) with the given seed."""
    key = name.strip().lower()
    if key not in PRESETS:
        raise ValueError(f"unknown corruption preset {name!r} (known: {', '.join(PRESETS)})")
    return replace(PRESETS[key], seed=seed)


def morph_mask(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """Dilate (radius > 0) or erode (radius < 0) a bool mask by a Euclidean radius in pixels."""
    mask = np.asarray(mask, bool)
    if radius_px == 0 or not mask.any():
        return mask.copy()
    if radius_px > 0:
        if mask.all():
            return mask.copy()
        return ndimage.distance_transform_edt(~mask) <= radius_px
    if not (~mask).any():
        return mask.copy()
    return ndimage.distance_transform_edt(mask) > -radius_px


def dropout_keep(count: int, probability: float, rng: np.random.Generator) -> np.ndarray:
    """Which of ``count`` instances survive: one uniform draw each, kept when >= probability."""
    if count == 0:
        return np.zeros(0, bool)
    return rng.random(count) >= probability


class CorruptedSegmenter(Segmenter):
    """Wraps any segmenter and corrupts its output (see the module docstring for the rules)."""

    def __init__(self, inner: Segmenter, config: CorruptionConfig, frames=None):
        self.inner = inner
        self.config = config
        self.frames = frames
        self.rng = np.random.default_rng(config.seed)
        self.history: collections.deque = collections.deque(maxlen=config.delay + 1)
        self.name = f"{inner.name}+corrupted"

    def _delayed(self, rgb, depth, stem, index) -> SegmentationResult:
        h, w = rgb.shape[:2]
        d = self.config.delay
        if d == 0:
            return self.inner.segment(rgb, depth, stem=stem, index=index)
        if index is not None and self.frames is not None:
            if index - d < 0:
                return SegmentationResult([], h, w)
            frame = self.frames[index - d]
            try:
                return self.inner.segment(frame.rgb, frame.depth, stem=frame.stem,
                                          index=index - d)
            finally:
                # That frame was done with: reading it again must not keep it cached.
                release = getattr(frame, "release", None)
                if release is not None:
                    release()
        self.history.append(self.inner.segment(rgb, depth, stem=stem, index=index))
        if len(self.history) <= d:
            return SegmentationResult([], h, w)
        return self.history[0]

    def _segment(self, rgb, depth, *, stem, index) -> SegmentationResult:
        source = self._delayed(rgb, depth, stem, index)
        h, w = rgb.shape[:2]
        if (source.height, source.width) != (h, w):
            raise ValueError(
                f"delayed instances are {source.height}x{source.width}, the frame is {h}x{w}"
            )
        keep = dropout_keep(len(source.instances), self.config.dropout, self.rng)
        out = []
        for inst, kept in zip(source.instances, keep):
            if not kept:
                continue
            if self.config.dilation_px != 0:
                mask = morph_mask(inst.mask, self.config.dilation_px)
                if not mask.any():
                    continue
                inst = Instance(
                    mask, inst.class_id, inst.confidence, mask_box(mask), inst.instance_id
                )
            out.append(inst)
        return SegmentationResult(out, h, w, extra={"source": source.extra})


def corrupt(segmenter: Segmenter, config: Optional[CorruptionConfig], frames=None) -> Segmenter:
    """``segmenter`` wrapped with ``config`` (unchanged when None or the identity)."""
    if config is None or config.is_identity:
        return segmenter
    return CorruptedSegmenter(segmenter, config, frames)
