"""`dags-slam track DATASET_DIR --out TRAJ.txt [--gt-masks | --masks DIR | --seg-model PATH]`:
frame-to-map RGB-D tracking alone (SPEC, Tracking) on any TUM-layout folder, with an instance
prior turned into a per-pixel MP prior; writes a TUM trajectory (world = first camera)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "track",
        help="track an RGB-D sequence (tracking front-end only) and write a TUM trajectory",
        description=__doc__,
    )
    parser.add_argument("dataset", type=Path, metavar="DATASET_DIR", help="TUM-layout folder")
    parser.add_argument("--out", type=Path, required=True, metavar="TRAJ.txt",
                        help="output trajectory (TUM format)")
    parser.add_argument("--config", type=Path, default=None,
                        help="tracking YAML (default configs/tracking.yaml)")
    parser.add_argument("--frames", type=int, default=None, help="track only the first N frames")
    parser.add_argument("--stats", type=Path, default=None,
                        help="write per-frame statistics (JSON lines) here")
    parser.add_argument("--no-motion-prob", action="store_true",
                        help="ignore MP (no (1 - MP) weighting, no rejection)")
    from dags_slam.semantics.factory import add_prior_arguments

    add_prior_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dags_slam.datasets import open_sequence, write_trajectory
    from dags_slam.semantics.factory import segmenter_from_args
    from dags_slam.tracking import load_config, prior_from_segmenter, track_sequence

    settings = load_config(args.config)
    if args.no_motion_prob:
        settings.tracking.set("pose.use_motion_prob", False)
    seq = open_sequence(args.dataset)
    segmenter = segmenter_from_args(args, sequence_dir=args.dataset, frames=seq)
    prior = prior_from_segmenter(segmenter, settings) if segmenter is not None else None
    run_ = track_sequence(seq, prior=prior, settings=settings, limit=args.frames)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_trajectory(args.out, run_.timestamps, run_.world_from_camera)
    if args.stats is not None:
        with open(args.stats, "w") as fh:
            for s in run_.stats:
                # Scalars only: the poses are in the trajectory, the keypoint arrays too big.
                row = {k: v for k, v in s.items() if not hasattr(v, "shape")}
                fh.write(json.dumps(row) + "\n")
    states = run_.states
    timing = run_.timing_ms()
    lost = states.count("lost")
    print(
        f"tracked {len(states)} frames in {run_.wall_s:.1f} s: "
        f"{states.count('tracking')} tracking, {states.count('recovered')} recovered, "
        f"{states.count('relocalised')} relocalised, {lost} lost; "
        f"engine {timing['total_ms']:.1f} ms/frame (features {timing['features_ms']:.1f}, "
        f"matching {timing['matching_ms']:.1f}, pose {timing['pose_ms']:.1f}); wrote {args.out}",
        file=sys.stderr,
    )
    return 0
