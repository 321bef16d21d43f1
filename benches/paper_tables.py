"""The paper's tables: runs the sweeps of ``benches/paper/*.yaml`` and lays them out
(``dags_slam.sweep.paper``).

    python benches/paper_tables.py --out DIR [--tables ate,ablation,...]
        [--frames N] [--size WxH] [--seeds 0,1,2] [--seg-model M.onnx]
        [--ray auto | --ray ADDRESS | --workers N] [--layout-only | --count]

Each sweep file is read, its sequences resized when ``--frames`` / ``--size`` / ``--seeds`` are
given (the files hold the full protocol: 300 frames, 640x480, seeds 0-4), and written as
``DIR/<table>/sweep.yaml``; then ``dags-slam sweep`` runs it into ``DIR/<table>/`` with one
executor for all tables. The tables share ``DIR/cells`` and ``DIR/sequences`` (symbolic links
from each table's folder): a cell is named by the hash of its inputs, so the full system on
walking_xyz runs once for every table that has it. Writes ``DIR/paper_tables.md`` and
``DIR/timing.json`` (per invocation: wall time per table, cells run and skipped, the
executor).
``--count`` runs nothing: it prints each table's cells and the distinct cells of them all (what
a run costs: the extrapolation in docs/evaluation.md).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

PAPER = ROOT / "benches" / "paper"
TABLES = ("ate", "open3d", "ablation", "mp", "scheduler", "robustness", "motion")


def resized(document: dict, source: Path, args) -> dict:
    """The sweep document with its sequences resized and its paths made absolute."""
    doc = dict(document)
    sequences = []
    for seq in doc["sequences"]:
        seq = dict(seq)
        if "synth" in seq:
            if args.frames is not None:
                seq["frames"] = args.frames
            if args.size is not None:
                seq["size"] = args.size
            if args.seeds is not None:
                seq.pop("seed", None)
                seq["seeds"] = args.seeds
        elif "path" in seq:
            seq["path"] = str((source.parent / seq["path"]).resolve())
        sequences.append(seq)
    doc["sequences"] = sequences
    priors = []
    for prior in doc.get("priors", []):
        prior = dict(prior)
        if prior.get("source") == "seg-model" and args.seg_model is not None:
            prior["path"] = str(args.seg_model.resolve())
        elif "path" in prior:
            prior["path"] = str((source.parent / prior["path"]).resolve())
        priors.append(prior)
    if priors:
        doc["priors"] = priors
    if "base_config" in doc:
        doc["base_config"] = str((source.parent / doc["base_config"]).resolve())
    return doc


def distinct_cells(specs: dict) -> dict:
    """Cells per table and distinct cells over all tables (a cell's identity as the sweep's
    hash sees it, less the sequence content: the generator recipe stands for it)."""
    from dags_slam.sweep.runner import _prior_document

    seen_heavy, seen_baseline, per_table = set(), set(), {}
    for table, (spec, configs) in specs.items():
        per_table[table] = spec.cell_count
        for seq in spec.sequences:
            recipe = (seq.kind, seq.preset, str(seq.path), seq.frames, seq.size, seq.seed)
            for variant in spec.variants:
                for prior in spec.priors:
                    for skip in spec.frame_skips:
                        prior_key = json.dumps(_prior_document(prior), sort_keys=True,
                                               default=str)
                        if variant.is_baseline:
                            seen_baseline.add((recipe, variant.method, prior_key, skip))
                        else:
                            config = json.dumps(configs[variant.name], sort_keys=True)
                            seen_heavy.add((recipe, config, prior_key, skip, spec.evaluate))
    return {"per_table": per_table, "distinct_slam": len(seen_heavy),
            "distinct_baseline": len(seen_baseline)}


def link(shared: Path, link_path: Path) -> None:
    shared.mkdir(parents=True, exist_ok=True)
    if link_path.is_symlink() or not link_path.exists():
        if link_path.is_symlink():
            link_path.unlink()
        link_path.symlink_to(shared, target_is_directory=True)
    elif link_path.resolve() != shared.resolve():
        raise SystemExit(f"{link_path} exists and is not a link to {shared}: use a new --out")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--tables", default=",".join(TABLES),
                        help=f"comma-separated subset of {','.join(TABLES)}")
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--size", default=None, help="WIDTHxHEIGHT")
    parser.add_argument("--seeds", default=None, help="comma-separated generator seeds")
    parser.add_argument("--seg-model", type=Path, default=None,
                        help="the YOLO model of the scheduler table (default: the file's path)")
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument("--ray", default=None, metavar="auto|ADDRESS")
    engine.add_argument("--workers", type=int, default=None)
    parser.add_argument("--cpus-per-cell", type=int, default=1)
    parser.add_argument("--layout-only", action="store_true",
                        help="lay out what DIR holds, run nothing")
    parser.add_argument("--count", action="store_true",
                        help="print the cells of each table and the distinct cells; run nothing")
    args = parser.parse_args()
    args.seeds = None if args.seeds is None else [int(s) for s in args.seeds.split(",")]
    tables = [t.strip() for t in args.tables.split(",") if t.strip()]
    unknown = sorted(set(tables) - set(TABLES))
    if unknown:
        parser.error(f"unknown table(s) {unknown}; tables are {list(TABLES)}")

    from dags_slam import yamlio
    from dags_slam.commands.sweep import make_executor
    from dags_slam.sweep import load_spec, run_sweep
    from dags_slam.sweep.paper import layout
    from dags_slam.sweep.runner import resolve_configs

    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    folders = {t: out / t for t in tables}
    timing = {"tables": {}, "executor": None}
    if args.count:
        specs = {}
        for table in tables:
            source = PAPER / f"{table}.yaml"
            path = out / f".count-{table}.yaml"
            path.write_text(json.dumps(resized(yamlio.load_file(source), source, args)))
            spec = load_spec(path)
            specs[table] = (spec, resolve_configs(spec))
            path.unlink()
        print(json.dumps(distinct_cells(specs), indent=2))
        return 0
    if not args.layout_only:
        specs = {}
        for table in tables:
            source = PAPER / f"{table}.yaml"
            doc = resized(yamlio.load_file(source), source, args)
            folder = folders[table]
            folder.mkdir(parents=True, exist_ok=True)
            link(out / "cells", folder / "cells")
            link(out / "sequences", folder / "sequences")
            path = folder / "sweep.yaml"
            path.write_text(json.dumps(doc, indent=2) + "\n")  # JSON is YAML 1.2
            spec = load_spec(path)
            specs[table] = (spec, resolve_configs(spec))
        ns = argparse.Namespace(workers=args.workers, ray=args.ray,
                                cpus_per_cell=args.cpus_per_cell)
        executor = make_executor(ns)
        timing["executor"] = executor.description
        start_all = time.perf_counter()
        failed = 0
        try:
            for table, (spec, configs) in specs.items():
                start = time.perf_counter()
                print(f"paper_tables: {table}: {spec.cell_count} cell(s) on "
                      f"{executor.description}", file=sys.stderr, flush=True)
                result = run_sweep(spec, folders[table], executor,
                                   cpus_per_cell=args.cpus_per_cell, configs=configs)
                failed += len(result.failed)
                timing["tables"][table] = {"cells": len(result.rows), "ran": len(result.ran),
                                           "skipped": len(result.skipped),
                                           "failed": len(result.failed),
                                           "wall_s": time.perf_counter() - start}
                print(f"paper_tables: {table}: {json.dumps(timing['tables'][table])}",
                      file=sys.stderr, flush=True)
        finally:
            executor.close(cancel=False)
        timing["wall_s"] = time.perf_counter() - start_all
        timing["cpus"] = os.cpu_count()
        # One record per invocation: a later run of some tables (a changed variant reruns
        # only its cells) does not erase how long the earlier ones took.
        log = out / "timing.json"
        previous = json.loads(log.read_text()) if log.is_file() else {}
        runs = previous.get("runs", [previous] if "tables" in previous else [])
        runs.append(timing)
        log.write_text(json.dumps({"runs": runs}, indent=2) + "\n")
    else:
        failed = 0
    md = out / "paper_tables.md"
    md.write_text(layout(folders) + "\n")
    print(f"paper_tables: wrote {md}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
