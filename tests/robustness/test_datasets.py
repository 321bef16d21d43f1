"""Robustness of dataset IO (issue 13/14): each case is one kind of bad sequence folder, bad
``intrinsics.yaml`` or bad argument, and asserts the exact DatasetError / ValueError text (file
and field or line named) or, for the CLI, exit code 2 with the file and field in stderr.

Every folder starts as a valid 3-frame TUM-layout copy of the real TUM frame in
``shared/data/tum_frame`` with an fr3-like ``intrinsics.yaml`` (undistorted, so only the distortion
cases need the compiled core).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import dags_slam
from dags_slam.datasets import Intrinsics, open_sequence, read_trajectory
from dags_slam.errors import DatasetError

# Subprocesses import the package this test imports (site-packages in CI, python/ with PYTHONPATH).
PACKAGE_PATH = str(Path(dags_slam.__file__).resolve().parents[1])


REPO = Path(__file__).resolve().parents[2]
STAMPS = ("1.000000", "1.033300", "1.066700")
DEPTH_STAMPS = ("1.005000", "1.038300", "1.061700")
YAML = (
    "fx: 535.4\nfy: 539.2\ncx: 320.1\ncy: 247.6\nwidth: 640\nheight: 480\n"
    "depth_scale: 5000\n"
)


@pytest.fixture()
def root(tmp_path: Path, shared: Path) -> Path:
    frame = shared / "data" / "tum_frame"
    folder = tmp_path / "capture"
    (folder / "rgb").mkdir(parents=True)
    (folder / "depth").mkdir()
    rgb_lines = ["# color images", "# timestamp filename"]
    depth_lines = ["# depth maps", "# timestamp filename"]
    for stamp, depth_stamp in zip(STAMPS, DEPTH_STAMPS):
        shutil.copy(frame / "TUM_color.png", folder / "rgb" / f"{stamp}.png")
        shutil.copy(frame / "TUM_depth.png", folder / "depth" / f"{depth_stamp}.png")
        rgb_lines.append(f"{stamp} rgb/{stamp}.png")
        depth_lines.append(f"{depth_stamp} depth/{depth_stamp}.png")
    (folder / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (folder / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    (folder / "groundtruth.txt").write_text(
        "# timestamp tx ty tz qx qy qz qw\n1.0 0 0 0 0 0 0 1\n1.04 0 0 0 0 0 0 1\n"
    )
    (folder / "intrinsics.yaml").write_text(YAML)
    return folder


def append(path: Path, line: str) -> None:
    with path.open("a") as out:
        out.write(line + "\n")


def yaml_with(**fields: str) -> str:
    """The base YAML with ``fields`` replaced (value text verbatim) or added; None drops."""
    lines = dict(line.split(": ", 1) for line in YAML.strip().splitlines())
    for key, value in fields.items():
        if value is None:
            lines.pop(key)
        else:
            lines[key] = value
    return "".join(f"{k}: {v}\n" for k, v in lines.items())


def write_yaml(**fields):
    return lambda r: (r / "intrinsics.yaml").write_text(yaml_with(**fields))


def replace_dir_with_file(r: Path) -> None:
    shutil.rmtree(r)
    r.write_text("not a folder")


def write_image(relative: str, image: np.ndarray):
    return lambda r: cv2.imwrite(str(r / relative), image)


def write_bytes(relative: str, data: bytes):
    return lambda r: (r / relative).write_bytes(data)


def truncate(relative: str):
    def cut(r: Path) -> None:
        data = (r / relative).read_bytes()
        (r / relative).write_bytes(data[: len(data) // 3])

    return cut


def remove(relative: str):
    return lambda r: (r / relative).unlink()


def make_dir(relative: str):
    def mk(r: Path) -> None:
        path = r / relative
        if path.is_file():
            path.unlink()
        path.mkdir()

    return mk


# (id, mutation of the valid folder, expected message with {r} = folder path)
OPEN_CASES = [
    ("folder_is_a_file", replace_dir_with_file, "{r}: is not a folder"),
    ("rgb_list_missing", remove("rgb.txt"), "{r}/rgb.txt: file not found"),
    ("depth_list_missing", remove("depth.txt"), "{r}/depth.txt: file not found"),
    ("rgb_list_is_a_folder", make_dir("rgb.txt"), "{r}/rgb.txt: is not a file"),
    (
        "rgb_list_not_utf8",
        lambda r: (r / "rgb.txt").write_bytes(b"# ok\n1.0 rgb/\xff.png\n"),
        "{r}/rgb.txt:2: not UTF-8 text (byte 13)",
    ),
    (
        "rgb_line_one_field",
        lambda r: append(r / "rgb.txt", "1.1"),
        "{r}/rgb.txt:6: expected 'timestamp filename', got 1 field(s)",
    ),
    (
        "rgb_line_three_fields",
        lambda r: append(r / "rgb.txt", "1.1 rgb/a.png extra"),
        "{r}/rgb.txt:6: expected 'timestamp filename', got 3 field(s)",
    ),
    (
        "timestamp_not_a_number",
        lambda r: append(r / "depth.txt", "abc depth/x.png"),
        "{r}/depth.txt:6: timestamp is not a number: 'abc'",
    ),
    (
        "timestamp_nan",
        lambda r: append(r / "rgb.txt", "nan rgb/x.png"),
        "{r}/rgb.txt:6: timestamp is not finite: 'nan'",
    ),
    (
        "timestamp_inf",
        lambda r: append(r / "rgb.txt", "-inf rgb/x.png"),
        "{r}/rgb.txt:6: timestamp is not finite: '-inf'",
    ),
    (
        "timestamp_repeated",
        lambda r: append(r / "rgb.txt", "1.0 rgb/1.000000.png"),
        "{r}/rgb.txt:6: timestamp 1.0 repeats line 3",
    ),
    (
        "rgb_list_empty",
        lambda r: (r / "rgb.txt").write_text("# color images\n\n"),
        "{r}/rgb.txt: lists no images",
    ),
    (
        "depth_list_empty",
        lambda r: (r / "depth.txt").write_text(""),
        "{r}/depth.txt: lists no images",
    ),
    (
        "listed_colour_missing",
        remove("rgb/1.033300.png"),
        "{r}/rgb.txt:4: listed image {r}/rgb/1.033300.png not found",
    ),
    (
        "listed_depth_missing",
        remove("depth/1.061700.png"),
        "{r}/depth.txt:5: listed image {r}/depth/1.061700.png not found",
    ),
    (
        "listed_image_is_a_folder",
        make_dir("rgb/1.000000.png"),
        "{r}/rgb.txt:3: listed image {r}/rgb/1.000000.png is not a file",
    ),
    (
        "no_association",
        lambda r: (r / "depth.txt").write_text("5.0 depth/1.005000.png\n"),
        "{r}: no colour image of rgb.txt has a depth image of depth.txt within 0.02 s",
    ),
    (
        "groundtruth_seven_fields",
        lambda r: append(r / "groundtruth.txt", "1.07 0 0 0 0 0 1"),
        "{r}/groundtruth.txt:4: expected 8 fields 'timestamp tx ty tz qx qy qz qw', got 7",
    ),
    (
        "groundtruth_not_a_number",
        lambda r: append(r / "groundtruth.txt", "1.07 0 0 zero 0 0 0 1"),
        "{r}/groundtruth.txt:4: tz is not a number: 'zero'",
    ),
    (
        "groundtruth_nan",
        lambda r: append(r / "groundtruth.txt", "1.07 0 0 0 0 0 0 nan"),
        "{r}/groundtruth.txt:4: qw is not finite: 'nan'",
    ),
    (
        "groundtruth_zero_quaternion",
        lambda r: append(r / "groundtruth.txt", "1.07 0 0 0 0 0 0 0"),
        "{r}/groundtruth.txt:4: quaternion has zero length",
    ),
    (
        "groundtruth_no_poses",
        lambda r: (r / "groundtruth.txt").write_text("# nothing\n"),
        "{r}/groundtruth.txt: no poses in trajectory file",
    ),
    (
        "unknown_camera",
        remove("intrinsics.yaml"),
        "{r}: cannot tell the camera: add intrinsics.yaml (fx fy cx cy width height "
        "depth_scale) or name the folder rgbd_dataset_freiburg{{1,2,3}}_* / rgbd_bonn_*",
    ),
    # --- intrinsics.yaml: syntax and keys
    (
        "yaml_syntax",
        lambda r: (r / "intrinsics.yaml").write_text("fx: [1,\n"),
        "{r}/intrinsics.yaml:2: invalid YAML (expected the node content, but found "
        "'<stream end>')",
    ),
    (
        "yaml_not_a_mapping",
        lambda r: (r / "intrinsics.yaml").write_text("- 1\n- 2\n"),
        "{r}/intrinsics.yaml: expected a mapping with keys fx, fy, cx, cy, width, height",
    ),
    (
        "yaml_empty",
        lambda r: (r / "intrinsics.yaml").write_text(""),
        "{r}/intrinsics.yaml: expected a mapping with keys fx, fy, cx, cy, width, height",
    ),
    (
        "yaml_is_a_folder",
        make_dir("intrinsics.yaml"),
        "{r}/intrinsics.yaml: cannot read intrinsics file (Is a directory)",
    ),
    ("yaml_missing_key", write_yaml(height=None), "{r}/intrinsics.yaml: missing key(s) height"),
    ("yaml_unknown_key", write_yaml(fov="60"), "{r}/intrinsics.yaml: unknown key(s) fov"),
    # --- intrinsics values
    (
        "cx_1e12",
        write_yaml(cx="1.0e+12"),
        "{r}/intrinsics.yaml: cx must lie inside the image, in [0, width = 640], "
        "got 1000000000000.0",
    ),
    (
        "cy_negative",
        write_yaml(cy="-3"),
        "{r}/intrinsics.yaml: cy must lie inside the image, in [0, height = 480], got -3.0",
    ),
    (
        "cx_nan",
        write_yaml(cx=".nan"),
        "{r}/intrinsics.yaml: cx must be a finite number, got nan",
    ),
    (
        "fx_zero",
        write_yaml(fx="0"),
        "{r}/intrinsics.yaml: fx must be a positive finite number in [1, 1e+06] pixels, got 0.0",
    ),
    (
        "fx_negative",
        write_yaml(fx="-535.4"),
        "{r}/intrinsics.yaml: fx must be a positive finite number in [1, 1e+06] pixels, "
        "got -535.4",
    ),
    (
        "fx_tiny",
        write_yaml(fx="1.0e-9"),
        "{r}/intrinsics.yaml: fx must be a positive finite number in [1, 1e+06] pixels, "
        "got 1e-09",
    ),
    (
        "fy_nan",
        write_yaml(fy=".nan"),
        "{r}/intrinsics.yaml: fy must be a positive finite number, got nan",
    ),
    (
        "fx_inf",
        write_yaml(fx=".inf"),
        "{r}/intrinsics.yaml: fx must be a positive finite number, got inf",
    ),
    ("fx_bool", write_yaml(fx="true"), "{r}/intrinsics.yaml: fx must be a number, got True"),
    ("fx_string", write_yaml(fx="big"), "{r}/intrinsics.yaml: fx must be a number, got 'big'"),
    (
        "width_zero",
        write_yaml(width="0"),
        "{r}/intrinsics.yaml: width must be a positive integer, got 0",
    ),
    (
        "height_negative",
        write_yaml(height="-480"),
        "{r}/intrinsics.yaml: height must be a positive integer, got -480",
    ),
    (
        "width_absurd",
        write_yaml(width="1000000"),
        "{r}/intrinsics.yaml: width must be at most 32768 pixels, got 1000000",
    ),
    (
        "width_fractional",
        write_yaml(width="640.5"),
        "{r}/intrinsics.yaml: width must be an integer, got 640.5",
    ),
    (
        "depth_scale_zero",
        write_yaml(depth_scale="0"),
        "{r}/intrinsics.yaml: depth_scale must be a positive finite number in [1, 1e+06] PNG "
        "units per metre (TUM: 5000, millimetres: 1000), got 0.0",
    ),
    (
        "depth_scale_micro",
        write_yaml(depth_scale="1.0e-6"),
        "{r}/intrinsics.yaml: depth_scale must be a positive finite number in [1, 1e+06] PNG "
        "units per metre (TUM: 5000, millimetres: 1000), got 1e-06",
    ),
    (
        "depth_scale_absurd",
        write_yaml(depth_scale="1.0e+9"),
        "{r}/intrinsics.yaml: depth_scale must be a positive finite number in [1, 1e+06] PNG "
        "units per metre (TUM: 5000, millimetres: 1000), got 1000000000.0",
    ),
    (
        "depth_scale_nan",
        write_yaml(depth_scale=".nan"),
        "{r}/intrinsics.yaml: depth_scale must be a positive finite number, got nan",
    ),
    (
        "distortion_four",
        write_yaml(distortion="[0.1, 0, 0, 0]"),
        "{r}/intrinsics.yaml: distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], "
        "got 4 entries: [0.1, 0, 0, 0]",
    ),
    (
        "distortion_six",
        write_yaml(distortion="[0.1, 0, 0, 0, 0, 0]"),
        "{r}/intrinsics.yaml: distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], "
        "got 6 entries: [0.1, 0, 0, 0, 0, 0]",
    ),
    (
        "distortion_scalar",
        write_yaml(distortion="0.1"),
        "{r}/intrinsics.yaml: distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], "
        "got not a list: 0.1",
    ),
    (
        "distortion_nan",
        write_yaml(distortion="[0.1, 0, .nan, 0, 0]"),
        "{r}/intrinsics.yaml: distortion p1 must be finite, got nan",
    ),
    (
        "distortion_string",
        write_yaml(distortion="[0.1, 0, 0, 0, x]"),
        "{r}/intrinsics.yaml: distortion k3 must be a number, got 'x'",
    ),
]


@pytest.mark.parametrize(
    "mutate, message", [c[1:] for c in OPEN_CASES], ids=[c[0] for c in OPEN_CASES]
)
def test_open_sequence_refuses(root, mutate, message):
    mutate(root)
    with pytest.raises(DatasetError) as info:
        open_sequence(root)
    assert str(info.value) == message.format(r=root)


# Image content is checked when a frame's image is first read; the error names the image and
# the list line that lists it.
FRAME_CASES = [
    (
        "colour_garbage_bytes",
        write_bytes("rgb/1.033300.png", b"definitely not a png"),
        "rgb",
        1,
        "{r}/rgb/1.033300.png: unreadable image (not a valid PNG/JPEG file) "
        "(listed at {r}/rgb.txt:4)",
    ),
    (
        "colour_zero_bytes",
        write_bytes("rgb/1.000000.png", b""),
        "rgb",
        0,
        "{r}/rgb/1.000000.png: unreadable image (not a valid PNG/JPEG file) "
        "(listed at {r}/rgb.txt:3)",
    ),
    (
        "depth_truncated_png",
        truncate("depth/1.038300.png"),
        "depth",
        1,
        "{r}/depth/1.038300.png: unreadable image (not a valid PNG/JPEG file) "
        "(listed at {r}/depth.txt:4)",
    ),
    (
        "depth_8bit",
        write_image("depth/1.005000.png", np.full((480, 640), 9, np.uint8)),
        "depth",
        0,
        "{r}/depth/1.005000.png: depth image must be single-channel uint16, got 1 channel(s) "
        "of uint8 (listed at {r}/depth.txt:3)",
    ),
    (
        "depth_three_channels",
        write_image("depth/1.005000.png", np.zeros((480, 640, 3), np.uint16)),
        "depth",
        0,
        "{r}/depth/1.005000.png: depth image must be single-channel uint16, got 3 channel(s) "
        "of uint16 (listed at {r}/depth.txt:3)",
    ),
    (
        "colour_16bit",
        write_image("rgb/1.066700.png", np.zeros((480, 640, 3), np.uint16)),
        "rgb",
        2,
        "{r}/rgb/1.066700.png: colour image must be 8-bit, got uint16 "
        "(listed at {r}/rgb.txt:5)",
    ),
    (
        "depth_smaller_than_colour",
        write_image("depth/1.005000.png", np.zeros((240, 320), np.uint16)),
        "depth",
        0,
        "{r}/depth/1.005000.png: image is 320x240 but the intrinsics say 640x480 "
        "(listed at {r}/depth.txt:3)",
    ),
    (
        "colour_larger_than_intrinsics",
        write_image("rgb/1.000000.png", np.zeros((481, 640, 3), np.uint8)),
        "rgb",
        0,
        "{r}/rgb/1.000000.png: image is 640x481 but the intrinsics say 640x480 "
        "(listed at {r}/rgb.txt:3)",
    ),
]


@pytest.mark.parametrize(
    "mutate, attribute, index, message",
    [c[1:] for c in FRAME_CASES],
    ids=[c[0] for c in FRAME_CASES],
)
def test_frame_images_refused(root, mutate, attribute, index, message):
    mutate(root)
    seq = open_sequence(root)
    with pytest.raises(DatasetError) as info:
        getattr(seq[index], attribute)
    assert str(info.value) == message.format(r=root)


def test_frames_before_a_corrupt_image_still_load(root):
    """A bad image affects only its own frame: the earlier frames load."""
    write_bytes("rgb/1.066700.png", b"junk")(root)
    seq = open_sequence(root)
    assert seq[0].rgb.shape == (480, 640, 3) and seq[1].depth.shape == (480, 640)
    with pytest.raises(DatasetError, match="unreadable image"):
        _ = seq[2].rgb


# Distortion coefficients that are well-formed numbers but no real lens: refused when the
# sequence is opened (the remap table is built then), naming the file.
def test_folding_distortion_refused(root):
    write_yaml(distortion="[-5.0, 0, 0, 0, 0]")(root)
    with pytest.raises(DatasetError) as info:
        open_sequence(root)
    # At the corner r^2 = (320.1/535.4)^2 + (247.6/539.2)^2 = 0.5683: 1 - 5 r^2 = -1.842.
    assert str(info.value) == (
        f"{root}/intrinsics.yaml: invalid distortion: coefficients [-5.0, 0.0, 0.0, 0.0, 0.0] "
        "fold the image at pixel (0, 0) (radial factor -1.842e0 <= 0); they cannot describe "
        "this 640x480 camera"
    )


def test_out_of_frame_distortion_argument_refused_with_its_source(root):
    bad = Intrinsics(535.4, 539.2, 320.1, 247.6, 640, 480, distortion=(1e30, 0, 0, 0, 1e30))
    with pytest.raises(DatasetError) as info:
        open_sequence(root, intrinsics=bad)
    assert str(info.value) == (
        f"{root}: intrinsics argument: invalid distortion: coefficients [1e30, 0.0, 0.0, 0.0, "
        "1e30] leave 100 % of the undistorted 640x480 image without a source pixel (at most "
        "50 % allowed); they cannot describe this camera"
    )


def test_missing_folder(tmp_path):
    with pytest.raises(DatasetError) as info:
        open_sequence(tmp_path / "absent")
    assert str(info.value) == f"{tmp_path}/absent: sequence folder not found"


def test_trajectory_file_is_a_folder(tmp_path):
    with pytest.raises(DatasetError) as info:
        read_trajectory(tmp_path)
    assert str(info.value) == f"{tmp_path}: is not a file"


API_CASES = [
    ("distortion_not_a_sequence", {"distortion": "abcde"},
     "intrinsics: distortion must be 5 finite numbers [k1, k2, p1, p2, k3], got 'abcde'"),
    ("distortion_inf", {"distortion": (0.1, 0.0, 0.0, 0.0, float("inf"))},
     "intrinsics: distortion must be 5 finite numbers [k1, k2, p1, p2, k3], "
     "got (0.1, 0.0, 0.0, 0.0, inf)"),
    ("fx_as_string", {"fx": "535.4"}, "intrinsics: fx must be a number, got '535.4'"),
    ("height_as_float", {"height": 480.0},
     "intrinsics: height must be a positive integer, got 480.0"),
    ("cx_beyond_width", {"cx": 640.5},
     "intrinsics: cx must lie inside the image, in [0, width = 640], got 640.5"),
]


@pytest.mark.parametrize("kwargs, message", [c[1:] for c in API_CASES],
                         ids=[c[0] for c in API_CASES])
def test_intrinsics_constructor_refuses(kwargs, message):
    args = {"fx": 535.4, "fy": 539.2, "cx": 320.1, "cy": 247.6, "width": 640, "height": 480}
    args.update(kwargs)
    with pytest.raises(DatasetError) as info:
        Intrinsics(**args)
    assert str(info.value) == message


def _undistorter():
    from dags_slam import _core

    return _core.Undistorter(267.7, 269.6, 159.8, 123.5, 320, 240, [0.2624, -0.9531, -0.0054,
                                                                    0.0026, 1.1633])


def _bad_depth(value):
    depth = np.ones((240, 320), np.float32)
    depth[2, 3] = value
    return depth


BINDING_CASES = [
    ("coefficient_count", lambda: __import__("dags_slam._core").\
        _core.Undistorter(300.0, 300.0, 160.0, 120.0, 320, 240, [0.1, 0.0, 0.0, 0.0]),
     "invalid distortion: expected 5 coefficients [k1, k2, p1, p2, k3], got 4"),
    ("coefficient_nan", lambda: __import__("dags_slam._core").\
        _core.Undistorter(300.0, 300.0, 160.0, 120.0, 320, 240, [0.1, float("nan"), 0, 0, 0]),
     "invalid distortion k2: must be finite, got NaN"),
    ("focal_zero", lambda: __import__("dags_slam._core").\
        _core.Undistorter(0.0, 300.0, 160.0, 120.0, 320, 240, [0.1, 0, 0, 0, 0]),
     "invalid camera fx: must be positive and finite, got 0"),
    ("depth_float64", lambda: _undistorter().depth(np.ones((240, 320))),
     "depth: expected a float32 numpy array, got float64 array of shape (240, 320)"),
    ("depth_wrong_shape", lambda: _undistorter().depth(np.ones((240, 321), np.float32)),
     "depth: expected shape (240, 320), got [240, 321]"),
    ("depth_nan", lambda: _undistorter().depth(_bad_depth(np.nan)),
     "depth image: non-finite value at index 643"),
    ("depth_negative", lambda: _undistorter().depth(_bad_depth(-1.0)),
     "invalid depth image: negative depth -1 at pixel (3, 2) (0 marks a missing measurement)"),
    ("colour_float", lambda: _undistorter().colour(np.zeros((240, 320, 3), np.float32)),
     "image: expected a uint8 numpy array, got float32 array of shape (240, 320, 3)"),
    ("colour_wrong_size", lambda: _undistorter().colour(np.zeros((480, 640, 3), np.uint8)),
     "image: expected shape (240, 320, C) or (240, 320), got [480, 640, 3]"),
    ("colour_not_an_array", lambda: _undistorter().colour([[1, 2], [3, 4]]),
     "image: expected a uint8 numpy array, got list"),
    ("labels_int32", lambda: _undistorter().labels(np.zeros((240, 320), np.int32)),
     "labels: expected a uint16 numpy array, got int32 array of shape (240, 320)"),
]


@pytest.mark.parametrize("call, message", [c[1:] for c in BINDING_CASES],
                         ids=[c[0] for c in BINDING_CASES])
def test_undistorter_binding_refuses(call, message):
    with pytest.raises(ValueError) as info:
        call()
    assert str(info.value) == message


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "dags_slam", *map(str, args)],
        capture_output=True, text=True, cwd=REPO,
        env={"PYTHONPATH": PACKAGE_PATH, "PATH": "/usr/bin:/bin"},
    )


CLI_CASES = [
    ("track_cx_1e12", write_yaml(cx="1.0e+12"),
     "{r}/intrinsics.yaml: cx must lie inside the image, in [0, width = 640], got "
     "1000000000000.0"),
    ("track_depth_scale_micro", write_yaml(depth_scale="1.0e-6"),
     "{r}/intrinsics.yaml: depth_scale must be a positive finite number in [1, 1e+06] PNG "
     "units per metre (TUM: 5000, millimetres: 1000), got 1e-06"),
    ("track_rgb_list_bad_line", lambda r: append(r / "rgb.txt", "1.2"),
     "{r}/rgb.txt:6: expected 'timestamp filename', got 1 field(s)"),
]


@pytest.mark.parametrize("mutate, message", [c[1:] for c in CLI_CASES],
                         ids=[c[0] for c in CLI_CASES])
def test_track_cli_exits_2_naming_the_file(root, tmp_path, mutate, message):
    mutate(root)
    out = tmp_path / "traj.txt"
    proc = _cli("track", root, "--out", out)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == f"dags-slam track: error: {message.format(r=root)}"
    assert not out.exists()
