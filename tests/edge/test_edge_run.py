"""``dags-slam-edge run`` against ``dags-slam run``: the same engine, configs, prior flags and
outputs. In deterministic mode both give the same trajectory, frames.tsv and map.ply byte for
byte (the second implementation here is the Python front end: its sequence reader, mask
readers, corruption with numpy's generator and scipy's distance transform, and its writers)."""

from __future__ import annotations

import json
import os
import pty
import select
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from dags_slam.cli import main
from dags_slam.synth import generate

FRAMES = 24
SIZE = (160, 120)
#: metrics.json values that depend on timing or the process, not on the computation.
TIMING_KEYS = {"wall_s", "fps", "latency_ms", "peak_rss_mb"}
#: Means over keyframes (numpy sums pairwise, the binary in order) and the ATE (numpy's SVD in
#: the Python alignment, nalgebra's in the binary's): equal to rounding.
MEAN_KEYS = {"flip_ratio", "mapping_iterations_per_keyframe", "ate_rmse_cm", "ate_mean_cm",
             "ate_max_cm", "ate_std_cm"}


@pytest.fixture(scope="module")
def walking(tmp_path_factory):
    return generate("walking_xyz", tmp_path_factory.mktemp("edge") / "seq", frames=FRAMES,
                    size=SIZE, seed=4)


def edge(binary: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(binary), *args], capture_output=True, text=True, timeout=600)


def python_run(seq: Path, out: Path, *flags: str) -> None:
    assert main(["run", str(seq), "--out", str(out), "--deterministic", "--no-eval",
                 *flags]) == 0


def edge_run(binary: Path, seq: Path, out: Path, *flags: str) -> dict:
    done = edge(binary, "run", str(seq), "--out", str(out), "--deterministic", "--quiet",
                *flags)
    assert done.returncode == 0, done.stderr
    return json.loads((out / "metrics.json").read_text())


def frame_rows(path: Path, with_notes: bool) -> list:
    rows = [line.split("\t") for line in (path / "frames.tsv").read_text().splitlines()]
    return rows if with_notes else [r[:4] for r in rows]


def assert_same_outputs(a: Path, b: Path, notes: bool = True) -> None:
    """``notes=False``: the note column (error texts, worded by each side) is not compared."""
    for name in ("trajectory.txt", "map.ply"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert frame_rows(a, notes) == frame_rows(b, notes)
    ma = json.loads((a / "metrics.json").read_text())
    mb = json.loads((b / "metrics.json").read_text())
    assert set(ma) == set(mb)
    for key in set(ma) - TIMING_KEYS - MEAN_KEYS:
        assert ma[key] == mb[key], key
    for key in MEAN_KEYS & set(ma):
        assert mb[key] == pytest.approx(ma[key], rel=1e-9), key
    assert set(ma["latency_ms"]) == set(mb["latency_ms"])


@pytest.mark.parametrize("flags", [
    ("--gt-masks",),
    ("--gt-masks", "--prior-corruption", "severe", "--prior-seed", "3"),
    ("--gt-masks", "--prior-corruption", "mild"),
    (),
], ids=["gt-masks", "severe", "mild", "no-prior"])
def test_deterministic_run_equals_the_python_run(edge_bin, walking, tmp_path, flags):
    python_run(walking, tmp_path / "py", *flags)
    metrics = edge_run(edge_bin, walking, tmp_path / "edge", *flags)
    assert_same_outputs(tmp_path / "py", tmp_path / "edge")
    assert metrics["frames"] == FRAMES
    assert metrics["prior"] == ("gt-masks" if flags else "none")
    if flags:
        assert metrics["segmentation_calls"] >= 1
    assert metrics["ate_pairs"] >= 3


def test_a_mask_folder_elsewhere_keeps_unclassed_movers(edge_bin, walking, tmp_path):
    masks = tmp_path / "masks"
    shutil.copytree(walking / "masks", masks)
    python_run(walking, tmp_path / "py", "--masks", str(masks))
    metrics = edge_run(edge_bin, walking, tmp_path / "edge", "--masks", str(masks))
    assert_same_outputs(tmp_path / "py", tmp_path / "edge")
    assert metrics["prior"] == "masks"


def test_a_bad_frame_stops_or_is_skipped_like_the_python_run(edge_bin, walking, tmp_path):
    seq = tmp_path / "seq"
    shutil.copytree(walking, seq)
    rgb = sorted((seq / "rgb").iterdir())[10]
    rgb.write_bytes(b"not a png")
    stopped = edge(edge_bin, "run", str(seq), "--out", str(tmp_path / "stop"), "--gt-masks",
                   "--deterministic", "--quiet")
    assert stopped.returncode == 2
    assert "frame 10" in stopped.stderr and rgb.name in stopped.stderr
    rows = (tmp_path / "stop" / "frames.tsv").read_text().splitlines()
    assert len(rows) == FRAMES + 1
    assert rows[11].split("\t")[3] == "skipped" and "run stopped" in rows[11]
    assert (tmp_path / "stop" / "trajectory.txt").is_file()
    python_run(seq, tmp_path / "py", "--gt-masks", "--on-bad-frame", "skip")
    edge_run(edge_bin, seq, tmp_path / "edge", "--gt-masks", "--on-bad-frame", "skip")
    assert_same_outputs(tmp_path / "py", tmp_path / "edge", notes=False)
    row = frame_rows(tmp_path / "edge", True)[11]
    assert row[3] == "skipped" and rgb.name in row[4]


def test_concurrent_run_with_one_and_two_threads(edge_bin, walking, tmp_path):
    for threads in ("1", "2"):
        out = tmp_path / threads
        done = edge(edge_bin, "run", str(walking), "--out", str(out), "--gt-masks",
                    "--threads", threads, "--backend", "cpu")
        assert done.returncode == 0, done.stderr
        assert "frame 24/24" in done.stderr  # the progress line
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["mode"] == "concurrent"
        assert metrics["frames_tracked"] == FRAMES
        assert metrics["ate_rmse_cm"] < 5.0


@pytest.mark.parametrize("args, message", [
    (["run", "{missing}", "--out", "{out}"], "not found"),
    (["run", "{seq}", "--out", "{out}", "--config", "{missing}"], "cannot read the config"),
    (["run", "{seq}", "--out", "{out}", "--config", "{badcfg}"], "unknown section"),
    (["run", "{seq}", "--out", "{out}", "--masks", "{missing}"], "mask folder not found"),
    (["run", "{seq}", "--out", "{out}", "--seg-model", "{missing}"], "model"),
    (["run", "{seq}", "--out", "{out}", "--seg-conf", "1.5"], "[0, 1]"),
    (["run", "{seq}", "--out", "{out}", "--gt-masks", "--masks", "{seq}"], "cannot be used"),
    (["run", "{seq}", "--out", "{out}", "--prior-corruption", "extreme"], "extreme"),
])
def test_user_errors_exit_2_naming_the_input(edge_bin, walking, tmp_path, args, message):
    bad = tmp_path / "bad.yaml"
    bad.write_text("trackin:\n  x: 1\n")
    fill = {"missing": str(tmp_path / "nothing-here"), "out": str(tmp_path / "out"),
            "seq": str(walking), "badcfg": str(bad)}
    done = edge(edge_bin, *[a.format(**fill) for a in args])
    assert done.returncode == 2, done.stderr
    assert message in done.stderr, done.stderr
    assert "panicked" not in done.stderr


def test_the_wgpu_backend_runs_on_the_vulkan_adapter(edge_bin, walking, tmp_path):
    """lavapipe in CI: the rasteriser of mapping and the MP loop on wgpu."""
    cpu = edge_run(edge_bin, walking, tmp_path / "cpu", "--gt-masks", "--frames", "12",
                   "--backend", "cpu")
    gpu = edge_run(edge_bin, walking, tmp_path / "wgpu", "--gt-masks", "--frames", "12",
                   "--backend", "wgpu")
    assert gpu["frames_tracked"] == cpu["frames_tracked"] == 12
    assert gpu["errors"] == []
    assert (cpu["mapping_backend"], gpu["mapping_backend"]) == ("cpu", "wgpu")
    # Same tracking, a map built by another rasteriser: the trajectories agree to the
    # millimetre, not to the bit.
    assert abs(gpu["ate_rmse_cm"] - cpu["ate_rmse_cm"]) < 0.1


def test_metrics_keys_come_in_the_python_order(edge_bin, walking, tmp_path):
    python_run(walking, tmp_path / "py", "--gt-masks")
    edge_run(edge_bin, walking, tmp_path / "edge", "--gt-masks")
    py = list(json.loads((tmp_path / "py" / "metrics.json").read_text()))
    rs = list(json.loads((tmp_path / "edge" / "metrics.json").read_text()))
    assert rs == py


def test_a_still_camera_gets_its_ate_like_the_python_run(edge_bin, walking, tmp_path):
    """Every frame the same image: the estimated positions coincide, which the engine's
    Umeyama refuses; the ATE alignment must not (the Python one does not)."""
    seq = tmp_path / "still"
    shutil.copytree(walking, seq)
    rgbs = sorted((seq / "rgb").iterdir())
    depths = sorted((seq / "depth").iterdir())
    for path in rgbs[1:]:
        shutil.copyfile(rgbs[0], path)
    for path in depths[1:]:
        shutil.copyfile(depths[0], path)
    python_run(seq, tmp_path / "py")
    metrics = edge_run(edge_bin, seq, tmp_path / "edge")
    assert_same_outputs(tmp_path / "py", tmp_path / "edge")
    assert metrics["ate_pairs"] == FRAMES


def test_too_little_ground_truth_is_no_ate_and_no_failure(edge_bin, walking, tmp_path):
    """Ground truth 1 s away from every frame: no pair within 0.02 s. Both runs finish with
    their outputs, metrics.json says why the ATE is absent, and the two agree."""
    seq = tmp_path / "far_gt"
    shutil.copytree(walking, seq)
    lines = (seq / "groundtruth.txt").read_text().splitlines()
    shifted = [ln if ln.startswith("#") else " ".join([f"{float(ln.split()[0]) + 1000.0:.6f}",
                                                        *ln.split()[1:]])
               for ln in lines]
    (seq / "groundtruth.txt").write_text("\n".join(shifted) + "\n")
    python_run(seq, tmp_path / "py", "--gt-masks")
    done = edge(edge_bin, "run", str(seq), "--out", str(tmp_path / "edge"), "--deterministic",
                "--quiet", "--gt-masks")
    assert done.returncode == 0, done.stderr
    assert "no ATE" in done.stderr
    py = json.loads((tmp_path / "py" / "metrics.json").read_text())
    rs = json.loads((tmp_path / "edge" / "metrics.json").read_text())
    assert "ate_rmse_cm" not in py and "found 0" in py["ate_error"]
    assert list(rs) == list(py) and rs["ate_error"] == py["ate_error"]
    assert_same_outputs(tmp_path / "py", tmp_path / "edge")


def test_ctrl_c_ends_the_run_with_its_outputs(edge_bin, tmp_path):
    """SIGINT mid-run: exit status 130, outputs written, frames not reached noted as such.
    stderr is a terminal here so the progress line comes after every frame, and the signal is
    sent once the first frame is done, however fast the machine."""
    seq = generate("walking_xyz", tmp_path / "seq", frames=60, size=(320, 240), seed=1)
    out = tmp_path / "out"
    leader, follower = pty.openpty()
    proc = subprocess.Popen([str(edge_bin), "run", str(seq), "--out", str(out), "--gt-masks",
                             "--threads", "1"], stderr=follower)
    os.close(follower)
    seen = b""
    signalled = False
    deadline = time.monotonic() + 120
    try:
        # Read the terminal until the run closes it (EIO), interrupting after the first frame.
        while time.monotonic() < deadline:
            if not signalled and b"frame " in seen:
                proc.send_signal(signal.SIGINT)
                signalled = True
            ready, _, _ = select.select([leader], [], [], 1.0)
            if not ready:
                continue
            try:
                chunk = os.read(leader, 4096)
            except OSError:
                break
            if not chunk:
                break
            seen += chunk
        proc.wait(timeout=120)
    finally:
        os.close(leader)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    stderr = seen.decode(errors="replace")
    assert signalled, stderr
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr
    rows = (out / "frames.tsv").read_text().splitlines()
    assert len(rows) == 61
    assert any("not processed: run interrupted" in r for r in rows), rows[-1]
    assert (out / "trajectory.txt").is_file()
