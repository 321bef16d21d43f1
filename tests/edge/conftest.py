"""The ``dags-slam-edge`` binary for the tests that run it: ``$DAGS_EDGE_BIN``, else the
workspace's release build, else its debug build. CI builds it before pytest
(``scripts/run-tests.sh``); a missing binary fails the tests with the command that builds it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
BUILD = "cargo build --release -p dags-cli --bin dags-slam-edge"


def edge_binary() -> Path:
    env = os.environ.get("DAGS_EDGE_BIN")
    if env:
        return Path(env)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO_ROOT / "target"))
    for profile in ("release", "debug"):
        path = target / profile / "dags-slam-edge"
        if path.is_file():
            return path
    return target / "release" / "dags-slam-edge"


@pytest.fixture(scope="session")
def edge_bin() -> Path:
    path = edge_binary()
    if not path.is_file():
        pytest.fail(f"dags-slam-edge is not built at {path}: run `{BUILD}` (or set "
                    "DAGS_EDGE_BIN)")
    return path
