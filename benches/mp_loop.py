"""The MP loop closed on `walking_xyz` (issue: map model, "Must show"): the tracker's keyframe
packets drive the MP engine, Gaussians are seeded from keyframe depth (no mapping back-end yet)
and feature MP flows back to tracking from M (``map.feature_mp: map``).

For every keyframe of every run, each Gaussian *on a surface the keyframe sees* — its mean
projects inside the image, in front of the camera, within 5 cm + 2 % of the sensor depth at its
pixel — is scored against the sequence's ``dynamic/<stem>.png``: on a dynamic pixel it should be
labelled dynamic (M > the keyframe's τ), on a static one not. Gaussians left floating where a
mover was (no back-end removes them yet) fail the depth test and are not scored. Shares are
pooled over all keyframes of a run:

  * dyn_labelled_pct:    Gaussians on dynamic pixels labelled dynamic      (target >= 80 %)
  * static_labelled_pct: Gaussians on the room labelled dynamic            (target <=  5 %)

Runs: no prior, and ``--gt-masks`` with the Severe corruption preset; ATE (TUM protocol over the
tracked frames) of the same run beside today's prior-only tracker (``feature_mp: prior``).

    PYTHONPATH=python python benches/mp_loop.py [--data /work/ate_data] [--seeds 0 1 2 3 4]
        [--frames 300] [--json out.json]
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
from dags_slam.semantics.corruption import preset
from dags_slam.semantics.factory import make_segmenter
from dags_slam.tracking import TrackingRun, load_config, prior_from_segmenter, track_sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tracking_ate import sequence_dir  # noqa: E402


class LabelScore:
    """Pools per-keyframe label counts (see the module header)."""

    def __init__(self, root: Path, seq, intrinsics) -> None:
        self.root, self.seq, self.k = root, seq, intrinsics
        self.dyn = self.dyn_hit = self.static = self.static_hit = 0
        self.tracker = None

    def __call__(self, index: int, result: dict) -> None:
        if "mp" not in result or self.tracker is None:
            return
        g = self.tracker.gaussian_map()
        if not len(g):
            return
        frame = self.seq[index]
        mask = cv2.imread(str(self.root / "dynamic" / f"{frame.stem}.png"), cv2.IMREAD_UNCHANGED)
        depth = np.asarray(frame.depth, np.float64)
        cw = np.asarray(result["camera_from_world"])
        pc = g.means.astype(np.float64) @ cw[:3, :3].T + cw[:3, 3]
        z = pc[:, 2]
        ok = z > 0.05
        u = np.full(len(z), -1)
        v = np.full(len(z), -1)
        u[ok] = np.round(self.k.fx * pc[ok, 0] / z[ok] + self.k.cx).astype(int)
        v[ok] = np.round(self.k.fy * pc[ok, 1] / z[ok] + self.k.cy).astype(int)
        h, w = depth.shape
        ok &= (u >= 0) & (v >= 0) & (u < w) & (v < h)
        d = np.zeros(len(z))
        d[ok] = depth[v[ok], u[ok]]
        ok &= (d > 0) & (np.abs(z - d) < 0.05 + 0.02 * d)
        on_dyn = np.zeros(len(z), bool)
        on_dyn[ok] = mask[v[ok], u[ok]] > 0
        labelled = g.motion_prob > result["mp"]["tau"]
        self.dyn += int(np.sum(ok & on_dyn))
        self.dyn_hit += int(np.sum(ok & on_dyn & labelled))
        self.static += int(np.sum(ok & ~on_dyn))
        self.static_hit += int(np.sum(ok & ~on_dyn & labelled))


def run_one(root: Path, mode: str, feature_mp: str, seed: int) -> dict:
    settings = load_config()
    settings.map.set("feature_mp", feature_mp)
    seq = open_sequence(root)
    prior = None
    if mode == "severe":
        segmenter = make_segmenter(gt_masks=True, sequence_dir=root,
                                   corruption=preset("severe", seed), frames=seq)
        prior = prior_from_segmenter(segmenter, settings)
    score = LabelScore(root, seq, seq.intrinsics)
    run = TrackingRun()

    def progress(index, result):
        score.tracker = run.tracker  # set by track_sequence before the first frame
        score(index, result)

    t0 = time.perf_counter()
    track_sequence(seq, prior=prior, settings=settings, progress=progress, run=run)
    wall = time.perf_counter() - t0
    gt_t, gt_T = seq.groundtruth
    r = ate(gt_t, gt_T, run.timestamps, run.world_from_camera)
    out = {
        "ate_cm": round(100 * r.rmse, 3),
        "tracked": len(run.tracked),
        "frames": len(run.frames),
        "keyframes": run.tracker.keyframe_count,
        "wall_s": round(wall, 1),
    }
    mps = [s["mp"] for s in run.stats if "mp" in s]
    if mps:
        out.update({
            "gaussians": len(run.tracker.gaussian_map()),
            "dyn_scored": score.dyn,
            "static_scored": score.static,
            "dyn_labelled_pct": round(100 * score.dyn_hit / max(score.dyn, 1), 1),
            "static_labelled_pct": round(100 * score.static_hit / max(score.static, 1), 2),
            "render_ms": round(float(np.mean([m["render_ms"] for m in mps])), 1),
            "mp_ms": round(float(np.mean([m["mp_ms"] for m in mps])), 1),
        })
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("/tmp/tracking_ate"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--modes", nargs="+", default=["none", "severe"])
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    results = {}
    for seed in args.seeds:
        root = sequence_dir(args.data, "walking_xyz", args.frames, seed)
        for mode in args.modes:
            for feature_mp in ("map", "prior"):
                key = f"walking_xyz s{seed} {mode} {feature_mp}"
                results[key] = r = run_one(root, mode, feature_mp, seed)
                print(f"{key:34s} {json.dumps(r)}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
