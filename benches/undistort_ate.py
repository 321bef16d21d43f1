"""Distorted cameras (issue 14, "Must show"): tracking ATE on a distorted synthetic sequence,
undistorted on load, against the same sequence undistorted.

For each camera (TUM freiburg1, BONN) a ``dags-slam synth`` ``static`` sequence is rendered at
640x480 with that camera's published K, then copied with its colour and depth distorted by the
camera's published coefficients through an independent numpy model of the Brown–Conrady formula
(``tests/datasets/distort_reference.py``: Newton inversion, not OpenCV). The copy is named
``rgbd_dataset_freiburg1_*`` / ``rgbd_bonn_*`` and has no ``intrinsics.yaml``, so the loader
must take the calibration from the folder name and undistort. ``dags-slam track`` runs on both
(CLI, default config, no prior); ATE by the TUM protocol (``dags-slam eval`` semantics: 0.02 s
association, SE(3) alignment, RMSE) with the share of frames tracked. Target: the distorted
copy's ATE within 10 % of the original's, with no frame lost.

    PYTHONPATH=python python benches/undistort_ate.py [--frames 300] [--data /tmp/undistort_ate]
        [--seed 0] [--only fr1] [--json results.json]

Sequences are generated into ``--data`` when missing and reused.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path

from dags_slam.eval import ate_from_files
from dags_slam.synth import generate

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "distort_reference", REPO / "tests" / "datasets" / "distort_reference.py"
)
ref = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ref)

CAMERAS = {
    # name: (K at 640x480, coefficients, folder prefix)
    "fr1": ((517.3, 516.5, 318.6, 255.3), ref.TUM_FR1, "rgbd_dataset_freiburg1"),
    "bonn": (ref.BONN_K, ref.BONN, "rgbd_bonn"),
}


def prepare(
    data: Path, camera: str, frames: int, seed: int, psf_sigma: float = 0.0
) -> tuple[Path, Path]:
    K, d, prefix = CAMERAS[camera]
    tag = f"_psf{psf_sigma:g}" if psf_sigma > 0 else ""
    original = data / f"{camera}_static_{frames}_s{seed}{tag}"
    distorted = data / f"{prefix}_static_{frames}_s{seed}{tag}"
    if not (original / "groundtruth.txt").is_file():
        t0 = time.perf_counter()
        fx, fy, cx, cy = K
        generate("static", original, frames=frames, seed=seed, fx=fx, fy=fy, cx=cx, cy=cy)
        if psf_sigma > 0:
            ref.band_limit(original, psf_sigma)  # camera optics: as tests/datasets does
        print(f"generated {original} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if not (distorted / "groundtruth.txt").is_file():
        if distorted.exists():
            raise SystemExit(f"{distorted}: incomplete, remove it")
        t0 = time.perf_counter()
        ref.distort_sequence(original, distorted, K, d, write_yaml=False)
        print(f"distorted {distorted} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return original, distorted


def track(folder: Path, out: Path) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "dags_slam", "track", str(folder), "--out", str(out)],
        capture_output=True, text=True,
    )
    if proc.returncode != 0:
        raise SystemExit(f"track {folder} failed: {proc.stderr.strip()}")
    result = ate_from_files(folder / "groundtruth.txt", out)
    frames = sum(1 for line in (folder / "rgb.txt").read_text().splitlines()
                 if line.strip() and not line.startswith("#"))
    return {
        "ate_cm": result.rmse * 100,
        "pairs": result.pairs,
        "frames": frames,
        "tracked_share": result.pairs / frames,
        "summary": proc.stderr.strip().splitlines()[-1],
        "wall_s": time.perf_counter() - t0,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--data", type=Path, default=Path("/tmp/undistort_ate"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", choices=sorted(CAMERAS), default=None)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--psf-sigma", type=float, default=0.0,
                        help="band-limit the rendered colour with a Gaussian PSF of this sigma "
                        "(px) before distorting, as a camera's optics do (0: raw render)")
    args = parser.parse_args(argv)
    rows = []
    for camera in CAMERAS:
        if args.only and camera != args.only:
            continue
        original, distorted = prepare(args.data, camera, args.frames, args.seed, args.psf_sigma)
        base = track(original, args.data / f"{original.name}.traj.txt")
        undist = track(distorted, args.data / f"{distorted.name}.traj.txt")
        ratio = undist["ate_cm"] / base["ate_cm"]
        rows.append({"camera": camera, "original": base, "undistorted": undist, "ratio": ratio})
        print(
            f"{camera:5s} {args.frames} frames 640x480 seed {args.seed}: ATE original "
            f"{base['ate_cm']:.3f} cm ({base['tracked_share']:.0%} tracked), distorted+undistorted "
            f"{undist['ate_cm']:.3f} cm ({undist['tracked_share']:.0%} tracked), ratio "
            f"{ratio:.3f} {'OK' if ratio <= 1.10 else 'ABOVE 1.10'}"
        )
        print(f"      original:    {base['summary']}\n      undistorted: {undist['summary']}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0 if all(r["ratio"] <= 1.10 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
