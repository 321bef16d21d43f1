"""Shared pieces of the ONNX backends: session loading, layout inspection, letterbox, NMS.

Sessions run on onnxruntime. ``providers="auto"`` takes an accelerated execution provider when one
is installed (CUDA, ROCm, CoreML, DirectML) and the CPU otherwise; ``"cpu"`` forces the CPU.
Letterboxing follows each model family's training convention (ultralytics: centred, YOLOX:
top-left, both padded with grey 114). NMS is OpenCV's ``cv2.dnn.NMSBoxesBatched`` (class-aware,
as ultralytics' default).
"""

from __future__ import annotations

import ast
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Union

import cv2
import numpy as np

from dags_slam.errors import ModelError
from dags_slam.semantics.coco import COCO_CLASSES

ACCELERATED_PROVIDERS = (
    "CUDAExecutionProvider",
    "ROCMExecutionProvider",
    "CoreMLExecutionProvider",
    "DmlExecutionProvider",
)

Providers = Union[str, Sequence[str], None]


def choose_providers(providers: Providers = "auto") -> list[str]:
    """Execution providers for a session: ``"auto"``/None, ``"cpu"``, or an explicit list."""
    import onnxruntime as ort

    available = ort.get_available_providers()
    if not isinstance(providers, (str, type(None))) and not (
        isinstance(providers, (list, tuple)) and all(isinstance(p, str) for p in providers)
    ):
        raise ValueError(
            f'providers must be "auto", "cpu" or a list of provider names, got {providers!r}'
        )
    if providers is None or providers == "auto":
        chosen = [p for p in ACCELERATED_PROVIDERS if p in available]
        return chosen + ["CPUExecutionProvider"]
    if providers == "cpu":
        return ["CPUExecutionProvider"]
    if isinstance(providers, str):
        providers = [providers]
    missing = [p for p in providers if p not in available]
    if missing:
        raise ModelError(
            f"onnxruntime execution provider(s) {missing} not installed (available: {available})"
        )
    return list(providers)


def model_file(path, name: str = "model_path") -> Path:
    """``path`` as a Path; ``ValueError`` naming the argument for anything but a path."""
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"{name} must be a file path, got {path!r}")
    return Path(path)


def load_session(path, providers: Providers = "auto", threads: int = 0):
    """An onnxruntime session for ``path``; :class:`ModelError` for a missing or invalid file."""
    import onnxruntime as ort

    path = model_file(path)
    if not path.is_file():
        raise ModelError(f"model file not found: {path}")
    if path.stat().st_size == 0:
        raise ModelError(f"{path} is not a loadable ONNX model: the file is empty")
    options = ort.SessionOptions()
    if threads > 0:
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
    options.log_severity_level = 3
    try:
        return ort.InferenceSession(
            str(path), sess_options=options, providers=choose_providers(providers)
        )
    except ModelError:
        raise
    except Exception as err:  # onnxruntime raises its own exception types
        raise ModelError(f"{path} is not a loadable ONNX model: {err}") from err


@dataclass(frozen=True)
class TensorInfo:
    name: str
    shape: tuple  # ints, or strings/None for dynamic dimensions
    dtype: str = "tensor(float)"  # onnxruntime's type string


def io_signature(session) -> tuple[list[TensorInfo], list[TensorInfo]]:
    inputs = [TensorInfo(i.name, tuple(i.shape), i.type) for i in session.get_inputs()]
    outputs = [TensorInfo(o.name, tuple(o.shape), o.type) for o in session.get_outputs()]
    return inputs, outputs


def describe_signature(session) -> str:
    inputs, outputs = io_signature(session)
    fmt = ", ".join
    return (
        f"inputs [{fmt(f'{t.name} {list(t.shape)}' for t in inputs)}], "
        f"outputs [{fmt(f'{t.name} {list(t.shape)}' for t in outputs)}]"
    )


def metadata(session) -> dict:
    try:
        return dict(session.get_modelmeta().custom_metadata_map)
    except Exception:
        return {}


def metadata_class_names(meta: dict) -> Optional[list[str]]:
    """Class names from an ultralytics ``names`` metadata entry (a dict literal), if present."""
    raw = meta.get("names")
    if not raw:
        return None
    try:
        names = ast.literal_eval(raw)
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        return None
    if isinstance(names, dict):
        try:
            return [str(names[k]) for k in sorted(names)]
        except TypeError:  # keys of mixed types
            return None
    if isinstance(names, (list, tuple)):
        return [str(n) for n in names]
    return None


def coco_ids_for_classes(path, family: str, num_classes: int, names: Optional[list[str]]):
    """Map a model's class indices to COCO ids (the ids the engine's class table uses).

    Rule: a model without class names in its metadata must have the 80 COCO classes in COCO
    order; a model whose metadata names its classes (ultralytics' ``names``) must name exactly
    as many as its output holds, each a COCO class name, and is mapped by name. Anything else
    is a :class:`ModelError`: its class ids would mean nothing to the motion-prior table.
    """
    if names is None:
        if num_classes != len(COCO_CLASSES):
            raise ModelError(
                f"{path}: {family} model expects the {len(COCO_CLASSES)} COCO classes (or class "
                f"names in its metadata), got {num_classes} classes and no names"
            )
        return np.arange(num_classes, dtype=np.int64)
    if len(names) != num_classes:
        raise ModelError(
            f"{path}: metadata names {len(names)} classes but the prediction tensor holds "
            f"{num_classes}"
        )
    index = {name: k for k, name in enumerate(COCO_CLASSES)}
    unknown = [n for n in names if n not in index]
    if unknown:
        raise ModelError(
            f"{path}: {family} model expects COCO class names in its metadata, got "
            f"{len(unknown)} that are not ({', '.join(repr(n) for n in unknown[:5])}"
            f"{', ...' if len(unknown) > 5 else ''})"
        )
    return np.array([index[n] for n in names], np.int64)


@dataclass(frozen=True)
class ImageInput:
    """How a model takes its image: tensor name, layout (NCHW/NHWC), height, width."""

    name: str
    channels_first: bool
    height: int
    width: int


def _fixed(dim) -> bool:
    return isinstance(dim, int) and dim > 0


def image_input(session, path, default_size: int = 640, family: str = "the") -> ImageInput:
    """Check the model takes one float32 (1, 3, H, W) or (1, H, W, 3) image; ModelError else.

    The batch axis must be 1 or dynamic; a dynamic spatial size takes ``default_size``.
    """
    inputs, _ = io_signature(session)
    if len(inputs) != 1:
        names = ", ".join(t.name for t in inputs) or "none"
        raise ModelError(
            f"{path}: {family} model expects one image input, got {len(inputs)} ({names})"
        )
    info = inputs[0]
    shape = info.shape
    if info.dtype != "tensor(float)":
        raise ModelError(
            f"{path}: {family} model expects a float32 image input, got {info.name} of type "
            f"{info.dtype}"
        )
    if len(shape) != 4:
        raise ModelError(
            f"{path}: {family} model expects a 4-D image input (1, 3, H, W), got {info.name} "
            f"with shape {list(shape)}"
        )
    if _fixed(shape[0]) and shape[0] != 1:
        raise ModelError(
            f"{path}: {family} model expects a batch axis of 1 on {info.name}, got {list(shape)}"
        )
    if shape[1] == 3:
        channels_first, hw = True, shape[2:4]
    elif shape[3] == 3:
        channels_first, hw = False, shape[1:3]
    else:
        raise ModelError(
            f"{path}: {family} model expects 3 colour channels (NCHW (1, 3, H, W) or NHWC "
            f"(1, H, W, 3)), got {info.name} with shape {list(shape)}"
        )
    size = [int(d) if _fixed(d) else default_size for d in hw]
    return ImageInput(info.name, channels_first, size[0], size[1])


def run_session(session, path, output_names: list[str], tensor: np.ndarray, spec: ImageInput):
    """Run the model on one image tensor; ModelError naming the file when onnxruntime fails."""
    try:
        outputs = session.run(output_names, {spec.name: tensor})
    except Exception as err:  # onnxruntime raises its own exception types
        raise ModelError(f"{path}: inference failed: {err}") from err
    return [np.asarray(o) for o in outputs]


def neutral_image(spec: ImageInput) -> np.ndarray:
    """The probe frame: the letterbox pad grey (114) over the whole model input."""
    return np.full((spec.height, spec.width, 3), 114, np.uint8)


def check_finite(path, family: str, name: str, values: np.ndarray, when: str) -> None:
    if not np.issubdtype(values.dtype, np.floating):
        raise ModelError(
            f"{path}: {family} model expects a float output {name}, got {values.dtype}"
        )
    if not np.isfinite(values).all():
        bad = int(values.size - np.count_nonzero(np.isfinite(values)))
        raise ModelError(
            f"{path}: {family} model gave {bad} non-finite values (NaN/inf) in {name} {when}"
        )


def check_unit_scores(path, family: str, what: str, scores: np.ndarray, when: str) -> None:
    """Scores must be probabilities: ModelError naming the range found otherwise."""
    if scores.size and (scores.min() < -SCORE_TOLERANCE or scores.max() > 1 + SCORE_TOLERANCE):
        raise ModelError(
            f"{path}: {family} model expects {what} in [0, 1], got values in "
            f"[{float(scores.min()):.6g}, {float(scores.max()):.6g}] {when}"
        )


def check_probe_detections(path, family: str, confidence: np.ndarray) -> None:
    """On the neutral grey probe a real detector sees (almost) nothing."""
    confident = int(np.count_nonzero(confidence > 0.5))
    if confident > PROBE_MAX_CONFIDENT_SHARE * max(len(confidence), 1):
        raise ModelError(
            f"{path}: {family} model expects (almost) no detections on a plain grey probe "
            f"image, got {confident} of {len(confidence)} anchors scoring above 0.5 (outputs "
            "that do not depend on the image?)"
        )


def check_probe_boxes(path, family: str, xyxy: np.ndarray, spec: ImageInput) -> None:
    """Probe boxes (input pixels) must be ordered and lie within one input size of the input."""
    if not xyxy.size:
        return
    width = xyxy[:, 2] - xyxy[:, 0]
    height = xyxy[:, 3] - xyxy[:, 1]
    low_x, high_x = -spec.width, 2 * spec.width
    low_y, high_y = -spec.height, 2 * spec.height
    outside = (
        (xyxy[:, [0, 2]].min(axis=1) < low_x)
        | (xyxy[:, [0, 2]].max(axis=1) > high_x)
        | (xyxy[:, [1, 3]].min(axis=1) < low_y)
        | (xyxy[:, [1, 3]].max(axis=1) > high_y)
        | (width < 0)
        | (height < 0)
    )
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        box = ", ".join(f"{v:.6g}" for v in xyxy[k])
        raise ModelError(
            f"{path}: {family} model expects boxes within [{low_x}, {high_x}] x "
            f"[{low_y}, {high_y}] pixels of its {spec.width}x{spec.height} input on a plain grey "
            f"probe image, got {int(outside.sum())} outside, e.g. x1 y1 x2 y2 = ({box})"
        )


SCORE_TOLERANCE = 1e-5
"""Rounding slack on probability outputs (float sigmoid, int8 dequantisation)."""
PROBE_MAX_CONFIDENT_SHARE = 0.01
"""At most this share of anchors may score above 0.5 on the grey probe (real models: none)."""


@dataclass(frozen=True)
class Letterbox:
    """Resize-and-pad transform: input pixel = original pixel * scale + (pad_x, pad_y)."""

    scale: float
    pad_x: int
    pad_y: int
    resized_w: int
    resized_h: int

    def to_original(self, boxes: np.ndarray, width: int, height: int) -> np.ndarray:
        """Map (N, 4) x1 y1 x2 y2 boxes from input pixels to clipped original pixels."""
        out = boxes.astype(np.float64).copy()
        out[:, [0, 2]] = (out[:, [0, 2]] - self.pad_x) / self.scale
        out[:, [1, 3]] = (out[:, [1, 3]] - self.pad_y) / self.scale
        out[:, [0, 2]] = out[:, [0, 2]].clip(0, width)
        out[:, [1, 3]] = out[:, [1, 3]].clip(0, height)
        return out


def letterbox(
    image: np.ndarray,
    height: int,
    width: int,
    centred: bool,
    pad_value: int = 114,
    area_downscale: bool = False,
) -> tuple[np.ndarray, Letterbox]:
    """Resize keeping the aspect ratio and pad to (height, width).

    ``centred`` follows ultralytics' LetterBox (padding split between both sides); otherwise the
    image sits at the top-left corner (YOLOX's ``preproc``). Resampling is bilinear, or
    pixel-area averaging when shrinking with ``area_downscale`` (measured on the int8 YOLOv8n-seg:
    its reference boxes are matched at IoU 0.83-1.0 with area averaging, 0.80-1.0 bilinear).

    Extreme aspect ratios (a 1x4000 strip) would round the short side to 0 pixels: it is kept at
    one pixel, so the image still occupies a one-pixel band of the input (boxes map back through
    ``scale`` and are clipped to the frame). Tiny images (1x1) are upscaled like any other.
    """
    h, w = image.shape[:2]
    if h < 1 or w < 1 or height < 1 or width < 1:
        raise ValueError(f"letterbox: empty image {image.shape[:2]} or target {(height, width)}")
    scale = min(height / h, width / w)
    if centred:
        new_w, new_h = int(round(w * scale)), int(round(h * scale))
    else:
        new_w, new_h = int(w * scale), int(h * scale)
    new_w, new_h = min(max(new_w, 1), width), min(max(new_h, 1), height)
    if centred:
        dw, dh = (width - new_w) / 2.0, (height - new_h) / 2.0
        pad_x, pad_y = int(round(dw - 0.1)), int(round(dh - 0.1))
    else:
        pad_x = pad_y = 0
    if (new_w, new_h) != (w, h):
        shrink = new_w < w and new_h < h
        interp = cv2.INTER_AREA if (area_downscale and shrink) else cv2.INTER_LINEAR
        resized = cv2.resize(image, (new_w, new_h), interpolation=interp)
    else:
        resized = image
    canvas = np.full((height, width, 3), pad_value, np.uint8)
    canvas[pad_y : pad_y + new_h, pad_x : pad_x + new_w] = resized
    return canvas, Letterbox(scale, pad_x, pad_y, new_w, new_h)


def to_tensor(image: np.ndarray, spec: ImageInput, scale01: bool) -> np.ndarray:
    """(H, W, 3) uint8 -> float32 batch of one in the model's layout (0-1 or 0-255)."""
    data = image.astype(np.float32)
    if scale01:
        data /= 255.0
    if spec.channels_first:
        data = data.transpose(2, 0, 1)
    return np.ascontiguousarray(data[None])


def nms(
    boxes_xyxy: np.ndarray,
    scores: np.ndarray,
    class_ids: np.ndarray,
    iou_threshold: float,
    max_det: int,
) -> np.ndarray:
    """Indices kept by class-aware NMS, highest score first (OpenCV's NMSBoxesBatched)."""
    if len(scores) == 0:
        return np.zeros(0, np.int64)
    xywh = boxes_xyxy.astype(np.float64).copy()
    xywh[:, 2:] -= xywh[:, :2]
    keep = cv2.dnn.NMSBoxesBatched(
        xywh.tolist(),
        scores.astype(np.float32).tolist(),
        class_ids.astype(np.int32).tolist(),
        0.0,
        float(iou_threshold),
    )
    keep = np.asarray(keep, np.int64).reshape(-1)
    keep = keep[np.argsort(-scores[keep], kind="stable")]
    return keep[:max_det]


def cxcywh_to_xyxy(boxes: np.ndarray) -> np.ndarray:
    out = np.empty_like(boxes, dtype=np.float64)
    out[:, 0] = boxes[:, 0] - boxes[:, 2] / 2
    out[:, 1] = boxes[:, 1] - boxes[:, 3] / 2
    out[:, 2] = boxes[:, 0] + boxes[:, 2] / 2
    out[:, 3] = boxes[:, 1] + boxes[:, 3] / 2
    return out
