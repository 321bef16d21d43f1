"""`dags-slam odometry SEQ --out DIR [--method open3d] [--frames N] [prior flags]`: a baseline
trajectory on the same sequences as `dags-slam run` (docs/baselines.md).

``--method open3d`` (the default and, for now, the only one) is Open3D's frame-to-frame RGB-D
odometry with the hybrid Jacobian (dags_slam.baselines.open3d_odometry; needs
``pip install open3d-cpu`` and the system library libusb-1.0-0). With an instance prior
(--gt-masks, --masks, --seg-model, with --prior-corruption / --prior-seed as everywhere) every
frame is segmented and its instances' pixels get depth 0 before odometry ("Open3D + masks");
without one it is the plain static-world baseline. SEQ is a TUM-layout folder or, as for
`run`, a synth preset generated into DIR/sequence. Writes DIR/trajectory.txt (TUM, tracked
frames), DIR/frames.tsv (every frame's status; a frame Open3D fails on is `lost` and keeps the
constant-velocity prediction) and DIR/metrics.json (the key names of `dags-slam run` where
they apply, plus method and ate_std_cm)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dags_slam.commands._args import add_sequence_arguments, positive_int, seed_int, size_type
from dags_slam.commands._output import output_dir
from dags_slam.commands.run import DATASETS, resolve_sequence
from dags_slam.errors import DagsError

METHODS = ("open3d",)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "odometry", help="run a baseline odometry (Open3D RGB-D odometry) on a sequence and "
        "write its trajectory and metrics", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sequence", metavar="SEQ", help="sequence folder, or a synth preset name")
    parser.add_argument("--dataset", choices=DATASETS, default=None,
                        help="input kind (default: detected; tum, bonn and folder are "
                        "TUM-layout folders, synth generates the preset SEQ)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="output folder: trajectory.txt, frames.tsv, metrics.json")
    parser.add_argument("--method", choices=METHODS, default="open3d",
                        help="the baseline (default open3d: Open3D's RGB-D odometry, hybrid "
                        "Jacobian)")
    parser.add_argument("--frames", type=positive_int, default=None,
                        help="process only the first N frames (synth: frames to generate)")
    parser.add_argument("--size", type=size_type, default=(640, 480),
                        help="synth only: image size WxH (default 640x480)")
    parser.add_argument("--seed", type=seed_int, default=0, help="synth only: seed (default 0)")
    add_sequence_arguments(parser)
    from dags_slam.semantics.factory import add_prior_arguments

    add_prior_arguments(parser)
    parser.set_defaults(func=run)


def prior_name(args: argparse.Namespace) -> str:
    """The prior's source as metrics.json of `run` names it."""
    return ("seg-model" if args.seg_model else "masks" if args.masks else
            "gt-masks" if args.gt_masks else "none")


def run(args: argparse.Namespace) -> int:
    from dags_slam.baselines.open3d_odometry import (
        OdometryResult,
        OdometryStopped,
        import_open3d,
        odometry_metrics,
        run_open3d_odometry,
    )
    from dags_slam.eval.report import write_json
    from dags_slam.semantics.factory import segmenter_from_args

    out = output_dir(args.out, "--out")
    import_open3d()  # a missing Open3D is reported before a sequence is generated or read
    seq = resolve_sequence(args, out, command="odometry")
    segmenter = segmenter_from_args(args, sequence_dir=seq.path, frames=seq)

    def warn(message: str) -> None:
        print(f"dags-slam odometry: warning: {message}", file=sys.stderr)

    from tqdm import tqdm

    count = len(seq) if args.frames is None else min(args.frames, len(seq))
    bar = tqdm(total=count, unit="frame", file=sys.stderr, dynamic_ncols=True, disable=None,
               desc="open3d odometry")
    out.mkdir(parents=True, exist_ok=True)
    trajectory = out / "trajectory.txt"
    result = OdometryResult(sequence=str(seq.path))
    try:
        run_open3d_odometry(seq, segmenter=segmenter, limit=args.frames,
                            on_bad_frame=args.on_bad_frame,
                            progress=lambda _i, _s: bar.update(1), warn=warn, result=result)
    except OdometryStopped as exc:
        bar.close()
        table = result.write(trajectory)
        raise DagsError(f"{exc}; the {len(result.tracked)} tracked frame(s) are in "
                        f"{trajectory}, every frame's status in {table}") from exc
    except KeyboardInterrupt:  # what was computed is written; the CLI exits 130
        bar.close()
        if result.frames:
            result.write(trajectory)
        raise
    bar.close()
    table = result.write(trajectory)
    metrics = odometry_metrics(result, seq, warn=warn)
    metrics["prior"] = prior_name(args)
    metrics["prior_corruption"] = args.prior_corruption
    write_json(out / "metrics.json", metrics)
    if len(result.frames) > 1 and len(result.tracked) <= 1:
        raise DagsError(f"{seq.path}: Open3D odometry failed on every frame after the first "
                        f"({result.failures} failure(s)); wrote {trajectory} and {table}")
    c = result.counts()
    parts = [f"{len(result.tracked)}/{len(result.frames)} frames tracked ({c['lost']} lost: "
             f"Open3D failed, {c['skipped']} skipped)", f"{result.fps:.1f} FPS"]
    if "ate_rmse_cm" in metrics:
        parts.append(f"ATE RMSE {metrics['ate_rmse_cm']:.2f} cm over {metrics['ate_pairs']} "
                     "poses")
    if segmenter is not None:
        parts.append(f"{result.segmentation_calls} segmentation calls (depth of the instances "
                     "masked)")
    print(f"dags-slam odometry ({args.method}): {', '.join(parts)}; wrote {out}/ "
          "(trajectory.txt, frames.tsv, metrics.json)", file=sys.stderr)
    return 0
