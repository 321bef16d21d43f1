"""Rigid-body geometry from the Rust core (SO(3)/SE(3) maps, alignment, projection).

Conventions follow SPEC: twists are ``(rho, phi)`` with translation first, transforms are 4x4
matrices named by what they map (``world_from_camera``), cameras use the OpenCV frame.
"""

from __future__ import annotations

from dags_slam._core import (
    backproject_depth,
    project_points,
    se3_exp,
    se3_log,
    so3_exp,
    so3_log,
    umeyama,
)

__all__ = [
    "backproject_depth",
    "project_points",
    "se3_exp",
    "se3_log",
    "so3_exp",
    "so3_log",
    "umeyama",
]
