"""A rerun recording of a finished :class:`~dags_slam.system.SlamRun` (``dags-slam run
--rerun FILE.rrd``), logged from Python with rerun-sdk after the run so that logging costs the
run nothing.

Timeline ``frame`` (input frame index). Entities:

* ``world/camera``: the estimated camera path (a transform per tracked frame, a pinhole) and
  ``world/trajectory/estimate`` (line strip); with ground truth, ``groundtruth_frame/`` holds
  it beside the ATE-aligned estimate;
* ``world/camera/image/rgb`` and ``.../rendered`` for each keyframe, ``.../dynamic`` its
  instance prior mask where the sequence has generator masks;
* ``world/gaussians``: the map's means coloured by M (blue static → red dynamic);
* ``scheduler/score``, ``scheduler/segment`` per keyframe; ``timing/<stage>_ms`` per frame /
  keyframe.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

from dags_slam.errors import DagsError

PathLike = Union[str, Path]


def _colour_by_m(m: np.ndarray) -> np.ndarray:
    m = np.clip(np.asarray(m, np.float32), 0.0, 1.0)[:, None]
    blue, red = np.array([40, 90, 255], np.float32), np.array([255, 40, 30], np.float32)
    return ((1.0 - m) * blue + m * red).astype(np.uint8)


def log_run(path: PathLike, run, sequence, max_images: int = 60,
            max_gaussians: int = 200_000) -> Path:
    """Writes the recording to ``path`` (module header); ``max_images`` keyframes get
    images (evenly spread)."""
    try:
        import rerun as rr
    except ImportError as exc:  # pragma: no cover - rerun-sdk is a dependency
        raise DagsError("--rerun needs rerun-sdk (pip install rerun-sdk)") from exc
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("dags-slam")
    rec.save(str(path))
    k = sequence.intrinsics
    rec.log("world", rr.ViewCoordinates.RDF, static=True)
    rec.log("world/camera/image", rr.Pinhole(
        focal_length=[float(k.fx), float(k.fy)], principal_point=[float(k.cx), float(k.cy)],
        width=int(k.width), height=int(k.height)), static=True)
    tracked = run.tracked_frames
    if tracked:
        rec.log("world/trajectory/estimate", rr.LineStrips3D(
            [np.stack([f.world_from_camera[:3, 3] for f in tracked])],
            colors=[[30, 120, 255]]), static=True)
    gt = sequence.groundtruth
    if gt is not None and tracked:
        from dags_slam.eval import ate

        result = ate(gt[0], gt[1], run.timestamps, run.world_from_camera)
        # In the ground truth's frame: the estimate after the ATE alignment beside it.
        rec.log("groundtruth_frame/groundtruth", rr.LineStrips3D(
            [result.gt_positions], colors=[[40, 40, 40]]), static=True)
        rec.log("groundtruth_frame/estimate_aligned", rr.LineStrips3D(
            [result.est_positions_aligned], colors=[[30, 120, 255]]), static=True)
    for f in tracked:
        rec.set_time("frame", sequence=int(f.index))
        pose = f.world_from_camera
        rec.log("world/camera", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
        event = run.tracked.get(f.index)
        if event is not None:
            rec.log("timing/tracking_ms", rr.Scalars(float(event["track_ms"])))
    keyframes = run.keyframes
    step = max(1, len(keyframes) // max(max_images, 1))
    poses = {f.index: f.world_from_camera for f in tracked}
    for n, kf in enumerate(keyframes):
        index = int(kf["index"])
        rec.set_time("frame", sequence=index)
        if "mp" in kf:
            mp = kf["mp"]
            rec.log("mp/dynamic_share", rr.Scalars(mp["visible_dynamic"] / max(mp["visible"], 1)))
            rec.log("mp/u_bar", rr.Scalars(float(mp["median_uncertainty"])))
        rec.log("timing/mp_ms", rr.Scalars(float(kf["mp_ms"])))
        if "mapping" in kf:
            rec.log("timing/mapping_ms", rr.Scalars(float(kf["mapping"]["ms"])))
        if n % step == 0 and index in poses:
            frame = sequence[index]
            rec.log("world/camera/image/rgb", rr.Image(frame.rgb))
            out = run.tracker.render(np.linalg.inv(poses[index]), static_only=True)
            rendered = (np.clip(out["color"], 0, 1) * 255 + 0.5).astype(np.uint8)
            rec.log("world/camera/image/rendered", rr.Image(rendered))
            mask = frame.instance_mask
            if mask is not None:
                rec.log("world/camera/image/dynamic", rr.SegmentationImage(mask))
            frame.release()
    for d in run.decisions:
        index = next((int(k["index"]) for k in keyframes if k["keyframe_id"] == d["keyframe"]),
                     None)
        if index is None:
            continue
        rec.set_time("frame", sequence=index)
        rec.log("scheduler/score", rr.Scalars(float(d["score"])))
        rec.log("scheduler/segment", rr.Scalars(1.0 if d["segment"] else 0.0))
    g = run.tracker.gaussian_map()
    if len(g):
        means = np.asarray(g.means)
        m = np.asarray(g.motion_prob)
        keep = slice(None) if len(means) <= max_gaussians else np.linspace(
            0, len(means) - 1, max_gaussians).astype(int)
        rec.log("world/gaussians", rr.Points3D(means[keep], colors=_colour_by_m(m[keep]),
                                               radii=0.004), static=True)
    rec.flush()
    return path
