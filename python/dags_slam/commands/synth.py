"""`dags-slam synth`: render a synthetic dynamic RGB-D sequence (see ``dags_slam.synth``).

    dags-slam synth --preset walking_xyz --frames 60 --out D [--size 640x480] [--seed 0]
                    [--trajectory FILE] [--start SECONDS] [--people-dir DIR] [--set KEY=VALUE]
    dags-slam synth --list-presets
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dags_slam.commands._args import nonneg_float, positive_int, seed_int, size_type
from dags_slam.commands._output import output_dir
from dags_slam.errors import DatasetError


def parse_sets(items) -> dict:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise DatasetError(f"--set expects KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        out[key.strip()] = value.strip()
    return out


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "synth",
        help="render a synthetic dynamic RGB-D sequence (TUM layout + ground truth)",
        description="Render a synthetic dynamic RGB-D sequence driven by a TUM trajectory, with "
        "ground-truth poses, instance and dynamic masks, actor-free frames and static geometry.",
    )
    parser.add_argument("--preset", default="walking_xyz", help="preset name (--list-presets)")
    parser.add_argument("--out", type=Path, help="output folder (created)")
    parser.add_argument("--frames", type=positive_int, default=None,
                        help="number of frames at 30 Hz (default: to the trajectory's end)")
    parser.add_argument("--size", type=size_type, default=(640, 480),
                        help="image size WxH (default 640x480)")
    parser.add_argument("--seed", type=seed_int, default=0, help="random seed (default 0)")
    parser.add_argument("--trajectory", type=Path, default=None,
                        help="TUM trajectory file driving the camera (default: the preset's TUM "
                        "sequence from $DAGS_TUM_GT or ../shared/data/tum_gt, else procedural)")
    parser.add_argument("--start", type=nonneg_float, default=0.0,
                        help="start this many seconds into the trajectory (default 0)")
    parser.add_argument("--people-dir", type=Path, default=None,
                        help="RGBA person cut-outs for the people_photo preset "
                        "(default ../shared/data/images/people)")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override a configs/synth.yaml value (repeatable)")
    parser.add_argument("--list-presets", action="store_true", help="list presets and exit")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dags_slam.synth import PRESET_HELP, PRESETS, generate

    if args.list_presets:
        for name in PRESETS:
            print(f"{name:20s} {PRESET_HELP[name]}")
        return 0
    if args.out is None:
        raise DatasetError("--out DIR is required")
    output_dir(args.out, "--out")
    out = generate(
        args.preset,
        args.out,
        frames=args.frames,
        size=args.size,
        seed=args.seed,
        trajectory=args.trajectory,
        start=args.start,
        people_dir=args.people_dir,
        progress=not args.quiet,
        **parse_sets(args.set),
    )
    meta = json.loads((out / "synth.json").read_text())
    stats = meta["stats"]
    print(
        f"wrote {meta['frames']} frames of '{args.preset}' to {out} "
        f"(trajectory: {meta['trajectory']['source']}, {len(meta['actors'])} actors, "
        f"dynamic pixels {100 * stats['dynamic_pixel_share']:.1f}%, "
        f"depth holes {100 * stats['depth_hole_share']:.1f}%, {stats['total_s']:.1f} s)"
    )
    return 0
