"""Corrupted-prior protocol: exact effects of dilation/erosion, dropout and delay."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dags_slam.semantics.base import Instance, SegmentationResult, Segmenter, mask_box
from dags_slam.semantics.corruption import (
    PRESETS,
    CorruptedSegmenter,
    CorruptionConfig,
    corrupt,
    morph_mask,
    preset,
)


def square(shape, top, left, side) -> np.ndarray:
    mask = np.zeros(shape, bool)
    mask[top : top + side, left : left + side] = True
    return mask


def lattice_points_in_quarter_disc(radius: int) -> int:
    """#{(i, j) : i, j >= 1, i^2 + j^2 <= r^2}: the pixels a Euclidean dilation adds per corner."""
    return sum(
        1 for i in range(1, radius + 1) for j in range(1, radius + 1) if i * i + j * j <= radius**2
    )


@pytest.mark.parametrize("radius", [1, 3, 5])
def test_dilation_of_a_square_adds_sides_and_rounded_corners(radius):
    side = 11
    mask = square((60, 60), 20, 20, side)
    grown = morph_mask(mask, radius)
    expected = side * side + 4 * side * radius + 4 * lattice_points_in_quarter_disc(radius)
    assert grown.sum() == expected
    assert grown[mask].all()
    assert mask_box(grown) == (20 - radius, 20 - radius, 31 + radius, 31 + radius)


@pytest.mark.parametrize("radius", [1, 3, 5])
def test_erosion_of_a_square_removes_a_band(radius):
    shrunk = morph_mask(square((60, 60), 20, 20, 11), -radius)
    assert shrunk.sum() == (11 - 2 * radius) ** 2
    np.testing.assert_array_equal(
        shrunk, square((60, 60), 20 + radius, 20 + radius, 11 - 2 * radius)
    )


def test_erosion_does_not_eat_from_the_image_border():
    shrunk = morph_mask(square((40, 40), 0, 0, 11), -3)  # touches the top-left corner
    np.testing.assert_array_equal(shrunk, square((40, 40), 0, 0, 8))


def test_zero_radius_and_empty_masks_are_unchanged():
    mask = square((10, 10), 2, 2, 3)
    np.testing.assert_array_equal(morph_mask(mask, 0), mask)
    assert not morph_mask(np.zeros((10, 10), bool), 4).any()


class Scripted(Segmenter):
    """Returns, for call k, instances with ids 10k+1 .. 10k+n (masks: one pixel each)."""

    name = "scripted"

    def __init__(self, per_call: int = 10):
        self.per_call = per_call
        self.calls: list = []

    def _segment(self, rgb, depth, *, stem, index):
        k = len(self.calls)
        self.calls.append((stem, index))
        h, w = rgb.shape[:2]
        instances = []
        for j in range(self.per_call):
            mask = np.zeros((h, w), bool)
            mask[j, k % w] = True
            instances.append(Instance(mask, 0, 0.9, mask_box(mask), instance_id=10 * k + j + 1))
        return SegmentationResult(instances, h, w)


FRAME = np.zeros((12, 12, 3), np.uint8)


def ids(result) -> list[int]:
    return [i.instance_id for i in result]


@pytest.mark.parametrize("seed", [0, 7, 12345])
def test_dropout_removes_the_instances_the_seeded_draws_pick(seed):
    wrapped = CorruptedSegmenter(Scripted(), CorruptionConfig(dropout=0.3, seed=seed))
    draws = np.random.default_rng(seed)  # the protocol: one uniform per instance, in order
    for call in range(3):
        expected = [10 * call + j + 1 for j, u in enumerate(draws.random(10)) if u >= 0.3]
        assert ids(wrapped.segment(FRAME)) == expected


def test_dropout_extremes():
    assert ids(corrupt(Scripted(), CorruptionConfig(dropout=1.0)).segment(FRAME)) == []
    kept = corrupt(Scripted(), CorruptionConfig(dropout=0.0, delay=1)).segment(FRAME)
    assert ids(kept) == []  # delay 1: the first call has no earlier frame


def test_delay_in_calls_returns_the_result_of_call_t_minus_d():
    wrapped = CorruptedSegmenter(Scripted(per_call=2), CorruptionConfig(delay=2))
    got = [ids(wrapped.segment(FRAME)) for _ in range(5)]
    assert got == [[], [], [1, 2], [11, 12], [21, 22]]


def test_delay_with_frame_index_segments_frame_t_minus_d():
    frames = [SimpleNamespace(rgb=FRAME, depth=None, stem=f"f{t:03d}") for t in range(6)]
    inner = Scripted(per_call=1)
    wrapped = CorruptedSegmenter(inner, CorruptionConfig(delay=3), frames=frames)
    assert len(wrapped.segment(FRAME, index=2)) == 0
    assert inner.calls == []
    wrapped.segment(FRAME, index=5, stem="f005")
    assert inner.calls == [("f002", 2)]


def test_dilation_in_the_wrapper_recomputes_boxes():
    wrapped = CorruptedSegmenter(Scripted(per_call=1), CorruptionConfig(dilation_px=2))
    (inst,) = wrapped.segment(FRAME).instances
    # the corner pixel (0, 0) grown by 2 px: only one quadrant lies inside the image
    assert inst.mask.sum() == 1 + 2 * 2 + lattice_points_in_quarter_disc(2)
    assert inst.box == (0.0, 0.0, 3.0, 3.0)


def test_erosion_that_removes_a_mask_drops_the_instance():
    wrapped = CorruptedSegmenter(Scripted(per_call=3), CorruptionConfig(dilation_px=-1))
    assert wrapped.segment(FRAME).instances == []


def test_presets_and_validation():
    assert PRESETS["mild"] == CorruptionConfig(dilation_px=5, dropout=0.10, delay=1)
    assert PRESETS["severe"] == CorruptionConfig(dilation_px=15, dropout=0.30, delay=3)
    assert preset("Severe", seed=4).seed == 4
    assert corrupt(inner := Scripted(), preset("none")) is inner
    with pytest.raises(ValueError, match="unknown corruption preset"):
        preset("extreme")
    with pytest.raises(ValueError, match="dropout"):
        CorruptionConfig(dropout=1.5)
    with pytest.raises(ValueError, match="delay"):
        CorruptionConfig(delay=-1)
