"""Do both instance-prior backends recognise the actors of the ``people_photo`` synthetic preset?

Generates the preset with ``dags_slam.synth.generate`` (actors textured with the real person
photos of ``shared/data/images/people``), runs the YOLO-seg backend and the YOLOX detector with
depth-refined box masks on every frame, and scores person instances against the generator's
ground-truth ``masks/`` (COCO class 0): per-frame recall (ground-truth persons matched one-to-one
at mask IoU >= 0.5), overall recall, and the mean mask IoU of matched pairs. Ground-truth persons
under ``--min-area`` visible pixels (an actor leaving the frame) are not counted.

    PYTHONPATH=python python benches/semantics_people_photo.py [--frames 40] [--size 640x480]
        [--preset people_photo] [--sequence DIR (an already generated one)] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from dags_slam.datasets import open_sequence  # noqa: E402
from dags_slam.semantics.detector import DetectorSegmenter  # noqa: E402
from dags_slam.semantics.evaluation import score_frame  # noqa: E402
from dags_slam.semantics.yolo_seg import YoloSegSegmenter  # noqa: E402


def evaluate(sequence, segmenters: dict, min_area: int, min_iou: float = 0.5) -> dict:
    classes = sequence.classes or {}
    totals = {
        name: {"gt": 0, "matched": 0, "detected": 0, "ious": [], "recalls": [], "ms": []}
        for name in segmenters
    }
    for index, frame in enumerate(sequence):
        truth = frame.instance_mask
        if truth is None:
            raise SystemExit(f"{sequence.path}: frame {frame.stem} has no ground-truth mask")
        rgb, depth = frame.rgb, frame.depth
        for name, seg in segmenters.items():
            result = seg.segment(rgb, depth, stem=frame.stem, index=index)
            score = score_frame(result.instances, truth, classes, 0, min_area, min_iou)
            row = totals[name]
            row["ms"].append(result.elapsed_ms)
            if score.ground_truth:
                row["gt"] += score.ground_truth
                row["matched"] += score.matched
                row["detected"] += score.detected
                row["ious"] += score.ious
                row["recalls"].append(score.recall)
    summary = {}
    for name, row in totals.items():
        summary[name] = {
            "frames_with_persons": len(row["recalls"]),
            "gt_persons": row["gt"],
            "matched": row["matched"],
            "recall_overall": round(row["matched"] / row["gt"], 4) if row["gt"] else None,
            "detection_recall": round(row["detected"] / row["gt"], 4) if row["gt"] else None,
            "recall_per_frame_mean": round(float(np.mean(row["recalls"])), 4)
            if row["recalls"]
            else None,
            "recall_per_frame_min": round(float(np.min(row["recalls"])), 4)
            if row["recalls"]
            else None,
            "mask_iou_mean": round(float(np.mean(row["ious"])), 4) if row["ious"] else None,
            "mask_iou_median": round(float(np.median(row["ious"])), 4) if row["ious"] else None,
            "ms_per_call_median": round(float(np.median(row["ms"])), 1),
        }
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--shared", default=os.environ.get("DAGS_SHARED", str(ROOT.parent / "shared"))
    )
    parser.add_argument("--preset", default="people_photo", help="any synth preset with persons")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--min-area", type=int, default=400)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--sequence", default=None, help="use this generated sequence instead")
    parser.add_argument("--keep", default=None, help="generate into this folder and keep it")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.lower().split("x"))
    models = Path(args.shared) / "models"
    segmenters = {
        "yolo-seg (yolov8n_seg_320)": YoloSegSegmenter(
            models / "yolov8n_seg_320.onnx", providers="cpu", threads=args.threads
        ),
        "detector (yolox_nano) + depth": DetectorSegmenter(
            models / "yolox_nano.onnx", providers="cpu", threads=args.threads
        ),
    }
    with tempfile.TemporaryDirectory() as tmp:
        if args.sequence:
            path = Path(args.sequence)
        else:
            from dags_slam.synth import generate

            path = Path(args.keep) if args.keep else Path(tmp) / args.preset
            generate(
                args.preset,
                path,
                frames=args.frames,
                size=(width, height),
                seed=args.seed,
                people_dir=Path(args.shared) / "data" / "images" / "people",
            )
        sequence = open_sequence(path)
        summary = evaluate(sequence, segmenters, args.min_area)
    print(
        f"{args.sequence or args.preset}: {len(sequence)} frames "
        f"{sequence.intrinsics.width}x{sequence.intrinsics.height}, "
        f"persons >= {args.min_area} px, match at mask IoU >= 0.5 (detection: box IoU >= 0.5)"
    )
    for name, row in summary.items():
        print(f"{name:32s} " + " ".join(f"{k}={v}" for k, v in row.items()))
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
