"""Robustness of the command line: bad flags, bad output paths and bad frames, one kind per case.

Every case asserts the exact outcome: exit code 2 with the flag / file named on stderr (argparse
refusals included), or the documented handling (a missing --stats folder is created; with
``--on-bad-frame skip`` a bad frame is skipped with a warning). Output paths are checked before
any work, so those cases also assert that nothing was written; bad frames mid-sequence assert
that everything tracked before them is on disk (trajectory + frames.tsv).

The sequences are tiny ``dags-slam synth`` renders (160x120, 10 frames) made once per module.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import dags_slam
from dags_slam.cli import main
from dags_slam.datasets import open_sequence, read_trajectory, write_trajectory
from dags_slam.frames import read_frames_tsv
from dags_slam.synth import generate

# Subprocesses import the package this test imports (site-packages in CI, python/ with PYTHONPATH).
PACKAGE_PATH = str(Path(dags_slam.__file__).resolve().parents[1])


FRAMES = 10
SIZE = (160, 120)
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sequence(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("robust_cli")
    return generate("static", root / "seq", frames=FRAMES, size=SIZE, seed=1)


@pytest.fixture
def seq_copy(sequence, tmp_path) -> Path:
    """A private copy of the sequence a case may damage."""
    return Path(shutil.copytree(sequence, tmp_path / "seq"))


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def frame_files(root: Path, kind: str) -> list[Path]:
    seq = open_sequence(root)
    return [getattr(f, f"{kind}_path") for f in seq]


# ---------------------------------------------------------------------------------------------
# Argument values refused by argparse (exit 2, the flag named), before any work.

BAD_FLAGS = [
    ("track-frames-zero", ["track", "{seq}", "--out", "{tmp}/t.txt", "--frames", "0"],
     "--frames"),
    ("track-frames-negative", ["track", "{seq}", "--out", "{tmp}/t.txt", "--frames", "-5"],
     "--frames"),
    ("track-frames-not-a-number", ["track", "{seq}", "--out", "{tmp}/t.txt", "--frames", "ten"],
     "--frames"),
    ("track-on-bad-frame-unknown",
     ["track", "{seq}", "--out", "{tmp}/t.txt", "--on-bad-frame", "ignore"], "--on-bad-frame"),
    ("synth-frames-zero", ["synth", "--out", "{tmp}/s", "--frames", "0"], "--frames"),
    ("synth-size-negative", ["synth", "--out", "{tmp}/s", "--size", "-3x5"], "--size"),
    ("synth-size-zero", ["synth", "--out", "{tmp}/s", "--size", "0x0"], "--size"),
    ("synth-size-one-number", ["synth", "--out", "{tmp}/s", "--size", "640"], "--size"),
    ("synth-size-three-numbers", ["synth", "--out", "{tmp}/s", "--size", "64x48x3"], "--size"),
    ("synth-size-float", ["synth", "--out", "{tmp}/s", "--size", "64.5x48"], "--size"),
    ("synth-seed-negative", ["synth", "--out", "{tmp}/s", "--seed", "-1"], "--seed"),
    ("synth-seed-too-large", ["synth", "--out", "{tmp}/s", "--seed", str(2**64)], "--seed"),
    ("synth-start-negative", ["synth", "--out", "{tmp}/s", "--start", "-1"], "--start"),
    ("synth-start-infinite", ["synth", "--out", "{tmp}/s", "--start", "inf"], "--start"),
    ("demo-seed-negative", ["demo", "--out", "{tmp}/d", "--seed", "-1"], "--seed"),
    ("demo-frames-negative", ["demo", "--out", "{tmp}/d", "--frames", "-5"], "--frames"),
    ("demo-size-zero", ["demo", "--out", "{tmp}/d", "--size", "0x0"], "--size"),
    ("segment-threads-negative",
     ["segment", "{seq}", "--seg-model", "{tmp}/m.onnx", "--threads", "-1"], "--threads"),
    ("segment-every-zero",
     ["segment", "{seq}", "--seg-model", "{tmp}/m.onnx", "--every", "0"], "--every"),
    ("eval-max-diff-negative",
     ["eval", "--gt", "{tmp}/g.txt", "--est", "{tmp}/e.txt", "--max-diff", "-0.1"], "--max-diff"),
    ("eval-max-diff-nan",
     ["eval", "--gt", "{tmp}/g.txt", "--est", "{tmp}/e.txt", "--max-diff", "nan"], "--max-diff"),
    ("eval-rpe-delta-zero",
     ["eval", "--gt", "{tmp}/g.txt", "--est", "{tmp}/e.txt", "--rpe-delta", "0"], "--rpe-delta"),
    ("eval-plane-unknown",
     ["eval", "--gt", "{tmp}/g.txt", "--est", "{tmp}/e.txt", "--plane", "xx"], "--plane"),
]


@pytest.mark.parametrize("argv, flag", [c[1:] for c in BAD_FLAGS], ids=[c[0] for c in BAD_FLAGS])
def test_bad_numbers_and_choices_exit_2_naming_the_flag(argv, flag, sequence, tmp_path, capsys):
    argv = [a.format(seq=sequence, tmp=tmp_path) for a in argv]
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert f"argument {flag}" in err and "error:" in err
    assert out == ""
    assert list(tmp_path.iterdir()) == []  # refused before any work: nothing written


def test_rpe_delta_fraction_of_a_frame_is_refused(sequence, tmp_path, capsys):
    gt = sequence / "groundtruth.txt"
    code, out, err = run_cli(capsys, "eval", "--gt", gt, "--est", gt, "--rpe-delta", "1.5")
    assert code == 2 and "--rpe-delta must be a whole number of frames, got 1.5" in err
    assert out == ""  # refused before the ATE table


# ---------------------------------------------------------------------------------------------
# Output paths checked before any work (exit 2 naming flag and path; nothing left behind).

def _file(tmp: Path) -> Path:
    path = tmp / "a_file"
    path.write_text("x")
    return path


def _folder(tmp: Path) -> Path:
    path = tmp / "a_folder"
    path.mkdir()
    return path


def _frames_tsv_folder(tmp: Path) -> Path:
    """A trajectory path whose frames.tsv name is taken by a folder."""
    (tmp / "frames.tsv").mkdir()
    return tmp / "trajectory.txt"


BAD_OUTPUTS = [
    # id, argv builder (seq, tmp) -> argv, flag, expected message fragment
    ("track-out-is-a-folder",
     lambda s, t: ["track", s, "--out", _folder(t)], "--out", "is a folder"),
    ("track-out-under-a-file",
     lambda s, t: ["track", s, "--out", _file(t) / "traj.txt"], "--out", "is a file, not a folder"),
    ("track-out-in-proc",
     lambda s, t: ["track", s, "--out", "/proc/dags-slam-x/traj.txt"], "--out", "cannot write"),
    ("track-out-overwrites-groundtruth",
     lambda s, t: ["track", s, "--out", s / "groundtruth.txt"], "--out", "is an input"),
    ("track-frames-tsv-is-a-folder",
     lambda s, t: ["track", s, "--out", _frames_tsv_folder(t)], "--out (its frames.tsv)",
     "is a folder"),
    ("track-stats-is-a-folder",
     lambda s, t: ["track", s, "--out", t / "t.txt", "--stats", _folder(t)], "--stats",
     "is a folder"),
    ("track-stats-same-as-out",
     lambda s, t: ["track", s, "--out", t / "t.txt", "--stats", t / "t.txt"], "--stats",
     "the same file as --out"),
    ("track-stats-under-a-file",
     lambda s, t: ["track", s, "--out", t / "t.txt", "--stats", _file(t) / "s.jsonl"], "--stats",
     "is a file, not a folder"),
    ("eval-out-is-a-file",
     lambda s, t: ["eval", "--gt", s / "groundtruth.txt", "--est", s / "groundtruth.txt",
                   "--out", _file(t)], "--out", "is a file, not a folder"),
    ("eval-out-in-proc",
     lambda s, t: ["eval", "--gt", s / "groundtruth.txt", "--est", s / "groundtruth.txt",
                   "--out", "/proc/dags-slam-x"], "--out", "cannot write"),
    ("segment-out-is-a-file",
     lambda s, t: ["segment", s / "rgb", "--seg-model", t / "missing.onnx", "--out", _file(t)],
     "--out", "is a file, not a folder"),
    ("synth-out-in-proc",
     lambda s, t: ["synth", "--out", "/proc/x", "--frames", "2", "--size", "32x24"], "--out",
     "cannot write"),
    ("synth-out-is-a-file",
     lambda s, t: ["synth", "--out", _file(t), "--frames", "2", "--size", "32x24"], "--out",
     "is a file, not a folder"),
    ("demo-out-is-a-file",
     lambda s, t: ["demo", "--out", _file(t), "--frames", "2", "--size", "32x24"], "--out",
     "is a file, not a folder"),
    ("demo-out-in-proc",
     lambda s, t: ["demo", "--out", "/proc/dags-slam-x", "--frames", "2"], "--out",
     "cannot write"),
]


@pytest.mark.parametrize("build, flag, fragment", [c[1:] for c in BAD_OUTPUTS],
                         ids=[c[0] for c in BAD_OUTPUTS])
def test_bad_output_paths_exit_2_before_any_work(build, flag, fragment, sequence, tmp_path,
                                                 capsys):
    before_seq = sorted(p.name for p in sequence.iterdir())
    argv = build(sequence, tmp_path)
    before_tmp = sorted(p.name for p in tmp_path.iterdir())
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    line = err.strip()
    assert "\n" not in line and line.startswith(f"dags-slam {argv[0]}: error: {flag}")
    assert fragment in line
    assert out == ""  # no table, no tracking summary: refused before the work
    assert sorted(p.name for p in tmp_path.iterdir()) == before_tmp  # no probe left behind
    assert sorted(p.name for p in sequence.iterdir()) == before_seq
    assert (sequence / "groundtruth.txt").stat().st_size > 0


def test_missing_stats_folder_is_created(sequence, tmp_path, capsys):
    stats = tmp_path / "new" / "deeper" / "stats.jsonl"
    code, _, err = run_cli(capsys, "track", sequence, "--out", tmp_path / "t.txt",
                           "--stats", stats)
    assert code == 0, err
    assert len(stats.read_text().splitlines()) == FRAMES


def test_missing_out_folder_is_created_and_probe_leaves_nothing(sequence, tmp_path, capsys):
    out = tmp_path / "a" / "b" / "trajectory.txt"
    code, _, err = run_cli(capsys, "track", sequence, "--out", out, "--frames", "3")
    assert code == 0, err
    assert sorted(p.name for p in out.parent.iterdir()) == ["frames.tsv", "trajectory.txt"]


def test_input_errors_after_output_check_leave_no_folders(tmp_path, capsys):
    out = tmp_path / "new" / "t.txt"
    code, _, err = run_cli(capsys, "track", tmp_path / "no_such_seq", "--out", out)
    assert code == 2 and "no_such_seq" in err and "not found" in err
    assert not (tmp_path / "new").exists()


# ---------------------------------------------------------------------------------------------
# Bad frames mid-sequence: stop with everything so far written, or skip with a warning.

def _corrupt_png(path: Path) -> None:
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + os.urandom(64))


def _truncate_png(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _empty_file(path: Path) -> None:
    path.write_bytes(b"")


def _wrong_size(path: Path) -> None:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(path), cv2.resize(image, (SIZE[0] // 2, SIZE[1] // 2),
                                      interpolation=cv2.INTER_NEAREST))


def _depth_8bit(path: Path) -> None:
    cv2.imwrite(str(path), np.full((SIZE[1], SIZE[0]), 40, np.uint8))


def _rgb_16bit(path: Path) -> None:
    cv2.imwrite(str(path), np.full((SIZE[1], SIZE[0], 3), 4000, np.uint16))


def _deleted(path: Path) -> None:
    path.unlink()


BAD_FRAMES = [
    # id, which image, damage, stderr fragment
    ("rgb-corrupt-png", "rgb", _corrupt_png, "unreadable image"),
    ("rgb-truncated-png", "rgb", _truncate_png, "unreadable image"),
    ("rgb-empty-file", "rgb", _empty_file, "unreadable image"),
    ("rgb-wrong-size", "rgb", _wrong_size, "image is 80x60 but the intrinsics say 160x120"),
    ("rgb-16-bit", "rgb", _rgb_16bit, "colour image must be 8-bit"),
    ("depth-corrupt-png", "depth", _corrupt_png, "unreadable image"),
    ("depth-wrong-size", "depth", _wrong_size, "image is 80x60 but the intrinsics say 160x120"),
    ("depth-8-bit", "depth", _depth_8bit, "depth image must be single-channel uint16"),
]
BAD_AT = 5


@pytest.mark.parametrize("kind, damage, fragment", [c[1:] for c in BAD_FRAMES],
                         ids=[c[0] for c in BAD_FRAMES])
def test_bad_frame_stops_with_everything_so_far_written(kind, damage, fragment, seq_copy,
                                                        tmp_path, capsys):
    bad = frame_files(seq_copy, kind)[BAD_AT]
    damage(bad)
    out = tmp_path / "run" / "trajectory.txt"
    code, _, err = run_cli(capsys, "track", seq_copy, "--out", out)
    assert code == 2
    line = err.strip()
    assert "\n" not in line and line.startswith("dags-slam track: error: frame 5: ")
    assert str(bad) in line and fragment in line and "--on-bad-frame skip" in line
    assert str(out) in line  # says where the frames tracked so far are
    truth = open_sequence(seq_copy).timestamps
    stamps, _ = read_trajectory(out)
    np.testing.assert_allclose(stamps, truth[:BAD_AT], atol=1e-6)
    rows = read_frames_tsv(out.parent / "frames.tsv")
    assert [r.index for r in rows] == list(range(FRAMES))  # every input frame accounted for
    assert [r.status for r in rows] == ["tracked"] * BAD_AT + ["skipped"] * (FRAMES - BAD_AT)
    assert "bad frame, run stopped" in rows[BAD_AT].note and fragment in rows[BAD_AT].note
    assert all("not processed" in r.note for r in rows[BAD_AT + 1:])
    assert rows[BAD_AT].rgb == frame_files(seq_copy, "rgb")[BAD_AT].name


@pytest.mark.parametrize("kind, damage, fragment", [c[1:] for c in BAD_FRAMES[::3]],
                         ids=[c[0] + "-skip" for c in BAD_FRAMES[::3]])
def test_bad_frame_skipped_with_a_warning(kind, damage, fragment, seq_copy, tmp_path, capsys):
    bad = frame_files(seq_copy, kind)[BAD_AT]
    damage(bad)
    out = tmp_path / "trajectory.txt"
    code, _, err = run_cli(capsys, "track", seq_copy, "--out", out, "--on-bad-frame", "skip")
    assert code == 0, err
    assert f"dags-slam track: warning: frame {BAD_AT} skipped: {bad}" in err and fragment in err
    assert "tracked 9 of 10 frames (90.0 %; 0 lost, 1 skipped)" in err
    truth = open_sequence(seq_copy).timestamps
    stamps, _ = read_trajectory(out)
    np.testing.assert_allclose(stamps, np.delete(truth, BAD_AT), atol=1e-6)
    rows = read_frames_tsv(tmp_path / "frames.tsv")
    assert [r.status for r in rows].count("skipped") == 1 and rows[BAD_AT].status == "skipped"


def test_missing_listed_image_is_refused_before_any_work(seq_copy, tmp_path, capsys):
    bad = frame_files(seq_copy, "rgb")[BAD_AT]
    bad.unlink()
    out = tmp_path / "trajectory.txt"
    code, _, err = run_cli(capsys, "track", seq_copy, "--out", out)
    assert code == 2 and str(bad) in err and "rgb.txt" in err and "not found" in err
    assert not out.exists()  # nothing was computed, nothing is lost


def test_corrupt_instance_mask_stops_the_run(seq_copy, tmp_path, capsys):
    stem = frame_files(seq_copy, "rgb")[BAD_AT].stem
    mask = seq_copy / "masks" / f"{stem}.png"
    _corrupt_png(mask)
    out = tmp_path / "trajectory.txt"
    code, _, err = run_cli(capsys, "track", seq_copy, "--out", out, "--gt-masks")
    assert code == 2 and str(mask) in err and "frame 5" in err
    assert len(read_trajectory(out)[0]) == BAD_AT


# ---------------------------------------------------------------------------------------------
# Sequences in which nothing can be tracked: exit 2, not identity poses with exit 0.

def _all_depth(value: int):
    def damage(root: Path) -> None:
        for path in frame_files(root, "depth"):
            cv2.imwrite(str(path), np.full((SIZE[1], SIZE[0]), value, np.uint16))
    return damage


def _tiny_depth_scale(root: Path) -> None:
    text = (root / "intrinsics.yaml").read_text().splitlines()
    text = [line for line in text if not line.startswith("depth_scale")]
    (root / "intrinsics.yaml").write_text("\n".join(text + ["depth_scale: 1.0e-6"]) + "\n")


def _black_rgb(root: Path) -> None:
    for path in frame_files(root, "rgb"):
        cv2.imwrite(str(path), np.zeros((SIZE[1], SIZE[0], 3), np.uint8))


UNTRACKABLE = [
    ("all-zero-depth", _all_depth(0), "no depth at all"),
    ("all-saturated-depth", _all_depth(65535), "median 13.1 m"),
    ("depth-scale-1e-6", _tiny_depth_scale, "depth_scale"),
    ("all-black-rgb", _black_rgb, "the first frame has 0 ORB features"),
]


@pytest.mark.parametrize("damage, fragment", [c[1:] for c in UNTRACKABLE],
                         ids=[c[0] for c in UNTRACKABLE])
def test_nothing_tracked_exits_2_and_keeps_the_frame_table(damage, fragment, seq_copy, tmp_path,
                                                          capsys):
    damage(seq_copy)
    out = tmp_path / "trajectory.txt"
    code, _, err = run_cli(capsys, "track", seq_copy, "--out", out)
    assert code == 2
    assert "dags-slam track: error:" in err and fragment in err
    if not (tmp_path / "frames.tsv").exists():  # refused when the camera was read
        assert "depth_scale" in err and "intrinsics.yaml" in err
        return
    assert "no frame was tracked after the first" in err
    rows = read_frames_tsv(tmp_path / "frames.tsv")
    assert len(rows) == FRAMES and [r.status for r in rows[1:]] == ["lost"] * (FRAMES - 1)
    assert len(read_trajectory(out)[0]) == 1  # only the initialising frame, never a lost one


# ---------------------------------------------------------------------------------------------
# eval: trajectories that cannot be scored, and a closed output pipe.

def _trajectory_with(tmp: Path, row: int, column: int, value: float) -> Path:
    stamps = np.arange(20) / 30.0
    poses = np.tile(np.eye(4), (20, 1, 1))
    poses[:, 0, 3] = np.linspace(0, 1, 20)
    poses[:, 1, 3] = np.sin(np.arange(20) / 4)
    path = tmp / "traj.txt"
    write_trajectory(path, stamps, poses)
    lines = path.read_text().splitlines()
    fields = lines[row + 1].split()
    fields[column] = repr(value)
    lines[row + 1] = " ".join(fields)
    path.write_text("\n".join(lines) + "\n")
    return path


BAD_TRAJECTORIES = [
    # id, (row, column, value), which file, message fragment; line = row + 2 (header line 1)
    ("est-position-1e300", (3, 1, 1e300), "est", "position coordinate 1e+300 m is beyond"),
    ("est-position-2e6", (4, 3, -2e6), "est", "position coordinate 2e+06 m is beyond"),
    ("est-quaternion-overflows", (5, 4, 1e200), "est", "rotation is not orthonormal"),
    ("gt-position-1e7", (6, 2, 1e7), "gt", "position coordinate 1e+07 m is beyond"),
]


@pytest.mark.parametrize("edit, which, fragment", [c[1:] for c in BAD_TRAJECTORIES],
                         ids=[c[0] for c in BAD_TRAJECTORIES])
def test_eval_refuses_absurd_trajectories_naming_file_and_line(edit, which, fragment, tmp_path,
                                                              capsys):
    bad = _trajectory_with(tmp_path, *edit)
    good = tmp_path / "good.txt"
    good_stamps = np.arange(20) / 30.0
    good_poses = np.tile(np.eye(4), (20, 1, 1))
    good_poses[:, 0, 3] = np.linspace(0, 1, 20)
    good_poses[:, 1, 3] = np.sin(np.arange(20) / 4)
    write_trajectory(good, good_stamps, good_poses)
    gt, est = (good, bad) if which == "est" else (bad, good)
    code, out, err = run_cli(capsys, "eval", "--gt", gt, "--est", est)
    assert code == 2 and out == ""  # no table of inf / nan
    assert f"{bad}:{edit[0] + 2}:" in err and fragment in err


def test_eval_into_a_closed_pipe_exits_quietly(tmp_path):
    """`| true` closes the pipe before the table is written: a broken pipe every time."""
    stamps = np.arange(40) / 30.0
    poses = np.tile(np.eye(4), (40, 1, 1))
    poses[:, 0, 3] = np.linspace(0, 1, 40)
    poses[:, 2, 3] = np.cos(np.arange(40) / 5)
    path = tmp_path / "t.txt"
    write_trajectory(path, stamps, poses)
    env = {**os.environ, "PYTHONPATH": PACKAGE_PATH}
    proc = subprocess.run(
        f"{sys.executable} -m dags_slam eval --gt {path} --est {path} | true; "
        "echo status=${PIPESTATUS[0]}",
        shell=True, executable="/bin/bash", capture_output=True, text=True, env=env, timeout=120,
    )
    assert proc.stdout.strip() == "status=141"
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr
