"""Depth-refined box masks on hand-built RGB-D scenes with known object masks."""

from __future__ import annotations

import numpy as np
import pytest

from dags_slam.semantics.base import box_crop_mask, mask_box, mask_iou
from dags_slam.semantics.depth_refine import DepthRefineConfig, refine_box_mask

H, W = 120, 160


def scene(floor_slope: float = 0.092):
    """A wall at 3 m, a cabinet at 2.4 m, a figure at ~1.9 m, and a floor whose depth runs from
    the wall toward the camera by ``floor_slope`` m per row (0.092: it meets the feet at their
    depth, the hard case; 0.05: it stays behind them)."""
    rows = np.arange(H, dtype=np.float32)[:, None] * np.ones((1, W), np.float32)
    depth = np.full((H, W), 3.0, np.float32)
    floor = rows >= 80
    depth[floor] = (3.0 - (rows[floor] - 80) * floor_slope).astype(np.float32)
    depth[30:80, 70:130] = 2.4  # cabinet behind the figure
    figure = np.zeros((H, W), bool)
    yy, xx = np.mgrid[:H, :W]
    figure |= (yy - 28) ** 2 + (xx - 80) ** 2 <= 8**2  # head
    figure |= (yy >= 36) & (yy < 70) & (xx >= 68) & (xx < 92)  # torso
    figure |= (yy >= 70) & (yy < 92) & (((xx >= 70) & (xx < 78)) | ((xx >= 82) & (xx < 90)))
    # the figure's surface: 1.85-1.95 m with some noise, a few missing-depth pixels
    rng = np.random.default_rng(0)
    depth[figure] = 1.9 + rng.uniform(-0.05, 0.05, figure.sum()).astype(np.float32)
    holes = figure & (rng.random((H, W)) < 0.03)
    depth[holes] = 0.0
    return depth, figure


@pytest.mark.parametrize("floor_slope,min_iou", [(0.05, 0.95), (0.092, 0.85)])
def test_refined_mask_recovers_the_figure_in_front_of_furniture(floor_slope, min_iou):
    depth, figure = scene(floor_slope)
    x1, y1, x2, y2 = mask_box(figure)
    box = (x1 - 4, y1 - 4, x2 + 4, y2 + 4)  # a detector's box is a little loose
    mask, used = refine_box_mask(depth, box)
    assert used
    box_only = box_crop_mask((H, W), box)
    assert mask_iou(box_only, figure) < 0.6  # the plain box would be a poor prior
    assert mask_iou(mask, figure) >= min_iou  # floor at the feet's depth joins in
    assert not (mask & ~box_only).any()


def test_without_depth_the_box_is_the_mask():
    depth = np.zeros((H, W), np.float32)
    box = (10.0, 20.0, 50.0, 60.0)
    mask, used = refine_box_mask(depth, box)
    assert not used
    np.testing.assert_array_equal(mask, box_crop_mask((H, W), box))


def test_box_outside_the_image_gives_an_empty_mask():
    depth, _ = scene()
    mask, used = refine_box_mask(depth, (W + 5.0, 0.0, W + 20.0, 10.0))
    assert not used and not mask.any()


def occluded_scene():
    """A figure at 2.1 m whose middle is hidden by a monitor at 1.7 m; wall at 3 m."""
    depth = np.full((H, W), 3.0, np.float32)
    figure = np.zeros((H, W), bool)
    figure[20:100, 60:100] = True
    depth[figure] = 2.1
    monitor = np.zeros((H, W), bool)
    monitor[50:80, 55:105] = True  # in front of the figure's middle, a little wider
    depth[monitor] = 1.7
    return depth, figure & ~monitor, monitor


def test_fit_prefers_the_cluster_that_fills_the_box_over_an_occluder():
    depth, visible, monitor = occluded_scene()
    box = mask_box(visible)  # the detector boxes the (visible) figure
    mask, _ = refine_box_mask(depth, box)
    assert mask_iou(mask, visible) >= 0.95
    centre, _ = refine_box_mask(depth, box, DepthRefineConfig(method="centre"))
    assert mask_iou(centre, monitor & box_crop_mask((H, W), box)) >= 0.95  # the old rule's miss


def test_claimed_pixels_are_left_to_their_instance():
    depth, visible, monitor = occluded_scene()
    claimed = monitor.copy()
    mask, _ = refine_box_mask(depth, mask_box(visible), claimed=claimed)
    assert not (mask & claimed).any() and mask_iou(mask, visible) >= 0.95
    with pytest.raises(ValueError, match="method"):
        refine_box_mask(depth, (0, 0, 10, 10), DepthRefineConfig(method="nearest"))
