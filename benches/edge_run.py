"""The edge binary on a whole sequence: binary size, FPS and peak memory with ``--threads 1``
and ``--threads 2``, beside the Python-driven ``dags-slam run`` on the same sequence.

    python benches/edge_run.py SEQ [--bin target/release/dags-slam-edge] [PRIOR FLAGS...]
                               [--deterministic] [--no-python] [--out DIR]

PRIOR FLAGS are passed to both (e.g. ``--gt-masks``, ``--seg-model M.onnx``). Peak memory is
the process's peak RSS (``metrics.json`` ``peak_rss_mb``; the Python figure includes the
interpreter and numpy). Prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def row(name: str, metrics: dict) -> str:
    lat = metrics["latency_ms"]
    ate = metrics.get("ate_rmse_cm")
    return (f"| {name} | {metrics['fps']:.1f} | {metrics['peak_rss_mb']:.0f} | "
            f"{lat['tracking_ms']:.1f} | {lat['segmentation_ms']:.1f} | {lat['mapping_ms']:.1f} | "
            f"{metrics['segmentation_calls']} / {metrics['keyframes']} | "
            f"{'-' if ate is None else f'{ate:.3f}'} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--bin", type=Path, default=REPO / "target" / "release" / "dags-slam-edge")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--deterministic", action="store_true")
    parser.add_argument("--no-python", action="store_true")
    args, prior = parser.parse_known_args()
    if not args.bin.is_file():
        print(f"{args.bin} not built: cargo build --release -p dags-cli --bin dags-slam-edge",
              file=sys.stderr)
        return 2
    out = args.out or Path(tempfile.mkdtemp(prefix="edge-bench-"))
    mode = ["--deterministic"] if args.deterministic else []
    rows = []
    for threads in ("1", "2"):
        target = out / f"edge-t{threads}"
        subprocess.run([str(args.bin), "run", str(args.sequence), "--out", str(target),
                        "--threads", threads, "--quiet", *mode, *prior], check=True)
        metrics = json.loads((target / "metrics.json").read_text())
        rows.append(row(f"dags-slam-edge --threads {threads}", metrics))
    if not args.no_python:
        target = out / "python"
        subprocess.run([sys.executable, "-m", "dags_slam", "run", str(args.sequence), "--out",
                        str(target), "--no-eval", *mode, *prior], check=True)
        metrics = json.loads((target / "metrics.json").read_text())
        rows.append(row("dags-slam run (Python)", metrics))
    size_mb = args.bin.stat().st_size / 2**20
    print(f"binary {args.bin}: {size_mb:.1f} MiB; sequence {args.sequence}; prior flags "
          f"{' '.join(prior) or '(none)'}; {'deterministic' if mode else 'concurrent'}\n")
    print("| run | FPS | peak RSS MiB | tracking ms | segmentation ms | mapping ms | "
          "calls / keyframes | ATE cm |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
