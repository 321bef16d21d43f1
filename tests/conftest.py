"""Shared pytest fixtures: where the read-only shared material lives.

``DAGS_BLOCK_TORCH=1`` (the CI run of everything but ``tests/torch_interop``) makes ``import
torch`` fail in this process, so that run shows the suite needs no torch even on a machine that
has it."""

from __future__ import annotations

import importlib.abc
import os
import sys
from pathlib import Path

import pytest


class _NoTorch(importlib.abc.MetaPathFinder):
    """``import torch`` raises ModuleNotFoundError, as on a machine without torch (libraries
    that probe for torch catch that exception, not a bare ImportError)."""

    def find_spec(self, name, path, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError(f"No module named '{name}' (DAGS_BLOCK_TORCH=1)",
                                      name=name)
        return None


if os.environ.get("DAGS_BLOCK_TORCH") == "1":
    sys.modules.pop("torch", None)
    sys.meta_path.insert(0, _NoTorch())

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
