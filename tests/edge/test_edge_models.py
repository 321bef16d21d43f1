"""YOLO inference through tract (``dags-slam-edge segment``) against the Python decoders on
onnxruntime: the shared YOLOv8n-seg (int8 weights) and YOLOX-Nano (float) on the shared photos.

Both sides get the same pixels: each photo is decoded once by OpenCV and handed to the binary
as a PNG (two JPEG decoders may differ by a grey level here and there).
For every onnxruntime instance the binary must give one of the same class with box IoU >= 0.95
(YOLOX-Nano) or >= 0.8 (int8 YOLOv8n-seg, whose box edges may also move by one quantisation
step of its output, which costs a small box more IoU), and the same instances but for ones
within ``threshold_margin`` of the threshold (``tests/data/reference_detections.json``, which
also holds the reference person boxes both implementations must find). Masks are compared on
the instance maps (the more confident instance on top, as ``SegmentationResult.id_map``):
YOLO-seg masks and depth-refined detector masks at IoU >= 0.8; without depth a detector mask is
exactly its box rule.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from dags_slam.semantics.base import box_crop_mask, box_iou, mask_iou
from dags_slam.semantics.coco import COCO_CLASSES

REFERENCES = json.loads(
    (Path(__file__).resolve().parents[1] / "data" / "reference_detections.json").read_text()
)
YOLOV8 = "yolov8n_seg_320.onnx"
YOLOX = "yolox_nano.onnx"
MODELS = (YOLOV8, YOLOX)
PHOTOS = sorted(REFERENCES["images"])
REFERENCE_PHOTOS = [(m, p) for m in MODELS for p in PHOTOS
                    if "persons" in REFERENCES["images"][p][m]]
MASK_MIN_IOU = 0.8
INPUT_SIZE = {YOLOV8: 320, YOLOX: 416}
DEPTH_SCALE = 5000.0


def model_path(shared: Path, name: str) -> Path:
    path = shared / "models" / name
    if not path.is_file():
        pytest.skip(f"model fixture {path} is absent")
    return path


def edge(binary: Path, *args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(binary), "segment", *map(str, args)], capture_output=True, text=True, timeout=600
    )


def python_segmenter(shared: Path, name: str):
    """The Python backend, built as tests/semantics/test_real_models.py builds it."""
    if name == YOLOV8:
        from dags_slam.semantics.yolo_seg import YoloSegSegmenter

        return YoloSegSegmenter(model_path(shared, name), conf=0.5, providers="cpu", threads=2)
    from dags_slam.semantics.detector import DetectorSegmenter

    return DetectorSegmenter(model_path(shared, name), conf=0.5, providers="cpu", threads=2)


@pytest.fixture(scope="module")
def photos(shared, tmp_path_factory) -> dict:
    """photo name -> (PNG the binary reads, the RGB array Python segments)."""
    folder = tmp_path_factory.mktemp("photos")
    out = {}
    for name in PHOTOS:
        bgr = cv2.imread(str(shared / "data" / "images" / name))
        assert bgr is not None, name
        path = folder / f"{Path(name).stem}.png"
        assert cv2.imwrite(str(path), bgr)
        out[name] = (path, np.ascontiguousarray(bgr[:, :, ::-1]))
    return out


class Run:
    """One image through both runtimes."""

    def __init__(self, doc: dict, ids: np.ndarray, python):
        self.doc, self.ids, self.python = doc, ids, python
        self.tract = [
            {"class": COCO_CLASSES[i["class_id"]], "confidence": i["confidence"], "box": i["box"]}
            for i in doc["instances"]
        ]
        self.onnxruntime = [
            {"class": COCO_CLASSES[i.class_id], "confidence": i.confidence, "box": list(i.box)}
            for i in python
        ]


def read_outputs(out: Path, stem: str) -> tuple[dict, np.ndarray]:
    doc = json.loads((out / f"{stem}.json").read_text())
    ids = cv2.imread(str(out / f"{stem}.png"), cv2.IMREAD_UNCHANGED)
    assert ids is not None and ids.dtype == np.uint16, stem
    return doc, ids


@pytest.fixture(scope="module", params=MODELS)
def runs(request, edge_bin, shared, photos, tmp_path_factory) -> tuple[str, dict]:
    name = request.param
    segmenter = python_segmenter(shared, name)
    out = tmp_path_factory.mktemp("tract")
    done = edge(edge_bin, *(p for p, _ in photos.values()), "--seg-model",
                model_path(shared, name), "--out", out)
    assert done.returncode == 0, done.stderr
    result = {}
    for photo, (path, rgb) in photos.items():
        doc, ids = read_outputs(out, path.stem)
        result[photo] = Run(doc, ids, segmenter.segment(rgb))
    return name, result


def letterbox_scale(run: Run, model: str) -> float:
    size = INPUT_SIZE[model]
    return min(size / run.doc["height"], size / run.doc["width"])


def match(run: Run, model: str) -> list[tuple[int, int, float]]:
    """Pairs (onnxruntime index, tract index, box IoU) of the same class at box IoU >= the
    model's ``runtime_min_iou`` or with every edge within its ``box_step_px``, best IoU first;
    instances left unmatched on either side must lie within its ``threshold_margin`` of the
    threshold."""
    spec, conf = REFERENCES["models"][model], REFERENCES["conf"]
    step = spec["box_step_px"] / letterbox_scale(run, model) * (1 + 1e-6)
    tract, expected = run.tract, run.onnxruntime
    free = set(range(len(tract)))
    pairs = []
    for k, exp in enumerate(expected):
        scored = [(box_iou(tract[j]["box"], exp["box"]), j) for j in free
                  if tract[j]["class"] == exp["class"]]
        iou, j = max(scored, default=(0.0, -1))
        near = j >= 0 and max(abs(a - b) for a, b in zip(tract[j]["box"], exp["box"])) <= step
        if iou >= spec["runtime_min_iou"] or near:
            free.discard(j)
            pairs.append((k, j, iou))
        else:
            assert exp["confidence"] - conf < spec["threshold_margin"], (
                f"onnxruntime {exp} has no tract instance (best IoU {iou:.3f}) in {tract}")
    for j in free:
        assert tract[j]["confidence"] - conf < spec["threshold_margin"], (
            f"tract {tract[j]} is not among onnxruntime's {expected}")
    return pairs


@pytest.mark.parametrize("photo", PHOTOS)
def test_tract_boxes_match_onnxruntime(runs, photo):
    name, result = runs
    run = result[photo]
    spec = REFERENCES["models"][name]
    assert run.doc["model_kind"] == spec["kind"]
    assert (run.doc["height"], run.doc["width"]) == run.ids.shape == (run.python.height,
                                                                       run.python.width)
    assert len(run.doc["latency_ms"]) == 1
    pairs = match(run, name)
    confidences = [i["confidence"] for i in run.tract]
    assert confidences == sorted(confidences, reverse=True)
    print(f"{name} {photo}: {len(pairs)} matched, min box IoU "
          f"{min((p[2] for p in pairs), default=1.0):.4f}")


@pytest.mark.parametrize("photo", sorted({p for _, p in REFERENCE_PHOTOS}))
def test_tract_finds_the_reference_persons(runs, photo):
    name, result = runs
    expected = REFERENCES["images"][photo][name]
    assert (name, photo) in REFERENCE_PHOTOS
    tract = result[photo].tract
    for ref in expected["persons"]:
        best = max(box_iou(i["box"], ref) for i in tract if i["class"] == "person")
        assert best >= REFERENCES["models"][name]["reference_min_iou"], (photo, ref)
    assert set(expected["also"]) <= {i["class"] for i in tract}


@pytest.mark.parametrize("photo", PHOTOS)
def test_tract_masks_match_onnxruntime(runs, photo):
    name, result = runs
    run = result[photo]
    py_ids = run.python.id_map()
    pairs = match(run, name)
    if name == YOLOX:
        # No depth: each mask is its box rule, painted by confidence like the id map.
        h, w = run.ids.shape
        expected = np.zeros((h, w), np.uint16)
        order = sorted(range(len(run.tract)), key=lambda k: run.tract[k]["confidence"])
        for k in order:
            expected[box_crop_mask((h, w), run.tract[k]["box"])] = k + 1
        np.testing.assert_array_equal(run.ids, expected)
        return
    worst = 1.0
    for k, j, _ in pairs:
        iou = mask_iou(py_ids == k + 1, run.ids == j + 1)
        worst = min(worst, iou)
        assert iou >= MASK_MIN_IOU, (photo, run.onnxruntime[k], iou)
    print(f"{name} {photo}: min mask IoU {worst:.4f}")


def test_depth_refined_detector_masks_match_onnxruntime(edge_bin, shared, tmp_path):
    """The TUM frame with its depth: YOLOX-Nano boxes refined to depth clusters."""
    frame = shared / "data" / "tum_frame"
    rgb = np.ascontiguousarray(cv2.imread(str(frame / "TUM_color.png"))[:, :, ::-1])
    raw = cv2.imread(str(frame / "TUM_depth.png"), cv2.IMREAD_UNCHANGED)
    depth = (raw.astype(np.float64) / DEPTH_SCALE).astype(np.float32)
    python = python_segmenter(shared, YOLOX).segment(rgb, depth)
    assert python.extra["depth_refined"] > 0
    done = edge(edge_bin, frame / "TUM_color.png", "--depth", frame / "TUM_depth.png",
                "--depth-scale", DEPTH_SCALE, "--seg-model", model_path(shared, YOLOX),
                "--seg-backend", "detector", "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    doc, ids = read_outputs(tmp_path, "TUM_color")
    run = Run(doc, ids, python)
    pairs = match(run, YOLOX)
    assert pairs
    py_ids = python.id_map()
    worst = 1.0
    for k, j, _ in pairs:
        iou = mask_iou(py_ids == k + 1, ids == j + 1)
        worst = min(worst, iou)
        assert iou >= MASK_MIN_IOU, (run.onnxruntime[k], iou)
    print(f"{YOLOX} TUM frame with depth: {len(pairs)} matched, min mask IoU {worst:.4f}")


def test_repeat_gives_one_latency_per_call(edge_bin, shared, photos, tmp_path):
    path, _ = photos["zidane.jpg"]
    done = edge(edge_bin, path, "--seg-model", model_path(shared, YOLOX), "--repeat", 3,
                "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    doc, _ = read_outputs(tmp_path, path.stem)
    assert len(doc["latency_ms"]) == 3 and all(t > 0 for t in doc["latency_ms"])


def onnx_model(path: Path, input_shape, output_rank: int) -> Path:
    """A one-node model (Identity, or ReduceMean over the spatial axes for rank 2)."""
    import onnx
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, list(input_shape))
    if output_rank == 2:
        node = helper.make_node("ReduceMean", ["images"], ["out"], axes=[2, 3], keepdims=0)
        y = helper.make_tensor_value_info("out", TensorProto.FLOAT, list(input_shape[:2]))
    else:
        node = helper.make_node("Identity", ["images"], ["out"])
        y = helper.make_tensor_value_info("out", TensorProto.FLOAT, list(input_shape))
    graph = helper.make_graph([node], "g", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    onnx.save(model, str(path))
    return path


def test_bad_models_and_flags_exit_2_naming_the_problem(edge_bin, shared, photos, tmp_path):
    image, _ = photos["bus.jpg"]
    out = tmp_path / "out"
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"not a model \xff\xff\xff\xff")
    cases = [
        (tmp_path / "missing.onnx", [], "not found"),
        (garbage, [], "not a loadable ONNX model"),
        (onnx_model(tmp_path / "four.onnx", (1, 4, 32, 32), 4), ["--seg-backend", "yolo-seg"],
         "3 colour channels"),
        (onnx_model(tmp_path / "flat.onnx", (1, 3, 32, 32), 2), [],
         "neither a YOLO-seg export"),
        (model_path(shared, YOLOV8), ["--seg-backend", "detector"],
         "use the yolo-seg backend"),
        (model_path(shared, YOLOX), ["--seg-backend", "yolo-seg"], "not a YOLO-seg export"),
    ]
    for model, flags, message in cases:
        done = edge(edge_bin, image, "--seg-model", model, *flags, "--out", out)
        assert done.returncode == 2, (model, done.stderr)
        assert model.name in done.stderr and message in done.stderr, done.stderr
    done = edge(edge_bin, image, "--seg-model", model_path(shared, YOLOX), "--seg-conf", "1.5",
                "--out", out)
    assert done.returncode == 2 and "[0, 1]" in done.stderr, done.stderr
