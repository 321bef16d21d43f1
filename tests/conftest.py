"""Shared pytest fixtures: where the read-only shared material lives.

``DAGS_BLOCK_TORCH=1`` (the CI run of everything but ``tests/torch_interop``) makes ``import
torch`` fail in this process, so that run shows the suite needs no torch even on a machine that
has it."""

from __future__ import annotations

import importlib.machinery
import os
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


class _PathFinderWithoutTorch(importlib.machinery.PathFinder):
    """The standard path finder, blind to torch: ``import torch`` raises ModuleNotFoundError
    and ``importlib.util.find_spec("torch")`` is None, as on a machine without torch."""

    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        if fullname == "torch" or fullname.startswith("torch."):
            return None
        return super().find_spec(fullname, path, target)


if os.environ.get("DAGS_BLOCK_TORCH") == "1":
    sys.modules.pop("torch", None)
    sys.meta_path[:] = [_PathFinderWithoutTorch if f is importlib.machinery.PathFinder else f
                        for f in sys.meta_path]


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
