# The paper's robustness study: corrupted instance priors (clean / Mild / Severe, SPEC's
# protocol) for the full system, the hard-mask comparator (SPEC, Mapping) and w/o MP.
name: robustness
sequences:
  - {synth: walking_xyz, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: crowd, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
variants:
  ours: {}
  hard_mask:
    mapping: {loss: {weighting: hard_mask}}
  wo_mp:
    tracking: {pose: {use_motion_prob: false}}
    mapping: {loss: {weighting: none}}
priors:
  - {source: gt-masks, name: gt}
  - {source: gt-masks, corruption: mild, name: gt-mild}
  - {source: gt-masks, corruption: severe, name: gt-severe}
