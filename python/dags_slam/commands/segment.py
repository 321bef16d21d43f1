"""`dags-slam segment`: run an instance-segmentation / detection model on images or a sequence.

``dags-slam segment IMAGE_OR_DIR --seg-model M [--out DIR] [--conf 0.5] [--detector]`` prints one
line per instance (source, class name, confidence, box x1 y1 x2 y2 in original pixels, tab
separated) and, with ``--out``, writes overlay PNGs. The backend is chosen from the model's
layout (YOLO-seg export or YOLOX-layout detector); ``--detector`` / ``--backend`` override it.
When IMAGE_OR_DIR is a TUM-layout sequence (it has ``rgb.txt``), depth refines detector boxes and
``--out`` receives SPEC's mask format (``<stem>.png`` + ``classes.json`` + ``scores.json``, overlays
in ``--out/overlays/``), reusable as ``--masks DIR`` by every other command.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from dags_slam.commands._args import positive_int
from dags_slam.commands._output import output_dir
from dags_slam.errors import DatasetError
from dags_slam.semantics.checks import arg_type, check_conf, check_threads

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "segment",
        help="run a segmentation/detection model on images or a sequence (instance prior check)",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    parser.add_argument("input", metavar="IMAGE_OR_DIR", help="an image, image folder or sequence")
    parser.add_argument("--seg-model", metavar="PATH", required=True, help="ONNX model file")
    parser.add_argument("--out", metavar="DIR", default=None, help="write overlays (and masks)")
    parser.add_argument(
        "--conf", type=arg_type(check_conf), default=0.5, help="confidence threshold, 0-1 (0.5)"
    )
    parser.add_argument(
        "--backend",
        choices=("auto", "yolo-seg", "detector"),
        default="auto",
        help="override the backend chosen from the model layout",
    )
    parser.add_argument(
        "--detector", action="store_true", help="same as --backend detector (box masks + depth)"
    )
    parser.add_argument(
        "--threads",
        type=arg_type(check_threads, int),
        default=0,
        help="onnxruntime threads (0: its default)",
    )
    parser.add_argument(
        "--every", type=positive_int, default=1, metavar="K",
        help="sequences: every K-th frame only",
    )
    parser.set_defaults(func=run)


def _palette(k: int) -> tuple[int, int, int]:
    hue = (k * 47) % 180
    bgr = cv2.cvtColor(np.uint8([[[hue, 220, 255]]]), cv2.COLOR_HSV2BGR)[0, 0]
    return int(bgr[0]), int(bgr[1]), int(bgr[2])


def draw_overlay(rgb: np.ndarray, result, class_names) -> np.ndarray:
    """BGR image: masks blended at 50 %, boxes and labels drawn."""
    out = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    for k, inst in enumerate(result):
        colour = np.array(_palette(k), np.float32)
        region = inst.mask
        out[region] = (0.5 * out[region] + 0.5 * colour).astype(np.uint8)
        x1, y1, x2, y2 = (int(round(v)) for v in inst.box)
        cv2.rectangle(out, (x1, y1), (x2 - 1, y2 - 1), _palette(k), 2)
        label = f"{_name(class_names, inst.class_id)} {inst.confidence:.2f}"
        cv2.putText(
            out, label, (x1 + 2, max(12, y1 + 14)), cv2.FONT_HERSHEY_SIMPLEX, 0.5, _palette(k), 1
        )
    return out


def _name(class_names, class_id: int) -> str:
    from dags_slam.semantics.coco import class_name

    if 0 <= class_id < len(class_names):
        return class_names[class_id]
    return class_name(class_id)


def _print_result(source: str, result, class_names) -> None:
    for inst in result:
        x1, y1, x2, y2 = inst.box
        print(
            f"{source}\t{_name(class_names, inst.class_id)}\t{inst.confidence:.3f}\t"
            f"{x1:.1f} {y1:.1f} {x2:.1f} {y2:.1f}",
            flush=True,
        )


def _read_image(path: Path) -> np.ndarray:
    from dags_slam.datasets import load_rgb

    return load_rgb(path)


def _write(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise DatasetError(f"cannot write {path}")


def run(args: argparse.Namespace) -> int:
    from dags_slam.semantics.factory import make_model_segmenter

    source = Path(args.input)
    if not source.exists():
        raise DatasetError(f"input not found: {source}")
    out: Optional[Path] = output_dir(args.out, "--out") if args.out else None
    backend = "detector" if args.detector else args.backend
    segmenter = make_model_segmenter(
        Path(args.seg_model), backend=backend, conf=args.conf, threads=args.threads
    )
    class_names = getattr(segmenter, "class_names", [])
    if source.is_dir() and (source / "rgb.txt").is_file():
        return _run_sequence(source, segmenter, class_names, out, args.every)
    if source.is_dir():
        images = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not images:
            raise DatasetError(f"{source}: no images ({', '.join(IMAGE_SUFFIXES)}) in the folder")
    else:
        images = [source]
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    for path in images:
        rgb = _read_image(path)
        result = segmenter.segment(rgb)
        _print_result(path.name, result, class_names)
        if out is not None:
            _write(out / f"{path.stem}_overlay.png", draw_overlay(rgb, result, class_names))
    return 0


def _run_sequence(root: Path, segmenter, class_names, out: Optional[Path], every: int) -> int:
    from dags_slam.datasets import open_sequence
    from dags_slam.semantics.mask_folder import MaskFolderWriter

    sequence = open_sequence(root)
    writer = MaskFolderWriter(out) if out is not None else None
    if out is not None:
        (out / "overlays").mkdir(parents=True, exist_ok=True)
    try:
        for index in range(0, len(sequence), every):
            frame = sequence[index]
            rgb = frame.rgb
            result = segmenter.segment(rgb, frame.depth, stem=frame.stem, index=index)
            _print_result(frame.stem, result, class_names)
            if writer is not None:
                writer.add(frame.stem, result)
                _write(
                    out / "overlays" / f"{frame.stem}.png",
                    draw_overlay(rgb, result, class_names),
                )
    finally:
        if writer is not None:
            writer.close()
    return 0
