"""PLY files through the Rust core (``dags_core::io::ply``, the ``ply-rs-bw`` crate).

The Gaussian map is stored in the INRIA 3DGS layout (SPEC, File formats), one ``vertex`` per
Gaussian with float properties, in this order::

    x y z nx ny nz f_dc_0 f_dc_1 f_dc_2 f_rest_0 .. f_rest_{3(K-1)-1}
    opacity scale_0 scale_1 scale_2 rot_0 rot_1 rot_2 rot_3 motion_prob

``opacity`` is the logit, ``scale_*`` are log-scales, ``rot_*`` the quaternion (w, x, y, z),
``nx ny nz`` zeros, and ``f_rest`` is channel-major: ``f_rest[c * (K - 1) + k - 1]`` holds SH
coefficient ``k >= 1`` of colour channel ``c`` (``sh[:, k, c]``). ``motion_prob`` (M in [0, 1])
is this project's addition: 3DGS viewers ignore it, and files without it read as M = 0.

``read_ply`` returns, and ``write_ply`` takes, the dict of float32 arrays that
:func:`dags_slam.raster.render` takes (``means`` (N, 3), ``log_scales`` (N, 3), ``quats``
(N, 4), ``opacity_logits`` (N,), ``sh`` (N, K, 3) with K = 1, 4, 9 or 16, ``motion_prob``
(N,)). float32 values round-trip exactly. ``read_point_cloud`` / ``write_point_cloud`` handle
plain ``x y z`` clouds as (N, 3) float32.

Errors name the file: ``FileNotFoundError`` / ``PermissionError`` / ``OSError`` when it cannot
be opened, read or written, ``ValueError`` for malformed content (not a PLY file, no ``vertex``
element, a missing property, an ``f_rest`` count that is no SH degree, truncated data, NaN)
or bad arrays.
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Union

import numpy as np

__all__ = ["ENCODINGS", "read_ply", "write_ply", "read_point_cloud", "write_point_cloud"]

PathLike = Union[str, os.PathLike]

#: Payload encodings the writers accept (``binary_little_endian`` is what 3DGS writes).
ENCODINGS = ("binary_little_endian", "binary_big_endian", "ascii")


def _core() -> Any:
    from dags_slam import _core

    return _core


def _encoding(encoding: str) -> str:
    if encoding not in ENCODINGS:
        raise ValueError(f"encoding: expected one of {ENCODINGS}, got {encoding!r}")
    return encoding


def read_ply(path: PathLike) -> dict[str, np.ndarray]:
    """Read a Gaussian map PLY (INRIA 3DGS layout, ascii or binary, float or double
    properties; ``motion_prob`` optional) into the dict ``dags_slam.raster.render`` takes."""
    return _core().read_ply(os.fspath(path))


def write_ply(
    path: PathLike, gaussians: Mapping[str, Any], encoding: str = "binary_little_endian"
) -> None:
    """Write Gaussians (the ``dags_slam.raster.render`` dict; any float dtype, converted to
    float32; ``motion_prob`` optional, written as 0) as an INRIA 3DGS PLY plus ``motion_prob``.

    Bad keys, shapes, NaN/Inf values or ``motion_prob`` outside [0, 1] raise ``ValueError``
    before the file is created.
    """
    from dags_slam.raster import _gaussians

    _core().write_ply(os.fspath(path), _gaussians(gaussians), _encoding(encoding))


def read_point_cloud(path: PathLike) -> np.ndarray:
    """The ``x y z`` (float or double) of every vertex of a PLY file as (N, 3) float32; other
    properties and elements are skipped."""
    return _core().read_points_ply(os.fspath(path))


def write_point_cloud(path: PathLike, points: Any, encoding: str = "binary_little_endian") -> None:
    """Write (N, 3) points (converted to float32) as a PLY with ``float x y z``."""
    pts = np.asarray(points)
    if not (np.issubdtype(pts.dtype, np.floating) or np.issubdtype(pts.dtype, np.integer)):
        raise ValueError(f"points: expected a numeric array, got dtype {pts.dtype}")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    pts = np.ascontiguousarray(pts, dtype=np.float32)
    _core().write_points_ply(os.fspath(path), pts, _encoding(encoding))
