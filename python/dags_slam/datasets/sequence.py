"""RGB-D sequence folders in TUM layout (TUM RGB-D, BONN RGB-D Dynamic, ``dags-slam synth``).

Layout (SPEC, File formats): ``rgb.txt``, ``depth.txt``, optional ``groundtruth.txt``, the image
folders they list, optional ``intrinsics.yaml``, ``masks/``, ``dynamic/``, ``depth_clean/``,
``static/rgb``, ``static/depth``, ``static/depth_clean`` and ``static_cloud.ply``.

Frames are the colour images that have a depth image: ``rgb.txt`` and ``depth.txt`` are
associated one-to-one exactly like TUM's ``associate.py`` (|Δt| < ``max_difference``, 0.02 s by
default, greedy by time difference). Each frame's ground-truth pose is the ``groundtruth.txt``
pose with the stamp nearest the colour stamp, when it is closer than ``max_difference`` (TUM's
ground truth runs at 100 Hz, so the nearest pose is at most 5 ms away; no interpolation);
otherwise ``world_from_camera`` is ``None``. Intrinsics come from, in order: the ``intrinsics``
argument, ``intrinsics.yaml``, the folder name (``rgbd_dataset_freiburg{1,2,3}_*``,
``rgbd_bonn_*``). Images are read only when a frame's ``rgb`` / ``depth`` is first accessed;
opening checks that every listed file exists.

Distorted cameras (TUM fr1/fr2, BONN, or ``distortion:`` in ``intrinsics.yaml``) are undistorted
on load by the engine's Brown–Conrady remap (:mod:`dags_slam.datasets.undistort`), built once per
sequence: ``Sequence.intrinsics`` and ``Frame.intrinsics`` are then the undistorted camera (same
K, ``distortion`` None) and every image a frame returns (colour, depth, masks, static renders) is
undistorted; ``Sequence.stored_intrinsics`` keeps the calibration as stored. Errors about an image
name the image and the list line that lists it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple, Union

import numpy as np

from dags_slam.datasets.association import associate, nearest_within
from dags_slam.datasets.images import load_depth, load_dynamic_mask, load_instance_mask, load_rgb
from dags_slam.datasets.intrinsics import Intrinsics
from dags_slam.datasets.textfiles import read_stamped_files
from dags_slam.datasets.trajectory import read_trajectory
from dags_slam.datasets.undistort import FrameUndistorter
from dags_slam.errors import DatasetError

PathLike = Union[str, Path]


@dataclass(eq=False)
class Frame:
    """One associated RGB-D frame; images load on first access and are then cached."""

    timestamp: float
    rgb_path: Path
    depth_path: Path
    intrinsics: Intrinsics
    world_from_camera: Optional[np.ndarray] = None
    root: Optional[Path] = field(default=None, repr=False)
    stored_intrinsics: Optional[Intrinsics] = field(default=None, repr=False)
    """The camera the files were recorded with (``None``: the same as ``intrinsics``)."""
    undistorter: Optional[FrameUndistorter] = field(default=None, repr=False)
    """Applied to every image read when the stored camera is distorted."""
    rgb_line: Optional[int] = field(default=None, repr=False)
    depth_line: Optional[int] = field(default=None, repr=False)

    @property
    def stem(self) -> str:
        """Colour file name without extension: the key of ``masks/<stem>.png`` etc."""
        return self.rgb_path.stem

    @property
    def _stored(self) -> Intrinsics:
        return self.stored_intrinsics or self.intrinsics

    def _listed(self, load, list_name: str, line: Optional[int]):
        """``load()``, its DatasetError extended with the list line naming the image."""
        try:
            return load()
        except DatasetError as err:
            if self.root is None or line is None:
                raise
            raise DatasetError(f"{err} (listed at {self.root / list_name}:{line})") from err

    def _undistort(self, image: Optional[np.ndarray], kind: str) -> Optional[np.ndarray]:
        if image is None or self.undistorter is None:
            return image
        return getattr(self.undistorter, kind)(image)

    @cached_property
    def rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB (undistorted when the stored camera is distorted)."""
        image = self._listed(lambda: load_rgb(self.rgb_path, self._stored), "rgb.txt",
                             self.rgb_line)
        return self._undistort(image, "rgb")

    @cached_property
    def depth(self) -> np.ndarray:
        """(H, W) float32 metres, 0 = missing (undistorted by nearest neighbour)."""
        depth = self._listed(lambda: load_depth(self.depth_path, self._stored), "depth.txt",
                             self.depth_line)
        return self._undistort(depth, "depth")

    def release(self) -> None:
        """Drops the cached ``rgb`` / ``depth`` (read again on the next access). A run over a
        long sequence calls this once a frame is done, so memory does not grow with the frames
        seen (0.5 MiB per 320x240 frame, 2.1 MiB per 640x480 frame)."""
        self.__dict__.pop("rgb", None)
        self.__dict__.pop("depth", None)

    def _optional(self, *parts: str) -> Optional[Path]:
        if self.root is None:
            return None
        path = self.root.joinpath(*parts)
        return path if path.is_file() else None

    @property
    def instance_mask(self) -> Optional[np.ndarray]:
        """``masks/<stem>.png`` as (H, W) uint16 ids, or ``None`` when the sequence has none."""
        path = self._optional("masks", f"{self.stem}.png")
        mask = None if path is None else load_instance_mask(path, self._stored)
        return self._undistort(mask, "labels")

    @property
    def dynamic_mask(self) -> Optional[np.ndarray]:
        """``dynamic/<stem>.png`` as (H, W) bool (True = moving surface), or ``None``."""
        path = self._optional("dynamic", f"{self.stem}.png")
        mask = None if path is None else load_dynamic_mask(path, self._stored)
        return self._undistort(mask, "mask")

    @property
    def static_rgb(self) -> Optional[np.ndarray]:
        """Actor-free render ``static/rgb/<rgb file name>``, or ``None``."""
        path = self._optional("static", "rgb", self.rgb_path.name)
        image = None if path is None else load_rgb(path, self._stored)
        return self._undistort(image, "rgb")

    @property
    def static_depth(self) -> Optional[np.ndarray]:
        """Actor-free depth ``static/depth/<depth file name>`` in metres, or ``None``."""
        path = self._optional("static", "depth", self.depth_path.name)
        depth = None if path is None else load_depth(path, self._stored)
        return self._undistort(depth, "depth")

    @property
    def depth_clean(self) -> Optional[np.ndarray]:
        """Noise-free depth ``depth_clean/<depth file name>`` in metres (``dags-slam synth``: the
        ray-cast depth before the sensor model), or ``None``."""
        path = self._optional("depth_clean", self.depth_path.name)
        depth = None if path is None else load_depth(path, self._stored)
        return self._undistort(depth, "depth")

    @property
    def static_depth_clean(self) -> Optional[np.ndarray]:
        """Noise-free actor-free depth ``static/depth_clean/<depth file name>``, or ``None``."""
        path = self._optional("static", "depth_clean", self.depth_path.name)
        depth = None if path is None else load_depth(path, self._stored)
        return self._undistort(depth, "depth")


class Sequence:
    """An opened sequence folder: ``len(seq)``, ``seq[i]``, ``iter(seq)`` give :class:`Frame`."""

    def __init__(
        self,
        path: Path,
        intrinsics: Intrinsics,
        frames: List[Frame],
        groundtruth: Optional[Tuple[np.ndarray, np.ndarray]],
        stored_intrinsics: Optional[Intrinsics] = None,
    ) -> None:
        self.path = path
        self.intrinsics = intrinsics
        """The camera of the images the frames return (undistorted: ``distortion`` None)."""
        self.stored_intrinsics = stored_intrinsics or intrinsics
        """The calibration of the stored files (with ``distortion`` for TUM fr1/fr2, BONN)."""
        self._frames = frames
        self.groundtruth = groundtruth
        """``(timestamps, world_from_camera)`` of ``groundtruth.txt`` or ``None``."""

    def __len__(self) -> int:
        return len(self._frames)

    def __getitem__(self, index: int) -> Frame:
        return self._frames[index]

    def __iter__(self) -> Iterator[Frame]:
        return iter(self._frames)

    def __repr__(self) -> str:
        return f"Sequence({str(self.path)!r}, frames={len(self)}, intrinsics={self.intrinsics})"

    @property
    def timestamps(self) -> np.ndarray:
        """Colour timestamps of the frames (N,) float64."""
        return np.array([f.timestamp for f in self._frames], dtype=np.float64)

    @property
    def static_cloud_path(self) -> Optional[Path]:
        """``static_cloud.ply`` when the sequence has one."""
        path = self.path / "static_cloud.ply"
        return path if path.is_file() else None

    @cached_property
    def classes(self) -> Optional[Dict[int, int]]:
        """``masks/classes.json``: instance id → COCO class id (−1: a mover no class names)."""
        return _read_id_map(self.path / "masks" / "classes.json", int)

    @cached_property
    def scores(self) -> Optional[Dict[int, float]]:
        """``masks/scores.json``: instance id → detector confidence, when present."""
        return _read_id_map(self.path / "masks" / "scores.json", float)


def _read_id_map(path: Path, kind: type) -> Optional[dict]:
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as err:
        raise DatasetError(f"{path}: cannot read ({err})") from err
    except json.JSONDecodeError as err:
        raise DatasetError(f"{path}:{err.lineno}: invalid JSON ({err.msg})") from err
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: expected an object mapping instance id to value")
    result = {}
    for key, value in data.items():
        try:
            instance = int(key)
        except ValueError:
            raise DatasetError(f"{path}: instance id {key!r} is not an integer") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DatasetError(f"{path}: value of instance {key} is not a number: {value!r}")
        if kind is int and value != int(value):
            raise DatasetError(f"{path}: class of instance {key} is not an integer: {value!r}")
        result[instance] = kind(value)
    return result


def _resolve_intrinsics(root: Path, intrinsics: Optional[Intrinsics]) -> Tuple[Intrinsics, str]:
    """The stored camera and where it came from (named in errors about it)."""
    if intrinsics is not None:
        return intrinsics, f"{root}: intrinsics argument"
    yaml_path = root / "intrinsics.yaml"
    if yaml_path.exists():
        return Intrinsics.from_yaml(yaml_path), str(yaml_path)
    from_name = Intrinsics.from_folder_name(root.name)
    if from_name is not None:
        return from_name, f"{root}: calibration of folder name {root.name!r}"
    raise DatasetError(
        f"{root}: cannot tell the camera: add intrinsics.yaml (fx fy cx cy width height "
        f"depth_scale) or name the folder rgbd_dataset_freiburg{{1,2,3}}_* / rgbd_bonn_*"
    )


def _image_list(root: Path, name: str) -> Tuple[np.ndarray, List[Path], List[int]]:
    list_path = root / name
    rows = read_stamped_files(list_path)
    if not rows:
        raise DatasetError(f"{list_path}: lists no images")
    stamps = []
    paths = []
    lines = []
    seen: Dict[float, int] = {}
    for line, stamp, filename in rows:
        if stamp in seen:
            raise DatasetError(
                f"{list_path}:{line}: timestamp {stamp} repeats line {seen[stamp]}"
            )
        seen[stamp] = line
        image_path = root / filename
        if not image_path.is_file():
            what = "is not a file" if image_path.exists() else "not found"
            raise DatasetError(f"{list_path}:{line}: listed image {image_path} {what}")
        stamps.append(stamp)
        paths.append(image_path)
        lines.append(line)
    return np.asarray(stamps, dtype=np.float64), paths, lines


def open_sequence(
    path: PathLike,
    intrinsics: Optional[Intrinsics] = None,
    max_difference: float = 0.02,
) -> Sequence:
    """Open a TUM-layout sequence folder (TUM RGB-D, BONN, or generic with intrinsics.yaml)."""
    root = Path(path)
    if not root.is_dir():
        what = "is not a folder" if root.exists() else "sequence folder not found"
        raise DatasetError(f"{root}: {what}")
    stored, source = _resolve_intrinsics(root, intrinsics)
    undistorter = FrameUndistorter(stored, source) if stored.is_distorted else None
    camera = stored.undistorted()
    rgb_stamps, rgb_paths, rgb_lines = _image_list(root, "rgb.txt")
    depth_stamps, depth_paths, depth_lines = _image_list(root, "depth.txt")
    rgb_index, depth_index = associate(rgb_stamps, depth_stamps, max_difference)
    if rgb_index.size == 0:
        raise DatasetError(
            f"{root}: no colour image of rgb.txt has a depth image of depth.txt within "
            f"{max_difference} s"
        )
    groundtruth = None
    poses: List[Optional[np.ndarray]] = [None] * rgb_index.size
    gt_path = root / "groundtruth.txt"
    if gt_path.is_file():
        groundtruth = read_trajectory(gt_path)
        gt_index = nearest_within(rgb_stamps[rgb_index], groundtruth[0], max_difference)
        poses = [None if k < 0 else groundtruth[1][k].copy() for k in gt_index]
    frames = [
        Frame(
            timestamp=float(rgb_stamps[i]),
            rgb_path=rgb_paths[i],
            depth_path=depth_paths[j],
            intrinsics=camera,
            world_from_camera=pose,
            root=root,
            stored_intrinsics=stored,
            undistorter=undistorter,
            rgb_line=rgb_lines[i],
            depth_line=depth_lines[j],
        )
        for i, j, pose in zip(rgb_index, depth_index, poses)
    ]
    return Sequence(root, camera, frames, groundtruth, stored)
