"""Bad instance-prior input: wrong or broken ONNX models, bad prior settings, bad mask folders.

Each case is one kind of bad input and asserts the exact outcome: the exception type and a
message naming the file (or argument) and the reason, or, on the CLI, exit code 2 with the flag
or file named on stderr. Models are built here with the ``onnx`` helper API: constant outputs
that depend on the image only through ``0 * ReduceSum(image)``, so every value the probe sees is
known. A control case per backend checks the unbroken model loads, so each broken one fails for
the reason it is built to show.
"""

from __future__ import annotations

import re

import cv2
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from dags_slam.cli import main
from dags_slam.errors import DagsError, DatasetError, ModelError
from dags_slam.semantics.coco import COCO_CLASSES
from dags_slam.semantics.corruption import CorruptionConfig
from dags_slam.semantics.detector import DetectorSegmenter
from dags_slam.semantics.factory import make_model_segmenter, make_segmenter
from dags_slam.semantics.mask_folder import MaskFolderSegmenter
from dags_slam.semantics.yolo_seg import YoloSegSegmenter

FLOAT, INT64 = TensorProto.FLOAT, TensorProto.INT64
SEG_INPUT = ("images", FLOAT, [1, 3, 320, 320])
YOLOX_INPUT = ("images", FLOAT, [1, 3, 416, 416])
YOLOX_ANCHORS = 52 * 52 + 26 * 26 + 13 * 13  # stride 8/16/32 grids of 416


def build_model(path, outputs, inputs=(SEG_INPUT,), metadata=None):
    """A graph whose outputs are the given constants (+ 0 * sum of the first input).

    ``outputs`` maps name -> array (its dtype is the output's) or (array, declared shape).
    """
    first = inputs[0][0] if inputs else None
    nodes, inits = [], [numpy_helper.from_array(np.zeros((), np.float32), "zero")]
    if first is not None:
        nodes += [
            helper.make_node("Cast", [first], ["as_float"], to=FLOAT),
            helper.make_node("ReduceSum", ["as_float"], ["total"], keepdims=0),
            helper.make_node("Mul", ["total", "zero"], ["nothing"]),
        ]
    else:
        nodes.append(helper.make_node("Identity", ["zero"], ["nothing"]))
    graph_outputs = []
    for name, spec in outputs.items():
        value, shape = spec if isinstance(spec, tuple) else (spec, spec.shape)
        elem = helper.np_dtype_to_tensor_dtype(value.dtype)
        inits.append(numpy_helper.from_array(value, f"{name}_value"))
        nodes.append(helper.make_node("Cast", ["nothing"], [f"{name}_zero"], to=elem))
        nodes.append(helper.make_node("Add", [f"{name}_value", f"{name}_zero"], [name]))
        graph_outputs.append(helper.make_tensor_value_info(name, elem, list(shape)))
    graph = helper.make_graph(
        nodes,
        "constant_model",
        [helper.make_tensor_value_info(n, t, s) for n, t, s in inputs],
        graph_outputs,
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(model, str(path))
    return path


def seg_outputs(channels=116, anchors=2100, protos=32):
    """Zero YOLO-seg outputs: every box (0, 0, 0, 0), every score 0 (a model that sees nothing)."""
    return {
        "output0": np.zeros((1, channels, anchors), np.float32),
        "output1": np.zeros((1, protos, 80, 80), np.float32),
    }


def yolox_output(channels=85, anchors=YOLOX_ANCHORS):
    return {"output": np.zeros((1, anchors, channels), np.float32)}


def with_pred(update, **kwargs):
    outputs = seg_outputs(**kwargs)
    update(outputs["output0"][0])
    return outputs


def with_yolox(update, **kwargs):
    outputs = yolox_output(**kwargs)
    update(outputs["output"][0])
    return outputs


def set_value(index, value):
    def update(array):
        array[index] = value

    return update


# ----------------------------------------------------------------------------------- controls


def test_control_models_load(tmp_path):
    seg = YoloSegSegmenter(build_model(tmp_path / "seg.onnx", seg_outputs()), providers="cpu")
    assert (seg.layout.num_classes, seg.layout.num_coeffs) == (80, 32)
    assert len(seg.segment(np.zeros((24, 32, 3), np.uint8))) == 0
    path = build_model(tmp_path / "yolox.onnx", yolox_output(), inputs=(YOLOX_INPUT,))
    det = DetectorSegmenter(path, providers="cpu")
    assert det.num_classes == 80 and det.raw_head
    assert len(det.segment(np.zeros((24, 32, 3), np.uint8))) == 0


# ------------------------------------------------------------------- broken files (both kinds)


def truncated_real_model(tmp_path, shared):
    real = (shared / "models" / "yolov8n_seg_320.onnx").read_bytes()
    path = tmp_path / "truncated.onnx"
    path.write_bytes(real[: len(real) // 3])
    return path


FILE_CASES = {
    "empty-file": (lambda d, s: _write(d / "m.onnx", b""), "the file is empty"),
    "text-file": (lambda d, s: _write(d / "m.onnx", b"not a model\n"), "not a loadable ONNX"),
    "random-bytes": (
        lambda d, s: _write(d / "m.onnx", np.random.default_rng(0).bytes(4096)),
        "not a loadable ONNX",
    ),
    "truncated-real-model": (truncated_real_model, "not a loadable ONNX"),
    "missing-file": (lambda d, s: d / "absent.onnx", "model file not found"),
    "directory": (lambda d, s: d, "model file not found"),
}


def _write(path, data: bytes):
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("backend", ["yolo-seg", "detector", "auto"])
@pytest.mark.parametrize("case", sorted(FILE_CASES))
def test_broken_model_files(tmp_path, shared, case, backend):
    make, reason = FILE_CASES[case]
    path = make(tmp_path, shared)
    with pytest.raises(ModelError, match=re.escape(reason)) as err:
        make_model_segmenter(path, backend=backend, providers="cpu")
    assert str(path) in str(err.value)


# ------------------------------------------------------------------------------- image input

INPUT_CASES = {
    "int64-input": (
        [("images", INT64, [1, 3, 320, 320])],
        "expects a float32 image input, got images of type tensor(int64)",
    ),
    "two-inputs": (
        [SEG_INPUT, ("scale", FLOAT, [1])],
        "expects one image input, got 2 (images, scale)",
    ),
    "no-input": ([], "expects one image input, got 0 (none)"),
    "3-d-input": ([("images", FLOAT, [3, 320, 320])], "expects a 4-D image input (1, 3, H, W)"),
    "1-channel-input": ([("images", FLOAT, [1, 1, 320, 320])], "expects 3 colour channels"),
    "4-channel-nhwc-input": ([("images", FLOAT, [1, 320, 320, 4])], "expects 3 colour channels"),
    "batch-of-2-input": ([("images", FLOAT, [2, 3, 320, 320])], "expects a batch axis of 1"),
}


@pytest.mark.parametrize("case", sorted(INPUT_CASES))
def test_bad_image_input_yolo_seg(tmp_path, case):
    inputs, reason = INPUT_CASES[case]
    path = build_model(tmp_path / f"{case}.onnx", seg_outputs(), inputs=inputs)
    with pytest.raises(ModelError, match=re.escape(reason)) as err:
        make_model_segmenter(path, providers="cpu")  # auto: the outputs say YOLO-seg
    assert str(err.value).startswith(f"{path}: YOLO-seg model ")


def test_int64_input_detector(tmp_path):
    inputs = [("images", INT64, [1, 3, 416, 416])]
    path = build_model(tmp_path / "int.onnx", yolox_output(), inputs=inputs)
    with pytest.raises(ModelError, match=re.escape(f"{path}: YOLOX model expects a float32")):
        DetectorSegmenter(path, providers="cpu")


def test_dynamic_input_size_runs_at_the_default(tmp_path):
    """Not an error: a dynamic spatial size runs at 640 (YOLO-seg), where 2100 anchors fit."""
    path = build_model(
        tmp_path / "dyn.onnx", seg_outputs(), inputs=[("images", FLOAT, [1, 3, "h", "w"])]
    )
    seg = YoloSegSegmenter(path, providers="cpu")
    assert (seg.input.height, seg.input.width) == (640, 640)


# ---------------------------------------------------------------------------- YOLO-seg outputs

SEG_OUTPUT_CASES = {
    "missing-protos": (
        lambda: {"output0": seg_outputs()["output0"]},
        "is not a YOLO-seg export: expected a 3-D prediction output and 4-D mask prototypes",
    ),
    "three-outputs": (
        lambda: {**seg_outputs(), "extra": np.zeros((1, 4), np.float32)},
        "is not a YOLO-seg export",
    ),
    "wrong-class-channels": (
        lambda: seg_outputs(channels=100),
        "expects the 80 COCO classes (or class names in its metadata), got 64 classes",
    ),
    "145-classes": (lambda: seg_outputs(channels=181), "got 145 classes and no names"),
    "wrong-prototype-count": (
        lambda: seg_outputs(channels=87, protos=3),
        "expects 32 mask prototypes (output1 (1, 32, h, w)), got output1 with shape [1, 3, 80, 80]",
    ),
    "no-room-for-classes": (
        lambda: {
            "output0": np.zeros((1, 20, 30), np.float32),
            **{"output1": seg_outputs()["output1"]},
        },
        "output0 expects a (1, 4 + classes + 32, N) prediction output, got [1, 20, 30]",
    ),
    "prediction-batch-of-2": (
        lambda: {
            "output0": np.zeros((2, 116, 2100), np.float32),
            "output1": seg_outputs()["output1"],
        },
        "expects a batch axis of 1 on output0, got [2, 116, 2100]",
    ),
    "int64-outputs": (
        lambda: {k: v.astype(np.int64) for k, v in seg_outputs().items()},
        "expects float32 outputs, got output0 of type tensor(int64)",
    ),
    "nan-prediction": (
        lambda: with_pred(set_value((4, 7), np.nan)),
        "gave 1 non-finite values (NaN/inf) in output0 on a plain grey probe image",
    ),
    "inf-prototypes": (
        lambda: {**seg_outputs(), "output1": np.full((1, 32, 80, 80), np.inf, np.float32)},
        "non-finite values (NaN/inf) in output1",
    ),
    "constant-scores-6364": (
        lambda: with_pred(set_value(slice(4, 84), 6364.0)),
        "expects (almost) no detections on a plain grey probe image, got 2100 of 2100 anchors",
    ),
    "constant-probabilities-0.9": (
        lambda: with_pred(set_value(slice(4, 84), 0.9)),
        "got 2100 of 2100 anchors scoring above 0.5",
    ),
    "box-centre-far-outside": (
        lambda: with_pred(set_value((0, 5), 1.0e6)),
        "expects boxes within [-320, 640] x [-320, 640] pixels of its 320x320 input",
    ),
    "negative-box-size": (
        lambda: with_pred(set_value((2, slice(None)), -50.0)),
        "got 2100 outside",
    ),
}


@pytest.mark.parametrize("case", sorted(SEG_OUTPUT_CASES))
def test_bad_yolo_seg_outputs(tmp_path, case):
    make, reason = SEG_OUTPUT_CASES[case]
    path = build_model(tmp_path / f"{case}.onnx", make())
    with pytest.raises(ModelError, match=re.escape(reason)) as err:
        YoloSegSegmenter(path, providers="cpu")
    assert str(err.value).startswith(str(path))


@pytest.mark.parametrize(
    "names,reason",
    [
        ("{0: 'person', 1: 'car'}", "metadata names 2 classes but the prediction tensor holds 80"),
        (
            repr({k: ("widget" if k == 3 else n) for k, n in enumerate(COCO_CLASSES)}),
            "expects COCO class names in its metadata, got 1 that are not ('widget')",
        ),
    ],
    ids=["metadata-class-count", "metadata-non-coco-name"],
)
def test_bad_class_metadata(tmp_path, names, reason):
    path = build_model(tmp_path / "names.onnx", seg_outputs(), metadata={"names": names})
    with pytest.raises(ModelError, match=re.escape(reason)):
        YoloSegSegmenter(path, providers="cpu")


def test_nan_on_a_frame_is_an_error_not_garbage(tmp_path):
    """The probe passes; a frame whose outputs hold NaN raises instead of giving boxes."""
    channels = np.zeros((1, 116, 2100), np.float32)
    nodes = [
        helper.make_node("ReduceMax", ["images"], ["peak"], keepdims=0),
        helper.make_node("Greater", ["peak", "half"], ["bright"]),
        helper.make_node("Where", ["bright", "nan", "zero"], ["poison"]),
        helper.make_node("Add", ["pred_value", "poison"], ["output0"]),
        helper.make_node("Identity", ["proto_value"], ["output1"]),
    ]
    inits = [
        numpy_helper.from_array(np.float32(0.5), "half"),
        numpy_helper.from_array(np.float32(np.nan), "nan"),
        numpy_helper.from_array(np.float32(0.0), "zero"),
        numpy_helper.from_array(channels, "pred_value"),
        numpy_helper.from_array(np.zeros((1, 32, 80, 80), np.float32), "proto_value"),
    ]
    graph = helper.make_graph(
        nodes,
        "nan_when_bright",
        [helper.make_tensor_value_info(*SEG_INPUT)],
        [
            helper.make_tensor_value_info("output0", FLOAT, [1, 116, 2100]),
            helper.make_tensor_value_info("output1", FLOAT, [1, 32, 80, 80]),
        ],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    path = tmp_path / "nan_bright.onnx"
    onnx.save(model, str(path))
    seg = YoloSegSegmenter(path, providers="cpu")  # grey probe: 114 / 255 < 0.5
    with pytest.raises(
        ModelError, match=re.escape("non-finite values (NaN/inf) in output0 on an input frame")
    ):
        seg.segment(np.full((8, 8, 3), 255, np.uint8))


# ------------------------------------------------------------------------------ YOLOX outputs

YOLOX_CASES = {
    "objectness-6364": (
        lambda: with_yolox(set_value((slice(None), 4), 6364.0)),
        "expects objectness and class scores in [0, 1], got values in [0, 6364]",
    ),
    "negative-class-scores": (
        lambda: with_yolox(set_value((slice(None), 5), -3.0)),
        "expects objectness and class scores in [0, 1], got values in [-3, 0]",
    ),
    "145-classes": (lambda: yolox_output(channels=150), "got 145 classes and no names"),
    "wrong-anchor-count": (
        lambda: yolox_output(anchors=1000),
        "raw YOLOX head has 1000 anchors, the stride 8/16/32 grids of a 416x416 input have 3549",
    ),
    "nan-output": (
        lambda: with_yolox(set_value((0, 0), np.nan)),
        "gave 1 non-finite values (NaN/inf) in output",
    ),
    "no-class-channel": (
        lambda: yolox_output(channels=5),
        "last output axis must hold x, y, w, h, objectness and class scores",
    ),
    "two-outputs": (
        lambda: {**yolox_output(), "extra": np.zeros((1, 2, 2, 2), np.float32)},
        "(two outputs: a YOLO-seg export? use the yolo-seg backend)",
    ),
    "log-size-too-large": (
        lambda: with_yolox(set_value((slice(None), 2), 10.0)),
        "expects boxes within [-416, 832] x [-416, 832] pixels of its 416x416 input",
    ),
    "all-confident": (
        lambda: with_yolox(set_value((slice(None), slice(4, 6)), 1.0)),
        "got 3549 of 3549 anchors scoring above 0.5",
    ),
    "output-batch-of-2": (
        lambda: {"output": np.zeros((2, YOLOX_ANCHORS, 85), np.float32)},
        "expects a (1, N, 5 + classes) output, got output with shape [2, 3549, 85]",
    ),
}


@pytest.mark.parametrize("case", sorted(YOLOX_CASES))
def test_bad_yolox_outputs(tmp_path, case):
    make, reason = YOLOX_CASES[case]
    path = build_model(tmp_path / f"{case}.onnx", make(), inputs=(YOLOX_INPUT,))
    with pytest.raises(ModelError, match=re.escape(reason)) as err:
        DetectorSegmenter(path, providers="cpu")
    assert str(err.value).startswith(str(path))


def test_layout_fitting_neither_backend(tmp_path):
    path = build_model(tmp_path / "vector.onnx", {"logits": np.zeros((1, 1000), np.float32)})
    with pytest.raises(ModelError, match="neither a YOLO-seg export .* nor a YOLOX-layout"):
        make_model_segmenter(path, providers="cpu")


# ------------------------------------------------------------------- CLI: models and the flags


def right_rank_seg(path):
    """The reported case: outputs of the right ranks only (YOLO-seg by layout)."""
    outputs = {
        "output0": np.zeros((1, 150, 10), np.float32),
        "output1": np.zeros((1, 3, 4, 4), np.float32),
    }
    return build_model(path, outputs)


def right_rank_yolox(path):
    """The reported case: one 3-D output, 145 'classes', scores 6364."""
    return build_model(path, {"output": np.full((1, 10, 150), 6364.0, np.float32)})


CLI_MODEL_CASES = {
    "right-rank-yolo-seg": (right_rank_seg, "YOLO-seg model expects 32 mask prototypes"),
    "right-rank-yolox": (
        right_rank_yolox,
        "YOLOX model expects the 80 COCO classes (or class names in its metadata), got 145 classes",
    ),
    "int64-input": (
        lambda p: build_model(p, seg_outputs(), inputs=[("images", INT64, [1, 3, 320, 320])]),
        "YOLO-seg model expects a float32 image input, got images of type tensor(int64)",
    ),
    "empty-file": (lambda p: _write(p, b""), "is not a loadable ONNX model: the file is empty"),
}


@pytest.mark.parametrize("case", sorted(CLI_MODEL_CASES))
def test_cli_segment_rejects_a_bad_model_with_exit_2(tmp_path, capsys, case):
    make, reason = CLI_MODEL_CASES[case]
    model = make(tmp_path / "bad.onnx")
    image = tmp_path / "frame.png"
    assert cv2.imwrite(str(image), np.zeros((8, 8, 3), np.uint8))
    assert main(["segment", str(image), "--seg-model", str(model)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing printed as a detection
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"dags-slam segment: error: {model}")
    assert reason in lines[0]


@pytest.mark.parametrize("backend", ["auto", "yolo-seg", "detector"])
def test_model_without_outputs(tmp_path, backend):
    path = build_model(tmp_path / "no_outputs.onnx", {})
    with pytest.raises(ModelError, match=r"outputs \[\]") as err:
        make_model_segmenter(path, backend=backend, providers="cpu")
    assert str(err.value).startswith(str(path))


FLAG_CASES = {
    "seg-conf-5": (
        ["track", "SEQ", "--seg-conf", "5"],
        "argument --seg-conf: must be a finite number in [0, 1], got '5'",
    ),
    "seg-conf-nan": (
        ["track", "SEQ", "--seg-conf", "nan"],
        "argument --seg-conf: must be a finite number in [0, 1], got 'nan'",
    ),
    "seg-conf-inf": (
        ["track", "SEQ", "--seg-conf", "inf"],
        "argument --seg-conf: must be a finite number in [0, 1], got 'inf'",
    ),
    "seg-conf-negative": (
        ["track", "SEQ", "--seg-conf", "-0.1"],
        "argument --seg-conf: must be a finite number in [0, 1], got '-0.1'",
    ),
    "seg-conf-text": (
        ["track", "SEQ", "--seg-conf", "high"],
        "argument --seg-conf: must be a number, got 'high'",
    ),
    "prior-seed-negative": (
        ["track", "SEQ", "--prior-seed", "-1"],
        "argument --prior-seed: must be an integer >= 0, got '-1'",
    ),
    "prior-seed-float": (
        ["track", "SEQ", "--prior-seed", "1.5"],
        "argument --prior-seed: must be an integer, got '1.5'",
    ),
    "segment-conf-negative": (
        ["segment", "IMG", "--seg-model", "M", "--conf", "-1"],
        "argument --conf: must be a finite number in [0, 1], got '-1'",
    ),
    "segment-conf-nan": (
        ["segment", "IMG", "--seg-model", "M", "--conf", "NaN"],
        "argument --conf: must be a finite number in [0, 1], got 'NaN'",
    ),
    "segment-threads-negative": (
        ["segment", "IMG", "--seg-model", "M", "--threads", "-1"],
        "argument --threads: must be an integer in [0, 1024], got '-1'",
    ),
    "segment-threads-float": (
        ["segment", "IMG", "--seg-model", "M", "--threads", "2.5"],
        "argument --threads: must be an integer, got '2.5'",
    ),
}


@pytest.mark.parametrize("case", sorted(FLAG_CASES))
def test_prior_flags_are_range_checked_by_argparse(case, capsys):
    argv, message = FLAG_CASES[case]
    assert main(argv) == 2
    assert message in capsys.readouterr().err


# ---------------------------------------------------------------- Python API: the arguments

API_CASES = {
    "conf-5": (dict(conf=5), "conf must be a finite number in [0, 1], got 5"),
    "conf-nan": (dict(conf=float("nan")), "conf must be a finite number in [0, 1], got nan"),
    "conf-bool": (dict(conf=True), "conf must be a finite number in [0, 1], got True"),
    "conf-text": (dict(conf="0.5"), "conf must be a finite number in [0, 1], got '0.5'"),
    "iou-0": (dict(iou=0.0), "iou must be a finite number in (0, 1], got 0.0"),
    "iou-1.5": (dict(iou=1.5), "iou must be a finite number in (0, 1], got 1.5"),
    "iou-inf": (dict(iou=float("inf")), "iou must be a finite number in (0, 1], got inf"),
    "max-det-0": (dict(max_det=0), "max_det must be an integer >= 1, got 0"),
    "max-det-float": (dict(max_det=2.5), "max_det must be an integer >= 1, got 2.5"),
    "threads-negative": (dict(threads=-1), "threads must be an integer in [0, 1024], got -1"),
    "classes-80": (dict(classes=[0, 80]), "classes entry must be an integer in [0, 79], got 80"),
    "classes-text": (dict(classes="person"), "classes must be a list of COCO class ids or None"),
}


@pytest.mark.parametrize(
    "backend", [YoloSegSegmenter, DetectorSegmenter], ids=["yolo-seg", "detector"]
)
@pytest.mark.parametrize("case", sorted(API_CASES))
def test_segmenter_arguments_are_range_checked(tmp_path, case, backend):
    kwargs, message = API_CASES[case]
    with pytest.raises(ValueError, match=re.escape(message)):
        backend(tmp_path / "never-opened.onnx", **kwargs)  # checked before the file is read


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(mask_threshold=1.0), "mask_threshold must be a finite number in (0, 1), got 1.0"),
        (dict(box_format="cm"), "box_format must be one of ('auto', 'pixel', 'normalized')"),
    ],
    ids=["mask-threshold-1", "box-format-unknown"],
)
def test_yolo_seg_only_arguments(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        YoloSegSegmenter(tmp_path / "never-opened.onnx", **kwargs)


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(path=None), "path must be a file path, got None"),
        (dict(path=3), "path must be a file path, got 3"),
        (dict(providers=5), 'providers must be "auto", "cpu" or a list of provider names, got 5'),
        (dict(providers=["NoSuchExecutionProvider"]), "['NoSuchExecutionProvider'] not installed"),
    ],
    ids=["path-none", "path-int", "providers-int", "providers-unknown"],
)
def test_model_path_and_providers(shared, kwargs, message):
    kwargs = {"path": shared / "models" / "yolox_nano.onnx", **kwargs}
    with pytest.raises(ValueError, match=re.escape(message)):
        make_model_segmenter(**kwargs)
    with pytest.raises(ValueError, match="seg_model must be a file path, got 3"):
        make_segmenter(seg_model=3)


def test_detector_refine_must_be_a_config(tmp_path):
    with pytest.raises(ValueError, match="refine must be a DepthRefineConfig or None, got 'yes'"):
        DetectorSegmenter(tmp_path / "never-opened.onnx", refine="yes")


def test_factory_arguments(tmp_path):
    with pytest.raises(DagsError, match="unknown segmentation backend 'tflite'"):
        make_model_segmenter(tmp_path / "m.onnx", backend="tflite")
    with pytest.raises(
        ValueError, match=re.escape("conf must be a finite number in [0, 1], got -1")
    ):
        make_segmenter(masks=tmp_path, conf=-1)
    with pytest.raises(DagsError, match="give one instance prior, not --seg-model and --masks"):
        make_segmenter(seg_model=tmp_path / "m.onnx", masks=tmp_path)


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(dropout=float("nan")), "dropout must be a finite number in [0, 1], got nan"),
        (dict(dropout=1.5), "dropout must be a finite number in [0, 1], got 1.5"),
        (dict(delay=1.5), "delay must be an integer >= 0, got 1.5"),
        (dict(delay=-1), "delay must be an integer >= 0, got -1"),
        (dict(seed=-1), "seed must be an integer >= 0, got -1"),
        (dict(dilation_px=2.5), "dilation_px must be an integer in [-1000, 1000], got 2.5"),
    ],
    ids=[
        "dropout-nan",
        "dropout-1.5",
        "delay-float",
        "delay-negative",
        "seed-negative",
        "dilation-float",
    ],
)
def test_corruption_settings(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        CorruptionConfig(**kwargs)


# ------------------------------------------------------------------------------ mask folders

FRAME = np.zeros((6, 8, 3), np.uint8)


def mask_folder(root, classes='{"1": 0}', scores=None, mask=None):
    root.mkdir(parents=True, exist_ok=True)
    ids = np.zeros((6, 8), np.uint16) if mask is None else mask
    if mask is None:
        ids[1:3, 2:5] = 1
    assert cv2.imwrite(str(root / "000.png"), ids)
    if classes is not None:
        (root / "classes.json").write_bytes(
            classes if isinstance(classes, bytes) else classes.encode()
        )
    if scores is not None:
        (root / "scores.json").write_text(scores)
    return root


MASK_FOLDER_CASES = {
    "classes-missing": (dict(classes=None), "classes.json", "mask classes file not found"),
    "classes-not-json": (dict(classes="{1: 0"), "classes.json", "not valid JSON"),
    "classes-not-utf8": (dict(classes=b"\xff\xfe{"), "classes.json", "not valid JSON"),
    "classes-a-list": (
        dict(classes="[0, 1]"),
        "classes.json",
        "expected an object mapping instance id",
    ),
    "classes-duplicate-key": (
        dict(classes='{"1": 0, "1": 2}'),
        "classes.json",
        "key '1' given twice",
    ),
    "classes-same-id-twice": (
        dict(classes='{"1": 0, "01": 2}'),
        "classes.json",
        "instance id 1 given twice (as '01')",
    ),
    "classes-id-not-integer": (
        dict(classes='{"one": 0}'),
        "classes.json",
        "instance id 'one' is not an integer",
    ),
    "classes-id-zero": (dict(classes='{"0": 0}'), "classes.json", "instance id 0 outside 1..65535"),
    "classes-id-too-large": (
        dict(classes='{"70000": 0}'),
        "classes.json",
        "instance id 70000 outside 1..65535",
    ),
    "class-80": (
        dict(classes='{"1": 80}'),
        "classes.json",
        "class of instance 1 must be a COCO class id 0..79 or -1, got 80",
    ),
    "class-minus-2": (
        dict(classes='{"1": -2}'),
        "classes.json",
        "must be a COCO class id 0..79 or -1, got -2",
    ),
    "class-fraction": (
        dict(classes='{"1": 1.5}'),
        "classes.json",
        "must be a COCO class id 0..79 or -1, got 1.5",
    ),
    "class-text": (
        dict(classes='{"1": "person"}'),
        "classes.json",
        "value of instance 1 is not a number: 'person'",
    ),
    "class-nan": (
        dict(classes='{"1": NaN}'),
        "classes.json",
        "value of instance 1 is not finite: nan",
    ),
    "class-infinity": (
        dict(classes='{"1": Infinity}'),
        "classes.json",
        "value of instance 1 is not finite: inf",
    ),
    "class-bool": (
        dict(classes='{"1": true}'),
        "classes.json",
        "value of instance 1 is not a number: True",
    ),
    "score-1.5": (
        dict(scores='{"1": 1.5}'),
        "scores.json",
        "score of instance 1 must be in [0, 1], got 1.5",
    ),
    "score-negative": (
        dict(scores='{"1": -0.2}'),
        "scores.json",
        "score of instance 1 must be in [0, 1], got -0.2",
    ),
    "score-nan": (
        dict(scores='{"1": NaN}'),
        "scores.json",
        "value of instance 1 is not finite: nan",
    ),
}


@pytest.mark.parametrize("case", sorted(MASK_FOLDER_CASES))
def test_bad_mask_folder_files(tmp_path, case):
    kwargs, file_name, message = MASK_FOLDER_CASES[case]
    folder = mask_folder(tmp_path / "masks", **kwargs)
    with pytest.raises(DatasetError, match=re.escape(message)) as err:
        MaskFolderSegmenter(folder)
    assert str(folder / file_name) in str(err.value)


def test_classes_json_is_a_directory(tmp_path):
    folder = mask_folder(tmp_path / "masks", classes=None)
    (folder / "classes.json").mkdir()
    with pytest.raises(
        DatasetError, match=re.escape(f"mask classes file {folder / 'classes.json'} is not a file")
    ):
        MaskFolderSegmenter(folder)


def test_mask_folder_missing(tmp_path):
    with pytest.raises(
        DatasetError, match=re.escape(f"mask folder not found: {tmp_path / 'none'}")
    ):
        MaskFolderSegmenter(tmp_path / "none")


FRAME_MASK_CASES = {
    "mask-wrong-size": (
        np.ones((5, 8), np.uint16),
        "mask size (5, 8) differs from the frame (6, 8)",
    ),
    "mask-colour": (
        np.ones((6, 8, 3), np.uint8),
        "instance mask must be a single-channel uint16 PNG",
    ),
    "mask-id-without-class": (np.full((6, 8), 7, np.uint16), "instance id 7 has no entry in"),
}


@pytest.mark.parametrize("case", sorted(FRAME_MASK_CASES))
def test_bad_frame_masks(tmp_path, case):
    mask, message = FRAME_MASK_CASES[case]
    folder = mask_folder(tmp_path / "masks", mask=mask)
    seg = MaskFolderSegmenter(folder)
    with pytest.raises(DatasetError, match=re.escape(message)) as err:
        seg.segment(FRAME, stem="000")
    assert str(folder / "000.png") in str(err.value)


def test_mask_missing_for_a_frame(tmp_path):
    folder = mask_folder(tmp_path / "masks")
    with pytest.raises(DatasetError, match=re.escape(f"mask file not found: {folder / '001.png'}")):
        MaskFolderSegmenter(folder).segment(FRAME, stem="001")
    assert len(MaskFolderSegmenter(folder, missing="empty").segment(FRAME, stem="001")) == 0


def test_corrupt_mask_png(tmp_path):
    folder = mask_folder(tmp_path / "masks")
    data = (folder / "000.png").read_bytes()
    (folder / "000.png").write_bytes(data[:20])
    with pytest.raises(DatasetError) as err:
        MaskFolderSegmenter(folder).segment(FRAME, stem="000")
    assert str(folder / "000.png") in str(err.value)
