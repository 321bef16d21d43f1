"""Printed tables, JSON files and PNG plots of evaluation results (matplotlib, Agg backend)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Dict, Mapping, Union

import numpy as np

from dags_slam.eval.trajectory_metrics import AteResult, RpeResult

PathLike = Union[str, Path]

_STATS = ("rmse", "mean", "median", "std", "min", "max")


def format_ate_table(result: AteResult, title: str = "ATE", tracked: str = "") -> str:
    """A fixed-width table of the ATE statistics in metres (6 decimals) and centimetres;
    ``tracked`` (the share of frames tracked, see :mod:`dags_slam.eval.tracked_share`) is
    printed under the title."""
    mode = "Sim(3)" if result.sim3 else "SE(3)"
    lines = [
        f"{title} ({mode} alignment, {result.pairs} pairs, max time difference "
        f"{result.max_difference:g} s" + (f", scale {result.scale:.6f}" if result.sim3 else "")
        + ")",
    ]
    if tracked:
        lines.append(tracked)
    lines.append(f"{'statistic':<10} {'m':>12} {'cm':>10}")
    for name in _STATS:
        value = getattr(result, name)
        lines.append(f"{name:<10} {value:>12.6f} {value * 100:>10.4f}")
    return "\n".join(lines)


def format_rpe_table(result: RpeResult) -> str:
    """RPE translational (m) and rotational (deg) statistics."""
    lines = [
        f"RPE (delta {result.delta:g} {result.delta_unit}, {result.pairs} pairs)",
        f"{'statistic':<10} {'trans m':>12} {'rot deg':>10}",
    ]
    for name in _STATS:
        lines.append(
            f"{name:<10} {result.translation[name]:>12.6f} {result.rotation_deg[name]:>10.4f}"
        )
    return "\n".join(lines)


def _jsonable(value: object) -> object:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None  # JSON has no NaN/inf
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_json(path: PathLike, data: Dict[str, object]) -> None:
    """Write ``data`` as indented JSON (numpy values converted, NaN/inf as null)."""
    Path(path).write_text(json.dumps(_jsonable(data), indent=2) + "\n", encoding="utf-8")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_trajectory_top_view(path: PathLike, result: AteResult, plane: str = "xy") -> None:
    """Ground truth vs the aligned estimate projected on ``plane`` (two of x, y, z)."""
    axes = {"x": 0, "y": 1, "z": 2}
    if len(plane) != 2 or any(c not in axes for c in plane) or plane[0] == plane[1]:
        raise ValueError(f"plane must name two axes such as 'xy', got {plane!r}")
    i, j = axes[plane[0]], axes[plane[1]]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 6), dpi=100)
    gt = result.gt_positions
    est = result.est_positions_aligned
    ax.plot(gt[:, i], gt[:, j], color="black", linewidth=1.5, label="ground truth")
    ax.plot(est[:, i], est[:, j], color="tab:blue", linewidth=1.0, label="estimate (aligned)")
    step = max(1, gt.shape[0] // 100)
    for a, b in zip(gt[::step], est[::step]):
        ax.plot([a[i], b[i]], [a[j], b[j]], color="tab:red", linewidth=0.5)
    ax.set_xlabel(f"{plane[0]} [m]")
    ax.set_ylabel(f"{plane[1]} [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"ATE RMSE {result.rmse * 100:.2f} cm ({result.pairs} pairs)")
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_error_over_time(
    path: PathLike, stamps: np.ndarray, errors: np.ndarray, ylabel: str = "ATE [cm]",
    scale: float = 100.0,
) -> None:
    """Per-pose error against time since the first pose."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5), dpi=100)
    t = np.asarray(stamps, dtype=np.float64)
    e = np.asarray(errors, dtype=np.float64) * scale
    ax.plot(t - t[0], e, color="tab:blue", linewidth=1.0)
    rmse = float(np.sqrt(np.mean(e**2)))
    ax.axhline(rmse, color="tab:red", linestyle="--", linewidth=1.0, label=f"RMSE {rmse:.3f}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
