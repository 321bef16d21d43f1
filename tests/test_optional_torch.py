"""torch is an optional extra: the package imports without it, and ``dags_slam.torch`` says how
to install it instead of failing with a bare ModuleNotFoundError."""

from __future__ import annotations

import subprocess
import sys

BLOCK = "import sys; sys.modules['torch'] = None; "


def test_the_package_and_its_system_import_without_torch():
    code = BLOCK + "import dags_slam, dags_slam.raster, dags_slam.system; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_dags_slam_torch_without_torch_names_the_extra():
    out = subprocess.run([sys.executable, "-c", BLOCK + "import dags_slam.torch"],
                         capture_output=True, text=True)
    assert out.returncode != 0
    assert "dags_slam.torch needs PyTorch: pip install 'dags-slam[torch]'" in out.stderr
