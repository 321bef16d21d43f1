"""Mapping with known poses (``dags-slam map``) and the evaluation of a Gaussian map.

* :func:`load_mapping_config` reads ``configs/mapping.yaml`` into the engine's
  :class:`~dags_slam._core.MappingConfig` (errors name the file and the field);
* :func:`known_poses` associates a TUM trajectory with a sequence's frames by timestamp (TUM
  protocol, at most 0.02 s) and gives each frame's ``camera_from_world``;
* :func:`map_sequence` runs the Rust front-end, the MP engine and the mapping back-end over a
  sequence with the poses held fixed (so M comes from the MP engine, not from the masks), keeps
  which frames became keyframes and closes with the refinement over the keyframes that still
  hold images (``final_iterations``);
* :func:`evaluate_map` scores the final static map on frames held out from optimisation
  (every ``hold_out_every``-th non-keyframe frame): PSNR / SSIM against the input frame, depth L1
  against the noise-free depth (``depth_clean/``) and the sensor depth, against the actor-free
  ``static/`` frames when the sequence has them (also inside the frame's dynamic mask alone:
  what the map shows behind the actors), PSNR on the frame's own static pixels, and Acc / Comp /
  completion ratio against
  ``static_cloud.ply`` from the static map's rendered depth at every keyframe (SPEC, Evaluation).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Union

import numpy as np

from dags_slam.errors import DagsError

PathLike = Union[str, Path]

DEFAULT_MAPPING_CONFIG = Path(__file__).resolve().parent / "configs" / "mapping.yaml"


def load_mapping_config(path: Optional[PathLike] = None):
    """The mapping config of ``path`` (default ``configs/mapping.yaml``)."""
    from dags_slam._core import MappingConfig

    source = Path(path) if path is not None else DEFAULT_MAPPING_CONFIG
    try:
        return MappingConfig.from_yaml(source)
    except ValueError as exc:
        raise DagsError(str(exc)) from exc


def known_poses(sequence, trajectory: PathLike, max_dt: float = 0.02,
                limit: Optional[int] = None) -> List[np.ndarray]:
    """``camera_from_world`` (4, 4) for the first ``limit`` frames (default all) of
    ``sequence`` from a TUM trajectory file (``world_from_camera`` rows), by the nearest
    timestamp within ``max_dt`` seconds. A frame without a pose is an error naming the file and
    the frame."""
    from dags_slam.datasets.trajectory import read_trajectory

    stamps, world_from_camera = read_trajectory(trajectory)
    out = []
    timestamps = list(sequence.timestamps)
    if limit is not None:
        timestamps = timestamps[:limit]
    for index, t in enumerate(timestamps):
        k = int(np.searchsorted(stamps, t))
        best = min((j for j in (k - 1, k) if 0 <= j < stamps.size),
                   key=lambda j: abs(stamps[j] - t))
        if abs(stamps[best] - t) > max_dt:
            raise DagsError(
                f"{trajectory}: no pose within {max_dt} s of frame {index} (timestamp {t:.6f}); "
                f"nearest is {stamps[best]:.6f}"
            )
        out.append(np.linalg.inv(world_from_camera[best]))
    return out


@dataclass
class MapRun:
    """What :func:`map_sequence` did: the tracker (holding the map), which frames became
    keyframes, each keyframe's mapping report and the wall time."""

    tracker: object
    keyframe_frames: List[int] = field(default_factory=list)
    reports: List[dict] = field(default_factory=list)
    #: Frames the front-end processed (the candidates for held-out evaluation).
    tracked_frames: List[int] = field(default_factory=list)
    #: ``(frame, message)`` for every keyframe whose mapping failed (frame -1: the closing
    #: refinement).
    mapping_errors: List[tuple] = field(default_factory=list)
    #: The closing refinement's report (``final_iterations`` > 0), else None.
    refinement: Optional[dict] = None
    frames: int = 0
    wall_s: float = 0.0

    @property
    def mapping_ms(self) -> float:
        """Mapping time of every keyframe plus the closing refinement (ms)."""
        return float(sum(r["ms"] for r in self._all_reports()))

    def ms_per_iteration(self) -> float:
        reports = self._all_reports()
        its = sum(r["iterations"] for r in reports)
        spent = sum(r["ms_per_iteration"] * r["iterations"] for r in reports)
        return spent / its if its else 0.0

    def _all_reports(self) -> List[dict]:
        return self.reports + ([self.refinement] if self.refinement else [])


def map_sequence(
    sequence,
    poses: List[np.ndarray],
    settings,
    prior=None,
    limit: Optional[int] = None,
    on_bad_frame: str = "stop",
    warn: Optional[Callable[[str], None]] = None,
    progress: Optional[Callable[[int, dict], None]] = None,
    run=None,
) -> MapRun:
    """Front-end + MP engine + mapping over ``sequence`` with ``poses`` held fixed
    (``settings.mapping`` must be set; ``settings.mapping`` ``refine_poses`` is switched off).
    ``run``: a :class:`~dags_slam.tracking.TrackingRun` to fill, whose ``tracker`` is set
    before the first frame (so ``progress`` can inspect it, e.g. ``memory_report()``)."""
    from dags_slam.tracking import TrackingRun, track_sequence

    if settings.mapping is None:
        raise ValueError("settings.mapping must hold a MappingConfig")
    settings.mapping.set("refine_poses", False)
    run = run if run is not None else TrackingRun()
    mapped = MapRun(tracker=None)

    def record(index: int, result: dict) -> None:
        mapped.tracked_frames.append(index)
        if result.get("is_keyframe"):
            mapped.keyframe_frames.append(index)
        if "mapping" in result:
            mapped.reports.append(result["mapping"])
        if result.get("mapping_error"):
            mapped.mapping_errors.append((index, str(result["mapping_error"])))
        if progress is not None:
            progress(index, result)

    start = time.perf_counter()
    track_sequence(sequence, prior=prior, settings=settings, limit=limit, progress=record,
                   on_bad_frame=on_bad_frame, warn=warn, run=run,
                   poses=lambda frame, index: poses[index], keep_stats=False)
    mapped.tracker = run.tracker
    mapped.frames = len(run.frames)
    final = int(settings.mapping.get("final_iterations"))
    if final > 0 and mapped.keyframe_frames and run.tracker is not None:
        try:
            mapped.refinement = run.tracker.refine_map(final)
        except (RuntimeError, ValueError) as exc:
            # The map as the keyframes left it stands; the failure is reported like theirs.
            mapped.mapping_errors.append((-1, f"closing refinement: {exc}"))
    mapped.wall_s = time.perf_counter() - start
    return mapped


def held_out_frames(frames: Union[int, List[int]], keyframes: List[int],
                    every: int = 10) -> List[int]:
    """Every ``every``-th frame among ``frames`` (a count or the tracked frame indices) that did
    not become keyframes."""
    kf = set(keyframes)
    candidates = range(frames) if isinstance(frames, int) else frames
    others = [i for i in candidates if i not in kf]
    return others[::every]


def _halved(k):
    """Intrinsics of the image downscaled by 2 (pixel centres kept, as the engine does)."""
    from dags_slam.datasets.intrinsics import Intrinsics

    return Intrinsics(k.fx / 2, k.fy / 2, (k.cx + 0.5) / 2 - 0.5, (k.cy + 0.5) / 2 - 0.5,
                      int(k.width) // 2, int(k.height) // 2, k.depth_scale)


def _float_rgb(image: np.ndarray) -> np.ndarray:
    return np.asarray(image, np.float64) / 255.0


def evaluate_map(
    run: MapRun,
    sequence,
    poses: List[np.ndarray],
    hold_out_every: int = 10,
    renders_dir: Optional[Path] = None,
    renders: int = 4,
    reference_from_world: Optional[np.ndarray] = None,
) -> Dict[str, object]:
    """Metrics of the final static map (module header); writes ``renders`` side-by-side PNGs
    (input | render | actor-free reference when present) into ``renders_dir``.
    ``reference_from_world`` (4, 4) maps the map's world into ``static_cloud.ply``'s (the
    ATE alignment of an estimated trajectory; identity for given poses)."""
    import cv2

    from dags_slam.eval.image_metrics import depth_l1, psnr, ssim
    from dags_slam.eval.reconstruction import fuse_depth_maps, reconstruction_metrics

    tracker = run.tracker
    eval_frames = held_out_frames(run.tracked_frames or run.frames, run.keyframe_frames,
                                  hold_out_every)
    if not eval_frames:
        raise DagsError("no frame is held out from optimisation (every frame is a keyframe)")
    rows: Dict[str, List[float]] = {}

    def add(key: str, value: Optional[float]) -> None:
        if value is not None and np.isfinite(value):
            rows.setdefault(key, []).append(float(value))

    written = 0
    if renders_dir is not None:
        renders_dir.mkdir(parents=True, exist_ok=True)
    pick = set(eval_frames[:: max(1, len(eval_frames) // max(renders, 1))][:renders])
    for index in eval_frames:
        frame = sequence[index]
        out = tracker.render(poses[index], static_only=True)
        color = np.clip(out["color"].astype(np.float64), 0.0, 1.0)
        depth = out["depth"].astype(np.float64)
        rgb = _float_rgb(frame.rgb)
        add("psnr", psnr(color, rgb))
        add("ssim", ssim(color, rgb))
        add("sensor_depth_l1_cm", 100.0 * depth_l1(depth, frame.depth))
        clean = frame.depth_clean
        if clean is not None:
            add("depth_l1_cm", 100.0 * depth_l1(depth, clean))
        static_rgb = frame.static_rgb
        if static_rgb is not None:
            reference = _float_rgb(static_rgb)
            add("static_psnr", psnr(color, reference))
            add("static_ssim", ssim(color, reference))
            static_depth = frame.static_depth_clean
            if static_depth is not None:
                add("static_depth_l1_cm", 100.0 * depth_l1(depth, static_depth))
            moving = frame.dynamic_mask
            if moving is not None and moving.any():
                # Where the actors are in this frame: what the map shows behind them.
                add("occluded_static_psnr", psnr(color, reference, mask=moving))
        moving = frame.dynamic_mask
        if moving is not None and (~moving).any():
            # The frame's static pixels only: the input itself is the reference there.
            add("visible_static_psnr", psnr(color, rgb, mask=~moving))
        add("coverage", float((out["alpha"] > 0.5).mean()))
        if renders_dir is not None and index in pick:
            panels = [frame.rgb, (color * 255.0 + 0.5).astype(np.uint8)]
            if static_rgb is not None:
                panels.append(static_rgb)
            sheet = np.concatenate(panels, axis=1)
            cv2.imwrite(str(renders_dir / f"{index:06d}.png"), sheet[..., ::-1])
            written += 1
        frame.release()
    metrics: Dict[str, object] = {k: float(np.mean(v)) for k, v in rows.items()}
    metrics["rendered"] = "static map (M <= tau), at each held-out frame's given pose"
    metrics["eval_frames"] = eval_frames
    metrics["renders_written"] = written
    cloud_path = sequence.static_cloud_path
    if cloud_path is not None and run.keyframe_frames:
        from dags_slam.datasets import read_point_cloud

        depths, world_from_cameras = [], []
        for kf in tracker.keyframes():
            view = tracker.render(kf.camera_from_world, static_only=True, downscale=2)
            # Pixels the map barely covers carry no surface: left out of the fused cloud.
            depths.append(np.where(view["alpha"] >= 0.5, view["depth"], 0.0))
            world_from_cameras.append(kf.world_from_camera if reference_from_world is None
                                      else reference_from_world @ kf.world_from_camera)
        fused = fuse_depth_maps(depths, world_from_cameras, _halved(sequence.intrinsics),
                                voxel=0.01)
        if fused.shape[0] > 0:
            metrics.update({f"reconstruction_{k}": v for k, v in
                            reconstruction_metrics(fused, read_point_cloud(cloud_path)).items()})
    return metrics
