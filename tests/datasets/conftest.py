"""Builders of small TUM-layout sequence folders from the real TUM frame in ``shared``."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable, Optional, Sequence

import pytest


@pytest.fixture()
def tum_frame(shared: Path) -> Path:
    return shared / "data" / "tum_frame"


@pytest.fixture()
def make_sequence(tmp_path: Path, tum_frame: Path) -> Callable[..., Path]:
    """Write a TUM-layout folder whose every image is a copy of the real TUM frame.

    ``rgb_stamps`` / ``depth_stamps`` give the listed stamps; ``gt`` rows are written verbatim to
    groundtruth.txt (``None``: no ground truth).
    """

    def build(
        name: str = "rgbd_dataset_freiburg1_test",
        rgb_stamps: Sequence[float] = (1.0, 1.0333, 1.0667),
        depth_stamps: Sequence[float] = (1.005, 1.0383, 1.0617),
        gt: Optional[Sequence[str]] = None,
    ) -> Path:
        root = tmp_path / name
        (root / "rgb").mkdir(parents=True)
        (root / "depth").mkdir()
        rgb_lines = ["# color images", "# timestamp filename"]
        for stamp in rgb_stamps:
            shutil.copy(tum_frame / "TUM_color.png", root / "rgb" / f"{stamp:.6f}.png")
            rgb_lines.append(f"{stamp:.6f} rgb/{stamp:.6f}.png")
        depth_lines = ["# depth maps", "# timestamp filename"]
        for stamp in depth_stamps:
            shutil.copy(tum_frame / "TUM_depth.png", root / "depth" / f"{stamp:.6f}.png")
            depth_lines.append(f"{stamp:.6f} depth/{stamp:.6f}.png")
        (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
        (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")
        if gt is not None:
            (root / "groundtruth.txt").write_text(
                "# timestamp tx ty tz qx qy qz qw\n" + "\n".join(gt) + "\n"
            )
        return root

    return build
