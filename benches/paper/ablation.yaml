# The paper's "Tracking ablation on TUM and BONN" (ATE / Std.) and "Mapping-quality ablation on
# BONN" (PSNR / SSIM): w/o MP, w/o epi-verify, w/o backend and the full system (docs/system.md,
# "The paper's ablations as config"), on a TUM-like and a BONN-like subset. w/o backend is
# SPEC's: mapping as usual, but no association-based MP update (Gaussians keep the M seeded
# from the prior), no L_MP / L_edge, and tracking on the raw prior.
name: ablation
sequences:
  - {synth: walking_xyz, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: walking_halfsphere, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: crowd, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: person_tracking, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: moving_box, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
variants:
  # SPEC's w/o MP: no MP weighting in mapping, and tracking drops the features inside the
  # instance masks (the raw prior's per-pixel MP, not the MP engine's: map.feature_mp prior).
  wo_mp:
    map: {feature_mp: prior}
    mapping: {loss: {weighting: none}}
  wo_epi_verify:
    map: {recovery: {enabled: false}}
  wo_backend:
    map: {feature_mp: prior, mp_update: false}
    mapping: {loss: {mp: 0.0, edge: 0.0}}
  ours: {}
priors:
  - {source: gt-masks, name: gt}
