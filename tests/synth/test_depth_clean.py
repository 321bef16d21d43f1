"""``depth_clean/`` and ``static/depth_clean/``: the noise-free depth beside the sensor's."""

from __future__ import annotations

import numpy as np

from dags_slam.datasets import open_sequence
from dags_slam.synth.generator import clean_depth, prepare
from dags_slam.synth.sensor import DepthModel

FRAMES, SIZE = 60, (160, 120)  # as the walking_xyz fixture of tests/synth/conftest.py
STEP = 1 / 5000  # one unit of the uint16 depth PNG


def test_clean_depth_is_the_noise_free_ray_cast_with_and_without_actors(walking_xyz):
    seq = prepare("walking_xyz", frames=FRAMES, size=SIZE, seed=0)
    loaded = open_sequence(walking_xyz)
    for i in (0, 30, 59):
        fr = seq.render(i)
        frame = loaded[i]
        # The room is closed: every ray hits, and the written depth is the render to 0.1 mm.
        assert np.isfinite(fr.depth).all() and np.isfinite(fr.static_depth).all()
        np.testing.assert_allclose(frame.depth_clean, fr.depth, rtol=0, atol=STEP / 2 + 1e-6)
        np.testing.assert_allclose(frame.static_depth_clean, fr.static_depth, rtol=0,
                                   atol=STEP / 2 + 1e-6)
        sensor = seq.sensor(i, fr)  # what generate writes
        np.testing.assert_array_equal(sensor.depth_clean, fr.depth.astype(np.float32))


def test_clean_depth_agrees_with_the_sensor_depth_within_its_noise_and_has_no_holes(walking_xyz):
    loaded = open_sequence(walking_xyz)
    model = DepthModel(fx=loaded.intrinsics.fx, native_fx=535.4)
    near, near_sigma, shadow_holes = [], [], 0
    for frame in list(loaded)[::6]:
        clean, noisy = frame.depth_clean, frame.depth
        static_clean, static_noisy = frame.static_depth_clean, frame.static_depth
        assert (clean > 0).all() and (static_clean > 0).all()
        assert (noisy == 0).any()  # the sensor has holes; the clean depth has none
        valid = noisy > 0
        z, diff = clean[valid].astype(np.float64), (noisy[valid] - clean[valid]).astype(np.float64)
        # Every measured pixel is the clean depth plus axial noise and disparity rounding.
        bound = 6 * model.sigma(z) + model.quantisation_step(z) / 2 + 2 * STEP
        assert (np.abs(diff) <= bound).all()
        band = (z > 1.0) & (z < 2.0)
        near.append(diff[band])
        near_sigma.append(np.sqrt(model.sigma(z[band]) ** 2
                                  + model.quantisation_step(z[band]) ** 2 / 12))
        # Projector shadows of the static scene are holes in static/depth, not in depth_clean.
        shadow = model.shadow_mask(static_clean.astype(np.float64)) & (static_noisy == 0)
        shadow_holes += int(shadow.sum())
        assert (static_clean[shadow] > 0).all()
        # Without actors: equal outside the instance masks, behind the actor inside them.
        outside = frame.instance_mask == 0
        np.testing.assert_array_equal(static_clean[outside], clean[outside])
        assert (static_clean[~outside] >= clean[~outside]).all()
    assert shadow_holes > 100
    diff, sigma = np.concatenate(near), np.concatenate(near_sigma)
    assert diff.size > 5000
    assert np.median(np.abs(diff)) < 0.004  # a few mm at 1-2 m (1.8 mm measured)
    assert abs(np.median(diff)) < 0.0005  # no bias
    assert 0.85 < np.std(diff / sigma) < 1.15  # the spread the sensor model predicts


def test_clean_depth_has_no_range_limits_only_the_png_range():
    z = np.array([[0.1, 0.39, 5.5, 13.0, 13.2, np.inf]])
    np.testing.assert_array_equal(clean_depth(z, 5000.0),
                                  np.array([[0.1, 0.39, 5.5, 13.0, 0.0, 0.0]], np.float32))
