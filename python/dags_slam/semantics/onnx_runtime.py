"""Shared pieces of the ONNX backends: session loading, layout inspection, letterbox, NMS.

Sessions run on onnxruntime. ``providers="auto"`` takes an accelerated execution provider when one
is installed (CUDA, ROCm, CoreML, DirectML) and the CPU otherwise; ``"cpu"`` forces the CPU.
Letterboxing follows each model family's training convention (ultralytics: centred, YOLOX:
top-left, both padded with grey 114). NMS is OpenCV's ``cv2.dnn.NMSBoxesBatched`` (class-aware,
as ultralytics' default).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Union

import cv2
import numpy as np

from dags_slam.errors import ModelError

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


def load_session(path, providers: Providers = "auto", threads: int = 0):
    """An onnxruntime session for ``path``; :class:`ModelError` for a missing or invalid file."""
    import onnxruntime as ort

    path = Path(path)
    if not path.is_file():
        raise ModelError(f"model file not found: {path}")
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


def io_signature(session) -> tuple[list[TensorInfo], list[TensorInfo]]:
    inputs = [TensorInfo(i.name, tuple(i.shape)) for i in session.get_inputs()]
    outputs = [TensorInfo(o.name, tuple(o.shape)) for o in session.get_outputs()]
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
    except (ValueError, SyntaxError):
        return None
    if isinstance(names, dict):
        return [str(names[k]) for k in sorted(names)]
    if isinstance(names, (list, tuple)):
        return [str(n) for n in names]
    return None


@dataclass(frozen=True)
class ImageInput:
    """How a model takes its image: tensor name, layout (NCHW/NHWC), height, width."""

    name: str
    channels_first: bool
    height: int
    width: int


def image_input(session, path, default_size: int = 640) -> ImageInput:
    """Read the single 4-D image input; dynamic spatial sizes take ``default_size``."""
    inputs, _ = io_signature(session)
    if len(inputs) != 1 or len(inputs[0].shape) != 4:
        raise ModelError(
            f"{path}: expected one 4-D image input, found {describe_signature(session)}"
        )
    shape = inputs[0].shape
    if shape[1] == 3:
        channels_first, hw = True, shape[2:4]
    elif shape[3] == 3:
        channels_first, hw = False, shape[1:3]
    else:
        raise ModelError(
            f"{path}: image input {inputs[0].name} {list(shape)} has no 3-channel axis"
        )
    size = [d if isinstance(d, int) and d > 0 else default_size for d in hw]
    return ImageInput(inputs[0].name, channels_first, int(size[0]), int(size[1]))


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
    """
    h, w = image.shape[:2]
    scale = min(height / h, width / w)
    if centred:
        new_w, new_h = int(round(w * scale)), int(round(h * scale))
        dw, dh = (width - new_w) / 2.0, (height - new_h) / 2.0
        pad_x, pad_y = int(round(dw - 0.1)), int(round(dh - 0.1))
    else:
        new_w, new_h = int(w * scale), int(h * scale)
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
