"""Share of the input frames an evaluated trajectory tracked: printed beside every ATE.

An ATE over the tracked frames alone says nothing about the frames a tracker lost, so every ATE
the project prints states the tracked share. :func:`tracked_share` reads it from ``frames.tsv``
beside the estimate (:func:`dags_slam.frames.frames_path`, written by ``dags-slam track``) when
that file is present and matches the estimate (its tracked rows are the estimate's timestamps);
otherwise it reports what can be measured without it: the associated pairs out of the
ground-truth poses (the sequence span), labelled as such because ground truth may be sampled
faster than the camera (TUM: 100 Hz against 30 Hz).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Dict, Optional, Union

import numpy as np

from dags_slam.errors import DatasetError
from dags_slam.frames import frames_path, read_frames_tsv, status_counts

PathLike = Union[str, Path]


@dataclass
class TrackedShare:
    """``tracked`` of ``total`` frames; ``source`` says what they count."""

    tracked: int
    total: int
    source: str  # "frames.tsv" or "ground truth"
    lost: Optional[int] = None
    skipped: Optional[int] = None
    path: Optional[str] = None
    note: str = ""

    @property
    def share(self) -> float:
        return self.tracked / self.total if self.total else 0.0

    def describe(self) -> str:
        if self.source == "frames.tsv":
            return (f"tracked {self.tracked} of {self.total} frames ({100 * self.share:.1f} %; "
                    f"{self.lost} lost, {self.skipped} skipped; {self.path})")
        return (f"tracked share unknown ({self.note}); the pairs cover {self.tracked} of the "
                f"{self.total} ground-truth poses ({100 * self.share:.1f} %)")

    def summary(self) -> Dict[str, object]:
        return {**asdict(self), "share": self.share}


def tracked_share(
    est_path: Optional[PathLike], est_stamps: np.ndarray, gt_stamps: np.ndarray, pairs: int
) -> TrackedShare:
    """The tracked share of the estimate (see the module docstring)."""
    note = "no estimate file" if est_path is None else "no frames.tsv beside the estimate"
    if est_path is not None:
        table = frames_path(est_path)
        if table.is_file():
            try:
                records = read_frames_tsv(table)
            except DatasetError as err:
                note = f"unreadable frames.tsv: {err}"
            else:
                tracked = np.sort([round(r.timestamp, 6) for r in records if r.tracked])
                stamps = np.sort(np.round(np.asarray(est_stamps, np.float64), 6))
                if tracked.shape == stamps.shape and np.allclose(tracked, stamps, atol=2e-6):
                    counts = status_counts(records)
                    return TrackedShare(
                        tracked=len(tracked), total=len(records), source="frames.tsv",
                        lost=counts["lost"], skipped=counts["skipped"], path=str(table),
                    )
                note = (f"{table} does not match the estimate: {len(tracked)} tracked rows, "
                        f"{len(stamps)} poses")
    return TrackedShare(tracked=int(pairs), total=int(np.asarray(gt_stamps).size),
                        source="ground truth", note=note)
