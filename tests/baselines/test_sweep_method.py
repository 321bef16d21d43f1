"""The sweep's `method: open3d` variant: its cells run `dags-slam odometry` beside `dags-slam run`
cells through the process pool, their hash ignores the SLAM configuration, and a bad `method`
is refused with the file and the key named."""

from __future__ import annotations

import json

import pytest

from dags_slam.eval import ate_from_files
from dags_slam.sweep import SweepSpecError, load_spec, read_csv
from dags_slam.sweep.runner import plan

#: One short generated sequence, the Open3D baseline beside a system variant, gt masks.
SPEC = """\
name: open3d-column
eval: false
sequences:
  - synth: walking_xyz
    frames: 12
    size: 160x120
    seed: 0
variants:
  o3d:
    method: open3d
  nomap:
    mapping: null
priors:
  - source: gt-masks
"""


def test_open3d_variant_runs_in_the_pool_beside_a_system_variant(tmp_path, sweep_tools):
    spec = tmp_path / "sweep.yaml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    run = sweep_tools.run(spec, out, "--workers", "2")
    assert run.returncode == 0, run.stderr
    assert "a local process pool of 2 worker(s)" in run.stderr
    assert "2 cell(s): 2 run, 0 already done, 0 failed" in run.stderr
    rows = {r["variant"]: r for r in read_csv(out / "results.csv")}
    assert list(rows) == ["o3d", "nomap"]
    records = sweep_tools.done_records(out)
    for name, row in rows.items():
        assert (row["status"], row["attempts"], row["error"]) == ("ok", "1", ""), name
        assert float(row["ate_rmse_cm"]) > 0 and int(row["ate_pairs"]) == 12
        assert int(row["frames"]) == 12
    o3d, nomap = rows["o3d"], rows["nomap"]
    assert (o3d["method"], nomap["method"]) == ("open3d", "dags-slam")
    cell = out / "cells" / o3d["hash"]
    record = records[o3d["hash"]]
    assert record["command"].startswith("dags-slam odometry ")
    assert "--method open3d" in record["command"] and "--gt-masks" in record["command"]
    assert "--no-eval" not in record["command"] and "--config" not in record["command"]
    assert records[nomap["hash"]]["command"].startswith("dags-slam run ")
    metrics = json.loads((cell / "run" / "metrics.json").read_text())
    assert record["metrics"] == metrics and metrics["method"] == "open3d-odometry"
    assert int(o3d["segmentation_calls"]) == 12 == metrics["segmentation_calls"]
    assert o3d["keyframes"] == "" and nomap["keyframes"] != ""
    assert float(o3d["tracking_ms"]) == metrics["latency_ms"]["tracking_ms"]
    assert "baseline" in (cell / "config.yaml").read_text()
    # The row's ATE is the evaluation toolkit's on the trajectory the cell wrote.
    again = ate_from_files(metrics["sequence"] + "/groundtruth.txt",
                           cell / "run" / "trajectory.txt")
    assert float(o3d["ate_rmse_cm"]) == pytest.approx(100 * again.rmse, abs=1e-6)
    # A rerun skips both cells.
    rerun = sweep_tools.run(spec, out, "--workers", "2")
    assert rerun.returncode == 0 and "2 cell(s): 0 run, 2 already done" in rerun.stderr


def test_open3d_hash_ignores_the_slam_configuration(walking_seq, tmp_path):
    def hashes(extra: str, variants: str):
        path = tmp_path / "s.yaml"
        path.write_text(f"{extra}sequences:\n  - path: {walking_seq}\n    frames: 6\n"
                        f"variants:\n{variants}priors:\n  - source: gt-masks\n")
        return {c.variant.name: c.hash for c in plan(load_spec(path), tmp_path / "out")}

    both = "  o3d: {method: open3d}\n  full: {}\n"
    base = hashes("", both)
    assert len(set(base.values())) == 2
    (tmp_path / "base.yaml").write_text("mapping: {iterations: 1}\n")
    for extra in ("base_config: base.yaml\n", "eval: false\n"):
        moved = hashes(extra, both)
        assert moved["o3d"] == base["o3d"] and moved["full"] != base["full"], extra
    # `method: dags-slam` is the default method: the same cell as no key.
    assert hashes("", "  o3d: {method: open3d}\n  full: {method: dags-slam}\n") == base
    # The method is an input: the prior and the frames still count for open3d cells.
    path = tmp_path / "p.yaml"
    path.write_text(f"sequences:\n  - path: {walking_seq}\n    frames: 5\n"
                    "variants:\n  o3d: {method: open3d}\npriors:\n  - source: none\n")
    (cell,) = plan(load_spec(path), tmp_path / "out")
    assert cell.hash != base["o3d"]
    assert cell.job.argv("D", "C") == ["odometry", str(walking_seq), "--out", "D", "--method",
                                       "open3d", "--frames", "5"]


@pytest.mark.parametrize("variants,message", [
    ("{o3d: {method: foo}}",
     "variants.o3d.method: must be one of ['dags-slam', 'open3d'], got 'foo'"),
    ("{o3d: {method: open3d, mapping: null}}",
     "variants.o3d: method open3d takes no other key (it runs no dags-slam configuration), "
     "got ['mapping']"),
    ("{o3d: {method: [open3d]}}", "variants.o3d.method: must be one of"),
])
def test_bad_method_names_the_file_and_key(tmp_path, variants, message, capsys):
    from dags_slam.cli import main

    path = tmp_path / "bad.yaml"
    path.write_text(f"sequences: [{{synth: static, frames: 3, size: 32x24}}]\n"
                    f"variants: {variants}\n")
    with pytest.raises(SweepSpecError) as err:
        load_spec(path)
    assert str(err.value).startswith(f"sweep {path}: ") and message in str(err.value)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1"]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
