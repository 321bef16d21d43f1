# The paper's Tables "ATE on TUM fr3/walking" and "ATE on BONN", and "Reconstruction on BONN":
# every TUM-like and BONN-like generator preset, the full system against Open3D's RGB-D
# odometry fed the same prior (masked pixels' depth removed), ground-truth instance masks.
# Full size (issue 17's protocol); benches/paper_tables.py --frames/--size/--seeds shrinks it.
name: ate
sequences:
  - {synth: walking_xyz, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: walking_static, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: walking_rpy, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: walking_halfsphere, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: crowd, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: person_tracking, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: balloon, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: moving_box, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
variants:
  ours: {}
  open3d_masked: {method: open3d}
priors:
  - {source: gt-masks, name: gt}
