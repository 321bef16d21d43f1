"""`dags-slam sweep SWEEP.yaml [--out DIR] [--ray auto | --ray ADDRESS | --workers N]
[--cpus-per-cell C] [--retries N] [--cell-timeout S]`: every cell of a sweep file (sequences x
configuration variants x prior modes x frame-skip factors), each one full ``dags-slam run`` in
deterministic mode; ``dags-slam sweep --example`` prints a small sweep file that runs as is.

Cells run on Ray when it is installed (``pip install 'dags-slam[sweep]'``): by default an
embedded local Ray over this machine's cores, with ``--ray ADDRESS`` an existing cluster (then
DIR must be on a filesystem every node sees); ``--workers N`` (and a machine without Ray) runs
them in a local process pool. A finished cell (``DIR/cells/<hash>/done.json``) is skipped on the
next run; a failed one is retried, then reported. Writes ``DIR/results.csv`` (one row per cell),
``DIR/tables.md`` and ``DIR/plots/``; exits 1 when a cell failed. See docs/sweep.md."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from dags_slam.commands._args import nonneg_int, positive_float, positive_int
from dags_slam.commands._output import output_dir


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sweep", help="run a sweep file's cells (sequences x variants x priors) on Ray or a "
        "process pool", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("spec", metavar="SWEEP.yaml", nargs="?", type=Path,
                        help="the sweep file (docs/sweep.md; --example prints one)")
    parser.add_argument("--example", action="store_true",
                        help="print a small ready-to-run sweep file and exit")
    parser.add_argument("--out", type=Path, default=Path("dags-slam-sweep"),
                        help="output folder (default ./dags-slam-sweep); rerunning into it "
                        "skips finished cells")
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument("--ray", metavar="auto|ADDRESS", default=None,
                        help="run on Ray: auto (default when Ray is installed) starts an "
                        "embedded local Ray over this machine's cores, ADDRESS (HOST:PORT) "
                        "joins a running cluster")
    engine.add_argument("--workers", type=positive_int, default=None, metavar="N",
                        help="run N cells at a time in a local process pool instead of Ray")
    parser.add_argument("--cpus-per-cell", type=positive_int, default=1, metavar="C",
                        help="CPUs of each cell: its Ray num_cpus and RAYON_NUM_THREADS "
                        "(default 1)")
    parser.add_argument("--retries", type=nonneg_int, default=1, metavar="N",
                        help="run a failed cell again up to N times (default 1)")
    parser.add_argument("--cell-timeout", type=positive_float, default=None, metavar="S",
                        help="kill (and count as failed) a cell attempt running over S seconds")
    parser.set_defaults(func=run)


def make_executor(args: argparse.Namespace):
    """The executor the flags ask for (Ray, or the pool when Ray is absent and not asked
    for)."""
    from dags_slam.sweep import PoolExecutor, RayExecutor, ray_available

    if args.workers is not None:
        return PoolExecutor(args.workers)
    if args.ray is not None:
        return RayExecutor(args.ray, args.cpus_per_cell)
    if ray_available():
        return RayExecutor("auto", args.cpus_per_cell)
    workers = max(1, (os.cpu_count() or 1) // args.cpus_per_cell)
    print(f"dags-slam sweep: Ray is not installed (pip install 'dags-slam[sweep]'): running "
          f"the cells in a local process pool of {workers} worker(s)", file=sys.stderr)
    return PoolExecutor(workers)


def run(args: argparse.Namespace) -> int:
    from dags_slam.errors import DagsError
    from dags_slam.sweep import EXAMPLE_YAML, load_spec, run_sweep
    from dags_slam.sweep.runner import resolve_configs

    if args.example:
        sys.stdout.write(EXAMPLE_YAML)
        return 0
    if args.spec is None:
        raise DagsError("give a sweep file (SWEEP.yaml), or --example to print one")
    spec = load_spec(args.spec)
    configs = resolve_configs(spec)  # a bad override stops here, before Ray starts
    out = output_dir(args.out, "--out")
    executor = make_executor(args)
    print(f"dags-slam sweep: {spec.cell_count} cell(s) of {args.spec} on {executor.description}"
          f", {args.cpus_per_cell} CPU(s) each, into {out}", file=sys.stderr)
    interrupted = True
    try:
        result = run_sweep(spec, out, executor, retries=args.retries,
                           cpus_per_cell=args.cpus_per_cell, timeout_s=args.cell_timeout,
                           configs=configs)
        interrupted = False
    finally:
        executor.close(cancel=interrupted)
    print(f"dags-slam sweep: {len(result.rows)} cell(s): {len(result.ran)} run, "
          f"{len(result.skipped)} already done, {len(result.failed)} failed"
          + (f" ({len(result.retried)} retried)" if result.retried else "")
          + f", {result.wall_s:.1f} s; wrote {result.results_csv}, {result.tables_md}, "
          f"{out / 'plots'}/", file=sys.stderr)
    for name in result.failed:
        row = next(r for r in result.rows if r.cell == name)
        print(f"dags-slam sweep: failed: {name}: {row.error}", file=sys.stderr)
    return 1 if result.failed else 0
