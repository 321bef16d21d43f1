"""``pixel_samples``: colour box-filtered over the pixel's area, geometry from the centre ray."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dags_slam.errors import DatasetError
from dags_slam.synth.generator import prepare

SIZE = (80, 60)


def _box(image: np.ndarray, n: int) -> np.ndarray:
    h, w = image.shape[0] // n, image.shape[1] // n
    return image.reshape(h, n, w, n, -1).mean(axis=(1, 3))


@pytest.mark.parametrize("preset,frame", [("static", 3), ("walking_xyz", 7)])
def test_colour_is_the_box_filter_of_an_n_times_finer_point_sampled_render(preset, frame):
    n = 2
    seq = prepare(preset, frames=10, size=SIZE, seed=0, pixel_samples=n)
    point = prepare(preset, frames=10, size=SIZE, seed=0)
    fr, centre = seq.render(frame), point.render(frame)
    # The sub-pixel rays of pixel u are the pixel centres of a camera n times finer
    # (u' = n (u + 1/2) - 1/2 + k for k < n): render that camera point-sampled and average.
    cam = point.camera
    fine = dataclasses.replace(cam, fx=cam.fx * n, fy=cam.fy * n, cx=(cam.cx + 0.5) * n - 0.5,
                               cy=(cam.cy + 0.5) * n - 0.5, width=cam.width * n,
                               height=cam.height * n)
    reference = point.scene.render(point.poses[frame], float(point.times[frame]), camera=fine)
    np.testing.assert_allclose(fr.rgb, _box(reference.rgb, n), rtol=0, atol=1e-9)
    np.testing.assert_allclose(fr.static_rgb, _box(reference.static_rgb, n), rtol=0, atol=1e-9)
    # Depth, masks and the ground-truth geometry stay those of the centre ray.
    np.testing.assert_array_equal(fr.depth, centre.depth)
    np.testing.assert_array_equal(fr.instance, centre.instance)
    np.testing.assert_array_equal(fr.static_depth, centre.static_depth)
    # Point-sampled textures alias; the box filter is smoother (less high-frequency energy).
    assert np.abs(np.diff(fr.rgb, axis=1)).mean() < np.abs(np.diff(centre.rgb, axis=1)).mean()


def test_pixel_samples_must_be_positive():
    with pytest.raises(DatasetError, match="pixel_samples"):
        prepare("static", frames=2, size=SIZE, pixel_samples=0)
