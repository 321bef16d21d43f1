"""`dags-slam demo`: generates, reads back, summarises, tracks and evaluates a short sequence."""

from __future__ import annotations

import cv2
import numpy as np

from dags_slam.cli import main
from dags_slam.commands.demo import summarise_sequence


def test_demo_writes_and_summarises_a_sequence(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--frames", "8", "--size", "96x72", "--no-track"])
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


def test_demo_tracks_and_scores_the_sequence(tmp_path, capsys):
    import json

    from dags_slam.datasets import read_trajectory
    from dags_slam.eval import ate_from_files

    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--frames", "20", "--size", "320x240"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "GT-mask prior ATE RMSE" in text and "no prior" in text
    report = json.loads((out / "demo.json").read_text())
    for name in ("gt_masks", "no_prior"):
        entry = report["tracking"][name]
        stamps, poses = read_trajectory(entry["trajectory"])
        assert len(stamps) == 20 and entry["lost_frames"] == 0
        # The reported ATE is the one the evaluation toolkit computes from the written files.
        again = ate_from_files(out / "groundtruth.txt", entry["trajectory"])
        assert abs(again.rmse - entry["ate_rmse_m"]) < 1e-6
        assert entry["ate_pairs"] == 20
    assert report["tracking"]["gt_masks"]["ate_rmse_m"] < 0.02
