"""Sweeps on the local process pool: every row is its cell's run (metrics.json, ATE recomputed
from the written trajectory), reruns skip finished cells, frame-skip views, and without Ray a
killed cell is retried and a failing one reported while the sweep goes on."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest

from dags_slam.datasets import open_sequence
from dags_slam.eval import ate_from_files
from dags_slam.sweep import COLUMNS, PoolExecutor, load_spec, read_csv, run_sweep
from dags_slam.sweep.runner import plan
from dags_slam.synth import generate

VARIANTS = ["full", "no_backend", "short_mapping"]


def test_pool_rows_are_the_cells_runs(pool_run, tools):
    out = pool_run.out
    assert "a local process pool of 2 worker(s)" in pool_run.stderr
    assert "6 cell(s): 6 run, 0 already done, 0 failed" in pool_run.stderr
    rows = read_csv(out / "results.csv")
    assert list(rows[0]) == list(COLUMNS)
    assert [(r["sequence"], r["variant"]) for r in rows] == [
        (f"walking_xyz-14f-160x120-s{s}", v) for s in (0, 1) for v in VARIANTS]
    records = tools.done_records(out)
    assert sorted(records) == sorted(r["hash"] for r in rows)
    for row in rows:
        assert (row["status"], row["attempts"], row["error"]) == ("ok", "1", "")
        assert (row["prior"], row["corruption"], row["frame_skip"]) == ("gt-masks", "none", "1")
        cell = out / "cells" / row["hash"]
        metrics = json.loads((cell / "run" / "metrics.json").read_text())
        assert records[row["hash"]]["metrics"] == metrics
        for column in ("frames", "frames_tracked", "keyframes", "segmentation_calls",
                       "gaussians", "static_gaussians", "ate_pairs"):
            assert int(row[column]) == metrics[column], column
        for column in ("ate_rmse_cm", "ate_mean_cm", "ate_max_cm", "flip_ratio", "fps",
                       "peak_rss_mb"):
            assert float(row[column]) == metrics[column], column
        assert float(row["tracking_ms"]) == metrics["latency_ms"]["tracking_ms"]
        assert int(row["frames"]) == 14 and row["static_psnr"] == ""  # eval: false
        # The ATE is the evaluation toolkit's on the files the cell wrote.
        seq = open_sequence(metrics["sequence"])
        again = ate_from_files(seq.path / "groundtruth.txt", cell / "run" / "trajectory.txt")
        assert float(row["ate_rmse_cm"]) == pytest.approx(100 * again.rmse, abs=1e-6)
        # The cell ran the variant's configuration.
        config = (cell / "config.yaml").read_text()
        assert ("mapping: null" in config) == (row["variant"] == "no_backend")
        if row["variant"] == "short_mapping":
            assert 0 < float(row["mapping_iterations_per_keyframe"]) <= 2
        if row["variant"] == "no_backend":
            assert float(row["mapping_iterations_per_keyframe"]) == 0
    by = {(r["sequence"][-2:], r["variant"]): r for r in rows}
    for seed in ("s0", "s1"):
        assert by[(seed, "full")]["gaussians"] != by[(seed, "no_backend")]["gaussians"]
    tables = (out / "tables.md").read_text()
    assert "| | full | no_backend | short_mapping |" in tables and "## ATE RMSE (cm)" in tables
    for metric in ("ate_rmse_cm", "frames_tracked", "keyframes", "segmentation_calls"):
        assert (out / "plots" / f"{metric}.png").stat().st_size > 1000


def test_pool_rerun_skips_every_finished_cell(pool_run, spec_2x3, tools):
    before = {p: p.stat().st_mtime_ns for p in (pool_run.out / "cells").glob("*/done.json")}
    csv_before = (pool_run.out / "results.csv").read_text()
    again = tools.run(spec_2x3, pool_run.out, "--workers", "2")
    assert again.returncode == 0, again.stderr
    assert "6 cell(s): 0 run, 6 already done, 0 failed" in again.stderr
    assert {p: p.stat().st_mtime_ns for p in before} == before
    assert (pool_run.out / "results.csv").read_text() == csv_before


@pytest.fixture(scope="module")
def folder_sequence(tmp_path_factory):
    return generate("walking_xyz", tmp_path_factory.mktemp("pool") / "seq", frames=12,
                    size=(160, 120), seed=2)


def test_frame_skip_view_of_a_folder(folder_sequence, tmp_path):
    spec_path = tmp_path / "skip.yaml"
    spec_path.write_text(f"eval: false\nsequences:\n  - path: {folder_sequence}\n    frames: 10\n"
                         "variants:\n  nomap: {mapping: null}\npriors:\n  - source: gt-masks\n"
                         "frame_skip: [2]\n")
    spec = load_spec(spec_path)
    executor = PoolExecutor(1)
    try:
        result = run_sweep(spec, tmp_path / "out", executor, progress=False)
    finally:
        executor.close()
    (row,) = result.rows
    assert row.status == "ok", row.error
    assert (row.frames, row.frame_skip, row.sequence_frames) == (5, 2, 10)
    assert row.segmentation_calls >= 1  # the masks were found through the view
    record = json.loads((tmp_path / "out" / "cells" / row.hash / "done.json").read_text())
    view = open_sequence(record["metrics"]["sequence"])
    source = open_sequence(folder_sequence)
    assert view.path != source.path
    assert [f.stem for f in view] == [f.stem for f in source][:10:2]
    assert [f.depth_path.resolve() for f in view] == [
        f.depth_path.resolve() for f in source][:10:2]
    assert all(f.instance_mask is not None for f in view)
    assert (view.path / "groundtruth.txt").read_text() == (
        source.path / "groundtruth.txt").read_text()


def test_without_ray_a_killed_cell_is_retried_and_a_failing_one_reported(
        folder_sequence, tmp_path, tools):
    empty = tmp_path / "empty-masks"
    empty.mkdir()
    spec_path = tmp_path / "fail.yaml"
    spec_path.write_text(
        f"eval: false\nsequences:\n  - path: {folder_sequence}\n    name: seq\n"
        "variants:\n  nomap: {mapping: null}\n"
        f"priors:\n  - source: gt-masks\n  - source: masks\n    name: broken\n"
        f"    path: {empty}\n")
    out = tmp_path / "out"
    cells = {c.prior.name: c.hash for c in plan(load_spec(spec_path), out)}
    # A Python where `import ray` fails, as on a machine without it.
    blocked = ("import sys; sys.modules['ray'] = None; from dags_slam.cli import main; "
               "sys.exit(main(sys.argv[1:]))")
    argv = [sys.executable, "-c", blocked, "sweep", str(spec_path), "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=tools.environment(), stdin=subprocess.DEVNULL)
    info = out / "cells" / cells["gt-masks"] / "attempt-1.json"
    deadline = time.monotonic() + 120
    pid = None
    while pid is None and time.monotonic() < deadline and proc.poll() is None:
        if info.is_file():
            pid = json.loads(info.read_text()).get("cell_pid")
        time.sleep(0.02)
    assert pid is not None, "the gt-masks cell never started"
    os.kill(pid, signal.SIGKILL)
    _stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1, stderr  # a cell failed: the sweep still finished
    assert "Ray is not installed" in stderr and "local process pool" in stderr
    assert json.loads(info.read_text())["returncode"] == -signal.SIGKILL
    rows = {r["prior"]: r for r in read_csv(out / "results.csv")}
    assert (rows["gt-masks"]["status"], rows["gt-masks"]["attempts"]) == ("ok", "2")
    assert int(rows["gt-masks"]["frames"]) == 12
    assert (rows["broken"]["status"], rows["broken"]["attempts"]) == ("failed", "2")
    assert "classes.json" in rows["broken"]["error"]
    assert rows["broken"]["ate_rmse_cm"] == "" and not math.isnan(float(
        rows["gt-masks"]["ate_rmse_cm"]))
    assert "## Failed cells" in (out / "tables.md").read_text()
    assert not (out / "cells" / cells["broken"] / "done.json").exists()
    assert "cell seq/nomap/broken/skip1 failed after 2 attempt(s)" in stderr
    # Rerun: the finished cell is kept, the failed one is tried again (and fails again).
    done = (out / "cells" / cells["gt-masks"] / "done.json").stat().st_mtime_ns
    again = tools.run(spec_path, out, "--workers", "1", "--retries", "0")
    assert again.returncode == 1
    assert "2 cell(s): 0 run, 1 already done, 1 failed" in again.stderr
    assert (out / "cells" / cells["gt-masks"] / "done.json").stat().st_mtime_ns == done
    rows = {r["prior"]: r for r in read_csv(out / "results.csv")}
    assert (rows["broken"]["status"], rows["broken"]["attempts"]) == ("failed", "1")
    assert rows["gt-masks"]["attempts"] == "2"
    # Asking for Ray where there is none is an error, not a silent pool.
    proc = subprocess.run([*argv, "--ray", "auto"], capture_output=True, text=True, timeout=120,
                          env=tools.environment(), stdin=subprocess.DEVNULL)
    assert proc.returncode == 2
    assert "--ray needs Ray: pip install 'dags-slam[sweep]'" in proc.stderr
