"""The Python half of the edge binary's sequence-reader parity check.

``crates/dags-cli/tests/integration/dataset_parity.rs`` builds the same hand-made TUM folders
and asserts the same values against the Rust reader (``dags_cli::dataset``); the expectations
below are what
``dags_slam.datasets`` gives, so both suites share them: association with tied differences,
ground truth nearest-within with a tie and a repeated stamp, line numbers, pose bits, pixel
checksums of the undistorted images, the trajectory writer's bytes and the error messages.
Change a value here and there together.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from dags_slam.datasets import Intrinsics, open_sequence, read_trajectory, write_trajectory
from dags_slam.errors import DatasetError

WIDTH, HEIGHT = 16, 12
RGB_TXT = (
    "# colour images\n# timestamp filename\n10.0 rgb/10.000000.png\n10.0333 rgb/10.033300.png\n"
    "10.0625\trgb/10.062500.png\n10.1,rgb/10.100000.png\n10.5 rgb/10.500000.png\n"
)
DEPTH_TXT = (
    "# depth images\n9.9921875 depth/a.png\n10.0078125 depth/b.png\n\n10.04 depth/c.png\n"
    "10.0546875 depth/d.png\n10.11 depth/e.png\n10.3 depth/f.png\n"
)
GT_TXT = (
    "# ground truth\n9.99609375 0.1 0.2 0.3 0.1 -0.2 0.3 0.9\n10.00390625 1 2 3 0 0 0 1\n"
    "10.03125 -1 0.5 2 0.5 0.5 -0.5 0.5\n10.0625 0 0 0 0 0 0 1\n"
    "10.0625 4 5 6 0.0 0.7071 0.0 0.7071\n10.2 0 0 0 0 0 1 0\n"
)
YAML = "fx: 12.0\nfy: 11.0\ncx: 7.5\ncy: 5.5\nwidth: 16\nheight: 12\ndepth_scale: 5000\n"
DISTORTION = "distortion: [0.4, 0.1, 0.01, -0.02, 0.05]\n"


def rgb_pixels(k: int) -> np.ndarray:
    """Colour image ``k`` of rgb.txt, (H, W, 3) RGB."""
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    return np.stack([(u * 16 + v + k * 3) % 256, (u * 7 + v * 13) % 256, (k * 40 + u * v) % 256],
                    axis=2).astype(np.uint8)


def depth_pixels(j: int) -> np.ndarray:
    """Depth image ``j`` of depth.txt, uint16 PNG units (0 on a diagonal pattern)."""
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    value = 1000 + u * 100 + v * 37 + j * 5
    return np.where((u + v + j) % 7 == 0, 0, value).astype(np.uint16)


def build(root: Path, distorted: bool = False) -> Path:
    """The shared folder: lists, ground truth, intrinsics, images, masks."""
    for sub in ("rgb", "depth", "masks", "dynamic"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    (root / "rgb.txt").write_text(RGB_TXT)
    (root / "depth.txt").write_text(DEPTH_TXT)
    (root / "groundtruth.txt").write_text(GT_TXT)
    (root / "intrinsics.yaml").write_text(YAML + (DISTORTION if distorted else ""))
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    for k, stem in enumerate(["10.000000", "10.033300", "10.062500", "10.100000", "10.500000"]):
        cv2.imwrite(str(root / "rgb" / f"{stem}.png"), rgb_pixels(k)[:, :, ::-1])
        ids = ((u // 4) + 10 * (v // 6) + k).astype(np.uint16)
        cv2.imwrite(str(root / "masks" / f"{stem}.png"), ids)
        cv2.imwrite(str(root / "dynamic" / f"{stem}.png"),
                    np.where(u + k > 8, 255, 0).astype(np.uint8))
    for j, name in enumerate("abcdef"):
        cv2.imwrite(str(root / "depth" / f"{name}.png"), depth_pixels(j))
    return root


def checksum(values: np.ndarray) -> int:
    """sum((i + 1) * x[i]) over the flat values (float32: their bit patterns)."""
    flat = np.asarray(values).reshape(-1)
    if flat.dtype == np.float32:
        flat = flat.view(np.uint32)
    flat = flat.astype(np.uint64)
    return int(np.sum(flat * np.arange(1, flat.size + 1, dtype=np.uint64)))


def pose_bits(pose: np.ndarray) -> list:
    return [int(b) for b in np.asarray(pose, dtype=np.float64).reshape(-1).view(np.uint64)]


TIMESTAMPS = [10.0, 10.0333, 10.0625, 10.1]
DEPTH_NAMES = ["a.png", "c.png", "d.png", "e.png"]
RGB_LINES = [3, 4, 5, 6]
DEPTH_LINES = [2, 5, 6, 7]
#: world_from_camera of frames 0-2, row-major float64 bit patterns (frame 3 has none).
POSE_BITS = [
    [0x3fe73dfa9c4b73e0, 0xbfe3896e7bf53897, 0xbfd435e50d79435f, 0x3fb999999999999a,
     0x3fe0d79435e50d79, 0x3fe9435e50d79436, 0xbfd435e50d79435e, 0x3fc999999999999a,
     0x3fdc4b73dfa9c4b7, 0x3fb02b1da46102b4, 0x3feca1af286bca1b, 0x3fd3333333333333,
     0x0000000000000000, 0x0000000000000000, 0x0000000000000000, 0x3ff0000000000000],
    [0x0000000000000000, 0x3ff0000000000000, 0x0000000000000000, 0xbff0000000000000,
     0x0000000000000000, 0x0000000000000000, 0xbff0000000000000, 0x3fe0000000000000,
     0xbff0000000000000, 0x0000000000000000, 0x0000000000000000, 0x4000000000000000,
     0x0000000000000000, 0x0000000000000000, 0x0000000000000000, 0x3ff0000000000000],
    [0x0000000000000000, 0x0000000000000000, 0x3ff0000000000001, 0x4010000000000000,
     0x0000000000000000, 0x3ff0000000000001, 0x0000000000000000, 0x4014000000000000,
     0xbff0000000000001, 0x0000000000000000, 0x0000000000000000, 0x4018000000000000,
     0x0000000000000000, 0x0000000000000000, 0x0000000000000000, 0x3ff0000000000000],
]
#: checksum() of rgb, depth, instance_mask, dynamic_mask of frame 0 with DISTORTION.
DISTORTED_CHECKSUMS = [13116792, 11988544780082, 114605, 6030]
WRITER_TEXT = (
    "# timestamp tx ty tz qx qy qz qw\n"
    "1305031102.175304 1.500000000 -0.000000000 0.000000000 0.000000000 0.000000000 "
    "1.000000000 0.000000000\n"
    "2.500000 0.100000000 0.200000000 0.300000000 0.102597835 -0.205195670 0.307793506 "
    "0.923380517\n"
    "3.000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 "
    "1.000000000\n"
)
#: intrinsics.yaml texts and the error after "<path>" (as Intrinsics.from_yaml words it).
GOOD = "fx: 525.0\nfy: 525.0\ncx: 319.5\ncy: 239.5\nwidth: 640\nheight: 480\n"
YAML_CASES = [
    ("fx: 1\n", ": missing key(s) fy, cx, cy, width, height"),
    ("- 1\n", ": expected a mapping with keys fx, fy, cx, cy, width, height"),
    (GOOD + "zeta: 1\nalpha: 2\n", ": unknown key(s) alpha, zeta"),
    (GOOD.replace("fx: 525.0", "fx: '525'"), ": fx must be a number, got '525'"),
    (GOOD.replace("fx: 525.0", "fx: 0525"), None),
    (GOOD.replace("width: 640", "width: 640.0"), ": width must be an integer, got 640.0"),
    (GOOD.replace("width: 640", "width: true"), ": width must be an integer, got True"),
    (GOOD.replace("width: 640", "width: 0"), ": width must be a positive integer, got 0"),
    (GOOD.replace("height: 480", "height: 40000"),
     ": height must be at most 32768 pixels, got 40000"),
    (GOOD.replace("fx: 525.0", "fx: 0.5"),
     ": fx must be a positive finite number in [1, 1e+06] pixels, got 0.5"),
    (GOOD.replace("fy: 525.0", "fy: .inf"), ": fy must be a positive finite number, got inf"),
    (GOOD.replace("cx: 319.5", "cx: 700"),
     ": cx must lie inside the image, in [0, width = 640], got 700.0"),
    (GOOD + "depth_scale: 0.5\n",
     ": depth_scale must be a positive finite number in [1, 1e+06] PNG units per metre "
     "(TUM: 5000, millimetres: 1000), got 0.5"),
    (GOOD + "distortion: [1, 2]\n",
     ": distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], got 2 entries: [1, 2]"),
    (GOOD + "distortion: abc\n",
     ": distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], got not a list: 'abc'"),
    (GOOD + "distortion: [0, 0, x, 0, 0]\n", ": distortion p1 must be a number, got 'x'"),
    (GOOD + "distortion: [0, 0, 0, .nan, 0]\n", ": distortion p2 must be finite, got nan"),
    (GOOD + "distortion: [1, 2, 3, 4, 5]\n", None),
]
#: groundtruth.txt texts and the error after "<path>".
TRAJECTORY_CASES = [
    ("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n",
     ":2: expected 8 fields 'timestamp tx ty tz qx qy qz qw', got 7"),
    ("1 0 0 0 0 0 0 1\n\n2 0 0 0 0 0 0 1e-7\n", ":3: quaternion has zero length"),
    ("1 0 0 x 0 0 0 1\n", ":1: tz is not a number: 'x'"),
    ("1 0 0 0 0 0 0 inf\n", ":1: qw is not finite: 'inf'"),
    ("# nothing\n", ": no poses in trajectory file"),
    ("1 0 0 0 0 0 0 1\n2.0 \xe9 0 0 0 0 0 1\n", ":2: tx is not a number: '\xe9'"),
    ("1_0 0 0 0 0 0 0 1\n", None),
]


def test_association_poses_and_lines(tmp_path):
    seq = open_sequence(build(tmp_path / "seq"))
    assert len(seq) == 4
    assert [f.timestamp for f in seq] == TIMESTAMPS
    assert [f.rgb_path.name for f in seq] == [f"{t:.6f}.png" for t in TIMESTAMPS]
    assert [f.stem for f in seq] == [f"{t:.6f}" for t in TIMESTAMPS]
    assert [f.depth_path.name for f in seq] == DEPTH_NAMES
    assert [f.rgb_line for f in seq] == RGB_LINES
    assert [f.depth_line for f in seq] == DEPTH_LINES
    assert [pose_bits(f.world_from_camera) for f in seq[:3]] == POSE_BITS
    assert seq[3].world_from_camera is None
    stamps, poses = seq.groundtruth
    assert stamps.tolist() == [9.99609375, 10.00390625, 10.03125, 10.0625, 10.2]
    assert poses[3][:3, 3].tolist() == [4.0, 5.0, 6.0]


def test_images(tmp_path):
    seq = open_sequence(build(tmp_path / "seq"))
    assert seq.intrinsics == Intrinsics(12.0, 11.0, 7.5, 5.5, 16, 12, 5000.0)
    for index, (k, j) in enumerate([(0, 0), (1, 2), (2, 3), (3, 4)]):
        assert np.array_equal(seq[index].rgb, rgb_pixels(k))
        assert np.array_equal(seq[index].depth,
                              (depth_pixels(j).astype(np.float64) / 5000).astype(np.float32))
    assert seq[0].depth[0, 1] == np.float32(1100 / 5000)
    assert seq[0].instance_mask[11, 15] == 13
    assert seq[1].dynamic_mask[0].tolist() == [u + 1 > 8 for u in range(WIDTH)]


def test_distorted(tmp_path):
    seq = open_sequence(build(tmp_path / "seq", distorted=True))
    assert seq.intrinsics.distortion is None
    assert seq.stored_intrinsics.distortion == (0.4, 0.1, 0.01, -0.02, 0.05)
    frame = seq[0]
    sums = [checksum(frame.rgb), checksum(frame.depth), checksum(frame.instance_mask),
            checksum(frame.dynamic_mask)]
    assert sums == DISTORTED_CHECKSUMS


def test_folder_name_calibration(tmp_path):
    root = tmp_path / "rgbd_dataset_freiburg1_edge"
    build(root)
    (root / "intrinsics.yaml").unlink()
    seq = open_sequence(root)
    assert seq.intrinsics == Intrinsics(517.3, 516.5, 318.6, 255.3, 640, 480, 5000.0)
    assert seq.stored_intrinsics.distortion == (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
    with pytest.raises(DatasetError) as err:
        _ = seq[0].rgb
    assert str(err.value) == (f"{root}/rgb/10.000000.png: image is 16x12 but the intrinsics say "
                              f"640x480 (listed at {root}/rgb.txt:3)")


def error_of(root: Path) -> str:
    with pytest.raises(DatasetError) as err:
        open_sequence(root)
    return str(err.value)


def test_open_errors(tmp_path):
    root = build(tmp_path / "seq")
    assert error_of(tmp_path / "none") == f"{tmp_path / 'none'}: sequence folder not found"
    (root / "rgb.txt").write_text("# x\n\n10.0 rgb/missing.png\n")
    assert error_of(root) == f"{root}/rgb.txt:3: listed image {root}/rgb/missing.png not found"
    (root / "rgb.txt").write_text("10.0 rgb\n")
    assert error_of(root) == f"{root}/rgb.txt:1: listed image {root}/rgb is not a file"
    (root / "rgb.txt").write_text("# only comments\n")
    assert error_of(root) == f"{root}/rgb.txt: lists no images"
    (root / "rgb.txt").write_text(RGB_TXT)
    (root / "depth.txt").write_text("9.9921875 depth/a.png\n\n9.9921875 depth/b.png\n")
    assert error_of(root) == f"{root}/depth.txt:3: timestamp 9.9921875 repeats line 1"
    (root / "depth.txt").write_text("20.0 depth/a.png\n")
    assert error_of(root) == (f"{root}: no colour image of rgb.txt has a depth image of "
                              "depth.txt within 0.02 s")
    (root / "depth.txt").write_text(DEPTH_TXT)
    (root / "intrinsics.yaml").unlink()
    assert error_of(root) == (
        f"{root}: cannot tell the camera: add intrinsics.yaml (fx fy cx cy width height "
        "depth_scale) or name the folder rgbd_dataset_freiburg{1,2,3}_* / rgbd_bonn_*")


def test_image_errors_name_the_list_line(tmp_path):
    root = build(tmp_path / "seq")
    (root / "depth" / "a.png").write_bytes(b"not a png")
    cv2.imwrite(str(root / "rgb" / "10.033300.png"), np.zeros((HEIGHT, WIDTH - 1, 3), np.uint8))
    seq = open_sequence(root)
    with pytest.raises(DatasetError) as err:
        _ = seq[0].depth
    assert str(err.value) == (f"{root}/depth/a.png: unreadable image (not a valid PNG/JPEG "
                              f"file) (listed at {root}/depth.txt:2)")
    with pytest.raises(DatasetError) as err:
        _ = seq[1].rgb
    assert str(err.value) == (f"{root}/rgb/10.033300.png: image is 15x12 but the intrinsics "
                              f"say 16x12 (listed at {root}/rgb.txt:4)")


@pytest.mark.parametrize("text, expected", YAML_CASES)
def test_yaml_messages(tmp_path, text, expected):
    path = tmp_path / "intrinsics.yaml"
    path.write_text(text)
    if expected is None:
        Intrinsics.from_yaml(path)
        return
    with pytest.raises(DatasetError) as err:
        Intrinsics.from_yaml(path)
    assert str(err.value) == f"{path}{expected}"


@pytest.mark.parametrize("text, expected", TRAJECTORY_CASES)
def test_trajectory_messages(tmp_path, text, expected):
    path = tmp_path / "groundtruth.txt"
    path.write_text(text, encoding="utf-8")
    if expected is None:
        read_trajectory(path)
        return
    with pytest.raises(DatasetError) as err:
        read_trajectory(path)
    assert str(err.value) == f"{path}{expected}"


def test_writer_bytes(tmp_path):
    from scipy.spatial.transform import Rotation

    p0 = np.eye(4)
    p0[:3, :3] = np.diag([-1.0, -1.0, 1.0])
    p0[:3, 3] = [1.5, -0.0, 1e-10]
    p1 = np.eye(4)
    p1[:3, :3] = Rotation.from_quat([0.1, -0.2, 0.3, 0.9]).as_matrix()
    p1[:3, 3] = [0.1, 0.2, 0.3]
    path = tmp_path / "trajectory.txt"
    write_trajectory(path, [1305031102.1753042, 2.5, 3.0], np.stack([p0, p1, np.eye(4)]))
    assert path.read_bytes() == WRITER_TEXT.encode()
