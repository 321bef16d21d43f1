"""examples/quickstart.ipynb runs top to bottom (nbclient, a fresh kernel), so it cannot rot,
and it is what examples/build_quickstart.py writes. Needs the torch and notebook extras
(`pip install dags-slam[torch,notebook]`)."""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "examples" / "quickstart.ipynb"


def _builder():
    spec = importlib.util.spec_from_file_location("build_quickstart",
                                                  ROOT / "examples" / "build_quickstart.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_notebook_is_the_builders_output():
    stored = nbformat.read(NOTEBOOK, as_version=4)
    built = _builder().build()
    assert [(c.cell_type, c.source) for c in stored.cells] == \
        [(c.cell_type, c.source) for c in built.cells]
    assert all(not c.get("outputs") for c in stored.cells if c.cell_type == "code")


def test_quickstart_notebook_runs(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    start = time.perf_counter()
    # The kernel inherits this process's environment (PYTHONPATH included).
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    took = time.perf_counter() - start
    text = "\n".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                     for o in c.outputs if o.output_type == "stream")
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    assert "ATE RMSE" in text and "static map PSNR" in text and "after 300 steps" in text
    images = sum(1 for c in nb.cells for o in c.get("outputs", [])
                 if "image/png" in o.get("data", {}))
    assert images >= 4  # trajectory, renders, M over the map, the fit
    print(f"quickstart notebook: {took:.1f} s")
