"""Shared pytest fixtures: where the read-only shared material lives.

``DAGS_BLOCK_TORCH=1`` (the CI run of everything but ``tests/torch_interop``) makes ``import
torch`` fail in this process, so that run shows the suite needs no torch even on a machine that
has it."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

if os.environ.get("DAGS_BLOCK_TORCH") == "1":
    sys.modules["torch"] = None  # type: ignore[assignment]  # import torch -> ImportError

REPO_ROOT = Path(__file__).resolve().parents[1]


def shared_dir() -> Path:
    """`../shared` beside the checkout, or `$DAGS_SHARED` when set."""
    env = os.environ.get("DAGS_SHARED")
    return Path(env) if env else REPO_ROOT.parent / "shared"


@pytest.fixture(scope="session")
def shared() -> Path:
    path = shared_dir()
    if not path.is_dir():
        pytest.fail(f"shared test material not found at {path} (set DAGS_SHARED)")
    return path
