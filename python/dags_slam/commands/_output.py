"""Output paths checked before any work: every command's ``--out`` / ``--stats`` goes through here.

``output_file(path, flag)`` and ``output_dir(path, flag)`` make sure the result can be written
*before* minutes of tracking or rendering are spent: a file is not an existing folder (and vice
versa), the folders above it are folders, and the place is writable. Writability is probed for
real (creating the missing folders and a probe file, then removing exactly what the probe
created), because permission bits alone do not tell (``/proc`` looks writable to root). Nothing
is left behind by the check; the command creates the folders when it writes. A failure raises
:class:`DagsError` naming the flag and the path, which the CLI prints as one line (exit 2).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Iterable, List, Optional, Union

from dags_slam.errors import DagsError

PathLike = Union[str, Path]


def _missing_parents(path: Path, flag: str) -> List[Path]:
    """Folders above ``path`` that do not exist yet (outermost first); refuses a file in the way."""
    missing = []
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise DagsError(f"{flag} {path}: {parent} is a file, not a folder")
            break
        missing.append(parent)
    return list(reversed(missing))


def _probe(path: Path, flag: str, what: str, create: List[Path], probe_in: Path) -> None:
    """Create ``create`` (folders), a probe file in ``probe_in``, then remove all of them."""
    made: List[Path] = []
    try:
        for folder in create:
            folder.mkdir()
            made.append(folder)
        with tempfile.NamedTemporaryFile(dir=probe_in, prefix=".dags-slam-probe-"):
            pass
    except OSError as err:
        reason = err.strerror or str(err)
        raise DagsError(f"{flag} {path}: cannot write {what} there ({reason})") from None
    finally:
        for folder in reversed(made):
            try:
                folder.rmdir()
            except OSError:
                pass


def output_file(
    path: PathLike, flag: str, inputs: Optional[Iterable[PathLike]] = None
) -> Path:
    """Check that file ``path`` (given as ``flag``) can be written; return it as a Path.

    ``inputs`` are files the command reads: an output that would overwrite one is refused.
    """
    path = Path(path)
    if str(path) in ("", "."):
        raise DagsError(f"{flag}: expected a file name, got {str(path)!r}")
    if path.is_dir():
        raise DagsError(
            f"{flag} {path}: is a folder; give a file name (e.g. {path / 'trajectory.txt'})"
        )
    for source in inputs or ():
        source = Path(source)
        if source.exists() and path.exists() and os.path.samefile(source, path):
            raise DagsError(f"{flag} {path}: is an input of this command; refusing to overwrite it")
    if path.exists():
        if not os.access(path, os.W_OK):
            raise DagsError(f"{flag} {path}: file exists and is not writable")
        try:
            with path.open("a"):
                pass
        except OSError as err:
            raise DagsError(
                f"{flag} {path}: cannot write the file ({err.strerror or err})"
            ) from None
        return path
    missing = _missing_parents(path, flag)
    parent = path.parent
    _probe(path, flag, "a file", missing, parent)
    return path


def output_dir(path: PathLike, flag: str) -> Path:
    """Check that folder ``path`` (given as ``flag``) exists or can be created, and is writable."""
    path = Path(path)
    if str(path) == "":
        raise DagsError(f"{flag}: expected a folder, got ''")
    if path.exists() and not path.is_dir():
        raise DagsError(f"{flag} {path}: is a file, not a folder")
    if path.is_dir():
        _probe(path, flag, "files", [], path)
        return path
    missing = _missing_parents(path, flag) + [path]
    _probe(path, flag, "files", missing, path)
    return path


def same_file(a: PathLike, b: PathLike) -> bool:
    """Whether two output paths name the same file (they need not exist yet)."""
    return Path(a).resolve() == Path(b).resolve()
