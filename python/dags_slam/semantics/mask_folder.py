"""Stored instance masks in SPEC's format: reading (``--masks DIR``, ``--gt-masks``) and writing.

Format (SPEC, File formats): ``<dir>/<rgb stem>.png`` uint16 instance id per pixel (0 =
background); ``<dir>/classes.json`` maps instance id -> COCO class id, -1 for movers no COCO class
names; optional ``<dir>/scores.json`` maps instance id -> confidence (1.0 when absent).

:class:`MaskFolderSegmenter` serves a folder's masks for the frame named by ``stem``.
:class:`GroundTruthSegmenter` serves a synthetic sequence's own ``masks/`` and, like a detector,
passes only instances with a COCO class (class >= 0); class -1 movers are left to geometry.
:class:`MaskFolderWriter` writes segmentation results in the same format (``dags-slam segment
--out``), giving each instance a sequence-unique id so the output is reusable as ``--masks DIR``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable, Optional

import cv2
import numpy as np

from dags_slam.errors import DatasetError
from dags_slam.semantics.base import Instance, SegmentationResult, Segmenter, mask_box
from dags_slam.semantics.coco import COCO_CLASSES

MISSING_POLICIES = ("error", "empty")


def _read_id_json(path: Path, what: str, required: bool) -> dict[int, float]:
    """An object mapping instance ids (1..65535, each once) to finite numbers."""
    if not path.is_file():
        if path.exists():
            raise DatasetError(f"{what} {path} is not a file")
        if required:
            raise DatasetError(f"{what} not found: {path}")
        return {}

    def unique_keys(pairs):
        seen = {}
        for key, value in pairs:
            if key in seen:
                raise DatasetError(f"{path}: key {key!r} given twice")
            seen[key] = value
        return seen

    try:
        raw = json.loads(path.read_bytes().decode("utf-8"), object_pairs_hook=unique_keys)
    except OSError as err:
        raise DatasetError(f"cannot read {what} {path}: {err}") from err
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise DatasetError(f"{path}: not valid JSON ({err})") from err
    if not isinstance(raw, dict):
        raise DatasetError(f"{path}: expected an object mapping instance id to a value")
    out = {}
    for key, value in raw.items():
        try:
            ident = int(key)
        except ValueError:
            raise DatasetError(f"{path}: instance id {key!r} is not an integer") from None
        if ident <= 0 or ident > 65535:
            raise DatasetError(f"{path}: instance id {ident} outside 1..65535")
        if ident in out:
            raise DatasetError(f"{path}: instance id {ident} given twice (as {key!r})")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DatasetError(f"{path}: value of instance {ident} is not a number: {value!r}")
        if not math.isfinite(value):
            raise DatasetError(f"{path}: value of instance {ident} is not finite: {value!r}")
        out[ident] = value
    return out


def read_classes(mask_dir) -> dict[int, int]:
    """``classes.json`` of a mask folder: instance id -> COCO class id (0-79) or -1."""
    path = Path(mask_dir) / "classes.json"
    classes = _read_id_json(path, "mask classes file", required=True)
    top = len(COCO_CLASSES) - 1
    for ident, cls in classes.items():
        if int(cls) != cls or not -1 <= cls <= top:
            raise DatasetError(
                f"{path}: class of instance {ident} must be a COCO class id 0..{top} or -1, "
                f"got {cls!r}"
            )
    return {k: int(v) for k, v in classes.items()}


def read_scores(mask_dir) -> dict[int, float]:
    """Optional ``scores.json`` of a mask folder: instance id -> confidence in [0, 1]."""
    path = Path(mask_dir) / "scores.json"
    scores = _read_id_json(path, "mask scores file", required=False)
    for ident, score in scores.items():
        if not 0.0 <= score <= 1.0:
            raise DatasetError(
                f"{path}: score of instance {ident} must be in [0, 1], got {score!r}"
            )
    return {k: float(v) for k, v in scores.items()}


def read_id_image(path: Path) -> np.ndarray:
    """A single-channel 8/16-bit instance-id PNG as uint16; :class:`DatasetError` otherwise."""
    from dags_slam.datasets import load_instance_mask

    return load_instance_mask(path)


class MaskFolderSegmenter(Segmenter):
    """Instances read from a SPEC mask folder for the frame ``stem``.

    Args:
        mask_dir: folder with ``<stem>.png``, ``classes.json`` and optionally ``scores.json``.
        min_class: drop instances whose class id is below this (0: COCO-classed only).
        missing: ``"error"`` (default) raises for a frame without a mask file; ``"empty"``
            returns no instances for it.
    """

    name = "masks"

    def __init__(
        self,
        mask_dir,
        min_class: Optional[int] = None,
        missing: str = "error",
        undistort_labels: Optional[Callable[[np.ndarray], np.ndarray]] = None,
    ):
        """``undistort_labels``: for a distorted sequence, the sequence's label remap (masks are
        stored in the geometry of the stored images, and are undistorted like them)."""
        self.mask_dir = Path(mask_dir)
        self.undistort_labels = undistort_labels
        if not self.mask_dir.is_dir():
            raise DatasetError(f"mask folder not found: {self.mask_dir}")
        if missing not in MISSING_POLICIES:
            raise ValueError(f"missing must be one of {MISSING_POLICIES}, got {missing!r}")
        self.classes = read_classes(self.mask_dir)
        self.scores = read_scores(self.mask_dir)
        self.min_class = min_class
        self.missing = missing

    def _segment(self, rgb, depth, *, stem, index) -> SegmentationResult:
        h, w = rgb.shape[:2]
        if stem is None:
            raise ValueError(f"{type(self).__name__} needs the frame's stem to find its mask")
        path = self.mask_dir / f"{stem}.png"
        if not path.is_file():
            if self.missing == "empty":
                return SegmentationResult([], h, w)
            raise DatasetError(f"mask file not found: {path}")
        ids = read_id_image(path)
        if ids.shape != (h, w):
            raise DatasetError(f"{path}: mask size {ids.shape} differs from the frame {(h, w)}")
        if self.undistort_labels is not None:
            ids = self.undistort_labels(ids)
        instances = []
        for ident in np.unique(ids):
            ident = int(ident)
            if ident == 0:
                continue
            if ident not in self.classes:
                raise DatasetError(
                    f"{path}: instance id {ident} has no entry in {self.mask_dir / 'classes.json'}"
                )
            cls = self.classes[ident]
            if self.min_class is not None and cls < self.min_class:
                continue
            mask = ids == ident
            score = float(self.scores.get(ident, 1.0))
            instances.append(Instance(mask, cls, score, mask_box(mask), instance_id=ident))
        return SegmentationResult(instances, h, w)


class GroundTruthSegmenter(MaskFolderSegmenter):
    """A synthetic sequence's own ``masks/``, COCO-classed instances only (SPEC ``--gt-masks``).

    Realism (misses, dilation, delay) comes from wrapping it in
    :class:`dags_slam.semantics.corruption.CorruptedSegmenter` (``make_segmenter`` does it).
    """

    name = "gt-masks"

    def __init__(self, sequence_dir, missing: str = "error", undistort_labels=None):
        sequence_dir = Path(sequence_dir)
        mask_dir = sequence_dir / "masks"
        if not mask_dir.is_dir():
            raise DatasetError(
                f"--gt-masks: sequence {sequence_dir} has no masks/ folder (only synthetic "
                "sequences carry ground-truth instance masks)"
            )
        super().__init__(
            mask_dir, min_class=0, missing=missing, undistort_labels=undistort_labels
        )


class MaskFolderWriter:
    """Writes results as ``<dir>/<stem>.png`` + ``classes.json`` + ``scores.json``.

    Instance ids run 1, 2, ... over the whole sequence (model detections have no identity across
    frames), so ``classes.json`` covers every id. Call :meth:`close` (or use ``with``) to write the
    JSON files.
    """

    def __init__(self, out_dir):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.classes: dict[int, int] = {}
        self.scores: dict[int, float] = {}
        self.next_id = 1

    def add(self, stem: str, result: SegmentationResult) -> Path:
        ids = []
        for inst in result.instances:
            if self.next_id > 65535:
                raise DatasetError(f"{self.out_dir}: more than 65535 instances in one folder")
            ident = inst.instance_id if inst.instance_id > 0 else self.next_id
            if (
                inst.instance_id > 0
                and ident in self.classes
                and self.classes[ident] != (inst.class_id)
            ):
                raise DatasetError(f"instance id {ident} seen with two classes")
            self.next_id = max(self.next_id, ident + 1)
            self.classes[ident] = int(inst.class_id)
            self.scores[ident] = round(float(inst.confidence), 6)
            ids.append(ident)
        path = self.out_dir / f"{stem}.png"
        if not cv2.imwrite(str(path), result.id_map(ids)):
            raise DatasetError(f"cannot write {path}")
        return path

    def close(self) -> None:
        (self.out_dir / "classes.json").write_text(
            json.dumps({str(k): v for k, v in sorted(self.classes.items())}, indent=1) + "\n"
        )
        (self.out_dir / "scores.json").write_text(
            json.dumps({str(k): v for k, v in sorted(self.scores.items())}, indent=1) + "\n"
        )

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def instances_from_id_image(
    ids: np.ndarray, classes: dict[int, int], scores: Optional[dict] = None
) -> list[Instance]:
    """Instances of an id image (helper for evaluation and tests)."""
    out = []
    for ident in np.unique(ids):
        ident = int(ident)
        if ident == 0:
            continue
        mask = ids == ident
        score = float((scores or {}).get(ident, 1.0))
        out.append(Instance(mask, classes.get(ident, -1), score, mask_box(mask), ident))
    return out
