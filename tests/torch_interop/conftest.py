"""tests/torch_interop needs torch and the notebook runner (``pip install
dags-slam[torch,notebook]``). Without them the directory is left out of a plain ``pytest`` run
with a note; CI sets ``DAGS_REQUIRE_TORCH=1``, and then a missing package is an error."""

from __future__ import annotations

import importlib.util
import os

MISSING = [m for m in ("torch", "nbclient", "nbformat", "ipykernel")
           if importlib.util.find_spec(m) is None]

if MISSING and os.environ.get("DAGS_REQUIRE_TORCH") != "1":
    collect_ignore_glob = ["test_*.py"]
    print(f"tests/torch_interop left out: {', '.join(MISSING)} not installed "
          "(pip install 'dags-slam[torch,notebook]')")
