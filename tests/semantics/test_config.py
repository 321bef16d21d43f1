"""configs/semantics.yaml documents the defaults the code actually uses."""

from __future__ import annotations

import inspect
from dataclasses import asdict
from pathlib import Path

import yaml

from dags_slam.semantics.corruption import PRESETS
from dags_slam.semantics.depth_refine import DepthRefineConfig

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "semantics.yaml"


def defaults(cls) -> dict:
    params = inspect.signature(cls.__init__).parameters
    return {k: p.default for k, p in params.items() if p.default is not inspect.Parameter.empty}


def test_config_matches_code_defaults():
    from dags_slam.semantics.detector import DetectorSegmenter
    from dags_slam.semantics.yolo_seg import YoloSegSegmenter

    config = yaml.safe_load(CONFIG.read_text())
    seg = defaults(YoloSegSegmenter)
    for key, value in config["yolo_seg"].items():
        assert seg[key] == value, key
    det = defaults(DetectorSegmenter)
    for key, value in config["detector"].items():
        assert det[key] == value, key
    assert config["depth_refine"] == asdict(DepthRefineConfig())
    for name in ("mild", "severe"):
        preset = asdict(PRESETS[name])
        preset.pop("seed")
        assert config["corruption"][name] == preset
