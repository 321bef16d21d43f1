"""Numeric edge cases of the rasteriser through the Python API: Gaussians far larger than the
image (the determinant of their screen covariance overflows f32), the documented input bounds,
CPU and wgpu agreement on both, and a silent stderr on wgpu without ``XDG_RUNTIME_DIR``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dags_slam
from dags_slam import raster

# Subprocesses import the package this test imports (site-packages in CI, python/ with PYTHONPATH).
PACKAGE_PATH = str(Path(dags_slam.__file__).resolve().parents[1])


REPO = Path(__file__).resolve().parents[2]
W, H = 16, 12


def one_gaussian(log_scale: float, z: float = 0.5) -> dict[str, np.ndarray]:
    return {
        "means": np.array([[0.0, 0.0, z]]),
        "log_scales": np.full((1, 3), log_scale),
        "quats": np.array([[1.0, 0.0, 0.0, 0.0]]),
        "opacity_logits": np.array([0.0]),
        "sh": np.zeros((1, 1, 3)),
    }


CAMERA = {"fx": 20.0, "fy": 20.0, "cx": 8.0, "cy": 6.0, "width": W, "height": H,
          "world_from_camera": np.eye(4)}


def wgpu_or_skip():
    try:
        return raster.backend_name("wgpu")
    except ValueError as e:
        pytest.skip(f"no wgpu backend here: {e}")


@pytest.mark.parametrize("log_scale", [10.0, 15.0, 19.0, 20.0])
def test_large_gaussians_cover_the_image(log_scale):
    # sigma = e^log_scale metres at 0.5 m: exp(-0.5 d^T S'^-1 d) = 1 to f32 precision, so the
    # analytic alpha is the opacity sigmoid(0) = 0.5 on every pixel (log_scale 10 and 20 alike;
    # 20 takes the scaled-determinant path).
    out = raster.render(one_gaussian(log_scale), CAMERA, "cpu")
    np.testing.assert_allclose(out["alpha"], 0.5, atol=1e-5)
    np.testing.assert_allclose(out["depth"], 0.25, atol=1e-5)


@pytest.mark.parametrize("log_scale", [20.5, 30.0, 88.0])
def test_log_scales_beyond_the_bound_are_refused(log_scale):
    with pytest.raises(ValueError, match=r"gaussians.log_scales\[0\]: .* exceeds the largest"):
        raster.render(one_gaussian(log_scale), CAMERA, "cpu")


def test_huge_upstream_gradients_are_refused_and_bounded_ones_stay_finite():
    g = one_gaussian(-1.0, z=2.0)
    big = {"color": np.full((H, W, 3), 1e10), "depth": np.full((H, W), -1e10)}
    out = raster.render_backward(g, CAMERA, big, "cpu")
    assert all(np.all(np.isfinite(v)) for v in out.values())
    with pytest.raises(ValueError, match=r"grads.color\[0\]: \|3e38\| exceeds"):
        raster.render_backward(g, CAMERA, {"color": np.full((H, W, 3), 3e38)}, "cpu")


@pytest.mark.parametrize("log_scale", [-30.0, 0.0, 10.0, 19.5])
def test_wgpu_agrees_with_cpu_on_large_and_tiny_gaussians(log_scale):
    wgpu_or_skip()
    g = one_gaussian(log_scale)
    cpu = raster.render(g, CAMERA, "cpu")
    gpu = raster.render(g, CAMERA, "wgpu")
    for key in ("color", "depth", "alpha", "gaussian_weight"):
        np.testing.assert_allclose(gpu[key], cpu[key], rtol=1e-4, atol=1e-5)
    grads = {"color": np.full((H, W, 3), 0.3), "alpha": np.full((H, W), -0.2)}
    gc = raster.render_backward(g, CAMERA, grads, "cpu")
    gg = raster.render_backward(g, CAMERA, grads, "wgpu")
    for key in ("opacity_logits", "sh"):
        np.testing.assert_allclose(gg[key], gc[key], rtol=1e-3, atol=1e-5)
    with pytest.raises(ValueError, match=r"gaussians.log_scales\[0\]"):
        raster.render(one_gaussian(30.0), CAMERA, "wgpu")


@pytest.mark.parametrize("xdg", [None, "", "relative/dir", "/nonexistent/xdg"])
def test_wgpu_prints_nothing_without_a_usable_runtime_dir(xdg):
    wgpu_or_skip()
    env = {k: v for k, v in os.environ.items() if k != "XDG_RUNTIME_DIR"}
    if xdg is not None:
        env["XDG_RUNTIME_DIR"] = xdg
    env["PYTHONPATH"] = PACKAGE_PATH + os.pathsep + env.get("PYTHONPATH", "")
    lists = {k: v.tolist() for k, v in one_gaussian(-1.0).items()}
    script = (
        "import numpy as np\n"
        "from dags_slam import raster\n"
        f"g = {{k: np.array(v) for k, v in {lists!r}.items()}}\n"
        "cam = dict(fx=20.0, fy=20.0, cx=8.0, cy=6.0, width=16, height=12,"
        " world_from_camera=np.eye(4))\n"
        "for _ in range(3):\n"
        "    raster.render(g, cam, 'wgpu')\n"
        "print('rendered')\n"
    )
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "rendered"
    assert "XDG_RUNTIME_DIR" not in done.stderr
    assert done.stderr == "", done.stderr
