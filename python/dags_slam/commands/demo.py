"""`dags-slam demo`: generate a short dynamic sequence and run the full system on it.

    dags-slam demo [--out DIR] [--preset walking_xyz] [--frames 90] [--size 320x240]
                   [--seed 0] [--seg-model M.onnx | --masks DIR | --gt-masks]
                   [--prior-corruption none|mild|severe]

1. ``dags_slam.synth.generate`` writes the preset into ``DIR/sequence`` (default
   ./dags-slam-demo);
2. ``dags-slam run`` on it (tracking, the scheduler's segmentation requests, MP engine,
   mapping) writes trajectory.txt, frames.tsv, map.ply, metrics.json, report.md and frames/
   into DIR;
3. the demo prints ATE, static PSNR, segmentation calls and FPS.

Without a prior flag the instance prior is the generator's own masks under the Mild
corruption (dilated, dropped out, one frame late), and the demo says so; ``--seg-model``
runs a real model instead.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dags_slam.commands._args import positive_int, seed_int, size_type
from dags_slam.commands._output import output_dir
from dags_slam.commands.run import add_run_arguments, execute


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="generate a short synthetic dynamic sequence and run the full system on it",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_arguments(parser, out_default="dags-slam-demo", sequence_positional=False)
    parser.add_argument("--preset", default="walking_xyz", help="synth preset (walking_xyz)")
    parser.set_defaults(func=run, frames=90, size=(320, 240))
    # The run arguments' --frames / --size / --seed help says "synth only": here they always
    # apply.
    for action in parser._actions:
        if action.dest == "frames":
            action.type, action.help = positive_int, "frames to generate (default 90)"
        elif action.dest == "size":
            action.type, action.help = size_type, "image size WxH (default 320x240)"
        elif action.dest == "seed":
            action.type, action.help = seed_int, "random seed (default 0)"


def run(args: argparse.Namespace) -> int:
    args.sequence = args.preset
    args.dataset = "synth"
    output_dir(args.out, "--out")
    if not (args.seg_model or args.masks or args.gt_masks):
        args.gt_masks = True
        if args.prior_corruption == "none":
            args.prior_corruption = "mild"
        print(f"dags-slam demo: no --seg-model given: the instance prior is the generator's "
              f"masks under the {args.prior_corruption.capitalize()} corruption "
              f"(--seg-model PATH runs a real model)", file=sys.stderr)
    argv = getattr(args, "argv", None) or sys.argv[1:]
    metrics = execute(args, "dags-slam " + " ".join(argv))
    out = Path(args.out)
    print(f"dags-slam demo: {metrics['frames']} frames of {args.preset} "
          f"({args.size[0]}x{args.size[1]}, seed {args.seed}), {metrics['mode']} mode")
    if "ate_rmse_cm" in metrics:
        print(f"  ATE RMSE              {metrics['ate_rmse_cm']:.2f} cm over "
              f"{metrics['ate_pairs']} poses ({metrics['frames_tracked']} of "
              f"{metrics['frames']} frames tracked)")
    if "static_psnr" in metrics:
        print(f"  static PSNR           {metrics['static_psnr']:.2f} dB against the actor-free "
              "frames (held-out frames)")
    print(f"  segmentation calls    {metrics['segmentation_calls']} for "
          f"{metrics['keyframes']} keyframes")
    print(f"  speed                 {metrics['fps']:.1f} FPS end to end "
          f"({metrics['wall_s']:.1f} s), {metrics['gaussians']} Gaussians")
    print(f"  outputs               {out}/ (trajectory.txt, frames.tsv, map.ply, "
          "metrics.json, report.md, frames/)")
    return 1 if metrics["errors"] else 0
