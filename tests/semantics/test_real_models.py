"""Real models on real photos: the shared YOLOv8n-seg and YOLOX-Nano against reference boxes.

The expectations live in ``tests/data/reference_detections.json``, shared with the Rust tests of
``dags-slam-edge`` (``crates/dags-cli/tests/integration/models.rs``): the reference person boxes of
``shared/data/images/README.md`` (each model against its own boxes; the int8 model moves a box
edge by about one quantisation step, hence IoU >= 0.8, not equality), the other classes each
model must find, and the instances these decoders give with onnxruntime (which another runtime
must reproduce).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from dags_slam.semantics.base import box_crop_mask, box_iou
from dags_slam.semantics.coco import COCO_CLASSES, class_id

PERSON = class_id("person")
YOLOV8 = "yolov8n_seg_320.onnx"
YOLOX = "yolox_nano.onnx"
REFERENCES = json.loads(
    (Path(__file__).resolve().parents[1] / "data" / "reference_detections.json").read_text()
)


def photos_with_references(model: str) -> list[str]:
    return sorted(k for k, v in REFERENCES["images"].items() if "persons" in v[model])


def references(image: str, model: str) -> dict:
    return REFERENCES["images"][image][model]


def model_path(shared, name):
    path = shared / "models" / name
    if not path.is_file():
        pytest.skip(f"model fixture {path} is absent")
    return path


def load_rgb(shared, name) -> np.ndarray:
    bgr = cv2.imread(str(shared / "data" / "images" / name))
    assert bgr is not None, name
    return np.ascontiguousarray(bgr[:, :, ::-1])


def as_reference(result) -> list[dict]:
    """A result in the form of the JSON's ``onnxruntime`` lists (how they were written)."""
    return [
        {
            "class": COCO_CLASSES[i.class_id],
            "confidence": round(i.confidence, 4),
            "box": [round(v, 2) for v in i.box],
        }
        for i in result
    ]


def assert_reproduces(found: list[dict], expected: list[dict], model: str, scale: float) -> None:
    """Every expected instance has a found one of its class at box IoU >= the model's
    ``runtime_min_iou`` or with every edge within its ``box_step_px`` (input pixels; ``scale``
    is the letterbox scale), and the counts agree but for instances within its
    ``threshold_margin`` of the threshold."""
    spec, conf = REFERENCES["models"][model], REFERENCES["conf"]
    step = spec["box_step_px"] / scale * (1 + 1e-6)
    unmatched = list(found)
    for exp in expected:
        same = [f for f in unmatched if f["class"] == exp["class"]]
        best = max(same, key=lambda f: box_iou(f["box"], exp["box"]), default=None)
        if best is None or (
            box_iou(best["box"], exp["box"]) < spec["runtime_min_iou"]
            and max(abs(a - b) for a, b in zip(best["box"], exp["box"])) > step
        ):
            assert exp["confidence"] - conf < spec["threshold_margin"], (exp, best)
            continue
        unmatched.remove(best)
    for extra in unmatched:
        assert extra["confidence"] - conf < spec["threshold_margin"], extra


def letterbox_scale(segmenter, rgb: np.ndarray) -> float:
    h, w = rgb.shape[:2]
    return min(segmenter.input.height / h, segmenter.input.width / w)


@pytest.fixture(scope="module")
def yolo_seg(shared):
    from dags_slam.semantics.yolo_seg import YoloSegSegmenter

    return YoloSegSegmenter(model_path(shared, YOLOV8), conf=0.5, providers="cpu", threads=2)


@pytest.fixture(scope="module")
def yolox(shared):
    from dags_slam.semantics.detector import DetectorSegmenter

    return DetectorSegmenter(model_path(shared, YOLOX), conf=0.5, providers="cpu", threads=2)


@pytest.mark.parametrize("image", photos_with_references(YOLOV8))
def test_yolov8n_seg_finds_reference_persons_with_masks(shared, yolo_seg, image):
    rgb = load_rgb(shared, image)
    result = yolo_seg.segment(rgb)
    persons = [i for i in result if i.class_id == PERSON]
    min_iou = REFERENCES["models"][YOLOV8]["reference_min_iou"]
    for ref in references(image, YOLOV8)["persons"]:
        best = max(persons, key=lambda i: box_iou(i.box, ref))
        assert box_iou(best.box, ref) >= min_iou, (image, ref, best.box)
        assert best.confidence > 0.5
        assert best.mask.shape == rgb.shape[:2]
        inside = best.mask & box_crop_mask(rgb.shape[:2], best.box)
        assert best.mask.sum() == inside.sum(), "mask leaves its box"
        box_area = (best.box[2] - best.box[0]) * (best.box[3] - best.box[1])
        assert 0.25 * box_area < best.mask.sum() < box_area, "person mask implausibly sized"
    found = {COCO_CLASSES[i.class_id] for i in result}
    assert set(references(image, YOLOV8)["also"]) <= found
    assert yolo_seg.class_names[PERSON] == "person"


@pytest.mark.parametrize("image", photos_with_references(YOLOX))
def test_yolox_nano_finds_reference_persons(shared, yolox, image):
    rgb = load_rgb(shared, image)
    result = yolox.segment(rgb)  # no depth: the masks are the boxes
    persons = [i for i in result if i.class_id == PERSON and i.confidence > 0.5]
    expected = references(image, YOLOX)
    assert len(persons) >= len(expected["persons"])
    min_iou = REFERENCES["models"][YOLOX]["reference_min_iou"]
    for ref in expected["persons"]:
        best = max(persons, key=lambda i: box_iou(i.box, ref))
        assert box_iou(best.box, ref) >= min_iou, (image, ref, best.box)
        np.testing.assert_array_equal(best.mask, box_crop_mask(rgb.shape[:2], best.box))
    assert set(expected["also"]) <= {COCO_CLASSES[i.class_id] for i in result}


@pytest.mark.parametrize("model", [YOLOV8, YOLOX])
@pytest.mark.parametrize("image", sorted(REFERENCES["images"]))
def test_decoders_reproduce_their_stored_onnxruntime_instances(
    shared, yolo_seg, yolox, model, image
):
    """The ``onnxruntime`` lists of the JSON are what these decoders give (the Rust tests
    compare tract with them); a decoder change that moves them must rewrite them
    (``as_reference`` is the form)."""
    segmenter = yolo_seg if model == YOLOV8 else yolox
    rgb = load_rgb(shared, image)
    found = as_reference(segmenter.segment(rgb))
    expected = references(image, model)["onnxruntime"]
    assert_reproduces(found, expected, model, letterbox_scale(segmenter, rgb))


def test_model_kind_is_read_from_the_layout(shared):
    from dags_slam.semantics.factory import inspect_model_kind

    for name, spec in REFERENCES["models"].items():
        assert inspect_model_kind(model_path(shared, name)) == spec["kind"]


def test_backends_reject_each_others_models(shared):
    from dags_slam.errors import ModelError
    from dags_slam.semantics.detector import DetectorSegmenter
    from dags_slam.semantics.yolo_seg import YoloSegSegmenter

    with pytest.raises(ModelError, match="not a YOLO-seg export"):
        YoloSegSegmenter(model_path(shared, YOLOX), providers="cpu")
    with pytest.raises(ModelError, match="YOLO-seg export\\? use the yolo-seg backend"):
        DetectorSegmenter(model_path(shared, YOLOV8), providers="cpu")
