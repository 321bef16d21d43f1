"""Type stubs of the compiled engine ``dags_slam._core``."""

import numpy as np
import numpy.typing as npt

__version__: str

def so3_exp(phi: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Rotation matrix (3, 3) exp(phi) of a rotation vector phi (3,)."""

def so3_log(rotation: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Rotation vector (3,) log(R), with norm in [0, pi], of a rotation matrix (3, 3)."""

def se3_exp(xi: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Transform (4, 4) exp(xi) of a twist xi = (rho, phi) (6,), translation first."""

def se3_log(transform: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Twist (6,) log(T), translation first, of a rigid transform (4, 4)."""

def umeyama(
    src: npt.NDArray[np.float64], dst: npt.NDArray[np.float64], with_scale: bool = False
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float]:
    """Least-squares (R, t, s) with dst ~ s R src + t; src, dst are (N, 3), N >= 3.

    Raises ValueError on mismatched shapes, NaN/Inf, coincident or collinear points.
    """

def project_points(
    points_camera: npt.NDArray[np.float64], fx: float, fy: float, cx: float, cy: float
) -> npt.NDArray[np.float64]:
    """Pixels (N, 2) of camera-frame points (N, 3); NaN rows for points with z <= 0."""

def backproject_depth(
    depth: npt.NDArray[np.float32],
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    min_depth: float = 0.0,
    max_depth: float = ...,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]:
    """Camera-frame points (N, 3) and flat pixel indices (N,) of valid depths (H, W) in metres."""
