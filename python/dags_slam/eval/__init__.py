"""Evaluation toolkit (SPEC, Evaluation; paper §Experiments b).

* trajectories: :func:`ate` (TUM protocol, SE(3) or Sim(3)), :func:`rpe`;
* images: :func:`psnr`, :func:`ssim`, :func:`depth_l1`, :func:`lpips_distance`, full-frame or
  masked to the static region;
* geometry: :func:`reconstruction_metrics` (accuracy / completeness / completion ratio) and
  :func:`fuse_depth_maps`;
* MP labels: :func:`flip_ratio`, :func:`keyframe_label_counts` (accuracy against moving pixels);
* output: tables, JSON and PNG plots in :mod:`dags_slam.eval.report`.

Pure numpy/scipy: nothing here imports the compiled core.
"""

from dags_slam.eval.alignment import umeyama_alignment
from dags_slam.eval.image_metrics import (
    depth_l1,
    lpips_availability,
    lpips_distance,
    psnr,
    ssim,
    ssim_map,
)
from dags_slam.eval.labels import (
    LabelCounts,
    flip_ratio,
    keyframe_label_counts,
    mean_flip_ratio,
)
from dags_slam.eval.reconstruction import (
    backproject,
    fuse_depth_maps,
    reconstruction_metrics,
    voxel_downsample,
)
from dags_slam.eval.trajectory_metrics import (
    AteResult,
    RpeResult,
    associate_trajectories,
    ate,
    ate_from_files,
    error_statistics,
    rpe,
)

__all__ = [
    "AteResult",
    "LabelCounts",
    "RpeResult",
    "associate_trajectories",
    "ate",
    "ate_from_files",
    "backproject",
    "depth_l1",
    "error_statistics",
    "flip_ratio",
    "fuse_depth_maps",
    "keyframe_label_counts",
    "lpips_availability",
    "lpips_distance",
    "mean_flip_ratio",
    "psnr",
    "reconstruction_metrics",
    "rpe",
    "ssim",
    "ssim_map",
    "umeyama_alignment",
    "voxel_downsample",
]
