"""Sweeps on a real Ray cluster: a head node on the loopback address plus one more worker node
(`ray start`, one CPU each), joined with `--ray ADDRESS`. The 2 x 3 sweep gives the process
pool's results.csv; a worker process killed mid-sweep costs only a retry of its cell, nothing
finished is lost, a rerun skips every cell, and changing one variant reruns only its cells.

Ray is a test dependency (CI installs it): without it these tests fail, they do not skip."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Set

import pytest

from dags_slam.sweep import MACHINE_COLUMNS, read_csv


@dataclass
class Cluster:
    address: str
    temp_dir: Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _processes():
    """pid -> (parent pid, command line) of every process."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmdline = f.read().replace(b"\0", b" ").decode(errors="replace")
            with open(f"/proc/{entry}/stat") as f:
                parent = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        out[int(entry)] = (parent, cmdline)
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _cluster_processes(cluster: Cluster) -> Set[int]:
    """The processes of this test's cluster: those naming its temp folder or its head's
    port, and their descendants (never this process or its ancestors)."""
    procs = _processes()
    port = cluster.address.rsplit(":", 1)[1]
    pattern = re.compile(rf":{port}(?!\d)")
    mine = {os.getpid()}
    pid = os.getpid()
    while pid in procs and procs[pid][0] not in mine and procs[pid][0] > 1:
        pid = procs[pid][0]
        mine.add(pid)
    roots = {p for p, (_pp, cmd) in procs.items()
             if (str(cluster.temp_dir) in cmd or pattern.search(cmd)) and p not in mine}
    tree = set(roots)
    grew = True
    while grew:
        grew = False
        for p, (parent, _cmd) in procs.items():
            if parent in tree and p not in tree and p not in mine:
                tree.add(p)
                grew = True
    return tree


def _stop(cluster: Cluster) -> None:
    """Kills this cluster's processes only (``ray stop`` would end every Ray on the machine)."""
    pids = _cluster_processes(cluster)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)


@pytest.fixture(scope="module")
def ray_cluster(tools):
    try:
        import ray  # noqa: F401
    except ImportError as exc:
        pytest.fail(f"Ray is not installed ({exc}): the sweep's Ray tests need it; install it "
                    "with pip install 'dags-slam[sweep]' (or 'ray[default]>=2.40')")
    ray_cli = Path(sys.executable).parent / "ray"
    if not ray_cli.is_file():
        found = shutil.which("ray")
        assert found, "the `ray` command is not installed beside this Python"
        ray_cli = Path(found)
    temp = Path(tempfile.mkdtemp(prefix="dray", dir="/tmp"))  # short: socket paths
    port = _free_port()
    cluster = Cluster(f"127.0.0.1:{port}", temp)
    env = tools.environment()
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    common = ["--node-ip-address=127.0.0.1", "--num-cpus=1", "--disable-usage-stats",
              "--dashboard-agent-listen-port=0"]
    try:
        for command in (
            [str(ray_cli), "start", "--head", f"--port={port}", "--include-dashboard=false",
             f"--dashboard-port={_free_port()}", f"--ray-client-server-port={_free_port()}",
             f"--temp-dir={temp}", *common],
            [str(ray_cli), "start", f"--address={cluster.address}", *common],
        ):
            proc = subprocess.run(command, capture_output=True, text=True, timeout=180, env=env,
                                  stdin=subprocess.DEVNULL)
            assert proc.returncode == 0, f"{' '.join(command)} failed:\n{proc.stderr[-3000:]}"
        yield cluster
    finally:
        _stop(cluster)
        shutil.rmtree(temp, ignore_errors=True)


def _deterministic(rows, also=()):
    skip = set(MACHINE_COLUMNS) | set(also)
    return [{k: v for k, v in row.items() if k not in skip} for row in rows]


def _ray_nodes(out: Path) -> Set[str]:
    nodes = set()
    for path in (out / "cells").glob("*/attempt-*.json"):
        node = json.loads(path.read_text()).get("ray_node")
        if node:
            nodes.add(node)
    return nodes


def test_ray_cluster_gives_the_pools_results(ray_cluster, pool_run, spec_2x3, tools,
                                             tmp_path):
    out = tmp_path / "ray-out"
    run = tools.run(spec_2x3, out, "--ray", ray_cluster.address)
    assert run.returncode == 0, run.stderr
    assert f"the Ray cluster at {ray_cluster.address} (2 CPUs)" in run.stderr
    assert "6 cell(s): 6 run, 0 already done, 0 failed" in run.stderr
    ray_rows = read_csv(out / "results.csv")
    pool_rows = read_csv(pool_run.out / "results.csv")
    assert len(ray_rows) == 6
    assert _deterministic(ray_rows) == _deterministic(pool_rows)
    assert len(_ray_nodes(out)) == 2  # both nodes ran cells


def test_killed_worker_rerun_and_changed_variant(ray_cluster, pool_run, spec_2x3, tools,
                                                 tmp_path):
    out = tmp_path / "kill-out"
    proc = subprocess.Popen(tools.command(spec_2x3, out, "--ray", ray_cluster.address),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=tools.environment(), stdin=subprocess.DEVNULL)
    victim = None
    finished_before = {}
    deadline = time.monotonic() + 300
    try:
        while victim is None and time.monotonic() < deadline and proc.poll() is None:
            done = {p.parent.name for p in (out / "cells").glob("*/done.json")}
            if done:  # kill a running cell's worker once another cell has finished
                for info in (out / "cells").glob("*/attempt-1.json"):
                    if info.parent.name in done:
                        continue
                    record = json.loads(info.read_text())
                    # Started under a second ago: certainly mid-run (a cell takes seconds).
                    if ("cell_pid" in record and "returncode" not in record
                            and time.time() - record["started_at"] < 1.0):
                        finished_before = {
                            p.parent.name: (p.read_text(), p.stat().st_mtime_ns)
                            for p in (out / "cells").glob("*/done.json")}
                        victim = (info.parent.name, record)
                        os.kill(record["worker_pid"], signal.SIGKILL)
                        break
            time.sleep(0.05)
        _stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert victim is not None, "no cell was running after the first had finished"
    killed, record = victim
    assert finished_before and killed not in finished_before
    assert proc.returncode == 0, stderr
    assert "retrying cell" in stderr and "WorkerCrashedError" in stderr
    time.sleep(0.5)
    assert not _alive(record["cell_pid"])  # the killed worker's cell died with it
    rows = read_csv(out / "results.csv")
    assert all(r["status"] == "ok" for r in rows)
    assert {r["hash"]: r["attempts"] for r in rows}[killed] == "2"
    assert sorted(r["attempts"] for r in rows) == ["1"] * 5 + ["2"]
    for cell, (text, mtime) in finished_before.items():  # nothing finished was lost
        path = out / "cells" / cell / "done.json"
        assert (path.read_text(), path.stat().st_mtime_ns) == (text, mtime)
    assert _deterministic(rows, ["attempts"]) == _deterministic(
        read_csv(pool_run.out / "results.csv"), ["attempts"])

    # Rerun: every cell is skipped.
    stamps = {p: p.stat().st_mtime_ns for p in (out / "cells").glob("*/done.json")}
    again = tools.run(spec_2x3, out, "--ray", ray_cluster.address)
    assert again.returncode == 0, again.stderr
    assert "6 cell(s): 0 run, 6 already done, 0 failed" in again.stderr
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps

    # One variant changed: only its two cells run.
    changed = tmp_path / "changed.yaml"
    changed.write_text(spec_2x3.read_text().replace("iterations: 2", "iterations: 3"))
    assert changed.read_text() != spec_2x3.read_text()
    third = tools.run(changed, out, "--ray", ray_cluster.address)
    assert third.returncode == 0, third.stderr
    assert "6 cell(s): 2 run, 4 already done, 0 failed" in third.stderr
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    new_rows = read_csv(out / "results.csv")
    for old, new in zip(rows, new_rows):
        assert old["cell"] == new["cell"]
        assert (old["hash"] == new["hash"]) == (old["variant"] != "short_mapping")
        if old["variant"] == "short_mapping":
            assert not (out / "cells" / new["hash"] / "attempt-2.json").exists()
            assert 2 < float(new["mapping_iterations_per_keyframe"]) <= 3


def test_ray_address_where_no_cluster_answers(spec_2x3, tools, tmp_path):
    run = tools.run(spec_2x3, tmp_path / "out", "--ray", f"127.0.0.1:{_free_port()}",
                    timeout=60)
    assert run.returncode == 2
    assert "--ray 127.0.0.1:" in run.stderr and "no Ray cluster answers there" in run.stderr
    assert not (tmp_path / "out" / "cells").exists()
