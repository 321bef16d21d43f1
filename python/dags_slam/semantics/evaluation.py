"""Scoring an instance prior against ground-truth instance masks (recall and mask IoU).

Used by the ``people_photo`` benchmark and the synthetic-sequence tests: predicted instances of a
class are matched one-to-one to ground-truth instances of that class greedily by mask IoU
(highest first, pairs below ``min_iou`` left unmatched); a frame's recall is matched / ground
truth, its mask IoU the mean over matched pairs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from dags_slam.semantics.base import Instance, mask_iou


@dataclass
class FrameScore:
    ground_truth: int
    predicted: int
    matched: int
    ious: list[float]

    @property
    def recall(self) -> Optional[float]:
        return self.matched / self.ground_truth if self.ground_truth else None

    @property
    def mean_iou(self) -> Optional[float]:
        return float(np.mean(self.ious)) if self.ious else None


def match_instances(
    predicted: list[np.ndarray], truth: list[np.ndarray], min_iou: float = 0.5
) -> list[tuple[int, int, float]]:
    """One-to-one (pred index, truth index, IoU) pairs, greedy by IoU, each >= ``min_iou``."""
    candidates = []
    for i, p in enumerate(predicted):
        for j, t in enumerate(truth):
            iou = mask_iou(p, t)
            if iou >= min_iou:
                candidates.append((iou, i, j))
    candidates.sort(reverse=True)
    used_p, used_t, pairs = set(), set(), []
    for iou, i, j in candidates:
        if i in used_p or j in used_t:
            continue
        used_p.add(i)
        used_t.add(j)
        pairs.append((i, j, iou))
    return pairs


def score_frame(
    predicted: list[Instance],
    truth_ids: np.ndarray,
    truth_classes: dict[int, int],
    class_id: int = 0,
    min_area: int = 0,
    min_iou: float = 0.5,
) -> FrameScore:
    """Recall and mask IoU of ``predicted`` instances of ``class_id`` against an id image.

    Ground-truth instances smaller than ``min_area`` pixels (barely visible) are not counted.
    """
    truth = []
    for ident in np.unique(truth_ids):
        if ident == 0 or truth_classes.get(int(ident), -1) != class_id:
            continue
        mask = truth_ids == ident
        if mask.sum() >= max(1, min_area):
            truth.append(mask)
    preds = [p.mask for p in predicted if p.class_id == class_id]
    pairs = match_instances(preds, truth, min_iou)
    return FrameScore(len(truth), len(preds), len(pairs), [iou for _, _, iou in pairs])
