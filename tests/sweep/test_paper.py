"""The paper-table layout (dags_slam.sweep.paper) on hand-written results.csv files, and the
paper sweep files of benches/paper/ (they parse, their variants resolve, and the variant names
the layout looks for are there)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from dags_slam import yamlio
from dags_slam.sweep import COLUMNS, load_spec
from dags_slam.sweep.paper import BONN_SUBSET, Results, layout
from dags_slam.sweep.runner import resolve_configs

PAPER = Path(__file__).resolve().parents[2] / "benches" / "paper"


def write_results(folder: Path, rows: list) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            full = {c: "" for c in COLUMNS}
            full.update({k: str(v) for k, v in row.items()})
            writer.writerow(full)
    return folder


def cells(line: str) -> list:
    """The cells of a markdown table row."""
    return [c.strip() for c in line.strip().strip("|").split("|")]


def row(preset, seed, variant, status="ok", prior="gt", skip=1, **metrics):
    return {"cell": f"{preset}-s{seed}/{variant}/{prior}/skip{skip}", "sequence": preset,
            "source": preset, "seed": seed, "sequence_frames": 100, "frame_skip": skip,
            "variant": variant, "prior": prior, "status": status, **metrics}


def test_mean_over_seeds_skips_failed_and_missing(tmp_path):
    folder = write_results(tmp_path / "ate", [
        row("walking_xyz", 0, "ours", ate_rmse_cm=1.0, ate_std_cm=0.5),
        row("walking_xyz", 1, "ours", ate_rmse_cm=3.0, ate_std_cm=1.5),
        row("walking_xyz", 2, "ours", status="failed", ate_rmse_cm=99.0),
        row("walking_xyz", 3, "ours"),  # finished, ATE absent (too few poses)
    ])
    res = Results.read("ate", folder)
    assert res.failed == 1
    assert res.mean("ate_rmse_cm", preset="walking_xyz", variant="ours") == (2.0, 2)
    assert res.mean("ate_rmse_cm", preset="crowd") == (None, 0)


def test_ate_table_layout_and_average(tmp_path):
    rows = []
    for i, preset in enumerate(("walking_xyz", "walking_static", "walking_rpy",
                                "walking_halfsphere")):
        for seed in (0, 1):
            rows.append(row(preset, seed, "ours", ate_rmse_cm=1.0 + i + seed,
                            ate_std_cm=0.1 * (i + 1)))
            rows.append(row(preset, seed, "open3d_masked", ate_rmse_cm=10.0 + i,
                            ate_std_cm=1.0))
    md = layout({"ate": write_results(tmp_path / "ate", rows)})
    lines = md.splitlines()
    header = next(ln for ln in lines if ln.startswith("| sequence | Ours ATE"))
    assert "Open3D + masks ATE" in header
    xyz = next(ln for ln in lines if ln.startswith("| walking_xyz |"))
    # mean of seeds: (1 + 2) / 2 = 1.5; std 0.1; open3d 10; paper 1.28
    assert cells(xyz)[1:6] == ["1.50", "0.10", "10.00", "1.00", "1.28"]
    average = next(ln for ln in lines if ln.startswith("| average |"))
    # ours: mean of 1.5, 2.5, 3.5, 4.5 = 3.0; paper 1.84
    assert cells(average)[1] == "3.00" and cells(average)[-1] == "1.84"


def test_ablation_and_scheduler_latency_amortised(tmp_path):
    ablation = []
    for preset in ("walking_xyz", "walking_halfsphere") + BONN_SUBSET:
        for variant, ate in (("wo_mp", 8.0), ("ours", 2.0)):
            ablation.append(row(preset, 0, variant, ate_rmse_cm=ate, ate_std_cm=1.0,
                                static_psnr=20.0 if variant == "ours" else 15.0,
                                static_ssim=0.8))
    scheduler = [row("people_photo", s, "always", prior="yolov8n", frames=100, keyframes=20,
                     segmentation_calls=20, segmentation_ms=50.0, tracking_ms=10.0,
                     mapping_ms=100.0, mp_ms=5.0, ate_rmse_cm=1.0, fps=5.0) for s in (0, 1)]
    scheduler += [row("people_photo", s, "on_demand", prior="yolov8n", frames=100,
                      keyframes=20, segmentation_calls=5, segmentation_ms=50.0,
                      tracking_ms=10.0, mapping_ms=100.0, mp_ms=5.0, ate_rmse_cm=1.1, fps=6.0)
                  for s in (0, 1)]
    md = layout({"ablation": write_results(tmp_path / "ablation", ablation),
                 "scheduler": write_results(tmp_path / "scheduler", scheduler)})
    lines = md.splitlines()
    tum = next(ln for ln in lines if ln.startswith("| TUM-like | ATE |"))
    assert cells(tum)[2:4] == ["8.00 [35.21]", "2.00 [2.02]"]
    psnr = next(ln for ln in lines if ln.startswith("| Ours | PSNR |"))
    assert cells(psnr)[-1] == "20.00 [22.67]"
    always = next(ln for ln in lines if ln.startswith("| Always |") and "420" in ln)
    assert cells(always)[5] == "40"  # calls summed over the two sequences
    # Latency per frame: track 10, map 100 x 20 / 100 = 20, MP 5 x 20 / 100 = 1,
    # YOLO 50 x 20 / 100 = 10 (always) and 50 x 5 / 100 = 2.5 (on demand).
    latency = [ln for ln in lines if ln.startswith("| Always |")][-1]
    assert cells(latency)[1:7] == ["10.0", "20.0", "1.0", "10.0", "24.4", "41.0"]
    latency = [ln for ln in lines if ln.startswith("| On-Demand (run profile) |")][-1]
    assert cells(latency)[4] == "2.5"


def load_paper_spec(path: Path, shared: Path, tmp_path: Path):
    """A paper sweep file with its model path pointed at the shared folder (the files name it
    relative to a checkout beside ``shared/``, which a CI clone elsewhere is not)."""
    doc = yamlio.load_file(path)
    for prior in doc.get("priors", []):
        if prior.get("source") == "seg-model":
            prior["path"] = str(shared / "models" / Path(prior["path"]).name)
    copy = tmp_path / path.name
    copy.write_text(json.dumps(doc))
    return load_spec(copy)


@pytest.mark.parametrize("path", sorted(PAPER.glob("*.yaml")), ids=lambda p: p.stem)
def test_paper_sweep_files_parse_and_resolve(path, shared, tmp_path):
    spec = load_paper_spec(path, shared, tmp_path)
    resolve_configs(spec)  # every override is a real config field
    assert spec.name == path.stem
    assert spec.cell_count > 0


def test_paper_sweeps_name_what_the_layout_reads(shared, tmp_path):
    names = {p.stem: {v.name for v in load_paper_spec(p, shared, tmp_path).variants}
             for p in PAPER.glob("*.yaml")}
    assert {"ours", "open3d_masked"} <= names["ate"]
    assert {"wo_mp", "wo_epi_verify", "wo_backend", "ours"} <= names["ablation"]
    assert {"instant", "fixed", "adaptive", "ins_only", "geo_only", "fusion"} <= names["mp"]
    assert {"always", "fixed_10", "on_demand"} <= names["scheduler"]
    assert {"ours", "hard_mask"} <= names["robustness"]
