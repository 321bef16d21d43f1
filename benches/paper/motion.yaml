# The paper's robustness to fast motion (frame skipping 1, 2, 4) and occlusion-heavy segments
# (person_tracking: one person kept ~1.15 m ahead of the camera, up to half of the view).
name: motion
sequences:
  - {synth: walking_xyz, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: walking_halfsphere, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: person_tracking, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
variants:
  ours: {}
priors:
  - {source: gt-masks, name: gt}
frame_skip: [1, 2, 4]
