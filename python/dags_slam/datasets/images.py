"""Image readers for sequence folders (SPEC, File formats), with checks that name the file.

* colour: 8-bit PNG/JPEG, returned H x W x 3 uint8 **RGB** (OpenCV reads BGR; converted here);
  a grey image is replicated to three channels, an alpha channel is dropped.
* depth: single-channel uint16 PNG, returned float32 metres (value / depth_scale; 0 = missing).
* instance masks ``masks/<stem>.png``: single-channel uint16 (or uint8) ids, 0 = background.
* dynamic masks ``dynamic/<stem>.png``: uint8, 255 = moving surface; returned as bool.

Every image must have the intrinsics' width x height.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Union

import cv2
import numpy as np

from dags_slam.datasets.intrinsics import Intrinsics
from dags_slam.errors import DatasetError

PathLike = Union[str, Path]


def _read(path: Path) -> np.ndarray:
    """The image with its channels as stored (RGB order for colour).

    PNG files go through the compiled core's decoder (``_core.read_png``, the `png` crate:
    2.5x faster than OpenCV's on the generator's 640x480 frames, docs/datasets.md), imported
    here so that the pure-Python modules load without it; anything else, and every file when
    the core is not built, through OpenCV.
    """
    if not path.is_file():
        raise DatasetError(f"{path}: image file not found")
    if path.suffix.lower() == ".png":
        try:
            from dags_slam._core import read_png
        except ImportError:
            read_png = None
        if read_png is not None:
            try:
                return read_png(path)
            except ValueError:
                pass  # not a PNG after all: OpenCV sniffs the format
            except OSError as e:
                raise DatasetError(f"{path}: unreadable image ({e.strerror or e})") from None
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DatasetError(f"{path}: unreadable image (not a valid PNG/JPEG file)")
    if image.ndim == 3 and image.shape[2] == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    elif image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGBA)
    return image


def _check_size(path: Path, image: np.ndarray, intrinsics: Optional[Intrinsics]) -> None:
    if intrinsics is None:
        return
    height, width = image.shape[:2]
    if (width, height) != (intrinsics.width, intrinsics.height):
        raise DatasetError(
            f"{path}: image is {width}x{height} but the intrinsics say "
            f"{intrinsics.width}x{intrinsics.height}"
        )


def load_rgb(path: PathLike, intrinsics: Optional[Intrinsics] = None) -> np.ndarray:
    """Read a colour image as (H, W, 3) uint8 RGB."""
    path = Path(path)
    image = _read(path)
    if image.dtype != np.uint8:
        raise DatasetError(f"{path}: colour image must be 8-bit, got {image.dtype}")
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    elif image.shape[2] == 2:  # grey + alpha
        image = np.repeat(image[:, :, :1], 3, axis=2)
    elif image.shape[2] == 4:
        image = image[:, :, :3]
    elif image.shape[2] != 3:
        raise DatasetError(f"{path}: colour image has {image.shape[2]} channels")
    _check_size(path, image, intrinsics)
    return np.ascontiguousarray(image)


def load_depth(path: PathLike, intrinsics: Intrinsics) -> np.ndarray:
    """Read a uint16 depth PNG as (H, W) float32 metres (0 where the sensor had no depth)."""
    path = Path(path)
    image = _read(path)
    if image.ndim != 2 or image.dtype != np.uint16:
        channels = 1 if image.ndim == 2 else image.shape[2]
        raise DatasetError(
            f"{path}: depth image must be single-channel uint16, got {channels} channel(s) "
            f"of {image.dtype}"
        )
    _check_size(path, image, intrinsics)
    scale = intrinsics.depth_scale
    if float(np.float32(scale)) == scale:
        # uint16 and the scale are exact in float32, so one correctly rounded float32 division
        # equals the float64 division rounded to float32 (double rounding is innocuous at
        # 53 >= 2 * 24 + 2 bits), at a quarter of the time.
        return np.divide(image, np.float32(scale), dtype=np.float32)
    return (image.astype(np.float64) / scale).astype(np.float32)


def load_instance_mask(path: PathLike, intrinsics: Optional[Intrinsics] = None) -> np.ndarray:
    """Read ``masks/<stem>.png`` as (H, W) uint16 instance ids (0 = background)."""
    path = Path(path)
    image = _read(path)
    if image.ndim != 2 or image.dtype not in (np.uint8, np.uint16):
        raise DatasetError(f"{path}: instance mask must be a single-channel uint16 PNG")
    _check_size(path, image, intrinsics)
    return image.astype(np.uint16)


def load_dynamic_mask(path: PathLike, intrinsics: Optional[Intrinsics] = None) -> np.ndarray:
    """Read ``dynamic/<stem>.png`` (uint8, 255 = moving) as an (H, W) bool array."""
    path = Path(path)
    image = _read(path)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise DatasetError(f"{path}: dynamic mask must be a single-channel uint8 PNG")
    _check_size(path, image, intrinsics)
    return image > 127
