"""Trajectory accuracy: ATE by the TUM RGB-D protocol and RPE (SPEC, Evaluation).

ATE (``evaluate_ate.py`` of the TUM benchmark): estimate and ground truth are associated one-to-one
by timestamp (|Δt| < ``max_difference`` = 0.02 s, greedy by time difference; see
:func:`dags_slam.datasets.associate`), the estimated positions are aligned to the ground-truth
positions by the least-squares SE(3) transform (Horn/Umeyama, no scale; Sim(3) with
``sim3=True``), and the per-pair translational errors ``||gt_i - (s R est_i + t)||`` are summarised
(RMSE, mean, median, population std, min, max).

RPE (``evaluate_rpe.py``'s definition on the associated pairs): for pairs of associated poses
``(i, j)`` a fixed ``delta`` apart, ``E = (gt_i^-1 gt_j)^-1 (est_i^-1 est_j)``; the translational
error is ``||trans(E)||`` (m) and the rotational error the angle of ``rot(E)`` (degrees). With
``delta_unit="frames"`` ``j = i + delta`` in the associated list; with ``"seconds"``, ``j`` is the
associated pose whose ground-truth stamp is nearest ``t_i + delta``, kept when ``j > i`` and that
stamp is within ``max_difference`` of ``t_i + delta`` (so the end of the trajectory does not
contribute shorter steps). All pairs are used (the TUM script samples 10,000 when there are
more). RPE needs no alignment and is not rescaled in Sim(3) mode.

Inputs are refused rather than scored when they cannot be a camera trajectory: non-finite
values, a coordinate beyond ±1e6 m (:data:`MAX_ABS_COORDINATE`; squared in the alignment it
would overflow or swamp every other pose), or a rotation that is not orthonormal with
determinant +1 (e.g. a quaternion too large to normalise). :func:`read_checked_trajectory` names
the file and line; :func:`ate` / :func:`rpe` name the argument and pose index. A statistic that
still comes out non-finite is an error, never a number in a table.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, Optional, Tuple, Union

import numpy as np

from dags_slam.datasets.association import associate
from dags_slam.datasets.textfiles import read_lines
from dags_slam.datasets.trajectory import read_trajectory
from dags_slam.errors import DatasetError
from dags_slam.eval.alignment import umeyama_alignment

PathLike = Union[str, Path]

MAX_ABS_COORDINATE = 1e6  # metres: no RGB-D trajectory leaves a 1000 km box
ROTATION_TOLERANCE = 1e-6  # max |R^T R - I| entry (TUM's 4-decimal quaternions are normalised)


def error_statistics(errors: np.ndarray) -> Dict[str, float]:
    """RMSE, mean, median, std (population, as numpy and the TUM script), min, max."""
    e = np.asarray(errors, dtype=np.float64)
    return {
        "rmse": float(np.sqrt(np.dot(e, e) / e.size)),
        "mean": float(np.mean(e)),
        "median": float(np.median(e)),
        "std": float(np.std(e)),
        "min": float(np.min(e)),
        "max": float(np.max(e)),
    }


@dataclass
class AteResult:
    """ATE summary (metres) with the per-pair data behind it."""

    pairs: int
    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    scale: float
    sim3: bool
    max_difference: float
    gt_from_est: np.ndarray = field(repr=False)  # 4x4 aligning transform (scale in the 3x3)
    stamps: np.ndarray = field(repr=False)  # ground-truth stamps of the pairs
    errors: np.ndarray = field(repr=False)  # per-pair translational error (m)
    gt_positions: np.ndarray = field(repr=False)
    est_positions_aligned: np.ndarray = field(repr=False)

    def summary(self) -> Dict[str, object]:
        """JSON-ready numbers (no per-pair arrays except the aligning transform)."""
        data = asdict(self)
        for key in ("stamps", "errors", "gt_positions", "est_positions_aligned"):
            del data[key]
        data["gt_from_est"] = self.gt_from_est.tolist()
        return data


@dataclass
class RpeResult:
    """RPE summary: translational statistics (m) and rotational statistics (degrees)."""

    pairs: int
    delta: float
    delta_unit: str
    translation: Dict[str, float]
    rotation_deg: Dict[str, float]
    stamps: np.ndarray = field(repr=False)
    translation_errors: np.ndarray = field(repr=False)
    rotation_errors_deg: np.ndarray = field(repr=False)

    def summary(self) -> Dict[str, object]:
        data = asdict(self)
        for key in ("stamps", "translation_errors", "rotation_errors_deg"):
            del data[key]
        return data


def pose_problem(stamps: np.ndarray, poses: np.ndarray) -> Optional[Tuple[int, str]]:
    """``(index, why)`` of the first pose that cannot be part of a camera trajectory, or None:
    a non-finite stamp or entry, a coordinate beyond :data:`MAX_ABS_COORDINATE`, a rotation
    block that is not orthonormal with determinant +1, or a bottom row other than 0 0 0 1."""
    finite = np.isfinite(stamps) & np.isfinite(poses).all(axis=(1, 2))
    with np.errstate(all="ignore"):
        far = np.abs(poses[:, :3, 3]).max(axis=1, initial=0.0) > MAX_ABS_COORDINATE
        rot = poses[:, :3, :3]
        gram = np.einsum("nji,njk->nik", rot, rot) - np.eye(3)
        orthonormal = np.abs(gram).max(axis=(1, 2), initial=0.0) <= ROTATION_TOLERANCE
        not_rotation = ~(orthonormal & (np.linalg.det(rot) > 0))
        bottom = ~np.all(poses[:, 3, :] == np.array([0.0, 0.0, 0.0, 1.0]), axis=1)
    for index in range(stamps.size):
        if not finite[index]:
            return index, "has a non-finite timestamp or pose value"
        if far[index]:
            coord = float(np.abs(poses[index, :3, 3]).max())
            return index, (f"position coordinate {coord:.6g} m is beyond "
                           f"±{MAX_ABS_COORDINATE:g} m")
        if not_rotation[index]:
            return index, ("rotation is not orthonormal with determinant +1 (a quaternion that "
                           "cannot be normalised?)")
        if bottom[index]:
            return index, "pose matrix bottom row is not 0 0 0 1"
    return None


def _check_poses(name: str, stamps: np.ndarray, poses: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    stamps = np.asarray(stamps, dtype=np.float64).ravel()
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or poses.shape[0] != stamps.size:
        raise ValueError(f"{name}: expected (N,) stamps and (N, 4, 4) poses")
    problem = pose_problem(stamps, poses)
    if problem is not None:
        index, why = problem
        raise ValueError(f"{name}: pose {index} (timestamp {stamps[index]:.6f}) {why}")
    return stamps, poses


def _check_finite(what: str, stats: Dict[str, float]) -> None:
    bad = [k for k, v in stats.items() if not np.isfinite(v)]
    if bad:
        raise DatasetError(
            f"{what}: {', '.join(bad)} came out non-finite (numerically degenerate input)"
        )


def read_checked_trajectory(path: PathLike) -> Tuple[np.ndarray, np.ndarray]:
    """:func:`dags_slam.datasets.read_trajectory` plus the checks of :func:`pose_problem`,
    reported as ``file:line: why`` (:class:`DatasetError`)."""
    stamps, poses = read_trajectory(path)
    problem = pose_problem(stamps, poses)
    if problem is None:
        return stamps, poses
    index, why = problem
    line = "?"
    for number, fields in read_lines(path):  # the line the pose came from (later lines win)
        try:
            if float(fields[0]) == stamps[index]:
                line = str(number)
        except (ValueError, IndexError):
            continue
    raise DatasetError(f"{path}:{line}: pose at timestamp {stamps[index]:.6f} {why}")


def associate_trajectories(
    gt_stamps: np.ndarray, est_stamps: np.ndarray, max_difference: float = 0.02
) -> Tuple[np.ndarray, np.ndarray]:
    """Indices ``(gt_index, est_index)`` of TUM one-to-one associated poses, sorted by time."""
    return associate(gt_stamps, est_stamps, max_difference)


def ate(
    gt_stamps: np.ndarray,
    gt_world_from_camera: np.ndarray,
    est_stamps: np.ndarray,
    est_world_from_camera: np.ndarray,
    max_difference: float = 0.02,
    sim3: bool = False,
) -> AteResult:
    """Absolute trajectory error by the TUM protocol (see the module docstring)."""
    gt_stamps, gt_poses = _check_poses("ground truth", gt_stamps, gt_world_from_camera)
    est_stamps, est_poses = _check_poses("estimate", est_stamps, est_world_from_camera)
    gt_index, est_index = associate_trajectories(gt_stamps, est_stamps, max_difference)
    if gt_index.size < 3:
        raise DatasetError(
            f"ATE needs at least 3 estimated poses within {max_difference} s of a ground-truth "
            f"pose, found {gt_index.size}"
        )
    gt_xyz = gt_poses[gt_index, :3, 3]
    est_xyz = est_poses[est_index, :3, 3]
    scale, rotation, translation = umeyama_alignment(est_xyz, gt_xyz, with_scale=sim3)
    aligned = scale * est_xyz @ rotation.T + translation
    errors = np.linalg.norm(aligned - gt_xyz, axis=1)
    stats = error_statistics(errors)
    _check_finite("ATE", {**stats, "scale": float(scale)})
    gt_from_est = np.eye(4)
    gt_from_est[:3, :3] = scale * rotation
    gt_from_est[:3, 3] = translation
    return AteResult(
        pairs=int(gt_index.size),
        **stats,
        scale=float(scale),
        sim3=sim3,
        max_difference=float(max_difference),
        gt_from_est=gt_from_est,
        stamps=gt_stamps[gt_index],
        errors=errors,
        gt_positions=gt_xyz,
        est_positions_aligned=aligned,
    )


def _relative(poses: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    return np.linalg.inv(poses[i]) @ poses[j]


def rpe(
    gt_stamps: np.ndarray,
    gt_world_from_camera: np.ndarray,
    est_stamps: np.ndarray,
    est_world_from_camera: np.ndarray,
    delta: float = 1,
    delta_unit: str = "frames",
    max_difference: float = 0.02,
) -> RpeResult:
    """Relative pose error over a fixed ``delta`` (see the module docstring)."""
    gt_stamps, gt_poses = _check_poses("ground truth", gt_stamps, gt_world_from_camera)
    est_stamps, est_poses = _check_poses("estimate", est_stamps, est_world_from_camera)
    gt_index, est_index = associate_trajectories(gt_stamps, est_stamps, max_difference)
    gt_assoc = gt_poses[gt_index]
    est_assoc = est_poses[est_index]
    stamps = gt_stamps[gt_index]
    n = stamps.size
    if delta_unit == "frames":
        step = int(delta)
        if step != delta or step < 1:
            raise ValueError(f"delta in frames must be a positive integer, got {delta}")
        first = np.arange(max(n - step, 0))
        second = first + step
    elif delta_unit == "seconds":
        if not delta > 0:
            raise ValueError(f"delta in seconds must be positive, got {delta}")
        target = stamps + delta
        right = np.clip(np.searchsorted(stamps, target), 0, max(n - 1, 0))
        left = np.clip(right - 1, 0, max(n - 1, 0))
        nearest = np.where(np.abs(stamps[left] - target) <= np.abs(stamps[right] - target),
                           left, right)
        first = np.arange(n)
        keep = (nearest > first) & (np.abs(stamps[nearest] - target) < max_difference)
        first, second = first[keep], nearest[keep]
    else:
        raise ValueError(f"delta_unit must be 'frames' or 'seconds', got {delta_unit!r}")
    if first.size == 0:
        raise DatasetError(
            f"RPE: no pose pairs {delta} {delta_unit} apart among {n} associated poses"
        )
    error = np.linalg.inv(_relative(gt_assoc, first, second)) @ _relative(est_assoc, first, second)
    trans = np.linalg.norm(error[:, :3, 3], axis=1)
    cos_angle = np.clip((np.trace(error[:, :3, :3], axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    rot_deg = np.degrees(np.arccos(cos_angle))
    translation, rotation = error_statistics(trans), error_statistics(rot_deg)
    _check_finite("RPE translation", translation)
    _check_finite("RPE rotation", rotation)
    return RpeResult(
        pairs=int(first.size),
        delta=float(delta),
        delta_unit=delta_unit,
        translation=translation,
        rotation_deg=rotation,
        stamps=stamps[first],
        translation_errors=trans,
        rotation_errors_deg=rot_deg,
    )


def ate_from_files(
    gt_path: PathLike, est_path: PathLike, max_difference: float = 0.02, sim3: bool = False
) -> AteResult:
    """:func:`ate` on two TUM trajectory files."""
    gt_stamps, gt_poses = read_checked_trajectory(gt_path)
    est_stamps, est_poses = read_checked_trajectory(est_path)
    return ate(gt_stamps, gt_poses, est_stamps, est_poses, max_difference, sim3)
