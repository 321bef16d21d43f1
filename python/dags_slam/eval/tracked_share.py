"""Share of the input frames an evaluated trajectory tracked: printed beside every ATE.

An ATE over the tracked frames alone says nothing about the frames a tracker lost, so every ATE
the project prints states the tracked share. :func:`tracked_share` reads it from ``frames.tsv``
beside the estimate (:func:`dags_slam.frames.frames_path`, written by ``dags-slam track``) when
that file is present and matches the estimate (its tracked rows are the estimate's timestamps);
otherwise it reports what can be measured without it: how much of the ground truth's time span
(the sequence span) the associated pairs cover, and the largest gap between consecutive pairs
(a lost stretch shows as a gap). Counting poses instead would mislead: ground truth is often
sampled faster than the camera (TUM: 100-300 Hz against 30 Hz).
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

    source: str  # "frames.tsv" or "ground truth span"
    tracked: int = 0  # frames.tsv: tracked frames; otherwise the associated pairs
    total: int = 0  # frames.tsv: input frames
    lost: Optional[int] = None
    skipped: Optional[int] = None
    path: Optional[str] = None
    covered_s: float = 0.0  # without frames.tsv: first to last pair
    span_s: float = 0.0  # without frames.tsv: first to last ground-truth pose
    largest_gap_s: float = 0.0
    note: str = ""

    @property
    def share(self) -> float:
        """Tracked frames / input frames, or covered time / ground-truth span."""
        if self.source == "frames.tsv":
            return self.tracked / self.total if self.total else 0.0
        return self.covered_s / self.span_s if self.span_s > 0 else 0.0

    def describe(self) -> str:
        if self.source == "frames.tsv":
            return (f"tracked {self.tracked} of {self.total} frames ({100 * self.share:.1f} %; "
                    f"{self.lost} lost, {self.skipped} skipped; {self.path})")
        return (f"tracked share unknown ({self.note}); the {self.tracked} pairs span "
                f"{self.covered_s:.2f} s of the ground truth's {self.span_s:.2f} s "
                f"({100 * self.share:.1f} %), largest gap {self.largest_gap_s:.3f} s")

    def summary(self) -> Dict[str, object]:
        return {**asdict(self), "share": self.share}


def tracked_share(
    est_path: Optional[PathLike],
    est_stamps: np.ndarray,
    gt_stamps: np.ndarray,
    pair_stamps: np.ndarray,
) -> TrackedShare:
    """The tracked share of the estimate (see the module docstring); ``pair_stamps`` are the
    ground-truth stamps of the associated pairs (``AteResult.stamps``)."""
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
                        "frames.tsv", tracked=len(tracked), total=len(records),
                        lost=counts["lost"], skipped=counts["skipped"], path=str(table),
                    )
                note = (f"{table} does not match the estimate: {len(tracked)} tracked rows, "
                        f"{len(stamps)} poses")
    gt = np.sort(np.asarray(gt_stamps, np.float64))
    pairs = np.sort(np.asarray(pair_stamps, np.float64))
    return TrackedShare(
        "ground truth span",
        tracked=int(pairs.size),
        covered_s=float(pairs[-1] - pairs[0]) if pairs.size else 0.0,
        span_s=float(gt[-1] - gt[0]) if gt.size else 0.0,
        largest_gap_s=float(np.diff(pairs).max()) if pairs.size > 1 else 0.0,
        note=note,
    )
