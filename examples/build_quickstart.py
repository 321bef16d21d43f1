"""Writes examples/quickstart.ipynb from the cells below (the notebook is generated, so its
source stays reviewable as Python; outputs are not stored). Run: python examples/build_quickstart.py
"""

from __future__ import annotations

from pathlib import Path

import nbformat

CELLS = [
    ("md", """# dags-slam quickstart

Dynamic-aware 3D Gaussian Splatting SLAM on an RGB-D sequence, on the CPU:

1. generate a short synthetic sequence with a person walking through the room;
2. run `dags_slam.System` on it with an instance prior;
3. plot the camera path against ground truth;
4. render the static map beside the input, and show the motion probability M over the map;
5. write a rerun recording;
6. fit Gaussians to an image with PyTorch through the differentiable `dags_slam.torch.render`
   (`pip install dags-slam[torch]`).

Set `FRAMES` / `SIZE` higher for a longer run; the defaults keep the notebook under a minute
on two cores."""),
    ("code", """import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import dags_slam
from dags_slam import SlamConfig, System
from dags_slam.datasets import open_sequence
from dags_slam.eval import ate, psnr
from dags_slam.semantics.factory import make_segmenter
from dags_slam.synth import generate

FRAMES, SIZE, SEED = 40, (160, 120), 0
work = Path(tempfile.mkdtemp(prefix="dags-slam-quickstart-"))
print("dags-slam", dags_slam.__version__, "| working in", work)"""),
    ("md", """## 1. A generated dynamic sequence

`walking_xyz` mimics TUM's `fr3/walking_xyz`: a hand-held camera moving along x, y and z in a
furnished room while people walk. Besides `rgb/` and `depth/` the generator writes ground
truth: poses, instance masks, and the same frames without the actors (`static/`)."""),
    ("code", """sequence_dir = generate("walking_xyz", work / "sequence", frames=FRAMES, size=SIZE,
                        seed=SEED)
seq = open_sequence(sequence_dir)
print(len(seq), "frames;", seq.intrinsics)"""),
    ("md", """## 2. Run the system

The run profile (`configs/slam.yaml`) in deterministic mode, so the result is the same on
every machine run to run. The instance prior is the generator's masks (`--gt-masks`); with a
real model use `make_segmenter(seg_model="yolov8n_seg_320.onnx")`."""),
    ("code", """config = SlamConfig.from_yaml()
config.set("system.mode", "deterministic")
segmenter = make_segmenter(gt_masks=True, sequence_dir=sequence_dir, frames=seq)
run = System(config, segmenter=segmenter).run(seq)
print(run.counts(), f"{run.fps:.1f} FPS,", len(run.keyframes), "keyframes,",
      run.stats.get("segmentation_calls"), "segmentation calls")"""),
    ("md", "## 3. Trajectory against ground truth"),
    ("code", """gt_stamps, gt_poses = seq.groundtruth
result = ate(gt_stamps, gt_poses, run.timestamps, run.world_from_camera)
print(f"ATE RMSE {100 * result.rmse:.2f} cm over {len(result.errors)} poses")
fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.5))
a.plot(result.gt_positions[:, 0], result.gt_positions[:, 1], "k-", label="ground truth")
a.plot(result.est_positions_aligned[:, 0], result.est_positions_aligned[:, 1], "b--",
       label="dags-slam (aligned)")
a.set_xlabel("x [m]")
a.set_ylabel("y [m]")
a.axis("equal")
a.legend()
b.plot(100 * result.errors)
b.set_xlabel("pose")
b.set_ylabel("error [cm]")
plt.tight_layout()
plt.show()
assert result.rmse < 0.05"""),
    ("md", """## 4. The map: rendered static map beside the input, and M

`run.tracker` holds the map after the run. `render` draws the static map (Gaussians with
M ≤ τ) at any pose: here at the middle keyframe, beside the input frame and the actor-free
frame the generator wrote."""),
    ("code", """index = run.keyframe_frames[len(run.keyframe_frames) // 2]
frame = seq[index]
record = {f.index: f for f in run.frames}[index]
view = run.tracker.render(np.linalg.inv(record.world_from_camera), static_only=True)
fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
for ax, image, title in zip(axes, [frame.rgb, frame.static_rgb, view["color"]],
                            ["input", "actor-free (ground truth)", "rendered static map"]):
    ax.imshow(np.clip(image, 0, 255) if image.dtype == np.uint8 else np.clip(image, 0, 1))
    ax.set_title(title)
    ax.axis("off")
plt.tight_layout()
plt.show()
# The whole frame against the actor-free image (behind the actors the map shows what it saw
# there, or nothing), and the frame's static pixels against the input.
whole = psnr(view["color"], frame.static_rgb)
visible = psnr(view["color"], frame.rgb, mask=~frame.dynamic_mask)
print(f"static map PSNR: {whole:.1f} dB (whole frame vs actor-free), "
      f"{visible:.1f} dB (the frame's static pixels)")"""),
    ("code", """gaussians = run.tracker.gaussian_map()
m = gaussians.motion_prob
means = gaussians.means
print(len(m), "Gaussians,", int((m > 0.5).sum()), "with M > 0.5")
fig, ax = plt.subplots(figsize=(6, 4.5))
order = np.argsort(m)  # dynamic ones on top
sc = ax.scatter(means[order, 0], means[order, 2], c=m[order], s=1, cmap="coolwarm",
                vmin=0, vmax=1)
ax.set_xlabel("x [m]")
ax.set_ylabel("z [m] (first camera's view direction)")
ax.set_title("Gaussian means from above, coloured by M")
ax.axis("equal")
plt.colorbar(sc, label="motion probability M")
plt.show()"""),
    ("md", """## 5. A rerun recording

`dags_slam.viz.log_run` writes what `dags-slam run --rerun FILE.rrd` writes: the camera path,
input and rendered images, masks, Gaussians coloured by M, scheduler decisions and timings.
Open it with `rerun FILE.rrd`. (An inline viewer needs `rerun-notebook` of the same version as
`rerun-sdk`; PyPI's `rerun-notebook` stops at 0.41 while `rerun-sdk` is newer, so the
notebook writes the file instead.)"""),
    ("code", """from dags_slam.viz import log_run

rrd = log_run(work / "quickstart.rrd", run, seq)
print(rrd, rrd.stat().st_size // 1024, "KiB")"""),
    ("md", """## 6. PyTorch: fit Gaussians to an image

`dags_slam.torch.render` is a `torch.autograd.Function` over the Rust rasteriser's forward
and backward passes: gradients reach every Gaussian tensor and an optional camera twist
`pose_delta`. Here 400 Gaussians start on a grid with grey colour and are fitted to the
input frame (downscaled to 64×48) with `torch.optim.Adam`."""),
    ("code", """import cv2
import torch

from dags_slam import torch as dtorch

target_rgb = cv2.resize(frame.rgb, (64, 48), interpolation=cv2.INTER_AREA) / 255.0
target = torch.tensor(target_rgb, dtype=torch.float32)
camera = {"fx": 60.0, "fy": 60.0, "cx": 32.0, "cy": 24.0, "width": 64, "height": 48,
          "world_from_camera": np.eye(4)}
# A 20 x 20 grid of Gaussians on a plane 1 m in front of the camera.
u, v = np.meshgrid(np.linspace(1.6, 62.4, 20), np.linspace(1.2, 46.8, 20))
means = np.stack([(u.ravel() - 32) / 60, (v.ravel() - 24) / 60, np.ones(u.size)], axis=1)
params = {
    "means": torch.tensor(means, dtype=torch.float32, requires_grad=True),
    "log_scales": torch.full((u.size, 3), float(np.log(0.03)), requires_grad=True),
    "quats": torch.tensor([[1.0, 0, 0, 0]] * u.size, requires_grad=True),
    "opacity_logits": torch.full((u.size,), 2.0, requires_grad=True),
    "sh": torch.zeros((u.size, 1, 3), requires_grad=True),
}
opt = torch.optim.Adam([
    {"params": [params["means"]], "lr": 2e-3},
    {"params": [params["log_scales"], params["quats"]], "lr": 1e-2},
    {"params": [params["opacity_logits"], params["sh"]], "lr": 5e-2},
])
history = []
for _ in range(300):
    out = dtorch.render(params, camera, backend="cpu")
    loss = torch.nn.functional.l1_loss(out["color"], target)
    opt.zero_grad()
    loss.backward()
    opt.step()
    history.append(psnr(out["color"].detach().numpy(), target_rgb))
fitted = dtorch.render(params, camera, backend="cpu")["color"].detach().numpy()
print(f"PSNR {history[0]:.1f} dB at the start, {psnr(fitted, target_rgb):.1f} dB after 300 steps")
fig, axes = plt.subplots(1, 3, figsize=(12, 3))
axes[0].imshow(target_rgb)
axes[0].set_title("target")
axes[0].axis("off")
axes[1].imshow(np.clip(fitted, 0, 1))
axes[1].set_title("fitted Gaussians")
axes[1].axis("off")
axes[2].plot(history)
axes[2].set_xlabel("Adam step")
axes[2].set_ylabel("PSNR [dB]")
plt.tight_layout()
plt.show()
assert history[-1] > history[0] + 5"""),
]


def build() -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    for kind, text in CELLS:
        cell = (nbformat.v4.new_markdown_cell(text) if kind == "md"
                else nbformat.v4.new_code_cell(text))
        nb.cells.append(cell)
    return nb


if __name__ == "__main__":
    path = Path(__file__).with_name("quickstart.ipynb")
    nbformat.write(build(), path)
    print("wrote", path)
