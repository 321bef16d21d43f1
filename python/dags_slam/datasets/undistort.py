"""Undistortion of a distorted sequence's images (TUM fr1/fr2, BONN, ``distortion:`` in YAML).

A thin wrapper of the engine's Brown–Conrady remap (``dags_slam._core.Undistorter``,
``crates/dags-core/src/geometry/distortion.rs``): the table is built once per sequence from the
stored camera's K and (k1, k2, p1, p2, k3); colour is sampled bilinearly, depth and label images
(instance ids, dynamic masks) by nearest neighbour, so depth is never blended across an edge and
a missing depth (0) stays missing. The undistorted camera keeps the stored K
(:meth:`Intrinsics.undistorted`); output pixels whose source lies outside the stored image (a few
pixels along the borders for TUM fr1/fr2) are 0 in every image.
"""

from __future__ import annotations

import numpy as np

from dags_slam.datasets.intrinsics import Intrinsics
from dags_slam.errors import DatasetError


class FrameUndistorter:
    """Undistorts the images of one camera. ``source`` (the intrinsics file or the folder name
    the calibration came from) is named in errors about the coefficients."""

    def __init__(self, intrinsics: Intrinsics, source: str) -> None:
        if intrinsics.distortion is None:
            raise ValueError("intrinsics: no distortion to undo")
        try:
            from dags_slam import _core
        except ImportError as err:  # pragma: no cover - the wheel always ships the core
            raise DatasetError(
                f"{source}: undistorting the images needs the compiled core dags_slam._core "
                f"({err})"
            ) from err
        self.intrinsics = intrinsics
        self.source = source
        try:
            self._remap = _core.Undistorter(
                intrinsics.fx,
                intrinsics.fy,
                intrinsics.cx,
                intrinsics.cy,
                intrinsics.width,
                intrinsics.height,
                list(intrinsics.distortion),
            )
        except ValueError as err:
            raise DatasetError(f"{source}: {err}") from err

    def rgb(self, image: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 colour, bilinear."""
        return self._remap.colour(image)

    def depth(self, depth: np.ndarray) -> np.ndarray:
        """(H, W) float32 metres, nearest; 0 stays 0."""
        return self._remap.depth(depth)

    def labels(self, labels: np.ndarray) -> np.ndarray:
        """(H, W) uint16 ids, nearest."""
        return self._remap.labels(labels)

    def mask(self, mask: np.ndarray) -> np.ndarray:
        """(H, W) bool mask, nearest."""
        return self._remap.labels(mask.astype(np.uint16)) > 0

    def source_map(self) -> np.ndarray:
        """(H, W, 2) float32 distorted source (x, y) of every undistorted pixel."""
        return self._remap.source_map()
