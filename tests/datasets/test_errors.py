"""Every bad-input path of the loaders raises DatasetError naming the file (and line)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from dags_slam.datasets import Intrinsics, load_depth, load_rgb, open_sequence, read_trajectory
from dags_slam.errors import DagsError, DatasetError


def test_dataset_error_is_a_dags_error():
    assert issubclass(DatasetError, DagsError)


def test_missing_folder(tmp_path):
    with pytest.raises(DatasetError, match="sequence folder not found"):
        open_sequence(tmp_path / "nope")


def test_missing_list_file(make_sequence):
    root = make_sequence()
    (root / "depth.txt").unlink()
    with pytest.raises(DatasetError, match=r"depth\.txt: file not found"):
        open_sequence(root)


def test_missing_listed_image_names_line(make_sequence):
    root = make_sequence()
    (root / "rgb" / "1.033300.png").unlink()
    with pytest.raises(DatasetError, match=r"rgb\.txt:4: listed image .*1\.033300\.png not found"):
        open_sequence(root)


def test_missing_image_folder(make_sequence):
    root = make_sequence()
    for image in (root / "depth").iterdir():
        image.unlink()
    (root / "depth").rmdir()
    with pytest.raises(DatasetError, match=r"depth\.txt:3: listed image"):
        open_sequence(root)


@pytest.mark.parametrize(
    "line, message",
    [
        ("1.1", r"rgb\.txt:6: expected 'timestamp filename', got 1 field"),
        ("abc rgb/x.png", r"rgb\.txt:6: timestamp is not a number: 'abc'"),
        ("nan rgb/x.png", r"rgb\.txt:6: timestamp is not finite"),
        ("1.0 rgb/1.000000.png", r"rgb\.txt:6: timestamp 1\.0 repeats line 3"),
    ],
)
def test_malformed_image_list_line(make_sequence, line, message):
    root = make_sequence()
    with (root / "rgb.txt").open("a") as out:
        out.write(line + "\n")
    with pytest.raises(DatasetError, match=message):
        open_sequence(root)


def test_empty_image_list(make_sequence):
    root = make_sequence()
    (root / "rgb.txt").write_text("# nothing\n")
    with pytest.raises(DatasetError, match=r"rgb\.txt: lists no images"):
        open_sequence(root)


def test_no_associations(make_sequence):
    root = make_sequence(rgb_stamps=(1.0, 2.0), depth_stamps=(1.5, 2.5))
    with pytest.raises(DatasetError, match="no colour image .* within 0.02 s"):
        open_sequence(root)


def test_unknown_camera_without_yaml(make_sequence):
    with pytest.raises(DatasetError, match="cannot tell the camera: add intrinsics.yaml"):
        open_sequence(make_sequence("my_capture"))


@pytest.mark.parametrize(
    "text, message",
    [
        ("fx: [1,\n", r":\d+: invalid YAML \(expected the node content"),
        ("- 1\n- 2\n", "expected a mapping"),
        ("fx: 1\nfy: 1\ncx: 1\ncy: 1\nwidth: 640\n", "missing key.*height"),
        ("fx: a\nfy: 1\ncx: 1\ncy: 1\nwidth: 640\nheight: 480\n", "fx must be a number"),
        ("fx: -5\nfy: 1\ncx: 1\ncy: 1\nwidth: 640\nheight: 480\n", "fx must be a positive"),
        ("fx: 5\nfy: 1\ncx: 1\ncy: 1\nwidth: 640.5\nheight: 480\n", "width must be an integer"),
        ("fx: 5\nfy: 1\ncx: 1\ncy: 1\nwidth: 640\nheight: 480\nfoo: 1\n", "unknown key.*foo"),
        (
            "fx: 5\nfy: 1\ncx: 1\ncy: 1\nwidth: 640\nheight: 480\ndistortion: [1, 2]\n",
            "distortion must be a list",
        ),
    ],
)
def test_bad_intrinsics_yaml(make_sequence, text, message):
    root = make_sequence("my_capture")
    (root / "intrinsics.yaml").write_text(text)
    with pytest.raises(DatasetError, match=r"intrinsics\.yaml.*" + message) as info:
        open_sequence(root)
    assert "\n" not in str(info.value)


def test_unreadable_image(make_sequence):
    root = make_sequence()
    (root / "rgb" / "1.000000.png").write_bytes(b"not a png at all")
    seq = open_sequence(root)
    with pytest.raises(DatasetError, match=r"1\.000000\.png: unreadable image"):
        _ = seq[0].rgb


def test_image_size_mismatch(make_sequence):
    root = make_sequence()
    small = np.zeros((240, 320), np.uint16)
    cv2.imwrite(str(root / "depth" / "1.005000.png"), small)
    seq = open_sequence(root)
    with pytest.raises(DatasetError, match=r"1\.005000\.png: image is 320x240 but the intrinsics"):
        _ = seq[0].depth
    with pytest.raises(DatasetError, match="image is 640x480 but the intrinsics say 320x240"):
        load_rgb(root / "rgb" / "1.000000.png", Intrinsics(300, 300, 160, 120, 320, 240))


def test_depth_not_uint16(make_sequence):
    root = make_sequence()
    cv2.imwrite(str(root / "depth" / "1.005000.png"), np.zeros((480, 640), np.uint8))
    with pytest.raises(DatasetError, match="depth image must be single-channel uint16"):
        _ = open_sequence(root)[0].depth
    cv2.imwrite(str(root / "depth" / "1.005000.png"), np.zeros((480, 640, 3), np.uint16))
    with pytest.raises(DatasetError, match="3 channel"):
        load_depth(root / "depth" / "1.005000.png", Intrinsics.for_tum(1))


def test_colour_not_8bit(make_sequence):
    root = make_sequence()
    cv2.imwrite(str(root / "rgb" / "1.000000.png"), np.zeros((480, 640, 3), np.uint16))
    with pytest.raises(DatasetError, match="colour image must be 8-bit"):
        _ = open_sequence(root)[0].rgb


def test_malformed_groundtruth_line(make_sequence):
    root = make_sequence(gt=["1.0 0 0 0 0 0 0 1", "1.01 0 0 0 0 0 1"])
    with pytest.raises(DatasetError, match=r"groundtruth\.txt:3: expected 8 fields"):
        open_sequence(root)


def test_trajectory_errors(tmp_path):
    path = tmp_path / "traj.txt"
    with pytest.raises(DatasetError, match="traj.txt: file not found"):
        read_trajectory(path)
    path.write_text("# only a comment\n")
    with pytest.raises(DatasetError, match="no poses"):
        read_trajectory(path)
    path.write_text("1.0 0 0 0 0 0 0 1\n1.1 0 0 x 0 0 0 1\n")
    with pytest.raises(DatasetError, match=r"traj\.txt:2: tz is not a number: 'x'"):
        read_trajectory(path)
    path.write_text("1.0 0 0 0 0 0 0 0\n")
    with pytest.raises(DatasetError, match=r"traj\.txt:1: quaternion has zero length"):
        read_trajectory(path)


def test_bad_classes_json(make_sequence):
    root = make_sequence()
    (root / "masks").mkdir()
    (root / "masks" / "classes.json").write_text('{"1": 0,\n "2": }')
    with pytest.raises(DatasetError, match=r"classes\.json:2: invalid JSON"):
        _ = open_sequence(root).classes
    (root / "masks" / "classes.json").write_text(json.dumps({"one": 0}))
    with pytest.raises(DatasetError, match="instance id 'one' is not an integer"):
        _ = open_sequence(root).classes


def test_bad_mask_images(make_sequence):
    root = make_sequence()
    seq = open_sequence(root)
    (root / "masks").mkdir()
    (root / "dynamic").mkdir()
    cv2.imwrite(str(root / "masks" / f"{seq[0].stem}.png"), np.zeros((480, 640, 3), np.uint8))
    cv2.imwrite(str(root / "dynamic" / f"{seq[0].stem}.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(DatasetError, match="instance mask must be a single-channel"):
        _ = seq[0].instance_mask
    with pytest.raises(DatasetError, match="image is 10x10"):
        _ = seq[0].dynamic_mask
