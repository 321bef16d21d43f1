"""The engine's PNG decoder (`_core.read_png`, behind `dags_slam.datasets.images`) against
OpenCV's libpng, a second implementation, on files OpenCV and Pillow wrote and on the real
TUM frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from PIL import Image

from dags_slam import _core
from dags_slam.datasets import load_depth, load_rgb
from dags_slam.datasets.images import load_dynamic_mask, load_instance_mask
from dags_slam.errors import DatasetError


def _opencv(path):
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_colour_grey_and_sixteen_bit_match_opencv(tmp_path, rng):
    bgr = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    bgra = rng.integers(0, 256, (21, 18, 4), dtype=np.uint8)
    grey = rng.integers(0, 256, (19, 23), dtype=np.uint8)
    depth = rng.integers(0, 65536, (31, 29), dtype=np.uint16)
    for name, image in [("bgr", bgr), ("bgra", bgra), ("grey", grey), ("depth", depth)]:
        for level in (0, 9):
            path = tmp_path / f"{name}{level}.png"
            assert cv2.imwrite(str(path), image, [cv2.IMWRITE_PNG_COMPRESSION, level])
            ours = _core.read_png(path)
            theirs = _opencv(path)
            assert ours.dtype == theirs.dtype
            if theirs.ndim == 3:  # OpenCV gives BGR(A), the engine the stored RGB(A)
                channels = [2, 1, 0, 3][: theirs.shape[2]]
                theirs = theirs[:, :, channels]
            np.testing.assert_array_equal(ours, theirs)


def test_palette_and_grey_alpha_expand(tmp_path, rng):
    index = rng.integers(0, 4, (9, 11), dtype=np.uint8)
    palette = Image.fromarray(index, mode="P")
    colours = [10, 20, 30, 200, 100, 0, 0, 255, 0, 7, 7, 7]
    palette.putpalette(colours + [0] * (768 - len(colours)))
    palette.save(tmp_path / "palette.png")
    expected = np.array(colours, dtype=np.uint8).reshape(4, 3)[index]
    np.testing.assert_array_equal(_core.read_png(tmp_path / "palette.png"), expected)
    np.testing.assert_array_equal(load_rgb(tmp_path / "palette.png"), expected)
    la = rng.integers(0, 256, (5, 6, 2), dtype=np.uint8)
    Image.fromarray(la, mode="LA").save(tmp_path / "la.png")
    np.testing.assert_array_equal(_core.read_png(tmp_path / "la.png"), la)
    np.testing.assert_array_equal(load_rgb(tmp_path / "la.png"), np.repeat(la[:, :, :1], 3, 2))


def test_a_transparent_grey_value_adds_no_channel(tmp_path, rng):
    # Pillow writes a tRNS chunk for `transparency`; OpenCV's unchanged read keeps one channel.
    dyn = (rng.random((7, 9)) > 0.5).astype(np.uint8) * 255
    Image.fromarray(dyn, mode="L").save(tmp_path / "d.png", transparency=0)
    ours = _core.read_png(tmp_path / "d.png")
    np.testing.assert_array_equal(ours, _opencv(tmp_path / "d.png"))
    np.testing.assert_array_equal(load_dynamic_mask(tmp_path / "d.png"), dyn > 127)


def test_the_real_tum_frame_matches_opencv(shared):
    frame = shared / "data" / "tum_frame"
    rgb = load_rgb(frame / "TUM_color.png")
    np.testing.assert_array_equal(
        rgb, cv2.cvtColor(_opencv(frame / "TUM_color.png"), cv2.COLOR_BGR2RGB))
    raw = _core.read_png(frame / "TUM_depth.png")
    assert raw.dtype == np.uint16
    np.testing.assert_array_equal(raw, _opencv(frame / "TUM_depth.png"))


def test_masks_read_as_before(tmp_path, rng):
    ids = rng.integers(0, 5, (8, 9), dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "m.png"), ids)
    np.testing.assert_array_equal(load_instance_mask(tmp_path / "m.png"), ids)
    dyn = (rng.random((8, 9)) > 0.5).astype(np.uint8) * 255
    cv2.imwrite(str(tmp_path / "d.png"), dyn)
    np.testing.assert_array_equal(load_dynamic_mask(tmp_path / "d.png"), dyn > 127)


def test_bad_files_name_the_path(tmp_path, rng):
    good = tmp_path / "good.png"
    cv2.imwrite(str(good), rng.integers(0, 256, (16, 16, 3), dtype=np.uint8))
    cut = tmp_path / "cut.png"
    cut.write_bytes(good.read_bytes()[:-30])
    with pytest.raises(ValueError, match="cut.png"):
        _core.read_png(cut)
    with pytest.raises(DatasetError, match=r"cut\.png: unreadable image"):
        load_rgb(cut)
    with pytest.raises(FileNotFoundError, match="missing.png"):
        _core.read_png(tmp_path / "missing.png")
    # A JPEG under a .png name still reads (OpenCV sniffs the format).
    jpeg = tmp_path / "photo.png"
    ok, data = cv2.imencode(".jpg", np.full((8, 8, 3), 90, np.uint8))
    jpeg.write_bytes(data.tobytes())
    assert load_rgb(jpeg).shape == (8, 8, 3)


def test_depth_scale_applies_to_the_decoded_samples(tmp_path):
    from dags_slam.datasets import Intrinsics

    raw = np.array([[0, 5000], [65535, 1]], dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "z.png"), raw)
    for scale in (5000.0, 1000.0, 5000.5, 1.0 / 3.0 * 1e4):  # the last is not a float32
        intr = Intrinsics(fx=1, fy=1, cx=0, cy=0, width=2, height=2, depth_scale=scale)
        depth = load_depth(tmp_path / "z.png", intr)
        assert depth.dtype == np.float32
        # Bit for bit the float64 quotient rounded to float32.
        np.testing.assert_array_equal(depth, (raw.astype(np.float64) / scale).astype(np.float32))
    every = np.arange(65536, dtype=np.uint16).reshape(256, 256)
    cv2.imwrite(str(tmp_path / "all.png"), every)
    intr = Intrinsics(fx=1, fy=1, cx=0, cy=0, width=256, height=256, depth_scale=5000.0)
    np.testing.assert_array_equal(load_depth(tmp_path / "all.png", intr),
                                  (every.astype(np.float64) / 5000.0).astype(np.float32))
