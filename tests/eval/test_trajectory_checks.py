"""Trajectories that cannot be scored are refused (API: argument + pose index; files: file +
line), non-finite statistics are errors, and the tracked share printed beside every ATE."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dags_slam.datasets import write_trajectory
from dags_slam.errors import DatasetError
from dags_slam.eval import ate, rpe
from dags_slam.eval.report import format_ate_table
from dags_slam.eval.tracked_share import tracked_share
from dags_slam.eval.trajectory_metrics import (
    _check_finite,
    pose_problem,
    read_checked_trajectory,
)
from dags_slam.frames import FrameRecord, frames_path, write_frames_tsv


def wiggle(n=30):
    stamps = np.arange(n) / 30.0
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.from_rotvec(np.outer(np.arange(n), [0.01, 0.02, 0.0])).as_matrix()
    poses[:, 0, 3] = np.linspace(0, 1, n)
    poses[:, 1, 3] = np.sin(np.arange(n) / 4)
    return stamps, poses


def _set(poses, index, fn):
    poses = poses.copy()
    fn(poses[index])
    return poses


BAD_POSES = [
    ("nan-entry", lambda p: p.__setitem__((0, 3), np.nan), "non-finite"),
    ("inf-entry", lambda p: p.__setitem__((1, 1), np.inf), "non-finite"),
    ("position-1e300", lambda p: p.__setitem__((2, 3), 1e300), "beyond ±1e+06 m"),
    ("reflection", lambda p: p.__setitem__((slice(0, 3), 0), -p[:3, 0]), "determinant +1"),
    ("scaled-rotation", lambda p: p.__setitem__((slice(0, 3), slice(0, 3)), 2 * p[:3, :3]),
     "not orthonormal"),
    ("zero-rotation", lambda p: p.__setitem__((slice(0, 3), slice(0, 3)), 0.0), "not orthonormal"),
    ("bottom-row", lambda p: p.__setitem__((3, 0), 0.5), "bottom row"),
]


@pytest.mark.parametrize("damage, fragment", [c[1:] for c in BAD_POSES],
                         ids=[c[0] for c in BAD_POSES])
def test_api_refuses_poses_naming_argument_and_index(damage, fragment):
    stamps, poses = wiggle()
    bad = _set(poses, 7, damage)
    assert pose_problem(stamps, poses) is None
    index, why = pose_problem(stamps, bad)
    assert index == 7 and fragment in why
    pattern = r"estimate: pose 7 \(timestamp 0.233333\) .*" + re.escape(fragment)
    with pytest.raises(ValueError, match=pattern):
        ate(stamps, poses, stamps, bad)
    with pytest.raises(ValueError, match=r"ground truth: pose 7 .*" + re.escape(fragment)):
        rpe(stamps, bad, stamps, poses)


def test_non_finite_stamp_is_refused():
    stamps, poses = wiggle()
    stamps = stamps.copy()
    stamps[4] = np.nan
    with pytest.raises(ValueError, match="estimate: pose 4"):
        ate(wiggle()[0], poses, stamps, poses)


def test_file_checks_name_the_line(tmp_path):
    stamps, poses = wiggle()
    path = tmp_path / "t.txt"
    write_trajectory(path, stamps, poses)
    lines = path.read_text().splitlines()
    fields = lines[11].split()  # pose 10 (line 1 is the header)
    fields[2] = "3e7"
    lines[11] = " ".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"t.txt:12: pose at timestamp 0.333333 position "
                                           r"coordinate 3e\+07 m"):
        read_checked_trajectory(path)


def test_non_finite_statistics_are_errors_not_numbers():
    _check_finite("ATE", {"rmse": 1.0, "mean": 0.5})
    with pytest.raises(DatasetError, match="ATE: rmse, std came out non-finite"):
        _check_finite("ATE", {"rmse": np.inf, "mean": 0.5, "std": np.nan})


def test_tracked_share_from_frames_tsv_or_ground_truth(tmp_path):
    stamps, poses = wiggle(12)
    est = tmp_path / "trajectory.txt"
    keep = [i for i in range(12) if i not in (4, 9)]
    write_trajectory(est, stamps[keep], poses[keep])
    result = ate(stamps, poses, stamps[keep], poses[keep])
    missing = tracked_share(est, stamps[keep], stamps, result.stamps)
    assert missing.source == "ground truth span" and missing.tracked == 10
    # Pairs 0..11 span the whole 11/30 s; the largest gap is around the dropped frame 9 (2/30 s).
    assert missing.covered_s == pytest.approx(11 / 30) and missing.span_s == pytest.approx(11 / 30)
    assert missing.largest_gap_s == pytest.approx(2 / 30)
    assert missing.describe() == ("tracked share unknown (no frames.tsv beside the estimate); "
                                  "the 10 pairs span 0.37 s of the ground truth's 0.37 s "
                                  "(100.0 %), largest gap 0.067 s")
    records = [FrameRecord(i, float(stamps[i]), f"{i}.png", "tracked" if i in keep else
                           ("lost" if i == 4 else "skipped")) for i in range(12)]
    write_frames_tsv(frames_path(est), records)
    share = tracked_share(est, stamps[keep], stamps, result.stamps)
    assert (share.source, share.tracked, share.total, share.lost, share.skipped) == (
        "frames.tsv", 10, 12, 1, 1)
    table = format_ate_table(result, tracked=share.describe())
    assert table.splitlines()[1] == (f"tracked 10 of 12 frames (83.3 %; 1 lost, 1 skipped; "
                                     f"{frames_path(est)})")
    # A frames.tsv from another run (different tracked frames) is not trusted.
    write_frames_tsv(frames_path(est), records[:6])
    stale = tracked_share(est, stamps[keep], stamps, result.stamps)
    assert stale.source == "ground truth span" and "does not match the estimate" in stale.note
