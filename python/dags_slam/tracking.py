"""Tracking-only mode (SPEC, Tracking): per-frame RGB-D tracking by the Rust front-end.

* :func:`load_config` reads ``configs/tracking.yaml`` into the engine's typed
  :class:`TrackingConfig` (serde: unknown fields, wrong types and out-of-range values are
  errors naming the file and the field) and pairs it with the :class:`~dags_slam.mp.MpConfig`
  whose ``semantic`` section holds μ per class (one table, ``configs/mp.yaml``);
* :func:`motion_prior_image` turns instances (mask + COCO class) into the per-pixel MP prior
  the tracker uses until the MP engine supplies per-point MP (SPEC, Motion probability: μ per
  class group, background and class −1 at 0.05);
* under ``map.feature_mp: map`` or ``map_and_prior`` (``configs/map.yaml``) every keyframe
  also runs the MP loop
  (the MP engine driven by the tracker's keyframe packets, Gaussians seeded from keyframe depth,
  feature MP read back from M); ``prior`` keeps the tracker's prior-only behaviour;
* :func:`track_sequence` runs :class:`dags_slam._core.Tracker` over an opened sequence into a
  :class:`TrackingRun`: one status per input frame (``frames.tsv``, :mod:`dags_slam.frames`),
  poses for tracked frames only; a bad frame stops the run (or is skipped), and a run in which
  no frame after the first is tracked is an error.

The compiled core is imported lazily so this module loads without it.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Dict, Iterable, List, Optional, Tuple, Union

import numpy as np

from dags_slam.errors import DagsError
from dags_slam.frames import FrameRecord, TrackedFrames, status_counts, write_run

if TYPE_CHECKING:
    from dags_slam._core import MapConfig, MappingConfig, MpConfig, TrackingConfig

PathLike = Union[str, Path]

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "tracking.yaml"
DEFAULT_MP_CONFIG = Path(__file__).resolve().parent / "configs" / "mp.yaml"
DEFAULT_MAP_CONFIG = Path(__file__).resolve().parent / "configs" / "map.yaml"


def _default_tracking() -> TrackingConfig:
    from dags_slam._core import TrackingConfig

    return TrackingConfig()


def _default_mp() -> MpConfig:
    from dags_slam._core import MpConfig

    return MpConfig()


def _default_map() -> MapConfig:
    from dags_slam._core import MapConfig

    return MapConfig()


@dataclass
class TrackingSettings:
    """The tracker's :class:`TrackingConfig`, the :class:`MpConfig` (μ per class for the
    per-pixel prior, and the MP engine of the MP loop) and the :class:`MapConfig` (feature-MP
    source, keyframe image retention, seeding). Change a field with ``settings.tracking.set``,
    ``settings.map.set("feature_mp", "prior")`` and so on."""

    tracking: TrackingConfig = field(default_factory=_default_tracking)
    mp: MpConfig = field(default_factory=_default_mp)
    map: MapConfig = field(default_factory=_default_map)
    #: The mapping back-end's config (``configs/mapping.yaml``); None runs no mapping.
    mapping: Optional[MappingConfig] = None

    def class_motion_prior(self, class_id: int) -> float:
        """μ(class) from ``mp``'s ``semantic`` section (``semantic.unknown_class`` for class −1
        and ids outside the COCO table)."""
        return float(self.mp.class_prior(int(class_id)))

    @property
    def background_prior(self) -> float:
        """μ(bg), outside every instance mask."""
        return float(self.mp.get("semantic.background"))


def load_config(path: Optional[PathLike] = None,
                mp_path: Optional[PathLike] = None,
                map_path: Optional[PathLike] = None) -> TrackingSettings:
    """Read a tracking YAML (default ``configs/tracking.yaml``), the MP config (default
    ``configs/mp.yaml``) and the map config (default ``configs/map.yaml``). A missing file, a
    YAML error, an unknown field, a wrong type or an out-of-range value raises
    :class:`DagsError` naming the file and the field."""
    from dags_slam._core import MapConfig, MpConfig, TrackingConfig

    tracking_path = Path(path) if path is not None else DEFAULT_CONFIG
    mp_source = Path(mp_path) if mp_path is not None else DEFAULT_MP_CONFIG
    map_source = Path(map_path) if map_path is not None else DEFAULT_MAP_CONFIG
    try:
        return TrackingSettings(
            TrackingConfig.from_yaml(tracking_path), MpConfig.from_yaml(mp_source),
            MapConfig.from_yaml(map_source),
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


@dataclass
class FramePrior:
    """A frame's instance prior in both forms the engine takes: the per-pixel MP image (the
    ``prior`` feature-MP source) and the instance-id image with its table
    ``{id: (COCO class, confidence)}`` (the MP engine's MP_ins, stored with keyframes)."""

    motion_prior: np.ndarray
    instance_ids: np.ndarray
    instances: Dict[int, Tuple[int, float]]
    refreshed: bool = True


PriorSource = Callable[[object, int], Union[None, np.ndarray, FramePrior]]


def frame_prior(result, settings: Optional[TrackingSettings] = None) -> FramePrior:
    """:class:`FramePrior` of a :class:`dags_slam.semantics.SegmentationResult`."""
    ids, classes, scores = result.to_arrays()
    return FramePrior(
        motion_prior_image(
            (result.height, result.width),
            ((inst.mask, inst.class_id) for inst in result.instances),
            settings,
        ),
        ids,
        {k + 1: (int(c), float(s)) for k, (c, s) in enumerate(zip(classes, scores))},
    )


def prior_from_segmenter(segmenter, settings: TrackingSettings) -> PriorSource:
    """A per-frame prior function from a :mod:`dags_slam.semantics` segmenter."""

    def prior(frame, index: int) -> FramePrior:
        return frame_prior(segmenter.segment_frame(frame, index=index), settings)

    return prior


class BadFrameError(DagsError):
    """A frame could not be read or tracked and the run stopped there (``on_bad_frame="stop"``);
    ``run`` holds everything computed before it."""

    def __init__(self, message: str, run: TrackingRun) -> None:
        super().__init__(message)
        self.run = run


class NoFrameTrackedError(DagsError):
    """No frame after the initialising one was tracked (every one lost or skipped)."""

    def __init__(self, message: str, run: TrackingRun) -> None:
        super().__init__(message)
        self.run = run


@dataclass
class TrackingRun(TrackedFrames):
    """Output of :func:`track_sequence`, filled in frame by frame.

    ``frames`` has one :class:`dags_slam.frames.FrameRecord` per input frame (status tracked /
    recovered / relocalised / lost / skipped); ``stats`` one engine result dict per tracker call
    (lost frames included, skipped ones not; ``frame_index`` says which frame).
    ``timestamps`` / ``world_from_camera`` are the **tracked frames only**: a lost frame's pose
    is the tracker's guess and is never reported as a pose. ``tracker`` is the engine object
    after the run (its ``keyframes()`` and ``gaussian_map()`` are the notebook views).
    """

    frames: List[FrameRecord] = field(default_factory=list)
    stats: List[dict] = field(default_factory=list)
    wall_s: float = 0.0
    tracker: object = None

    @property
    def states(self) -> List[str]:
        """The engine's state per tracker call (initialised / tracking / ... / lost)."""
        return [s["state"] for s in self.stats]

    def counts(self) -> Dict[str, int]:
        """Frames per ``frames.tsv`` status."""
        return status_counts(self.frames)

    @property
    def tracked_share(self) -> float:
        """Share of the input frames that were tracked (0 when there are none)."""
        return len(self.tracked) / len(self.frames) if self.frames else 0.0

    def describe_share(self) -> str:
        """E.g. ``"tracked 58 of 60 frames (96.7 %; 2 lost, 0 skipped)"``."""
        c = self.counts()
        return (f"tracked {len(self.tracked)} of {len(self.frames)} frames "
                f"({100 * self.tracked_share:.1f} %; {c['lost']} lost, {c['skipped']} skipped)")

    def write(self, trajectory: PathLike) -> Path:
        """Write the tracked frames' TUM trajectory and ``frames.tsv`` beside it
        (:func:`dags_slam.frames.write_run`); returns the ``frames.tsv`` path."""
        return write_run(trajectory, self.frames)

    def timing_ms(self) -> Dict[str, float]:
        """Mean per-frame engine time (ms) of features, matching, pose and total."""
        keys = ("features_ms", "matching_ms", "pose_ms", "total_ms")
        rows = self.stats[1:] or self.stats
        if not rows:
            return dict.fromkeys(keys, 0.0)
        return {k: float(np.mean([s[k] for s in rows])) for k in keys}


STATUS_OF_STATE = {
    "initialised": "tracked",
    "tracking": "tracked",
    "recovered": "recovered",
    "relocalised": "relocalised",
    "lost": "lost",
}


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
            settings.map,
            settings.mp,
            settings.mapping,
        )
    except ValueError as exc:
        raise DagsError(str(exc)) from exc


def _first_frame_hint(depth: Optional[np.ndarray], first: Optional[dict]) -> str:
    """What the initialising frame looked like (for the no-frame-tracked message)."""
    if depth is None or first is None:
        return ""
    features = f"{first.get('n_features', 0)} ORB features"
    valid = depth[np.isfinite(depth) & (depth > 0)]
    if valid.size == 0:
        seen = f"{features} and no depth at all (every pixel 0)"
    else:
        seen = (f"{features} and depth in {100 * valid.size / depth.size:.1f} % of its pixels, "
                f"median {float(np.median(valid)):.3g} m")
    return f"; the first frame has {seen} (check the images, depth images and depth_scale)"


def track_sequence(
    sequence,
    prior: Optional[PriorSource] = None,
    settings: Optional[TrackingSettings] = None,
    limit: Optional[int] = None,
    progress: Optional[Callable[[int, dict], None]] = None,
    on_bad_frame: str = "stop",
    warn: Optional[Callable[[str], None]] = None,
    run: Optional[TrackingRun] = None,
    poses: Optional[Callable[[object, int], Optional[np.ndarray]]] = None,
    keep_stats: bool = True,
) -> TrackingRun:
    """Track the frames of ``sequence`` (``dags_slam.datasets.Sequence``); the world frame is
    the first tracked camera. ``prior(frame, index)`` gives the per-pixel MP prior or None.

    A frame that cannot be read or tracked (unreadable or missing image, wrong size, a prior
    that fails: :class:`DagsError` / ``ValueError``) stops the run with :class:`BadFrameError`
    (``on_bad_frame="stop"``, the default: a silently thinner sequence changes the results) or
    is recorded as ``skipped`` with a ``warn`` message (``"skip"``). When no frame after the
    initialising one is tracked, :class:`NoFrameTrackedError`. ``run`` (filled in place, also
    when an exception or Ctrl-C ends the loop) lets the caller keep everything computed so far.
    ``poses(frame, index)`` gives a known ``camera_from_world`` (4, 4) per frame (mapping with
    known poses: the front-end runs as usual but keeps that pose), or None. ``keep_stats=False``
    leaves ``run.stats`` empty (each result still reaches ``progress``): a long run then keeps
    no per-frame keypoint arrays (~20 KB a frame).
    """
    if on_bad_frame not in ("stop", "skip"):
        raise ValueError(f"on_bad_frame must be 'stop' or 'skip', got {on_bad_frame!r}")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ValueError(f"limit must be a positive integer or None, got {limit!r}")
    if getattr(sequence.intrinsics, "distortion", None):
        raise DagsError(
            f"{sequence.path}: distorted intrinsics are not supported by the tracker; "
            "undistort the images first"
        )
    if warn is None:
        def warn(message: str) -> None:
            warnings.warn(message, stacklevel=3)
    if len(sequence) == 0:
        raise DagsError(f"{sequence.path}: no frames to track")
    run = run if run is not None else TrackingRun()
    tracker = make_tracker(sequence.intrinsics, settings)
    run.tracker = tracker
    count = len(sequence) if limit is None else min(limit, len(sequence))
    first_depth: Optional[np.ndarray] = None
    first_result: Optional[dict] = None
    processed = 0  # frames the tracker returned a result for
    start = time.perf_counter()
    index = 0
    try:
        for index in range(count):
            frame = sequence[index]
            try:
                given = prior(frame, index) if prior is not None else None
                depth = np.ascontiguousarray(frame.depth, np.float32)
                rgb = np.ascontiguousarray(frame.rgb, np.uint8)
                known = poses(frame, index) if poses is not None else None
                try:
                    if isinstance(given, FramePrior):
                        result = tracker.track(frame.timestamp, rgb, depth, given.motion_prior,
                                               given.instance_ids, given.instances,
                                               given.refreshed, camera_from_world=known)
                    else:
                        result = tracker.track(frame.timestamp, rgb, depth, given,
                                               camera_from_world=known)
                except ValueError as exc:
                    raise DagsError(f"{frame.rgb_path}: {exc}") from exc
            except (DagsError, ValueError) as exc:
                if on_bad_frame == "stop":
                    run.frames.append(FrameRecord(index, frame.timestamp, frame.rgb_path.name,
                                                  "skipped", f"bad frame, run stopped: {exc}"))
                    _mark_unreached(run, sequence, index + 1, count, "run stopped at frame "
                                    f"{index}")
                    raise BadFrameError(
                        f"frame {index}: {exc} (run stopped; --on-bad-frame skip would skip it)",
                        run,
                    ) from exc
                run.frames.append(FrameRecord(index, frame.timestamp, frame.rgb_path.name,
                                              "skipped", str(exc)))
                warn(f"frame {index} skipped: {exc}")
                frame.release()
                continue
            if first_depth is None:
                first_depth = depth
            if "mp_error" in result:
                warn(f"frame {index}: tracked, but the MP loop failed at its keyframe: "
                     f"{result['mp_error']}")
            if "mapping_error" in result:
                warn(f"frame {index}: tracked, but mapping failed at its keyframe: "
                     f"{result['mapping_error']}")
            result["frame_index"] = index
            status = STATUS_OF_STATE.get(result["state"], "lost")
            pose = result["world_from_camera"] if status != "lost" else None
            run.frames.append(FrameRecord(index, frame.timestamp, frame.rgb_path.name, status,
                                          world_from_camera=pose))
            processed += 1
            if first_result is None:
                first_result = result
            if keep_stats:
                run.stats.append(result)
            if progress is not None:
                progress(index, result)
            # The tracker copied what it keeps; the frame's cached images would otherwise stay
            # with the sequence for the rest of the run.
            frame.release()
    except KeyboardInterrupt:
        _mark_unreached(run, sequence, len(run.frames), count, "run interrupted")
        raise
    finally:
        run.wall_s = time.perf_counter() - start
    if not run.tracked:
        raise NoFrameTrackedError(
            f"{sequence.path}: no frame could be read ({count} of {count} skipped)", run
        )
    if processed > 1 and len(run.tracked) == 1:
        lost = run.counts()["lost"]
        raise NoFrameTrackedError(
            f"{sequence.path}: no frame was tracked after the first: {lost} of "
            f"{processed - 1} lost{_first_frame_hint(first_depth, first_result)}",
            run,
        )
    return run


def _mark_unreached(run: TrackingRun, sequence, begin: int, end: int, note: str) -> None:
    """Rows for the frames a stopped or interrupted run never reached (status skipped)."""
    for index in range(begin, end):
        frame = sequence[index]
        run.frames.append(FrameRecord(index, frame.timestamp, frame.rgb_path.name, "skipped",
                                      f"not processed: {note}"))
