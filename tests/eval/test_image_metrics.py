"""PSNR / SSIM agree with scikit-image under SPEC's pinned parameters; masked variants, depth L1
and the LPIPS "unavailable" path."""

from __future__ import annotations

import importlib.util

import cv2
import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from dags_slam.eval import depth_l1, lpips_availability, lpips_distance, psnr, ssim, ssim_map


def skimage_ssim(a, b, full=False):
    return structural_similarity(
        a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.0,
        channel_axis=-1, full=full,
    )


def as_float(image):
    return image.astype(np.float64) / 255.0 if image.dtype == np.uint8 else image


def image_pairs(shared):
    rng = np.random.default_rng(3)
    pairs = []
    a = rng.random((48, 64, 3))
    pairs.append(("random", a, np.clip(a + rng.normal(0, 0.1, a.shape), 0, 1)))
    pairs.append(("random-odd", rng.random((23, 37, 3)), rng.random((23, 37, 3))))
    color = cv2.cvtColor(
        cv2.imread(str(shared / "data" / "tum_frame" / "TUM_color.png")), cv2.COLOR_BGR2RGB
    )
    noisy = np.clip(color.astype(np.int16) + rng.integers(-20, 21, color.shape), 0, 255)
    pairs.append(("tum-noise", color, noisy.astype(np.uint8)))
    bus = cv2.cvtColor(cv2.imread(str(shared / "data" / "images" / "bus.jpg")), cv2.COLOR_BGR2RGB)
    bus = bus[100:340, 50:370]
    pairs.append(("bus-blur", bus, cv2.GaussianBlur(bus, (7, 7), 2.0)))
    pairs.append(("identical", bus, bus))
    return pairs


def test_ssim_and_psnr_match_skimage(shared):
    for name, a, b in image_pairs(shared):
        fa, fb = as_float(a), as_float(b)
        assert ssim(a, b) == pytest.approx(skimage_ssim(fa, fb), abs=1e-8), name
        expected_psnr = (
            float("inf") if np.array_equal(fa, fb)
            else peak_signal_noise_ratio(fa, fb, data_range=1.0)
        )
        assert psnr(a, b) == pytest.approx(expected_psnr, abs=1e-8), name


def test_ssim_map_and_masked_ssim_match_skimage_map(shared):
    _, a, b = image_pairs(shared)[2]
    _, full_map = skimage_ssim(as_float(a), as_float(b), full=True)
    ours = ssim_map(a, b)
    assert np.abs(ours - full_map).max() < 1e-8
    mask = np.zeros(a.shape[:2], bool)
    mask[50:300, 100:400] = True
    expected = full_map[5:-5, 5:-5][mask[5:-5, 5:-5]].mean()
    assert ssim(a, b, mask=mask) == pytest.approx(expected, abs=1e-10)
    assert ssim(a, b, mask=np.ones(a.shape[:2], bool)) == pytest.approx(ssim(a, b), abs=1e-12)


def test_masked_psnr_ignores_masked_out_pixels():
    a = np.full((20, 30, 3), 0.5)
    b = a.copy()
    b[:, :10] = 0.0  # a "moving actor" region
    b[:, 10:] += 0.1
    static = np.ones((20, 30), bool)
    static[:, :10] = False
    assert psnr(b, a, mask=static) == pytest.approx(20.0, abs=1e-9)  # MSE 0.01
    full_mse = (10 * 0.25 + 20 * 0.01) / 30
    assert psnr(b, a) == pytest.approx(10 * np.log10(1 / full_mse), abs=1e-9)


def test_depth_l1_valid_pixels_and_mask():
    gt = np.array([[1.0, 2.0, 0.0], [4.0, 0.0, 3.0]])
    rendered = np.array([[1.5, 2.0, 9.0], [0.0, 7.0, 2.0]])
    # valid: 1.0 (0.5), 2.0 (0), 4.0 (4: nothing rendered), 3.0 (1)
    assert depth_l1(rendered, gt) == pytest.approx(5.5 / 4)
    mask = np.array([[True, True, True], [False, True, True]])
    assert depth_l1(rendered, gt, mask=mask) == pytest.approx(1.5 / 3)


def test_metric_input_errors():
    a = np.zeros((20, 20, 3))
    with pytest.raises(ValueError, match="shapes differ"):
        psnr(a, np.zeros((20, 21, 3)))
    with pytest.raises(ValueError, match="NaN"):
        ssim(a, np.full((20, 20, 3), np.nan))
    with pytest.raises(ValueError, match="selects no pixel"):
        psnr(a, a, mask=np.zeros((20, 20), bool))
    with pytest.raises(ValueError, match="at least 11 x 11"):
        ssim(np.zeros((8, 40, 3)), np.zeros((8, 40, 3)))
    with pytest.raises(ValueError, match="uint8 or float"):
        psnr(np.zeros((4, 4), np.int32), np.zeros((4, 4), np.int32))
    with pytest.raises(ValueError, match="no pixel has valid reference depth"):
        depth_l1(np.ones((3, 3)), np.zeros((3, 3)))


def test_lpips_reports_unavailable_without_torch():
    available, reason = lpips_availability()
    image = np.zeros((32, 32, 3), np.uint8)
    if importlib.util.find_spec("torch") is None:
        assert not available and "torch" in reason and reason.startswith("unavailable")
    if not available:
        assert lpips_distance(image, image) is None
    else:  # torch, lpips and local AlexNet weights present: identical images are at distance 0
        assert lpips_distance(image, image) == pytest.approx(0.0, abs=1e-6)
