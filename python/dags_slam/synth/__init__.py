"""Synthetic dynamic RGB-D benchmark (``dags-slam synth``).

A ray-cast, procedurally textured indoor room laid out around a real (or procedural) TUM camera
trajectory, with moving actors (articulated people, photo cut-outs, a balloon, a carried box) and
a Kinect-like sensor model. ``generate`` writes a sequence in the SPEC's TUM-layout format with
ground-truth instance masks, dynamic masks, actor-free renders and the static geometry.

    from dags_slam.synth import generate, PRESETS
    generate("walking_xyz", Path("out/wxyz"), frames=60, size=(320, 240), seed=0)
    seq = prepare("walking_xyz", frames=60)   # in memory: seq.render(i), seq.sensor(i)

The renderer is independent of the project's Gaussian rasteriser and is deterministic for a seed.
"""

from dags_slam.synth.config import PRESET_HELP, PRESETS, SynthConfig, preset_config
from dags_slam.synth.generator import SynthSequence, generate, prepare

__all__ = [
    "PRESETS",
    "PRESET_HELP",
    "SynthConfig",
    "SynthSequence",
    "generate",
    "prepare",
    "preset_config",
]
