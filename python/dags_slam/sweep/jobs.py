"""The work a sweep hands to its workers: generating a synth sequence, running one cell.

Each job runs its ``dags-slam`` command as a child process (:mod:`dags_slam.sweep._child`), so
that a crashing cell cannot take its worker down and ``RAYON_NUM_THREADS`` applies to it, and
returns an :class:`Outcome`; :func:`execute_job` never raises. A job knows its attempt number:
every attempt is a new child process writing into its own folder.

A cell's folder ``DIR/cells/<hash>/`` holds ``config.yaml`` (the resolved configuration the
cell ran with), ``attempt-N.json`` and ``attempt-N.log`` per attempt (worker process, host,
exit status, the command's output), ``run/`` (the ``dags-slam run`` outputs of the attempt
that finished) and, written last by an atomic rename, ``done.json``: the cell's labels, hash,
attempts, wall time and its run's ``metrics.json``. A cell with a readable ``done.json`` of its
own hash is finished; nothing else is.

A cell of an ``open3d`` variant runs ``dags-slam odometry SEQ --out D --method open3d`` with the
cell's frame limit and prior flags instead of ``run`` (its config.yaml says it has no
configuration); attempts, retries, ``run/`` and ``done.json`` are the same.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

DONE_FILE = "done.json"
THREAD_VARIABLES = ("RAYON_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                    "MKL_NUM_THREADS")


@dataclass(frozen=True)
class Outcome:
    """What one attempt of a job gave."""

    key: str
    ok: bool
    attempt: int
    error: str = ""
    wall_s: float = 0.0
    host: str = ""
    #: A cell's done.json record (None for a generation job or a failure).
    record: Optional[Dict[str, Any]] = field(default=None, compare=False)


@dataclass(frozen=True)
class GenerateJob:
    """Render synth preset ``preset`` into ``out`` (through a temporary sibling folder, renamed
    when complete, so that an existing ``out`` is always a whole sequence)."""

    key: str
    preset: str
    frames: int
    size: Tuple[int, int]
    seed: int
    out: str
    identity: Tuple[str, str]
    #: The TUM trajectory file and the person cut-outs folder as the driver found them (a
    #: worker's own search depends on its working directory); None: the generator's default.
    trajectory: Optional[str] = None
    people_dir: Optional[str] = None
    cpus: int = 1
    timeout_s: Optional[float] = None
    attempt: int = 1

    @property
    def label(self) -> str:
        return f"synth {self.key}"

    def retry(self) -> GenerateJob:
        return replace(self, attempt=self.attempt + 1)


@dataclass(frozen=True)
class CellJob:
    """One ``dags-slam run`` (or, for an ``open3d`` variant, ``dags-slam odometry``) of a sweep
    cell (module docstring)."""

    key: str  #: the cell's hash
    cell_dir: str
    sequence_dir: str
    #: flags after ``run SEQ --out D --deterministic --config C`` (``odometry SEQ --out D
    #: --method open3d`` for an open3d cell)
    run_flags: Tuple[str, ...]
    config_yaml: str  #: the resolved configuration, written to config.yaml
    labels: Dict[str, Any] = field(compare=False, hash=False)
    identity: Tuple[str, str] = ("", "")
    cpus: int = 1
    timeout_s: Optional[float] = None
    attempt: int = 1
    method: str = "dags-slam"  #: the variant's method (dags_slam.sweep.spec.METHODS)

    def argv(self, out: str, config: str) -> List[str]:
        """The ``dags-slam`` command of an attempt writing into ``out`` (``config``: the
        cell's config.yaml, which an open3d cell does not read)."""
        if self.method == "open3d":
            return ["odometry", self.sequence_dir, "--out", out, "--method", "open3d",
                    *self.run_flags]
        return ["run", self.sequence_dir, "--out", out, "--deterministic", "--config", config,
                *self.run_flags]

    @property
    def label(self) -> str:
        return str(self.labels.get("cell", self.key))

    def retry(self) -> CellJob:
        return replace(self, attempt=self.attempt + 1)


Job = Union[GenerateJob, CellJob]


def write_json_atomic(path: Path, data: Any) -> None:
    """Writes ``data`` as JSON to ``path`` through a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")
    os.replace(tmp, path)


def read_done(cell_dir: Path, key: str) -> Optional[Dict[str, Any]]:
    """The cell's done.json record when it is finished with hash ``key``, else None."""
    path = Path(cell_dir) / DONE_FILE
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("hash") != key or record.get("status") != "ok":
        return None
    return record


def package_environment(env: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    """``env`` (default: this process's environment) with the folder this process imports
    dags_slam from first on PYTHONPATH, so that a child ``python -m dags_slam`` runs the very
    same package (a source tree run with ``PYTHONPATH=python``); unchanged for an installed
    package (site-packages is on every child's path already)."""
    import dags_slam

    env = dict(os.environ if env is None else env)
    parent = Path(dags_slam.__file__).resolve().parent.parent
    if parent.name in ("site-packages", "dist-packages"):
        return env
    path = env.get("PYTHONPATH", "")
    env["PYTHONPATH"] = str(parent) + (os.pathsep + path if path else "")
    return env


def _environment(cpus: int) -> Dict[str, str]:
    """The child's environment: :func:`package_environment` with the thread counts set to the
    cell's CPU share."""
    env = package_environment()
    for name in THREAD_VARIABLES:
        env[name] = str(cpus)
    return env


def _error_text(log: Path, returncode: Optional[int], timed_out: Optional[float]) -> str:
    """One line on why a child failed: its last ``error:`` line, else its last output line,
    with how it ended."""
    if timed_out is not None:
        how = f"ran past the cell timeout ({timed_out:g} s) and was killed"
    elif returncode is not None and returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        how = f"killed by {name}"
    else:
        how = f"exit status {returncode}"
    try:
        lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        lines = []
    errors = [ln for ln in lines if "error:" in ln or ln.startswith(("Traceback", "Error"))]
    tail = errors[-1] if errors else (lines[-1] if lines else "")
    tail = tail if len(tail) <= 400 else tail[:400] + "..."
    return f"{how}: {tail}" if tail else how


def _run_child(argv: List[str], log: Path, cpus: int, timeout_s: Optional[float],
               on_start=None) -> Tuple[Optional[int], Optional[float]]:
    """Runs ``dags-slam ARGV`` as a child that dies with this thread; returns (exit status,
    the timeout when it was hit)."""
    command = [sys.executable, "-m", "dags_slam.sweep._child", str(os.getpid()), *argv]
    with open(log, "w") as out:
        out.write("$ dags-slam " + " ".join(argv) + "\n")
        out.flush()
        child = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=out,
                                 stderr=subprocess.STDOUT, env=_environment(cpus))
        if on_start is not None:
            on_start(child.pid)
        try:
            return child.wait(timeout=timeout_s), None
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
            return None, timeout_s
        except BaseException:
            child.kill()
            child.wait()
            raise


def _ray_node() -> Optional[str]:
    """The id of the Ray node running this job, when it runs as a Ray task."""
    ray = sys.modules.get("ray")
    try:
        if ray is not None and ray.is_initialized():
            return str(ray.get_runtime_context().get_node_id())
    except Exception:  # not inside a Ray worker after all
        pass
    return None


def _identity_error(expected: Tuple[str, str]) -> str:
    from dags_slam.sweep.hashing import package_identity

    have = package_identity()
    if tuple(have) == tuple(expected):
        return ""
    return (f"this worker ({socket.gethostname()}) runs dags-slam {have[0]} (commit {have[1]}) "
            f"but the sweep's hashes are for {expected[0]} (commit {expected[1]}): install the "
            "same dags-slam on every node")


def _generate(job: GenerateJob) -> Outcome:
    host = socket.gethostname()
    start = time.perf_counter()
    error = _identity_error(job.identity)
    if error:
        return Outcome(job.key, False, job.attempt, error, 0.0, host)
    out = Path(job.out)
    if out.is_dir():
        return Outcome(job.key, True, job.attempt, "", 0.0, host)
    tmp = out.with_name(f".{out.name}.attempt-{job.attempt}")
    shutil.rmtree(tmp, ignore_errors=True)
    log = out.with_name(f"{out.name}.attempt-{job.attempt}.log")
    argv = ["synth", "--preset", job.preset, "--out", str(tmp), "--frames", str(job.frames),
            "--size", f"{job.size[0]}x{job.size[1]}", "--seed", str(job.seed), "--quiet"]
    if job.trajectory is not None:
        argv += ["--trajectory", job.trajectory]
    if job.people_dir is not None:
        argv += ["--people-dir", job.people_dir]
    code, timed_out = _run_child(argv, log, job.cpus, job.timeout_s)
    wall = time.perf_counter() - start
    if code != 0 or not (tmp / "rgb.txt").is_file():
        shutil.rmtree(tmp, ignore_errors=True)
        return Outcome(job.key, False, job.attempt, "generating the sequence failed ("
                       + _error_text(log, code, timed_out) + f"; log {log})", wall, host)
    os.replace(tmp, out)
    return Outcome(job.key, True, job.attempt, "", wall, host)


def _run_cell(job: CellJob) -> Outcome:
    host = socket.gethostname()
    start = time.perf_counter()
    error = _identity_error(job.identity)
    if error:
        return Outcome(job.key, False, job.attempt, error, 0.0, host)
    cell = Path(job.cell_dir)
    cell.mkdir(parents=True, exist_ok=True)
    config = cell / "config.yaml"
    tmp = cell / f".config.yaml.{os.getpid()}.tmp"
    tmp.write_text(job.config_yaml)
    os.replace(tmp, config)
    run_dir = cell / f"attempt-{job.attempt}"
    shutil.rmtree(run_dir, ignore_errors=True)
    info_path = cell / f"attempt-{job.attempt}.json"
    info: Dict[str, Any] = {"attempt": job.attempt, "host": host, "worker_pid": os.getpid(),
                            "started_at": time.time(), "cpus": job.cpus,
                            "ray_node": _ray_node()}
    write_json_atomic(info_path, info)

    def started(pid: int) -> None:
        info["cell_pid"] = pid
        write_json_atomic(info_path, info)

    argv = job.argv(str(run_dir), str(config))
    log = cell / f"attempt-{job.attempt}.log"
    code, timed_out = _run_child(argv, log, job.cpus, job.timeout_s, on_start=started)
    wall = time.perf_counter() - start
    info.update(returncode=code, wall_s=wall)
    metrics_path = run_dir / "metrics.json"
    # `run` exits 1 when keyframes reported errors but the run finished and wrote its outputs
    # (`odometry` exits 0 or 2).
    if code in (0, 1) and metrics_path.is_file():
        try:
            metrics = json.loads(metrics_path.read_text())
        except (OSError, ValueError) as exc:
            metrics, error = None, f"cannot read {metrics_path}: {exc}"
        if metrics is not None:
            final = cell / "run"
            shutil.rmtree(final, ignore_errors=True)
            os.replace(run_dir, final)
            record = {"hash": job.key, "status": "ok", "attempts": job.attempt,
                      "returncode": code, "wall_s": wall, "host": host,
                      "finished_at": time.time(), "labels": job.labels,
                      "command": "dags-slam " + " ".join(argv), "metrics": metrics}
            write_json_atomic(info_path, info)
            write_json_atomic(cell / DONE_FILE, record)
            return Outcome(job.key, True, job.attempt, "", wall, host, record)
    else:
        error = _error_text(log, code, timed_out)
    info["error"] = error
    write_json_atomic(info_path, info)
    return Outcome(job.key, False, job.attempt, f"{error} (log {log})", wall, host)


def execute_job(job: Job) -> Outcome:
    """Runs one attempt of ``job`` (module docstring); never raises."""
    try:
        if isinstance(job, GenerateJob):
            return _generate(job)
        return _run_cell(job)
    except Exception as exc:  # a bug or an unwritable folder: reported as the cell's error
        detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return Outcome(job.key, False, job.attempt, f"the worker failed: {detail}",
                       0.0, socket.gethostname())
