"""Distorted cameras (issue 14): synthetic sequences distorted by an independent numpy model
(tests/datasets/distort_reference.py, written from the Brown–Conrady formula) and undistorted by
the engine on load must give back the original images and tracking accuracy.

The long tracking check is benches/undistort_ate.py; here 30 frames at 320x240 (TUM fr1
coefficients through intrinsics.yaml) and a 640x480 BONN-named folder (calibration from the name).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import dags_slam
from dags_slam import _core
from dags_slam.datasets import Intrinsics, open_sequence
from dags_slam.eval import ate_from_files
from dags_slam.synth import generate

# Subprocesses import the package this test imports (site-packages in CI, python/ with PYTHONPATH).
PACKAGE_PATH = str(Path(dags_slam.__file__).resolve().parents[1])


_spec = importlib.util.spec_from_file_location(
    "distort_reference", Path(__file__).with_name("distort_reference.py")
)
ref = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ref)

REPO = Path(__file__).resolve().parents[2]
FRAMES = 30
SIZE = (320, 240)
MARGIN = 16  # "away from borders": the fr1 border without source is ~5 px at 320x240
# The synth renders point samples of pixel-scale textures; any bilinear resampling of such
# content (the reference's and ours: they agree to 2e-5 grey levels) loses ~4 grey levels on
# average. A camera's optics band-limit the image; we model that with a Gaussian PSF of
# sigma 1.2 px applied to the rendered colour before distorting (measured mean error 0.6-0.8).
BLUR_SIGMA = 1.2


@pytest.fixture(scope="module")
def fr1_pair(tmp_path_factory):
    """(original, distorted) synth folders, 320x240, distorted with TUM fr1's coefficients."""
    root = tmp_path_factory.mktemp("undistort_fr1")
    original = generate("static", root / "original", frames=FRAMES, size=SIZE, seed=3)
    ref.band_limit(original, BLUR_SIGMA)
    K = _yaml_k(original)
    distorted = ref.distort_sequence(original, root / "distorted", K, ref.TUM_FR1, True)
    return original, distorted


@pytest.fixture(scope="module")
def bonn_pair(tmp_path_factory):
    """(original, rgbd_bonn_*) folders at 640x480 with BONN's K; the distorted one has no
    intrinsics.yaml, so the loader must take BONN's calibration from the folder name."""
    root = tmp_path_factory.mktemp("undistort_bonn")
    fx, fy, cx, cy = ref.BONN_K
    original = generate("static", root / "original", frames=3, size=(640, 480), seed=5,
                        fx=fx, fy=fy, cx=cx, cy=cy)
    ref.band_limit(original, BLUR_SIGMA)
    distorted = ref.distort_sequence(original, root / "rgbd_bonn_synthetic", ref.BONN_K,
                                     ref.BONN, False)
    return original, distorted


def _yaml_k(folder: Path):
    intr = Intrinsics.from_yaml(folder / "intrinsics.yaml")
    return intr.fx, intr.fy, intr.cx, intr.cy


def test_source_map_matches_the_formula():
    K = (517.3, 516.5, 318.6, 255.3)
    undistorter = _core.Undistorter(*K, 640, 480, list(ref.TUM_FR1))
    table = undistorter.source_map()
    su, sv = ref.distorted_source(K, ref.TUM_FR1, 640, 480)
    assert table.shape == (480, 640, 2) and table.dtype == np.float32
    assert np.abs(table[..., 0] - su).max() < 1e-3
    assert np.abs(table[..., 1] - sv).max() < 1e-3
    # The stored fr1 image does not cover the undistorted corners (barrel-out at the left).
    assert su[240, 0] < -0.5 and sv.max() > 479.5


def test_zero_coefficients_give_the_input_back():
    undistorter = _core.Undistorter(300.0, 300.0, 160.0, 120.0, 320, 240, [0.0] * 5)
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 4.0, (240, 320)).astype(np.float32)
    assert np.array_equal(undistorter.colour(rgb), rgb)
    assert np.array_equal(undistorter.depth(depth), depth)


def _compare(original: Path, distorted: Path, K, d, frames):
    """Colour mean error away from the borders and depth exactness against the originals."""
    orig_seq = open_sequence(original)
    dist_seq = open_sequence(distorted)
    width, height = orig_seq.intrinsics.width, orig_seq.intrinsics.height
    # Where the nearest-neighbour round trip lands back on the same pixel p: our undistorted
    # depth at p samples distorted pixel q = round(distort(p)), which the reference filled from
    # round(undistort(q)); if that is p, the value must be the original's at p, bit for bit.
    su, sv = ref.distorted_source(K, d, width, height)
    covered = ref.inside(su, sv, width, height)
    qu, qv = ref.nearest_index(su, sv, width, height)
    ru, rv = ref.undistorted_source(K, d, width, height)
    back_u, back_v = ref.nearest_index(ru[qv, qu], rv[qv, qu], width, height)
    pu, pv = ref.pixel_grid(width, height)
    # Skip pixels whose source lies within 1e-3 px of a rounding boundary (float32 table).
    unambiguous = (np.abs((su + 0.5) % 1 - 0.5) < 0.499) & (np.abs((sv + 0.5) % 1 - 0.5) < 0.499)
    back_inside = ref.inside(ru[qv, qu], rv[qv, qu], width, height)
    same = covered & unambiguous & back_inside & (back_u == pu) & (back_v == pv)
    assert same.mean() > 0.5, same.mean()
    inner = np.zeros((height, width), bool)
    inner[MARGIN:-MARGIN, MARGIN:-MARGIN] = True
    colour_errors = []
    for index in frames:
        a, b = orig_seq[index], dist_seq[index]
        assert b.rgb.shape == a.rgb.shape and b.depth.dtype == np.float32
        colour_errors.append(np.abs(b.rgb.astype(float) - a.rgb.astype(float))[inner].mean())
        assert np.array_equal(b.depth[same], a.depth[same])
        # Everywhere else a depth is 0 or a value of the original (never a blend).
        valid = b.depth > 0
        assert np.isin(b.depth[valid], a.depth).all()
        # Outside the stored image's coverage everything is 0.
        assert (b.depth[~covered] == 0).all() and (b.rgb[~covered] == 0).all()
    return colour_errors


def test_fr1_images_round_trip(fr1_pair):
    original, distorted = fr1_pair
    seq = open_sequence(distorted)
    K = _yaml_k(original)
    assert seq.stored_intrinsics.distortion == ref.TUM_FR1
    assert seq.intrinsics.distortion is None and seq[0].intrinsics.distortion is None
    assert (seq.intrinsics.fx, seq.intrinsics.fy, seq.intrinsics.cx, seq.intrinsics.cy) == K
    errors = _compare(original, distorted, K, ref.TUM_FR1, (0, 14, 29))
    assert max(errors) < 1.0, errors


def test_bonn_named_folder_round_trip(bonn_pair):
    original, distorted = bonn_pair
    assert not (distorted / "intrinsics.yaml").exists()
    seq = open_sequence(distorted)
    assert seq.stored_intrinsics == Intrinsics.for_bonn()
    assert seq.intrinsics == Intrinsics.for_bonn().undistorted()
    errors = _compare(original, distorted, ref.BONN_K, ref.BONN, (0, 2))
    assert max(errors) < 1.0, errors


def _track(folder: Path, out: Path) -> float:
    proc = subprocess.run(
        [sys.executable, "-m", "dags_slam", "track", str(folder), "--out", str(out)],
        capture_output=True, text=True, cwd=REPO, env={"PYTHONPATH": PACKAGE_PATH,
                                                     "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, proc.stderr
    assert " 0 lost" in proc.stderr, proc.stderr
    result = ate_from_files(folder / "groundtruth.txt", out)
    assert result.pairs == FRAMES
    return result.rmse


def test_fr1_track_ate_close_to_the_undistorted_original(fr1_pair, tmp_path):
    original, distorted = fr1_pair
    base = _track(original, tmp_path / "original.txt")
    undistorted = _track(distorted, tmp_path / "distorted.txt")
    # The rule: within 10 % of the undistorted original (measured here: 0.348 cm
    # original, 0.309 cm distorted + undistorted). Full length: benches/undistort_ate.py.
    assert undistorted <= 1.10 * base, (base, undistorted)


def test_mask_folders_of_a_distorted_sequence_are_undistorted_like_its_frames(fr1_pair, tmp_path):
    """``--gt-masks`` / ``--masks`` on a distorted sequence: the masks are stored in the raw
    (distorted) geometry; the prior the tracker gets must match the frame's own undistorted
    ``instance_mask`` (the loader's path), not the raw file."""
    import json
    import shutil

    from dags_slam.semantics.factory import make_segmenter

    _, distorted = fr1_pair
    folder = tmp_path / "distorted_with_masks"
    shutil.copytree(distorted, folder)
    (folder / "masks").mkdir()
    seq = open_sequence(folder)
    h, w = seq.intrinsics.height, seq.intrinsics.width
    raw = np.zeros((h, w), np.uint16)
    raw[: h // 3, : w // 3] = 1  # a person in the top-left corner, where fr1 warps most
    raw[h // 2 :, w // 2 :] = 2  # a chair
    for frame in seq:
        cv2.imwrite(str(folder / "masks" / f"{frame.stem}.png"), raw)
    (folder / "masks" / "classes.json").write_text(json.dumps({"1": 0, "2": 56}))
    seq = open_sequence(folder)
    for kwargs in ({"gt_masks": True, "sequence_dir": folder}, {"masks": folder / "masks"}):
        segmenter = make_segmenter(frames=seq, **kwargs)
        result = segmenter.segment_frame(seq[0], index=0)
        ids = {inst.class_id: inst.mask for inst in result.instances}
        expected = seq[0].instance_mask
        assert np.array_equal(ids[0], expected == 1) and np.array_equal(ids[56], expected == 2)
        assert not np.array_equal(ids[0], raw == 1)  # the corner moved: the remap was applied
