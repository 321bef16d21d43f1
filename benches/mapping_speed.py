"""Mapping back-end speed: ms per optimisation iteration and per keyframe (MP loop excluded)
on a sequence with known poses, for each mapping resolution and rasteriser backend.

    python benches/mapping_speed.py SEQ [--frames 40] [--downscale 1 2] [--backend cpu wgpu]
                                    [--iterations 40]

Run with RAYON_NUM_THREADS=2 for the 2-thread CPU figure; `wgpu` needs a Vulkan adapter
(lavapipe in CI). Prints one row per (backend, downscale): keyframes, Gaussians at the end,
ms/iteration (median over keyframes), ms/keyframe (median) and wall time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

from dags_slam.datasets import open_sequence  # noqa: E402
from dags_slam.mapping import known_poses, load_mapping_config, map_sequence  # noqa: E402
from dags_slam.tracking import load_config  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--iterations", type=int, default=40)
    parser.add_argument("--downscale", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--backend", nargs="+", default=["cpu"])
    args = parser.parse_args()
    seq = open_sequence(args.sequence)
    poses = known_poses(seq, args.sequence / "groundtruth.txt")
    print("| backend | downscale | keyframes | Gaussians | ms / iteration | ms / keyframe "
          "| wall s |")
    print("|---|---|---|---|---|---|---|")
    for backend in args.backend:
        for ds in args.downscale:
            settings = load_config()
            mapping = load_mapping_config()
            mapping.set("downscale", ds)
            mapping.set("iterations", args.iterations)
            mapping.set("backend", backend)
            settings.mapping = mapping
            start = time.perf_counter()
            run = map_sequence(seq, poses, settings, limit=args.frames)
            wall = time.perf_counter() - start
            reports = [r for r in run.reports if r["iterations"] > 0]
            per_it = statistics.median(r["ms_per_iteration"] for r in reports)
            per_kf = statistics.median(r["ms"] for r in reports)
            print(f"| {backend} | {ds} | {len(run.keyframe_frames)} | {reports[-1]['gaussians']} "
                  f"| {per_it:.1f} | {per_kf:.0f} | {wall:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
