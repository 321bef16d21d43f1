"""PNG decoding per frame: the engine's decoder (`_core.read_png`, the `png` crate, what
`dags_slam.datasets` reads PNG files with) against OpenCV's `cv2.imread` (libpng + zlib), on
a sequence folder's colour and depth images. Files are read once before timing (page cache).

    PYTHONPATH=python python benches/image_decode.py SEQ [--frames 60]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from dags_slam import _core  # noqa: E402


def per_image_ms(paths, read) -> float:
    times = []
    for p in paths:
        t = time.perf_counter()
        read(p)
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seq", type=Path, help="TUM-layout folder with rgb/ and depth/")
    parser.add_argument("--frames", type=int, default=60)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    print("| images | files | KiB each | cv2.imread ms | _core.read_png ms | speed-up |")
    print("|---|---|---|---|---|---|")
    for sub in ("rgb", "depth"):
        paths = sorted((args.seq / sub).glob("*.png"))[: args.frames]
        if not paths:
            sys.exit(f"{args.seq / sub}: no PNG files")
        size = statistics.mean(p.stat().st_size for p in paths) / 1024
        for p in paths:
            p.read_bytes()
        ocv = per_image_ms(paths, lambda p: cv2.imread(str(p), cv2.IMREAD_UNCHANGED))
        ours = per_image_ms(paths, _core.read_png)
        print(f"| {args.seq.name}/{sub} | {len(paths)} | {size:.0f} | {ocv:.2f} | {ours:.2f} "
              f"| {ocv / ours:.2f}x |")


if __name__ == "__main__":
    main()
