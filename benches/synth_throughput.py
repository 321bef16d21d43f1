"""Throughput of `dags-slam synth`: a 300-frame 640x480 walking_xyz sequence (issue 3).

    PYTHONPATH=python python benches/synth_throughput.py [--frames 300] [--size 640x480]
        [--preset walking_xyz] [--out DIR] [--keep]

Prints wall time, frames per second and the generator's own breakdown (render + sensor model,
static cloud), plus the output size. Without --out the sequence goes to a temporary folder that
is deleted afterwards (unless --keep).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

from dags_slam.synth import generate  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="walking_xyz")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--keep", action="store_true")
    args = parser.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    out = args.out or Path(tempfile.mkdtemp(prefix="synth-bench-")) / args.preset
    t0 = time.perf_counter()
    cpu0 = os.times()
    generate(args.preset, out, frames=args.frames, size=(w, h), seed=args.seed)
    wall = time.perf_counter() - t0
    cpu1 = os.times()
    cpu = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    meta = json.loads((out / "synth.json").read_text())
    size_mb = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6
    result = {
        "preset": args.preset,
        "frames": args.frames,
        "size": args.size,
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "fps": round(args.frames / wall, 2),
        "render_and_sensor_s": meta["stats"]["render_s"],
        "static_cloud_s": meta["stats"]["static_cloud_s"],
        "output_mb": round(size_mb, 1),
        "cpus": os.cpu_count(),
        "loadavg_1min": round(os.getloadavg()[0], 2),
    }
    print(json.dumps(result))
    if args.out is None and not args.keep:
        shutil.rmtree(out.parent)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
