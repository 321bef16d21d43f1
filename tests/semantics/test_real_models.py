"""Real models on real photos: the shared YOLOv8n-seg and YOLOX-Nano against reference boxes.

References are those of ``shared/data/images/README.md`` (each model against its own boxes; the
int8 model moves a box edge by about one quantisation step, hence IoU >= 0.8, not equality).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dags_slam.semantics.base import box_crop_mask, box_iou
from dags_slam.semantics.coco import class_id

PERSON = class_id("person")

YOLOV8_REFERENCES = {
    "bus.jpg": [(30, 386, 229, 892), (218, 408, 350, 870), (680, 364, 810, 870)],
    "zidane.jpg": [(744, 33, 1136, 712), (131, 203, 914, 699)],
}
YOLOX_REFERENCES = {
    "bus.jpg": [(56, 387, 211, 900), (217, 411, 349, 856), (683, 448, 810, 875)],
    "zidane.jpg": [(716, 39, 1152, 706), (149, 200, 681, 712)],
}


def model_path(shared, name):
    path = shared / "models" / name
    if not path.is_file():
        pytest.skip(f"model fixture {path} is absent")
    return path


def load_rgb(shared, name) -> np.ndarray:
    bgr = cv2.imread(str(shared / "data" / "images" / name))
    assert bgr is not None, name
    return np.ascontiguousarray(bgr[:, :, ::-1])


@pytest.fixture(scope="module")
def yolo_seg(shared):
    from dags_slam.semantics.yolo_seg import YoloSegSegmenter

    return YoloSegSegmenter(
        model_path(shared, "yolov8n_seg_320.onnx"), conf=0.5, providers="cpu", threads=2
    )


@pytest.fixture(scope="module")
def yolox(shared):
    from dags_slam.semantics.detector import DetectorSegmenter

    return DetectorSegmenter(
        model_path(shared, "yolox_nano.onnx"), conf=0.5, providers="cpu", threads=2
    )


@pytest.mark.parametrize("image", sorted(YOLOV8_REFERENCES))
def test_yolov8n_seg_finds_reference_persons_with_masks(shared, yolo_seg, image):
    rgb = load_rgb(shared, image)
    result = yolo_seg.segment(rgb)
    persons = [i for i in result if i.class_id == PERSON]
    for ref in YOLOV8_REFERENCES[image]:
        best = max(persons, key=lambda i: box_iou(i.box, ref))
        assert box_iou(best.box, ref) >= 0.8, (image, ref, best.box)
        assert best.confidence > 0.5
        assert best.mask.shape == rgb.shape[:2]
        inside = best.mask & box_crop_mask(rgb.shape[:2], best.box)
        assert best.mask.sum() == inside.sum(), "mask leaves its box"
        box_area = (best.box[2] - best.box[0]) * (best.box[3] - best.box[1])
        assert 0.25 * box_area < best.mask.sum() < box_area, "person mask implausibly sized"
    assert yolo_seg.class_names[PERSON] == "person"


def test_yolov8n_seg_sees_the_bus(shared, yolo_seg):
    result = yolo_seg.segment(load_rgb(shared, "bus.jpg"))
    assert any(i.class_id == class_id("bus") for i in result)


@pytest.mark.parametrize("image,min_persons", [("bus.jpg", 3), ("zidane.jpg", 2)])
def test_yolox_nano_finds_persons(shared, yolox, image, min_persons):
    rgb = load_rgb(shared, image)
    result = yolox.segment(rgb)  # no depth: the masks are the boxes
    persons = [i for i in result if i.class_id == PERSON and i.confidence > 0.5]
    assert len(persons) >= min_persons
    for ref in YOLOX_REFERENCES[image]:
        best = max(persons, key=lambda i: box_iou(i.box, ref))
        assert box_iou(best.box, ref) >= 0.8, (image, ref, best.box)
        np.testing.assert_array_equal(best.mask, box_crop_mask(rgb.shape[:2], best.box))


def test_model_kind_is_read_from_the_layout(shared):
    from dags_slam.semantics.factory import inspect_model_kind

    assert inspect_model_kind(model_path(shared, "yolov8n_seg_320.onnx")) == "yolo-seg"
    assert inspect_model_kind(model_path(shared, "yolox_nano.onnx")) == "detector"


def test_backends_reject_each_others_models(shared):
    from dags_slam.errors import ModelError
    from dags_slam.semantics.detector import DetectorSegmenter
    from dags_slam.semantics.yolo_seg import YoloSegSegmenter

    with pytest.raises(ModelError, match="not a YOLO-seg export"):
        YoloSegSegmenter(model_path(shared, "yolox_nano.onnx"), providers="cpu")
    with pytest.raises(ModelError, match="YOLO-seg export\\? use the yolo-seg backend"):
        DetectorSegmenter(model_path(shared, "yolov8n_seg_320.onnx"), providers="cpu")
