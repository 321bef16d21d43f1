"""Sequence loading on the real TUM frame: association, lazy images, poses, intrinsics choice."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dags_slam.datasets import Intrinsics, load_depth, load_rgb, open_sequence


def test_real_frame_depth_range_and_colour(tum_frame):
    intr = Intrinsics.for_tum(3)
    depth = load_depth(tum_frame / "TUM_depth.png", intr)
    assert depth.dtype == np.float32 and depth.shape == (480, 640)
    valid = depth[depth > 0]
    # The TUM depth PNG stores 5000 per metre: raw min 7320 and max 46655.
    assert valid.min() == pytest.approx(1.464, abs=1e-6)
    assert valid.max() == pytest.approx(9.331, abs=1e-6)
    raw = cv2.imread(str(tum_frame / "TUM_depth.png"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(depth == 0, raw == 0)
    rgb = load_rgb(tum_frame / "TUM_color.png", intr)
    bgr = cv2.imread(str(tum_frame / "TUM_color.png"), cv2.IMREAD_COLOR)
    assert rgb.dtype == np.uint8 and rgb.shape == (480, 640, 3)
    assert np.array_equal(rgb, bgr[:, :, ::-1])


def test_open_tum_sequence_associates_and_loads_lazily(make_sequence, tum_frame):
    root = make_sequence(
        rgb_stamps=(1.0, 1.0333, 1.0667, 1.2),
        depth_stamps=(1.005, 1.0383, 1.0617, 1.3),
    )
    seq = open_sequence(root)
    # fr1 is stored distorted: the frames are undistorted on load and report the same K
    # without distortion; the stored calibration is kept beside it.
    assert seq.stored_intrinsics == Intrinsics.for_tum(1)
    assert seq.stored_intrinsics.distortion == (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
    assert seq.intrinsics == Intrinsics.for_tum(1).undistorted()
    assert seq.intrinsics.distortion is None and seq[0].intrinsics == seq.intrinsics
    # 1.2 has no depth within 0.02 s; the others pair with the nearest depth.
    assert len(seq) == 3
    assert [f.timestamp for f in seq] == [1.0, 1.0333, 1.0667]
    assert [f.depth_path.name for f in seq] == ["1.005000.png", "1.038300.png", "1.061700.png"]
    frame = seq[1]
    assert frame.stem == "1.033300"
    assert "rgb" not in frame.__dict__  # not loaded yet
    assert frame.world_from_camera is None
    assert frame.instance_mask is None and frame.dynamic_mask is None
    assert frame.static_rgb is None and seq.classes is None and seq.static_cloud_path is None
    depth = frame.depth
    assert depth.dtype == np.float32
    assert np.isclose(depth[depth > 0].min(), 1.464)
    assert frame.rgb.shape == (480, 640, 3)
    assert frame.rgb is frame.rgb  # cached
    rgb, depth = frame.rgb, frame.depth
    frame.release()  # what a run does once a frame is done
    assert "rgb" not in frame.__dict__ and "depth" not in frame.__dict__
    assert seq[1] is frame  # the sequence holds no other copy
    np.testing.assert_array_equal(frame.rgb, rgb)  # read again from the file
    np.testing.assert_array_equal(frame.depth, depth)


def test_groundtruth_nearest_pose_within_max_difference(make_sequence):
    quat = Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_quat()
    q = " ".join(f"{v:.9f}" for v in quat)
    gt = [
        f"0.9950 1 2 3 {q}",
        f"1.0040 4 5 6 {q}",  # nearest to 1.0
        f"1.0400 7 8 9 {q}",  # nearest to 1.0333 (0.0067 s away)
        # 1.0667: nearest gt is 1.0400 (0.0267 s) -> no pose
    ]
    seq = open_sequence(make_sequence(gt=gt))
    assert seq.groundtruth is not None and seq.groundtruth[0].size == 3
    poses = [f.world_from_camera for f in seq]
    assert np.allclose(poses[0][:3, 3], [4, 5, 6])
    assert np.allclose(poses[1][:3, 3], [7, 8, 9])
    assert poses[2] is None
    assert np.allclose(poses[0][:3, :3], Rotation.from_quat(quat).as_matrix(), atol=1e-9)


def test_intrinsics_from_folder_names_and_yaml_override(make_sequence):
    assert open_sequence(make_sequence("rgbd_dataset_freiburg2_desk")).intrinsics.fx == 520.9
    fr3 = open_sequence(make_sequence("rgbd_dataset_freiburg3_walking_xyz")).intrinsics
    assert (fr3.fx, fr3.fy, fr3.cx, fr3.cy, fr3.distortion) == (535.4, 539.2, 320.1, 247.6, None)
    bonn = open_sequence(make_sequence("rgbd_bonn_balloon")).stored_intrinsics
    assert bonn == Intrinsics.for_bonn() and bonn.fx == 542.822841
    root = make_sequence("rgbd_dataset_freiburg1_override")
    custom = Intrinsics(600.0, 601.0, 320.0, 240.0, 640, 480, 1000.0)
    custom.to_yaml(root / "intrinsics.yaml")
    seq = open_sequence(root)
    assert seq.intrinsics == custom
    # depth_scale from the YAML is applied: raw 7320 / 1000.
    assert np.isclose(seq[0].depth[seq[0].depth > 0].min(), 7.32)
    explicit = Intrinsics.for_tum(3)
    assert open_sequence(root, intrinsics=explicit).intrinsics == explicit


def test_generic_folder_with_yaml(make_sequence):
    root = make_sequence("my_capture")
    Intrinsics.for_tum(3).to_yaml(root / "intrinsics.yaml")
    assert open_sequence(root).intrinsics == Intrinsics.for_tum(3)


def test_masks_dynamic_static_files(make_sequence, tum_frame):
    root = make_sequence("synthetic_seq")
    Intrinsics.for_tum(3).to_yaml(root / "intrinsics.yaml")
    seq = open_sequence(root)
    stem = seq[0].stem
    (root / "masks").mkdir()
    ids = np.zeros((480, 640), np.uint16)
    ids[100:200, 50:80] = 3
    ids[300:310, 10:20] = 70000 % 65536
    cv2.imwrite(str(root / "masks" / f"{stem}.png"), ids)
    (root / "masks" / "classes.json").write_text(json.dumps({"3": 0, "4464": -1}))
    (root / "masks" / "scores.json").write_text(json.dumps({"3": 0.9}))
    (root / "dynamic").mkdir()
    dyn = np.zeros((480, 640), np.uint8)
    dyn[100:200, 50:80] = 255
    cv2.imwrite(str(root / "dynamic" / f"{stem}.png"), dyn)
    (root / "static" / "rgb").mkdir(parents=True)
    (root / "static" / "depth").mkdir()
    shutil.copy(tum_frame / "TUM_color.png", root / "static" / "rgb" / seq[0].rgb_path.name)
    shutil.copy(tum_frame / "TUM_depth.png", root / "static" / "depth" / seq[0].depth_path.name)
    seq = open_sequence(root)
    frame = seq[0]
    assert np.array_equal(frame.instance_mask, ids)
    assert np.array_equal(frame.dynamic_mask, dyn == 255)
    assert seq.classes == {3: 0, 4464: -1}
    assert seq.scores == {3: 0.9}
    assert np.array_equal(frame.static_rgb, frame.rgb)
    assert np.array_equal(frame.static_depth, frame.depth)
    assert seq[1].instance_mask is None
