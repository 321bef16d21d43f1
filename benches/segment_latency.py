"""Latency per segmentation call at 640x480 for each instance-prior backend.

Runs on the real TUM RGB-D frame (640x480 colour + depth) from ``../shared/data/tum_frame``:
YOLO-seg (``yolov8n_seg_320.onnx``), the YOLOX-Nano detector with depth-refined box masks and
without depth (plain box masks), and the mask-folder provider reading a stored mask. Each call is
``Segmenter.segment`` end to end (letterbox, inference, decoding, masks at frame resolution); the
inference alone (``session.run``) is timed too. onnxruntime runs on the CPU with ``--threads``
intra-op threads (default 2, the machine budget this project assumes).

    PYTHONPATH=python python benches/segment_latency.py [--shared ../shared] [--calls 30]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from dags_slam.datasets import Intrinsics, load_depth, load_rgb  # noqa: E402
from dags_slam.semantics import onnx_runtime as rt  # noqa: E402
from dags_slam.semantics.detector import DetectorSegmenter  # noqa: E402
from dags_slam.semantics.mask_folder import MaskFolderSegmenter, MaskFolderWriter  # noqa: E402
from dags_slam.semantics.yolo_seg import YoloSegSegmenter  # noqa: E402


def measure(fn, calls: int, warmup: int = 3) -> dict:
    """Wall-clock ms per call (median, mean, p10, p90) and process CPU ms (all threads)."""
    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(calls):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - start) * 1000.0)
        cpu.append((time.process_time() - start_cpu) * 1000.0)
    wall.sort()
    return {
        "median_ms": round(statistics.median(wall), 2),
        "mean_ms": round(statistics.fmean(wall), 2),
        "p10_ms": round(wall[len(wall) // 10], 2),
        "p90_ms": round(wall[(9 * len(wall)) // 10], 2),
        "cpu_median_ms": round(statistics.median(cpu), 2),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--shared", default=os.environ.get("DAGS_SHARED", str(ROOT.parent / "shared"))
    )
    parser.add_argument("--calls", type=int, default=30)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--providers", default="cpu", help="cpu, auto or a provider name")
    parser.add_argument("--json", default=None, help="also write the numbers here")
    args = parser.parse_args()
    shared = Path(args.shared)
    intr = Intrinsics.for_tum(3)
    rgb = load_rgb(shared / "data" / "tum_frame" / "TUM_color.png", intr)
    depth = load_depth(shared / "data" / "tum_frame" / "TUM_depth.png", intr)
    assert rgb.shape == (480, 640, 3)
    models = shared / "models"
    rows = {}

    seg = YoloSegSegmenter(
        models / "yolov8n_seg_320.onnx", providers=args.providers, threads=args.threads
    )
    image, _ = rt.letterbox(rgb, 320, 320, centred=True, area_downscale=True)
    tensor = rt.to_tensor(image, seg.input, scale01=True)
    rows["yolo-seg (yolov8n_seg_320)"] = {
        "call": measure(lambda: seg.segment(rgb, depth), args.calls),
        "inference": measure(lambda: seg.session.run(None, {seg.input.name: tensor}), args.calls),
        "instances": len(seg.segment(rgb, depth)),
    }
    det = DetectorSegmenter(
        models / "yolox_nano.onnx", providers=args.providers, threads=args.threads
    )
    image, _ = rt.letterbox(np.ascontiguousarray(rgb[:, :, ::-1]), 416, 416, centred=False)
    tensor = rt.to_tensor(image, det.input, scale01=False)
    inference = measure(lambda: det.session.run(None, {det.input.name: tensor}), args.calls)
    rows["detector (yolox_nano) + depth refinement"] = {
        "call": measure(lambda: det.segment(rgb, depth), args.calls),
        "inference": inference,
        "instances": len(det.segment(rgb, depth)),
    }
    rows["detector (yolox_nano), box masks (no depth)"] = {
        "call": measure(lambda: det.segment(rgb), args.calls),
        "inference": inference,
        "instances": len(det.segment(rgb)),
    }
    with tempfile.TemporaryDirectory() as tmp:
        with MaskFolderWriter(tmp) as writer:
            writer.add("frame", seg.segment(rgb))
        folder = MaskFolderSegmenter(tmp)
        rows["mask folder (stored yolo-seg masks)"] = {
            "call": measure(lambda: folder.segment(rgb, stem="frame"), args.calls),
            "instances": len(folder.segment(rgb, stem="frame")),
        }
    load = os.getloadavg()[0]
    print(
        f"640x480 real TUM frame, onnxruntime {args.providers} x{args.threads} threads, "
        f"{args.calls} calls, load average {load:.1f} on {os.cpu_count()} cores"
    )
    print(
        f"{'backend':48s} {'call median':>12s} {'p10-p90':>16s} {'call CPU':>9s} "
        f"{'inference':>10s} {'inst':>5s}"
    )
    for name, row in rows.items():
        inf = row.get("inference", {}).get("median_ms")
        print(
            f"{name:48s} {row['call']['median_ms']:10.1f}ms "
            f"{row['call']['p10_ms']:7.1f}-{row['call']['p90_ms']:<7.1f} "
            f"{row['call']['cpu_median_ms']:7.1f}ms "
            f"{(f'{inf:.1f}ms' if inf is not None else '-'):>10s} {row['instances']:5d}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"load_average": load, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
