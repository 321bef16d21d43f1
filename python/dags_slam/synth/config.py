"""Defaults and presets of ``dags-slam synth`` (mirrored, with sources, in configs/synth.yaml).

``SynthConfig`` holds every tunable value; ``PRESETS`` maps each preset name to the overrides it
applies on top of the defaults. A test checks that configs/synth.yaml and these defaults agree.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Optional

from dags_slam.errors import DatasetError
from dags_slam.synth.sensor import DepthModel


@dataclass
class SynthConfig:
    # Camera (TUM fr3 intrinsics at 640x480; scaled to other sizes).
    fx: float = 535.4
    fy: float = 539.2
    cx: float = 320.1
    cy: float = 247.6
    depth_scale: float = 5000.0
    fps: float = 30.0
    # Trajectory and room.
    trajectory: str = "walking_xyz"
    camera_height: float = 1.35
    # Actors.
    people: int = 2
    sitting: bool = True
    walk_speed: float = 1.0
    person_tracking: bool = False
    balloon: bool = False
    carried_box: bool = False
    cutouts: bool = False
    posters: bool = False
    lateral_walker: bool = False
    # Shading.
    ambient: float = 0.45
    diffuse: float = 0.55
    # Depth model: the sensor model's defaults (synth/sensor.py, DepthModel); `depth_noise` is
    # its `enabled`, and the generator passes every other field of the same name through.
    depth_noise: bool = DepthModel.enabled
    depth_min: float = DepthModel.depth_min
    depth_max: float = DepthModel.depth_max
    sigma0: float = DepthModel.sigma0
    sigma2: float = DepthModel.sigma2
    baseline_m: float = DepthModel.baseline_m
    subpixel: float = DepthModel.subpixel
    projector_shadow: bool = DepthModel.projector_shadow
    edge_relative: float = DepthModel.edge_relative
    edge_hole_prob: float = DepthModel.edge_hole_prob
    dark_albedo: float = DepthModel.dark_albedo
    dark_hole_prob: float = DepthModel.dark_hole_prob
    grazing_cos: float = DepthModel.grazing_cos
    grazing_hole_prob: float = DepthModel.grazing_hole_prob
    dropout_prob: float = DepthModel.dropout_prob
    # Colour model.
    rgb_noise_sigma: float = 2.0
    exposure_changes: bool = False
    exposure_amplitude: float = 0.25
    exposure_period_s: float = 7.0
    motion_blur: bool = False
    exposure_time_s: float = 0.02
    blur_taps: int = 5
    # Colour samples per pixel along each axis (box filter over the pixel's area, as a sensor
    # integrates): 1 = one ray through the pixel centre. Depth, masks and geometry always come
    # from the centre ray. Textures are point-sampled, so at 1 a texel smaller than the pixel
    # footprint aliases differently in every view (docs/synth.md).
    pixel_samples: int = 1
    # Ground truth.
    dynamic_speed: float = 0.01
    velocity_dt: float = 0.005
    cloud_spacing: float = 0.01
    cloud_views: int = 40
    png_compression: int = 1
    extra: dict = field(default_factory=dict)

    def with_overrides(self, overrides: dict[str, Any]) -> SynthConfig:
        names = {f.name: f for f in dataclasses.fields(self)}
        values = {}
        for key, value in overrides.items():
            if key not in names or key == "extra":
                raise DatasetError(
                    f"unknown synth option {key!r}; known: {', '.join(sorted(names))}"
                )
            default = getattr(self, key)
            try:
                if isinstance(default, bool):
                    value = _as_bool(value)
                elif isinstance(default, int):
                    value = int(value)
                elif isinstance(default, float):
                    value = float(value)
                elif isinstance(default, str):
                    value = str(value)
            except (TypeError, ValueError):
                raise DatasetError(f"synth option {key}: bad value {value!r}") from None
            _check_range(key, value)
            values[key] = value
        return dataclasses.replace(self, **values)


# Options that must be strictly positive; `*_prob` options are probabilities; every other
# number must be finite and non-negative.
_POSITIVE = {"fx", "fy", "depth_scale", "fps", "depth_max", "subpixel", "baseline_m",
             "exposure_period_s", "blur_taps", "pixel_samples", "cloud_spacing", "cloud_views",
             "velocity_dt"}


def _check_range(key: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if not math.isfinite(value):
        raise DatasetError(f"synth option {key}: must be finite, got {value!r}")
    if key.endswith("_prob") and not 0.0 <= value <= 1.0:
        raise DatasetError(f"synth option {key}: a probability in [0, 1], got {value!r}")
    if key in _POSITIVE and not value > 0:
        raise DatasetError(f"synth option {key}: must be positive, got {value!r}")
    if key not in ("cx", "cy") and value < 0:
        raise DatasetError(f"synth option {key}: must not be negative, got {value!r}")


def _as_bool(value) -> bool:
    if isinstance(value, bool):
        return value
    if str(value).lower() in ("1", "true", "yes", "on"):
        return True
    if str(value).lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(value)


TUM_SEQUENCES = ("walking_xyz", "walking_static", "walking_rpy", "walking_halfsphere")

PRESETS: dict[str, dict[str, Any]] = {
    "static": dict(trajectory="walking_xyz", people=0),
    "walking_xyz": dict(trajectory="walking_xyz", people=2),
    "walking_static": dict(trajectory="walking_static", people=2),
    "walking_rpy": dict(trajectory="walking_rpy", people=2, motion_blur=True),
    "walking_halfsphere": dict(
        trajectory="walking_halfsphere", people=2, motion_blur=True, exposure_changes=True
    ),
    "crowd": dict(trajectory="walking_xyz", people=5, exposure_changes=True),
    "person_tracking": dict(trajectory="walking_xyz", people=1, person_tracking=True),
    "balloon": dict(trajectory="walking_xyz", people=1, balloon=True),
    "moving_box": dict(trajectory="walking_xyz", people=1, carried_box=True),
    "people_photo": dict(trajectory="walking_xyz", people=0, cutouts=True),
    "people_posters": dict(trajectory="walking_xyz", people=0, cutouts=True, posters=True,
                           lateral_walker=True),
}

PRESET_HELP = {
    "static": "no actors (the room only): a static-world control",
    "walking_xyz": "two people walking, stopping, sitting; camera on TUM fr3 walking_xyz",
    "walking_static": "two people; camera nearly still (TUM fr3 walking_static)",
    "walking_rpy": "two people; camera mostly rotating (TUM fr3 walking_rpy), motion blur",
    "walking_halfsphere": "two people; camera on a half-sphere, motion blur, exposure drift",
    "crowd": "five people walking through the view, exposure drift",
    "person_tracking": "one person kept ~1.15 m ahead of the camera (fills up to ~50% of view)",
    "balloon": "a drifting balloon (class -1) and one person (BONN balloon-like)",
    "moving_box": "a person carrying a box (box class -1) (BONN moving_box-like)",
    "people_photo": "real person photos on cards (needs --people-dir), detectable by COCO models",
    "people_posters": "people_photo's moving photo cards, one pacing sideways along the "
                      "epipolar lines, and the same photos hung static on the front wall",
}


def preset_config(name: str, overrides: Optional[dict[str, Any]] = None) -> SynthConfig:
    if name not in PRESETS:
        raise DatasetError(f"unknown preset {name!r}; choose one of: {', '.join(PRESETS)}")
    cfg = SynthConfig().with_overrides(PRESETS[name])
    return cfg.with_overrides(overrides or {})
