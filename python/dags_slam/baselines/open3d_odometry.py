"""Open3D's frame-to-frame RGB-D odometry as a baseline trajectory (docs/baselines.md).

What it computes: for every frame k after the first, Open3D's
``o3d.pipelines.odometry.compute_rgbd_odometry`` between frame k (source) and the last frame
read before it (target) with the hybrid photometric + geometric Jacobian
(``RGBDOdometryJacobianFromHybridTerm``), Open3D's default ``OdometryOption`` (image pyramid of
20 / 10 / 5 iterations, depth 0–4 m, depth difference 0.03 m) and the sequence's pinhole
intrinsics. Its result ``T`` maps source-camera points into the target camera
(``previous_camera_from_camera``); the poses are chained
``world_from_camera[k] = world_from_camera[k - 1] @ T``, the world being the first camera. The
initial guess of each call is the previous frame's relative motion (constant velocity; the
identity for the second frame).

Frames come from the project's reader (:func:`dags_slam.datasets.open_sequence`, the sequence
object ``dags-slam run`` uses): colour as uint8 RGB, depth in float32 metres (the reader has
applied the sequence's depth scale, so Open3D gets ``depth_scale=1``) and undistorted images
with their camera for distorted sequences. Open3D converts the colour to intensity itself.

A frame on which Open3D reports failure keeps the constant-velocity prediction
(``world_from_camera[k - 1] @`` the previous relative motion, which also stays the motion
guess for the next frame): it is ``lost`` in ``frames.tsv`` and not written to the trajectory,
the project's rule for guessed poses (:mod:`dags_slam.frames`). A frame that cannot be read
stops the run (``on_bad_frame="stop"``, :class:`OdometryStopped` carrying what was computed) or
is ``skipped`` (``"skip"``; the next frame is then matched against the last one read).

With an instance prior (a :class:`~dags_slam.semantics.base.Segmenter`), every frame is
segmented and the pixels of its instances get depth 0 before odometry (:func:`mask_depth`):
Open3D ignores pixels without depth, so the masked people take part in neither term
("Open3D + masks"). Without one it is the plain static-world baseline.

Open3D is imported on first use (:func:`import_open3d`); a missing install is a
:class:`~dags_slam.errors.DagsError` naming ``pip install open3d-cpu`` and the system library
``libusb-1.0-0`` its wheel links against.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional

import numpy as np

from dags_slam.errors import DagsError
from dags_slam.frames import FrameRecord, TrackedFrames, status_counts

#: metrics.json ``method`` of this baseline.
METHOD = "open3d-odometry"
LOST_NOTE = "Open3D odometry failed: constant-velocity prediction kept (not in the trajectory)"
INSTALL_HINT = ("pip install open3d-cpu (or pip install 'dags-slam[baselines]'); its wheel also "
                "needs the system library libusb-1.0-0 (apt-get install libusb-1.0-0)")


def import_open3d():
    """The ``open3d`` module, or a :class:`DagsError` saying how to install it."""
    try:
        import open3d
    except (ImportError, OSError) as exc:  # not installed, or libusb-1.0.so.0 missing
        raise DagsError(f"the Open3D baseline needs Open3D, which cannot be imported ({exc}): "
                        f"{INSTALL_HINT}") from exc
    return open3d


def open3d_version() -> Optional[str]:
    """The installed Open3D distribution's version without importing it (None: none)."""
    from importlib import metadata

    for name in ("open3d-cpu", "open3d"):
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return None


def mask_depth(depth: np.ndarray, mask: Optional[np.ndarray]) -> np.ndarray:
    """A copy of ``depth`` (H, W) with 0 wherever ``mask`` (H, W) bool is set (``mask`` None:
    the depth unchanged)."""
    depth = np.asarray(depth, dtype=np.float32)
    if mask is None:
        return depth
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != depth.shape:
        raise ValueError(f"mask shape {mask.shape} does not match the depth {depth.shape}")
    return np.where(mask, np.float32(0.0), depth).astype(np.float32)


@dataclass
class OdometryStep:
    """One ``compute_rgbd_odometry`` call: frame ``index`` against frame ``target``."""

    index: int
    target: int
    success: bool
    #: ``previous_camera_from_camera`` chained into the pose: Open3D's on success, else the
    #: constant-velocity prediction.
    relative: np.ndarray = field(repr=False)
    #: The initial guess handed to Open3D (the previous step's ``relative``).
    initial: np.ndarray = field(repr=False)
    odometry_ms: float = 0.0


@dataclass
class OdometryResult(TrackedFrames):
    """A run of the Open3D odometry over a sequence (module docstring).

    ``frames`` has one :class:`~dags_slam.frames.FrameRecord` per input frame (poses on the
    tracked ones only), ``steps`` one :class:`OdometryStep` per odometry call, ``chained`` the
    pose of every frame read (predictions of lost frames included), by frame index.
    """

    sequence: str
    frames: List[FrameRecord] = field(default_factory=list)
    steps: List[OdometryStep] = field(default_factory=list)
    chained: Dict[int, np.ndarray] = field(default_factory=dict, repr=False)
    wall_s: float = 0.0
    masked: bool = False  #: an instance prior masked the depth
    segmentation_calls: int = 0
    segmentation_ms: List[float] = field(default_factory=list, repr=False)
    masked_share: List[float] = field(default_factory=list, repr=False)  #: per frame read

    @property
    def failures(self) -> int:
        """Odometry calls Open3D reported as failed (frames ``lost``)."""
        return sum(not s.success for s in self.steps)

    @property
    def tracked_share(self) -> float:
        return len(self.tracked) / len(self.frames) if self.frames else 0.0

    @property
    def fps(self) -> float:
        return len(self.frames) / self.wall_s if self.wall_s > 0 else 0.0

    def counts(self) -> Dict[str, int]:
        """Frames per ``frames.tsv`` status."""
        return status_counts(self.frames)

    def latency_ms(self) -> Dict[str, float]:
        """Mean ms per frame of the odometry call (``tracking_ms``) and, with a prior, of the
        segmentation (``segmentation_ms``)."""
        out: Dict[str, float] = {}
        if self.steps:
            out["tracking_ms"] = float(np.mean([s.odometry_ms for s in self.steps]))
        if self.segmentation_ms:
            out["segmentation_ms"] = float(np.mean(self.segmentation_ms))
        return out

    def write(self, trajectory) -> Any:
        """The tracked frames' TUM trajectory and ``frames.tsv`` beside it
        (:func:`dags_slam.frames.write_run`); returns the ``frames.tsv`` path."""
        from dags_slam.frames import write_run

        return write_run(trajectory, self.frames)


class OdometryStopped(DagsError):
    """A frame could not be read and the run stopped there (``on_bad_frame="stop"``);
    ``result`` holds everything computed before it."""

    def __init__(self, message: str, result: OdometryResult) -> None:
        super().__init__(message)
        self.result = result


def _rgbd(o3d, rgb: np.ndarray, depth: np.ndarray):
    """An Open3D RGBDImage (intensity + depth in metres) of one frame; ``depth_trunc`` is set
    out of the way, so the OdometryOption's depth range is the only limit."""
    color = o3d.geometry.Image(np.ascontiguousarray(rgb, dtype=np.uint8))
    depth_image = o3d.geometry.Image(np.ascontiguousarray(depth, dtype=np.float32))
    return o3d.geometry.RGBDImage.create_from_color_and_depth(
        color, depth_image, depth_scale=1.0, depth_trunc=1.0e6, convert_rgb_to_intensity=True)


def run_open3d_odometry(sequence, segmenter=None, limit: Optional[int] = None,
                        on_bad_frame: str = "stop",
                        progress: Optional[Callable[[int, str], None]] = None,
                        warn: Optional[Callable[[str], None]] = None,
                        result: Optional[OdometryResult] = None) -> OdometryResult:
    """Open3D RGB-D odometry over ``sequence`` (a :class:`dags_slam.datasets.Sequence`), the
    first ``limit`` frames (all when None), with the depth of ``segmenter``'s instances
    masked when one is given (module docstring). ``progress(index, status)`` is called after
    each frame. ``result`` (filled in place, also when Ctrl-C ends the loop: the frames not
    reached are then ``skipped``) lets the caller keep what was computed."""
    if on_bad_frame not in ("stop", "skip"):
        raise ValueError(f"on_bad_frame must be 'stop' or 'skip', got {on_bad_frame!r}")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ValueError(f"limit must be a positive integer or None, got {limit!r}")
    if len(sequence) == 0:
        raise DagsError(f"{sequence.path}: no frames")
    o3d = import_open3d()
    odometry = o3d.pipelines.odometry
    camera = sequence.intrinsics
    intrinsic = o3d.camera.PinholeCameraIntrinsic(int(camera.width), int(camera.height),
                                                  float(camera.fx), float(camera.fy),
                                                  float(camera.cx), float(camera.cy))
    jacobian = odometry.RGBDOdometryJacobianFromHybridTerm()
    option = odometry.OdometryOption()
    if result is None:
        result = OdometryResult(sequence=str(sequence.path))
    result.sequence, result.masked = str(sequence.path), segmenter is not None
    count = len(sequence) if limit is None else min(limit, len(sequence))
    previous = None  # (index, RGBDImage) of the last frame read
    motion = np.eye(4)  # previous_camera_from_camera of the last step
    start = time.perf_counter()
    try:
        for index in range(count):
            frame = sequence[index]
            try:
                rgb = frame.rgb
                depth = frame.depth
                mask = None
                if segmenter is not None:
                    segmented = segmenter.segment_frame(frame, index=index)
                    result.segmentation_calls += 1
                    result.segmentation_ms.append(segmented.elapsed_ms)
                    mask = segmented.union_mask()
                    result.masked_share.append(float(np.mean(mask)) if mask.size else 0.0)
                image = _rgbd(o3d, rgb, mask_depth(depth, mask))
            except (DagsError, ValueError) as exc:
                if on_bad_frame == "stop":
                    result.frames.append(FrameRecord(index, frame.timestamp, frame.rgb_path.name,
                                                     "skipped", f"bad frame, run stopped: {exc}"))
                    for later in range(index + 1, count):
                        other = sequence[later]
                        result.frames.append(FrameRecord(
                            later, other.timestamp, other.rgb_path.name, "skipped",
                            f"not reached: run stopped at frame {index}"))
                    raise OdometryStopped(f"frame {index}: {exc} (run stopped; --on-bad-frame "
                                          "skip would skip it)", result) from exc
                result.frames.append(FrameRecord(index, frame.timestamp, frame.rgb_path.name,
                                                 "skipped", str(exc)))
                if warn is not None:
                    warn(f"frame {index} skipped: {exc}")
                frame.release()
                if progress is not None:
                    progress(index, "skipped")
                continue
            if previous is None:
                pose = np.eye(4)
                status, note = "tracked", ""
            else:
                target, target_image = previous
                initial = motion.copy()
                began = time.perf_counter()
                success, transform, _info = odometry.compute_rgbd_odometry(
                    image, target_image, intrinsic, initial, jacobian, option)
                elapsed = 1000.0 * (time.perf_counter() - began)
                if success:
                    motion = np.asarray(transform, dtype=np.float64)
                pose = result.chained[target] @ motion
                result.steps.append(OdometryStep(index, target, bool(success), motion.copy(),
                                                 initial, elapsed))
                status, note = ("tracked", "") if success else ("lost", LOST_NOTE)
            result.chained[index] = pose
            result.frames.append(FrameRecord(index, frame.timestamp, frame.rgb_path.name, status,
                                             note, pose if status == "tracked" else None))
            previous = (index, image)
            frame.release()
            if progress is not None:
                progress(index, status)
    except KeyboardInterrupt:
        for later in range(len(result.frames), count):
            other = sequence[later]
            result.frames.append(FrameRecord(later, other.timestamp, other.rgb_path.name,
                                             "skipped", "not reached: run interrupted"))
        raise
    finally:
        result.wall_s = time.perf_counter() - start
    return result


def odometry_metrics(result: OdometryResult, sequence, warn=None) -> Dict[str, Any]:
    """``metrics.json`` of an odometry run: the key names of ``dags-slam run`` where they apply
    (``dags_slam.run_outputs.METRIC_KEYS``), the ATE computed as ``run_outputs`` does (the
    evaluation toolkit's :func:`~dags_slam.eval.ate` on the tracked frames against the
    sequence's ground truth), plus ``ate_std_cm`` (standard deviation of the per-pose
    translational error), ``method``, ``odometry_failures`` and ``masked_pixels_share``."""
    from dags_slam.run_outputs import peak_rss_mb

    m: Dict[str, Any] = {
        "method": METHOD,
        "sequence": str(sequence.path),
        "frames": len(result.frames),
        "frames_tracked": len(result.tracked),
        "tracked_share": result.tracked_share,
        "mode": "deterministic",
        "wall_s": result.wall_s,
        "fps": result.fps,
        "latency_ms": result.latency_ms(),
        "segmentation_calls": result.segmentation_calls,
        "odometry_failures": result.failures,
        "peak_rss_mb": peak_rss_mb(),
    }
    if result.masked_share:
        m["masked_pixels_share"] = float(np.mean(result.masked_share))
    version = open3d_version()
    if version is not None:
        m["open3d_version"] = version
    gt = sequence.groundtruth
    if gt is not None and result.tracked:
        from dags_slam.eval import ate

        try:
            ate_ = ate(gt[0], gt[1], result.timestamps, result.world_from_camera)
        except DagsError as exc:
            if warn is not None:
                warn(f"no ATE: {exc}")
        else:
            m.update(ate_rmse_cm=100 * ate_.rmse, ate_mean_cm=100 * ate_.mean,
                     ate_max_cm=100 * ate_.max, ate_std_cm=100 * ate_.std,
                     ate_pairs=ate_.pairs)
    return m
