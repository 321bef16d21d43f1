"""TUM trajectory files: ``timestamp tx ty tz qx qy qz qw`` per line, ``world_from_camera``.

The quaternion is scalar-last (Hamilton, as TUM and ``scipy.spatial.transform.Rotation``
store it); it is normalised on reading (TUM files print 4 decimals). Lines are returned sorted by
timestamp; when a timestamp repeats, the later line wins, as in the TUM tools (which key a
dictionary by stamp): the real fr2/desk and fr3/walking_static ground truths repeat a stamp.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Tuple, Union

import numpy as np
from scipy.spatial.transform import Rotation

from dags_slam.datasets.textfiles import parse_float, read_lines
from dags_slam.errors import DatasetError

PathLike = Union[str, Path]

_FIELDS = ("timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw")


def read_trajectory(path: PathLike) -> Tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory: ``(timestamps (N,), world_from_camera (N, 4, 4))``, float64.

    Raises :class:`DatasetError` naming the file and line for a missing file, a line without
    exactly 8 numbers, a zero quaternion, or a file without poses.
    """
    path = Path(path)
    stamps = []
    values = []
    for line, fields in read_lines(path):
        if len(fields) != 8:
            raise DatasetError(
                f"{path}:{line}: expected 8 fields 'timestamp tx ty tz qx qy qz qw', "
                f"got {len(fields)}"
            )
        row = [parse_float(path, line, f, name) for f, name in zip(fields, _FIELDS)]
        if math.hypot(*row[4:]) < 1e-6:  # hypot scales: no overflow for huge components
            raise DatasetError(f"{path}:{line}: quaternion has zero length")
        stamps.append(row[0])
        values.append(row[1:])
    if not stamps:
        raise DatasetError(f"{path}: no poses in trajectory file")
    stamps_arr = np.asarray(stamps, dtype=np.float64)
    values_arr = np.asarray(values, dtype=np.float64)
    # Sort by stamp; for equal stamps keep the last line in file order (TUM dictionary semantics).
    order = np.lexsort((-np.arange(stamps_arr.size), stamps_arr))
    stamps_sorted = stamps_arr[order]
    first_of_run = np.ones(stamps_sorted.size, dtype=bool)
    first_of_run[1:] = stamps_sorted[1:] != stamps_sorted[:-1]
    order = order[first_of_run]
    return stamps_arr[order], poses_from_tum(values_arr[order])


def poses_from_tum(values: np.ndarray) -> np.ndarray:
    """(N, 7) rows ``tx ty tz qx qy qz qw`` → (N, 4, 4) homogeneous transforms."""
    values = np.asarray(values, dtype=np.float64).reshape(-1, 7)
    poses = np.tile(np.eye(4), (values.shape[0], 1, 1))
    poses[:, :3, :3] = Rotation.from_quat(values[:, 3:]).as_matrix()
    poses[:, :3, 3] = values[:, :3]
    return poses


def tum_from_poses(world_from_camera: np.ndarray) -> np.ndarray:
    """(N, 4, 4) transforms → (N, 7) rows ``tx ty tz qx qy qz qw`` (qw ≥ 0)."""
    poses = np.asarray(world_from_camera, dtype=np.float64).reshape(-1, 4, 4)
    quats = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
    quats[quats[:, 3] < 0] *= -1.0
    return np.concatenate([poses[:, :3, 3], quats], axis=1)


def write_trajectory(path: PathLike, timestamps: np.ndarray, world_from_camera: np.ndarray) -> None:
    """Write a TUM trajectory file (stamp with 6 decimals, pose values with 9)."""
    stamps = np.asarray(timestamps, dtype=np.float64).ravel()
    poses = np.asarray(world_from_camera, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"world_from_camera must have shape (N, 4, 4), got {poses.shape}")
    if poses.shape[0] != stamps.size:
        raise ValueError(f"{stamps.size} timestamps but {poses.shape[0]} poses")
    if not (np.all(np.isfinite(stamps)) and np.all(np.isfinite(poses))):
        raise ValueError("timestamps and poses must be finite")
    rows = tum_from_poses(poses)
    with Path(path).open("w", encoding="utf-8") as out:
        out.write("# timestamp tx ty tz qx qy qz qw\n")
        for stamp, row in zip(stamps, rows):
            out.write(f"{stamp:.6f} " + " ".join(f"{v:.9f}" for v in row) + "\n")
