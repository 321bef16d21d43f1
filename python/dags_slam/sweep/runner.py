"""Running a sweep: :func:`run_sweep` plans the cells, runs what is not finished, and writes the
outputs (docs/sweep.md).

1. Every variant's configuration is resolved (the run profile, ``base_config``, the variant's
   overrides, deterministic mode): a bad override stops the sweep before anything runs, the
   error naming ``variants.NAME``. An ``open3d`` variant (``method: open3d``) has none: its
   cells run ``dags-slam odometry --method open3d`` (:mod:`dags_slam.sweep.jobs`).
2. Each synth sequence is generated once into ``DIR/sequences/<recipe>-<tag>/`` (a job on the
   executor; kept for later runs), each frame-skip factor k > 1 gets a view
   ``DIR/sequences/views/...`` that lists every k-th frame and links the rest.
3. Each cell's hash (:mod:`dags_slam.sweep.hashing`) names its folder ``DIR/cells/<hash>/``;
   a cell whose ``done.json`` is there is skipped, the rest run on the executor, a failed
   attempt is retried (``retries`` times, a new child process each), then reported.
4. ``results.csv``, ``tables.md`` and ``plots/`` are written from every cell of the current
   spec: finished ones from their done.json, failed ones with their error.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from dags_slam.errors import DagsError
from dags_slam.sweep.hashing import (
    canonical_hash,
    cell_document,
    config_sections,
    file_digest,
    folder_digest,
    method_document,
    package_identity,
    sequence_digest,
    synth_key,
)
from dags_slam.sweep.jobs import CellJob, GenerateJob, Outcome, read_done
from dags_slam.sweep.results import CellRow, write_csv, write_plots, write_tables
from dags_slam.sweep.spec import PriorSpec, SequenceSpec, SweepSpec, VariantSpec


@dataclass
class PlannedCell:
    """One cell: its axes, and (once its sequence exists) its hash and job."""

    sequence: SequenceSpec
    variant: VariantSpec
    prior: PriorSpec
    frame_skip: int
    hash: str = ""
    job: Optional[CellJob] = None
    error: str = ""  #: why the cell could not even be planned (its sequence failed)

    @property
    def name(self) -> str:
        return f"{self.sequence.name}/{self.variant.name}/{self.prior.name}/skip{self.frame_skip}"


@dataclass
class SweepResult:
    """What :func:`run_sweep` did: every row, and which cells ran, were skipped or failed."""

    rows: List[CellRow]
    ran: List[str] = field(default_factory=list)  #: hashes of the cells run and finished now
    skipped: List[str] = field(default_factory=list)  #: hashes already done
    failed: List[str] = field(default_factory=list)  #: cell names failed
    retried: List[str] = field(default_factory=list)  #: cell names that needed a retry
    executor: str = ""
    wall_s: float = 0.0
    results_csv: Optional[Path] = None
    tables_md: Optional[Path] = None


def resolve_variant(spec: SweepSpec, variant: VariantSpec):
    """The variant's :class:`~dags_slam.system.SlamConfig`: run profile, base_config, the
    overrides, deterministic mode (errors name the sweep file and ``variants.NAME``)."""
    from dags_slam.system import SlamConfig

    config = SlamConfig.from_yaml(spec.base_config)
    config.apply_mapping(variant.overrides, f"sweep {spec.path}: variants.{variant.name}",
                         f"{spec.path} variants.{variant.name}")
    config.set("system.mode", "deterministic")
    return config


def resolve_configs(spec: SweepSpec) -> Dict[str, Dict[str, Optional[str]]]:
    """Every ``dags-slam`` variant's resolved sections (:func:`resolve_variant`, then
    :func:`~dags_slam.sweep.hashing.config_sections`), by variant name (baseline variants,
    which run no configuration, have none)."""
    return {v.name: config_sections(resolve_variant(spec, v)) for v in spec.variants
            if not v.is_baseline}


#: config.yaml of an open3d cell (it runs no dags-slam configuration).
BASELINE_CONFIG_YAML = ("# this sweep cell runs a baseline (`dags-slam odometry --method {method}`"
                        "), not dags-slam: it has no configuration\n")


def _config_yaml(sections: Dict[str, Optional[str]]) -> str:
    """A --config file reproducing the resolved sections exactly."""
    from dags_slam import yamlio

    data = {s: (None if text is None else yamlio.loads(text, f"resolved {s}"))
            for s, text in sections.items()}
    return "# the resolved configuration of this sweep cell\n" + yamlio.dumps(data)


def _prior_document(prior: PriorSpec) -> Dict[str, object]:
    digest = None
    if prior.source == "masks":
        digest = folder_digest(prior.path)
    elif prior.source == "seg-model":
        digest = file_digest(prior.path)
    return {"source": prior.source, "digest": digest,
            "corruption": prior.corruption if prior.source != "none" else "none",
            "seed": prior.seed if prior.source != "none" else 0}


def make_view(source: Path, out_root: Path, frame_skip: int, frames: Optional[int],
              digest: str) -> Path:
    """A TUM-layout view of ``source`` with its first ``frames`` frames (all when None), every
    ``frame_skip``-th of them: rgb.txt and depth.txt list the kept frames' files as the source
    names them (each colour image with the depth image the source associates with it),
    groundtruth.txt is copied, every other entry (images, masks/, static/, ...) is a symbolic
    link into the source. Built once (named by the source's digest) and reused."""
    from dags_slam.datasets import open_sequence
    from dags_slam.datasets.textfiles import read_stamped_files

    name = f"{digest[:16]}-first{frames or 'all'}-skip{frame_skip}"
    view = out_root / name
    if view.is_dir():
        return view
    seq = open_sequence(source)
    kept = list(seq)[:frames][::frame_skip]
    rgb_rows = {line: (stamp, f) for line, stamp, f in read_stamped_files(source / "rgb.txt")}
    depth_rows = {line: (stamp, f) for line, stamp, f in
                  read_stamped_files(source / "depth.txt")}
    tmp = out_root / f".{name}.{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for what, rows, line_of in (("rgb", rgb_rows, "rgb_line"), ("depth", depth_rows,
                                                                "depth_line")):
        text = [f"# {what} images: every {frame_skip}-th frame of {source}"]
        for frame in kept:
            stamp, filename = rows[getattr(frame, line_of)]
            text.append(f"{stamp!r} {filename}")
        (tmp / f"{what}.txt").write_text("\n".join(text) + "\n")
    for entry in sorted(source.iterdir()):
        if entry.name in ("rgb.txt", "depth.txt"):
            continue
        if entry.name == "groundtruth.txt":
            shutil.copyfile(entry, tmp / entry.name)
        else:
            (tmp / entry.name).symlink_to(entry.resolve())
    try:
        os.replace(tmp, view)
    except OSError:  # built meanwhile by another run
        shutil.rmtree(tmp, ignore_errors=True)
    return view


class _Progress:
    """The bar over cells (stderr; off when stderr is not a terminal)."""

    def __init__(self, total: int, initial: int, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=initial, unit="cell", file=sys.stderr,
                        dynamic_ncols=True, disable=None if enabled else True)

    def note(self, text: str) -> None:
        from tqdm import tqdm

        tqdm.write(text, file=sys.stderr)

    def update(self, failed: int) -> None:
        self.bar.set_postfix_str(f"failed {failed}")
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _synth_inputs(preset: str) -> Tuple[Optional[str], Optional[str]]:
    """The TUM trajectory file and person cut-outs folder the generator would use for
    ``preset`` here (None: none found, or not needed)."""
    from dags_slam.synth.config import TUM_SEQUENCES, preset_config
    from dags_slam.synth.generator import default_people_dir, find_tum_trajectory

    cfg = preset_config(preset)
    trajectory = (find_tum_trajectory(cfg.trajectory) if cfg.trajectory in TUM_SEQUENCES
                  else None)
    people = default_people_dir() if (cfg.cutouts or cfg.posters) else None
    return (None if trajectory is None else str(trajectory.resolve()),
            None if people is None else str(people.resolve()))


def _generate_sequences(spec: SweepSpec, out: Path, executor, retries: int, cpus: int,
                        timeout_s: Optional[float], identity: Tuple[str, str],
                        note) -> Tuple[Dict[str, Path], Dict[str, str]]:
    """The folder of every sequence (generating synth ones not yet there) and the error of
    every sequence that could not be made, by sequence name."""
    from dags_slam.sweep.executors import drive

    folders: Dict[str, Path] = {}
    errors: Dict[str, str] = {}
    jobs: Dict[str, GenerateJob] = {}
    for seq in spec.sequences:
        if seq.kind == "path":
            folders[seq.name] = seq.path
            continue
        trajectory, people = _synth_inputs(seq.preset)
        key = synth_key(seq.preset, seq.frames, seq.size, seq.seed, trajectory, people)
        folders[seq.name] = out / "sequences" / key
        if not folders[seq.name].is_dir() and key not in jobs:
            jobs[key] = GenerateJob(key=key, preset=seq.preset, frames=seq.frames,
                                    size=seq.size, seed=seq.seed,
                                    out=str(folders[seq.name]), identity=identity,
                                    trajectory=trajectory, people_dir=people, cpus=cpus,
                                    timeout_s=timeout_s)
    if jobs:
        (out / "sequences").mkdir(parents=True, exist_ok=True)
        note(f"dags-slam sweep: generating {len(jobs)} synth sequence(s) into "
             f"{out / 'sequences'}")
        failed: Dict[str, str] = {}

        def finished(job, outcome: Outcome) -> None:
            if not outcome.ok:
                failed[job.key] = outcome.error

        def retry(job, outcome: Outcome) -> None:
            note(f"dags-slam sweep: retrying {job.label}: {outcome.error}")

        drive(executor, jobs.values(), retries, finished, retry)
        for seq in spec.sequences:
            if seq.kind == "synth" and folders[seq.name].name in failed:
                errors[seq.name] = failed[folders[seq.name].name]
    return folders, errors


def plan(spec: SweepSpec, out: Path, folders: Optional[Dict[str, Path]] = None,
         errors: Optional[Dict[str, str]] = None,
         configs: Optional[Dict[str, Dict[str, Optional[str]]]] = None,
         identity: Optional[Tuple[str, str]] = None, cpus: int = 1,
         timeout_s: Optional[float] = None) -> List[PlannedCell]:
    """Every cell of the spec, in order, with its hash and job (or the error of its
    sequence). ``folders`` gives each sequence's folder by name (default: the spec's paths;
    synth sequences must have been generated), ``configs`` each variant's resolved sections
    (default: resolved here), ``identity`` the package's (default: this one's)."""
    from dags_slam.datasets import open_sequence

    out = Path(out)
    errors = errors or {}
    folders = folders or {s.name: s.path for s in spec.sequences if s.kind == "path"}
    if configs is None:
        configs = resolve_configs(spec)
    identity = identity or package_identity()
    priors = {p.name: _prior_document(p) for p in spec.priors}
    methods = {m: method_document(m) for m in {v.method for v in spec.variants}}
    cells: List[PlannedCell] = []
    for seq in spec.sequences:
        source = folders[seq.name]
        digest = None
        if seq.name not in errors:
            try:
                if seq.kind == "path":
                    open_sequence(source)  # a broken folder is the spec's error, not a cell's
                digest = sequence_digest(source, mtimes=seq.kind == "path")
            except DagsError as exc:
                raise DagsError(f"sweep {spec.path}: sequence {seq.name}: {exc}") from exc
        for variant in spec.variants:
            for prior in spec.priors:
                for skip in spec.frame_skips:
                    cell = PlannedCell(seq, variant, prior, skip)
                    cells.append(cell)
                    if digest is None:
                        cell.error = errors[seq.name]
                        continue
                    limit = seq.frames if seq.kind == "path" else None
                    baseline = variant.is_baseline
                    # A baseline cell runs no dags-slam configuration and evaluates no map.
                    cell.hash = canonical_hash(cell_document(
                        version=identity[0], commit=identity[1],
                        config=None if baseline else configs[variant.name],
                        sequence=digest, frames=limit, frame_skip=skip,
                        prior=priors[prior.name],
                        evaluate=None if baseline else spec.evaluate,
                        method=methods[variant.method]))
                    flags: List[str] = []
                    seq_dir = source
                    if skip > 1:
                        seq_dir = make_view(source, out / "sequences" / "views", skip, limit,
                                            digest)
                    elif limit is not None:
                        flags += ["--frames", str(limit)]
                    flags += prior.run_flags()
                    if not spec.evaluate and not baseline:
                        flags.append("--no-eval")
                    cell.job = CellJob(
                        key=cell.hash, cell_dir=str(out / "cells" / cell.hash),
                        sequence_dir=str(seq_dir), run_flags=tuple(flags),
                        config_yaml=(BASELINE_CONFIG_YAML.format(method=variant.method)
                                     if baseline else _config_yaml(configs[variant.name])),
                        labels=_labels(cell), identity=identity, cpus=cpus,
                        timeout_s=timeout_s, method=variant.method)
    return cells


def _labels(cell: PlannedCell) -> Dict[str, object]:
    seq = cell.sequence
    return {"cell": cell.name, "sequence": seq.name,
            "source": seq.preset if seq.kind == "synth" else str(seq.path),
            "seed": seq.seed, "sequence_frames": seq.frames, "frame_skip": cell.frame_skip,
            "variant": cell.variant.name, "method": cell.variant.method,
            "prior": cell.prior.name,
            "prior_source": cell.prior.source, "corruption": cell.prior.corruption,
            "prior_seed": cell.prior.seed}


def _row(cell: PlannedCell, record: Optional[dict], failure: Optional[Outcome]) -> CellRow:
    labels = _labels(cell)
    if record is not None:
        row = CellRow(**labels, status="ok", attempts=int(record.get("attempts", 1)),
                      error="", hash=cell.hash)
        row.fill_metrics(record.get("metrics") or {})
        row.cell_wall_s = record.get("wall_s")
        row.host = str(record.get("host", ""))
        return row
    error = cell.error or (failure.error if failure is not None else "not run")
    attempts = failure.attempt if failure is not None else 0
    return CellRow(**labels, status="failed", attempts=attempts, error=error, hash=cell.hash,
                   host=failure.host if failure is not None else "")


def write_outputs(spec: SweepSpec, out: Path, cells: List[PlannedCell],
                  failures: Dict[str, Outcome]) -> Tuple[List[CellRow], Path, Path]:
    """results.csv, tables.md and plots/ from every cell (module docstring)."""
    rows = []
    for cell in cells:
        record = read_done(out / "cells" / cell.hash, cell.hash) if cell.hash else None
        rows.append(_row(cell, record, failures.get(cell.hash)))
    csv_path = write_csv(out / "results.csv", rows)
    plotted = write_plots(out / "plots", rows)
    tables = write_tables(out / "tables.md", rows, spec.name, plotted)
    return rows, csv_path, tables


def run_sweep(spec: SweepSpec, out: Path, executor, retries: int = 1, cpus_per_cell: int = 1,
              timeout_s: Optional[float] = None, progress: bool = True,
              configs: Optional[Dict[str, Dict[str, Optional[str]]]] = None) -> SweepResult:
    """Runs ``spec`` into folder ``out`` on ``executor`` (module docstring; ``configs``: the
    result of :func:`resolve_configs` when the caller has it). The executor is the caller's to
    close."""
    from dags_slam.sweep.executors import drive

    start = time.perf_counter()
    out = Path(out).resolve()
    (out / "cells").mkdir(parents=True, exist_ok=True)

    def note(text: str) -> None:
        print(text, file=sys.stderr)

    configs = resolve_configs(spec) if configs is None else configs
    identity = package_identity()
    folders, errors = _generate_sequences(spec, out, executor, retries, cpus_per_cell,
                                          timeout_s, identity, note)
    cells = plan(spec, out, folders, errors, configs, identity, cpus_per_cell, timeout_s)
    unique: Dict[str, PlannedCell] = {}
    for cell in cells:
        if cell.hash and cell.hash not in unique:
            unique[cell.hash] = cell
    done = {h for h in unique if read_done(out / "cells" / h, h) is not None}
    todo = [c.job for h, c in unique.items() if h not in done]
    result = SweepResult(rows=[], skipped=sorted(done), executor=executor.description)
    failures: Dict[str, Outcome] = {}
    bar = _Progress(len(unique), len(done), progress)
    if done:
        bar.note(f"dags-slam sweep: {len(done)} of {len(unique)} cell(s) already done in "
                 f"{out / 'cells'}: skipped")

    def finished(job: CellJob, outcome: Outcome) -> None:
        if outcome.ok:
            result.ran.append(job.key)
        else:
            failures[job.key] = outcome
            bar.note(f"dags-slam sweep: cell {job.label} failed after {outcome.attempt} "
                     f"attempt(s): {outcome.error}")
        bar.update(len(failures))

    def retry(job: CellJob, outcome: Outcome) -> None:
        result.retried.append(job.label)
        bar.note(f"dags-slam sweep: retrying cell {job.label} (attempt {job.attempt} "
                 f"failed: {outcome.error})")

    try:
        drive(executor, todo, retries, finished, retry)
    finally:
        bar.close()
        result.rows, result.results_csv, result.tables_md = write_outputs(
            spec, out, cells, failures)
    result.failed = [r.cell for r in result.rows if r.status != "ok"]
    result.wall_s = time.perf_counter() - start
    return result
