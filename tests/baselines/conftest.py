"""Shared pieces of the baseline tests: short generated sequences (made once per session) and
the sweep tests' helpers (tests/sweep/conftest.py's ``SweepTools``, loaded from that file, not
copied)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from dags_slam.synth import generate


def _sweep_conftest():
    """tests/sweep/conftest.py as a module (test modules cannot import a conftest)."""
    path = Path(__file__).resolve().parents[1] / "sweep" / "conftest.py"
    name = "dags_tests_sweep_conftest"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up while being made
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def sweep_tools() -> type:
    """tests/sweep's ``SweepTools``: ``run`` (a ``dags-slam sweep`` child), ``done_records``,
    ``environment``."""
    return _sweep_conftest().SweepTools


@pytest.fixture(scope="session")
def static_seq(tmp_path_factory) -> Path:
    """`static` preset, 12 frames 320x240 (Open3D's odometry is ~1 cm at 160x120, ~0.3 cm
    here)."""
    return generate("static", tmp_path_factory.mktemp("o3d-static") / "seq", frames=12,
                    size=(320, 240), seed=0)


@pytest.fixture(scope="session")
def walking_seq(tmp_path_factory) -> Path:
    """`walking_xyz` preset, 12 frames 160x120, with its instance masks."""
    return generate("walking_xyz", tmp_path_factory.mktemp("o3d-walking") / "seq", frames=12,
                    size=(160, 120), seed=0)
