"""YOLO-seg backend: ultralytics v8/v11 instance-segmentation exports run with onnxruntime.

Pipeline (ultralytics' predict for segmentation): centred letterbox to the model's input size
(grey 114; pixel-area averaging when shrinking), RGB 0-1. The prediction tensor holds per
anchor ``cx, cy, w, h``, ``nc`` class scores and ``nm`` mask coefficients; confidence = best
class score (no objectness); class-aware NMS. Mask = sigmoid(coefficients · prototypes),
bilinearly upsampled to the input size, letterbox padding removed, resized to the frame,
thresholded at 0.5 and cropped to the box.

Layout is checked on load against what this decoder needs, and every failure is a
:class:`ModelError` naming the file ("... expects ..., got ..."): one float32 image input
(``(1, 3, H, W)`` or ``(1, H, W, 3)``; a dynamic size runs at 640), two outputs, a 3-D
prediction tensor ``(1, 4 + nc + 32, N)`` (or transposed) and 4-D prototypes ``(1, 32, mh, mw)``
(or channels-last); ``nc`` is 80 COCO classes, or the metadata's ``names``, all COCO names
(:func:`dags_slam.semantics.onnx_runtime.coco_ids_for_classes`). A probe run on a plain grey
frame must give finite outputs, boxes within one input size of the input, and (almost) no
confident anchor. Conventions the exports differ in are decided on that probe, once: box units
(input pixels, or normalised 0-1 as TFLite exports give: all anchor centres <= 2 means
normalised) and whether class scores are probabilities (all in [0, 1]; otherwise logits, and a
sigmoid is applied). Every frame's outputs are checked for NaN/inf (and probabilities for
[0, 1]) before decoding.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from dags_slam.errors import ModelError
from dags_slam.semantics import checks
from dags_slam.semantics import onnx_runtime as rt
from dags_slam.semantics.base import Instance, SegmentationResult, Segmenter, box_crop_mask
from dags_slam.semantics.coco import COCO_CLASSES

BOX_FORMATS = ("auto", "pixel", "normalized")


FAMILY = "YOLO-seg"
NUM_COEFFS = 32
"""Mask coefficients per anchor (= prototype channels) of every ultralytics segmentation head."""


@dataclass(frozen=True)
class SegLayout:
    """Where things are in a YOLO-seg export's outputs (from the probe's concrete shapes)."""

    pred_name: str
    proto_name: str
    num_classes: int
    num_coeffs: int
    pred_channels_first: bool = True
    proto_channels_first: bool = True


def _pred_channels_first(shape, num_coeffs: int) -> bool:
    """(1, C, N) or (1, N, C): the axis that fits 4 + nc + nm with nc >= 1 and is the smaller."""
    c1, c2 = shape[1], shape[2]
    fits1 = c1 - 4 - num_coeffs >= 1
    fits2 = c2 - 4 - num_coeffs >= 1
    if fits1 and (not fits2 or c1 <= c2):
        return True
    if fits2:
        return False
    raise ValueError(
        f"expects a (1, 4 + classes + {num_coeffs}, N) prediction output, got {list(shape)}"
    )


def _proto_channels_first(shape) -> bool:
    return shape[1] <= shape[3]


def _outputs_by_rank(session, path):
    """The declared prediction (3-D) and prototype (4-D) outputs; ModelError otherwise."""
    _, outputs = rt.io_signature(session)
    rank3 = [o for o in outputs if len(o.shape) == 3]
    rank4 = [o for o in outputs if len(o.shape) == 4]
    if len(outputs) != 2 or len(rank3) != 1 or len(rank4) != 1:
        raise ModelError(
            f"{path} is not a YOLO-seg export: expected a 3-D prediction output and 4-D mask "
            f"prototypes, found {rt.describe_signature(session)} (detect-only models: use the "
            "detector backend)"
        )
    for info in rank3 + rank4:
        if info.dtype != "tensor(float)":
            raise ModelError(
                f"{path}: {FAMILY} model expects float32 outputs, got {info.name} of type "
                f"{info.dtype}"
            )
    return rank3[0], rank4[0]


def inspect_seg_layout(session, path, pred_shape=None, proto_shape=None) -> SegLayout:
    """Check a YOLO-seg export's outputs; :class:`ModelError` naming what does not fit.

    ``pred_shape`` / ``proto_shape`` are the concrete shapes of a probe run (dynamic axes
    resolved); without them the declared shapes must be fixed.
    """
    pred, proto = _outputs_by_rank(session, path)
    pred_shape = tuple(pred.shape if pred_shape is None else pred_shape)
    proto_shape = tuple(proto.shape if proto_shape is None else proto_shape)
    for name, shape in ((pred.name, pred_shape), (proto.name, proto_shape)):
        if not all(isinstance(d, int) and d > 0 for d in shape):
            raise ModelError(
                f"{path}: YOLO-seg outputs need fixed sizes, found {rt.describe_signature(session)}"
            )
        if shape[0] != 1:
            raise ModelError(
                f"{path}: {FAMILY} model expects a batch axis of 1 on {name}, got {list(shape)}"
            )
    proto_first = _proto_channels_first(proto_shape)
    num_coeffs = proto_shape[1] if proto_first else proto_shape[3]
    if num_coeffs != NUM_COEFFS:
        raise ModelError(
            f"{path}: {FAMILY} model expects {NUM_COEFFS} mask prototypes ({proto.name} "
            f"(1, {NUM_COEFFS}, h, w)), got {proto.name} with shape {list(proto_shape)}"
        )
    try:
        first = _pred_channels_first(pred_shape, num_coeffs)
    except ValueError as err:
        raise ModelError(
            f"{path} is not a YOLO-seg export: {pred.name} {err} ({num_coeffs} prototypes; "
            f"{rt.describe_signature(session)})"
        ) from None
    channels = pred_shape[1] if first else pred_shape[2]
    return SegLayout(
        pred.name, proto.name, channels - 4 - num_coeffs, num_coeffs, first, proto_first
    )


def sigmoid(x: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-x))


class YoloSegSegmenter(Segmenter):
    """Instance segmentation with an ultralytics-style YOLO-seg ONNX export.

    Args:
        model_path: the ``.onnx`` file (always given by the user; nothing is downloaded).
        conf: keep detections whose best class score exceeds this, in [0, 1].
        iou: NMS IoU threshold (class-aware), in (0, 1].
        mask_threshold: threshold on the upsampled sigmoid mask, in (0, 1).
        max_det: at most this many instances per frame (>= 1).
        classes: keep only these COCO class ids, 0-79 (None: all).
        box_format: ``"auto"`` (decided on the probe), ``"pixel"`` or ``"normalized"``.
        providers: ``"auto"``, ``"cpu"`` or a list of onnxruntime provider names.
        threads: onnxruntime intra-op threads (0: its default).

    Bad arguments raise ``ValueError`` naming the argument; a model that does not fit the
    layout above raises :class:`ModelError` naming the file. ``class_names`` is the COCO table
    (instances carry COCO ids); ``model_class_names`` the model's own, in its order.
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
        self.conf = checks.check_conf("conf", conf)
        self.iou = checks.check_iou("iou", iou)
        self.mask_threshold = checks.check_number(
            "mask_threshold", mask_threshold, 0.0, 1.0, low_open=True, high_open=True
        )
        self.max_det = checks.check_int("max_det", max_det, 1)
        self.classes = checks.check_class_ids("classes", classes)
        threads = checks.check_threads("threads", threads)
        self.box_format = box_format
        self.model_path = rt.model_file(model_path)
        self.session = rt.load_session(self.model_path, providers, threads)
        self.input = rt.image_input(self.session, self.model_path, family=FAMILY)
        pred_out, proto_out = _outputs_by_rank(self.session, self.model_path)
        pred, proto = rt.run_session(
            self.session,
            self.model_path,
            [pred_out.name, proto_out.name],
            rt.to_tensor(rt.neutral_image(self.input), self.input, scale01=True),
            self.input,
        )
        self.layout = inspect_seg_layout(self.session, self.model_path, pred.shape, proto.shape)
        names = rt.metadata_class_names(rt.metadata(self.session))
        self.coco_ids = rt.coco_ids_for_classes(
            self.model_path, FAMILY, self.layout.num_classes, names
        )
        self.model_class_names = names if names is not None else list(COCO_CLASSES)
        self.class_names = list(COCO_CLASSES)
        self.scores_are_logits = False
        self.boxes_normalized = box_format == "normalized"
        self._check_probe(pred, proto)
        self.providers = self.session.get_providers()

    def _check_probe(self, pred: np.ndarray, proto: np.ndarray) -> None:
        """Decide the export's conventions on the grey probe and check it is plausible."""
        when = "on a plain grey probe image"
        pred, proto = self._arrange(pred, proto, when)
        boxes, scores = pred[:, :4].astype(np.float64), pred[:, 4 : 4 + self.layout.num_classes]
        self.scores_are_logits = bool(
            scores.size
            and (scores.min() < -rt.SCORE_TOLERANCE or scores.max() > 1 + rt.SCORE_TOLERANCE)
        )
        if self.box_format == "auto":
            self.boxes_normalized = bool(boxes.size) and float(np.abs(boxes[:, :2]).max()) <= 2.0
        boxes = self._to_input_pixels(boxes)
        rt.check_probe_boxes(self.model_path, FAMILY, rt.cxcywh_to_xyxy(boxes), self.input)
        scores = sigmoid(scores) if self.scores_are_logits else scores
        rt.check_probe_detections(self.model_path, FAMILY, scores.max(axis=1, initial=0.0))

    def _arrange(self, pred: np.ndarray, proto: np.ndarray, when: str):
        """Checked (N, 4 + nc + nm) predictions and (nm, mh, mw) prototypes of one run."""
        rt.check_finite(self.model_path, FAMILY, self.layout.pred_name, pred, when)
        rt.check_finite(self.model_path, FAMILY, self.layout.proto_name, proto, when)
        pred = pred[0].T if self.layout.pred_channels_first else pred[0]
        proto = proto[0] if self.layout.proto_channels_first else proto[0].transpose(2, 0, 1)
        return pred.astype(np.float32), proto.astype(np.float32)

    def _to_input_pixels(self, boxes: np.ndarray) -> np.ndarray:
        if self.boxes_normalized:
            boxes = boxes.copy()
            boxes[:, [0, 2]] *= self.input.width
            boxes[:, [1, 3]] *= self.input.height
        return boxes

    def _run(self, tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pred, proto = rt.run_session(
            self.session,
            self.model_path,
            [self.layout.pred_name, self.layout.proto_name],
            tensor,
            self.input,
        )
        return self._arrange(pred, proto, "on an input frame")

    def _segment(self, rgb, depth, *, stem, index) -> SegmentationResult:
        h, w = rgb.shape[:2]
        image, lb = rt.letterbox(
            rgb, self.input.height, self.input.width, centred=True, area_downscale=True
        )
        pred, proto = self._run(rt.to_tensor(image, self.input, scale01=True))
        nc = self.layout.num_classes
        boxes = self._to_input_pixels(pred[:, :4].astype(np.float64))
        scores = pred[:, 4 : 4 + nc]
        coeffs = pred[:, 4 + nc :]
        if self.scores_are_logits:
            scores = sigmoid(scores)
        else:
            rt.check_unit_scores(self.model_path, FAMILY, "class scores", scores, "on a frame")
            scores = np.clip(scores, 0.0, 1.0)
        class_ids = self.coco_ids[scores.argmax(axis=1)] if len(scores) else np.zeros(0, int)
        confidence = scores.max(axis=1, initial=0.0)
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
