"""Scoring an instance prior against ground-truth instance masks (recall and mask IoU).

Used by the ``people_photo`` benchmark and the synthetic-sequence tests: predicted instances of a
class are matched one-to-one to ground-truth instances of that class greedily by mask IoU
(highest first, pairs below ``min_iou`` left unmatched); a frame's recall is matched / ground
truth, its mask IoU the mean over matched pairs. Detection recall matches boxes instead (box IoU
>= 0.5 against the ground-truth mask's box), separating missed detections from poor masks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from dags_slam.semantics.base import Instance, box_iou, mask_box, mask_iou


@dataclass
class FrameScore:
    ground_truth: int
    predicted: int
    matched: int
    ious: list[float]
    detected: int = 0
    """Ground-truth instances matched by box IoU >= 0.5 (detection recall, mask quality aside)."""

    @property
    def recall(self) -> Optional[float]:
        return self.matched / self.ground_truth if self.ground_truth else None

    @property
    def detection_recall(self) -> Optional[float]:
        return self.detected / self.ground_truth if self.ground_truth else None

    @property
    def mean_iou(self) -> Optional[float]:
        return float(np.mean(self.ious)) if self.ious else None


def _greedy(scores: list[tuple[float, int, int]]) -> list[tuple[int, int, float]]:
    scores.sort(reverse=True)
    used_p, used_t, pairs = set(), set(), []
    for iou, i, j in scores:
        if i in used_p or j in used_t:
            continue
        used_p.add(i)
        used_t.add(j)
        pairs.append((i, j, iou))
    return pairs


def match_boxes(predicted: list, truth: list, min_iou: float = 0.5) -> list[tuple[int, int, float]]:
    """One-to-one (pred index, truth index, IoU) pairs of boxes, greedy by IoU."""
    candidates = []
    for i, p in enumerate(predicted):
        for j, t in enumerate(truth):
            iou = box_iou(p, t)
            if iou >= min_iou:
                candidates.append((iou, i, j))
    return _greedy(candidates)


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
    return _greedy(candidates)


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
    preds = [p for p in predicted if p.class_id == class_id]
    pairs = match_instances([p.mask for p in preds], truth, min_iou)
    boxes = match_boxes([p.box for p in preds], [mask_box(t) for t in truth], 0.5)
    ious = [iou for _, _, iou in pairs]
    return FrameScore(len(truth), len(preds), len(pairs), ious, len(boxes))
