"""Memory of a long `dags_slam.System` run: RSS and the map's size sampled every N frames.

    python benches/system_memory.py SEQ --out DIR [--budget 30000] [--every 50]
                                    [--gt-masks] [--config FILE]

Writes DIR/memory.csv (frame, rss_mib, gaussians, keyframes) and DIR/memory.png, and prints
the frame where the Gaussian budget was reached and the RSS growth over the second half.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path


def rss_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--budget", type=int, default=30000)
    parser.add_argument("--every", type=int, default=50)
    parser.add_argument("--gt-masks", action="store_true")
    parser.add_argument("--config", type=Path, default=None)
    args = parser.parse_args()

    from dags_slam import SlamConfig, System
    from dags_slam.datasets import open_sequence
    from dags_slam.semantics.factory import make_segmenter

    args.out.mkdir(parents=True, exist_ok=True)
    seq = open_sequence(args.sequence)
    config = SlamConfig.from_yaml(args.config)
    config.set("map.max_gaussians", args.budget)
    seg = (make_segmenter(gt_masks=True, sequence_dir=seq.path, frames=seq)
           if args.gt_masks else None)
    system = System(config, segmenter=seg)
    rows = []
    state = {"gaussians": 0, "keyframes": 0}

    def progress(index: int, events) -> None:
        for e in events:
            if e["event"] == "mapped":
                state["keyframes"] += 1
                if "mapping" in e:
                    state["gaussians"] = e["mapping"]["gaussians"]
        if index % args.every == 0:
            rows.append((index, rss_mib(), state["gaussians"], state["keyframes"]))

    start = time.perf_counter()
    run = system.run(seq, progress=progress)
    wall = time.perf_counter() - start
    with open(args.out / "memory.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "rss_mib", "gaussians", "keyframes"])
        w.writerows(rows)
    reached = next((f for f, _, g, _ in rows if g >= args.budget * 0.999), None)
    n = len(rows)
    half = rows[n // 2:]
    growth = (half[-1][1] - half[0][1]) / half[0][1] if half else float("nan")
    over = max(g for _, _, g, _ in rows)
    print(f"{len(run.frames)} frames in {wall:.0f} s ({run.fps:.1f} FPS), "
          f"{len(run.tracked_frames)} tracked; budget {args.budget} reached at frame "
          f"{reached} ({100 * reached / len(run.frames):.1f} %)" if reached is not None else
          f"{len(run.frames)} frames; budget {args.budget} not reached (max {over})")
    print(f"max Gaussians {over} (budget {args.budget}); RSS {half[0][1]:.0f} -> "
          f"{half[-1][1]:.0f} MiB over the second half ({100 * growth:+.1f} %), "
          f"peak {max(r for _, r, _, _ in rows):.0f} MiB")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 3.5), dpi=100)
        ax.plot([r[0] for r in rows], [r[1] for r in rows], color="tab:blue", label="RSS [MiB]")
        ax.set_xlabel("frame")
        ax.set_ylabel("RSS [MiB]")
        ax2 = ax.twinx()
        ax2.plot([r[0] for r in rows], [r[2] for r in rows], color="tab:red",
                 label="Gaussians")
        ax2.axhline(args.budget, color="tab:red", linestyle="--", linewidth=0.8)
        ax2.set_ylabel("Gaussians")
        fig.tight_layout()
        fig.savefig(args.out / "memory.png")
        plt.close(fig)
    except ImportError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
