"""The paper's tables laid out from sweep results (``benches/paper/*.yaml``, run by
``benches/paper_tables.py``).

Each paper sweep writes its own ``results.csv`` (:mod:`dags_slam.sweep.results`); this module
reads them and writes one markdown document with the paper's tables in the paper's shape
(rows and columns as in its Tables: TUM / BONN ATE, tracking and mapping ablations, temporal MP,
MP fusion, scheduler trade-off and latency breakdown, efficiency, robustness to corrupted
priors, fast motion and occlusion, reconstruction), each beside the paper's own numbers where
the paper gives them (RTX 3090, real TUM / BONN sequences; ours: generated look-alikes on this
machine's CPU, so the comparison is of trends, not of values).

Aggregation: a table cell is the mean over the seeds of a (preset, variant, prior, frame skip)
group; ATE RMSE and the paper's Std. (the standard deviation of the per-pose error, metrics
``ate_std_cm``) in cm; failed or missing cells show ``—`` and the count of seeds behind each
value is in :class:`Results.mean`'s second return value (a footnote marks groups with fewer
seeds than the others). Per-frame latencies amortise per-keyframe stages over frames (mapping,
MP: ms per keyframe x keyframes / frames; YOLO: ms per call x calls / frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from dags_slam.sweep.results import read_csv

#: TUM-like and BONN-like generator presets, in the paper's column order.
TUM_PRESETS = ("walking_xyz", "walking_static", "walking_rpy", "walking_halfsphere")
BONN_PRESETS = ("crowd", "person_tracking", "balloon", "moving_box")
BONN_SUBSET = ("crowd", "person_tracking", "moving_box")
TUM_SUBSET = ("walking_xyz", "walking_halfsphere")

#: The paper's numbers quoted beside ours (SPEC "Paper headline figures" and the paper's
#: Tables; ATE in cm).
PAPER_TUM_ATE_CM = {"walking_xyz": 1.28, "walking_static": 0.69, "walking_rpy": 3.18,
                    "walking_halfsphere": 2.29}
PAPER_TUM_ATE_AVG_CM = 1.84
PAPER_BONN_ATE_AVG_CM = 2.85
PAPER_ABLATION_ATE_CM = {"TUM": {"wo_mp": 35.21, "wo_epi_verify": 3.22, "wo_backend": 2.30,
                                 "ours": 2.02},
                         "BONN": {"wo_mp": 52.17, "wo_epi_verify": 4.51, "wo_backend": 3.15,
                                  "ours": 2.12}}
PAPER_MAPPING_PSNR_AVG = {"wo_mp": 16.43, "wo_epi_verify": 17.30, "wo_backend": 18.50,
                          "ours": 22.67}
PAPER_TEMPORAL = {"instant": (2.86, 21.92, 7.8), "fixed": (2.35, 22.34, 5.4),
                  "adaptive": (2.12, 22.67, 3.6)}
PAPER_FUSION = {"ins_only": (3.97, 21.35, 8.3), "geo_only": (3.38, 20.72, 7.1),
                "fusion": (2.89, 22.41, 4.6)}
PAPER_SCHEDULER = {"always": (420, 25.6), "fixed_10": (180, 36.2), "on_demand": (140, 40.5)}
PAPER_LATENCY_MS = {"always": (7.6, 13.4, 1.2, 16.8, 39.0), "fixed_10": (7.6, 13.4, 1.2, 5.4, 27.6),
                    "on_demand": (7.6, 13.4, 1.2, 2.5, 24.7)}

VARIANT_TITLES = {"ours": "Ours", "wo_mp": "w/o MP", "wo_epi_verify": "w/o epi-verify",
                  "wo_backend": "w/o backend", "open3d_masked": "Open3D + masks",
                  "open3d": "Open3D", "instant": "Instant MP", "fixed": "Temporal MP (fixed)",
                  "adaptive": "Temporal MP (adaptive)", "ins_only": "MP_ins only (K=0)",
                  "geo_only": "MP_geo only (K=1)", "fusion": "Fusion", "always": "Always",
                  "fixed_10": "Fixed (N=10)", "on_demand": "On-Demand (run profile)",
                  "on_demand_paper": "On-Demand (paper's rule)",
                  "hard_mask": "hard-mask comparator"}


def _number(text: Optional[str]) -> Optional[float]:
    if text is None or text == "":
        return None
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


@dataclass
class Results:
    """The rows of one paper sweep's ``results.csv`` (finished cells only)."""

    name: str
    rows: List[Dict[str, str]] = field(default_factory=list)
    failed: int = 0

    @classmethod
    def read(cls, name: str, folder: Path) -> Results:
        path = Path(folder) / "results.csv"
        if not path.is_file():
            return cls(name)
        rows = read_csv(path)
        ok = [r for r in rows if r.get("status") == "ok"]
        return cls(name, ok, len(rows) - len(ok))

    def select(self, preset: Optional[str] = None, variant: Optional[str] = None,
               prior: Optional[str] = None, skip: Optional[int] = None) -> List[Dict[str, str]]:
        out = []
        for r in self.rows:
            if preset is not None and r.get("source") != preset:
                continue
            if variant is not None and r.get("variant") != variant:
                continue
            if prior is not None and r.get("prior") != prior:
                continue
            if skip is not None and r.get("frame_skip") != str(skip):
                continue
            out.append(r)
        return out

    def mean(self, column: str, **where) -> Tuple[Optional[float], int]:
        """(mean over the selected rows, how many had a value)."""
        values = [_number(r.get(column)) for r in self.select(**where)]
        values = [v for v in values if v is not None]
        return (sum(values) / len(values) if values else None), len(values)

    def derived_mean(self, value: Callable[[Dict[str, str]], Optional[float]],
                     **where) -> Optional[float]:
        values = [value(r) for r in self.select(**where)]
        values = [v for v in values if v is not None]
        return sum(values) / len(values) if values else None

    def variants(self) -> List[str]:
        seen: List[str] = []
        for r in self.rows:
            if r["variant"] not in seen:
                seen.append(r["variant"])
        return seen


def _fmt(value: Optional[float], digits: int = 2) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _avg(values: Sequence[Optional[float]]) -> Optional[float]:
    present = [v for v in values if v is not None]
    return sum(present) / len(present) if len(present) == len(values) and present else None


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> List[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines + [""]


def _title(variant: str) -> str:
    return VARIANT_TITLES.get(variant, variant)


def _ate_table(res: Results, presets: Sequence[str], variants: Sequence[str],
               paper: Optional[Dict[str, float]], paper_avg: Optional[float],
               extra: Optional[Results] = None) -> List[str]:
    header = ["sequence"]
    for v in variants:
        header += [f"{_title(v)} ATE", f"{_title(v)} Std."]
    if extra is not None:
        header += ["Open3D ATE", "Open3D Std."]
    header.append("paper (Ours) ATE")
    rows, cols = [], {}
    for preset in presets:
        row = [preset]
        for v in variants:
            for metric in ("ate_rmse_cm", "ate_std_cm"):
                value, _ = res.mean(metric, preset=preset, variant=v)
                cols.setdefault((v, metric), []).append(value)
                row.append(_fmt(value))
        if extra is not None:
            for metric in ("ate_rmse_cm", "ate_std_cm"):
                value, _ = extra.mean(metric, preset=preset)
                cols.setdefault(("open3d", metric), []).append(value)
                row.append(_fmt(value))
        row.append(_fmt(paper.get(preset)) if paper else "—")
        rows.append(row)
    avg = ["average"]
    for v in variants:
        avg += [_fmt(_avg(cols[(v, "ate_rmse_cm")])), _fmt(_avg(cols[(v, "ate_std_cm")]))]
    if extra is not None:
        avg += [_fmt(_avg(cols[("open3d", "ate_rmse_cm")])),
                _fmt(_avg(cols[("open3d", "ate_std_cm")]))]
    avg.append(_fmt(paper_avg))
    rows.append(avg)
    return _table(header, rows)


def _seeds(res: Results) -> str:
    seeds = sorted({r.get("seed", "") for r in res.rows if r.get("seed", "") != ""}, key=int)
    frames = sorted({r.get("sequence_frames", "") for r in res.rows})
    return f"seeds {', '.join(seeds) or '—'}; {', '.join(frames)} frames"


def _section(title: str, res: Results, what: str) -> List[str]:
    note = f"{len(res.rows)} finished cells ({_seeds(res)})"
    if res.failed:
        note += f", **{res.failed} failed** (see its tables.md)"
    return [f"## {title}", "", f"{what} Sweep `{res.name}`: {note}.", ""]


def _ablation_tables(res: Results) -> List[str]:
    variants = [v for v in ("wo_mp", "wo_epi_verify", "wo_backend", "ours")
                if v in res.variants()]
    lines = ["ATE / Std. (cm), mean over seeds and the subset's presets; paper in brackets.",
             ""]
    rows = []
    for label, subset in (("TUM-like", TUM_SUBSET), ("BONN-like", BONN_SUBSET)):
        paper = PAPER_ABLATION_ATE_CM["TUM" if label.startswith("TUM") else "BONN"]
        for metric, name in (("ate_rmse_cm", "ATE"), ("ate_std_cm", "Std.")):
            row = [label if metric == "ate_rmse_cm" else "", name]
            for v in variants:
                value = _avg([res.mean(metric, preset=p, variant=v)[0] for p in subset])
                shown = _fmt(value)
                if metric == "ate_rmse_cm" and v in paper:
                    shown += f" [{paper[v]:.2f}]"
                row.append(shown)
            rows.append(row)
    lines += _table(["subset", "metric"] + [_title(v) for v in variants], rows)
    lines += ["Mapping: static PSNR (dB) / SSIM against the actor-free frames, BONN-like subset;"
              " paper's average PSNR in brackets.", ""]
    rows = []
    for v in variants:
        for metric, name in (("static_psnr", "PSNR"), ("static_ssim", "SSIM")):
            values = [res.mean(metric, preset=p, variant=v)[0] for p in BONN_SUBSET]
            digits = 2 if metric == "static_psnr" else 3
            avg = _fmt(_avg(values), digits)
            if metric == "static_psnr" and v in PAPER_MAPPING_PSNR_AVG:
                avg += f" [{PAPER_MAPPING_PSNR_AVG[v]:.2f}]"
            rows.append([_title(v) if metric == "static_psnr" else "", name]
                        + [_fmt(x, digits) for x in values] + [avg])
    lines += _table(["setting", "metric", *BONN_SUBSET, "avg."], rows)
    return lines


def _mp_table(res: Results, variants: Sequence[str],
              paper: Dict[str, Tuple[float, float, float]]) -> List[str]:
    rows = []
    for v in variants:
        if v not in res.variants():
            continue

        def sub(metric: str, variant: str = v) -> Optional[float]:
            return _avg([res.mean(metric, preset=p, variant=variant)[0] for p in BONN_SUBSET])

        flip = sub("flip_ratio")
        acc = sub("label_balanced_accuracy")
        p = paper.get(v)
        rows.append([_title(v), _fmt(sub("ate_rmse_cm")), _fmt(sub("ate_std_cm")),
                     _fmt(sub("static_psnr")),
                     _fmt(None if flip is None else 100 * flip),
                     _fmt(None if acc is None else 100 * acc, 1),
                     "—" if p is None else f"{p[0]:.2f} / {p[1]:.2f} / {p[2]:.1f}"])
    return _table(["variant", "ATE (cm)", "Std. (cm)", "static PSNR (dB)", "flip ratio (%)",
                   "label bal. acc. (%)", "paper ATE / PSNR / flip"], rows)


def _per_frame(r: Dict[str, str], ms: str, count: str) -> Optional[float]:
    value, n, frames = _number(r.get(ms)), _number(r.get(count)), _number(r.get("frames"))
    if value is None or n is None or not frames:
        return None
    return value * n / frames


def _scheduler_tables(res: Results) -> List[str]:
    variants = [v for v in ("always", "fixed_10", "on_demand", "on_demand_paper")
                if v in res.variants()]
    rows = []
    for v in variants:
        calls = sum(int(_number(r.get("segmentation_calls")) or 0)
                    for r in res.select(variant=v))
        p = PAPER_SCHEDULER.get(v)
        rows.append([_title(v), _fmt(res.mean("ate_rmse_cm", variant=v)[0]),
                     _fmt(res.mean("ate_std_cm", variant=v)[0]),
                     _fmt(res.mean("static_psnr", variant=v)[0]),
                     _fmt(res.mean("static_ssim", variant=v)[0], 3), str(calls),
                     _fmt(res.mean("fps", variant=v)[0], 1),
                     "—" if p is None else f"{p[0]} / {p[1]:.1f}"])
    lines = _table(["scheduler", "ATE (cm)", "Std. (cm)", "static PSNR (dB)", "SSIM",
                    "calls (sum)", "FPS (deterministic)", "paper calls / FPS"], rows)
    lines += ["Latency per frame (ms; per-keyframe stages amortised over frames, module "
              "docstring); paper in brackets.", ""]
    rows = []
    for v in variants:
        track = res.mean("tracking_ms", variant=v)[0]
        mapping = res.derived_mean(lambda r: _per_frame(r, "mapping_ms", "keyframes"), variant=v)
        mp = res.derived_mean(lambda r: _per_frame(r, "mp_ms", "keyframes"), variant=v)
        yolo = res.derived_mean(lambda r: _per_frame(r, "segmentation_ms",
                                                     "segmentation_calls"), variant=v)
        parts = [track, mapping, mp, yolo]
        total = sum(parts) if all(x is not None for x in parts) else None
        share = None if total in (None, 0) or yolo is None else 100 * yolo / total
        p = PAPER_LATENCY_MS.get(v)
        rows.append([_title(v), _fmt(track, 1), _fmt(mapping, 1), _fmt(mp, 1), _fmt(yolo, 1),
                     _fmt(share, 1), _fmt(total, 1),
                     "—" if p is None else " / ".join(f"{x:.1f}" for x in p)])
    lines += _table(["strategy", "track", "map", "MP", "YOLO", "YOLO (%)", "total",
                     "paper track / map / MP / YOLO / total"], rows)
    return lines


def _efficiency_table(results: Dict[str, Results]) -> List[str]:
    rows = []
    for name, res in results.items():
        for v in res.variants():
            if v.startswith("open3d"):
                continue
            gauss = res.mean("gaussians", variant=v)[0]
            params = res.mean("parameters", variant=v)[0]
            rows.append([f"{name} / {_title(v)}", _fmt(res.mean("tracking_ms", variant=v)[0], 1),
                         _fmt(res.mean("mapping_ms", variant=v)[0], 1),
                         _fmt(res.mean("segmentation_ms", variant=v)[0], 1),
                         "—" if gauss is None else f"{gauss:.0f}",
                         "—" if params is None else f"{params / 1e6:.2f}",
                         _fmt(res.mean("peak_rss_mb", variant=v)[0], 0),
                         _fmt(res.mean("fps", variant=v)[0], 1)])
    return _table(["sweep / variant", "track (ms/frame)", "mapping (ms/keyframe)",
                   "YOLO (ms/call)", "Gaussians", "#param. (M)", "peak RSS (MiB)",
                   "FPS (deterministic)"], rows)


def _robustness_table(res: Results) -> List[str]:
    variants = [v for v in ("ours", "hard_mask", "wo_mp") if v in res.variants()]
    priors: List[str] = []
    for r in res.rows:
        if r["prior"] not in priors:
            priors.append(r["prior"])
    presets: List[str] = []
    for r in res.rows:
        if r["source"] not in presets:
            presets.append(r["source"])
    rows = []
    for preset in presets:
        for prior in priors:
            row = [preset, prior]
            for v in variants:
                ate = res.mean("ate_rmse_cm", preset=preset, variant=v, prior=prior)[0]
                psnr = res.mean("static_psnr", preset=preset, variant=v, prior=prior)[0]
                row.append(f"{_fmt(ate)} / {_fmt(psnr)}")
            rows.append(row)
    return _table(["sequence", "prior"] + [f"{_title(v)} ATE (cm) / static PSNR (dB)"
                                           for v in variants], rows)


def _motion_table(res: Results) -> List[str]:
    presets: List[str] = []
    for r in res.rows:
        if r["source"] not in presets:
            presets.append(r["source"])
    skips = sorted({int(r["frame_skip"]) for r in res.rows})
    rows = []
    for preset in presets:
        row = [preset]
        for k in skips:
            ate = res.mean("ate_rmse_cm", preset=preset, skip=k)[0]
            share = res.mean("tracked_share", preset=preset, skip=k)[0]
            row.append("—" if ate is None and share is None else
                       f"{_fmt(ate)} / {_fmt(None if share is None else 100 * share, 0)} %")
        rows.append(row)
    return _table(["sequence"] + [f"skip {k}: ATE (cm) / tracked" for k in skips], rows)


def _reconstruction_table(res: Results) -> List[str]:
    rows = []
    for preset in BONN_PRESETS + TUM_PRESETS:
        acc = res.mean("reconstruction_accuracy_cm", preset=preset, variant="ours")[0]
        comp = res.mean("reconstruction_completeness_cm", preset=preset, variant="ours")[0]
        ratio = res.mean("reconstruction_completion_ratio", preset=preset, variant="ours")[0]
        if acc is None and comp is None:
            continue
        rows.append([preset, _fmt(acc), _fmt(comp), _fmt(ratio, 1)])
    return _table(["sequence", "Acc. (cm)", "Comp. (cm)", "Comp. ratio (%, < 5 cm)"], rows)


def _mp_tables(res: Results) -> List[str]:
    return (_mp_table(res, ("instant", "fixed", "adaptive"), PAPER_TEMPORAL)
            + ["## Ablation II: MP fusion", ""]
            + _mp_table(res, ("ins_only", "geo_only", "fusion"), PAPER_FUSION))


#: (sweep, heading, what it ran, table builder), in the paper's order after the ATE tables.
_SECTIONS: Tuple[Tuple[str, str, str, Callable[[Results], List[str]]], ...] = (
    ("ablation", "Tracking and mapping ablations", "Ground-truth instance masks as the prior.",
     _ablation_tables),
    ("mp", "Ablation I: temporal MP",
     "BONN-like subset; label accuracy = balanced accuracy of the visible Gaussians' labels "
     "against `dynamic/` at each keyframe.", _mp_tables),
    ("scheduler", "Ablation III: semantic scheduling",
     "YOLOv8n-seg (int8, 320) on `people_photo`; FPS of deterministic (serialised) runs, one "
     "CPU each.", _scheduler_tables),
    ("robustness", "Robustness to corrupted priors",
     "SPEC's Mild / Severe corruption of the ground-truth masks.", _robustness_table),
    ("motion", "Fast motion (frame skipping) and occlusion",
     "`person_tracking` is the occlusion-heavy preset.", _motion_table),
)


def layout(folders: Dict[str, Path], title: str = "The paper's tables") -> str:
    """The markdown document for the sweeps in ``folders`` (name -> sweep output folder; the
    names of ``benches/paper/*.yaml``: ate, open3d, ablation, mp, scheduler, robustness,
    motion). A sweep that is missing leaves its tables out."""
    results = {name: Results.read(name, folder) for name, folder in folders.items()}
    lines = [f"# {title}", "",
             "Generated by `benches/paper_tables.py` from the sweeps in `benches/paper/` "
             "(module `dags_slam.sweep.paper`). ATE and Std. in cm; every value a mean over "
             "seeds; `—`: not measured (or a failed cell). Paper values: RTX 3090 on the real "
             "TUM / BONN sequences; ours: the generator's look-alikes, CPU.", ""]
    ate, o3d = results.get("ate"), results.get("open3d")
    if ate is not None and ate.rows:
        variants = [v for v in ("ours", "open3d_masked") if v in ate.variants()]
        extra = o3d if o3d is not None and o3d.rows else None
        lines += _section("ATE on TUM-like sequences (paper: Table TUM fr3/walking)", ate,
                          "Ground-truth instance masks as the prior.")
        lines += _ate_table(ate, TUM_PRESETS, variants, PAPER_TUM_ATE_CM, PAPER_TUM_ATE_AVG_CM,
                            extra)
        lines += _section("ATE on BONN-like sequences (paper: Table BONN)", ate,
                          "Same protocol.")
        lines += _ate_table(ate, BONN_PRESETS, variants, None, PAPER_BONN_ATE_AVG_CM, extra)
        lines += _section("Reconstruction (paper: Table BONN geometry)", ate,
                          "The static map's rendered depth fused against `static_cloud.ply`.")
        lines += _reconstruction_table(ate)
    for name, title, what, body in _SECTIONS:
        res = results.get(name)
        if res is not None and res.rows:
            lines += _section(title, res, what) + body(res)
        if name == "scheduler":  # the efficiency table follows the latency breakdown
            present = {k: v for k, v in results.items() if v.rows}
            if present:
                lines += ["## Efficiency", "",
                          "Per sweep and variant, means over its cells (deterministic runs, "
                          "one CPU per cell). #param.: Gaussians' means, scales, rotations, "
                          "opacities and SH plus 6 per keyframe pose.", ""]
                lines += _efficiency_table(present)
    return "\n".join(lines)
