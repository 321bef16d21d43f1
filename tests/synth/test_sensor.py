"""The Kinect-like depth model against its defining formulas."""

from __future__ import annotations

import numpy as np

from dags_slam.synth.sensor import ColourModel, DepthModel

FX = 535.4


def flat(z: float, shape=(200, 300)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.full(shape, z), np.ones(shape), np.full(shape, 0.5)


def test_noise_spread_and_disparity_lattice_follow_the_model():
    model = DepthModel(fx=FX, projector_shadow=False, edge_hole_prob=0.0, dropout_prob=0.0)
    for z in (0.8, 2.0, 3.5):
        depth = model.apply(*flat(z), np.random.default_rng(1))
        assert (depth > 0).all()
        # Values sit on the 1/8-pixel disparity lattice z = b f / (k / 8).
        k = model.baseline_m * FX * model.subpixel / depth.astype(np.float64)
        np.testing.assert_allclose(k, np.round(k), atol=2e-3 * k.max())
        expected = np.sqrt(model.sigma(z) ** 2 + model.quantisation_step(z) ** 2 / 12)
        assert 0.9 < depth.std() / expected < 1.1
        assert abs(depth.mean() - z) < 0.1 * expected + 1e-4


def test_sigma_is_quadratic_in_depth_nguyen_2012():
    model = DepthModel(fx=FX)
    np.testing.assert_allclose(model.sigma(np.array([0.4, 1.4, 3.4])),
                               [0.0012, 0.0012 + 0.0019, 0.0012 + 0.0019 * 9])


def test_range_limits_make_holes():
    model = DepthModel(fx=FX, projector_shadow=False, dropout_prob=0.0)
    z = np.tile(np.array([0.3, 0.39, 0.41, 4.9, 5.1, np.inf]), (4, 1))
    depth = model.apply(z, np.ones(z.shape), np.full(z.shape, 0.5), np.random.default_rng(0))
    assert (depth[:, [0, 1, 4, 5]] == 0).all()


def test_projector_shadow_band_has_the_disparity_width():
    model = DepthModel(fx=FX)
    z = np.full((10, 200), 3.0)
    z[:, 120:] = 1.0  # a near surface on the right: the projector's ray to the left is blocked
    shadow = model.shadow_mask(z)
    bf = model.baseline_m * FX
    width = int(np.floor(bf / 1.0 - bf / 3.0))
    expected = np.zeros(200, bool)
    expected[120 - width : 120] = True
    np.testing.assert_array_equal(shadow, np.tile(expected, (10, 1)))


def test_dark_and_grazing_surfaces_lose_depth():
    model = DepthModel(fx=FX, projector_shadow=False, dropout_prob=0.0, edge_hole_prob=0.0)
    z = np.full((100, 100), 2.0)
    cos = np.ones(z.shape)
    lum = np.full(z.shape, 0.5)
    lum[:, :50] = 0.01
    cos[:50] = 0.05
    depth = model.apply(z, cos, lum, np.random.default_rng(3))
    holes = depth == 0
    assert abs(holes[50:, :50].mean() - model.dark_hole_prob) < 0.05
    assert abs(holes[:50, 50:].mean() - model.grazing_hole_prob) < 0.05
    assert holes[50:, 50:].mean() == 0


def test_exposure_gain_drifts_only_when_enabled():
    assert ColourModel().gain(3.0) == 1.0
    model = ColourModel(exposure_changes=True, noise_sigma=0.0)
    gains = [model.gain(t) for t in np.linspace(0, 14, 50)]
    assert max(gains) > 1.1 and min(gains) < 0.9
    rgb = np.full((4, 4, 3), 0.5)
    out = model.apply(rgb, 2.0, np.random.default_rng(0))
    assert (out == np.round(127.5 * model.gain(2.0))).all()
