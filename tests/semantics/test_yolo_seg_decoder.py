"""The YOLO-seg decoder on hand-built ONNX graphs with the real export's I/O signature.

The graphs output constants (the image only enters through ``0 * ReduceSum(images)``), so every
box, class, score and mask pixel the backend returns is known in advance from the letterbox
geometry: a 160x320 frame letterboxes to 320x320 at scale 1 with 80 rows of padding on top, a
320x640 frame at scale 0.5 with the same padding.
"""

from __future__ import annotations

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from dags_slam.errors import ModelError
from dags_slam.semantics.base import box_crop_mask
from dags_slam.semantics.yolo_seg import YoloSegSegmenter

N_ANCHORS, N_CLASSES, N_COEFFS = 2100, 80, 32

# (cx, cy, w, h) in 320x320 input pixels, class, score, coefficient channel
DETECTIONS = {
    "A": ((80.0, 140.0, 80.0, 80.0), 0, 0.9, 0),  # x 40-120, y 100-180
    "B": ((84.0, 140.0, 80.0, 80.0), 0, 0.8, 1),  # overlaps A, same class: NMS removes it
    "C": ((84.0, 140.0, 80.0, 80.0), 2, 0.7, 1),  # same box as B, other class: kept
    "D": ((240.0, 60.0, 40.0, 40.0), 5, 0.3, 2),  # below the 0.5 confidence threshold
    "E": ((240.0, 170.0, 80.0, 100.0), 7, 0.6, 2),  # x 200-280, y 120-220
}
# prototype rectangles (rows, cols) in 80x80 cells; value +20 inside, -20 outside
PROTO_RECTS = {0: ((25, 40), (5, 30)), 1: ((25, 45), (11, 31)), 2: ((30, 55), (50, 70))}


def constant_outputs(normalized: bool) -> tuple[np.ndarray, np.ndarray]:
    pred = np.zeros((1, 4 + N_CLASSES + N_COEFFS, N_ANCHORS), np.float32)
    for anchor, (box, cls, score, channel) in enumerate(DETECTIONS.values(), start=100):
        pred[0, :4, anchor] = np.asarray(box) / (320.0 if normalized else 1.0)
        pred[0, 4 + cls, anchor] = score
        pred[0, 4 + N_CLASSES + channel, anchor] = 1.0
    proto = np.zeros((1, N_COEFFS, 80, 80), np.float32)
    for channel, ((r0, r1), (c0, c1)) in PROTO_RECTS.items():
        proto[0, channel] = -20.0
        proto[0, channel, r0:r1, c0:c1] = 20.0
    return pred, proto


def linear_resize_1d(values: np.ndarray, size: int) -> np.ndarray:
    """Bilinear resampling along one axis, half-pixel centres, edges clamped (OpenCV's rule)."""
    n = len(values)
    pos = np.clip((np.arange(size) + 0.5) * n / size - 0.5, 0, n - 1)
    low = np.floor(pos).astype(int)
    frac = pos - low
    return (1 - frac) * values[low] + frac * values[np.minimum(low + 1, n - 1)]


def expected_mask(channel: int, frame_hw, box) -> np.ndarray:
    """The decoder's mask for a rectangle prototype, computed axis by axis.

    The prototype is a product of a row and a column indicator (sigmoid(+-20) is 0 or 1 to
    2e-9) and bilinear resizing is separable, so the upsampled mask is the outer product of the
    two resampled indicators: upsample 80 -> 320, drop the 80 padding rows, resize to the frame.
    """
    (r0, r1), (c0, c1) = PROTO_RECTS[channel]
    h, w = frame_hw
    rows, cols = np.zeros(80), np.zeros(80)
    rows[r0:r1], cols[c0:c1] = 1.0, 1.0
    rows = linear_resize_1d(linear_resize_1d(rows, 320)[80:240], h)
    cols = linear_resize_1d(linear_resize_1d(cols, 320), w)
    field = np.outer(rows, cols)
    assert np.abs(field - 0.5).min() > 1e-3  # no pixel sits on the threshold
    return (field > 0.5) & box_crop_mask((h, w), box)


def build_model(path, outputs: dict[str, np.ndarray], metadata=None) -> None:
    nodes = [
        helper.make_node("ReduceSum", ["images"], ["total"], keepdims=0),
        helper.make_node("Mul", ["total", "zero"], ["nothing"]),
    ]
    inits = [numpy_helper.from_array(np.zeros((), np.float32), "zero")]
    graph_outputs = []
    for name, value in outputs.items():
        inits.append(numpy_helper.from_array(value, f"{name}_value"))
        nodes.append(helper.make_node("Add", [f"{name}_value", "nothing"], [name]))
        graph_outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, value.shape))
    graph = helper.make_graph(
        nodes,
        "constant_yolo",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 320, 320])],
        graph_outputs,
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


@pytest.mark.parametrize("normalized", [False, True], ids=["pixel-boxes", "normalised-boxes"])
@pytest.mark.parametrize("frame_hw,scale", [((160, 320), 1.0), ((320, 640), 0.5)])
def test_decoder_exact(tmp_path, normalized, frame_hw, scale):
    pred, proto = constant_outputs(normalized)
    path = tmp_path / "seg.onnx"
    build_model(path, {"output0": pred, "output1": proto})
    seg = YoloSegSegmenter(path, conf=0.5, iou=0.45, providers="cpu")
    h, w = frame_hw
    result = seg.segment(np.zeros((h, w, 3), np.uint8))

    def to_frame(x1, y1, x2, y2):  # input pixels -> frame pixels: pad 80 rows, then / scale
        return (x1 / scale, (y1 - 80) / scale, x2 / scale, (y2 - 80) / scale)

    expected = [  # confidence order: (class, score, box, prototype channel)
        (0, 0.9, to_frame(40, 100, 120, 180), 0),  # A
        (2, 0.7, to_frame(44, 100, 124, 180), 1),  # C
        (7, 0.6, to_frame(200, 120, 280, 220), 2),  # E
    ]
    assert [i.class_id for i in result] == [e[0] for e in expected]
    for inst, (_, score, box, channel) in zip(result, expected):
        assert inst.confidence == pytest.approx(score, abs=1e-6)
        assert inst.box == pytest.approx(box, abs=1e-4)
        assert inst.mask.shape == (h, w)
        np.testing.assert_array_equal(inst.mask, expected_mask(channel, frame_hw, box))
    a = result.instances[0].mask
    # A's prototype spans input rows 100-160 of its 100-180 box (4 px per cell) ...
    assert a.any(axis=1).sum() == round(60 / scale)
    # ... and starts at input column 20: the box crop removes columns 20-40
    assert a[:, : int(40 / scale)].sum() == 0 and a.any(axis=0).sum() == round(80 / scale)


def test_decoder_applies_sigmoid_to_logit_scores(tmp_path):
    pred, proto = constant_outputs(False)
    scores = pred[0, 4 : 4 + N_CLASSES]
    with np.errstate(divide="ignore"):
        pred[0, 4 : 4 + N_CLASSES] = np.log(scores / (1 - scores)).clip(-30, 30)
    path = tmp_path / "logits.onnx"
    build_model(path, {"output0": pred, "output1": proto})
    result = YoloSegSegmenter(path, providers="cpu").segment(np.zeros((160, 320, 3), np.uint8))
    assert [round(i.confidence, 5) for i in result] == [0.9, 0.7, 0.6]


def test_detect_only_model_is_rejected(tmp_path):
    path = tmp_path / "detect.onnx"
    build_model(path, {"output": np.zeros((1, 3549, 85), np.float32)})
    with pytest.raises(ModelError, match="not a YOLO-seg export"):
        YoloSegSegmenter(path, providers="cpu")


def test_prediction_without_room_for_classes_is_rejected(tmp_path):
    path = tmp_path / "bad.onnx"
    build_model(
        path,
        {
            "output0": np.zeros((1, 20, 30), np.float32),
            "output1": np.zeros((1, 32, 80, 80), np.float32),
        },
    )
    with pytest.raises(ModelError, match="not a YOLO-seg export"):
        YoloSegSegmenter(path, providers="cpu")


def test_metadata_class_count_must_match(tmp_path):
    pred, proto = constant_outputs(False)
    path = tmp_path / "names.onnx"
    build_model(path, {"output0": pred, "output1": proto}, {"names": "{0: 'person', 1: 'car'}"})
    with pytest.raises(ModelError, match="metadata names 2 classes"):
        YoloSegSegmenter(path, providers="cpu")


def test_missing_and_corrupt_model_files(tmp_path):
    with pytest.raises(ModelError, match="model file not found"):
        YoloSegSegmenter(tmp_path / "absent.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not an onnx model")
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        YoloSegSegmenter(junk)


def test_transposed_prediction_and_channels_last_prototypes(tmp_path):
    """TFLite-style exports: (1, N, 116) predictions and (1, 80, 80, 32) prototypes."""
    pred, proto = constant_outputs(False)
    path = tmp_path / "nhwc.onnx"
    build_model(
        path,
        {"output0": pred.transpose(0, 2, 1).copy(), "output1": proto.transpose(0, 2, 3, 1).copy()},
    )
    seg = YoloSegSegmenter(path, providers="cpu")
    assert (seg.layout.num_classes, seg.layout.num_coeffs) == (80, 32)
    frame = np.zeros((160, 320, 3), np.uint8)
    result = seg.segment(frame)
    assert [i.class_id for i in result] == [0, 2, 7]
    np.testing.assert_array_equal(
        result.instances[2].mask, expected_mask(2, (160, 320), (200.0, 40.0, 280.0, 140.0))
    )
