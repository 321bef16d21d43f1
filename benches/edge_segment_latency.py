"""Latency of one segmentation call, tract (``dags-slam-edge segment``) against onnxruntime.

Per model (``yolov8n_seg_320.onnx``, ``yolox_nano.onnx``) on ``shared/data/images/bus.jpg``
(810x1080): the binary's ``--repeat N`` times each ``ModelSegmenter::segment`` call (letterbox,
inference, decoding, masks at frame resolution; model loading excluded; tract runs on one
thread), and the Python backends on onnxruntime's CPU provider with 1 and 2 intra-op threads
time ``Segmenter.segment`` the same way, plus ``session.run`` alone. The first calls of each
are warm-up and not counted; the configurations take turns over a few rounds. Prints a
markdown table (median and p90, ms).

    cargo build --release -p dags-cli --bin dags-slam-edge
    PYTHONPATH=python python benches/edge_segment_latency.py [--calls 20] [--rounds 3] \
        [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from dags_slam.semantics import onnx_runtime as rt  # noqa: E402
from dags_slam.semantics.detector import DetectorSegmenter  # noqa: E402
from dags_slam.semantics.yolo_seg import YoloSegSegmenter  # noqa: E402

MODELS = {"yolov8n_seg_320.onnx": YoloSegSegmenter, "yolox_nano.onnx": DetectorSegmenter}
WARMUP = 3


def summary(ms: list[float]) -> dict:
    ms = sorted(ms)
    return {
        "median_ms": round(statistics.median(ms), 2),
        "p90_ms": round(ms[(9 * len(ms)) // 10], 2),
        "calls": len(ms),
    }


def timed(fn, calls: int) -> list[float]:
    for _ in range(WARMUP):
        fn()
    wall = []
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        wall.append((time.perf_counter() - start) * 1000.0)
    return wall


def edge_binary(given: str | None) -> Path:
    if given:
        return Path(given)
    env = os.environ.get("DAGS_EDGE_BIN")
    if env:
        return Path(env)
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "release" / "dags-slam-edge"


def tract_latency(binary: Path, model: Path, image: Path, calls: int) -> list[float]:
    with tempfile.TemporaryDirectory() as out:
        done = subprocess.run(
            [str(binary), "segment", str(image), "--seg-model", str(model),
             "--repeat", str(calls + WARMUP), "--out", out],
            capture_output=True, text=True, check=False,
        )
        if done.returncode != 0:
            raise SystemExit(f"dags-slam-edge segment failed: {done.stderr}")
        doc = json.loads((Path(out) / f"{image.stem}.json").read_text())
    return doc["latency_ms"][WARMUP:]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--shared", default=os.environ.get("DAGS_SHARED", str(ROOT.parent / "shared"))
    )
    parser.add_argument("--calls", type=int, default=20, help="timed calls per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--image", default="bus.jpg", help="photo under shared/data/images")
    parser.add_argument("--bin", default=None, help="dags-slam-edge (default: release build)")
    parser.add_argument("--json", default=None, help="also write the numbers here")
    args = parser.parse_args()
    shared = Path(args.shared)
    binary = edge_binary(args.bin)
    if not binary.is_file():
        raise SystemExit(f"{binary} is not built: cargo build --release -p dags-cli "
                         "--bin dags-slam-edge")
    image = shared / "data" / "images" / args.image
    rgb = np.ascontiguousarray(cv2.imread(str(image))[:, :, ::-1])
    # Every configuration once per round, rounds interleaved (a shared machine's load drifts).
    configs = []
    for name, backend in MODELS.items():
        model = shared / "models" / name
        configs.append({"model": name, "runtime": "tract", "threads": 1, "path": model})
        for threads in (1, 2):
            seg = backend(model, providers="cpu", threads=threads)
            scale01 = backend is YoloSegSegmenter
            letterboxed, _ = rt.letterbox(rgb if scale01 else rgb[:, :, ::-1], seg.input.height,
                                          seg.input.width, centred=scale01,
                                          area_downscale=scale01)
            tensor = rt.to_tensor(letterboxed, seg.input, scale01=scale01)
            names = [o.name for o in seg.session.get_outputs()]
            configs.append({"model": name, "runtime": "onnxruntime", "threads": threads,
                            "seg": seg, "tensor": tensor, "names": names})
    calls, inference = {}, {}
    for _ in range(args.rounds):
        for k, c in enumerate(configs):
            if c["runtime"] == "tract":
                calls.setdefault(k, []).extend(
                    tract_latency(binary, c["path"], image, args.calls))
                continue
            seg = c["seg"]
            calls.setdefault(k, []).extend(timed(lambda seg=seg: seg.segment(rgb), args.calls))
            inference.setdefault(k, []).extend(timed(
                lambda seg=seg, t=c["tensor"], n=c["names"]: seg.session.run(
                    n, {seg.input.name: t}), args.calls))
    rows = [{"model": c["model"], "runtime": c["runtime"], "threads": c["threads"],
             "call": summary(calls[k]),
             "inference_only": summary(inference[k]) if k in inference else None}
            for k, c in enumerate(configs)]
    print(f"{args.image} ({rgb.shape[1]}x{rgb.shape[0]}), {args.rounds} rounds of {args.calls} "
          f"calls after {WARMUP} warm-up, {os.cpu_count()} CPUs\n")
    print("| model | runtime | threads | segment call median (p90) ms | inference only median ms |")
    print("|---|---|---|---|---|")
    for r in rows:
        inference = "" if r["inference_only"] is None else f"{r['inference_only']['median_ms']}"
        print(f"| {r['model']} | {r['runtime']} | {r['threads']} | {r['call']['median_ms']} "
              f"({r['call']['p90_ms']}) | {inference} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
