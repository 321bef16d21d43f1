"""Shared pieces of the sweep tests: the 2 sequences x 3 variants sweep file, running
``dags-slam sweep`` as a child process, and its process-pool run (made once per session, the
reference the Ray runs are compared with)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List

import pytest

from dags_slam.sweep.jobs import package_environment

#: Two short generated sequences x three variants, the generator's masks as the prior. A
#: keyframe at least every 4 frames, so that each 14-frame cell maps several whatever its
#: camera motion (seed 1 moves less than the motion triggers in its first 14 frames).
SPEC_2X3 = """\
name: test-2x3
eval: false
sequences:
  - synth: walking_xyz
    frames: 14
    size: 160x120
    seeds: [0, 1]
variants:
  full:
    tracking: {keyframe: {max_frames: 4}}
  no_backend:
    tracking: {keyframe: {max_frames: 4}}
    mapping: null
  short_mapping:
    tracking: {keyframe: {max_frames: 4}}
    mapping:
      iterations: 2
priors:
  - source: gt-masks
"""


@dataclass
class SweepRun:
    """One ``dags-slam sweep`` child: its exit status, stderr and wall time."""

    out: Path
    returncode: int
    stderr: str
    wall_s: float


def sweep_command(spec: Path, out: Path, *flags: str) -> List[str]:
    return [sys.executable, "-m", "dags_slam", "sweep", str(spec), "--out", str(out), *flags]


def job_environment(env=None):
    """The package's job environment with Ray's token authentication off: the tests'
    throwaway clusters listen on 127.0.0.1 only, and a Ray that defaults to tokens refuses to
    start them without one."""
    env = package_environment(env)
    env.setdefault("RAY_AUTH_MODE", "disabled")
    return env


def run_sweep_cli(spec: Path, out: Path, *flags: str, timeout: float = 400,
                  env: Dict[str, str] = None) -> SweepRun:
    """``dags-slam sweep SPEC --out OUT FLAGS`` as a child process of this test."""
    start = time.perf_counter()
    proc = subprocess.run(sweep_command(spec, out, *flags), capture_output=True, text=True,
                          timeout=timeout, env=job_environment(env), stdin=subprocess.DEVNULL)
    return SweepRun(out, proc.returncode, proc.stderr, time.perf_counter() - start)


def done_records(out: Path) -> Dict[str, dict]:
    """Every cell's done.json under ``out/cells``, by hash."""
    records = {}
    for path in sorted((out / "cells").glob("*/done.json")):
        records[path.parent.name] = json.loads(path.read_text())
    return records


@pytest.fixture(scope="session")
def spec_2x3(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sweep-spec") / "sweep.yaml"
    path.write_text(SPEC_2X3)
    return path


@pytest.fixture(scope="session")
def pool_run(spec_2x3: Path, tmp_path_factory) -> SweepRun:
    """The 2x3 sweep on the local process pool (two workers) into an empty folder."""
    run = run_sweep_cli(spec_2x3, tmp_path_factory.mktemp("pool") / "out", "--workers", "2")
    assert run.returncode == 0, run.stderr
    return run



class SweepTools:
    """This conftest's helpers for the test modules (which cannot import it)."""

    SPEC_2X3 = SPEC_2X3
    run = staticmethod(run_sweep_cli)
    command = staticmethod(sweep_command)
    done_records = staticmethod(done_records)
    environment = staticmethod(job_environment)


@pytest.fixture(scope="session")
def tools() -> type:
    return SweepTools
