"""Keyframe image memory over a long run (issue: map model, "Memory"): the tracker runs N frames
(default 1000) over a 300-frame sequence played forward and back (so tracking never breaks), and
the keyframe store's image bytes, the keyframes holding images, the keyframe count and the
process RSS are sampled every 100 frames. Image memory must stay at or below
(images.window + images.sampled_older) keyframes' worth however long the run.

    PYTHONPATH=python python benches/map_memory.py SEQ [--frames 1000] [--feature-mp prior|map]
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import sys
from pathlib import Path

from dags_slam.datasets import open_sequence
from dags_slam.tracking import TrackingRun, load_config, track_sequence


class PingPong:
    """`frames` frames of `seq` played forward and back, with increasing timestamps."""

    def __init__(self, seq, frames: int) -> None:
        self.seq, self.frames = seq, frames
        self.intrinsics, self.path = seq.intrinsics, seq.path
        self.period = 2 * (len(seq) - 1)

    def __len__(self) -> int:
        return self.frames

    def __getitem__(self, i: int):
        k = i % self.period
        frame = self.seq[k if k < len(self.seq) else self.period - k]
        return dataclasses.replace(frame, timestamp=i / 30.0)


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--feature-mp", default="prior", choices=["prior", "map", "map_and_prior"])
    args = parser.parse_args()
    settings = load_config()
    settings.map.set("feature_mp", args.feature_mp)
    seq = PingPong(open_sequence(args.sequence), args.frames)
    window = settings.map.get("images.window") + settings.map.get("images.sampled_older")
    run = TrackingRun()
    rows = []

    def progress(index, result):
        if (index + 1) % 100 == 0:
            t = run.tracker
            rows.append((index + 1, t.keyframe_count, t.keyframes_with_images,
                         t.keyframe_image_bytes / 2**20, len(t.gaussian_map()), rss_mb()))
            n, kfs, kept, mib, gaussians, rss = rows[-1]
            print(f"frame {n:5d}  keyframes {kfs:4d}  with images {kept:3d}  image MiB "
                  f"{mib:7.1f}  Gaussians {gaussians:7d}  RSS MiB {rss:7.1f}", flush=True)

    track_sequence(seq, settings=settings, progress=progress, run=run)
    if not rows:
        print(f"{run.describe_share()}; fewer than 100 frames, nothing sampled")
        return 1
    peak = max(r[3] for r in rows)
    k = seq.intrinsics
    one = int(k.width) * int(k.height) * (3 + 1 + 4) / 2**20
    print(f"{run.describe_share()}; peak image memory {peak:.1f} MiB = "
          f"{peak / one:.1f} frames' worth (bound {window})")
    return 0 if peak <= window * one + 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main())
