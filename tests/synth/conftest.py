"""A small walking_xyz sequence made once per session through the CLI, and its helpers."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from dags_slam.cli import main

SIZE = (160, 120)  # test_sequence.py assumes these
FRAMES = 60


@pytest.fixture(scope="session")
def tum_gt(shared: Path) -> Path:
    path = shared / "data" / "tum_gt"
    assert path.is_dir(), f"{path} missing"
    return path


@pytest.fixture(scope="session")
def walking_xyz(tmp_path_factory, tum_gt: Path) -> Path:
    """`dags-slam synth --preset walking_xyz --frames 60 --out D` (160x120, seed 0)."""
    out = tmp_path_factory.mktemp("synth") / "walking_xyz"
    old = os.environ.get("DAGS_TUM_GT")
    os.environ["DAGS_TUM_GT"] = str(tum_gt)
    try:
        rc = main(["synth", "--preset", "walking_xyz", "--frames", str(FRAMES), "--size",
                   f"{SIZE[0]}x{SIZE[1]}", "--out", str(out), "--quiet"])
    finally:
        if old is None:
            os.environ.pop("DAGS_TUM_GT", None)
        else:
            os.environ["DAGS_TUM_GT"] = old
    assert rc == 0
    return out


@pytest.fixture(scope="session")
def walking_xyz_meta(walking_xyz: Path) -> dict:
    return json.loads((walking_xyz / "synth.json").read_text())
