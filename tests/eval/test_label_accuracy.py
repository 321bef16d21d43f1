"""Label accuracy against moving pixels (dags_slam.eval.labels.keyframe_label_counts): counts
worked out by hand on a camera looking at a plane, and a rotated camera against a brute-force
projection."""

from __future__ import annotations

import numpy as np
import pytest

from dags_slam.eval import LabelCounts, keyframe_label_counts

FX = FY = 100.0
CX = CY = 49.5


def plane_scene():
    """A 100 x 100 image of a plane at 2 m; the left half (u < 50) moving."""
    depth = np.full((100, 100), 2.0)
    moving = np.zeros((100, 100), bool)
    moving[:, :50] = True
    return moving, depth


def on_pixel(u, v, z):
    return [(u - CX) * z / FX, (v - CY) * z / FY, z]


def test_counts_by_hand_identity_camera():
    moving, depth = plane_scene()
    means = np.array([
        on_pixel(10, 10, 2.0),    # moving pixel, on the surface, M 0.9: dynamic, correct
        on_pixel(20, 80, 2.03),   # moving pixel, 3 cm off: on the surface, M 0.2: wrong
        on_pixel(70, 30, 2.0),    # static pixel, M 0.1: static, correct
        on_pixel(90, 90, 1.98),   # static pixel, M 0.8: wrong
        on_pixel(80, 50, 2.5),    # 50 cm behind the surface: hidden, not scored
        [0.0, 0.0, -1.0],         # behind the camera: not scored
        on_pixel(150, 40, 2.0),   # outside the image: not scored
    ])
    m = np.array([0.9, 0.2, 0.1, 0.8, 0.9, 0.9, 0.9])
    c = keyframe_label_counts(means, m, 0.5, np.eye(4), FX, FY, CX, CY, moving, depth)
    assert (c.dynamic_total, c.dynamic_labelled_dynamic) == (2, 1)
    assert (c.static_total, c.static_labelled_static) == (2, 1)
    assert c.keyframes == 1
    assert c.accuracy == pytest.approx(0.5)
    assert c.dynamic_recall == pytest.approx(0.5)
    assert c.balanced_accuracy == pytest.approx(0.5)


def test_tau_is_strict_and_zero_depth_is_not_a_surface():
    moving, depth = plane_scene()
    depth[10, 10] = 0.0  # no noise-free depth there
    means = np.array([on_pixel(10, 10, 2.0), on_pixel(12, 12, 2.0)])
    c = keyframe_label_counts(means, np.array([0.9, 0.5]), 0.5, np.eye(4), FX, FY, CX, CY,
                              moving, depth)
    # The first has no surface to sit on; the second has M == tau, which is static (M > tau is
    # dynamic), on a moving pixel.
    assert (c.dynamic_total, c.dynamic_labelled_dynamic, c.static_total) == (1, 0, 0)


def test_moved_camera_against_brute_force():
    rng = np.random.default_rng(3)
    moving = rng.random((60, 80)) < 0.3
    depth = 1.0 + rng.random((60, 80))
    angle = 0.2
    rot = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0],
                    [-np.sin(angle), 0, np.cos(angle)]])
    camera_from_world = np.eye(4)
    camera_from_world[:3, :3] = rot
    camera_from_world[:3, 3] = [0.1, -0.05, 0.2]
    fx, fy, cx, cy = 70.0, 70.0, 39.5, 29.5
    # Gaussians built in the camera frame on (or near) the surface, then moved to the world.
    n = 400
    u = rng.integers(0, 80, n)
    v = rng.integers(0, 60, n)
    z = depth[v, u] + rng.normal(0, 0.05, n)
    pc = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], 1)
    world_from_camera = np.linalg.inv(camera_from_world)
    means = pc @ world_from_camera[:3, :3].T + world_from_camera[:3, 3]
    m = rng.random(n)
    c = keyframe_label_counts(means, m, 0.4, camera_from_world, fx, fy, cx, cy, moving, depth)
    scored = np.abs(z - depth[v, u]) < 0.05
    mov = moving[v, u]
    dyn = m > 0.4
    assert c.dynamic_total == int((scored & mov).sum())
    assert c.dynamic_labelled_dynamic == int((scored & mov & dyn).sum())
    assert c.static_total == int((scored & ~mov).sum())
    assert c.static_labelled_static == int((scored & ~mov & ~dyn).sum())


def test_counts_add_and_empty():
    a = LabelCounts(2, 1, 3, 3, 1)
    a.add(LabelCounts(1, 1, 1, 0, 1))
    assert (a.dynamic_total, a.dynamic_labelled_dynamic, a.static_total,
            a.static_labelled_static, a.keyframes) == (3, 2, 4, 3, 2)
    assert a.accuracy == pytest.approx(5 / 7)
    assert np.isnan(LabelCounts().accuracy)


def test_shape_errors_name_the_inputs():
    moving, depth = plane_scene()
    with pytest.raises(ValueError, match="motion probabilities"):
        keyframe_label_counts(np.zeros((3, 3)), np.zeros(2), 0.5, np.eye(4), FX, FY, CX, CY,
                              moving, depth)
    with pytest.raises(ValueError, match="differ"):
        keyframe_label_counts(np.zeros((1, 3)), np.zeros(1), 0.5, np.eye(4), FX, FY, CX, CY,
                              moving, depth[:50])
