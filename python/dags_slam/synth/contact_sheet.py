"""Contact sheet of the synthetic presets: RGB, colour-mapped depth, masks, actor-free RGB.

    PYTHONPATH=python python -m dags_slam.synth.contact_sheet --out docs/synth_contact_sheet.png

One row per preset, two frames per row; each frame shows four panels: the RGB frame, the sensor
depth (turbo colour map, 0.4-5 m, black = hole), the instance masks (one colour per instance,
dimmed where the surface is not moving, i.e. the dynamic mask is off) and the actor-free render.
Frames are rendered in memory (nothing is written but the sheet).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np

from dags_slam.synth.config import PRESETS
from dags_slam.synth.generator import prepare

_PALETTE = np.array(
    [[0, 0, 0], [230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
     [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60]], np.uint8)


def depth_colour(depth: np.ndarray, near=0.4, far=5.0) -> np.ndarray:
    """RGB turbo colour map of metric depth; holes black."""
    x = np.clip((depth - near) / (far - near), 0, 1)
    img = cv2.applyColorMap((x * 255).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]
    img[depth <= 0] = 0
    return img


def mask_colour(instance: np.ndarray, dynamic: np.ndarray) -> np.ndarray:
    img = _PALETTE[instance % len(_PALETTE)].copy()
    still = (instance > 0) & (dynamic == 0)
    img[still] = img[still] // 3
    return img


def sheet(presets: Sequence[str], times: Sequence[float], size=(192, 144), seed=0,
          people_dir: Optional[Path] = None) -> np.ndarray:
    w, h = size
    rows = []
    for preset in presets:
        seq = prepare(preset, frames=int(max(times) * 30) + 2, size=size, seed=seed,
                      people_dir=people_dir, rgb_noise_sigma=0.0)
        panels = []
        for t in times:
            i = int(round(t * 30))
            f = seq.sensor(i)
            panels += [f.rgb, depth_colour(f.depth), mask_colour(f.instance, f.dynamic),
                       f.static_rgb]
        row = np.hstack(panels)
        label = np.full((18, row.shape[1], 3), 255, np.uint8)
        cv2.putText(label, f"{preset}  (t = {', '.join(f'{t:g}' for t in times)} s)  "
                    "RGB | depth | masks | static", (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (0, 0, 0), 1, cv2.LINE_AA)
        rows += [label, row]
    return np.vstack(rows)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/synth_contact_sheet.png"))
    parser.add_argument("--presets", nargs="*", default=list(PRESETS))
    parser.add_argument("--times", nargs="*", type=float, default=[3.0, 9.0])
    parser.add_argument("--size", default="192x144")
    parser.add_argument("--people-dir", type=Path, default=None)
    args = parser.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    img = sheet(args.presets, args.times, (w, h), people_dir=args.people_dir)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), img[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
    mb = args.out.stat().st_size / 1e6
    print(f"wrote {args.out} ({mb:.2f} MB, {img.shape[1]}x{img.shape[0]})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
