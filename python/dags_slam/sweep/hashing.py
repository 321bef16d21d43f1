"""What identifies a sweep cell: the hash of its inputs (docs/sweep.md, "Resume").

A cell's hash is the SHA-256 (first 16 hex digits) of a canonical JSON document holding:

* the package: ``dags_slam.__version__`` and the git commit of the source tree it runs from
  (:func:`package_identity`; ``"unknown"`` for an installed wheel; uncommitted edits are not
  seen);
* the resolved configuration: every section of the :class:`~dags_slam.system.SlamConfig`
  after the base config and the variant's overrides, in deterministic mode, as the engine
  writes it (``to_yaml``; ``None`` for ``mapping: null``);
* the sequence's content (:func:`sequence_digest`): the bytes of ``rgb.txt``, ``depth.txt``,
  ``groundtruth.txt`` and ``intrinsics.yaml`` and the name and size of every image they list
  and of every file in ``masks/``, plus each file's modification time for a folder named by
  ``path`` (a generated sequence is written once by the sweep, its times say nothing);
* the frame limit and frame-skip factor, the prior (source, corruption, seed, and the content
  of its masks folder or model file) and whether the cell evaluates the map;
* the variant's method (``dags-slam`` or ``open3d``). An ``open3d`` cell runs no dags-slam
  configuration and evaluates no map: its document has ``config`` and ``eval`` null (so the
  run profile, ``base_config`` and ``eval`` do not move it) and the installed Open3D version
  instead (:func:`method_document`).

The sequence's name, the variant's name and the prior's name are labels, not inputs: renaming
one keeps its finished cells.
"""

from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from pathlib import Path
from typing import Any, Dict, Iterable, Optional, Tuple

from dags_slam.errors import DagsError

HASH_FORMAT = 2  #: 2: the method (dags-slam / open3d) is part of the document
TEXT_FILES = ("rgb.txt", "depth.txt", "groundtruth.txt", "intrinsics.yaml")


@functools.lru_cache(maxsize=1)
def package_identity() -> Tuple[str, str]:
    """(``dags_slam.__version__``, the git commit of the source tree the package is imported
    from, or ``"unknown"`` when it is not a tracked file of a git work tree)."""
    import dags_slam

    package = Path(dags_slam.__file__).resolve().parent
    commit = "unknown"
    try:
        tracked = subprocess.run(
            ["git", "-C", str(package), "ls-files", "--error-unmatch", "__init__.py"],
            capture_output=True, timeout=30)
        if tracked.returncode == 0:
            head = subprocess.run(["git", "-C", str(package), "rev-parse", "HEAD"],
                                  capture_output=True, text=True, timeout=30)
            if head.returncode == 0 and head.stdout.strip():
                commit = head.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return str(dags_slam.__version__), commit


def _update_file(h: Any, path: Path) -> None:
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    try:
        _update_file(h, path)
    except OSError as exc:
        raise DagsError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    return h.hexdigest()


def _stat_line(path: Path, name: str, mtimes: bool) -> str:
    st = path.stat()
    return f"{name}\t{st.st_size}" + (f"\t{st.st_mtime_ns}" if mtimes else "") + "\n"


def folder_digest(folder: Path, mtimes: bool = True) -> str:
    """SHA-256 over the names, sizes (and modification times) of the files under ``folder``
    (recursively, sorted): cheap, and it changes when a file is replaced."""
    h = hashlib.sha256()
    if not folder.is_dir():
        raise DagsError(f"{folder}: folder not found")
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(_stat_line(path, path.relative_to(folder).as_posix(), mtimes).encode())
    return h.hexdigest()


def _listed_files(list_path: Path) -> Iterable[str]:
    from dags_slam.datasets.textfiles import read_stamped_files

    for _line, _stamp, filename in read_stamped_files(list_path):
        yield filename


def sequence_digest(root: Path, mtimes: bool = True) -> str:
    """SHA-256 of a TUM-layout sequence's content as the module docstring says: its text
    files' bytes, and the names, sizes (and, with ``mtimes``, modification times) of the
    images they list and of ``masks/``."""
    root = Path(root)
    h = hashlib.sha256()
    try:
        for name in TEXT_FILES:
            path = root / name
            h.update(f"{name}\n".encode())
            if path.is_file():
                _update_file(h, path)
            h.update(b"\n")
        for name in ("rgb.txt", "depth.txt"):
            if (root / name).is_file():
                for filename in _listed_files(root / name):
                    h.update(_stat_line(root / filename, filename, mtimes).encode())
        if (root / "masks").is_dir():
            h.update(b"masks\n" + folder_digest(root / "masks", mtimes).encode())
    except OSError as exc:
        raise DagsError(f"sequence {root}: cannot read {exc.filename} ({exc.strerror or exc})"
                        ) from exc
    return h.hexdigest()


def config_sections(config: Any) -> Dict[str, Optional[str]]:
    """Each section of a :class:`~dags_slam.system.SlamConfig` as the engine writes it
    (``None`` for a section switched off)."""
    from dags_slam.system import SECTIONS

    return {s: (None if getattr(config, s) is None else getattr(config, s).to_yaml())
            for s in SECTIONS}


def canonical_hash(document: Dict[str, Any], digits: int = 16) -> str:
    """SHA-256 of ``document`` as sorted compact JSON, first ``digits`` hex digits."""
    text = json.dumps(document, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:digits]


def method_document(method: str) -> Dict[str, Any]:
    """What of a cell's method its hash covers: the name, and for ``open3d`` the installed
    Open3D version (read from the package metadata, without importing it; None when absent:
    the cell then fails, and hashes anew once Open3D is installed)."""
    if method == "dags-slam":
        return {"name": method}
    from dags_slam.baselines.open3d_odometry import open3d_version

    return {"name": method, "open3d": open3d_version()}


def cell_document(*, version: str, commit: str, config: Optional[Dict[str, Optional[str]]],
                  sequence: str, frames: Optional[int], frame_skip: int,
                  prior: Dict[str, Any], evaluate: Optional[bool],
                  method: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """The inputs of one cell that its hash covers (module docstring); ``method`` is
    :func:`method_document`'s (default: ``dags-slam``)."""
    return {"format": HASH_FORMAT, "version": version, "commit": commit, "config": config,
            "sequence": sequence, "frames": frames, "frame_skip": frame_skip,
            "prior": prior, "eval": evaluate,
            "method": method if method is not None else method_document("dags-slam")}


def synth_key(preset: str, frames: int, size: Tuple[int, int], seed: int,
              trajectory: Optional[str] = None, people_dir: Optional[str] = None) -> str:
    """The folder name of a generated sequence under ``DIR/sequences``: the recipe and a hash
    of it with the generator's input files and the package identity (a new commit
    regenerates)."""
    version, commit = package_identity()
    tag = canonical_hash({"preset": preset, "frames": frames, "size": list(size),
                          "seed": seed, "trajectory": trajectory, "people_dir": people_dir,
                          "version": version, "commit": commit}, 8)
    return f"{preset}-{frames}f-{size[0]}x{size[1]}-s{seed}-{tag}"

