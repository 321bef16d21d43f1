"""Per-frame status of a sequence run (``frames.tsv``) and the writer all sequence consumers share.

A tracking run writes two files:

* the trajectory (``--out``, TUM format) with **tracked frames only**: ``tracked``,
  ``recovered`` and ``relocalised`` frames. A lost frame's pose is a guess (the tracker's
  constant-velocity prediction) and a skipped frame has none, so neither is written; TUM
  trajectories may have gaps and ATE associates by timestamp.
* ``frames.tsv`` beside it (name rule: :func:`frames_path`), one row per input frame, tab
  separated with a header: ``frame`` (0-based index in the sequence), ``timestamp``, ``rgb``
  (colour file name), ``status`` (one of :data:`STATUSES`) and ``note`` (why a frame was
  skipped; empty otherwise).

When a run stops at a bad frame or is interrupted, both files hold everything computed so far;
that frame and the ones never reached are rows with status ``skipped`` and a note saying so, so
``frames.tsv`` always accounts for every input frame. Pure Python: no compiled core.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Union

import numpy as np

from dags_slam.errors import DatasetError

PathLike = Union[str, Path]

TRACKED_STATUSES = ("tracked", "recovered", "relocalised")
STATUSES = TRACKED_STATUSES + ("lost", "skipped")
COLUMNS = ("frame", "timestamp", "rgb", "status", "note")


@dataclass
class FrameRecord:
    """One input frame of a run: where it is, what became of it, its pose when tracked."""

    index: int
    timestamp: float
    rgb: str
    status: str
    note: str = ""
    world_from_camera: Optional[np.ndarray] = None

    @property
    def tracked(self) -> bool:
        return self.status in TRACKED_STATUSES


class TrackedFrames:
    """The tracked frames of a run that keeps one :class:`FrameRecord` per input frame in
    ``frames``, and their poses: what ``trajectory.txt`` holds (a lost frame's pose is a guess
    and never reported). Mixed into the run types of ``dags-slam track`` and ``odometry``."""

    frames: List[FrameRecord]

    @property
    def tracked(self) -> List[FrameRecord]:
        return [f for f in self.frames if f.tracked]

    @property
    def timestamps(self) -> np.ndarray:
        """(N,) colour stamps of the tracked frames."""
        return np.array([f.timestamp for f in self.tracked], dtype=np.float64)

    @property
    def world_from_camera(self) -> np.ndarray:
        """(N, 4, 4) poses of the tracked frames (world = first camera)."""
        tracked = self.tracked
        if not tracked:
            return np.zeros((0, 4, 4))
        return np.stack([f.world_from_camera for f in tracked])


def frames_path(trajectory: PathLike) -> Path:
    """``frames.tsv`` beside the trajectory: ``DIR/frames.tsv`` for ``DIR/trajectory.txt``,
    ``DIR/<stem>.frames.tsv`` for any other name (two runs in one folder never share one)."""
    trajectory = Path(trajectory)
    name = "frames.tsv" if trajectory.stem == "trajectory" else f"{trajectory.stem}.frames.tsv"
    return trajectory.with_name(name)


def status_counts(records: Iterable[FrameRecord]) -> Dict[str, int]:
    """Number of frames per status (every status present, 0 included)."""
    counts = dict.fromkeys(STATUSES, 0)
    for record in records:
        counts[record.status] += 1
    return counts


def _clean(text: str) -> str:
    return " ".join(str(text).split())


def write_frames_tsv(path: PathLike, records: Iterable[FrameRecord]) -> None:
    """Write ``frames.tsv`` (see the module docstring)."""
    with Path(path).open("w", encoding="utf-8", newline="") as out:
        writer = csv.writer(out, delimiter="\t", lineterminator="\n")
        writer.writerow(COLUMNS)
        for r in records:
            writer.writerow(
                [r.index, f"{r.timestamp:.6f}", _clean(r.rgb), r.status, _clean(r.note)]
            )


def read_frames_tsv(path: PathLike) -> List[FrameRecord]:
    """Read ``frames.tsv``; a malformed row raises :class:`DatasetError` naming file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise DatasetError(f"{path}: cannot read ({err})") from err
    rows = list(csv.reader(text.splitlines(), delimiter="\t"))
    if not rows or tuple(rows[0]) != COLUMNS:
        raise DatasetError(f"{path}:1: expected the header {' '.join(COLUMNS)} (tab separated)")
    records = []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(COLUMNS):
            raise DatasetError(f"{path}:{line}: expected {len(COLUMNS)} tab-separated fields")
        index, stamp, rgb, status, note = row
        if status not in STATUSES:
            raise DatasetError(
                f"{path}:{line}: status {status!r} is not one of {', '.join(STATUSES)}"
            )
        try:
            record = FrameRecord(int(index), float(stamp), rgb, status, note)
        except ValueError:
            raise DatasetError(f"{path}:{line}: frame and timestamp must be numbers") from None
        records.append(record)
    return records


def write_run(trajectory: PathLike, records: List[FrameRecord]) -> Path:
    """Write the tracked frames' TUM trajectory and ``frames.tsv`` beside it; return the latter.

    The folder is created when missing (the commands check it early with ``_output``)."""
    from dags_slam.datasets import write_trajectory

    trajectory = Path(trajectory)
    trajectory.parent.mkdir(parents=True, exist_ok=True)
    tracked = [r for r in records if r.tracked]
    stamps = np.array([r.timestamp for r in tracked], dtype=np.float64)
    poses = (np.stack([r.world_from_camera for r in tracked]) if tracked
             else np.zeros((0, 4, 4)))
    write_trajectory(trajectory, stamps, poses)
    table = frames_path(trajectory)
    write_frames_tsv(table, records)
    return table


def track_to_files(sequence, trajectory: PathLike, **track_kwargs):
    """:func:`dags_slam.tracking.track_sequence` whose results reach the disk whatever happens.

    The trajectory and ``frames.tsv`` are written when the run ends, and also when it stops at
    a bad frame, tracks nothing or is interrupted (Ctrl-C): then the error message says where
    the frames computed so far are, and the error propagates. Returns the ``TrackingRun``.
    """
    from dags_slam.errors import DagsError
    from dags_slam.tracking import (
        BadFrameError,
        NoFrameTrackedError,
        TrackingRun,
        track_sequence,
    )

    run = TrackingRun()
    try:
        track_sequence(sequence, run=run, **track_kwargs)
    except DagsError as exc:
        if not run.frames:
            raise
        table = run.write(trajectory)
        message = (f"{exc}; the {len(run.tracked)} tracked frame(s) are in {trajectory}, "
                   f"every frame's status in {table}")
        if isinstance(exc, (BadFrameError, NoFrameTrackedError)):
            raise type(exc)(message, run) from exc
        raise DagsError(message) from exc
    except KeyboardInterrupt:
        if run.frames:
            run.write(trajectory)
        raise
    run.write(trajectory)
    return run
