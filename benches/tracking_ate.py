"""Tracking-only ATE on `dags-slam synth` presets (issue: Tracking front-end, "Must show").

Runs the Rust tracker (through the binding) on:
  * ``static``      (no actors, walking_xyz trajectory), no prior        target ATE <= 1.0 cm
  * ``walking_xyz`` with ``--gt-masks`` and with no prior                target <= 1.5 cm, >= 2x
  * ``walking_rpy`` with ``--gt-masks``                                  target: no track loss
ATE by the TUM protocol (``dags_slam.eval.ate``: 0.02 s association, SE(3) alignment, RMSE) over
the tracked frames; every row states the share of frames tracked, and each ATE target also
requires 0 lost frames (a lost frame is never scored, so the ATE alone could hide it).
Also, per frame, the share of the tracker's ORB keypoints, of its correspondences and of its pose
inliers that lie on dynamic pixels (``dynamic/<stem>.png``); mean and max are reported.

    PYTHONPATH=python python benches/tracking_ate.py [--frames 300] [--data /tmp/tracking_ate]
        [--seeds 0 1 2] [--only walking_xyz] [--json results.json] [--trajectories DIR]

``--trajectories DIR`` writes each run's TUM trajectory (and ``frames.tsv``) there, so that two
builds can be compared byte for byte (``cmp``), as the map-model change was against the tracker
before it.

Sequences are generated into ``--data`` when missing (about 0.6 s per frame) and reused.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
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


def dynamic_shares(root: Path, seq, stats: list[dict]) -> dict:
    """Per-frame share of keypoints / correspondences / inliers on dynamic pixels."""
    rows = {"keypoints": [], "correspondences": [], "inliers": []}
    for s in stats[1:]:
        index = s["frame_index"]
        dyn = cv2.imread(str(root / "dynamic" / f"{seq[index].stem}.png"), cv2.IMREAD_UNCHANGED)
        if dyn is None:
            return {}

        def share(uv, select=None, dyn=dyn):
            uv = np.asarray(uv, float).reshape(-1, 2)
            if select is not None:
                uv = uv[np.asarray(select, bool)]
            if not len(uv):
                return 0.0
            u = np.clip(np.round(uv[:, 0]).astype(int), 0, dyn.shape[1] - 1)
            v = np.clip(np.round(uv[:, 1]).astype(int), 0, dyn.shape[0] - 1)
            return float(np.mean(dyn[v, u] > 0))

        rows["keypoints"].append(share(s["keypoints"]))
        rows["correspondences"].append(share(s["correspondence_uv"]))
        rows["inliers"].append(share(s["correspondence_uv"], s["correspondence_inlier"]))
    out = {}
    for key, values in rows.items():
        out[f"dyn_{key}_mean_pct"] = round(100 * float(np.mean(values)), 2) if values else 0.0
        out[f"dyn_{key}_max_pct"] = round(100 * float(np.max(values)), 2) if values else 0.0
    return out


def run_one(root: Path, gt_masks: bool, settings, trajectory: Path | None = None) -> dict:
    seq = open_sequence(root)
    segmenter = make_segmenter(gt_masks=True, sequence_dir=root) if gt_masks else None
    prior = prior_from_segmenter(segmenter, settings) if segmenter is not None else None
    run = track_sequence(seq, prior=prior, settings=settings)
    if trajectory is not None:
        run.write(trajectory)
    gt_t, gt_T = seq.groundtruth
    result = ate(gt_t, gt_T, run.timestamps, run.world_from_camera)
    states = run.states
    timing = run.timing_ms()
    return {
        "ate_rmse_cm": 100 * result.rmse,
        "ate_std_cm": 100 * result.std,
        "ate_max_cm": 100 * result.max,
        "frames": len(run.frames),
        "tracked": len(run.tracked),
        "tracked_pct": round(100 * run.tracked_share, 1),
        "lost": states.count("lost"),
        "recovered": states.count("recovered"),
        "relocalised": states.count("relocalised"),
        "keyframes": int(sum(s["is_keyframe"] for s in run.stats)),
        "mean_inliers": float(np.mean([s["n_inliers"] for s in run.stats[1:]])),
        "mean_rejected_dynamic": float(np.mean([s["n_rejected_dynamic"] for s in run.stats[1:]])),
        "mean_R_t": float(np.mean([s["inconsistency"] for s in run.stats[1:]])),
        **{k: round(v, 2) for k, v in timing.items()},
        "wall_s": round(run.wall_s, 1),
        **dynamic_shares(root, seq, run.stats),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--data", type=Path, default=Path("/tmp/tracking_ate"))
    parser.add_argument("--config", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument("--only", default=None, help="comma-separated presets to run")
    parser.add_argument("--trajectories", type=Path, default=None,
                        help="write each run's TUM trajectory into this folder")
    args = parser.parse_args()
    settings = load_config(args.config)
    only = set(args.only.split(",")) if args.only else None
    results = {}
    for seed in args.seeds:
        for preset, gt_masks in RUNS:
            if only and preset not in only:
                continue
            root = sequence_dir(args.data, preset, args.frames, seed)
            key = f"{preset} {'--gt-masks' if gt_masks else 'no prior'} seed {seed}"
            trajectory = None
            if args.trajectories is not None:
                args.trajectories.mkdir(parents=True, exist_ok=True)
                trajectory = args.trajectories / (
                    f"{preset}_s{seed}_{'gt_masks' if gt_masks else 'no_prior'}.txt")
            results[key] = r = run_one(root, gt_masks, settings, trajectory)
            shares = ""
            if "dyn_keypoints_mean_pct" in r:
                shares = "  on dynamic px (mean/max %):" + "".join(
                    f" {name} {r[f'dyn_{key_}_mean_pct']:.1f}/{r[f'dyn_{key_}_max_pct']:.1f}"
                    for name, key_ in (("keypoints", "keypoints"),
                                       ("corrs", "correspondences"), ("inliers", "inliers"))
                )
            print(
                f"{key:35s} ATE {r['ate_rmse_cm']:6.2f} cm (std {r['ate_std_cm']:.2f}, max "
                f"{r['ate_max_cm']:.2f})  tracked {r['tracked']}/{r['frames']} "
                f"({r['tracked_pct']:.1f} %)  lost {r['lost']:3d}  recovered {r['recovered']:3d}  "
                f"KF {r['keyframes']:3d}  inliers {r['mean_inliers']:5.0f}  R_t "
                f"{r['mean_R_t']:.2f}  {r['total_ms']:.1f} ms/frame (feat "
                f"{r['features_ms']:.1f}, match {r['matching_ms']:.1f}, pose "
                f"{r['pose_ms']:.1f}){shares}",
                flush=True,
            )
        checks = []

        def get(key, seed=seed):
            return results.get(f"{key} seed {seed}")

        if get("static no prior"):
            static = get("static no prior")
            checks.append(("static ATE <= 1.0 cm, 0 lost",
                           static["ate_rmse_cm"] <= 1.0 and static["lost"] == 0))
        if get("walking_xyz --gt-masks") and get("walking_xyz no prior"):
            with_prior = get("walking_xyz --gt-masks")["ate_rmse_cm"]
            without = get("walking_xyz no prior")["ate_rmse_cm"]
            checks.append(("walking_xyz --gt-masks ATE <= 1.5 cm, 0 lost",
                           with_prior <= 1.5 and get("walking_xyz --gt-masks")["lost"] == 0))
            checks.append((f"walking_xyz no prior >= 2x --gt-masks (ratio "
                           f"{without / max(with_prior, 1e-9):.2f})", without >= 2 * with_prior))
        if get("walking_rpy --gt-masks"):
            checks.append(("walking_rpy no track loss", get("walking_rpy --gt-masks")["lost"] == 0))
        for name, ok in checks:
            print(f"seed {seed}: {'PASS' if ok else 'MISS'}  {name}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
