"""Layout rules that accept a model: class names mapped to COCO ids, dynamic axes, conventions
decided once on the probe (not per frame)."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from dags_slam.semantics.coco import class_id
from dags_slam.semantics.yolo_seg import YoloSegSegmenter


def seg_model(path, num_classes, detections, metadata=None, dynamic=False, logits=False):
    """Constant YOLO-seg graph; ``detections``: (cx, cy, w, h, model class index, score)."""
    pred = np.zeros((1, 4 + num_classes + 32, 2100), np.float32)
    if logits:
        pred[0, 4 : 4 + num_classes] = -30.0
    for anchor, (cx, cy, w, h, cls, score) in enumerate(detections, start=10):
        pred[0, :4, anchor] = (cx, cy, w, h)
        pred[0, 4 + cls, anchor] = np.log(score / (1 - score)) if logits else score
    proto = np.full((1, 32, 80, 80), 20.0, np.float32)
    nodes = [
        helper.make_node("ReduceSum", ["images"], ["total"], keepdims=0),
        helper.make_node("Mul", ["total", "zero"], ["nothing"]),
        helper.make_node("Add", ["pred", "nothing"], ["output0"]),
        helper.make_node("Add", ["proto", "nothing"], ["output1"]),
    ]
    inits = [
        numpy_helper.from_array(np.zeros((), np.float32), "zero"),
        numpy_helper.from_array(pred, "pred"),
        numpy_helper.from_array(proto, "proto"),
    ]
    image_shape = [1, 3, "height", "width"] if dynamic else [1, 3, 320, 320]
    pred_shape = ["batch", pred.shape[1], "anchors"] if dynamic else list(pred.shape)
    proto_shape = ["batch", 32, "mh", "mw"] if dynamic else list(proto.shape)
    graph = helper.make_graph(
        nodes,
        "constant_seg",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, image_shape)],
        [
            helper.make_tensor_value_info("output0", TensorProto.FLOAT, pred_shape),
            helper.make_tensor_value_info("output1", TensorProto.FLOAT, proto_shape),
        ],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(model, str(path))
    return path


def test_named_classes_are_mapped_to_coco_ids(tmp_path):
    """A two-class model naming its classes 'car', 'person' reports COCO ids 2 and 0."""
    path = seg_model(
        tmp_path / "two.onnx",
        2,
        [(80, 140, 80, 80, 1, 0.9), (240, 170, 80, 100, 0, 0.8)],
        metadata={"names": "{0: 'car', 1: 'person'}"},
    )
    seg = YoloSegSegmenter(path, providers="cpu")
    assert seg.model_class_names == ["car", "person"]
    assert seg.class_names[class_id("car")] == "car"  # the COCO table: ids index it
    result = seg.segment(np.zeros((320, 320, 3), np.uint8))
    assert [(i.class_id, round(i.confidence, 6)) for i in result] == [
        (class_id("person"), 0.9),
        (class_id("car"), 0.8),
    ]
    persons_only = YoloSegSegmenter(path, providers="cpu", classes=[class_id("person")])
    assert [i.class_id for i in persons_only.segment(np.zeros((320, 320, 3), np.uint8))] == [0]


def test_dynamic_axes_are_resolved_by_the_probe(tmp_path):
    """Dynamic input size (run at 640) and dynamic output axes: the probe's shapes are used."""
    path = seg_model(tmp_path / "dyn.onnx", 80, [(320, 320, 640, 640, 0, 0.9)], dynamic=True)
    seg = YoloSegSegmenter(path, providers="cpu")
    assert (seg.input.height, seg.input.width) == (640, 640)
    assert (seg.layout.num_classes, seg.layout.num_coeffs) == (80, 32)
    result = seg.segment(np.zeros((48, 64, 3), np.uint8))
    assert [i.class_id for i in result] == [0]
    assert result.instances[0].box == pytest.approx((0.0, 0.0, 64.0, 48.0))


@pytest.mark.parametrize("logits", [False, True], ids=["probabilities", "logits"])
def test_score_convention_is_decided_once_on_the_probe(tmp_path, logits):
    path = seg_model(tmp_path / "s.onnx", 80, [(80, 140, 80, 80, 0, 0.9)], logits=logits)
    seg = YoloSegSegmenter(path, providers="cpu")
    assert seg.scores_are_logits is logits and seg.boxes_normalized is False
    (inst,) = seg.segment(np.zeros((320, 320, 3), np.uint8)).instances
    assert inst.confidence == pytest.approx(0.9, abs=1e-6)
