"""Sweeps: many full ``dags-slam run`` cells over sequences x configuration variants x prior
modes x frame-skip factors, on a local process pool or Ray (``dags-slam sweep``, docs/sweep.md).

* :mod:`~dags_slam.sweep.spec`: the sweep file (:func:`load_spec`, :class:`SweepSpec`);
* :mod:`~dags_slam.sweep.hashing`: what identifies a cell (its finished outputs are kept under
  ``DIR/cells/<hash>/`` and skipped on the next run);
* :mod:`~dags_slam.sweep.jobs`: one attempt of one cell, a child process;
* :mod:`~dags_slam.sweep.executors`: :class:`PoolExecutor`, :class:`RayExecutor`, the retry
  loop;
* :mod:`~dags_slam.sweep.runner`: :func:`run_sweep`;
* :mod:`~dags_slam.sweep.results`: ``results.csv`` (:class:`CellRow`), ``tables.md``, plots.

Nothing here imports Ray unless a :class:`RayExecutor` is made.
"""

from dags_slam.sweep.executors import PoolExecutor, RayExecutor, ray_available
from dags_slam.sweep.results import COLUMNS, MACHINE_COLUMNS, CellRow, read_csv
from dags_slam.sweep.runner import SweepResult, run_sweep
from dags_slam.sweep.spec import EXAMPLE_YAML, SweepSpec, SweepSpecError, load_spec, parse_spec

__all__ = ["COLUMNS", "EXAMPLE_YAML", "MACHINE_COLUMNS", "CellRow", "PoolExecutor",
           "RayExecutor", "SweepResult", "SweepSpec", "SweepSpecError", "load_spec",
           "parse_spec", "ray_available", "read_csv", "run_sweep"]
