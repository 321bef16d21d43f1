"""End-to-end system benchmark: `dags-slam run` on generated sequences under several prior
modes and ablations, with tracking alone beside it; one CSV row per cell, a markdown table.

    python benches/system_run.py SEQ [SEQ ...] --out DIR [--cells clean,severe,...]
                                 [--frames N] [--no-eval]

Cells (each a `dags-slam run` unless stated):
    clean           --gt-masks, concurrent (the speed figure and its accuracy)
    severe          --gt-masks --prior-corruption severe
    severe_wo_mp    the same with MP off (tracking without (1 - MP) weighting, mapping w = 1)
    deterministic   --gt-masks --deterministic
    tracking        `dags-slam track --gt-masks` (tracking alone, every frame segmented)
    offline         --gt-masks --config configs/offline.yaml
Numbers are whatever this machine gives; the README and docs/system.md quote them.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "python" / "dags_slam" / "configs"

WO_MP = """tracking:
  pose: {use_motion_prob: false}
mapping:
  loss: {weighting: none}
"""

CELLS = {
    "clean": ["--gt-masks"],
    "severe": ["--gt-masks", "--prior-corruption", "severe"],
    "severe_wo_mp": ["--gt-masks", "--prior-corruption", "severe", "--config", "{wo_mp}"],
    "deterministic": ["--gt-masks", "--deterministic"],
    "offline": ["--gt-masks", "--config", str(CONFIGS / "offline.yaml")],
}


def dags(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dags_slam", *args], capture_output=True,
                          text=True)


def run_cell(seq: Path, cell: str, out: Path, frames, no_eval: bool, wo_mp: Path) -> dict:
    row = {"sequence": seq.name, "cell": cell}
    start = time.perf_counter()
    limit = ["--frames", str(frames)] if frames else []
    if cell == "tracking":
        traj = out / "trajectory.txt"
        proc = dags("track", str(seq), "--gt-masks", "--out", str(traj), *limit)
        if proc.returncode == 0:
            ev = dags("eval", "--gt", str(seq / "groundtruth.txt"), "--est", str(traj),
                      "--out", str(out / "eval"))
            if ev.returncode == 0:
                ate = json.loads((out / "eval" / "ate.json").read_text())
                row["ate_rmse_cm"] = 100 * ate["rmse"]
    else:
        extra = [a.replace("{wo_mp}", str(wo_mp)) for a in CELLS[cell]]
        proc = dags("run", str(seq), "--out", str(out), *extra, *limit,
                    *(["--no-eval"] if no_eval else []))
        if proc.returncode in (0, 1) and (out / "metrics.json").is_file():
            m = json.loads((out / "metrics.json").read_text())
            for key in ("frames", "tracked_share", "fps", "keyframes", "segmentation_calls",
                        "max_mapping_queue", "mapping_iterations_per_keyframe", "gaussians",
                        "ate_rmse_cm", "static_psnr", "psnr", "depth_l1_cm", "flip_ratio",
                        "peak_rss_mb"):
                if key in m:
                    row[key] = m[key]
            for key, value in m.get("latency_ms", {}).items():
                row[key] = value
    row["rc"] = proc.returncode
    row["wall_s"] = time.perf_counter() - start
    if proc.returncode not in (0, 1):
        row["error"] = proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "?"
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sequences", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--cells", default="clean,severe,severe_wo_mp,deterministic,tracking")
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--no-eval", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    wo_mp = args.out / "wo_mp.yaml"
    wo_mp.write_text(WO_MP)
    rows = []
    for seq in args.sequences:
        for cell in args.cells.split(","):
            out = args.out / seq.name / cell
            out.mkdir(parents=True, exist_ok=True)
            row = run_cell(seq, cell, out, args.frames, args.no_eval, wo_mp)
            print(json.dumps(row), flush=True)
            rows.append(row)
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in ("sequence", "cell"), k))
    with open(args.out / "system_run.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    shown = ["sequence", "cell", "fps", "ate_rmse_cm", "static_psnr", "segmentation_calls",
             "keyframes", "max_mapping_queue", "mapping_iterations_per_keyframe", "wall_s"]
    lines = ["| " + " | ".join(shown) + " |", "|" + "---|" * len(shown)]
    for r in rows:
        cells = [f"{r[k]:.3g}" if isinstance(r.get(k), float) else str(r.get(k, ""))
                 for k in shown]
        lines.append("| " + " | ".join(cells) + " |")
    (args.out / "system_run.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
