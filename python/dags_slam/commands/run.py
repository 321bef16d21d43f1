"""`dags-slam run SEQ [--dataset tum|bonn|folder|synth] [--config FILE] [prior flags]
[--on-bad-frame stop|skip] [--out DIR] [--rerun FILE.rrd]`: the full system (tracking, the
semantic stage on the scheduler's requests, MP engine, mapping) on one sequence.

SEQ is a TUM-layout folder (TUM RGB-D, BONN, or any folder with intrinsics.yaml), or with
``--dataset synth`` (or when SEQ is a preset name and no such folder exists) a preset of the
generator, written to ``DIR/sequence`` first. Writes into ``--out`` (default ./dags-slam-run):
``trajectory.txt``, ``frames.tsv``, ``map.ply``, ``metrics.json``, ``report.md`` with its
plots and ``frames/`` (dags_slam.run_outputs); with ``--rerun`` a rerun recording.
``--save-session FILE`` saves the finished run's whole state; ``--resume FILE`` continues it
on SEQ from the frame after the saved ones (the outputs then cover every frame)."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from dags_slam.commands._args import add_sequence_arguments, positive_int, seed_int, size_type
from dags_slam.commands._output import output_dir, output_file
from dags_slam.errors import DagsError

DATASETS = ("tum", "bonn", "folder", "synth")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run", help="run the full DAGS-SLAM system on a sequence and write its outputs",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_arguments(parser)
    parser.set_defaults(func=run)


def add_run_arguments(parser: argparse.ArgumentParser, out_default: str = "dags-slam-run",
                      sequence_positional: bool = True) -> None:
    """The flags of ``run`` (``demo`` shares them)."""
    if sequence_positional:
        parser.add_argument("sequence", metavar="SEQ",
                            help="sequence folder, or a synth preset name")
        parser.add_argument("--dataset", choices=DATASETS, default=None,
                            help="input kind (default: detected; tum, bonn and folder are "
                            "TUM-layout folders, synth generates the preset SEQ)")
    parser.add_argument("--out", type=Path, default=Path(out_default),
                        help=f"output folder (default ./{out_default})")
    parser.add_argument("--config", type=Path, default=None,
                        help="YAML with sections tracking / mp / map / mapping / system "
                        "overriding the defaults (configs/*.yaml, then configs/slam.yaml)")
    parser.add_argument("--frames", type=positive_int, default=None,
                        help="process only the first N frames (synth: frames to generate)")
    parser.add_argument("--deterministic", action="store_true",
                        help="serialise the stages (bit-identical repeated runs; mapping "
                             "paced by system.deterministic_iterations_per_frame)")
    parser.add_argument("--rerun", type=Path, default=None, metavar="FILE.rrd",
                        help="also write a rerun recording (rerun-sdk) here")
    parser.add_argument("--no-eval", action="store_true",
                        help="skip the rendered-map metrics and renders")
    parser.add_argument("--save-session", type=Path, default=None, metavar="FILE",
                        help="after the run, save its whole state here (continue with "
                        "--resume)")
    parser.add_argument("--resume", type=Path, default=None, metavar="FILE",
                        help="continue a saved session on SEQ from the frame after its last "
                        "(its tracking/mp/map/mapping settings are the saved ones)")
    parser.add_argument("--size", type=size_type, default=(640, 480),
                        help="synth only: image size WxH (default 640x480)")
    parser.add_argument("--seed", type=seed_int, default=0, help="synth only: seed (default 0)")
    add_sequence_arguments(parser)
    from dags_slam.semantics.factory import add_prior_arguments

    add_prior_arguments(parser)


def resolve_sequence(args: argparse.Namespace, out: Path, command: str = "run"):
    """The opened sequence (generating a synth preset first when asked; ``command`` names the
    subcommand in the message)."""
    from dags_slam.datasets import open_sequence

    kind = args.dataset
    path = Path(args.sequence)
    if kind is None:
        from dags_slam.synth import PRESETS

        kind = "synth" if (not path.exists() and args.sequence in PRESETS) else "folder"
    if kind == "synth":
        from dags_slam.synth import generate

        frames = args.frames or 300
        print(f"dags-slam {command}: generating preset {args.sequence} ({frames} frames, "
              f"{args.size[0]}x{args.size[1]}, seed {args.seed}) into {out / 'sequence'}",
              file=sys.stderr)
        path = generate(args.sequence, out / "sequence", frames=frames, size=args.size,
                        seed=args.seed)
    return open_sequence(path)


class Progress:
    """One status line: frames/s, keyframes, Gaussians, segmentation calls, mapping queue."""

    def __init__(self, total: int) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True,
                        disable=None)
        self.keyframes = 0
        self.calls = 0
        self.gaussians = 0
        self.queue = 0

    def __call__(self, index: int, events) -> None:
        for e in events:
            if e["event"] == "tracked":
                self.calls += bool(e["segmentation_requested"])
            elif e["event"] == "mapped":
                self.keyframes += 1
                self.queue = e["mapping_queue"]
                if "mapping" in e:
                    self.gaussians = e["mapping"]["gaussians"]
        self.bar.set_postfix_str(f"keyframes {self.keyframes}, Gaussians {self.gaussians}, "
                                 f"seg calls {self.calls}, mapping queue {self.queue}")
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def execute(args: argparse.Namespace, command: str) -> dict:
    """Runs the system as ``args`` say and writes every output; returns metrics.json's dict."""
    from dags_slam.eval.report import write_json
    from dags_slam.run_outputs import (
        KeyframeLabelScorer,
        map_metrics,
        run_metrics,
        write_report,
    )
    from dags_slam.semantics.factory import segmenter_from_args
    from dags_slam.system import SlamConfig, System

    out = output_dir(args.out, "--out")
    if args.rerun is not None:
        output_file(args.rerun, "--rerun")
    if args.save_session is not None:
        output_file(args.save_session, "--save-session")
    config = SlamConfig.from_yaml(args.config)
    if args.deterministic:
        config.set("system.mode", "deterministic")
    out.mkdir(parents=True, exist_ok=True)
    seq = resolve_sequence(args, out)
    segmenter = segmenter_from_args(args, sequence_dir=seq.path, frames=seq)
    if segmenter is None:
        print("dags-slam run: no instance prior given (--seg-model, --masks or --gt-masks): "
              "running without one (no scheduler)", file=sys.stderr)

    def warn(message: str) -> None:
        print(f"dags-slam run: warning: {message}", file=sys.stderr)

    if args.resume is not None:
        system = System.load(args.resume, config, segmenter=segmenter,
                             frames=seq.__getitem__)
    else:
        system = System(config, segmenter=segmenter)
    count = len(seq) if args.frames is None else min(args.frames, len(seq))
    progress = Progress(count)
    scorer = (KeyframeLabelScorer(system, seq, progress) if not args.no_eval else None)
    try:
        run_ = system.run(seq, limit=args.frames, on_bad_frame=args.on_bad_frame,
                          progress=progress if scorer is None else scorer, warn=warn)
    except (DagsError, KeyboardInterrupt) as exc:
        progress.close()
        partial = system.last_run
        if partial is not None and partial.frames:
            partial.write(out / "trajectory.txt")
            if isinstance(exc, DagsError):
                raise DagsError(f"{exc}; the frames tracked so far are in "
                                f"{out / 'trajectory.txt'}, every frame's status in "
                                f"{out / 'frames.tsv'}") from exc
        raise
    progress.close()
    run_.write(out / "trajectory.txt")
    if args.save_session is not None:
        run_.save(args.save_session)
    written = run_.tracker.write_ply(out / "map.ply", static_only=True)
    mode = str(config.system.get("mode"))
    downscale = int(config.mapping.get("downscale")) if config.mapping is not None else None
    metrics = run_metrics(run_, seq, mode, downscale)
    if "ate_error" in metrics:
        warn(f"no ATE: {metrics['ate_error']}")
    metrics["static_gaussians"] = written
    metrics["prior"] = ("seg-model" if args.seg_model else "masks" if args.masks else
                        "gt-masks" if args.gt_masks else "none")
    metrics["prior_corruption"] = args.prior_corruption
    if scorer is not None:
        metrics.update(scorer.metrics())
    if not args.no_eval and run_.keyframes and len(run_.tracker.gaussian_map()):
        start = time.perf_counter()
        try:
            result = metrics.get("_ate_result")
            metrics.update(map_metrics(run_, seq, out, reference_from_world=(
                result.gt_from_est if result is not None else None)))
        except DagsError as exc:
            warn(f"map metrics skipped: {exc}")
        metrics["eval_s"] = time.perf_counter() - start
    write_report(out, metrics, run_, command)
    metrics.pop("_ate_result", None)
    write_json(out / "metrics.json", metrics)
    if args.rerun is not None:
        from dags_slam.viz import log_run

        log_run(args.rerun, run_, seq)
    return metrics


def summary_line(metrics: dict) -> str:
    parts = [f"{metrics['frames_tracked']}/{metrics['frames']} frames tracked",
             f"{metrics['fps']:.1f} FPS", f"{metrics['keyframes']} keyframes",
             f"{metrics['segmentation_calls']} segmentation calls",
             f"{metrics['gaussians']} Gaussians"]
    if "ate_rmse_cm" in metrics:
        parts.append(f"ATE RMSE {metrics['ate_rmse_cm']:.2f} cm")
    if "static_psnr" in metrics:
        parts.append(f"static PSNR {metrics['static_psnr']:.2f} dB")
    elif "psnr" in metrics:
        parts.append(f"PSNR {metrics['psnr']:.2f} dB")
    return ", ".join(parts)


def run(args: argparse.Namespace) -> int:
    argv = getattr(args, "argv", None) or sys.argv[1:]
    command = "dags-slam " + " ".join(shlex.quote(a) for a in argv)
    metrics = execute(args, command)
    print(f"dags-slam run: {summary_line(metrics)}; wrote {args.out}/ (trajectory.txt, "
          "frames.tsv, map.ply, metrics.json, report.md)", file=sys.stderr)
    return 1 if metrics["errors"] else 0
