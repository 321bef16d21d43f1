"""Differentiable Gaussian rasteriser (SPEC, Rasteriser) from the Rust core.

``render`` draws Gaussians with EWA splatting (0.3 px low-pass, 16x16 tiles, per-tile depth
order, alpha clamp 0.99, skip alpha < 1/255, stop before T < 1e-4) and returns colour,
accumulated depth ``D_acc = sum w_i z_i`` (expected depth is ``depth / alpha`` where
``alpha > 0``), alpha ``A = sum w_i`` and the static weight ``sum (w_i / A)(1 - M_i)`` (1 where
A = 0). ``render_backward`` returns the gradients of a loss given its gradients with respect
to colour, depth and alpha; the pose gradient is for the left perturbation
``camera_from_world <- exp(xi) camera_from_world`` with ``xi = (rho, phi)``, translation first.

Gaussian parameters follow SPEC conventions: ``means`` (N, 3) world coordinates,
``log_scales`` (N, 3), ``quats`` (N, 4) as (w, x, y, z) (normalised inside),
``opacity_logits`` (N,), ``sh`` (N, K, 3) with K = 1, 4, 9 or 16 (degree 0 colour is
``0.5 + C0 * sh[:, 0]``, the INRIA convention) and ``motion_prob`` (N,) in [0, 1] (optional,
default 0). The camera is a dict ``fx fy cx cy width height world_from_camera`` (4x4).

The compiled core is imported on first use, so this module imports without it.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ["backend_name", "render", "render_backward"]

GAUSSIAN_KEYS = ("means", "log_scales", "quats", "opacity_logits", "sh", "motion_prob")
GRAD_KEYS = ("color", "depth", "alpha")
CAMERA_KEYS = ("fx", "fy", "cx", "cy", "width", "height", "world_from_camera")


def _core() -> Any:
    from dags_slam import _core

    return _core


def _float_array(name: str, value: Any, dtype: type) -> np.ndarray:
    arr = np.asarray(value)
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name}: expected a numeric array, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr, dtype=dtype)


def _check_gaussian_keys(gaussians: Any, kind: str = "arrays") -> None:
    """A dict with SPEC's Gaussian keys (``motion_prob`` optional), else ``ValueError``."""
    if not isinstance(gaussians, Mapping):
        raise ValueError(f"gaussians: expected a dict of {kind}, got {type(gaussians).__name__}")
    unknown = set(gaussians) - set(GAUSSIAN_KEYS)
    if unknown:
        raise ValueError(f"gaussians: unknown keys {sorted(unknown)}; expected {GAUSSIAN_KEYS}")
    missing = [k for k in GAUSSIAN_KEYS[:-1] if k not in gaussians]
    if missing:
        raise ValueError(f"gaussians: missing keys {missing}")


def _gaussians(gaussians: Mapping[str, Any]) -> dict[str, np.ndarray]:
    _check_gaussian_keys(gaussians)
    return {k: _float_array(f"gaussians['{k}']", v, np.float32) for k, v in gaussians.items()}


def _camera(camera: Mapping[str, Any]) -> dict[str, Any]:
    if not isinstance(camera, Mapping):
        raise ValueError(f"camera: expected a dict, got {type(camera).__name__}")
    missing = [k for k in CAMERA_KEYS if k not in camera]
    if missing:
        raise ValueError(f"camera: missing keys {missing}")
    out = {k: camera[k] for k in CAMERA_KEYS}
    for k in ("fx", "fy", "cx", "cy", "width", "height"):
        value = np.asarray(out[k])
        if value.size != 1 or not (
            np.issubdtype(value.dtype, np.floating) or np.issubdtype(value.dtype, np.integer)
        ):
            raise ValueError(f"camera['{k}']: expected one number, got {value.dtype} {value.shape}")
        out[k] = float(value.item())
    out["world_from_camera"] = _float_array(
        "camera['world_from_camera']", out["world_from_camera"], np.float64
    )
    return out


def render(
    gaussians: Mapping[str, Any], camera: Mapping[str, Any], backend: str = "auto"
) -> dict[str, np.ndarray]:
    """Render Gaussians; returns float32 ``color`` (H, W, 3), ``depth`` (D_acc), ``alpha`` and
    ``static_weight`` (H, W), and ``gaussian_weight`` (N,) (summed blending weight per
    Gaussian).

    ``backend`` is ``"auto"`` (GPU when available, else CPU with one log line), ``"cpu"`` or
    ``"wgpu"`` (an error when no GPU backend is available). Bad shapes, dtypes, NaN/Inf values
    or a non-rigid pose raise ``ValueError`` naming the field.
    """
    return _core().raster_render(_gaussians(gaussians), _camera(camera), backend)


def render_backward(
    gaussians: Mapping[str, Any],
    camera: Mapping[str, Any],
    grads: Mapping[str, Any],
    backend: str = "auto",
) -> dict[str, np.ndarray]:
    """Gradients of a loss L given ``grads`` = dL/d(``color`` (H, W, 3), ``depth`` (H, W),
    ``alpha`` (H, W)); missing keys are zero (``static_weight`` carries no gradient).

    Returns float32 arrays keyed like ``gaussians`` (``motion_prob`` is all zero: it is state,
    not optimised), ``means2d`` (N, 2) (dL/d projected mean, pixels) and ``pose`` (6,), the
    gradient for the left perturbation of camera_from_world, translation first.
    """
    if not isinstance(grads, Mapping):
        raise ValueError(f"grads: expected a dict of arrays, got {type(grads).__name__}")
    unknown = set(grads) - set(GRAD_KEYS)
    if unknown:
        raise ValueError(
            f"grads: unknown keys {sorted(unknown)}; expected {GRAD_KEYS} "
            "(static_weight has no gradient)"
        )
    g = {k: _float_array(f"grads['{k}']", v, np.float32) for k, v in grads.items()}
    return _core().raster_render_backward(_gaussians(gaussians), _camera(camera), g, backend)


def backend_name(backend: str = "auto") -> str:
    """The backend ``backend`` resolves to on this machine: ``"cpu"`` or ``"wgpu"``."""
    return _core().raster_backend_name(backend)
