"""`dags-slam map SEQ --poses TRAJ.txt --out DIR`: Gaussian mapping with known poses (mocap,
another tracker). The tracking front-end and the MP engine run as in a full run with the poses
held fixed, so M comes from the engine; the mapping back-end (docs/mapping.md) optimises the
map at every keyframe. Writes ``DIR/map.ply`` (the static map, INRIA 3DGS layout +
``motion_prob``), ``DIR/metrics.json`` (PSNR, SSIM, depth L1 on frames held out from
optimisation, against ``static/`` actor-free frames when present, Acc / Comp / completion ratio
against ``static_cloud.ply``) and renders beside the input under ``DIR/frames/``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from dags_slam.commands._args import add_sequence_arguments, nonneg_int, positive_int
from dags_slam.commands._output import output_dir


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "map",
        help="build a Gaussian map of a sequence with known poses; write map.ply and metrics",
        description=__doc__,
    )
    parser.add_argument("dataset", type=Path, metavar="SEQ", help="TUM-layout folder")
    parser.add_argument("--poses", type=Path, required=True, metavar="TRAJ.txt",
                        help="TUM trajectory (world_from_camera) giving every frame's pose "
                        "(nearest timestamp within 0.02 s)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--config", type=Path, default=None,
                        help="mapping YAML (default configs/mapping.yaml)")
    parser.add_argument("--map-config", type=Path, default=None,
                        help="map-model YAML (default configs/map.yaml: seeding, budget)")
    parser.add_argument("--iterations", type=nonneg_int, default=None,
                        help="optimisation iterations per keyframe (default: the config's)")
    parser.add_argument("--final-iterations", type=nonneg_int, default=None,
                        help="closing refinement iterations over the keyframes holding images "
                             "(default: the config's)")
    parser.add_argument("--downscale", type=positive_int, default=None,
                        help="mapping resolution = image / N (default: the config's)")
    parser.add_argument("--weighting", choices=("mp", "none", "hard_mask"), default=None,
                        help="per-pixel loss weight: mp (w = 1 - M, default), none (w = 1), "
                        "hard_mask (the mask comparator)")
    parser.add_argument("--frames", type=positive_int, default=None,
                        help="map only the first N frames")
    parser.add_argument("--hold-out-every", type=positive_int, default=10,
                        help="evaluate on every N-th non-keyframe frame (default 10)")
    parser.add_argument("--no-eval", action="store_true", help="skip metrics and renders")
    add_sequence_arguments(parser)
    from dags_slam.semantics.factory import add_prior_arguments

    add_prior_arguments(parser)
    parser.set_defaults(func=run)


class _Progress:
    """One status line: frames, keyframes, mapping iterations/s, Gaussians."""

    def __init__(self, total: int) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True,
                        disable=None)
        self.keyframes = 0
        self.iterations = 0
        self.mapping_s = 0.0
        self.gaussians = 0

    def __call__(self, index: int, result: dict) -> None:
        report = result.get("mapping")
        if result.get("is_keyframe"):
            self.keyframes += 1
        if report is not None:
            self.iterations += report["iterations"]
            self.mapping_s += report["ms"] / 1e3
            self.gaussians = report["gaussians"]
        rate = self.iterations / self.mapping_s if self.mapping_s > 0 else 0.0
        self.bar.set_postfix_str(f"keyframes {self.keyframes}, {rate:.1f} it/s, "
                                 f"Gaussians {self.gaussians}")
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def run(args: argparse.Namespace) -> int:
    from dags_slam.datasets import open_sequence
    from dags_slam.mapping import evaluate_map, known_poses, load_mapping_config, map_sequence
    from dags_slam.semantics.factory import segmenter_from_args
    from dags_slam.tracking import load_config, prior_from_segmenter

    out = output_dir(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    settings = load_config(map_path=args.map_config)
    mapping = load_mapping_config(args.config)
    for key, value in (("iterations", args.iterations), ("downscale", args.downscale),
                       ("final_iterations", args.final_iterations),
                       ("loss.weighting", args.weighting)):
        if value is not None:
            mapping.set(key, value)
    settings.mapping = mapping
    seq = open_sequence(args.dataset)
    poses = known_poses(seq, args.poses, limit=args.frames)
    segmenter = segmenter_from_args(args, sequence_dir=args.dataset, frames=seq)
    prior = prior_from_segmenter(segmenter, settings) if segmenter is not None else None

    def warn(message: str) -> None:
        print(f"dags-slam map: warning: {message}", file=sys.stderr)

    count = len(seq) if args.frames is None else min(args.frames, len(seq))
    progress = _Progress(count)
    try:
        result = map_sequence(seq, poses, settings, prior=prior, limit=args.frames,
                              on_bad_frame=args.on_bad_frame, warn=warn, progress=progress)
    finally:
        progress.close()
    tracker = result.tracker
    written = tracker.write_ply(out / "map.ply", static_only=True)
    metrics: dict = {
        "sequence": str(args.dataset),
        "frames": result.frames,
        "keyframes": len(result.keyframe_frames),
        "gaussians": len(tracker.gaussian_map()),
        "static_gaussians": written,
        "tau": float(tracker.tau),
        "wall_s": result.wall_s,
        "mapping_s": result.mapping_ms / 1e3,
        "ms_per_iteration": result.ms_per_iteration(),
        "iterations_per_keyframe": int(mapping.get("iterations")),
        "final_iterations": (result.refinement or {}).get("iterations", 0),
        "final_refinement_s": (result.refinement or {}).get("ms", 0.0) / 1e3,
        "downscale": int(mapping.get("downscale")),
        "weighting": str(mapping.get("loss.weighting")),
        "prior": ("seg-model" if args.seg_model else "masks" if args.masks else
                  "gt-masks" if args.gt_masks else "none"),
        "prior_corruption": args.prior_corruption,
        "mapping_errors": len(result.mapping_errors),
    }
    if not args.no_eval:
        start = time.perf_counter()
        metrics.update(evaluate_map(result, seq, poses, hold_out_every=args.hold_out_every,
                                    renders_dir=out / "frames"))
        metrics["eval_s"] = time.perf_counter() - start
    with open(out / "metrics.json", "w") as fh:
        json.dump(metrics, fh, indent=2)
    shown = ", ".join(f"{k} {metrics[k]:.3g}" for k in
                      ("psnr", "ssim", "depth_l1_cm", "static_psnr") if k in metrics)
    print(f"mapped {result.frames} frames ({metrics['keyframes']} keyframes) in "
          f"{result.wall_s:.1f} s, {metrics['ms_per_iteration']:.1f} ms/iteration; "
          f"{written} static Gaussians of {metrics['gaussians']}; {shown}; wrote "
          f"{out / 'map.ply'} and {out / 'metrics.json'}", file=sys.stderr)
    if result.mapping_errors:
        for index, message in result.mapping_errors:
            where = f"mapping keyframe at frame {index}" if index >= 0 else "mapping"
            print(f"dags-slam map: error: {where}: {message}", file=sys.stderr)
        print(f"dags-slam map: {len(result.mapping_errors)} keyframe(s) failed to map; the "
              f"map and metrics were written from the rest", file=sys.stderr)
        return 1
    return 0
