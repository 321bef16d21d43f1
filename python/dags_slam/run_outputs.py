"""What ``dags-slam run`` writes into ``--out`` from a :class:`~dags_slam.system.SlamRun`.

* ``trajectory.txt`` (TUM, tracked frames; keyframes at their refined poses, other frames
  re-expressed relative to their reference keyframe) and ``frames.tsv`` (every input frame's
  status, :mod:`dags_slam.frames`);
* ``map.ply``: the static map (M ≤ τ), INRIA 3DGS layout plus ``motion_prob``;
* ``metrics.json`` (keys in :data:`METRIC_KEYS`);
* ``report.md`` with ``trajectory.png``, ``ate_over_time.png`` (ground truth only) and
  ``mp_scheduler.png`` (M and the scheduler's decisions per keyframe);
* ``frames/``: renders beside the input for a few held-out frames (``dags_slam.mapping``).
"""

from __future__ import annotations

import resource
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np

#: metrics.json, documented (a key is absent when its input is: no ground truth, no
#: actor-free frames, no mapping).
METRIC_KEYS: Dict[str, str] = {
    "sequence": "the input folder",
    "frames": "input frames",
    "frames_tracked": "frames with a pose (tracked, recovered or relocalised)",
    "tracked_share": "frames_tracked / frames",
    "keyframes": "keyframes mapped",
    "mode": "concurrent or deterministic",
    "wall_s": "wall time of the run (loading, tracking, segmentation, mapping; not the "
              "evaluation)",
    "fps": "frames / wall_s",
    "latency_ms": "mean ms: tracking per frame; segmentation, MP update and mapping per "
                  "keyframe; keyframe latency from queueing to mapped",
    "segmentation_calls": "segmenter calls (the scheduler's refreshes plus the first)",
    "max_mapping_queue": "most keyframes waiting for mapping at once",
    "cut_keyframes": "keyframes whose iterations the back-log rule (deterministic: the paced "
                     "budget, system.deterministic_iterations_per_frame) cut",
    "rerendered_iterations": "mapping iterations rendered again because the tracking thread "
                             "changed the Gaussian set under them (concurrent mode)",
    "mapping_iterations_per_keyframe": "mean optimisation iterations per mapped keyframe",
    "mapping_downscale": "mapping resolution = image / this",
    "mapping_backend": "rasteriser backend mapping ran on: cpu or wgpu (mapping.backend: auto "
                       "resolved on this machine)",
    "gaussians": "Gaussians in the map at the end",
    "static_gaussians": "Gaussians written to map.ply (M <= tau)",
    "tau": "tau of the last MP update",
    "flip_ratio": "mean share of Gaussians whose static/dynamic label flipped between "
                  "consecutive MP updates",
    "peak_rss_mb": "peak resident memory of the process (MiB)",
    "ate_rmse_cm": "ATE RMSE against groundtruth.txt (SE(3) alignment, TUM protocol)",
    "ate_mean_cm": "mean ATE",
    "ate_max_cm": "max ATE",
    "ate_std_cm": "standard deviation of the per-pose translational error (the paper's Std.)",
    "ate_pairs": "poses associated with ground truth",
    "ate_error": "why the ATE keys are absent although ground truth exists (e.g. fewer than "
                 "3 tracked poses near it)",
    "psnr": "PSNR of the static map rendered at held-out frames against the input",
    "ssim": "SSIM of the same",
    "static_psnr": "PSNR against the actor-free static/ frames (generated sequences)",
    "static_ssim": "SSIM against the actor-free frames",
    "depth_l1_cm": "depth L1 against the noise-free depth (generated sequences)",
    "sensor_depth_l1_cm": "depth L1 against the sensor depth",
    "parameters": "learnable parameters at the end: every Gaussian's mean, log-scale, "
                  "rotation, opacity and SH coefficients, plus 6 per keyframe pose (the "
                  "paper's #param.; the detector excluded)",
    "label_accuracy": "Gaussians on the visible surface of each keyframe, when it was mapped, "
                      "whose label (M > tau) equals the ground-truth moving state of their "
                      "pixel (dynamic/), pooled over keyframes (generated sequences)",
    "label_balanced_accuracy": "mean of label_dynamic_recall and label_static_recall",
    "label_dynamic_recall": "of those on moving pixels, the share labelled dynamic",
    "label_static_recall": "of those on static pixels, the share labelled static",
    "label_keyframes": "keyframes scored for the label metrics",
    "errors": "keyframes whose segmentation, MP update or mapping failed (frame, message)",
}


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def learnable_parameters(gaussian_map, keyframes: int) -> int:
    """The ``parameters`` metric (:data:`METRIC_KEYS`)."""
    if not len(gaussian_map):
        return 6 * keyframes
    per_gaussian = sum(int(np.prod(np.asarray(a).shape[1:], dtype=np.int64)) if np.ndim(a) > 1
                       else 1 for a in (gaussian_map.means, gaussian_map.log_scales,
                                        gaussian_map.quats, gaussian_map.opacity_logits,
                                        gaussian_map.sh))
    return int(per_gaussian * len(gaussian_map) + 6 * keyframes)


class KeyframeLabelScorer:
    """A ``System.run`` progress callback (wrapping another) that scores the Gaussian labels
    at every mapped keyframe against the sequence's ``dynamic/`` mask and ``depth_clean/``
    (:func:`dags_slam.eval.keyframe_label_counts`), with the frame's tracked pose and the tau
    of that keyframe's MP update. Inactive (``active`` False) when the sequence has no moving
    masks or noise-free depth. Its own time is ``seconds`` (a copy of the map, two image reads
    and a projection per keyframe; inside the run's wall time)."""

    def __init__(self, system, sequence, inner=None) -> None:
        from dags_slam.eval.labels import LabelCounts

        self.system = system
        self.sequence = sequence
        self.inner = inner
        self.counts = LabelCounts()
        self.seconds = 0.0
        self._poses: Dict[int, np.ndarray] = {}
        first = sequence[0] if len(sequence) else None
        self.active = (first is not None and first.dynamic_mask is not None
                       and first.depth_clean is not None)

    def __call__(self, index: int, events) -> None:
        if self.inner is not None:
            self.inner(index, events)
        if not self.active:
            return
        import time

        from dags_slam.eval.labels import keyframe_label_counts

        start = time.perf_counter()
        for e in events:
            if e["event"] == "tracked" and e.get("camera_from_world") is not None:
                self._poses[int(e["index"])] = np.asarray(e["camera_from_world"], np.float64)
            elif e["event"] == "mapped" and isinstance(e.get("mp"), dict):
                frame_index = int(e["index"])
                pose = self._poses.get(frame_index)
                frame = self.sequence[frame_index] if pose is not None else None
                moving = None if frame is None else frame.dynamic_mask
                depth = None if frame is None else frame.depth_clean
                if moving is None or depth is None:
                    continue
                gm = self.system.gaussian_map()
                k = self.sequence.intrinsics
                self.counts.add(keyframe_label_counts(
                    gm.means, gm.motion_prob, float(e["mp"]["tau"]), pose, k.fx, k.fy,
                    k.cx, k.cy, moving, depth))
        # A keyframe's mapped event trails its tracked event by the mapping lag (a few
        # keyframes); older poses are dropped so a long run does not grow.
        if len(self._poses) > 512:
            for key in sorted(self._poses)[:-256]:
                del self._poses[key]
        self.seconds += time.perf_counter() - start

    def metrics(self) -> Dict[str, Any]:
        """The ``label_*`` metrics (empty when nothing was scored)."""
        c = self.counts
        if not self.active or c.dynamic_total + c.static_total == 0:
            return {}
        out: Dict[str, Any] = {"label_accuracy": c.accuracy,
                               "label_balanced_accuracy": c.balanced_accuracy,
                               "label_dynamic_recall": c.dynamic_recall,
                               "label_static_recall": c.static_recall,
                               "label_keyframes": c.keyframes}
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in out.items()}


def run_metrics(run, sequence, mode: str, mapping_downscale: Optional[int]) -> Dict[str, Any]:
    """The metrics that need no rendering (module header)."""
    flips = [k["mp"]["flip_ratio"] for k in run.keyframes
             if "mp" in k and k["mp"].get("flip_ratio") is not None]
    gm = run.tracker.gaussian_map()
    static = int(np.count_nonzero(~np.asarray(gm.dynamic))) if len(gm) else 0
    m: Dict[str, Any] = {
        "sequence": str(sequence.path),
        "frames": len(run.frames),
        "frames_tracked": len(run.tracked_frames),
        "tracked_share": len(run.tracked_frames) / len(run.frames) if run.frames else 0.0,
        "keyframes": len(run.keyframes),
        "mode": mode,
        "wall_s": run.wall_s,
        "fps": run.fps,
        "latency_ms": run.latency_ms(),
        "segmentation_calls": int(run.stats.get("segmentation_calls", 0)),
        "max_mapping_queue": int(run.stats.get("max_mapping_queue", 0)),
        "cut_keyframes": int(run.stats.get("cut_keyframes", 0)),
        "rerendered_iterations": int(run.stats.get("rerendered_iterations", 0)),
        "mapping_iterations_per_keyframe": run.mapping_iterations(),
        "gaussians": len(gm),
        "parameters": learnable_parameters(gm, len(run.keyframes)),
        "static_gaussians": static,
        "tau": float(run.tracker.tau),
        "peak_rss_mb": peak_rss_mb(),
        "errors": [list(e) for e in run.errors],
    }
    if mapping_downscale is not None:
        m["mapping_downscale"] = int(mapping_downscale)
    if run.tracker.mapping_backend is not None:
        m["mapping_backend"] = str(run.tracker.mapping_backend)
    if flips:
        m["flip_ratio"] = float(np.mean(flips))
    gt = sequence.groundtruth
    if gt is not None and run.tracked_frames:
        from dags_slam.errors import DatasetError
        from dags_slam.eval import ate

        try:
            result = ate(gt[0], gt[1], run.timestamps, run.world_from_camera)
        except DatasetError as exc:
            # Too few tracked frames near ground truth: the run's outputs still stand.
            m["ate_error"] = str(exc)
            return m
        m.update(ate_rmse_cm=100 * result.rmse, ate_mean_cm=100 * result.mean,
                 ate_max_cm=100 * result.max, ate_std_cm=100 * result.std,
                 ate_pairs=result.pairs)
        m["_ate_result"] = result
    return m


def map_metrics(run, sequence, out: Path, hold_out_every: int = 10,
                reference_from_world: Optional[np.ndarray] = None) -> Dict[str, Any]:
    """Static-map metrics on held-out frames at their estimated poses (the map lives in the
    estimated world), renders into ``out/frames``; the reconstruction is compared with
    ``static_cloud.ply`` after ``reference_from_world`` (the ATE alignment)."""
    from dags_slam.mapping import MapRun, evaluate_map

    poses = {f.index: np.linalg.inv(f.world_from_camera) for f in run.tracked_frames}
    mapped = MapRun(tracker=run.tracker, keyframe_frames=run.keyframe_frames,
                    tracked_frames=sorted(poses), frames=len(run.frames))
    metrics = evaluate_map(mapped, sequence, poses, hold_out_every=hold_out_every,
                           renders_dir=out / "frames", reference_from_world=reference_from_world)
    metrics["rendered"] = "static map (M <= tau), at each held-out frame's estimated pose"
    return metrics


def plot_mp_scheduler(path: Path, run) -> None:
    """Per keyframe: share of visible Gaussians labelled dynamic, Ū, the scheduler's score
    with its segment decisions."""
    from dags_slam.eval.report import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5), dpi=100)
    kf = [k for k in run.keyframes if "mp" in k]
    if kf:
        x = np.arange(len(kf))
        dyn = [k["mp"]["visible_dynamic"] / max(k["mp"]["visible"], 1) for k in kf]
        ax.plot(x, dyn, color="tab:red", label="dynamic share of visible Gaussians")
        ax.plot(x, [k["mp"]["median_uncertainty"] for k in kf], color="tab:blue",
                label="Ū (median uncertainty)")
    if run.decisions:
        d = run.decisions
        ax.plot([e["keyframe"] for e in d], [e["score"] for e in d], color="tab:gray",
                linewidth=0.8, label="scheduler score S")
        seg = [e for e in d if e["segment"]]
        ax.scatter([e["keyframe"] for e in seg], [e["score"] for e in seg], color="black",
                   marker="v", s=18, label="segmented", zorder=3)
    ax.set_xlabel("keyframe")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_report(out: Path, metrics: Dict[str, Any], run, command: str) -> Path:
    """``report.md`` with the plots beside it."""
    from dags_slam.eval.report import plot_error_over_time, plot_trajectory_top_view

    lines = ["# dags-slam run", "", f"`{command}`", "", "| metric | value |", "|---|---|"]
    for key in METRIC_KEYS:
        if key in metrics and key not in ("errors", "latency_ms", "sequence"):
            v = metrics[key]
            lines.append(f"| {key} | {v:.4g} |" if isinstance(v, float) else f"| {key} | {v} |")
    for k, v in metrics.get("latency_ms", {}).items():
        lines.append(f"| latency: {k} | {v:.1f} |")
    lines.append("")
    result = metrics.get("_ate_result")
    if result is not None:
        plot_trajectory_top_view(out / "trajectory.png", result, plane="xz")
        plot_error_over_time(out / "ate_over_time.png", result.stamps, result.errors)
        lines += ["![trajectory](trajectory.png)", "", "![ATE over time](ate_over_time.png)", ""]
    plot_mp_scheduler(out / "mp_scheduler.png", run)
    lines += ["![M and scheduler](mp_scheduler.png)", ""]
    renders = sorted((out / "frames").glob("*.png")) if (out / "frames").is_dir() else []
    if renders:
        lines += ["Renders of the static map beside the input (input | render | actor-free "
                  "reference when the sequence has one):", ""]
        lines += [f"![{p.stem}](frames/{p.name})" for p in renders]
    if metrics.get("errors"):
        lines += ["", "## Errors", ""] + [f"- frame {f}: {m}" for f, m in metrics["errors"]]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
