"""`dags-slam demo`: generate a short dynamic sequence, track it and evaluate the trajectory.

    dags-slam demo [--out DIR] [--preset walking_xyz] [--frames 60] [--size 320x240] [--seed 0]
                   [--no-track]

Steps (each a function; the full SLAM run of the System issue slots in beside ``track_and_eval``):
1. ``make_sequence``: ``dags_slam.synth.generate`` into ``--out`` (default ./dags-slam-demo);
2. ``summarise_sequence``: open it with the TUM loader and measure what the benchmark holds
   (frames, dynamic-pixel share, depth-hole share, actors and their classes, static cloud size);
3. ``track_and_eval``: the Rust tracking front-end with the sequence's ground-truth instance
   masks as prior (``--gt-masks``) and without a prior, each scored by ATE (TUM protocol)
   against ``groundtruth.txt``; trajectories and ``demo.json`` are written into the folder;
4. ``print_report``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from dags_slam.commands._args import add_sequence_arguments, positive_int, seed_int, size_type
from dags_slam.commands._output import output_dir


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="generate a short synthetic dynamic sequence, read it back and summarise it",
        description="Generate a short synthetic dynamic RGB-D sequence, load it back with the "
        "TUM loader and print what it contains.",
    )
    parser.add_argument("--out", type=Path, default=Path("dags-slam-demo"),
                        help="output folder (default ./dags-slam-demo)")
    parser.add_argument("--preset", default="walking_xyz", help="synth preset (walking_xyz)")
    parser.add_argument("--frames", type=positive_int, default=60, help="frames (default 60)")
    parser.add_argument("--size", type=size_type, default=(320, 240),
                        help="image size WxH (default 320x240)")
    parser.add_argument("--seed", type=seed_int, default=0, help="random seed (default 0)")
    parser.add_argument("--no-track", action="store_true",
                        help="only generate and summarise the sequence")
    add_sequence_arguments(parser)
    parser.set_defaults(func=run)


def make_sequence(args: argparse.Namespace) -> Path:
    from dags_slam.synth import generate

    return generate(args.preset, args.out, frames=args.frames, size=args.size, seed=args.seed)


def summarise_sequence(path: Path) -> dict[str, Any]:
    """Measured from the written files through the loader (not from the generator's memory)."""
    from dags_slam.datasets import open_sequence, read_point_cloud

    seq = open_sequence(path)
    dynamic, holes, masked, instances = [], [], [], set()
    for frame in seq:
        depth = frame.depth
        holes.append(float((depth == 0).mean()))
        mask = frame.instance_mask
        dyn = frame.dynamic_mask
        if mask is not None:
            masked.append(float((mask > 0).mean()))
            instances.update(int(k) for k in np.unique(mask) if k)
        if dyn is not None:
            dynamic.append(float((dyn > 0).mean()))
    classes = seq.classes or {}
    meta_path = path / "synth.json"
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    cloud = seq.static_cloud_path
    gt = seq.groundtruth
    path_length = 0.0
    if gt is not None:
        path_length = float(np.linalg.norm(np.diff(gt[1][:, :3, 3], axis=0), axis=1).sum())
    return {
        "path": str(path),
        "frames": len(seq),
        "size": f"{seq.intrinsics.width}x{seq.intrinsics.height}",
        "duration_s": float(seq.timestamps[-1] - seq.timestamps[0]) if len(seq) else 0.0,
        "camera_path_m": path_length,
        "dynamic_pixel_share": float(np.mean(dynamic)) if dynamic else 0.0,
        "max_dynamic_pixel_share": float(np.max(dynamic)) if dynamic else 0.0,
        "actor_pixel_share": float(np.mean(masked)) if masked else 0.0,
        "depth_hole_share": float(np.mean(holes)),
        "actors": len(classes),
        "actors_seen": len(instances),
        "classes": {str(k): v for k, v in sorted(classes.items())},
        "static_cloud_points": len(read_point_cloud(cloud)) if cloud else 0,
        "trajectory_source": meta.get("trajectory", {}).get("source", "unknown"),
    }


def print_report(summary: dict[str, Any]) -> None:
    print(f"dags-slam demo: sequence written to {summary['path']}")
    print(f"  frames                {summary['frames']} ({summary['size']}, "
          f"{summary['duration_s']:.2f} s, camera path {summary['camera_path_m']:.2f} m, "
          f"trajectory {summary['trajectory_source']})")
    print(f"  actors                {summary['actors']} (seen: {summary['actors_seen']}; "
          f"COCO classes {summary['classes']})")
    print(f"  actor pixels          {100 * summary['actor_pixel_share']:.1f} % mean")
    print(f"  dynamic pixels        {100 * summary['dynamic_pixel_share']:.1f} % mean, "
          f"{100 * summary['max_dynamic_pixel_share']:.1f} % max")
    print(f"  depth holes           {100 * summary['depth_hole_share']:.1f} %")
    print(f"  static cloud points   {summary['static_cloud_points']}")


def track_and_eval(path: Path, on_bad_frame: str = "stop") -> dict[str, Any]:
    """Track the sequence with and without the ground-truth instance prior; ATE of each over
    the tracked frames, with the share of frames tracked (``frames.tsv`` beside each
    trajectory)."""
    from dags_slam.datasets import open_sequence
    from dags_slam.eval import ate
    from dags_slam.frames import frames_path, track_to_files
    from dags_slam.semantics.factory import make_segmenter
    from dags_slam.tracking import load_config, prior_from_segmenter

    seq = open_sequence(path)
    gt = seq.groundtruth
    settings = load_config()
    results: dict[str, Any] = {}
    priors = {
        "gt_masks": make_segmenter(gt_masks=True, sequence_dir=path, frames=seq),
        "no_prior": None,
    }
    for name, segmenter in priors.items():
        prior = prior_from_segmenter(segmenter, settings) if segmenter is not None else None
        traj = path / f"trajectory_{name}.txt"
        run_ = track_to_files(seq, traj, prior=prior, settings=settings,
                              on_bad_frame=on_bad_frame, warn=_warn)
        counts = run_.counts()
        entry: dict[str, Any] = {
            "trajectory": str(traj),
            "frames_tsv": str(frames_path(traj)),
            "frames": len(run_.frames),
            "tracked_frames": len(run_.tracked),
            "tracked_share": run_.tracked_share,
            "lost_frames": counts["lost"],
            "skipped_frames": counts["skipped"],
            "ms_per_frame": run_.timing_ms()["total_ms"],
        }
        if gt is not None:
            result = ate(gt[0], gt[1], run_.timestamps, run_.world_from_camera)
            entry.update(ate_rmse_m=result.rmse, ate_max_m=result.max, ate_pairs=result.pairs)
        results[name] = entry
    return results


def _warn(message: str) -> None:
    import sys

    print(f"dags-slam demo: warning: {message}", file=sys.stderr)


def print_tracking(results: dict[str, Any]) -> None:
    for name, entry in results.items():
        label = "tracking, GT-mask prior" if name == "gt_masks" else "tracking, no prior   "
        ate_text = (f"ATE RMSE {100 * entry['ate_rmse_m']:.2f} cm over {entry['ate_pairs']} poses"
                    if "ate_rmse_m" in entry else "no ground truth")
        print(f"  {label} {ate_text}, tracked {entry['tracked_frames']} of {entry['frames']} "
              f"frames ({100 * entry['tracked_share']:.1f} %, {entry['lost_frames']} lost, "
              f"{entry['skipped_frames']} skipped), {entry['ms_per_frame']:.1f} ms/frame "
              f"-> {entry['trajectory']}")


def run(args: argparse.Namespace) -> int:
    output_dir(args.out, "--out")
    path = make_sequence(args)
    summary = summarise_sequence(path)
    print_report(summary)
    if not args.no_track:
        summary["tracking"] = track_and_eval(path, args.on_bad_frame)
        print_tracking(summary["tracking"])
    (path / "demo.json").write_text(json.dumps(summary, indent=2))
    return 0
