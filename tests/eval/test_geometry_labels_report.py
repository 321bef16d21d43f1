"""Reconstruction metrics, depth fusion, label flip ratio and the report writers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dags_slam.datasets import Intrinsics
from dags_slam.eval import (
    backproject,
    flip_ratio,
    fuse_depth_maps,
    mean_flip_ratio,
    reconstruction_metrics,
    voxel_downsample,
)
from dags_slam.eval.report import write_json


def brute_nearest(a, b):
    return np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min(axis=1)


def test_reconstruction_metrics_analytic_shift():
    xs, ys = np.meshgrid(np.arange(0, 0.2, 0.01), np.arange(0, 0.1, 0.01))
    gt = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], 1)
    rec = gt + [0.0, 0.0, 0.02]  # every point 2 cm off the plane, nearest is straight below
    m = reconstruction_metrics(rec, gt)
    assert m["accuracy_cm"] == pytest.approx(2.0) and m["completeness_cm"] == pytest.approx(2.0)
    assert m["completion_ratio"] == 100.0
    assert reconstruction_metrics(rec, gt, threshold=0.015)["completion_ratio"] == 0.0


def test_reconstruction_metrics_partial_against_brute_force():
    rng = np.random.default_rng(0)
    gt = rng.random((400, 3))
    rec = gt[gt[:, 0] < 0.5] + rng.normal(0, 0.005, (int((gt[:, 0] < 0.5).sum()), 3))
    m = reconstruction_metrics(rec, gt)
    gt_to_rec = brute_nearest(gt, rec)
    assert m["accuracy_cm"] == pytest.approx(brute_nearest(rec, gt).mean() * 100, rel=1e-12)
    assert m["completeness_cm"] == pytest.approx(gt_to_rec.mean() * 100, rel=1e-12)
    assert m["completion_ratio"] == pytest.approx((gt_to_rec < 0.05).mean() * 100)
    with pytest.raises(ValueError, match="empty"):
        reconstruction_metrics(np.zeros((0, 3)), gt)


def test_backproject_and_fuse():
    intr = Intrinsics(fx=10.0, fy=20.0, cx=1.0, cy=0.5, width=3, height=2)
    depth = np.array([[2.0, 0.0, 2.0], [1.0, 1.0, np.nan]])
    pts = backproject(depth, intr)
    assert np.allclose(pts, [[-0.2, -0.05, 2.0], [0.2, -0.05, 2.0], [-0.1, 0.025, 1.0],
                             [0.0, 0.025, 1.0]])
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 3.0]
    fused = fuse_depth_maps([depth, depth], [pose, pose], intr, voxel=0.01)
    # the second frame lands on the same voxels: fusion keeps one centroid per voxel
    assert np.allclose(np.sort(fused, axis=0), np.sort(pts + [1.0, 2.0, 3.0], axis=0))
    near_only = fuse_depth_maps([depth], [np.eye(4)], intr, max_depth=1.5)
    assert near_only.shape == (2, 3) and np.allclose(near_only[:, 2], 1.0)


def test_voxel_downsample_centroids():
    pts = np.array([[0.001, 0.001, 0.001], [0.009, 0.009, 0.009], [0.015, 0.0, 0.0]])
    out = voxel_downsample(pts, 0.01)
    assert np.allclose(np.sort(out[:, 0]), [0.005, 0.015])


def test_flip_ratio():
    labels_a = np.array([1, 0, 1, 0, 1], bool)
    visible_a = np.array([1, 1, 1, 0, 1], bool)
    labels_b = np.array([0, 0, 1, 1, 1, 1], bool)  # map grew by one Gaussian
    visible_b = np.array([1, 1, 0, 1, 1, 1], bool)
    ratio, count = flip_ratio(labels_a, visible_a, labels_b, visible_b)
    assert count == 3 and ratio == pytest.approx(1 / 3)  # ids 0, 1, 4 in both; id 0 flipped
    assert np.isnan(flip_ratio(labels_a, ~visible_a, labels_a, visible_a)[0])
    mean, pairs = mean_flip_ratio([labels_a, labels_b, labels_b], [visible_a, visible_b, visible_b])
    assert pairs == 2 and mean == pytest.approx((1 / 3 + 0) / 2)
    with pytest.raises(ValueError):
        flip_ratio(labels_a, visible_b, labels_b, visible_b)


def test_write_json_converts_numpy_and_nan(tmp_path):
    write_json(tmp_path / "r.json", {"a": np.float32(1.5), "b": np.arange(2), "c": float("nan")})
    assert json.loads((tmp_path / "r.json").read_text()) == {"a": 1.5, "b": [0, 1], "c": None}
