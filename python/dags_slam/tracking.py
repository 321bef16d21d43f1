"""Tracking-only mode (SPEC, Tracking): per-frame RGB-D tracking by the Rust front-end.

* :func:`load_config` reads ``configs/tracking.yaml`` into the engine's typed
  :class:`TrackingConfig` (serde: unknown fields, wrong types and out-of-range values are
  errors naming the file and the field) and pairs it with the :class:`~dags_slam.mp.MpConfig`
  whose ``semantic`` section holds μ per class (one table, ``configs/mp.yaml``);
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
from typing import TYPE_CHECKING, Callable, Dict, Iterable, List, Optional, Tuple, Union

import numpy as np

from dags_slam.errors import DagsError

if TYPE_CHECKING:
    from dags_slam._core import MpConfig, TrackingConfig

PathLike = Union[str, Path]

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "tracking.yaml"
DEFAULT_MP_CONFIG = Path(__file__).resolve().parent / "configs" / "mp.yaml"


def _default_tracking() -> TrackingConfig:
    from dags_slam._core import TrackingConfig

    return TrackingConfig()


def _default_mp() -> MpConfig:
    from dags_slam._core import MpConfig

    return MpConfig()


@dataclass
class TrackingSettings:
    """The tracker's :class:`TrackingConfig` and the :class:`MpConfig` giving μ per class for
    the per-pixel prior. Change a tracking field with ``settings.tracking.set(...)``."""

    tracking: TrackingConfig = field(default_factory=_default_tracking)
    mp: MpConfig = field(default_factory=_default_mp)

    def class_motion_prior(self, class_id: int) -> float:
        """μ(class) from ``mp``'s ``semantic`` section (``semantic.unknown_class`` for class −1
        and ids outside the COCO table)."""
        return float(self.mp.class_prior(int(class_id)))

    @property
    def background_prior(self) -> float:
        """μ(bg), outside every instance mask."""
        return float(self.mp.get("semantic.background"))


def load_config(path: Optional[PathLike] = None,
                mp_path: Optional[PathLike] = None) -> TrackingSettings:
    """Read a tracking YAML (default ``configs/tracking.yaml``) and the MP config whose
    ``semantic`` section gives μ per class (default ``configs/mp.yaml``). A missing file, a
    YAML error, an unknown field, a wrong type or an out-of-range value raises
    :class:`DagsError` naming the file and the field."""
    from dags_slam._core import MpConfig, TrackingConfig

    tracking_path = Path(path) if path is not None else DEFAULT_CONFIG
    mp_source = Path(mp_path) if mp_path is not None else DEFAULT_MP_CONFIG
    try:
        return TrackingSettings(
            TrackingConfig.from_yaml(tracking_path), MpConfig.from_yaml(mp_source)
        )
    except ValueError as exc:
        raise DagsError(str(exc)) from exc


def motion_prior_image(
    shape: Tuple[int, int],
    instances: Iterable[Tuple[np.ndarray, int]],
    settings: Optional[TrackingSettings] = None,
) -> np.ndarray:
    """(H, W) float32 MP prior: μ(class) inside each instance mask (the larger where masks
    overlap), μ(background) elsewhere. ``instances`` yields (bool mask (H, W), COCO class)."""
    settings = settings or TrackingSettings()
    prior = np.full(shape, settings.background_prior, np.float32)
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
            settings.tracking,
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
