"""The hard Gaussian budget over a long sequence: Gaussian count and process RSS at every
keyframe of `dags-slam map`-style mapping with known poses.

    python benches/map_budget.py SEQ --budget 50000 [--iterations 10] [--downscale 1]
                                 [--tracking-set KEY=VALUE ...] [--csv OUT.csv] [--plot OUT.png]

Reports when the budget was first reached (share of the sequence), the largest count seen
(never above the budget), and the RSS growth over the second half of the run. The CSV has,
per keyframe, the RSS and the engine's own heap bytes by part (`Tracker.memory_report()`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

from dags_slam.datasets import open_sequence  # noqa: E402
from dags_slam.mapping import known_poses, load_mapping_config, map_sequence  # noqa: E402
from dags_slam.tracking import TrackingRun, load_config  # noqa: E402


def rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--budget", type=int, required=True)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--downscale", type=int, default=1)
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--tracking-set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a tracking config value, e.g. keyframe.max_keyframes=100")
    parser.add_argument("--csv", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None)
    args = parser.parse_args()
    seq = open_sequence(args.sequence)
    poses = known_poses(seq, args.sequence / "groundtruth.txt")
    settings = load_config()
    settings.map.set("max_gaussians", args.budget)
    for item in args.tracking_set:
        key, _, value = item.partition("=")
        current = settings.tracking.get(key)
        if isinstance(current, bool):
            settings.tracking.set(key, value.lower() in ("1", "true", "yes"))
        else:
            settings.tracking.set(key, type(current)(value))
    mapping = load_mapping_config()
    mapping.set("iterations", args.iterations)
    mapping.set("downscale", args.downscale)
    settings.mapping = mapping
    rows = []
    start = time.perf_counter()
    tracking = TrackingRun()

    def progress(index: int, result: dict) -> None:
        if "mapping" in result:
            held = tracking.tracker.memory_report()
            rows.append((index, result["mapping"]["gaussians"], rss_mib(),
                         time.perf_counter() - start, held))
            if len(rows) % 25 == 0:
                print(f"frame {index}: RSS {rows[-1][2]:.0f} MiB; {held!r}", flush=True)

    run = map_sequence(seq, poses, settings, limit=args.frames, progress=progress, run=tracking)
    frames = run.frames
    peak = max(r[1] for r in rows)
    reached = next((r[0] for r in rows if r[1] >= args.budget), None)
    half = [r for r in rows if r[0] >= frames // 2]
    growth = (half[-1][2] - half[0][2]) / half[0][2] * 100.0 if half else float("nan")
    print(f"{frames} frames, {len(rows)} keyframes, {run.wall_s:.0f} s; budget {args.budget}: "
          f"largest count {peak}; reached at frame {reached} "
          f"({100.0 * reached / frames if reached is not None else float('nan'):.1f} % of the "
          f"sequence); RSS {half[0][2]:.0f} → {half[-1][2]:.0f} MiB over the second half "
          f"({growth:+.2f} %)")
    if args.csv:
        with open(args.csv, "w") as fh:
            fh.write("frame,gaussians,rss_mib,seconds,held_mib,keyframe_mib,point_mib,"
                     "image_mib,gaussian_mib,target_mib,points\n")
            for r in rows:
                h = r[4]
                parts = [h.total_bytes, h.keyframe_bytes, h.point_bytes, h.image_bytes,
                         h.gaussian_bytes, h.mapping_target_bytes]
                fh.write(f"{r[0]},{r[1]},{r[2]:.1f},{r[3]:.1f},"
                         + ",".join(f"{b / 2**20:.2f}" for b in parts) + f",{h.points}\n")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 3.2))
        ax.plot([r[0] for r in rows], [r[1] / 1e3 for r in rows], color="tab:blue")
        ax.axhline(args.budget / 1e3, color="tab:blue", ls=":", lw=1)
        ax.set_xlabel("frame")
        ax.set_ylabel("Gaussians (thousands)", color="tab:blue")
        ax2 = ax.twinx()
        ax2.plot([r[0] for r in rows], [r[2] for r in rows], color="tab:red")
        ax2.set_ylabel("RSS (MiB)", color="tab:red")
        ax2.set_ylim(0, max(r[2] for r in rows) * 1.15)
        ax.set_title(f"{args.sequence.name}: budget {args.budget}, {frames} frames")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
    return 0 if peak <= args.budget else 1


if __name__ == "__main__":
    raise SystemExit(main())
