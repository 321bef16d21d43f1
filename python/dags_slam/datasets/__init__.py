"""Dataset IO: TUM RGB-D, BONN RGB-D Dynamic and generic TUM-layout sequence folders.

Implements SPEC "File formats": ``open_sequence`` reads a folder (``rgb.txt``, ``depth.txt``,
``groundtruth.txt``, ``intrinsics.yaml``, ``masks/``, ``dynamic/``, ``static/``) into lazily
loaded :class:`Frame` objects; ``read_trajectory`` / ``write_trajectory`` handle TUM trajectory
files; ``read_point_cloud`` / ``write_point_cloud`` handle ``x y z`` float32 PLY clouds
(``static_cloud.ply``). Bad input raises :class:`dags_slam.errors.DatasetError` naming the file
(and line where there is one).
"""

from dags_slam.datasets.association import associate, nearest_within
from dags_slam.datasets.images import load_depth, load_dynamic_mask, load_instance_mask, load_rgb
from dags_slam.datasets.intrinsics import Intrinsics
from dags_slam.datasets.pointcloud import read_point_cloud, write_point_cloud
from dags_slam.datasets.sequence import Frame, Sequence, open_sequence
from dags_slam.datasets.trajectory import read_trajectory, write_trajectory

__all__ = [
    "Frame",
    "Intrinsics",
    "Sequence",
    "associate",
    "load_depth",
    "load_dynamic_mask",
    "load_instance_mask",
    "load_rgb",
    "nearest_within",
    "open_sequence",
    "read_point_cloud",
    "read_trajectory",
    "write_point_cloud",
    "write_trajectory",
]
