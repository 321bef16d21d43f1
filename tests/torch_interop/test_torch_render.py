"""dags_slam.torch.render: the autograd Function against the bare binding (exact), against
finite differences (float32 renders: smooth parameters by relative error, means and the pose
by cosine, since the renderer cuts Gaussians at 3 sigma), fitting a scene and a pose with
torch.optim.Adam, and input validation. Needs torch (`pip install dags-slam[torch]`); CI runs
this directory in its own step, after the rest of the suite has run without torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import dags_slam._core  # noqa: F401  (a missing compiled core must fail, not skip)
from dags_slam import raster
from dags_slam import torch as dtorch
from dags_slam.geometry import se3_exp

KEYS = ("means", "log_scales", "quats", "opacity_logits", "sh")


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


def wide_scene():
    """Three Gaussians much larger than the image (degree-1 SH): no pixel is near a cut-off,
    so the render is smooth in every parameter."""
    rng = np.random.default_rng(3)
    sh = rng.uniform(-0.3, 0.3, (3, 4, 3))
    sh[:, 0] = [[0.4, -0.2, 0.1], [-0.5, 0.3, 0.8], [0.1, 0.1, -0.6]]
    return {
        "means": np.array([[0.1, -0.1, 2.0], [-0.2, 0.15, 2.5], [0.05, 0.0, 3.0]]),
        "log_scales": np.array([[0.3, 0.5, 0.4], [0.6, 0.2, 0.5], [0.8, 0.7, 0.9]]),
        "quats": np.array([[0.9, 0.1, 0.3, -0.2], [0.3, -0.5, 0.2, 0.6], [1.0, 0, 0, 0]]),
        "opacity_logits": np.array([0.2, -0.3, 1.0]),
        "sh": sh,
        "motion_prob": np.array([0.3, 0.9, 0.0]),
    }


def random_scene(n, seed, spread=(0.6, 0.45), depth=(1.8, 2.4)):
    rng = np.random.default_rng(seed)
    return {
        "means": np.c_[
            rng.uniform(-spread[0], spread[0], n),
            rng.uniform(-spread[1], spread[1], n),
            rng.uniform(*depth, n),
        ],
        "log_scales": rng.uniform(np.log(0.04), np.log(0.12), (n, 3)),
        "quats": rng.normal(size=(n, 4)),
        "opacity_logits": rng.uniform(0.5, 3.0, n),
        "sh": rng.uniform(-1.2, 1.2, (n, 1, 3)),
    }


def tensors(scene, requires_grad=True):
    return {
        k: torch.tensor(v, dtype=torch.float32, requires_grad=requires_grad and k != "motion_prob")
        for k, v in scene.items()
    }


def upstream(seed, h, w):
    rng = np.random.default_rng(seed)
    return {
        "color": rng.uniform(-1, 1, (h, w, 3)).astype(np.float32),
        "depth": rng.uniform(-1, 1, (h, w)).astype(np.float32),
        "alpha": rng.uniform(-1, 1, (h, w)).astype(np.float32),
    }


def weighted_loss(out, weights):
    return sum((out[k] * torch.from_numpy(weights[k])).sum() for k in weights)


def test_gradients_equal_render_backward_exactly():
    cam = camera(world_from_camera=se3_exp(np.array([0.02, -0.01, 0.03, 0.01, -0.02, 0.015])))
    scene = wide_scene()
    g = tensors(scene)
    pose_delta = torch.zeros(6, dtype=torch.float32, requires_grad=True)
    weights = upstream(5, cam["height"], cam["width"])
    out = dtorch.render(g, cam, pose_delta=pose_delta, backend="cpu")
    weighted_loss(out, weights).backward()

    bare = raster.render_backward(scene, cam, weights, backend="cpu")
    forward = raster.render(scene, cam, backend="cpu")
    for key in ("color", "depth", "alpha", "static_weight", "gaussian_weight"):
        np.testing.assert_array_equal(out[key].detach().numpy(), forward[key], err_msg=key)
    for key in KEYS:
        np.testing.assert_array_equal(g[key].grad.numpy(), bare[key], err_msg=key)
    # At pose_delta = 0 the left Jacobian is the identity.
    np.testing.assert_array_equal(pose_delta.grad.numpy(), bare["pose"])
    assert g["motion_prob"].grad is None


def numeric_gradient(f, base, h):
    base = np.asarray(base, dtype=np.float64)
    out = np.zeros(base.size)
    for j in range(base.size):
        plus, minus = base.ravel().copy(), base.ravel().copy()
        plus[j] += h
        minus[j] -= h
        out[j] = (f(plus.reshape(base.shape)) - f(minus.reshape(base.shape))) / (2 * h)
    return out


def cosine(a, b):
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


@pytest.mark.parametrize("scene_kind", ["wide", "small"])
def test_gradients_agree_with_finite_differences(scene_kind):
    # A camera away from the identity: there a left and a right perturbation differ, so the
    # test tells on which side pose_delta is composed.
    away = se3_exp(np.array([0.1, -0.05, 0.1, 0.15, -0.1, 0.2]))
    if scene_kind == "wide":
        scene = wide_scene()
        cam = camera(world_from_camera=away)
    else:
        # Gaussians of a few pixels, some near the 3-sigma cut-off: relative errors only for the
        # parameters that do not move the footprint's support.
        scene = random_scene(12, seed=4, spread=(0.4, 0.3))
        scene["motion_prob"] = np.full(12, 0.5)
        cam = camera(width=32, height=24, f=40.0, world_from_camera=away)
    xi0 = np.array([0.01, -0.02, 0.015, 0.02, -0.01, 0.03])  # a non-zero pose_delta
    weights = upstream(7, cam["height"], cam["width"])
    g = tensors(scene)
    pose_delta = torch.tensor(xi0, dtype=torch.float64, requires_grad=True)
    out = dtorch.render(g, cam, pose_delta=pose_delta, backend="cpu")
    assert (out["gaussian_weight"] > 0).sum() >= (3 if scene_kind == "wide" else 8)
    weighted_loss(out, weights).backward()

    def loss_of(params, xi):
        with torch.no_grad():
            out = dtorch.render(
                tensors(params, requires_grad=False),
                cam,
                pose_delta=torch.tensor(xi, dtype=torch.float64),
                backend="cpu",
            )
        return sum(float(np.sum(out[k].numpy().astype(np.float64) * weights[k])) for k in weights)

    h = 2e-3
    for key in KEYS:
        numeric = numeric_gradient(
            lambda v, key=key: loss_of(dict(scene, **{key: v}), xi0), scene[key], h
        )
        analytic = g[key].grad.numpy().astype(np.float64).ravel()
        assert np.abs(numeric).max() > 1e-3, key
        scale = np.abs(numeric).max()
        smooth = key in ("opacity_logits", "sh") or scene_kind == "wide"
        if key == "means":
            assert cosine(analytic, numeric) > 0.99, key
        elif smooth:
            np.testing.assert_allclose(analytic, numeric, atol=1e-2 * scale, err_msg=key)
        else:
            # Scales and rotations move a small footprint's 3-sigma edge: a pixel crossing it
            # is a jump in the loss that a few finite-difference entries see and the analytic
            # gradient does not; the jumps inflate those entries, so the tolerance is scaled by
            # the analytic gradient and most entries must agree.
            agree = np.abs(analytic - numeric) <= 2e-2 * np.abs(analytic).max()
            assert agree.mean() >= 0.8, key
    numeric = numeric_gradient(lambda xi: loss_of(scene, xi), xi0, h)
    analytic = pose_delta.grad.numpy()
    assert cosine(analytic, numeric) > (0.999 if scene_kind == "wide" else 0.99)
    if scene_kind == "wide":
        np.testing.assert_allclose(analytic, numeric, atol=1e-2 * np.abs(numeric).max())


def test_left_jacobian_maps_a_twist_increment_to_a_left_perturbation():
    rng = np.random.default_rng(0)
    for _ in range(5):
        xi = rng.normal(size=6) * np.r_[0.3, 0.3, 0.3, 1.0, 1.0, 1.0]
        eps = rng.normal(size=6) * 1e-6
        jac = dtorch.se3_left_jacobian(xi)
        np.testing.assert_allclose(se3_exp(xi + eps), se3_exp(jac @ eps) @ se3_exp(xi), atol=1e-11)
    np.testing.assert_array_equal(dtorch.se3_left_jacobian(np.zeros(6)), np.eye(6))


def psnr(a, b):
    return float(-10 * np.log10(np.mean((np.clip(a, 0, 1) - np.clip(b, 0, 1)) ** 2)))


@pytest.mark.parametrize("seed", [1, 2])
def test_adam_fits_a_perturbed_scene_to_its_target(seed):
    cam = camera(width=64, height=48, f=60.0)
    cam["fy"], cam["cx"], cam["cy"] = 60.0, 32.0, 24.0
    truth = random_scene(80, seed)
    target = dtorch.render(tensors(truth, requires_grad=False), cam, backend="cpu")
    rng = np.random.default_rng(seed + 100)
    noise = {"means": 0.02, "log_scales": 0.2, "quats": 0.1, "opacity_logits": 0.5, "sh": 0.2}
    params = tensors({k: v + rng.normal(0, noise[k], v.shape) for k, v in truth.items()})
    lrs = {"means": 2e-3, "log_scales": 1e-2, "quats": 1e-2, "opacity_logits": 5e-2, "sh": 2e-2}
    opt = torch.optim.Adam([{"params": [params[k]], "lr": lrs[k]} for k in KEYS])
    start = None
    for _ in range(300):
        out = dtorch.render(params, cam, backend="cpu")
        if start is None:
            start = psnr(out["color"].detach().numpy(), target["color"].numpy())
        loss = ((out["color"] - target["color"]) ** 2).mean()
        loss = loss + 0.1 * ((out["depth"] - target["depth"]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    final = dtorch.render(params, cam, backend="cpu")
    end = psnr(final["color"].detach().numpy(), target["color"].numpy())
    assert start < 30.0  # the perturbation is visible
    assert end >= 35.0, (start, end)


def pose_error(world_from_camera, truth):
    e = np.linalg.inv(truth) @ world_from_camera
    angle = np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1)))
    return float(np.linalg.norm(e[:3, 3])), float(angle)


@pytest.mark.parametrize("seed", [0, 3])
def test_adam_on_pose_delta_recovers_a_2cm_2deg_offset(seed):
    scene = random_scene(600, seed, spread=(1.2, 0.9), depth=(1.6, 2.6))
    g = tensors(scene, requires_grad=False)
    truth = se3_exp(np.array([0.05, -0.02, 0.01, 0.02, 0.03, -0.01]))
    cam = camera(width=64, height=48, f=60.0, world_from_camera=truth)
    cam["fy"], cam["cx"], cam["cy"] = 60.0, 32.0, 24.0
    target = dtorch.render(g, cam, backend="cpu")
    rng = np.random.default_rng(seed + 10)
    direction, axis = rng.normal(size=3), rng.normal(size=3)
    offset = np.r_[
        0.02 * direction / np.linalg.norm(direction), np.radians(2.0) * axis / np.linalg.norm(axis)
    ]
    # camera_from_world = exp(offset) camera_from_world_true.
    start = dict(cam, world_from_camera=truth @ se3_exp(-offset))
    t0, r0 = pose_error(start["world_from_camera"], truth)
    assert abs(t0 - 0.02) < 2e-3 and abs(r0 - 2.0) < 0.2
    xi = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([xi], lr=5e-3)
    for _ in range(300):
        out = dtorch.render(g, start, pose_delta=xi, backend="cpu")
        loss = ((out["color"] - target["color"]) ** 2).mean()
        loss = loss + ((out["depth"] - target["depth"]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    recovered = start["world_from_camera"] @ se3_exp(-xi.detach().numpy())
    t, r = pose_error(recovered, truth)
    assert t < 1e-3 and r < 0.05, (t, r)


def test_non_contiguous_tensors_render_as_their_contiguous_copies():
    scene = wide_scene()
    g = tensors(scene, requires_grad=False)
    g["means"] = torch.tensor(scene["means"].T.copy(), dtype=torch.float32).t()
    assert not g["means"].is_contiguous()
    a = dtorch.render(g, camera(), backend="cpu")["color"]
    b = dtorch.render(tensors(scene, requires_grad=False), camera(), backend="cpu")["color"]
    assert torch.equal(a, b)


def test_motion_prob_gets_zero_gradient_and_static_weight_none():
    scene = wide_scene()
    g = tensors(scene)
    g["motion_prob"].requires_grad_(True)
    out = dtorch.render(g, camera(), backend="cpu")
    assert not out["static_weight"].requires_grad and not out["gaussian_weight"].requires_grad
    out["color"].sum().backward()
    assert torch.equal(g["motion_prob"].grad, torch.zeros(3))


def test_bad_inputs_raise_value_errors_naming_the_field():
    scene = wide_scene()
    cam = camera()

    def with_(key, value):
        g = tensors(scene, requires_grad=False)
        g[key] = value
        return g

    cases = [
        (with_("means", torch.tensor(scene["means"], dtype=torch.float64)),
         "gaussians['means']: expected a float32 tensor, got torch.float64"),
        (with_("sh", torch.zeros(3, 4, 3, device="meta")), "CPU tensor"),
        (with_("quats", scene["quats"]), "torch.Tensor"),
        (with_("opacity_logits", torch.zeros(4)), "opacity"),
        (with_("log_scales", torch.full((3, 3), float("nan"))), "log_scales"),
    ]
    for g, text in cases:
        with pytest.raises(ValueError, match=text.replace("[", r"\[").replace("]", r"\]")):
            dtorch.render(g, cam, backend="cpu")
    g = tensors(scene, requires_grad=False)
    with pytest.raises(ValueError, match="pose_delta: expected shape"):
        dtorch.render(g, cam, pose_delta=torch.zeros(4))
    with pytest.raises(ValueError, match="pose_delta: expected a float32 or float64"):
        dtorch.render(g, cam, pose_delta=torch.zeros(6, dtype=torch.int64))
    with pytest.raises(ValueError, match="pose_delta: contains NaN"):
        dtorch.render(g, cam, pose_delta=torch.full((6,), float("nan")))
    with pytest.raises(ValueError, match="pose_delta: expected a CPU tensor"):
        dtorch.render(g, cam, pose_delta=torch.zeros(6, device="meta"))
    with pytest.raises(ValueError, match=r"camera\['world_from_camera'\]: expected a CPU"):
        dtorch.render(g, dict(cam, world_from_camera=torch.eye(4, device="meta")))
    with pytest.raises(ValueError, match="the camera is not differentiable"):
        dtorch.render(g, dict(cam, world_from_camera=torch.eye(4, dtype=torch.float64,
                                                                 requires_grad=True)))
    with pytest.raises(ValueError, match=r"camera\['fx'\]: expected one number"):
        dtorch.render(g, dict(cam, fx=torch.tensor([30.0, 31.0])))
    # A camera given as tensors (any float dtype) is the same camera.
    as_tensors = {k: torch.tensor(np.asarray(v), dtype=torch.bfloat16 if k == "fx" else None)
                  for k, v in cam.items()}
    assert torch.equal(dtorch.render(g, as_tensors, backend="cpu")["alpha"],
                       dtorch.render(g, cam, backend="cpu")["alpha"])
    with pytest.raises(ValueError, match="unknown keys"):
        dtorch.render(dict(g, colors=torch.zeros(3, 3)), cam)
    with pytest.raises(ValueError, match="camera: missing keys"):
        dtorch.render(g, {"fx": 1.0})


def test_two_renders_before_one_backward_get_their_own_gradients():
    # Same camera and Gaussian count: the process-wide rasteriser has drawn B last when A's
    # backward runs; A's gradients must still be A's.
    cam = camera()
    a_scene, b_scene = wide_scene(), wide_scene()
    b_scene["means"] = b_scene["means"] + 0.05
    a, b = tensors(a_scene), tensors(b_scene)
    weights = upstream(9, cam["height"], cam["width"])
    loss = weighted_loss(dtorch.render(a, cam, backend="cpu"), weights)
    loss = loss + weighted_loss(dtorch.render(b, cam, backend="cpu"), weights)
    loss.backward()
    for scene, t in ((a_scene, a), (b_scene, b)):
        bare = raster.render_backward(scene, cam, weights, backend="cpu")
        for key in KEYS:
            np.testing.assert_array_equal(t[key].grad.numpy(), bare[key], err_msg=key)


def test_an_in_place_change_before_backward_is_an_error_not_wrong_gradients():
    g = tensors(wide_scene())
    out = dtorch.render(g, camera(), backend="cpu")
    with torch.no_grad():
        g["opacity_logits"].mul_(0.5)
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        out["color"].sum().backward()


def test_second_derivatives_are_refused():
    g = tensors(wide_scene())
    out = dtorch.render(g, camera(), backend="cpu")
    loss = (out["color"] ** 2).sum()  # its upstream gradient depends on the render
    (first,) = torch.autograd.grad(loss, g["means"], create_graph=True)
    with pytest.raises(RuntimeError, match="once_differentiable|twice"):
        first.sum().backward()
