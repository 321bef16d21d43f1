"""Tracking-only mode (SPEC, Tracking): per-frame RGB-D tracking by the Rust front-end.

* :func:`load_config` reads ``configs/tracking.yaml`` into the engine's dotted field names and
  the instance-prior table;
* :func:`motion_prior_image` turns instances (mask + COCO class) into the per-pixel MP prior
  the tracker uses until the MP engine supplies per-point MP (SPEC, Motion probability: μ per
  class group, background and class −1 at 0.05);
* :func:`track_sequence` runs :class:`dags_slam._core.Tracker` over an opened sequence.

The compiled core is imported lazily so this module loads without it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, Iterable, List, Optional, Tuple, Union

import numpy as np
from dags_slam import yamlio

from dags_slam.errors import DagsError

PathLike = Union[str, Path]

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "tracking.yaml"

# COCO class id groups (0-based YOLO indices), as in the MP engine's class table.
_GROUPS = {
    "person": [0],
    "animal": list(range(14, 24)),
    "vehicle": list(range(1, 9)),
    "hand_held": list(range(24, 56)) + list(range(63, 68)) + [73] + list(range(76, 80)),
    "chair": [56],
    "furniture": list(range(9, 14)) + list(range(57, 63)) + list(range(68, 73)) + [74, 75],
}

DEFAULT_PRIOR = {
    "person": 1.0,
    "animal": 0.9,
    "vehicle": 0.7,
    "hand_held": 0.5,
    "chair": 0.3,
    "furniture": 0.1,
    "background": 0.05,
}


@dataclass
class TrackingSettings:
    """Engine fields (dotted names → numbers) and the class-group MP prior table."""

    engine: Dict[str, float] = field(default_factory=dict)
    prior: Dict[str, float] = field(default_factory=lambda: dict(DEFAULT_PRIOR))

    def class_motion_prior(self, class_id: int) -> float:
        """μ(class): the group value; background's for class −1 and unknown ids."""
        for group, ids in _GROUPS.items():
            if class_id in ids:
                return float(self.prior[group])
        return float(self.prior["background"])


def _flatten(node: dict, prefix: str, out: Dict[str, float], source: Path) -> None:
    for key, value in node.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            _flatten(value, f"{name}.", out, source)
        elif isinstance(value, bool) or isinstance(value, (int, float)):
            out[name] = float(value)
        else:
            raise DagsError(f"{source}: `{name}` must be a number or true/false, got {value!r}")


def load_config(path: Optional[PathLike] = None) -> TrackingSettings:
    """Read a tracking YAML (default ``configs/tracking.yaml``; missing default = built-ins)."""
    source = Path(path) if path is not None else DEFAULT_CONFIG
    if not source.is_file():
        if path is not None:
            raise DagsError(f"{source}: tracking config not found")
        return TrackingSettings()
    data = yamlio.load_file(source, "tracking config") or {}
    if not isinstance(data, dict):
        raise DagsError(f"{source}: expected a mapping at the top level")
    settings = TrackingSettings()
    prior = data.pop("prior", {}) or {}
    if not isinstance(prior, dict):
        raise DagsError(f"{source}: `prior` must be a mapping")
    for key, value in prior.items():
        if key not in DEFAULT_PRIOR:
            raise DagsError(f"{source}: unknown `prior.{key}` (known: {', '.join(DEFAULT_PRIOR)})")
        if not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
            raise DagsError(f"{source}: `prior.{key}` must be a number in [0, 1]")
        settings.prior[key] = float(value)
    _flatten(data, "", settings.engine, source)
    return settings


def motion_prior_image(
    shape: Tuple[int, int],
    instances: Iterable[Tuple[np.ndarray, int]],
    settings: Optional[TrackingSettings] = None,
) -> np.ndarray:
    """(H, W) float32 MP prior: μ(class) inside each instance mask (the larger where masks
    overlap), μ(background) elsewhere. ``instances`` yields (bool mask (H, W), COCO class)."""
    settings = settings or TrackingSettings()
    prior = np.full(shape, settings.prior["background"], np.float32)
    for mask, class_id in instances:
        mask = np.asarray(mask, bool)
        if mask.shape != tuple(shape):
            raise DagsError(f"instance mask shape {mask.shape} does not match the frame {shape}")
        np.maximum(prior, np.where(mask, settings.class_motion_prior(int(class_id)), 0.0),
                   out=prior)
    return prior


PriorSource = Callable[[object, int], Optional[np.ndarray]]


def prior_from_segmenter(segmenter, settings: TrackingSettings) -> PriorSource:
    """A per-frame prior function from a :mod:`dags_slam.semantics` segmenter."""

    def prior(frame, index: int) -> Optional[np.ndarray]:
        result = segmenter.segment_frame(frame, index=index)
        return motion_prior_image(
            (result.height, result.width),
            ((inst.mask, inst.class_id) for inst in result.instances),
            settings,
        )

    return prior


@dataclass
class TrackingRun:
    """Output of :func:`track_sequence`."""

    timestamps: np.ndarray
    world_from_camera: np.ndarray
    stats: List[dict]
    wall_s: float

    @property
    def states(self) -> List[str]:
        return [s["state"] for s in self.stats]

    def timing_ms(self) -> Dict[str, float]:
        """Mean per-frame engine time (ms) of features, matching, pose and total."""
        keys = ("features_ms", "matching_ms", "pose_ms", "total_ms")
        rows = self.stats[1:] or self.stats
        return {k: float(np.mean([s[k] for s in rows])) for k in keys}


def make_tracker(intrinsics, settings: Optional[TrackingSettings] = None):
    """A :class:`dags_slam._core.Tracker` for ``intrinsics`` (a datasets.Intrinsics)."""
    from dags_slam import _core

    settings = settings or TrackingSettings()
    try:
        return _core.Tracker(
            intrinsics.fx,
            intrinsics.fy,
            intrinsics.cx,
            intrinsics.cy,
            int(intrinsics.width),
            int(intrinsics.height),
            settings.engine,
        )
    except ValueError as exc:
        raise DagsError(str(exc)) from exc


def track_sequence(
    sequence,
    prior: Optional[PriorSource] = None,
    settings: Optional[TrackingSettings] = None,
    limit: Optional[int] = None,
    progress: Optional[Callable[[int, dict], None]] = None,
) -> TrackingRun:
    """Track every frame of ``sequence`` (``dags_slam.datasets.Sequence``); the world frame is
    the first camera. ``prior(frame, index)`` gives the per-pixel MP prior or None."""
    if getattr(sequence.intrinsics, "distortion", None):
        raise DagsError(
            f"{sequence.path}: distorted intrinsics are not supported by the tracker; "
            "undistort the images first"
        )
    tracker = make_tracker(sequence.intrinsics, settings)
    stamps, poses, stats = [], [], []
    start = time.perf_counter()
    for index, frame in enumerate(sequence):
        if limit is not None and index >= limit:
            break
        mp = prior(frame, index) if prior is not None else None
        depth = np.ascontiguousarray(frame.depth, np.float32)
        rgb = np.ascontiguousarray(frame.rgb, np.uint8)
        try:
            result = tracker.track(frame.timestamp, rgb, depth, mp)
        except ValueError as exc:
            raise DagsError(f"{frame.rgb_path}: {exc}") from exc
        stamps.append(frame.timestamp)
        poses.append(result["world_from_camera"])
        stats.append(result)
        if progress is not None:
            progress(index, result)
    wall = time.perf_counter() - start
    if not stamps:
        raise DagsError(f"{sequence.path}: no frames to track")
    return TrackingRun(np.asarray(stamps), np.stack(poses), stats, wall)
