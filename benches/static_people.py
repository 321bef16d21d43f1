"""Detected static people (paper §C): how much of the person posters ends static, with the
epipolar static recovery and without it (w/o epi-verify), while the walkers stay dynamic.

    python benches/static_people.py SEQ [--seg-model M.onnx] --out DIR [--frames N]
                                    [--cells recovery,wo_recovery] [--deterministic]

SEQ is a ``people_posters`` sequence (``dags-slam synth --preset people_posters``): person
photos hung on the front wall (static; a COCO model detects them as persons) and two walkers,
one pacing sideways along the epipolar lines. Each cell runs the full system (the run profile,
concurrent unless ``--deterministic``) with the real model and copies the Gaussian map after
every keyframe's MP update and mapping. Over the last third of keyframes it reports

* ``poster_static_pct``: of the Gaussians on the posters (means within 3 cm of a poster's
  plane, inside its rectangle, on an opaque texel of its photo; after the ATE alignment into
  the scene), the share with M <= tau, averaged over keyframes;
* ``dynamic_kept_pct``: of the Gaussians on the keyframe's ``dynamic/`` pixels (mean projects
  onto a moving pixel within 5 cm of ``depth_clean`` there), the share with M > tau, pooled.

One JSON line per cell and a markdown table in DIR/static_people.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

PLANE_TOLERANCE_M = 0.03
DEPTH_TOLERANCE_M = 0.05


def posters(seq_dir: Path, people_dir: Path) -> list[dict]:
    """The person posters of synth.json with their photo's opacity (alpha >= 0.5)."""
    meta = json.loads((seq_dir / "synth.json").read_text())
    out = []
    for item in meta["layout"]["furniture"]:
        if not item["name"].startswith("person_poster:"):
            continue
        photo = item["name"].split(":", 1)[1]
        rgba = cv2.imread(str(people_dir / photo), cv2.IMREAD_UNCHANGED)
        if rgba is None or rgba.ndim != 3 or rgba.shape[2] != 4:
            raise SystemExit(f"{people_dir / photo}: not an RGBA PNG")
        out.append(dict(centre=np.array(item["centre"]), right=np.array(item["right"]),
                        up=np.array(item["up"]), size=np.array(item["size"]),
                        opaque=rgba[..., 3] >= 128))
    if not out:
        raise SystemExit(f"{seq_dir}: synth.json lists no person_poster (not people_posters?)")
    return out


def on_poster(points_scene: np.ndarray, poster: dict) -> np.ndarray:
    rel = points_scene - poster["centre"]
    normal = np.cross(poster["right"], poster["up"])
    a = rel @ poster["right"] / poster["size"][0] + 0.5
    b = 0.5 - rel @ poster["up"] / poster["size"][1]
    inside = (np.abs(rel @ normal) < PLANE_TOLERANCE_M) & (a >= 0) & (a < 1) & (b >= 0) & (b < 1)
    h, w = poster["opaque"].shape
    row = np.clip((b * h).astype(np.int64), 0, h - 1)
    col = np.clip((a * w).astype(np.int64), 0, w - 1)
    return inside & poster["opaque"][row, col]


def run_cell(seq, seq_dir: Path, args, recovery: bool) -> dict:
    from dags_slam.run_outputs import run_metrics
    from dags_slam.semantics.factory import make_segmenter
    from dags_slam.system import SlamConfig, System

    config = SlamConfig.from_yaml(None)
    for item in args.set:
        key, _, value = item.partition("=")
        config.set(key, yaml.safe_load(value))
    config.set("map.recovery.enabled", recovery)
    if args.deterministic:
        config.set("system.mode", "deterministic")
    segmenter = make_segmenter(seg_model=args.seg_model, gt_masks=args.seg_model is None,
                               sequence_dir=seq_dir, frames=seq)
    system = System(config, segmenter=segmenter)
    snapshots: list[tuple[int, np.ndarray, np.ndarray]] = []
    segmented: list[bool] = []

    def progress(index, events):
        for e in events:
            if e["event"] == "mapped":
                g = system.gaussian_map()
                snapshots.append((int(e["index"]), np.array(g.means), np.array(g.motion_prob)))
                segmented.append(e.get("segmentation_ms") is not None)

    start = time.perf_counter()
    run = system.run(seq, limit=args.frames, progress=progress)
    wall = time.perf_counter() - start
    metrics = run_metrics(run, seq, str(config.system.get("mode")), None)
    ate = metrics.get("_ate_result")
    if ate is None:
        raise SystemExit(f"{seq_dir}: no ground truth to align the map with")
    scene_from_map = ate.gt_from_est  # groundtruth.txt is in the scene frame (synth.json)
    tau = float(run.tracker.tau)
    poses = {f.index: f.world_from_camera for f in run.tracked_frames}
    people_dir = Path(args.people_dir)
    boards = posters(seq_dir, people_dir)
    intr = seq.intrinsics
    first_scored = len(snapshots) - max(1, len(snapshots) // 3)
    last = snapshots[first_scored:]
    poster_shares, poster_counts = [], []
    dyn_total = dyn_kept = 0
    per_keyframe = []
    for k, (index, means, m) in enumerate(last):
        row = {"frame": index, "segmented": segmented[first_scored + k]}
        per_keyframe.append(row)
        scene = means.astype(np.float64) @ scene_from_map[:3, :3].T + scene_from_map[:3, 3]
        hit = np.zeros(len(means), bool)
        for board in boards:
            hit |= on_poster(scene, board)
        if hit.any():
            poster_shares.append(float(np.mean(m[hit] <= tau)))
            poster_counts.append(int(hit.sum()))
            row["poster_static"] = poster_shares[-1]
        frame = seq[index]
        moving, depth = frame.dynamic_mask, frame.depth_clean
        if moving is None or depth is None or index not in poses:
            continue
        camera_from_world = np.linalg.inv(poses[index])
        pc = means.astype(np.float64) @ camera_from_world[:3, :3].T + camera_from_world[:3, 3]
        z = pc[:, 2]
        front = z > 0.1
        u = np.round(intr.fx * pc[:, 0] / np.where(front, z, 1) + intr.cx).astype(np.int64)
        v = np.round(intr.fy * pc[:, 1] / np.where(front, z, 1) + intr.cy).astype(np.int64)
        inside = front & (u >= 0) & (u < moving.shape[1]) & (v >= 0) & (v < moving.shape[0])
        idx = np.nonzero(inside)[0]
        on_mover = moving[v[idx], u[idx]] & (np.abs(depth[v[idx], u[idx]] - z[idx])
                                             < DEPTH_TOLERANCE_M)
        sel = idx[on_mover]
        dyn_total += len(sel)
        dyn_kept += int(np.sum(m[sel] > tau))
        row["dynamic"] = len(sel)
        row["dynamic_kept"] = float(np.mean(m[sel] > tau)) if len(sel) else None
    return {
        "cell": "recovery" if recovery else "wo_recovery",
        "frames": len(run.frames),
        "keyframes": len(snapshots),
        "keyframes_scored": len(last),
        "poster_static_pct": 100 * float(np.mean(poster_shares)) if poster_shares else None,
        "poster_gaussians_mean": float(np.mean(poster_counts)) if poster_counts else 0,
        "dynamic_kept_pct": 100 * dyn_kept / dyn_total if dyn_total else None,
        "dynamic_gaussians_pooled": dyn_total,
        "ate_rmse_cm": metrics.get("ate_rmse_cm"),
        "fps": len(run.frames) / wall,
        "segmentation_calls": metrics.get("segmentation_calls"),
        "per_keyframe": per_keyframe,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--seg-model", type=Path, default=None,
                        help="the detector (YOLOv8n-seg); without it the generator's masks, "
                        "which do not mark the posters (a control)")
    parser.add_argument("--people-dir", type=Path, default=None,
                        help="the photos the sequence was made from (default: the generator's)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--cells", default="recovery,wo_recovery")
    parser.add_argument("--deterministic", action="store_true")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="a config override (repeatable), e.g. map.recovery.keyframes=4")
    args = parser.parse_args()
    from dags_slam.datasets import open_sequence
    from dags_slam.synth.generator import default_people_dir

    if args.people_dir is None:
        args.people_dir = default_people_dir()
        if args.people_dir is None:
            raise SystemExit("--people-dir: the person photos were not found")
    seq = open_sequence(args.sequence)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for cell in args.cells.split(","):
        if cell not in ("recovery", "wo_recovery"):
            raise SystemExit(f"--cells: unknown cell {cell!r} (recovery, wo_recovery)")
        row = run_cell(seq, args.sequence, args, cell == "recovery")
        print(json.dumps({k: v for k, v in row.items() if k != "per_keyframe"}), flush=True)
        rows.append(row)
    shown = ["cell", "poster_static_pct", "dynamic_kept_pct", "poster_gaussians_mean",
             "dynamic_gaussians_pooled", "keyframes", "ate_rmse_cm", "fps", "segmentation_calls"]
    lines = ["| " + " | ".join(shown) + " |", "|" + "---|" * len(shown)]
    for r in rows:
        lines.append("| " + " | ".join(f"{r[k]:.3g}" if isinstance(r.get(k), float)
                                       else str(r.get(k, "")) for k in shown) + " |")
    (args.out / "static_people.md").write_text("\n".join(lines) + "\n")
    (args.out / "static_people.json").write_text(json.dumps(rows, indent=1) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
