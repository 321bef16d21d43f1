"""configs/semantics.yaml documents the defaults the code actually uses; the COCO class table
Python uses is the engine's one table."""

from __future__ import annotations

import ast
import inspect
from dataclasses import asdict
from pathlib import Path

import pytest

from dags_slam import _core, yamlio
from dags_slam.semantics import coco
from dags_slam.semantics.corruption import PRESETS
from dags_slam.semantics.depth_refine import DepthRefineConfig

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "semantics.yaml"


def defaults(cls) -> dict:
    params = inspect.signature(cls.__init__).parameters
    return {k: p.default for k, p in params.items() if p.default is not inspect.Parameter.empty}


def test_config_matches_code_defaults():
    from dags_slam.semantics.detector import DetectorSegmenter
    from dags_slam.semantics.yolo_seg import YoloSegSegmenter

    config = yamlio.load_file(CONFIG)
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


def test_coco_names_are_the_engine_table_and_the_model_metadata(shared):
    # Python holds no copy: the names come from the engine, and they are the names a real
    # YOLO export stores in its metadata (an independent source).
    import onnxruntime as ort

    model = shared / "models" / "yolov8n_seg_320.onnx"
    if not model.is_file():
        pytest.skip(f"{model} absent")
    session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    names = ast.literal_eval(session.get_modelmeta().custom_metadata_map["names"])
    assert coco.COCO_CLASSES == tuple(names[i] for i in range(80))
    assert coco.COCO_CLASSES == tuple(_core.coco_class_names())
    assert coco.class_id("Dining Table") == 60 and coco.class_name(60) == "dining table"
    assert coco.class_name(-1) == "unclassed" and coco.class_name(145) == "class_145"
    with pytest.raises(KeyError, match="'sofa'"):
        coco.class_id("sofa")


# μ per motion group as SPEC (Motion probability) states it, and the groups of a few classes
# (SPEC / mp::classes docs): the one table in configs/mp.yaml and the engine must give these.
SPEC_MU = {"person": 1.0, "animal": 0.9, "vehicle": 0.7, "hand_held": 0.5, "chair": 0.3,
           "furniture": 0.1}
SPEC_GROUPS = {"person": "person", "dog": "animal", "giraffe": "animal", "car": "vehicle",
               "boat": "vehicle", "cup": "hand_held", "laptop": "hand_held", "book": "hand_held",
               "toothbrush": "hand_held", "chair": "chair", "couch": "furniture",
               "bench": "furniture", "refrigerator": "furniture", "vase": "furniture"}


def test_motion_groups_and_mu_come_from_the_one_table():
    mp_yaml = yamlio.load_file(Path(__file__).resolve().parents[2] / "configs" / "mp.yaml")
    config = _core.MpConfig()
    assert _core.coco_motion_groups() == list(SPEC_MU)
    for group, mu in SPEC_MU.items():
        assert mp_yaml["semantic"][group] == mu
    for name, group in SPEC_GROUPS.items():
        class_id = coco.class_id(name)
        assert coco.motion_group(class_id) == group, name
        assert config.class_prior(class_id) == pytest.approx(SPEC_MU[group]), name
    assert coco.motion_group(-1) is None and coco.motion_group(80) is None
    assert config.class_prior(-1) == pytest.approx(mp_yaml["semantic"]["unknown_class"])
    assert config.class_prior(80) == pytest.approx(mp_yaml["semantic"]["unknown_class"])
    # Every class has a group whose μ is the group's.
    for class_id in range(80):
        group = coco.motion_group(class_id)
        assert config.class_prior(class_id) == pytest.approx(SPEC_MU[group])
