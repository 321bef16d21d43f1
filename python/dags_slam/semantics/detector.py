"""Detector backend: detect-only YOLOX ONNX models, with box masks refined by depth.

YOLOX layout (``yolox_nano.onnx``): one image input (BGR 0-255, no normalisation, top-left
letterbox padded with 114), one output ``(1, N, 5 + nc)``: per anchor x, y, log w, log h,
objectness and class scores (probabilities). A raw head (N = cells of the stride 8/16/32 grids)
is decoded as ``(x + grid_x) * stride``, ``exp(log w) * stride``; an export with decoding in the
graph (centres in input pixels: median anchor x above 8) is used as is. Confidence = objectness x
best class score, class-aware NMS. Each box becomes a mask: the foreground depth cluster inside
it (:mod:`dags_slam.semantics.depth_refine`) when depth is given, the box itself otherwise.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from dags_slam.errors import ModelError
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


def inspect_detector_layout(session, path) -> tuple[str, int]:
    """Check a YOLOX-style detector export; returns (output name, number of classes)."""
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
    channels = outputs[0].shape[2]
    if not isinstance(channels, int) or channels < 6:
        raise ModelError(
            f"{path} is not a YOLOX-layout detector: last output axis must hold x, y, w, h, "
            f"objectness and class scores, found {rt.describe_signature(session)}"
        )
    return outputs[0].name, channels - 5


class DetectorSegmenter(Segmenter):
    """Boxes from a detect-only model; masks from depth inside each box.

    Args:
        model_path: the ``.onnx`` file.
        conf: keep detections with objectness x class score above this.
        iou: NMS IoU threshold (class-aware).
        refine: depth-refinement settings; None keeps plain box masks even with depth.
        providers, threads: onnxruntime options as for the YOLO-seg backend.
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
        self.model_path = Path(model_path)
        self.session = rt.load_session(self.model_path, providers, threads)
        self.input = rt.image_input(self.session, self.model_path, default_size=416)
        self.output_name, self.num_classes = inspect_detector_layout(self.session, self.model_path)
        self.class_names = (
            list(COCO_CLASSES)
            if self.num_classes == len(COCO_CLASSES)
            else [f"class_{i}" for i in range(self.num_classes)]
        )
        self.grid, self.strides = yolox_grid(self.input.height, self.input.width)
        self.conf, self.iou, self.max_det = conf, iou, max_det
        self.classes = None if classes is None else set(classes)
        self.refine = refine
        self.providers = self.session.get_providers()

    def detect(self, rgb: np.ndarray):
        """Boxes (K, 4) in original pixels, class ids (K,), confidences (K,)."""
        h, w = rgb.shape[:2]
        image, lb = rt.letterbox(
            np.ascontiguousarray(rgb[:, :, ::-1]), self.input.height, self.input.width, False
        )
        (out,) = self.session.run(
            [self.output_name], {self.input.name: rt.to_tensor(image, self.input, scale01=False)}
        )
        pred = out[0].astype(np.float64)
        boxes = pred[:, :4].copy()
        if np.median(pred[:, 0]) <= 8.0:  # raw head: grid offsets and log sizes
            if len(pred) != len(self.grid):
                raise ModelError(
                    f"{self.model_path}: raw YOLOX head has {len(pred)} anchors, the stride "
                    f"8/16/32 grids of a {self.input.width}x{self.input.height} input have "
                    f"{len(self.grid)}"
                )
            boxes[:, :2] = (boxes[:, :2] + self.grid) * self.strides[:, None]
            boxes[:, 2:] = np.exp(np.minimum(boxes[:, 2:], 20.0)) * self.strides[:, None]
        scores = pred[:, 5:] * pred[:, 4:5]
        class_ids = scores.argmax(axis=1)
        confidence = scores[np.arange(len(scores)), class_ids]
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
