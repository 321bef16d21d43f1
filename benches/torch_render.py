"""Forward + backward through ``dags_slam.torch.render`` against the bare binding
(``dags_slam.raster.render`` + ``render_backward`` on numpy arrays), same Gaussians, same
camera, same upstream gradients; reports the median over repeats and the overhead of the
autograd layer.

    python benches/torch_render.py [--gaussians 100000] [--size 640x480] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch

from dags_slam import raster
from dags_slam import torch as dtorch


def scene(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Gaussians filling the view of a camera at the origin: a 4 m x 3 m slab 2-4 m away."""
    rng = np.random.default_rng(seed)
    return {
        "means": np.c_[
            rng.uniform(-2.0, 2.0, n), rng.uniform(-1.5, 1.5, n), rng.uniform(2.0, 4.0, n)
        ].astype(np.float32),
        "log_scales": rng.uniform(np.log(0.005), np.log(0.03), (n, 3)).astype(np.float32),
        "quats": rng.normal(size=(n, 4)).astype(np.float32),
        "opacity_logits": rng.uniform(-1.0, 3.0, n).astype(np.float32),
        "sh": rng.uniform(-1.0, 1.0, (n, 1, 3)).astype(np.float32),
        "motion_prob": np.zeros(n, dtype=np.float32),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gaussians", type=int, default=100_000)
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--backend", default="cpu")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    cam = {
        "fx": 0.8 * width,
        "fy": 0.8 * width,
        "cx": width / 2,
        "cy": height / 2,
        "width": width,
        "height": height,
        "world_from_camera": np.eye(4),
    }
    arrays = scene(args.gaussians)
    rng = np.random.default_rng(1)
    upstream = {
        "color": rng.uniform(-1, 1, (height, width, 3)).astype(np.float32),
        "depth": rng.uniform(-1, 1, (height, width)).astype(np.float32),
        "alpha": rng.uniform(-1, 1, (height, width)).astype(np.float32),
    }
    tensors = {
        k: torch.from_numpy(v).requires_grad_(k != "motion_prob") for k, v in arrays.items()
    }
    up = {k: torch.from_numpy(v) for k, v in upstream.items()}

    def bare() -> None:
        raster.render(arrays, cam, backend=args.backend)
        raster.render_backward(arrays, cam, upstream, backend=args.backend)

    def through_torch() -> None:
        for t in tensors.values():
            t.grad = None
        out = dtorch.render(tensors, cam, backend=args.backend)
        loss = sum((out[k] * up[k]).sum() for k in up)
        loss.backward()

    def timed(f) -> list[float]:
        f()  # warm-up: rasteriser creation, page faults
        times = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            f()
            times.append((time.perf_counter() - t) * 1e3)
        return times

    # Interleave so both see the same machine load.
    bare_ms, torch_ms = [], []
    for _ in range(2):
        bare_ms += timed(bare)
        torch_ms += timed(through_torch)
    b, t = statistics.median(bare_ms), statistics.median(torch_ms)
    print(
        json.dumps(
            {
                "gaussians": args.gaussians,
                "size": args.size,
                "backend": raster.backend_name(args.backend),
                "torch": torch.__version__,
                "threads": torch.get_num_threads(),
                "bare_ms_median": round(b, 1),
                "torch_ms_median": round(t, 1),
                "overhead_ms": round(t - b, 1),
                "overhead_pct": round(100 * (t - b) / b, 1),
                "bare_ms": [round(v, 1) for v in bare_ms],
                "torch_ms": [round(v, 1) for v in torch_ms],
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
