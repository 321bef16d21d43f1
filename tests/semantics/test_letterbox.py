"""Letterbox geometry at extreme aspect ratios and tiny sizes, and the backends on such frames.

Expected values are worked out by hand from the letterbox rule (scale = min(H_in / h, W_in / w),
the short side kept at >= 1 pixel, ultralytics' centred padding ``round(d / 2 - 0.1)``), so a
1x4000 strip becomes one input row at y = 159 of a 320x320 input, scale 0.08.
"""

from __future__ import annotations

import cv2
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from dags_slam.cli import main
from dags_slam.semantics.base import box_crop_mask
from dags_slam.semantics.detector import DetectorSegmenter
from dags_slam.semantics.onnx_runtime import letterbox
from dags_slam.semantics.yolo_seg import YoloSegSegmenter

# (h, w), centred, input size -> scale, resized (w, h), pad (x, y)
LETTERBOX_CASES = {
    "strip-1x4000-centred": ((1, 4000), True, 320, 0.08, (320, 1), (0, 159)),
    "column-4000x1-centred": ((4000, 1), True, 320, 0.08, (1, 320), (159, 0)),
    "pixel-1x1-centred": ((1, 1), True, 320, 320.0, (320, 320), (0, 0)),
    "tiny-2x3-centred": ((2, 3), True, 320, 320 / 3, (320, 213), (0, 53)),
    "vga-centred": ((480, 640), True, 320, 0.5, (320, 240), (0, 40)),
    "strip-1x4000-top-left": ((1, 4000), False, 416, 0.104, (416, 1), (0, 0)),
    "tiny-2x3-top-left": ((2, 3), False, 416, 416 / 3, (416, 277), (0, 0)),
}


@pytest.mark.parametrize("case", sorted(LETTERBOX_CASES))
def test_letterbox_geometry(case):
    (h, w), centred, size, scale, resized, pad = LETTERBOX_CASES[case]
    image = np.full((h, w, 3), 200, np.uint8)
    canvas, lb = letterbox(image, size, size, centred=centred)
    assert canvas.shape == (size, size, 3)
    assert lb.scale == pytest.approx(scale)
    assert (lb.resized_w, lb.resized_h) == resized
    assert (lb.pad_x, lb.pad_y) == pad
    inside = np.zeros((size, size), bool)
    inside[pad[1] : pad[1] + resized[1], pad[0] : pad[0] + resized[0]] = True
    assert (canvas[inside] == 200).all() and (canvas[~inside] == 114).all()
    # the image's band in the input maps back onto the whole frame (clipped), up to the rounding
    # of the resized size (half an input pixel)
    band = np.array([[pad[0], pad[1], pad[0] + resized[0], pad[1] + resized[1]]], np.float64)
    np.testing.assert_allclose(lb.to_original(band, w, h)[0], (0, 0, w, h), atol=0.5 / scale)


def test_letterbox_rejects_an_empty_image():
    with pytest.raises(ValueError, match="letterbox: empty image"):
        letterbox(np.zeros((0, 5, 3), np.uint8), 320, 320, centred=True)


def constant_seg_model(path, box_cxcywh) -> None:
    """YOLO-seg graph with one person at ``box_cxcywh`` (input pixels), prototypes all +20."""
    pred = np.zeros((1, 116, 2100), np.float32)
    pred[0, :4, 7] = box_cxcywh
    pred[0, 4, 7] = 0.9
    pred[0, 84, 7] = 1.0
    proto = np.full((1, 32, 80, 80), 20.0, np.float32)
    save_constant_graph(path, [1, 3, 320, 320], {"output0": pred, "output1": proto})


def constant_yolox_model(path, box_cxcywh) -> None:
    """Decoded-box YOLOX graph (centres in pixels): one person at ``box_cxcywh``."""
    out = np.zeros((1, 3549, 85), np.float32)
    out[0, :, :4] = (208.0, 208.0, 16.0, 16.0)  # centres in pixels: decoded boxes
    out[0, 11, :4] = box_cxcywh
    out[0, 11, 4:6] = 1.0
    save_constant_graph(path, [1, 3, 416, 416], {"output": out})


def save_constant_graph(path, input_shape, outputs) -> None:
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
        "constant",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, input_shape)],
        graph_outputs,
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))


# frame (h, w), detection (cx, cy, w, h) in input pixels -> expected box in frame pixels
SEG_FRAME_CASES = {
    # x 40-120 / 0.08; y (150-159) / 0.08 < 0 and (170 - 159) / 0.08 > 1: clipped to the row
    "strip-1x4000": ((1, 4000), (80.0, 160.0, 80.0, 20.0), (500.0, 0.0, 1500.0, 1.0)),
    "column-4000x1": ((4000, 1), (160.0, 80.0, 20.0, 80.0), (0.0, 500.0, 1.0, 1500.0)),
    "pixel-1x1": ((1, 1), (160.0, 160.0, 320.0, 320.0), (0.0, 0.0, 1.0, 1.0)),
    # y (0 - 53) / s < 0 -> 0, (320 - 53) / s = 2.503 -> 2
    "tiny-2x3": ((2, 3), (160.0, 160.0, 320.0, 320.0), (0.0, 0.0, 3.0, 2.0)),
}


@pytest.mark.parametrize("case", sorted(SEG_FRAME_CASES))
def test_yolo_seg_on_extreme_frames(tmp_path, case):
    (h, w), detection, expected_box = SEG_FRAME_CASES[case]
    path = tmp_path / "seg.onnx"
    constant_seg_model(path, detection)
    result = YoloSegSegmenter(path, providers="cpu").segment(np.zeros((h, w, 3), np.uint8))
    assert len(result) == 1
    inst = result.instances[0]
    assert inst.box == pytest.approx(expected_box, abs=1e-6)
    assert inst.mask.shape == (h, w)
    # prototypes are +20 everywhere: the mask is exactly the box
    np.testing.assert_array_equal(inst.mask, box_crop_mask((h, w), expected_box))


@pytest.mark.parametrize("with_depth", [False, True], ids=["no-depth", "depth"])
def test_detector_on_a_1x4000_strip(tmp_path, with_depth):
    path = tmp_path / "yolox.onnx"
    constant_yolox_model(path, (80.0, 10.0, 80.0, 20.0))  # x 40-120, y 0-20 of a 416 input
    h, w = 1, 4000
    depth = np.full((h, w), 2.0, np.float32) if with_depth else None
    result = DetectorSegmenter(path, providers="cpu").segment(np.zeros((h, w, 3), np.uint8), depth)
    assert len(result) == 1
    inst = result.instances[0]
    expected = (40 / 0.104, 0.0, 120 / 0.104, 1.0)
    assert inst.box == pytest.approx(expected, abs=1e-6)
    assert inst.mask.shape == (h, w)
    assert not (inst.mask & ~box_crop_mask((h, w), expected)).any()
    if not with_depth:
        np.testing.assert_array_equal(inst.mask, box_crop_mask((h, w), expected))


def real_model(shared, name):
    path = shared / "models" / name
    if not path.is_file():
        pytest.skip(f"model fixture {path} is absent")
    return path


EXTREME_SIZES = {"strip": (1, 4000), "column": (4000, 1), "pixel": (1, 1), "tiny": (2, 3)}


@pytest.mark.parametrize("name", ["yolov8n_seg_320.onnx", "yolox_nano.onnx"])
def test_segment_cli_on_extreme_images(shared, tmp_path, capsys, name):
    """The reported crash: `dags-slam segment` on a 1x4000 image (cv2 resize to 0 rows)."""
    rng = np.random.default_rng(1)
    for stem, size in EXTREME_SIZES.items():
        pixels = rng.integers(0, 256, (*size, 3), dtype=np.uint8)
        assert cv2.imwrite(str(tmp_path / f"{stem}.png"), pixels)
    model = real_model(shared, name)
    out = tmp_path / "out"
    assert main(["segment", str(tmp_path), "--seg-model", str(model), "--out", str(out)]) == 0
    for line in capsys.readouterr().out.splitlines():  # any box lies inside its frame
        source, _, _, box = line.split("\t")
        h, w = EXTREME_SIZES[source.removesuffix(".png")]
        x1, y1, x2, y2 = (float(v) for v in box.split())
        assert 0 <= x1 <= x2 <= w and 0 <= y1 <= y2 <= h
    for stem, size in EXTREME_SIZES.items():  # every overlay written at the frame's size
        assert cv2.imread(str(out / f"{stem}_overlay.png")).shape == (*size, 3)
