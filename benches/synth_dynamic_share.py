"""How much of a `synth` sequence the movers occupy, and how many ORB features land on them.

Per sampled frame: the share of pixels that are dynamic (``dynamic/``, moving > 1 cm/s) and that
belong to any instance, the share of ORB keypoints (OpenCV's ORB, 1200 features, 8 levels,
factor 1.2: an independent detector with the tracker's settings) on dynamic pixels, the feature
density of movers relative to the whole image (feature share / pixel share: 1 = as feature-rich
per pixel as the average of the frame) and the movers' median depth. Prints mean and max.

    PYTHONPATH=python python benches/synth_dynamic_share.py --preset walking_xyz --seeds 0 1 2
    PYTHONPATH=python python benches/synth_dynamic_share.py --data /tmp/x/walking_xyz_300_s0

The first form renders in memory (every ``--step``-th of ``--frames`` frames, nothing written);
the second reads a written sequence folder.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np


def frame_numbers(rgb: np.ndarray, dynamic: np.ndarray, instance: np.ndarray,
                  depth: np.ndarray, orb) -> dict:
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    keypoints = orb.detect(grey, None)
    uv = np.array([k.pt for k in keypoints]).reshape(-1, 2).round().astype(int)
    uv[:, 0] = uv[:, 0].clip(0, grey.shape[1] - 1)
    uv[:, 1] = uv[:, 1].clip(0, grey.shape[0] - 1)
    on_dynamic = dynamic[uv[:, 1], uv[:, 0]] if len(uv) else np.zeros(0, bool)
    mover_depth = depth[instance & (depth > 0)]
    return {
        "dynamic_px": float(dynamic.mean()),
        "instance_px": float(instance.mean()),
        "orb_on_dynamic": float(on_dynamic.mean()) if len(uv) else 0.0,
        "mover_depth_m": float(np.median(mover_depth)) if mover_depth.size else np.nan,
    }


def summarise(name: str, rows: list[dict]) -> str:
    cols = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    density = cols["orb_on_dynamic"].sum() / max(cols["dynamic_px"].sum(), 1e-12)
    depth = cols["mover_depth_m"]
    seen = np.isfinite(depth)
    return (
        f"{name}: dynamic px mean {100 * cols['dynamic_px'].mean():.1f} % max "
        f"{100 * cols['dynamic_px'].max():.1f} %; instance px mean "
        f"{100 * cols['instance_px'].mean():.1f} % max {100 * cols['instance_px'].max():.1f} %; "
        f"ORB on dynamic mean {100 * cols['orb_on_dynamic'].mean():.1f} % max "
        f"{100 * cols['orb_on_dynamic'].max():.1f} %; mover feature density {density:.2f}; "
        f"mover depth median {np.median(depth[seen]) if seen.any() else np.nan:.2f} m, 10th pct "
        f"{np.percentile(depth[seen], 10) if seen.any() else np.nan:.2f} m; frames with a mover "
        f"{100 * seen.mean():.0f} %"
    )


def from_folder(root: Path, step: int, orb) -> list[dict]:
    from dags_slam.datasets import open_sequence

    seq = open_sequence(root)
    rows = []
    for i in range(0, len(seq), step):
        frame = seq[i]
        dynamic = cv2.imread(str(root / "dynamic" / f"{frame.stem}.png"), cv2.IMREAD_UNCHANGED)
        masks = cv2.imread(str(root / "masks" / f"{frame.stem}.png"), cv2.IMREAD_UNCHANGED)
        rows.append(frame_numbers(frame.rgb, dynamic > 0, masks > 0, frame.depth, orb))
    return rows


def in_memory(preset: str, seed: int, frames: int, step: int, size, orb) -> list[dict]:
    from dags_slam.synth.generator import prepare

    seq = prepare(preset, frames=frames, size=size, seed=seed)
    rows = []
    for i in range(0, frames, step):
        s = seq.sensor(i)
        rows.append(frame_numbers(s.rgb, s.dynamic > 0, s.instance > 0, s.depth, orb))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, nargs="*", default=[])
    parser.add_argument("--preset", default="walking_xyz")
    parser.add_argument("--seeds", type=int, nargs="*", default=[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--step", type=int, default=10)
    parser.add_argument("--size", default="640x480")
    args = parser.parse_args()
    orb = cv2.ORB_create(nfeatures=1200, scaleFactor=1.2, nlevels=8)
    for root in args.data:
        print(summarise(root.name, from_folder(root, args.step, orb)), flush=True)
    if not args.data:
        size = tuple(int(v) for v in args.size.split("x"))
        for seed in args.seeds:
            rows = in_memory(args.preset, seed, args.frames, args.step, size, orb)
            print(summarise(f"{args.preset} seed {seed}", rows), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
