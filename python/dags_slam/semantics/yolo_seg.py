"""YOLO-seg backend: ultralytics v8/v11 instance-segmentation exports run with onnxruntime.

Pipeline (ultralytics' predict for segmentation): centred letterbox to the model's input size
(grey 114; pixel-area averaging when shrinking), RGB 0-1. The prediction tensor holds per
anchor ``cx, cy, w, h``, ``nc`` class scores and ``nm`` mask coefficients; confidence = best
class score (no objectness); class-aware NMS. Mask = sigmoid(coefficients · prototypes),
bilinearly upsampled to the input size, letterbox padding removed, resized to the frame,
thresholded at 0.5 and cropped to the box.

Layout is checked on load: one 4-D image input (NCHW or NHWC) and two outputs, a 3-D prediction
tensor (``(1, 4 + nc + nm, N)`` or transposed) and 4-D prototypes (``(1, nm, mh, mw)`` or
channels-last). Conventions the exports differ in are decided by inspection: box units (input
pixels, or normalised 0-1 as TFLite exports give: all anchor centres <= 2 means normalised) and
whether class scores are probabilities (otherwise a sigmoid is applied).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from dags_slam.errors import ModelError
from dags_slam.semantics import onnx_runtime as rt
from dags_slam.semantics.base import Instance, SegmentationResult, Segmenter, box_crop_mask
from dags_slam.semantics.coco import COCO_CLASSES

BOX_FORMATS = ("auto", "pixel", "normalized")


@dataclass(frozen=True)
class SegLayout:
    """Where things are in a YOLO-seg export's outputs."""

    pred_name: str
    proto_name: str
    num_classes: int
    num_coeffs: int


def _int_dims(shape) -> bool:
    return all(isinstance(d, int) and d > 0 for d in shape)


def _pred_channels_first(shape, num_coeffs: int) -> bool:
    """(1, C, N) or (1, N, C): the axis that fits 4 + nc + nm with nc >= 1 and is the smaller."""
    c1, c2 = shape[1], shape[2]
    fits1 = c1 - 4 - num_coeffs >= 1
    fits2 = c2 - 4 - num_coeffs >= 1
    if fits1 and (not fits2 or c1 <= c2):
        return True
    if fits2:
        return False
    raise ValueError("no prediction axis holds 4 box values, class scores and coefficients")


def _proto_channels_first(shape) -> bool:
    return shape[1] <= shape[3]


def inspect_seg_layout(session, path) -> SegLayout:
    """Check a YOLO-seg export's I/O; :class:`ModelError` naming what does not fit."""
    _, outputs = rt.io_signature(session)
    rank3 = [o for o in outputs if len(o.shape) == 3]
    rank4 = [o for o in outputs if len(o.shape) == 4]
    if len(outputs) != 2 or len(rank3) != 1 or len(rank4) != 1:
        raise ModelError(
            f"{path} is not a YOLO-seg export: expected a 3-D prediction output and 4-D mask "
            f"prototypes, found {rt.describe_signature(session)} (detect-only models: use the "
            "detector backend)"
        )
    pred, proto = rank3[0], rank4[0]
    if not _int_dims(proto.shape) or not _int_dims(pred.shape[1:]):
        raise ModelError(
            f"{path}: YOLO-seg outputs need fixed sizes, found {rt.describe_signature(session)}"
        )
    num_coeffs = proto.shape[1] if _proto_channels_first(proto.shape) else proto.shape[3]
    try:
        first = _pred_channels_first(pred.shape, num_coeffs)
    except ValueError as err:
        raise ModelError(
            f"{path} is not a YOLO-seg export: {err} ({num_coeffs} prototypes; "
            f"{rt.describe_signature(session)})"
        ) from None
    channels = pred.shape[1] if first else pred.shape[2]
    return SegLayout(pred.name, proto.name, channels - 4 - num_coeffs, num_coeffs)


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


class YoloSegSegmenter(Segmenter):
    """Instance segmentation with an ultralytics-style YOLO-seg ONNX export.

    Args:
        model_path: the ``.onnx`` file (always given by the user; nothing is downloaded).
        conf: keep detections whose best class score exceeds this.
        iou: NMS IoU threshold (class-aware).
        mask_threshold: threshold on the upsampled sigmoid mask.
        max_det: at most this many instances per frame.
        classes: keep only these class ids (None: all).
        box_format: ``"auto"`` (inspect outputs), ``"pixel"`` or ``"normalized"``.
        providers: ``"auto"``, ``"cpu"`` or a list of onnxruntime provider names.
        threads: onnxruntime intra-op threads (0: its default).
    """

    name = "yolo-seg"

    def __init__(
        self,
        model_path,
        conf: float = 0.5,
        iou: float = 0.45,
        mask_threshold: float = 0.5,
        max_det: int = 100,
        classes: Optional[list[int]] = None,
        box_format: str = "auto",
        providers: rt.Providers = "auto",
        threads: int = 0,
    ):
        if box_format not in BOX_FORMATS:
            raise ValueError(f"box_format must be one of {BOX_FORMATS}, got {box_format!r}")
        self.model_path = Path(model_path)
        self.session = rt.load_session(self.model_path, providers, threads)
        self.input = rt.image_input(self.session, self.model_path)
        self.layout = inspect_seg_layout(self.session, self.model_path)
        names = rt.metadata_class_names(rt.metadata(self.session))
        if names is not None and len(names) != self.layout.num_classes:
            raise ModelError(
                f"{self.model_path}: metadata names {len(names)} classes but the prediction "
                f"tensor holds {self.layout.num_classes}"
            )
        if names is None:
            if self.layout.num_classes == len(COCO_CLASSES):
                names = list(COCO_CLASSES)
            else:
                names = [f"class_{i}" for i in range(self.layout.num_classes)]
        self.class_names = names
        self.conf = conf
        self.iou = iou
        self.mask_threshold = mask_threshold
        self.max_det = max_det
        self.classes = None if classes is None else set(classes)
        self.box_format = box_format
        self.providers = self.session.get_providers()

    def _run(self, tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pred, proto = self.session.run(
            [self.layout.pred_name, self.layout.proto_name], {self.input.name: tensor}
        )
        pred = pred[0]
        if _pred_channels_first((1,) + pred.shape, self.layout.num_coeffs):
            pred = pred.T
        proto = proto[0]
        if not _proto_channels_first((1,) + proto.shape):
            proto = proto.transpose(2, 0, 1)
        return pred.astype(np.float32), proto.astype(np.float32)

    def _boxes_are_normalized(self, boxes: np.ndarray) -> bool:
        if self.box_format != "auto":
            return self.box_format == "normalized"
        return bool(boxes.size) and float(np.abs(boxes[:, :2]).max()) <= 2.0

    def _segment(self, rgb, depth, *, stem, index) -> SegmentationResult:
        h, w = rgb.shape[:2]
        image, lb = rt.letterbox(
            rgb, self.input.height, self.input.width, centred=True, area_downscale=True
        )
        pred, proto = self._run(rt.to_tensor(image, self.input, scale01=True))
        nc = self.layout.num_classes
        boxes = pred[:, :4].astype(np.float64)
        scores = pred[:, 4 : 4 + nc]
        coeffs = pred[:, 4 + nc :]
        if scores.size and (scores.min() < 0.0 or scores.max() > 1.0):
            scores = sigmoid(scores)
        if self._boxes_are_normalized(boxes):
            boxes[:, [0, 2]] *= self.input.width
            boxes[:, [1, 3]] *= self.input.height
        class_ids = scores.argmax(axis=1)
        confidence = scores[np.arange(len(scores)), class_ids]
        keep = confidence > self.conf
        if self.classes is not None:
            keep &= np.isin(class_ids, list(self.classes))
        candidates = np.flatnonzero(keep)
        xyxy = rt.cxcywh_to_xyxy(boxes[candidates])
        kept = rt.nms(xyxy, confidence[candidates], class_ids[candidates], self.iou, self.max_det)
        chosen = candidates[kept]
        boxes_in = xyxy[kept]
        boxes_orig = lb.to_original(boxes_in, w, h)
        masks = self._masks(coeffs[chosen], proto, lb, (h, w))
        instances = []
        for k, det in enumerate(chosen):
            box = tuple(float(v) for v in boxes_orig[k])
            mask = masks[k] & box_crop_mask((h, w), box)
            instances.append(Instance(mask, int(class_ids[det]), float(confidence[det]), box))
        return SegmentationResult(instances, h, w)

    def _masks(self, coeffs, proto, lb: rt.Letterbox, shape) -> np.ndarray:
        h, w = shape
        n = len(coeffs)
        if n == 0:
            return np.zeros((0, h, w), bool)
        nm, mh, mw = proto.shape
        logits = (coeffs.astype(np.float32) @ proto.reshape(nm, -1)).reshape(n, mh, mw)
        probs = sigmoid(logits).astype(np.float32)
        out = np.empty((n, h, w), bool)
        for start in range(0, n, 256):  # cv2.resize takes at most 512 channels
            chunk = probs[start : start + 256].transpose(1, 2, 0)
            up = cv2.resize(
                chunk, (self.input.width, self.input.height), interpolation=cv2.INTER_LINEAR
            )
            up = up.reshape(self.input.height, self.input.width, -1)
            up = up[lb.pad_y : lb.pad_y + lb.resized_h, lb.pad_x : lb.pad_x + lb.resized_w]
            if up.shape[:2] != (h, w):
                up = cv2.resize(up, (w, h), interpolation=cv2.INTER_LINEAR).reshape(h, w, -1)
            out[start : start + up.shape[2]] = (up > self.mask_threshold).transpose(2, 0, 1)
        return out
