"""Fixtures of the semantics tests: a two-frame TUM-layout sequence from the real TUM frame."""

from __future__ import annotations

import shutil

import pytest


@pytest.fixture
def tum_sequence(shared):
    """Factory: write a two-frame sequence (the real TUM frame twice) at a given folder."""

    def make(root):
        frame = shared / "data" / "tum_frame"
        (root / "rgb").mkdir(parents=True)
        (root / "depth").mkdir()
        lines_rgb, lines_depth = ["# rgb"], ["# depth"]
        for k, stamp in enumerate((100.0, 100.033)):
            name = f"{stamp:.6f}.png"
            shutil.copy(frame / "TUM_color.png", root / "rgb" / name)
            shutil.copy(frame / "TUM_depth.png", root / "depth" / name)
            lines_rgb.append(f"{stamp:.6f} rgb/{name}")
            lines_depth.append(f"{stamp + 0.001 * k:.6f} depth/{name}")
        (root / "rgb.txt").write_text("\n".join(lines_rgb) + "\n")
        (root / "depth.txt").write_text("\n".join(lines_depth) + "\n")
        return root

    return make
