"""`dags-slam track DATASET_DIR --out TRAJ.txt [--gt-masks | --masks DIR | --seg-model PATH]`:
frame-to-map RGB-D tracking alone (SPEC, Tracking) on any TUM-layout folder, with an instance
prior turned into a per-pixel MP prior; writes a TUM trajectory of the tracked frames (world =
first camera) and frames.tsv beside it with every input frame's status (dags_slam.frames)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dags_slam.commands._args import add_sequence_arguments, positive_int
from dags_slam.commands._output import output_file, same_file
from dags_slam.errors import DagsError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "track",
        help="track an RGB-D sequence (tracking front-end only) and write a TUM trajectory",
        description=__doc__,
    )
    parser.add_argument("dataset", type=Path, metavar="DATASET_DIR", help="TUM-layout folder")
    parser.add_argument("--out", type=Path, required=True, metavar="TRAJ.txt",
                        help="output trajectory (TUM format, tracked frames only); every "
                        "frame's status goes to frames.tsv beside it (DIR/frames.tsv for "
                        "DIR/trajectory.txt, else DIR/<stem>.frames.tsv)")
    parser.add_argument("--config", type=Path, default=None,
                        help="tracking YAML (default configs/tracking.yaml)")
    parser.add_argument("--frames", type=positive_int, default=None,
                        help="track only the first N frames")
    parser.add_argument("--stats", type=Path, default=None,
                        help="write per-frame statistics (JSON lines) here")
    parser.add_argument("--no-motion-prob", action="store_true",
                        help="ignore MP (no (1 - MP) weighting, no rejection)")
    add_sequence_arguments(parser)
    from dags_slam.semantics.factory import add_prior_arguments

    add_prior_arguments(parser)
    parser.set_defaults(func=run)


def check_outputs(args: argparse.Namespace) -> None:
    """--out, frames.tsv beside it and --stats: writable, distinct, not an input (before work)."""
    from dags_slam.frames import frames_path

    inputs = [args.dataset / name for name in
              ("rgb.txt", "depth.txt", "groundtruth.txt", "intrinsics.yaml")]
    if args.config is not None:
        inputs.append(args.config)
    output_file(args.out, "--out", inputs)
    output_file(frames_path(args.out), "--out (its frames.tsv)", inputs)
    if args.stats is not None:
        output_file(args.stats, "--stats", inputs)
        for other, name in ((args.out, "--out"), (frames_path(args.out), "frames.tsv")):
            if same_file(args.stats, other):
                raise DagsError(f"--stats {args.stats}: the same file as {name}")


def write_stats(path: Path, run_) -> None:
    """One JSON line per tracker call: the engine's scalars (poses are in the trajectory, the
    keypoint arrays too big), with ``frame_index``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        for s in run_.stats:
            row = {k: v for k, v in s.items() if not hasattr(v, "shape")}
            fh.write(json.dumps(row) + "\n")


def run(args: argparse.Namespace) -> int:
    from dags_slam.datasets import open_sequence
    from dags_slam.frames import frames_path, track_to_files
    from dags_slam.semantics.factory import segmenter_from_args
    from dags_slam.tracking import (
        BadFrameError,
        NoFrameTrackedError,
        load_config,
        prior_from_segmenter,
    )

    check_outputs(args)
    settings = load_config(args.config)
    if args.no_motion_prob:
        settings.tracking.set("pose.use_motion_prob", False)
    seq = open_sequence(args.dataset)
    segmenter = segmenter_from_args(args, sequence_dir=args.dataset, frames=seq)
    prior = prior_from_segmenter(segmenter, settings) if segmenter is not None else None

    def warn(message: str) -> None:
        print(f"dags-slam track: warning: {message}", file=sys.stderr)

    try:
        run_ = track_to_files(seq, args.out, prior=prior, settings=settings, limit=args.frames,
                              on_bad_frame=args.on_bad_frame, warn=warn)
    except (BadFrameError, NoFrameTrackedError) as exc:
        if args.stats is not None:  # the statistics computed so far are kept as well
            write_stats(args.stats, exc.run)
        raise
    if args.stats is not None:
        write_stats(args.stats, run_)
    states = run_.states
    timing = run_.timing_ms()
    print(
        f"{run_.describe_share()} in {run_.wall_s:.1f} s: "
        f"{states.count('tracking')} tracking, {states.count('recovered')} recovered, "
        f"{states.count('relocalised')} relocalised; "
        f"engine {timing['total_ms']:.1f} ms/frame (features {timing['features_ms']:.1f}, "
        f"matching {timing['matching_ms']:.1f}, pose {timing['pose_ms']:.1f}); wrote {args.out} "
        f"and {frames_path(args.out)}",
        file=sys.stderr,
    )
    return 0
