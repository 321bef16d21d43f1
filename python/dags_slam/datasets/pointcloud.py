"""``x y z`` float32 point clouds in PLY (SPEC: ``static_cloud.ply``), ASCII or binary.

Read and written by the Rust core (:mod:`dags_slam.io`, the ``ply-rs-bw`` crate): reading
takes the ``x y z`` of the ``vertex`` element (float or double, in any encoding) and skips
every other property and element. Bad files raise :class:`dags_slam.errors.DatasetError`
naming the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

from dags_slam import io as ply_io
from dags_slam.errors import DatasetError

PathLike = Union[str, Path]


def write_point_cloud(path: PathLike, points: np.ndarray, binary: bool = True) -> None:
    """Write (N, 3) points as a PLY with float32 ``x y z`` (binary little endian or ASCII).

    Non-finite coordinates raise ``ValueError`` (the reader would refuse them); a path that
    cannot be written raises ``OSError``.
    """
    pts = np.asarray(points, dtype=np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    ply_io.write_point_cloud(path, pts, "binary_little_endian" if binary else "ascii")


def read_point_cloud(path: PathLike) -> np.ndarray:
    """Read the vertex positions of a PLY file as (N, 3) float64 (the file's values as
    float32: double coordinates are rounded to float32)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: point cloud file not found")
    try:
        points = ply_io.read_point_cloud(path)
    except (ValueError, OSError) as err:
        raise DatasetError(str(err)) from err
    return points.astype(np.float64)
