"""A sweep's outputs: ``results.csv`` (one :class:`CellRow` per cell), ``tables.md`` and
``plots/<metric>.png``.

``results.csv`` has the columns of :class:`CellRow` in field order; an absent value (a metric
the run did not measure, any metric of a failed cell) is an empty field, floats are written
with every digit (``repr``), so equal runs give equal files. :data:`MACHINE_COLUMNS` are the
columns that depend on the machine and the moment (timings, memory, host); every other column
is a function of the cell's inputs (deterministic mode) and equal between executors.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

#: metrics.json keys copied into rows under the same name.
METRIC_FIELDS = ("frames", "frames_tracked", "tracked_share", "keyframes", "segmentation_calls",
                 "gaussians", "static_gaussians", "parameters", "ate_rmse_cm", "ate_mean_cm",
                 "ate_max_cm", "ate_std_cm", "ate_pairs", "flip_ratio", "label_accuracy",
                 "label_balanced_accuracy", "mapping_iterations_per_keyframe", "psnr", "ssim",
                 "static_psnr", "static_ssim", "depth_l1_cm", "reconstruction_accuracy_cm",
                 "reconstruction_completeness_cm", "reconstruction_completion_ratio", "fps",
                 "peak_rss_mb")
#: metrics.json ``latency_ms`` keys, copied as ``<key>`` columns.
LATENCY_FIELDS = ("tracking_ms", "segmentation_ms", "mp_ms", "mapping_ms",
                  "keyframe_latency_ms")


@dataclass
class CellRow:
    """One cell of a sweep: its labels, how it went, and its run's metrics."""

    cell: str  #: ``sequence/variant/prior/skipK``
    sequence: str
    source: str  #: the synth preset, or the sequence folder
    seed: Optional[int]  #: synth seed (empty for a folder)
    sequence_frames: Optional[int]  #: frames asked for (synth: generated; folder: first N)
    frame_skip: int
    variant: str
    method: str  #: what the cell ran: ``dags-slam`` or a baseline (``open3d``)
    prior: str
    prior_source: str
    corruption: str
    prior_seed: int
    status: str  #: ``ok`` or ``failed``
    attempts: int
    error: str
    hash: str
    frames: Optional[int] = None
    frames_tracked: Optional[int] = None
    tracked_share: Optional[float] = None
    keyframes: Optional[int] = None
    segmentation_calls: Optional[int] = None
    gaussians: Optional[int] = None
    static_gaussians: Optional[int] = None
    parameters: Optional[int] = None
    ate_rmse_cm: Optional[float] = None
    ate_mean_cm: Optional[float] = None
    ate_max_cm: Optional[float] = None
    ate_std_cm: Optional[float] = None
    ate_pairs: Optional[int] = None
    flip_ratio: Optional[float] = None
    label_accuracy: Optional[float] = None
    label_balanced_accuracy: Optional[float] = None
    mapping_iterations_per_keyframe: Optional[float] = None
    psnr: Optional[float] = None
    ssim: Optional[float] = None
    static_psnr: Optional[float] = None
    static_ssim: Optional[float] = None
    depth_l1_cm: Optional[float] = None
    reconstruction_accuracy_cm: Optional[float] = None
    reconstruction_completeness_cm: Optional[float] = None
    reconstruction_completion_ratio: Optional[float] = None
    keyframe_errors: Optional[int] = None
    fps: Optional[float] = None
    run_wall_s: Optional[float] = None  #: the run's wall time (metrics.json wall_s)
    tracking_ms: Optional[float] = None
    segmentation_ms: Optional[float] = None
    mp_ms: Optional[float] = None
    mapping_ms: Optional[float] = None
    keyframe_latency_ms: Optional[float] = None
    peak_rss_mb: Optional[float] = None
    cell_wall_s: Optional[float] = None  #: the whole cell: child start to done.json
    host: str = ""

    def fill_metrics(self, metrics: Dict[str, Any]) -> None:
        """Copies the values of a run's metrics.json into this row."""
        for name in METRIC_FIELDS:
            if metrics.get(name) is not None:
                setattr(self, name, metrics[name])
        latency = metrics.get("latency_ms") or {}
        for name in LATENCY_FIELDS:
            if latency.get(name) is not None:
                setattr(self, name, latency[name])
        if metrics.get("wall_s") is not None:
            self.run_wall_s = metrics["wall_s"]
        self.keyframe_errors = len(metrics.get("errors") or [])


COLUMNS: Tuple[str, ...] = tuple(f.name for f in fields(CellRow))
#: Columns that depend on the machine and the moment (module docstring).
MACHINE_COLUMNS = ("fps", "run_wall_s", "tracking_ms", "segmentation_ms", "mp_ms",
                   "mapping_ms", "keyframe_latency_ms", "peak_rss_mb", "cell_wall_s", "host")


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


def write_csv(path: Path, rows: Sequence[CellRow]) -> Path:
    """``results.csv``: a header of :data:`COLUMNS`, one line per row."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for row in rows:
            writer.writerow([_text(getattr(row, c)) for c in COLUMNS])
    tmp.replace(path)
    return path


def read_csv(path: Path) -> List[Dict[str, str]]:
    """The rows of a results.csv as column -> text."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


#: The metrics of tables.md and plots/: (column, heading, format).
TABLE_METRICS = (("ate_rmse_cm", "ATE RMSE (cm)", "{:.2f}"),
                 ("frames_tracked", "frames tracked", "{:d}"),
                 ("keyframes", "keyframes", "{:d}"),
                 ("segmentation_calls", "segmentation calls", "{:d}"),
                 ("gaussians", "Gaussians", "{:d}"),
                 ("static_psnr", "static PSNR (dB)", "{:.2f}"),
                 ("flip_ratio", "flip ratio", "{:.4f}"),
                 ("fps", "FPS", "{:.1f}"),
                 ("peak_rss_mb", "peak RSS (MiB)", "{:.0f}"))


def _group(row: CellRow, parts: Tuple[bool, bool]) -> str:
    label = row.sequence
    if parts[0]:
        label += f" / {row.prior}"
    if parts[1]:
        label += f" / skip {row.frame_skip}"
    return label


def _grid(rows: Sequence[CellRow]) -> Tuple[List[str], List[str], Dict[Tuple[str, str], CellRow]]:
    """(row groups, variants, (group, variant) -> row), in the sweep's order."""
    parts = (len({r.prior for r in rows}) > 1, len({r.frame_skip for r in rows}) > 1)
    groups: List[str] = []
    variants: List[str] = []
    cells: Dict[Tuple[str, str], CellRow] = {}
    for row in rows:
        group = _group(row, parts)
        if group not in groups:
            groups.append(group)
        if row.variant not in variants:
            variants.append(row.variant)
        cells[(group, row.variant)] = row
    return groups, variants, cells


def _value(row: Optional[CellRow], column: str) -> Optional[float]:
    if row is None or row.status != "ok":
        return None
    value = getattr(row, column)
    return None if value is None else float(value)


def _format(value: Optional[float], fmt: str) -> str:
    if value is None:
        return "—"
    return fmt.format(int(round(value))) if fmt == "{:d}" else fmt.format(value)


def write_tables(path: Path, rows: Sequence[CellRow], title: str,
                 plots: Sequence[str] = ()) -> Path:
    """``tables.md``: per metric a table of row groups (sequence, and prior / frame skip when
    they vary) by variant, with the mean over groups; then the failed cells and their errors."""
    groups, variants, cells = _grid(rows)
    ok = sum(r.status == "ok" for r in rows)
    lines = [f"# Sweep {title}", "",
             f"{len(rows)} cells, {ok} finished, {len(rows) - ok} failed. One row per cell "
             "with every value in results.csv.", ""]
    for column, heading, fmt in TABLE_METRICS:
        if all(_value(r, column) is None for r in rows):
            continue
        lines += [f"## {heading}", "", "| | " + " | ".join(variants) + " |",
                  "|---|" + "---:|" * len(variants)]
        for group in groups:
            values = [_value(cells.get((group, v)), column) for v in variants]
            shown = [("failed" if cells.get((group, v)) is not None
                      and cells[(group, v)].status != "ok" else _format(x, fmt))
                     for v, x in zip(variants, values)]
            lines.append(f"| {group} | " + " | ".join(shown) + " |")
        if len(groups) > 1:
            means = []
            for v in variants:
                values = [_value(cells.get((g, v)), column) for g in groups]
                values = [x for x in values if x is not None]
                mean_fmt = "{:.1f}" if fmt == "{:d}" else fmt
                means.append(mean_fmt.format(sum(values) / len(values)) if values else "—")
            lines.append("| mean | " + " | ".join(means) + " |")
        if column in plots:
            lines += ["", f"![{heading}](plots/{column}.png)"]
        lines.append("")
    failed = [r for r in rows if r.status != "ok"]
    if failed:
        lines += ["## Failed cells", ""]
        lines += [f"- `{r.cell}` ({r.attempts} attempt(s)): {r.error}" for r in failed]
        lines.append("")
    path.write_text("\n".join(lines))
    return path


def write_plots(folder: Path, rows: Sequence[CellRow]) -> List[str]:
    """``plots/<metric>.png``: each table metric over the variants, one line per row group.
    Returns the metrics plotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups, variants, cells = _grid(rows)
    folder.mkdir(parents=True, exist_ok=True)
    done = []
    for column, heading, _fmt in TABLE_METRICS:
        if all(_value(r, column) is None for r in rows):
            continue
        fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(variants) + 2), 3.2))
        for group in groups:
            values = [_value(cells.get((group, v)), column) for v in variants]
            ax.plot(range(len(variants)), [math.nan if x is None else x for x in values],
                    marker="o", label=group)
        ax.set_xticks(range(len(variants)))
        ax.set_xticklabels(variants, rotation=20 if len(variants) > 4 else 0)
        ax.set_ylabel(heading)
        ax.set_title(f"{heading} by variant")
        ax.grid(alpha=0.3)
        if len(groups) <= 12:
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(folder / f"{column}.png", dpi=100)
        plt.close(fig)
        done.append(column)
    return done
