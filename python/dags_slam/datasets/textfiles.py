"""Line-oriented TUM text files (``rgb.txt``, ``depth.txt``, ``groundtruth.txt``, trajectories).

Parsing follows the TUM RGB-D tools (``associate.py``'s ``read_file_list``): ``#`` starts a comment
line, commas and tabs count as spaces, blank lines are skipped. Unlike those tools, a line that
does not have the expected fields raises :class:`DatasetError` naming the file and line number
instead of being dropped or crashing later.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import List, Tuple, Union

from dags_slam.errors import DatasetError

PathLike = Union[str, Path]


def read_lines(path: PathLike) -> List[Tuple[int, List[str]]]:
    """Return ``(line_number, fields)`` for each data line of a TUM text file (1-based lines)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: {'is not a file' if path.exists() else 'file not found'}")
    try:
        data = path.read_bytes()
    except OSError as err:
        raise DatasetError(f"{path}: cannot read text file ({err.strerror})") from err
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise DatasetError(f"{path}:{line}: not UTF-8 text (byte {err.start})") from err
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        rows.append((number, stripped.replace(",", " ").replace("\t", " ").split()))
    return rows


def parse_float(path: PathLike, line: int, field: str, what: str) -> float:
    """``float(field)``, or a :class:`DatasetError` naming file, line and field when it is not a
    finite number."""
    try:
        value = float(field)
    except ValueError:
        raise DatasetError(f"{path}:{line}: {what} is not a number: {field!r}") from None
    if not math.isfinite(value):
        raise DatasetError(f"{path}:{line}: {what} is not finite: {field!r}")
    return value


def read_stamped_files(path: PathLike) -> List[Tuple[int, float, str]]:
    """Read an image list (``timestamp filename`` per line) as ``(line, timestamp, filename)``."""
    rows = []
    for line, fields in read_lines(path):
        if len(fields) != 2:
            raise DatasetError(
                f"{path}:{line}: expected 'timestamp filename', got {len(fields)} field(s)"
            )
        rows.append((line, parse_float(path, line, fields[0], "timestamp"), fields[1]))
    return rows
