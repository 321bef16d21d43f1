"""Lost frames are never written as poses: trajectory.txt holds the tracked frames, frames.tsv
every input frame's status; runs that stop (bad frame, Ctrl-C, nothing tracked) keep what they
computed. Truth: the sequence's own rgb.txt stamps and file names, and frames made untrackable on
purpose (black colour images: no ORB feature, so the tracker cannot but lose them)."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from dags_slam.cli import main
from dags_slam.datasets import open_sequence, read_trajectory
from dags_slam.errors import DatasetError
from dags_slam.frames import (
    STATUSES,
    TRACKED_STATUSES,
    FrameRecord,
    frames_path,
    read_frames_tsv,
    track_to_files,
    write_frames_tsv,
)
from dags_slam.synth import generate
from dags_slam.tracking import (
    BadFrameError,
    NoFrameTrackedError,
    TrackingRun,
    track_sequence,
)

FRAMES = 12
SIZE = (160, 120)
BLACK = (5, 6)  # frames made untrackable


@pytest.fixture(scope="module")
def with_lost_frames(tmp_path_factory) -> Path:
    root = generate("static", tmp_path_factory.mktemp("lost") / "seq", frames=FRAMES, size=SIZE,
                    seed=2)
    seq = open_sequence(root)
    for index in BLACK:
        cv2.imwrite(str(seq[index].rgb_path), np.zeros((SIZE[1], SIZE[0], 3), np.uint8))
    return root


def rgb_list(root: Path) -> list[tuple[float, str]]:
    """(stamp, file name) of rgb.txt, read independently of the loader."""
    rows = []
    for line in (root / "rgb.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            stamp, name = line.split()
            rows.append((float(stamp), Path(name).name))
    return rows


def test_lost_frames_are_left_out_of_the_trajectory(with_lost_frames, tmp_path, capsys):
    out = tmp_path / "trajectory.txt"
    assert main(["track", str(with_lost_frames), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    rows = read_frames_tsv(tmp_path / "frames.tsv")
    truth = rgb_list(with_lost_frames)
    assert [(r.index, round(r.timestamp, 6), r.rgb) for r in rows] == [
        (i, round(t, 6), name) for i, (t, name) in enumerate(truth)
    ]
    statuses = [r.status for r in rows]
    assert [statuses[i] for i in BLACK] == ["lost", "lost"]
    others = [s for i, s in enumerate(statuses) if i not in BLACK]
    assert all(s in TRACKED_STATUSES for s in others)
    assert "relocalised" in others or "recovered" in others  # it came back after the gap
    stamps, _ = read_trajectory(out)
    expected = [t for i, (t, _) in enumerate(truth) if i not in BLACK]
    np.testing.assert_allclose(stamps, expected, atol=1e-6)
    assert "tracked 10 of 12 frames (83.3 %; 2 lost, 0 skipped)" in err

    # eval reports the share from frames.tsv beside the estimate.
    assert main(["eval", "--gt", str(with_lost_frames / "groundtruth.txt"), "--est", str(out),
                 "--out", str(tmp_path / "report")]) == 0
    printed = capsys.readouterr().out
    assert f"tracked 10 of 12 frames (83.3 %; 2 lost, 0 skipped; {tmp_path / 'frames.tsv'})" \
        in printed
    assert "10 pairs" in printed


def test_api_run_keeps_engine_states_and_tracked_poses_apart(with_lost_frames):
    run = track_sequence(open_sequence(with_lost_frames))
    assert len(run.stats) == FRAMES and [run.stats[i]["state"] for i in BLACK] == ["lost"] * 2
    assert [s["frame_index"] for s in run.stats] == list(range(FRAMES))
    assert run.timestamps.shape == (FRAMES - 2,) and run.world_from_camera.shape == (10, 4, 4)
    counts = run.counts()
    assert counts["lost"] == 2 and counts["skipped"] == 0 and sum(counts.values()) == FRAMES
    assert run.tracked_share == pytest.approx(10 / 12)


def test_interrupted_run_writes_what_it_has(with_lost_frames, tmp_path):
    seq = open_sequence(with_lost_frames)

    def prior(frame, index):
        if index == 3:
            raise KeyboardInterrupt
        return None

    out = tmp_path / "t.txt"
    with pytest.raises(KeyboardInterrupt):
        track_to_files(seq, out, prior=prior)
    rows = read_frames_tsv(frames_path(out))
    assert [r.status for r in rows] == ["tracked"] * 3 + ["skipped"] * (FRAMES - 3)
    assert all(r.note == "not processed: run interrupted" for r in rows[3:])
    assert len(read_trajectory(out)[0]) == 3


def test_bad_frame_error_carries_the_partial_run(with_lost_frames, tmp_path):
    root = Path(shutil.copytree(with_lost_frames, tmp_path / "seq"))
    seq = open_sequence(root)
    seq[2].depth_path.write_bytes(b"not a png")
    run = TrackingRun()
    with pytest.raises(BadFrameError, match=r"frame 2: .*unreadable image") as info:
        track_sequence(seq, run=run)
    assert info.value.run is run and [r.status for r in run.frames[:2]] == ["tracked"] * 2
    assert len(run.frames) == FRAMES and run.timestamps.shape == (2,)
    warnings_seen = []
    skipped = track_sequence(open_sequence(root), on_bad_frame="skip",
                             warn=warnings_seen.append)
    assert [r.status for r in skipped.frames][2] == "skipped"
    assert len(warnings_seen) == 1 and "frame 2 skipped" in warnings_seen[0]


@pytest.mark.parametrize("keep_stats", [True, False])
def test_nothing_tracked_is_an_error_with_the_run(with_lost_frames, tmp_path, keep_stats):
    root = Path(shutil.copytree(with_lost_frames, tmp_path / "seq"))
    for path in (root / "depth").iterdir():
        cv2.imwrite(str(path), np.zeros((SIZE[1], SIZE[0]), np.uint16))
    with pytest.raises(NoFrameTrackedError, match="no frame was tracked after the first") as info:
        track_sequence(open_sequence(root), keep_stats=keep_stats)
    assert info.value.run.counts()["lost"] == FRAMES - 1
    assert len(info.value.run.stats) == (FRAMES if keep_stats else 0)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"on_bad_frame": "ignore"}, "on_bad_frame"),
    ({"limit": 0}, "limit"),
    ({"limit": 2.5}, "limit"),
], ids=["policy-unknown", "limit-zero", "limit-float"])
def test_api_arguments_are_checked(with_lost_frames, kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        track_sequence(open_sequence(with_lost_frames), **kwargs)


def test_frames_tsv_round_trip_and_name_rule(tmp_path):
    assert frames_path(tmp_path / "trajectory.txt") == tmp_path / "frames.tsv"
    assert frames_path(tmp_path / "traj_a.txt") == tmp_path / "traj_a.frames.tsv"
    records = [FrameRecord(i, 100.0 + i / 30, f"{i}.png", s, "a\tnote\nwith breaks" if i else "")
               for i, s in enumerate(STATUSES)]
    write_frames_tsv(tmp_path / "f.tsv", records)
    back = read_frames_tsv(tmp_path / "f.tsv")
    assert [(r.index, r.rgb, r.status) for r in back] == [(r.index, r.rgb, r.status)
                                                          for r in records]
    assert back[1].note == "a note with breaks"
    np.testing.assert_allclose([r.timestamp for r in back], [r.timestamp for r in records],
                               atol=1e-6)
    (tmp_path / "g.tsv").write_text("frame\ttimestamp\trgb\tstatus\tnote\n0\t1.0\ta.png\tgone\t\n")
    with pytest.raises(DatasetError, match=r"g.tsv:2: status 'gone'"):
        read_frames_tsv(tmp_path / "g.tsv")
