"""dags_slam.raster through the compiled core: analytic values, finite differences of the
gradients (float32, so tolerances are those of single precision) and input validation."""

from __future__ import annotations

import numpy as np
import pytest

import dags_slam._core  # noqa: E402, F401  (a missing compiled core must fail, not skip)
import dags_slam.raster as raster  # noqa: E402

SH_C0 = 0.28209479177387814


def camera(width=24, height=20, f=30.0, world_from_camera=None):
    return {
        "fx": f,
        "fy": f * 1.05,
        "cx": width * 0.48,
        "cy": height * 0.52,
        "width": width,
        "height": height,
        "world_from_camera": np.eye(4) if world_from_camera is None else world_from_camera,
    }


def wide_scene(degree=1):
    """Three Gaussians much larger than the image: no pixel is near a cut-off, so the render
    is smooth in every parameter."""
    k = (degree + 1) ** 2
    rng = np.random.default_rng(3)
    sh = rng.uniform(-0.3, 0.3, (3, k, 3))
    sh[:, 0] = [[0.4, -0.2, 0.1], [-0.5, 0.3, 0.8], [0.1, 0.1, -0.6]]
    return {
        "means": np.array([[0.1, -0.1, 2.0], [-0.2, 0.15, 2.5], [0.05, 0.0, 3.0]]),
        "log_scales": np.array([[0.3, 0.5, 0.4], [0.6, 0.2, 0.5], [0.8, 0.7, 0.9]]),
        "quats": np.array([[0.9, 0.1, 0.3, -0.2], [0.3, -0.5, 0.2, 0.6], [1.0, 0, 0, 0]]),
        "opacity_logits": np.array([0.2, -0.3, 1.0]),
        "sh": sh,
        "motion_prob": np.array([0.3, 0.9, 0.0]),
    }


def nearby_pose():
    from dags_slam.geometry import se3_exp

    return se3_exp(np.array([0.02, -0.01, 0.03, 0.01, -0.02, 0.015]))


@pytest.mark.parametrize("logit", [-2.0, 0.0, 1.5, 8.0])
def test_centre_pixel_of_isotropic_gaussian_is_analytic(logit):
    cam = {
        "fx": 50.0,
        "fy": 50.0,
        "cx": 10.0,
        "cy": 7.0,
        "width": 21,
        "height": 15,
        "world_from_camera": np.eye(4),
    }
    f_dc = np.array([0.3, -0.1, 0.7])
    g = {
        "means": [[0.0, 0.0, 2.0]],
        "log_scales": np.full((1, 3), np.log(0.05)),
        "quats": [[1.0, 0.0, 0.0, 0.0]],
        "opacity_logits": [logit],
        "sh": f_dc.reshape(1, 1, 3),
        "motion_prob": [0.25],
    }
    out = raster.render(g, cam, backend="cpu")
    alpha = min(0.99, 1.0 / (1.0 + np.exp(-logit)))
    assert out["color"].shape == (15, 21, 3) and out["color"].dtype == np.float32
    assert out["alpha"].shape == (15, 21) and out["depth"].dtype == np.float32
    np.testing.assert_allclose(out["alpha"][7, 10], alpha, rtol=1e-5)
    np.testing.assert_allclose(out["depth"][7, 10], 2.0 * alpha, rtol=1e-5)
    np.testing.assert_allclose(out["color"][7, 10], alpha * (0.5 + SH_C0 * f_dc), rtol=1e-5)
    np.testing.assert_allclose(out["static_weight"][7, 10], 0.75, rtol=1e-5)
    # One pixel right: variance (f s / z)^2 + 0.3 px^2 (the low-pass).
    var = (50.0 * 0.05 / 2.0) ** 2 + 0.3
    expected = min(0.99, 1.0 / (1.0 + np.exp(-logit)) * np.exp(-0.5 / var))
    np.testing.assert_allclose(out["alpha"][7, 11], expected, rtol=1e-5)
    assert out["alpha"][0, 0] == 0.0 and out["static_weight"][0, 0] == 1.0
    np.testing.assert_allclose(out["gaussian_weight"][0], out["alpha"].sum(), rtol=1e-5)


def loss_and_grads(seed, shape):
    rng = np.random.default_rng(seed)
    h, w = shape
    return {
        "color": rng.uniform(-1, 1, (h, w, 3)),
        "depth": rng.uniform(-1, 1, (h, w)),
        "alpha": rng.uniform(-1, 1, (h, w)),
    }


def loss(g, cam, weights):
    out = raster.render(g, cam, backend="cpu")
    return sum(float(np.sum(out[k].astype(np.float64) * weights[k])) for k in weights)


def test_gradients_match_finite_differences_through_the_binding():
    cam = camera(world_from_camera=nearby_pose())
    g = wide_scene(degree=1)
    weights = loss_and_grads(5, (cam["height"], cam["width"]))
    grads = raster.render_backward(g, cam, weights, backend="cpu")
    assert set(grads) >= {
        "means",
        "log_scales",
        "quats",
        "opacity_logits",
        "sh",
        "motion_prob",
        "pose",
    }
    assert grads["sh"].shape == (3, 4, 3) and grads["pose"].shape == (6,)
    assert np.all(grads["motion_prob"] == 0.0)
    h = 2e-3  # float32 renders: central differences with a step well above rounding noise
    for key in ("means", "log_scales", "quats", "opacity_logits", "sh"):
        base = np.asarray(g[key], dtype=np.float64)
        numeric = np.zeros(base.size)
        for j in range(base.size):
            plus, minus = base.copy().ravel(), base.copy().ravel()
            plus[j] += h
            minus[j] -= h
            gp = dict(g, **{key: plus.reshape(base.shape)})
            gm = dict(g, **{key: minus.reshape(base.shape)})
            numeric[j] = (loss(gp, cam, weights) - loss(gm, cam, weights)) / (2 * h)
        analytic = grads[key].astype(np.float64).ravel()
        scale = np.abs(numeric).max()
        assert scale > 1e-3, key
        np.testing.assert_allclose(analytic, numeric, atol=1e-2 * scale, err_msg=key)
    from dags_slam.geometry import se3_exp

    wfc = cam["world_from_camera"]
    numeric = np.zeros(6)
    for j in range(6):
        xi = np.zeros(6)
        xi[j] = h
        # camera_from_world <- exp(xi) camera_from_world, i.e. world_from_camera <- wfc exp(-xi).
        cp = dict(cam, world_from_camera=wfc @ se3_exp(-xi))
        cm = dict(cam, world_from_camera=wfc @ se3_exp(xi))
        numeric[j] = (loss(g, cp, weights) - loss(g, cm, weights)) / (2 * h)
    np.testing.assert_allclose(
        grads["pose"], numeric, atol=1e-2 * np.abs(numeric).max(), err_msg="pose"
    )


def test_missing_grad_keys_are_zero():
    cam = camera()
    g = wide_scene(degree=0)
    weights = loss_and_grads(1, (cam["height"], cam["width"]))
    only_alpha = raster.render_backward(g, cam, {"alpha": weights["alpha"]}, backend="cpu")
    full_zero = raster.render_backward(
        g, cam, {"alpha": weights["alpha"], "color": np.zeros((20, 24, 3))}, backend="cpu"
    )
    np.testing.assert_array_equal(only_alpha["means"], full_zero["means"])
    assert np.all(only_alpha["sh"] == 0.0)  # colour has no gradient, so neither has SH
    assert np.abs(only_alpha["means"]).max() > 0


def test_zero_gaussians_render_an_empty_image():
    g = {
        "means": np.zeros((0, 3)),
        "log_scales": np.zeros((0, 3)),
        "quats": np.zeros((0, 4)),
        "opacity_logits": np.zeros(0),
        "sh": np.zeros((0, 1, 3)),
        "motion_prob": np.zeros(0),
    }
    out = raster.render(g, camera(), backend="cpu")
    assert np.all(out["alpha"] == 0) and np.all(out["static_weight"] == 1)
    grads = raster.render_backward(g, camera(), {}, backend="cpu")
    assert grads["means"].shape == (0, 3) and np.all(grads["pose"] == 0)


def test_bad_inputs_raise_value_errors_naming_the_field():
    cam = camera()
    good = wide_scene()
    cases = [
        (dict(good, means=good["means"][:, :2]), "means"),
        (dict(good, quats=good["quats"][:2]), "quats"),
        (dict(good, sh=np.zeros((3, 5, 3))), "sh"),
        (dict(good, means=np.where(np.eye(3, dtype=bool), np.nan, good["means"])), "means"),
        (dict(good, log_scales=np.full((3, 3), np.inf)), "log_scales"),
        (dict(good, opacity_logits=np.array(["a", "b", "c"])), "opacity_logits"),
        (dict(good, motion_prob=np.array([0.1, 2.0, 0.3])), "motion_prob"),
        ({k: v for k, v in good.items() if k != "sh"}, "sh"),
        (dict(good, colour=np.zeros(3)), "colour"),
    ]
    for g, field in cases:
        with pytest.raises(ValueError, match=field):
            raster.render(g, cam, backend="cpu")
    with pytest.raises(ValueError, match="world_from_camera"):
        raster.render(good, dict(cam, world_from_camera=np.diag([1.0, 1.0, 2.0, 1.0])), "cpu")
    with pytest.raises(ValueError, match="width"):
        raster.render(good, dict(cam, width=0), "cpu")
    with pytest.raises(ValueError, match="fx"):
        raster.render(good, {k: v for k, v in cam.items() if k != "fx"}, "cpu")
    with pytest.raises(ValueError, match="static_weight"):
        raster.render_backward(good, cam, {"static_weight": np.zeros((20, 24))}, "cpu")
    with pytest.raises(ValueError, match="depth"):
        raster.render_backward(good, cam, {"depth": np.zeros((20, 23))}, "cpu")
    with pytest.raises(ValueError, match="backend"):
        raster.render(good, cam, backend="cuda")


def test_auto_backend_resolves_and_wgpu_is_an_error_when_absent():
    name = raster.backend_name("auto")
    assert name in ("cpu", "wgpu")
    g, cam = wide_scene(), camera()
    auto = raster.render(g, cam)
    if name == "cpu":
        np.testing.assert_array_equal(auto["color"], raster.render(g, cam, "cpu")["color"])
        with pytest.raises(ValueError, match="unavailable"):
            raster.render(g, cam, backend="wgpu")
