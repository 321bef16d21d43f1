# The paper's Ablation I (temporal MP: instant / fixed alpha / adaptive) and Ablation II (MP
# fusion: MP_ins only (K=0) / MP_geo only (K=1) / fusion) on the BONN-like subset, with ATE,
# Std., PSNR, flip ratio and the label accuracy against the generator's dynamic/ masks.
# `adaptive` and `fusion` are the full system (the same cells).
name: mp
sequences:
  - {synth: crowd, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: person_tracking, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: moving_box, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
variants:
  instant:
    mp: {temporal: {mode: instant}}
  fixed:
    mp: {temporal: {mode: fixed}}
  adaptive: {}
  ins_only:
    mp: {fusion: ins_only}
  geo_only:
    mp: {fusion: geo_only}
  fusion: {}
priors:
  - {source: gt-masks, name: gt}
