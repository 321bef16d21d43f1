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

# --- raster -------------------------------------------------------------------------------

def raster_render(
    gaussians: dict[str, npt.NDArray[np.float32]],
    camera: dict[str, object],
    backend: str = "auto",
) -> dict[str, npt.NDArray[np.float32]]:
    """Render float32 Gaussians; keys color (H,W,3), depth, alpha, static_weight (H,W),
    gaussian_weight (N,). Use dags_slam.raster.render, which converts dtypes."""

def raster_render_backward(
    gaussians: dict[str, npt.NDArray[np.float32]],
    camera: dict[str, object],
    grads: dict[str, npt.NDArray[np.float32]],
    backend: str = "auto",
) -> dict[str, npt.NDArray[np.float32]]:
    """Parameter gradients (keyed like gaussians, plus means2d (N,2) and pose (6,)) given
    output gradients color/depth/alpha (missing = zero)."""

def raster_backend_name(backend: str = "auto") -> str:
    """The backend a choice resolves to: "cpu" or "wgpu"."""
