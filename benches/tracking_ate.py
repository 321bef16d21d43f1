"""Tracking-only ATE on `dags-slam synth` presets (issue: Tracking front-end, "Must show").

Runs the Rust tracker (through the binding) on:
  * ``static``      (no actors, walking_xyz trajectory), no prior        target ATE <= 1.0 cm
  * ``walking_xyz`` with ``--gt-masks`` and with no prior                target <= 1.5 cm, >= 2x
  * ``walking_rpy`` with ``--gt-masks``                                  target: no track loss
ATE by the TUM protocol (``dags_slam.eval.ate``: 0.02 s association, SE(3) alignment, RMSE).

    PYTHONPATH=python python benches/tracking_ate.py [--frames 300] [--data /tmp/tracking_ate]

Sequences are generated into ``--data`` when missing (about 0.6 s per frame) and reused.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from dags_slam.datasets import open_sequence
from dags_slam.eval import ate
from dags_slam.semantics.factory import make_segmenter
from dags_slam.synth import generate
from dags_slam.tracking import load_config, prior_from_segmenter, track_sequence

RUNS = [
    ("static", False),
    ("walking_xyz", True),
    ("walking_xyz", False),
    ("walking_rpy", True),
    ("walking_rpy", False),
]


def sequence_dir(data: Path, preset: str, frames: int, seed: int) -> Path:
    out = data / f"{preset}_{frames}_s{seed}"
    if not (out / "groundtruth.txt").is_file():
        t0 = time.perf_counter()
        generate(preset, out, frames=frames, seed=seed)
        print(f"generated {out} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return out


def run_one(root: Path, gt_masks: bool, settings) -> dict:
    seq = open_sequence(root)
    segmenter = make_segmenter(gt_masks=True, sequence_dir=root) if gt_masks else None
    prior = prior_from_segmenter(segmenter, settings) if segmenter is not None else None
    run = track_sequence(seq, prior=prior, settings=settings)
    gt_t, gt_T = seq.groundtruth
    result = ate(gt_t, gt_T, run.timestamps, run.world_from_camera)
    states = run.states
    timing = run.timing_ms()
    return {
        "ate_rmse_cm": 100 * result.rmse,
        "ate_std_cm": 100 * result.std,
        "ate_max_cm": 100 * result.max,
        "frames": len(states),
        "lost": states.count("lost"),
        "recovered": states.count("recovered"),
        "relocalised": states.count("relocalised"),
        "keyframes": int(sum(s["is_keyframe"] for s in run.stats)),
        "mean_inliers": float(np.mean([s["n_inliers"] for s in run.stats[1:]])),
        "mean_rejected_dynamic": float(np.mean([s["n_rejected_dynamic"] for s in run.stats[1:]])),
        "mean_R_t": float(np.mean([s["inconsistency"] for s in run.stats[1:]])),
        **{k: round(v, 2) for k, v in timing.items()},
        "wall_s": round(run.wall_s, 1),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", type=Path, default=Path("/tmp/tracking_ate"))
    parser.add_argument("--config", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument("--only", default=None, help="comma-separated presets to run")
    args = parser.parse_args()
    settings = load_config(args.config)
    only = set(args.only.split(",")) if args.only else None
    results = {}
    for preset, gt_masks in RUNS:
        if only and preset not in only:
            continue
        root = sequence_dir(args.data, preset, args.frames, args.seed)
        key = f"{preset} {'--gt-masks' if gt_masks else 'no prior'}"
        results[key] = run_one(root, gt_masks, settings)
        r = results[key]
        print(
            f"{key:28s} ATE {r['ate_rmse_cm']:6.2f} cm (std {r['ate_std_cm']:.2f}, max "
            f"{r['ate_max_cm']:.2f})  lost {r['lost']:3d}  recovered {r['recovered']:3d}  "
            f"KF {r['keyframes']:3d}  inliers {r['mean_inliers']:5.0f}  R_t {r['mean_R_t']:.2f}  "
            f"{r['total_ms']:.1f} ms/frame (feat {r['features_ms']:.1f}, match "
            f"{r['matching_ms']:.1f}, pose {r['pose_ms']:.1f})",
            flush=True,
        )
    checks = []
    if "static no prior" in results:
        checks.append(("static ATE <= 1.0 cm", results["static no prior"]["ate_rmse_cm"] <= 1.0))
    if "walking_xyz --gt-masks" in results and "walking_xyz no prior" in results:
        with_prior = results["walking_xyz --gt-masks"]["ate_rmse_cm"]
        without = results["walking_xyz no prior"]["ate_rmse_cm"]
        checks.append(("walking_xyz --gt-masks ATE <= 1.5 cm", with_prior <= 1.5))
        checks.append(("walking_xyz no prior >= 2x --gt-masks", without >= 2 * with_prior))
    if "walking_rpy --gt-masks" in results:
        checks.append(("walking_rpy no track loss", results["walking_rpy --gt-masks"]["lost"] == 0))
    for name, ok in checks:
        print(f"{'PASS' if ok else 'MISS'}  {name}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
