"""TUM trajectory and PLY round trips, the association rule, and the published intrinsics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dags_slam.datasets import (
    Intrinsics,
    associate,
    read_point_cloud,
    read_trajectory,
    write_point_cloud,
    write_trajectory,
)
from dags_slam.errors import DatasetError


def tum_associate_reference(first, second, max_difference):
    """The TUM benchmark's associate.py, literally (all pairs, tuple sort, greedy)."""
    first_keys = list(first)
    second_keys = list(second)
    potential = [
        (abs(a - b), a, b)
        for a in first_keys
        for b in second_keys
        if abs(a - b) < max_difference
    ]
    potential.sort()
    matches = []
    for _, a, b in potential:
        if a in first_keys and b in second_keys:
            first_keys.remove(a)
            second_keys.remove(b)
            matches.append((a, b))
    matches.sort()
    return matches


@pytest.mark.parametrize("seed", range(5))
def test_associate_matches_tum_script(seed):
    rng = np.random.default_rng(seed)
    first = np.unique(np.round(np.cumsum(rng.uniform(0.0, 0.05, 300)), 4))
    second = np.unique(np.round(np.cumsum(rng.uniform(0.0, 0.03, 500)), 4))
    i, j = associate(first, second, 0.02)
    ours = list(zip(first[i].tolist(), second[j].tolist()))
    assert ours == tum_associate_reference(first.tolist(), second.tolist(), 0.02)
    assert len(set(i.tolist())) == len(i) and len(set(j.tolist())) == len(j)


def test_associate_strict_bound_and_empty():
    i, j = associate(np.array([0.0, 1.0]), np.array([0.5, 1.25]), 0.25)
    assert i.tolist() == [] and j.tolist() == []  # |1.0 - 1.25| == 0.25 is not < 0.25
    i, _ = associate(np.array([]), np.array([1.0]))
    assert i.size == 0


def test_trajectory_round_trip(tmp_path, shared):
    stamps, poses = read_trajectory(
        shared / "data" / "tum_gt" / "rgbd_dataset_freiburg3_walking_xyz-groundtruth.txt"
    )
    assert stamps.shape == (2884,) and poses.shape == (2884, 4, 4)
    # First line of the file: 1341846313.6378 -0.6885 -3.1192 1.4248 -0.7691 -0.0414 -0.0040 0.6378
    assert stamps[0] == 1341846313.6378
    assert np.allclose(poses[0][:3, 3], [-0.6885, -3.1192, 1.4248])
    q = np.array([-0.7691, -0.0414, -0.0040, 0.6378])
    assert np.allclose(poses[0][:3, :3], Rotation.from_quat(q / np.linalg.norm(q)).as_matrix())
    assert np.allclose(poses[:, :3, :3] @ np.transpose(poses[:, :3, :3], (0, 2, 1)), np.eye(3))
    path = tmp_path / "out.txt"
    write_trajectory(path, stamps, poses)
    stamps2, poses2 = read_trajectory(path)
    assert np.allclose(stamps2, stamps, atol=5e-7, rtol=0)
    assert np.allclose(poses2, poses, atol=1e-8)
    first = path.read_text().splitlines()[1].split()
    assert first[0] == "1341846313.637800" and len(first) == 8


def test_duplicate_stamp_keeps_last_line(tmp_path, shared):
    path = tmp_path / "dup.txt"
    path.write_text("2.0 0 0 0 0 0 0 1\n1.0 1 1 1 0 0 0 1\n1.0 2 2 2 0 0 0 1\n")
    stamps, poses = read_trajectory(path)
    assert stamps.tolist() == [1.0, 2.0]
    assert poses[0][0, 3] == 2.0 and poses[1][0, 3] == 0.0
    # The real fr2/desk ground truth repeats one stamp among 20957 lines.
    stamps, _ = read_trajectory(shared / "data" / "evo" / "fr2_desk_groundtruth.txt")
    assert stamps.size == 20956 and np.all(np.diff(stamps) > 0)


def test_write_trajectory_rejects_bad_shapes(tmp_path):
    with pytest.raises(ValueError, match="shape"):
        write_trajectory(tmp_path / "x.txt", np.zeros(2), np.zeros((2, 3, 4)))
    with pytest.raises(ValueError, match="2 timestamps but 1 poses"):
        write_trajectory(tmp_path / "x.txt", np.zeros(2), np.eye(4)[None])


def test_published_intrinsics():
    fr1 = Intrinsics.for_tum(1)
    assert (fr1.fx, fr1.fy, fr1.cx, fr1.cy) == (517.3, 516.5, 318.6, 255.3)
    assert fr1.K.tolist() == [[517.3, 0, 318.6], [0, 516.5, 255.3], [0, 0, 1]]
    fr2 = Intrinsics.for_tum(2)
    assert (fr2.fx, fr2.fy, fr2.cx, fr2.cy) == (520.9, 521.0, 325.1, 249.7)
    assert fr2.distortion == (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)
    assert Intrinsics.for_tum(3).distortion is None
    bonn = Intrinsics.for_bonn()
    assert (bonn.fx, bonn.fy, bonn.cx, bonn.cy) == (542.822841, 542.576870, 315.593520, 237.756098)
    assert bonn.distortion == (0.039903, -0.099343, -0.000730, -0.000144, 0.0)
    for intr in (fr1, fr2, bonn):
        assert (intr.width, intr.height, intr.depth_scale) == (640, 480, 5000.0)
    with pytest.raises(DatasetError, match="freiburg4"):
        Intrinsics.for_tum(4)
    assert Intrinsics.from_folder_name("rgbd_dataset_freiburg2_desk") == fr2
    assert Intrinsics.from_folder_name("rgbd_bonn_crowd2") == bonn
    assert Intrinsics.from_folder_name("freiburg3_walking") is None


def test_intrinsics_yaml_round_trip(tmp_path):
    for intr in (Intrinsics.for_tum(2), Intrinsics.for_tum(3)):
        intr.to_yaml(tmp_path / "i.yaml")
        assert Intrinsics.from_yaml(tmp_path / "i.yaml") == intr
    with pytest.raises(DatasetError, match="cannot read intrinsics"):
        Intrinsics.from_yaml(tmp_path / "missing.yaml")


@pytest.mark.parametrize("binary", [True, False])
def test_point_cloud_round_trip(tmp_path, binary):
    rng = np.random.default_rng(1)
    points = rng.normal(size=(257, 3)).astype(np.float32)
    path = tmp_path / "cloud.ply"
    write_point_cloud(path, points, binary=binary)
    back = read_point_cloud(path)
    assert back.shape == (257, 3)
    assert np.array_equal(back.astype(np.float32), points)


def test_point_cloud_extra_properties_and_errors(tmp_path):
    path = tmp_path / "extra.ply"
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("d", "<f8")])
    verts = np.zeros(3, dtype=dtype)
    verts["x"] = [1, 2, 3]
    verts["z"] = [-1, -2, -3]
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment made by a test\nelement vertex 3\n"
        "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
        "property double d\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n"
    )
    path.write_bytes(header.encode() + verts.tobytes())
    assert read_point_cloud(path).tolist() == [[1, 0, -1], [2, 0, -2], [3, 0, -3]]
    path.write_bytes(header.encode() + verts.tobytes()[:20])
    with pytest.raises(DatasetError, match="truncated"):
        read_point_cloud(path)
    path.write_bytes(b"hello")
    with pytest.raises(DatasetError, match="not a PLY file"):
        read_point_cloud(path)
    with pytest.raises(DatasetError, match="not found"):
        read_point_cloud(tmp_path / "none.ply")


def test_intrinsics_accepts_numpy_numbers_and_rejects_bad_values():
    intr = Intrinsics(np.float32(500.0), np.float64(501.0), 320, 240, np.int64(640), 480,
                      distortion=[0.1, 0, 0, 0, 0])
    assert type(intr.fx) is float and type(intr.width) is int and intr.width == 640
    assert intr.distortion == (0.1, 0.0, 0.0, 0.0, 0.0)
    assert intr == Intrinsics(500.0, 501.0, 320.0, 240.0, 640, 480, distortion=(0.1, 0, 0, 0, 0))
    for kwargs, message in (
        ({"fx": 0.0}, "fx must be a positive"),
        ({"cy": float("nan")}, "cy must be a finite"),
        ({"width": 640.0}, "width must be a positive integer"),
        ({"depth_scale": -1.0}, "depth_scale must be a positive"),
        ({"distortion": (1.0, 2.0)}, "distortion must be 5 finite numbers"),
    ):
        args = {"fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480}
        args.update(kwargs)
        with pytest.raises(DatasetError, match=message):
            Intrinsics(**args)
