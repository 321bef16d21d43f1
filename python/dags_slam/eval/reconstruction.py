"""Reconstruction accuracy, completeness and completion ratio (SPEC, Evaluation).

With ``rec`` the reconstructed points and ``gt`` the ground-truth cloud (``static_cloud.ply``):
accuracy = mean distance from each reconstructed point to its nearest ground-truth point,
completeness = mean distance from each ground-truth point to its nearest reconstructed point
(both reported in cm), completion ratio = share of ground-truth points with a reconstructed point
closer than 5 cm (percent), as in NICE-SLAM / SplaTAM evaluations. Nearest neighbours come from
``scipy.spatial.cKDTree``. :func:`fuse_depth_maps` builds ``rec`` the SPEC way: rendered depth of
every keyframe back-projected to world points and fused on a 1 cm voxel grid (voxel centroids).
"""

from __future__ import annotations

from typing import Dict, Iterable, Optional

import numpy as np
from scipy.spatial import cKDTree

from dags_slam.datasets.intrinsics import Intrinsics


def _points(name: str, points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} points must have shape (N, 3), got {p.shape}")
    if p.shape[0] == 0:
        raise ValueError(f"{name} point cloud is empty")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} point cloud contains NaN or infinite values")
    return p


def reconstruction_metrics(
    reconstructed: np.ndarray, ground_truth: np.ndarray, threshold: float = 0.05
) -> Dict[str, float]:
    """``accuracy_cm``, ``completeness_cm``, ``completion_ratio`` (% of gt within ``threshold``
    m) and the point counts."""
    rec = _points("reconstructed", reconstructed)
    gt = _points("ground-truth", ground_truth)
    rec_to_gt, _ = cKDTree(gt).query(rec)
    gt_to_rec, _ = cKDTree(rec).query(gt)
    return {
        "accuracy_cm": float(rec_to_gt.mean() * 100.0),
        "completeness_cm": float(gt_to_rec.mean() * 100.0),
        "completion_ratio": float((gt_to_rec < threshold).mean() * 100.0),
        "threshold_m": float(threshold),
        "reconstructed_points": int(rec.shape[0]),
        "ground_truth_points": int(gt.shape[0]),
    }


def voxel_downsample(points: np.ndarray, voxel: float = 0.01) -> np.ndarray:
    """Centroid of the points in each occupied ``voxel``-sized cube (m)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if p.shape[0] == 0:
        return p
    keys = np.floor(p / voxel).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    sums = np.zeros((counts.size, 3))
    np.add.at(sums, inverse, p)
    return sums / counts[:, None]


def backproject(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame points (M, 3) of the pixels with depth > 0 (OpenCV pinhole, SPEC)."""
    d = np.asarray(depth, dtype=np.float64)
    v, u = np.nonzero(np.isfinite(d) & (d > 0))
    z = d[v, u]
    x = (u - intrinsics.cx) / intrinsics.fx * z
    y = (v - intrinsics.cy) / intrinsics.fy * z
    return np.stack([x, y, z], axis=1)


def fuse_depth_maps(
    depths: Iterable[np.ndarray],
    world_from_cameras: Iterable[np.ndarray],
    intrinsics: Intrinsics,
    voxel: float = 0.01,
    max_depth: Optional[float] = None,
) -> np.ndarray:
    """Back-project each depth map into the world and fuse all on a ``voxel`` grid."""
    fused = np.zeros((0, 3))
    for depth, world_from_camera in zip(depths, world_from_cameras):
        d = np.asarray(depth, dtype=np.float64)
        if max_depth is not None:
            d = np.where(d <= max_depth, d, 0.0)
        pts = backproject(d, intrinsics)
        pose = np.asarray(world_from_camera, dtype=np.float64)
        world = pts @ pose[:3, :3].T + pose[:3, 3]
        fused = voxel_downsample(np.concatenate([fused, world]), voxel)
    return fused
