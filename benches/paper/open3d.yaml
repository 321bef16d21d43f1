# Open3D's RGB-D odometry as the static-world baseline (no prior), on the sequences of ate.yaml.
name: open3d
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
  open3d: {method: open3d}
priors:
  - {source: none}
