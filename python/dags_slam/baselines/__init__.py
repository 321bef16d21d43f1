"""Baselines run on the same sequences as the system, written in the same output formats.

* :mod:`~dags_slam.baselines.open3d_odometry`: Open3D's frame-to-frame RGB-D odometry
  (``dags-slam odometry SEQ --method open3d``; with an instance prior, "Open3D + masks").

Nothing here imports its third-party library until a baseline runs (docs/baselines.md).
"""

from dags_slam.baselines.open3d_odometry import (
    METHOD,
    OdometryResult,
    OdometryStep,
    OdometryStopped,
    import_open3d,
    mask_depth,
    odometry_metrics,
    run_open3d_odometry,
)

__all__ = ["METHOD", "OdometryResult", "OdometryStep", "OdometryStopped", "import_open3d",
           "mask_depth", "odometry_metrics", "run_open3d_odometry"]
