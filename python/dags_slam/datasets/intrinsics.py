"""Pinhole camera intrinsics of an RGB-D sequence and the published TUM / BONN calibrations.

SPEC (File formats): a sequence folder may carry ``intrinsics.yaml`` with keys
``fx fy cx cy width height depth_scale`` and optional ``distortion: [k1, k2, p1, p2, k3]``;
without it the TUM loader takes the freiburg1/2/3 calibration from the folder name
(``rgbd_dataset_freiburg3_*``) and BONN's from ``rgbd_bonn_*``.

Sources of the built-in values:

* TUM RGB-D "File Formats" page (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats,
  "Intrinsic Camera Calibration of the Kinect"): freiburg1 517.3 516.5 318.6 255.3,
  d = 0.2624 -0.9531 -0.0054 0.0026 1.1633; freiburg2 520.9 521.0 325.1 249.7,
  d = 0.2312 -0.7849 -0.0033 -0.0001 0.9172; freiburg3 535.4 539.2 320.1 247.6 (its images are
  already undistorted, so no distortion); 640x480; depth factor 5000.
* BONN RGB-D Dynamic Dataset page (https://www.ipb.uni-bonn.de/data/rgbd-dynamic-dataset/,
  Palazzolo et al., IROS 2019): fx 542.822841, fy 542.576870, cx 315.593520, cy 237.756098,
  d0..d4 = 0.039903 -0.099343 -0.000730 -0.000144 0.000000; 640x480; depth factor 5000 (same
  format as TUM).

The TUM fr1/fr2 and BONN images are stored distorted. :func:`dags_slam.datasets.open_sequence`
undistorts them (``dags_slam._core.Undistorter``) and reports :meth:`Intrinsics.undistorted`:
the same K with no distortion, which is what tracking, mapping and evaluation see.

Validation (every field named, with the file when read from YAML): fx, fy finite in
[1, 1e6] px; the principal point inside the image (0 <= cx <= width, 0 <= cy <= height);
width and height integers in [1, 32768]; depth_scale (PNG units per metre) finite in
[1, 1e6] (TUM/BONN 5000, millimetre PNGs 1000); distortion exactly five finite numbers.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Optional, Tuple, Union

import numpy as np

from dags_slam import yamlio
from dags_slam.errors import DatasetError

PathLike = Union[str, Path]
Distortion = Tuple[float, float, float, float, float]

_DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3")
_REQUIRED_KEYS = ("fx", "fy", "cx", "cy", "width", "height")

_TUM = {
    1: (517.3, 516.5, 318.6, 255.3, (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)),
    2: (520.9, 521.0, 325.1, 249.7, (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)),
    3: (535.4, 539.2, 320.1, 247.6, None),
}
_BONN = (
    542.822841,
    542.576870,
    315.593520,
    237.756098,
    (0.039903, -0.099343, -0.000730, -0.000144, 0.000000),
)

MAX_IMAGE_SIDE = 32768
"""Largest accepted width or height (pixels)."""
FOCAL_RANGE = (1.0, 1.0e6)
"""Accepted fx, fy (pixels)."""
DEPTH_SCALE_RANGE = (1.0, 1.0e6)
"""Accepted depth_scale (PNG units per metre): admits TUM's 5000 and millimetre PNGs' 1000."""

_TUM_NAME = re.compile(r"^rgbd_dataset_freiburg([123])(_|$)")
_BONN_NAME = re.compile(r"^rgbd_bonn(_|$)")


def _real(name: str, value: object) -> float:
    """``value`` as a finite float, or a DatasetError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise DatasetError(f"intrinsics: {name} must be a number, got {value!r}")
    result = float(value)
    if not math.isfinite(result):
        kind = "a finite number" if name in ("cx", "cy") else "a positive finite number"
        raise DatasetError(f"intrinsics: {name} must be {kind}, got {value!r}")
    return result


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (pixels), image size, depth PNG factor and optional distortion.

    ``depth_scale`` is the PNG value of one metre (TUM/BONN: 5000). ``distortion`` is OpenCV's
    ``(k1, k2, p1, p2, k3)`` or ``None`` for an undistorted image.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_scale: float = 5000.0
    distortion: Optional[Distortion] = None

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "depth_scale", "cx", "cy"):
            object.__setattr__(self, name, _real(name, getattr(self, name)))
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value <= 0:
                raise DatasetError(
                    f"intrinsics: {name} must be a positive integer, got {value!r}"
                )
            if value > MAX_IMAGE_SIDE:
                raise DatasetError(
                    f"intrinsics: {name} must be at most {MAX_IMAGE_SIDE} pixels, got {value!r}"
                )
            object.__setattr__(self, name, int(value))
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not FOCAL_RANGE[0] <= value <= FOCAL_RANGE[1]:
                raise DatasetError(
                    f"intrinsics: {name} must be a positive finite number in "
                    f"[{FOCAL_RANGE[0]:g}, {FOCAL_RANGE[1]:g}] pixels, got {value!r}"
                )
        if not DEPTH_SCALE_RANGE[0] <= self.depth_scale <= DEPTH_SCALE_RANGE[1]:
            raise DatasetError(
                f"intrinsics: depth_scale must be a positive finite number in "
                f"[{DEPTH_SCALE_RANGE[0]:g}, {DEPTH_SCALE_RANGE[1]:g}] PNG units per metre "
                f"(TUM: 5000, millimetres: 1000), got {self.depth_scale!r}"
            )
        for name, size in (("cx", self.width), ("cy", self.height)):
            value = getattr(self, name)
            if not 0.0 <= value <= size:
                side = "width" if name == "cx" else "height"
                raise DatasetError(
                    f"intrinsics: {name} must lie inside the image, in [0, {side} = {size}], "
                    f"got {value!r}"
                )
        if self.distortion is not None:
            if isinstance(self.distortion, (str, bytes)) or not isinstance(
                self.distortion, Iterable
            ):
                raise DatasetError(
                    f"intrinsics: distortion must be 5 finite numbers [k1, k2, p1, p2, k3], "
                    f"got {self.distortion!r}"
                )
            dist = tuple(self.distortion)
            if len(dist) != 5 or not all(
                isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
                for v in dist
            ):
                raise DatasetError(
                    f"intrinsics: distortion must be 5 finite numbers [k1, k2, p1, p2, k3], "
                    f"got {self.distortion!r}"
                )
            object.__setattr__(self, "distortion", tuple(float(v) for v in dist))

    @property
    def is_distorted(self) -> bool:
        """True when ``distortion`` has a non-zero coefficient (the images need undistorting)."""
        return self.distortion is not None and any(v != 0.0 for v in self.distortion)

    def undistorted(self) -> Intrinsics:
        """The camera of the undistorted images: the same K, size and depth scale, no
        distortion (SPEC: the undistorted K equals the distorted K)."""
        return replace(self, distortion=None)

    @property
    def K(self) -> np.ndarray:  # noqa: N802 (the conventional name of the camera matrix)
        """The 3x3 camera matrix [fx 0 cx; 0 fy cy; 0 0 1] (float64)."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    @classmethod
    def for_tum(cls, freiburg_id: int) -> Intrinsics:
        """The published calibration of TUM RGB-D freiburg1, 2 or 3 (640x480, factor 5000)."""
        if freiburg_id not in _TUM:
            raise DatasetError(f"unknown TUM camera freiburg{freiburg_id} (expected 1, 2 or 3)")
        fx, fy, cx, cy, dist = _TUM[freiburg_id]
        return cls(fx, fy, cx, cy, 640, 480, 5000.0, dist)

    @classmethod
    def for_bonn(cls) -> Intrinsics:
        """The published calibration of the BONN RGB-D Dynamic Dataset (640x480, factor 5000)."""
        fx, fy, cx, cy, dist = _BONN
        return cls(fx, fy, cx, cy, 640, 480, 5000.0, dist)

    @classmethod
    def from_folder_name(cls, name: str) -> Optional[Intrinsics]:
        """Intrinsics implied by a TUM (``rgbd_dataset_freiburgN_*``) or BONN
        (``rgbd_bonn_*``) folder name, or ``None`` when the name says nothing."""
        match = _TUM_NAME.match(name)
        if match:
            return cls.for_tum(int(match.group(1)))
        if _BONN_NAME.match(name):
            return cls.for_bonn()
        return None

    @classmethod
    def from_yaml(cls, path: PathLike) -> Intrinsics:
        """Read SPEC's ``intrinsics.yaml``; errors name the file and the offending key."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as err:
            raise DatasetError(f"{path}: cannot read intrinsics file ({err.strerror})") from err
        data = yamlio.loads(text, path, error=DatasetError)
        if not isinstance(data, dict):
            raise DatasetError(f"{path}: expected a mapping with keys {', '.join(_REQUIRED_KEYS)}")
        missing = [key for key in _REQUIRED_KEYS if key not in data]
        if missing:
            raise DatasetError(f"{path}: missing key(s) {', '.join(missing)}")
        known = set(_REQUIRED_KEYS) | {"depth_scale", "distortion"}
        unknown = sorted(str(k) for k in data if k not in known)
        if unknown:
            raise DatasetError(f"{path}: unknown key(s) {', '.join(unknown)}")

        def number(key: str) -> float:
            value = data[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise DatasetError(f"{path}: {key} must be a number, got {value!r}")
            return float(value)

        def integer(key: str) -> int:
            value = data[key]
            if isinstance(value, bool) or not isinstance(value, int):
                raise DatasetError(f"{path}: {key} must be an integer, got {value!r}")
            return value

        distortion = data.get("distortion")
        if distortion is not None:
            if not isinstance(distortion, list) or len(distortion) != 5:
                count = (
                    f"{len(distortion)} entries" if isinstance(distortion, list) else "not a list"
                )
                raise DatasetError(
                    f"{path}: distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], "
                    f"got {count}: {distortion!r}"
                )
            for name, value in zip(_DISTORTION_NAMES, distortion):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise DatasetError(
                        f"{path}: distortion {name} must be a number, got {value!r}"
                    )
                if not math.isfinite(value):
                    raise DatasetError(f"{path}: distortion {name} must be finite, got {value!r}")
            distortion = tuple(float(v) for v in distortion)
        depth_scale = number("depth_scale") if "depth_scale" in data else 5000.0
        values = (
            number("fx"),
            number("fy"),
            number("cx"),
            number("cy"),
            integer("width"),
            integer("height"),
            depth_scale,
            distortion,
        )
        try:
            return cls(*values)
        except DatasetError as err:
            raise DatasetError(f"{path}: {str(err).removeprefix('intrinsics: ')}") from err

    def to_yaml(self, path: PathLike) -> None:
        """Write SPEC's ``intrinsics.yaml`` (``distortion`` omitted when ``None``)."""
        data = asdict(self)
        if self.distortion is None:
            del data["distortion"]
        else:
            data["distortion"] = list(self.distortion)
        Path(path).write_text(yamlio.dumps(data, sort_keys=False))
