"""Static-map quality on a dynamic sequence with ground-truth poses (`dags-slam map`): the
full method (w = 1 − M), MP weighting off (w ≡ 1) and the hard-mask comparator, under clean
`--gt-masks` and under the Severe corruption, scored against the actor-free `static/` frames.

    python benches/mapping_dynamic.py SEQ --out DIR [--frames N] [--iterations K]

Each cell is one `dags-slam map` run into DIR/<prior>_<weighting>/ (metrics.json, map.ply,
renders under frames/); prints a markdown table of static PSNR / SSIM / depth L1 and the
static Gaussians kept.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CELLS = [
    ("clean", ["--gt-masks"], "mp"),
    ("clean", ["--gt-masks"], "none"),
    ("clean", ["--gt-masks"], "hard_mask"),
    ("severe", ["--gt-masks", "--prior-corruption", "severe"], "mp"),
    ("severe", ["--gt-masks", "--prior-corruption", "severe"], "none"),
    ("severe", ["--gt-masks", "--prior-corruption", "severe"], "hard_mask"),
]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--iterations", type=int, default=None)
    args = parser.parse_args()
    rows = []
    for prior, flags, weighting in CELLS:
        out = args.out / f"{prior}_{weighting}"
        cmd = [sys.executable, "-m", "dags_slam", "map", str(args.sequence), "--poses",
               str(args.sequence / "groundtruth.txt"), "--out", str(out), "--weighting",
               weighting, *flags]
        if args.frames:
            cmd += ["--frames", str(args.frames)]
        if args.iterations is not None:
            cmd += ["--iterations", str(args.iterations)]
        start = time.perf_counter()
        subprocess.run(cmd, check=True, env={"PYTHONPATH": str(ROOT / "python"),
                                              **__import__("os").environ})
        m = json.loads((out / "metrics.json").read_text())
        rows.append((prior, weighting, m, time.perf_counter() - start))
        print(f"{prior} {weighting}: static PSNR {m['static_psnr']:.2f}", flush=True)
    print("| prior | weighting | static PSNR dB | behind the actors dB | static SSIM "
          "| static depth L1 cm | PSNR vs input | static / all Gaussians | wall s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for prior, weighting, m, wall in rows:
        print(f"| {prior} | {weighting} | {m['static_psnr']:.2f} | "
              f"{m.get('occluded_static_psnr', float('nan')):.2f} | {m['static_ssim']:.3f} | "
              f"{m.get('static_depth_l1_cm', float('nan')):.2f} | {m['psnr']:.2f} | "
              f"{m['static_gaussians']} / {m['gaussians']} | {wall:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
