"""`dags-slam map SEQ --poses TRAJ --out DIR` end to end on a short generated sequence:
the outputs (map.ply readable by `dags_slam.io.read_ply`, metrics.json, renders), that the
optimisation improves the held-out PSNR over the inserted map alone, the budget, the
hard-mask and w = 1 variants, and clear errors for bad poses."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dags_slam import io
from dags_slam.cli import main
from dags_slam.synth import generate

FRAMES = 24
SIZE = (160, 120)


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return generate("static", tmp_path_factory.mktemp("map_cmd") / "seq", frames=FRAMES,
                    size=SIZE, seed=2)


@pytest.fixture(scope="module")
def walking(tmp_path_factory):
    return generate("walking_xyz", tmp_path_factory.mktemp("map_walk") / "seq", frames=FRAMES,
                    size=SIZE, seed=3)


def run_map(seq, out, *extra):
    code = main(["map", str(seq), "--poses", str(seq / "groundtruth.txt"), "--out", str(out),
                 *extra])
    return code


def test_map_writes_the_static_map_metrics_and_renders(room, tmp_path):
    assert run_map(room, tmp_path / "a", "--iterations", "15", "--downscale", "1") == 0
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    for key in ("psnr", "ssim", "depth_l1_cm", "sensor_depth_l1_cm", "keyframes", "gaussians",
                "static_gaussians", "ms_per_iteration", "eval_frames",
                "reconstruction_accuracy_cm", "reconstruction_completion_ratio"):
        assert key in metrics, key
    g = io.read_ply(tmp_path / "a" / "map.ply")
    assert g["means"].shape == (metrics["static_gaussians"], 3)
    assert np.all((g["motion_prob"] >= 0) & (g["motion_prob"] <= metrics["tau"]))
    assert len(list((tmp_path / "a" / "frames").glob("*.png"))) >= 1
    # Held-out frames are non-keyframes.
    assert metrics["eval_frames"] and metrics["keyframes"] < FRAMES
    # The optimisation improves the map over insertion alone.
    assert run_map(room, tmp_path / "b", "--iterations", "0", "--downscale", "1") == 0
    before = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert metrics["psnr"] > before["psnr"] + 1.0, (metrics["psnr"], before["psnr"])
    assert metrics["depth_l1_cm"] < 3.0


def test_closing_refinement_improves_the_held_out_map(room, tmp_path):
    assert run_map(room, tmp_path / "a", "--iterations", "4") == 0
    assert run_map(room, tmp_path / "b", "--iterations", "4", "--final-iterations", "60") == 0
    plain = json.loads((tmp_path / "a" / "metrics.json").read_text())
    refined = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert plain["final_iterations"] == 0 and refined["final_iterations"] == 60
    assert refined["final_refinement_s"] > 0.0
    assert refined["psnr"] > plain["psnr"] + 0.5, (refined["psnr"], plain["psnr"])


def test_budget_bounds_the_gaussian_count(room, tmp_path):
    cfg = tmp_path / "map.yaml"
    cfg.write_text("max_gaussians: 1500\n")
    assert run_map(room, tmp_path / "c", "--iterations", "4", "--map-config", str(cfg),
                   "--no-eval") == 0
    metrics = json.loads((tmp_path / "c" / "metrics.json").read_text())
    assert metrics["gaussians"] == 1500


@pytest.mark.parametrize("weighting", ["none", "hard_mask"])
def test_weighting_variants_run_with_a_prior(walking, tmp_path, weighting):
    out = tmp_path / weighting
    assert run_map(walking, out, "--iterations", "4", "--gt-masks", "--weighting",
                   weighting) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["weighting"] == weighting and "static_psnr" in metrics
    if weighting == "hard_mask":
        assert metrics["static_gaussians"] == metrics["gaussians"]


def test_bad_poses_are_errors_naming_the_file(room, tmp_path, capsys):
    short = tmp_path / "short.txt"
    lines = (room / "groundtruth.txt").read_text().splitlines()
    short.write_text("\n".join(lines[:5]) + "\n")
    assert main(["map", str(room), "--poses", str(short), "--out", str(tmp_path / "d")]) == 2
    assert "short.txt" in capsys.readouterr().err
    missing = tmp_path / "none.txt"
    assert main(["map", str(room), "--poses", str(missing), "--out", str(tmp_path / "e")]) == 2
    assert "none.txt" in capsys.readouterr().err
