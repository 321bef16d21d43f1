"""dags_slam.raster with backend="wgpu" against backend="cpu" through the Python binding:
forward outputs and every gradient of a random scene agree (float32 tolerances).

The wgpu backend must be present (lavapipe in CI): without an adapter these tests fail,
unless DAGS_REQUIRE_GPU=0 (developer machines without Vulkan), where they are skipped."""

from __future__ import annotations

import os

import numpy as np
import pytest

import dags_slam._core  # noqa: E402, F401  (a missing compiled core must fail, not skip)
import dags_slam.raster as raster  # noqa: E402


@pytest.fixture(scope="module")
def wgpu_available():
    try:
        name = raster.backend_name("wgpu")
    except ValueError as error:
        if os.environ.get("DAGS_REQUIRE_GPU") == "0":
            pytest.skip(f"no wgpu adapter and DAGS_REQUIRE_GPU=0: {error}")
        pytest.fail(f"the wgpu backend is required (set DAGS_REQUIRE_GPU=0 to skip): {error}")
    assert name == "wgpu"
    return True


def random_scene(n=400, degree=1, seed=0):
    rng = np.random.default_rng(seed)
    k = (degree + 1) ** 2
    depth = rng.uniform(0.8, 4.0, n)
    u = rng.uniform(-0.2, 1.2, n) * 64
    v = rng.uniform(-0.2, 1.2, n) * 48
    f = 60.0
    means = np.stack([(u - 32) / f * depth, (v - 24) / f * depth, depth], axis=1)
    return {
        "means": means.astype(np.float32),
        "log_scales": rng.uniform(np.log(0.01), np.log(0.2), (n, 3)).astype(np.float32),
        "quats": rng.uniform(-1, 1, (n, 4)).astype(np.float32) + 0.01,
        "opacity_logits": rng.uniform(-2, 4, n).astype(np.float32),
        "sh": rng.uniform(-0.5, 0.5, (n, k, 3)).astype(np.float32),
        "motion_prob": rng.uniform(0, 1, n).astype(np.float32),
    }


def camera():
    world_from_camera = np.eye(4)
    world_from_camera[:3, 3] = [0.02, -0.03, 0.01]
    return {
        "fx": 60.0,
        "fy": 61.0,
        "cx": 31.7,
        "cy": 24.2,
        "width": 64,
        "height": 48,
        "world_from_camera": world_from_camera,
    }


def test_forward_outputs_agree(wgpu_available):
    g, cam = random_scene(), camera()
    cpu = raster.render(g, cam, backend="cpu")
    gpu = raster.render(g, cam, backend="wgpu")
    assert cpu["alpha"].max() > 0.5, "the scene covers the image"
    for key in ("color", "depth", "alpha", "static_weight"):
        assert gpu[key].shape == cpu[key].shape
        assert gpu[key].dtype == np.float32
        np.testing.assert_allclose(gpu[key], cpu[key], atol=5e-4, rtol=1e-4, err_msg=key)


def test_gradients_agree(wgpu_available):
    g, cam = random_scene(seed=1), camera()
    rng = np.random.default_rng(2)
    grads = {
        "color": rng.uniform(-1, 1, (48, 64, 3)).astype(np.float32),
        "depth": rng.uniform(-0.3, 0.3, (48, 64)).astype(np.float32),
        "alpha": rng.uniform(-1, 1, (48, 64)).astype(np.float32),
    }
    cpu = raster.render_backward(g, cam, grads, backend="cpu")
    gpu = raster.render_backward(g, cam, grads, backend="wgpu")
    for key in ("means", "log_scales", "quats", "opacity_logits", "sh", "pose"):
        scale = float(np.abs(cpu[key]).max())
        assert scale > 0, f"{key} gradient is not all zero"
        np.testing.assert_allclose(gpu[key], cpu[key], atol=1e-5 + 2e-3 * scale, err_msg=key)


def test_auto_picks_wgpu_when_an_adapter_exists(wgpu_available):
    assert raster.backend_name("auto") == "wgpu"
