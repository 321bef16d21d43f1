"""RPE known answers (frames and seconds), CLI options, and that the pure modules stay pure."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dags_slam.cli import main
from dags_slam.datasets import read_trajectory, write_trajectory
from dags_slam.eval import ate, rpe


def straight_line(n=50, step=0.1, rate=10.0):
    stamps = np.arange(n) / rate
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = np.arange(n) * step
    return stamps, poses


def test_rpe_zero_under_global_motion_and_known_drift():
    stamps, gt = straight_line()
    world_change = np.eye(4)
    world_change[:3, :3] = Rotation.from_rotvec([0.2, 0.5, -1.0]).as_matrix()
    world_change[:3, 3] = [3.0, -2.0, 1.0]
    moved = world_change @ gt
    result = rpe(stamps, gt, stamps, moved)
    assert result.pairs == 49 and result.translation["max"] < 1e-12
    assert result.rotation_deg["max"] < 1e-5
    # An estimate that moves 0.12 m instead of 0.1 m per frame.
    est = gt.copy()
    est[:, 0, 3] = np.arange(50) * 0.12
    frames = rpe(stamps, gt, stamps, est, delta=2)
    assert frames.pairs == 48
    assert np.allclose(frames.translation_errors, 0.04)
    assert np.allclose(frames.rotation_errors_deg, 0.0)
    seconds = rpe(stamps, gt, stamps, est, delta=0.5, delta_unit="seconds")
    assert seconds.pairs == 45  # pairs i -> i + 5 exist for i < 45
    assert np.allclose(seconds.translation_errors, 0.1)
    # A camera that stays put while the estimate turns 1 degree per frame about its z axis.
    still = np.tile(np.eye(4), (50, 1, 1))
    turning = still.copy()
    turning[:, :3, :3] = Rotation.from_euler("z", np.arange(50)[:, None], degrees=True).as_matrix()
    spin = rpe(stamps, still, stamps, turning, delta=0.3, delta_unit="seconds")
    assert spin.pairs == 47
    assert np.allclose(spin.rotation_errors_deg, 3.0) and np.allclose(spin.translation_errors, 0)
    with pytest.raises(ValueError, match="positive integer"):
        rpe(stamps, gt, stamps, est, delta=1.5)
    with pytest.raises(ValueError, match="delta_unit"):
        rpe(stamps, gt, stamps, est, delta_unit="metres")


def test_cli_sim3_and_max_diff(tmp_path, capsys):
    stamps, gt = straight_line()
    gt[:, 1, 3] = np.sin(np.arange(50) / 5.0)  # not collinear
    est = gt.copy()
    est[:, :3, 3] *= 0.5
    gt_path, est_path = tmp_path / "gt.txt", tmp_path / "est.txt"
    write_trajectory(gt_path, stamps, gt)
    write_trajectory(est_path, stamps + 0.03, est)
    assert main(["eval", "--gt", str(gt_path), "--est", str(est_path)]) == 2
    assert "ATE needs at least 3" in capsys.readouterr().err
    args = ["eval", "--gt", str(gt_path), "--est", str(est_path), "--max-diff", "0.04",
            "--sim3", "--out", str(tmp_path / "out")]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "Sim(3) alignment, 50 pairs" in printed and "scale 2.000000" in printed
    saved = json.loads((tmp_path / "out" / "ate.json").read_text())
    assert saved["scale"] == pytest.approx(2.0, rel=1e-9) and saved["rmse"] < 1e-6
    assert main(["eval", "--gt", str(gt_path), "--est", str(est_path), "--max-diff", "0"]) == 2


def test_ate_api_on_files_round_trip(tmp_path):
    stamps, gt = straight_line()
    gt[:, 2, 3] = np.cos(np.arange(50) / 7.0)
    write_trajectory(tmp_path / "gt.txt", stamps, gt)
    loaded = read_trajectory(tmp_path / "gt.txt")
    assert ate(*loaded, stamps, gt).rmse < 1e-8


def test_pure_modules_do_not_import_the_core():
    code = (
        "import sys, dags_slam.datasets, dags_slam.eval, dags_slam.commands.eval;"
        "print('dags_slam._core' in sys.modules)"
    )
    env_path = str(__import__("pathlib").Path(__file__).resolve().parents[2] / "python")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True,
        env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
    )
    assert out.stdout.strip() == "False"
