"""ATE on the real TUM pairs equals the TUM benchmark script's values in shared GOLDEN.md, through
the API and through `dags-slam eval`; evo cross-checks (same pairs on fr1, its own pairing on
fr2/desk)."""

from __future__ import annotations

import copy
import json
import re

import numpy as np
import pytest
from evo.core import metrics, sync
from evo.tools import file_interface

from dags_slam.cli import main
from dags_slam.datasets import read_trajectory
from dags_slam.eval import ate_from_files, rpe, umeyama_alignment

STATS = ("rmse", "mean", "median", "std", "min", "max")


def golden_rows(shared):
    """Parse the table of GOLDEN.md: (gt file, est file, pairs, {stat: value})."""
    rows = []
    for line in (shared / "data" / "evo" / "GOLDEN.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 9 and cells[0].endswith(".txt"):
            values = dict(zip(STATS, (float(c) for c in cells[3:])))
            rows.append((cells[0], cells[1], int(cells[2]), values))
    assert len(rows) == 2
    return rows


def test_ate_matches_tum_script(shared):
    for gt_name, est_name, pairs, golden in golden_rows(shared):
        folder = shared / "data" / "evo"
        result = ate_from_files(folder / gt_name, folder / est_name, max_difference=0.02)
        assert result.pairs == pairs
        for stat in STATS:
            # GOLDEN prints 6 decimals: the 1e-6 m bound covers its rounding.
            assert abs(getattr(result, stat) - golden[stat]) <= 1e-6, (gt_name, stat)
        assert result.errors.shape == (pairs,)


def test_cli_prints_golden_numbers(shared, tmp_path, capsys):
    folder = shared / "data" / "evo"
    for gt_name, est_name, pairs, golden in golden_rows(shared):
        out = tmp_path / gt_name
        code = main(
            ["eval", "--gt", str(folder / gt_name), "--est", str(folder / est_name),
             "--out", str(out)]
        )
        assert code == 0
        printed = capsys.readouterr().out
        assert f"{pairs} pairs" in printed
        for stat in STATS:
            match = re.search(rf"^{stat}\s+([0-9.]+)\s", printed, flags=re.MULTILINE)
            assert match, stat
            assert abs(float(match.group(1)) - golden[stat]) <= 1e-6
        saved = json.loads((out / "ate.json").read_text())
        assert saved["pairs"] == pairs and abs(saved["rmse"] - golden["rmse"]) <= 1e-6
        assert json.loads((out / "rpe.json").read_text())["pairs"] == pairs - 1
        for png in ("trajectory_top.png", "ate_over_time.png"):
            assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_errors_are_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.txt"
    bad.write_text("1.0 0 0 0 0 0 0 1\n2.0 0 0\n")
    assert main(["eval", "--gt", str(bad), "--est", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "bad.txt:2: expected 8 fields" in err
    other = tmp_path / "far.txt"
    other.write_text("100.0 0 0 0 0 0 0 1\n")
    good = tmp_path / "good.txt"
    good.write_text("1.0 0 0 0 0 0 0 1\n")
    assert main(["eval", "--gt", str(good), "--est", str(other)]) == 2
    assert "ATE needs at least 3" in capsys.readouterr().err


def _evo(shared, gt_name, est_name):
    folder = shared / "data" / "evo"
    ref = file_interface.read_tum_trajectory_file(str(folder / gt_name))
    est = file_interface.read_tum_trajectory_file(str(folder / est_name))
    return sync.associate_trajectories(ref, est, max_diff=0.02)


@pytest.mark.parametrize("sim3", [False, True])
def test_fr1_agrees_with_evo_ape(shared, sim3):
    ref, est = _evo(shared, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt")
    est.align(ref, correct_scale=sim3)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    evo_stats = ape.get_all_statistics()
    folder = shared / "data" / "evo"
    ours = ate_from_files(
        folder / "freiburg1_xyz-groundtruth.txt", folder / "freiburg1_xyz-rgbdslam.txt",
        sim3=sim3,
    )
    assert ours.pairs == ref.num_poses == 786
    for stat in STATS:
        assert getattr(ours, stat) == pytest.approx(evo_stats[stat], abs=1e-10)


def test_fr2_desk_pairing_difference_with_evo(shared):
    """evo associates nearest stamps (2225 pairs), the TUM script one-to-one (2223): with evo's
    pairs our alignment reproduces evo's RMSE, so the difference is only the association."""
    ref, est = _evo(shared, "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt")
    assert ref.num_poses == 2225
    scale, rotation, translation = umeyama_alignment(est.positions_xyz, ref.positions_xyz)
    errors = np.linalg.norm(
        est.positions_xyz @ rotation.T + translation - ref.positions_xyz, axis=1
    )
    est.align(ref)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    rmse = np.sqrt(np.mean(errors**2))
    assert rmse == pytest.approx(ape.get_statistic(metrics.StatisticsType.rmse), abs=1e-10)
    assert abs(rmse - 0.008146) <= 1e-6  # GOLDEN.md's evo value
    # evo gives two ground-truth poses (beside a gap in the ground truth) to two estimates each;
    # the one-to-one rule gives each ground-truth pose to one estimate only.
    assert len(np.unique(ref.timestamps)) == 2223 and len(np.unique(est.timestamps)) == 2225


def test_rpe_agrees_with_evo(shared):
    """On fr1/xyz evo and the TUM rule pair the same poses, so every RPE statistic must agree
    (fr2/desk's RPE pair count is checked through the CLI's rpe.json)."""
    gt_name, est_name = "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"
    ref, est = _evo(shared, gt_name, est_name)
    folder = shared / "data" / "evo"
    ours = rpe(*read_trajectory(folder / gt_name), *read_trajectory(folder / est_name))
    assert ours.pairs == 785  # consecutive associated poses
    for relation, key in (
        (metrics.PoseRelation.translation_part, "translation"),
        (metrics.PoseRelation.rotation_angle_deg, "rotation_deg"),
    ):
        evo_rpe = metrics.RPE(relation, delta=1, delta_unit=metrics.Unit.frames)
        evo_rpe.process_data((copy.deepcopy(ref), copy.deepcopy(est)))
        evo_stats = evo_rpe.get_all_statistics()
        for stat in STATS:
            assert getattr(ours, key)[stat] == pytest.approx(evo_stats[stat], abs=1e-9)
