"""`dags-slam demo`: generates, reads back and summarises a short sequence."""

from __future__ import annotations

import cv2
import numpy as np

from dags_slam.cli import main
from dags_slam.commands.demo import summarise_sequence


def test_demo_writes_and_summarises_a_sequence(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--frames", "8", "--size", "96x72"])
    assert rc == 0
    text = capsys.readouterr().out
    assert str(out) in text and "dynamic pixels" in text and "depth holes" in text
    summary = summarise_sequence(out)
    assert summary["frames"] == 8 and summary["size"] == "96x72"
    assert summary["actors"] == 2 and summary["classes"] == {"1": 0, "2": 0}
    # The shares are those of the written files.
    dyn = [(cv2.imread(str(p), cv2.IMREAD_UNCHANGED) > 0).mean()
           for p in sorted((out / "dynamic").glob("*.png"))]
    holes = [(cv2.imread(str(p), cv2.IMREAD_UNCHANGED) == 0).mean()
             for p in sorted((out / "depth").glob("*.png"))]
    assert summary["dynamic_pixel_share"] == np.mean(dyn)
    assert summary["depth_hole_share"] == np.mean(holes)
    assert 0.0 < summary["depth_hole_share"] < 0.5
