"""`dags-slam eval`: ATE (TUM protocol) and RPE of an estimated TUM trajectory against ground truth.

Prints the ATE table (metres and centimetres, pair count, share of frames tracked from
``frames.tsv`` beside the estimate when present) and the RPE table, and with ``--out``
writes ``ate.json``, ``rpe.json``, ``trajectory_top.png`` (top view of ground truth vs the aligned
estimate) and ``ate_over_time.png``. See :mod:`dags_slam.eval.trajectory_metrics`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dags_slam.commands._args import positive_float
from dags_slam.commands._output import output_dir
from dags_slam.errors import DatasetError

PLANES = ("xy", "xz", "yz", "yx", "zx", "zy")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "eval",
        help="evaluate a trajectory against ground truth (ATE, RPE)",
        description="ATE by the TUM RGB-D protocol (one-to-one association, SE(3) Horn/Umeyama "
        "alignment) and RPE of TUM-format trajectories.",
    )
    parser.add_argument("--gt", required=True, type=Path, help="ground-truth TUM trajectory")
    parser.add_argument("--est", required=True, type=Path, help="estimated TUM trajectory")
    parser.add_argument("--out", type=Path, help="folder for ate.json, rpe.json and PNG plots")
    parser.add_argument("--sim3", action="store_true", help="align with scale (Sim(3))")
    parser.add_argument(
        "--max-diff", type=positive_float, default=0.02,
        help="association limit in seconds (0.02)",
    )
    parser.add_argument(
        "--rpe-delta", type=positive_float, default=1,
        help="RPE step (default 1; a whole number with --rpe-unit frames)",
    )
    parser.add_argument(
        "--rpe-unit", choices=("frames", "seconds"), default="frames", help="unit of --rpe-delta"
    )
    parser.add_argument(
        "--plane", default="xy", choices=PLANES,
        help="axes of the trajectory top-view plot (default xy)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dags_slam.eval import ate, rpe
    from dags_slam.eval.report import (
        format_ate_table,
        format_rpe_table,
        plot_error_over_time,
        plot_trajectory_top_view,
        write_json,
    )
    from dags_slam.eval.tracked_share import tracked_share
    from dags_slam.eval.trajectory_metrics import read_checked_trajectory

    if args.rpe_unit == "frames" and args.rpe_delta != int(args.rpe_delta):
        raise DatasetError(
            f"--rpe-delta must be a whole number of frames, got {args.rpe_delta:g}"
        )
    out = output_dir(args.out, "--out") if args.out is not None else None
    gt_stamps, gt_poses = read_checked_trajectory(args.gt)
    est_stamps, est_poses = read_checked_trajectory(args.est)
    try:
        ate_result = ate(gt_stamps, gt_poses, est_stamps, est_poses, args.max_diff, args.sim3)
    except DatasetError:
        raise
    except ValueError as err:
        raise DatasetError(f"ATE: {err}") from err
    share = tracked_share(args.est, est_stamps, gt_stamps, ate_result.stamps)
    print(format_ate_table(ate_result, tracked=share.describe()))
    rpe_result = None
    try:
        rpe_result = rpe(
            gt_stamps, gt_poses, est_stamps, est_poses, args.rpe_delta, args.rpe_unit,
            args.max_diff,
        )
    except DatasetError:
        raise
    except ValueError as err:
        raise DatasetError(f"RPE: {err}") from err
    print()
    print(format_rpe_table(rpe_result))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        files = {"ground_truth": str(args.gt), "estimate": str(args.est)}
        write_json(out / "ate.json",
                   {**files, **ate_result.summary(), "tracked_share": share.summary()})
        write_json(out / "rpe.json", {**files, **rpe_result.summary()})
        plot_trajectory_top_view(out / "trajectory_top.png", ate_result, args.plane)
        plot_error_over_time(out / "ate_over_time.png", ate_result.stamps, ate_result.errors)
        print(f"\nwrote {out / 'ate.json'}, rpe.json, trajectory_top.png, ate_over_time.png")
    return 0
