"""Detector backend: detect-only YOLOX ONNX models, with box masks refined by depth.

YOLOX layout (``yolox_nano.onnx``): one float32 image input (BGR 0-255, no normalisation,
top-left letterbox padded with 114; a dynamic size runs at 416), one output ``(1, N, 5 + nc)``:
per anchor x, y, log w, log h, objectness and class scores (probabilities). A raw head (N = cells
of the stride 8/16/32 grids) is decoded as ``(x + grid_x) * stride``, ``exp(log w) * stride``; an
export with decoding in the graph (centres in input pixels: median anchor x above 8 on the probe)
is used as is. Confidence = objectness x best class score, class-aware NMS. Each box becomes a
mask: the foreground depth cluster inside it (:mod:`dags_slam.semantics.depth_refine`) when depth
is given, the box itself otherwise.

Checked on load, each failure a :class:`ModelError` naming the file: the input as above, the
output's rank, batch axis and class count (80 COCO classes; YOLOX exports carry no names), the
raw head's anchor count against the grids, and a probe run on a plain grey frame: finite values,
objectness and class scores in [0, 1], boxes within one input size of the input, (almost) no
confident anchor. Every frame's output is checked for NaN/inf and scores in [0, 1].
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from dags_slam.errors import ModelError
from dags_slam.semantics import checks
from dags_slam.semantics import onnx_runtime as rt
from dags_slam.semantics.base import Instance, SegmentationResult, Segmenter, box_crop_mask
from dags_slam.semantics.coco import COCO_CLASSES
from dags_slam.semantics.depth_refine import DepthRefineConfig, refine_box_mask

STRIDES = (8, 16, 32)
DEFAULT_REFINE = DepthRefineConfig()


def yolox_grid(height: int, width: int, strides=STRIDES) -> tuple[np.ndarray, np.ndarray]:
    """Grid cell offsets (N, 2) and per-anchor strides (N,) in YOLOX's anchor order."""
    grids, steps = [], []
    for s in strides:
        gy, gx = np.meshgrid(np.arange(height // s), np.arange(width // s), indexing="ij")
        grids.append(np.stack([gx.ravel(), gy.ravel()], axis=1))
        steps.append(np.full(gx.size, s))
    return np.concatenate(grids).astype(np.float64), np.concatenate(steps).astype(np.float64)


FAMILY = "YOLOX"


def _single_output(session, path):
    """The declared (1, N, 5 + classes) output; ModelError for any other output signature."""
    _, outputs = rt.io_signature(session)
    if len(outputs) != 1 or len(outputs[0].shape) != 3:
        hint = (
            " (two outputs: a YOLO-seg export? use the yolo-seg backend)"
            if len(outputs) == 2
            else ""
        )
        raise ModelError(
            f"{path} is not a YOLOX-layout detector: expected one (1, N, 5 + classes) output, "
            f"found {rt.describe_signature(session)}{hint}"
        )
    out = outputs[0]
    if out.dtype != "tensor(float)":
        raise ModelError(
            f"{path}: {FAMILY} model expects a float32 output, got {out.name} of type {out.dtype}"
        )
    return out


def inspect_detector_layout(session, path, output_shape=None) -> tuple[str, int]:
    """Check a YOLOX-style detector export; returns (output name, number of classes).

    ``output_shape`` is the concrete shape of a probe run (dynamic axes resolved); without it
    the declared shape is checked.
    """
    out = _single_output(session, path)
    shape = tuple(out.shape if output_shape is None else output_shape)
    channels = shape[2]
    if not isinstance(channels, int) or channels < 6:
        raise ModelError(
            f"{path} is not a YOLOX-layout detector: last output axis must hold x, y, w, h, "
            f"objectness and class scores, found {rt.describe_signature(session)}"
        )
    if not isinstance(shape[0], int) or shape[0] != 1 or not isinstance(shape[1], int):
        raise ModelError(
            f"{path}: {FAMILY} model expects a (1, N, 5 + classes) output, got {out.name} "
            f"with shape {list(shape)}"
        )
    return out.name, channels - 5


class DetectorSegmenter(Segmenter):
    """Boxes from a detect-only model; masks from depth inside each box.

    Args:
        model_path: the ``.onnx`` file.
        conf: keep detections with objectness x class score above this, in [0, 1].
        iou: NMS IoU threshold (class-aware), in (0, 1].
        max_det: at most this many instances per frame (>= 1).
        classes: keep only these COCO class ids, 0-79 (None: all).
        refine: depth-refinement settings; None keeps plain box masks even with depth.
        providers, threads: onnxruntime options as for the YOLO-seg backend.

    Bad arguments raise ``ValueError`` naming the argument; a model that does not fit the
    layout raises :class:`ModelError` naming the file.
    """

    name = "detector"

    def __init__(
        self,
        model_path,
        conf: float = 0.5,
        iou: float = 0.45,
        max_det: int = 100,
        classes: Optional[list[int]] = None,
        refine: Optional[DepthRefineConfig] = DEFAULT_REFINE,
        providers: rt.Providers = "auto",
        threads: int = 0,
    ):
        self.conf = checks.check_conf("conf", conf)
        self.iou = checks.check_iou("iou", iou)
        self.max_det = checks.check_int("max_det", max_det, 1)
        self.classes = checks.check_class_ids("classes", classes)
        threads = checks.check_threads("threads", threads)
        if refine is not None and not isinstance(refine, DepthRefineConfig):
            raise ValueError(f"refine must be a DepthRefineConfig or None, got {refine!r}")
        self.refine = refine
        self.model_path = rt.model_file(model_path)
        self.session = rt.load_session(self.model_path, providers, threads)
        self.input = rt.image_input(self.session, self.model_path, default_size=416, family=FAMILY)
        (probe,) = rt.run_session(
            self.session,
            self.model_path,
            [_single_output(self.session, self.model_path).name],
            rt.to_tensor(rt.neutral_image(self.input), self.input, scale01=False),
            self.input,
        )
        self.output_name, self.num_classes = inspect_detector_layout(
            self.session, self.model_path, probe.shape
        )
        self.coco_ids = rt.coco_ids_for_classes(self.model_path, FAMILY, self.num_classes, None)
        self.class_names = list(COCO_CLASSES)
        self.grid, self.strides = yolox_grid(self.input.height, self.input.width)
        self.raw_head = True
        self._check_probe(probe)
        self.providers = self.session.get_providers()

    def _check_probe(self, probe: np.ndarray) -> None:
        """Decide raw head or decoded boxes on the grey probe and check it is plausible."""
        pred = self._checked(probe, "on a plain grey probe image")
        self.raw_head = bool(np.median(pred[:, 0]) <= 8.0)
        if self.raw_head and len(pred) != len(self.grid):
            raise ModelError(
                f"{self.model_path}: raw YOLOX head has {len(pred)} anchors, the stride "
                f"8/16/32 grids of a {self.input.width}x{self.input.height} input have "
                f"{len(self.grid)}"
            )
        xyxy = rt.cxcywh_to_xyxy(self._boxes(pred))
        rt.check_probe_boxes(self.model_path, FAMILY, xyxy, self.input)
        scores = pred[:, 5:] * pred[:, 4:5]
        rt.check_probe_detections(self.model_path, FAMILY, scores.max(axis=1, initial=0.0))

    def _checked(self, out: np.ndarray, when: str) -> np.ndarray:
        """(N, 5 + nc) float64 predictions of one run, finite, scores in [0, 1]."""
        rt.check_finite(self.model_path, FAMILY, self.output_name, out, when)
        pred = out[0].astype(np.float64)
        rt.check_unit_scores(
            self.model_path, FAMILY, "objectness and class scores", pred[:, 4:], when
        )
        return pred

    def _boxes(self, pred: np.ndarray) -> np.ndarray:
        """(N, 4) cx cy w h in input pixels."""
        boxes = pred[:, :4].copy()
        if self.raw_head:  # grid offsets and log sizes
            if len(pred) != len(self.grid):
                raise ModelError(
                    f"{self.model_path}: raw YOLOX head gave {len(pred)} anchors, expected "
                    f"{len(self.grid)}"
                )
            boxes[:, :2] = (boxes[:, :2] + self.grid) * self.strides[:, None]
            boxes[:, 2:] = np.exp(np.minimum(boxes[:, 2:], 20.0)) * self.strides[:, None]
        return boxes

    def detect(self, rgb: np.ndarray):
        """Boxes (K, 4) in original pixels, COCO class ids (K,), confidences (K,)."""
        h, w = rgb.shape[:2]
        image, lb = rt.letterbox(
            np.ascontiguousarray(rgb[:, :, ::-1]), self.input.height, self.input.width, False
        )
        (out,) = rt.run_session(
            self.session,
            self.model_path,
            [self.output_name],
            rt.to_tensor(image, self.input, scale01=False),
            self.input,
        )
        pred = self._checked(out, "on an input frame")
        boxes = self._boxes(pred)
        scores = np.clip(pred[:, 5:] * pred[:, 4:5], 0.0, 1.0)
        class_ids = self.coco_ids[scores.argmax(axis=1)] if len(scores) else np.zeros(0, int)
        confidence = scores.max(axis=1, initial=0.0)
        keep = confidence > self.conf
        if self.classes is not None:
            keep &= np.isin(class_ids, list(self.classes))
        idx = np.flatnonzero(keep)
        xyxy = rt.cxcywh_to_xyxy(boxes[idx])
        kept = rt.nms(xyxy, confidence[idx], class_ids[idx], self.iou, self.max_det)
        return lb.to_original(xyxy[kept], w, h), class_ids[idx][kept], confidence[idx][kept]

    def _segment(self, rgb, depth, *, stem, index) -> SegmentationResult:
        h, w = rgb.shape[:2]
        boxes, class_ids, confidence = self.detect(rgb)
        instances, refined = [], 0
        claimed = np.zeros((h, w), bool)
        for box, cls, score in zip(boxes, class_ids, confidence):  # most confident first
            box = tuple(float(v) for v in box)
            if depth is not None and self.refine is not None:
                mask, used = refine_box_mask(depth, box, self.refine, claimed)
                claimed |= mask
                refined += int(used)
            else:
                mask = box_crop_mask((h, w), box)
            instances.append(Instance(mask, int(cls), float(score), box))
        return SegmentationResult(instances, h, w, extra={"depth_refined": refined})
