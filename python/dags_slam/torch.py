"""Differentiable rendering for PyTorch: ``render`` as a ``torch.autograd.Function`` over the
Rust rasteriser's forward pass and its ``render_backward`` (SPEC, Rasteriser; the same
EWA splatting as :func:`dags_slam.raster.render`). It runs without CUDA: tensors live on the
CPU, and the rasteriser is the CPU or the wgpu backend.

Install with ``pip install dags-slam[torch]``; the core package does not depend on torch.

Gaussians are a dict of float32 CPU tensors with SPEC's layout (``dags_slam.raster`` names
the keys): ``means`` (N, 3), ``log_scales`` (N, 3), ``quats`` (N, 4) as (w, x, y, z),
``opacity_logits`` (N,), ``sh`` (N, K, 3) and optionally ``motion_prob`` (N,). Gradients
reach each of them that ``requires_grad``. ``motion_prob`` is state, not a parameter: colour,
depth and alpha do not depend on it, so its gradient is zero, and ``static_weight`` (the one
output it changes) carries no gradient, as in ``render_backward``.

``pose_delta`` is a (6,) twist ``xi = (rho, phi)``, translation first, that moves the camera
by the left perturbation ``camera_from_world <- exp(xi) camera_from_world`` (SPEC's
convention). The rasteriser's pose gradient is the one of a perturbation at the moved pose;
at ``xi != 0`` it is mapped to ``d/d xi`` through the SE(3) left Jacobian
(``exp(xi + e) = exp(J_l(xi) e) exp(xi)`` to first order), so optimising ``pose_delta`` is
exact for any ``xi``, not only at 0.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional

import numpy as np

try:
    import torch
except ImportError as exc:  # torch is an optional extra
    raise ImportError(
        "dags_slam.torch needs PyTorch: pip install 'dags-slam[torch]' (or any torch >= 2.1)"
    ) from exc

from dags_slam import raster

__all__ = ["render", "se3_left_jacobian"]

OUTPUT_KEYS = ("color", "depth", "alpha", "static_weight", "gaussian_weight")
FLOAT_OR_INT = (torch.float16, torch.bfloat16, torch.float32, torch.float64, torch.int32,
                torch.int64)


def _hat(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def se3_left_jacobian(xi: np.ndarray, terms: int = 40) -> np.ndarray:
    """The 6x6 left Jacobian of SE(3) at the twist ``xi = (rho, phi)``: the series
    ``sum_n ad(xi)^n / (n + 1)!`` with ``ad(xi) = [[phi^, rho^], [0, phi^]]``. The series is an
    entire function; 40 terms reach float64 precision for rotations up to several radians."""
    xi = np.asarray(xi, dtype=np.float64).reshape(6)
    ad = np.zeros((6, 6))
    ad[:3, :3] = _hat(xi[3:])
    ad[:3, 3:] = _hat(xi[:3])
    ad[3:, 3:] = _hat(xi[3:])
    jac = np.eye(6)
    term = np.eye(6)
    for n in range(1, terms):
        term = term @ ad / (n + 1)
        jac = jac + term
    return jac


def _check_tensor(name: str, value: Any, dtypes: tuple) -> torch.Tensor:
    if not isinstance(value, torch.Tensor):
        raise ValueError(f"{name}: expected a torch.Tensor, got {type(value).__name__}")
    if value.device.type != "cpu":
        raise ValueError(
            f"{name}: expected a CPU tensor, got one on {value.device} (the renderer runs "
            "without CUDA: move it with .cpu())"
        )
    if value.dtype not in dtypes:
        wanted = " or ".join(str(d).replace("torch.", "") for d in dtypes)
        raise ValueError(f"{name}: expected a {wanted} tensor, got {value.dtype}")
    return value


def _contiguous(tensors) -> list:
    """Tensors whose ``.numpy()`` shares their memory: a copy only where one is not contiguous
    (or carries a lazy negation / conjugation)."""
    return [t.detach().resolve_conj().resolve_neg().contiguous() for t in tensors]


def _camera_dict(camera: Mapping[str, Any]) -> dict[str, Any]:
    if not isinstance(camera, Mapping):
        raise ValueError(f"camera: expected a dict, got {type(camera).__name__}")
    plain = {}
    for key, value in camera.items():
        if isinstance(value, torch.Tensor):
            if value.requires_grad:
                raise ValueError(
                    f"camera['{key}']: the camera is not differentiable; optimise the pose "
                    "through pose_delta"
                )
            _check_tensor(f"camera['{key}']", value, FLOAT_OR_INT)
            value = value.detach().to(torch.float64).numpy()
        plain[key] = value
    return raster._camera(plain)


class _Render(torch.autograd.Function):
    """Forward: the rasteriser. Backward: ``render_backward`` at the same inputs, read again
    from the saved tensors (so an in-place change in between raises torch's error instead of
    giving the gradients of other values)."""

    @staticmethod
    def forward(ctx, keys, camera, backend, xi, pose_delta, *tensors):
        arrays = dict(zip(keys, (a.numpy() for a in _contiguous(tensors))))
        outputs = raster._core().raster_render(arrays, camera, backend)
        ctx.save_for_backward(*tensors)
        ctx.keys, ctx.camera, ctx.backend, ctx.xi = keys, camera, backend, xi
        ctx.pose_dtype = None if pose_delta is None else pose_delta.dtype
        result = tuple(torch.from_numpy(outputs[k]) for k in OUTPUT_KEYS)
        ctx.mark_non_differentiable(result[3], result[4])
        return result

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_color, grad_depth, grad_alpha, _grad_static, _grad_weight):
        arrays = dict(zip(ctx.keys, (a.numpy() for a in _contiguous(ctx.saved_tensors))))
        grads = {}
        for key, g in (("color", grad_color), ("depth", grad_depth), ("alpha", grad_alpha)):
            if g is not None:
                grads[key] = g.to(torch.float32).contiguous().numpy()
        param = raster._core().raster_render_backward(arrays, ctx.camera, grads, ctx.backend)
        pose_grad = None
        if ctx.xi is not None and ctx.needs_input_grad[4]:
            pose = se3_left_jacobian(ctx.xi).T @ param["pose"].astype(np.float64)
            pose_grad = torch.from_numpy(pose).to(ctx.pose_dtype)
        per_tensor = [
            torch.from_numpy(param[k]) if ctx.needs_input_grad[5 + i] else None
            for i, k in enumerate(ctx.keys)
        ]
        return (None, None, None, None, pose_grad, *per_tensor)


def render(
    gaussians: Mapping[str, torch.Tensor],
    camera: Mapping[str, Any],
    pose_delta: Optional[torch.Tensor] = None,
    backend: str = "auto",
) -> dict[str, torch.Tensor]:
    """Render Gaussians differentiably; returns float32 tensors keyed like
    :func:`dags_slam.raster.render`: ``color`` (H, W, 3), ``depth`` (``D_acc = sum w_i z_i``),
    ``alpha`` (H, W), and, without gradient, ``static_weight`` (H, W) and ``gaussian_weight``
    (N,).

    ``gaussians`` is a dict of float32 CPU tensors (module docstring); ``camera`` is the dict of
    ``dags_slam.raster`` (``fx fy cx cy width height world_from_camera``; numbers, arrays or CPU
    tensors). ``pose_delta`` is an optional (6,) float32 or float64 CPU tensor, the twist
    applied as ``camera_from_world <- exp(pose_delta) camera_from_world``; it gets a gradient
    when it requires one. ``backend`` is ``"auto"``, ``"cpu"`` or ``"wgpu"`` as in
    ``dags_slam.raster.render``. Wrong devices, dtypes, shapes or NaN values raise
    ``ValueError`` naming the field.
    """
    raster._check_gaussian_keys(gaussians, "tensors")
    for key, value in gaussians.items():
        _check_tensor(f"gaussians['{key}']", value, (torch.float32,))
    cam = _camera_dict(camera)
    xi = None
    if pose_delta is not None:
        _check_tensor("pose_delta", pose_delta, (torch.float32, torch.float64))
        if tuple(pose_delta.shape) != (6,):
            raise ValueError(f"pose_delta: expected shape (6,), got {tuple(pose_delta.shape)}")
        xi = pose_delta.detach().to(torch.float64).numpy()
        if not np.all(np.isfinite(xi)):
            raise ValueError("pose_delta: contains NaN or Inf")
        from dags_slam.geometry import se3_exp

        # camera_from_world <- exp(xi) camera_from_world  <=>  world_from_camera exp(-xi).
        cam["world_from_camera"] = cam["world_from_camera"] @ se3_exp(-xi)
    keys = tuple(gaussians)
    outputs = _Render.apply(keys, cam, backend, xi, pose_delta, *(gaussians[k] for k in keys))
    return dict(zip(OUTPUT_KEYS, outputs))
