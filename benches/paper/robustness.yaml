# The paper's robustness study: corrupted instance priors (clean / Mild / Severe, SPEC's
# protocol) for the full system and the hard-mask comparator (SPEC, Ablations).
name: robustness
sequences:
  - {synth: walking_xyz, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
  - {synth: crowd, frames: 300, size: 640x480, seeds: [0, 1, 2, 3, 4]}
variants:
  ours: {}
  # SPEC's hard-mask comparator: the static-world system with the pixels and features inside
  # the instance masks discarded, in mapping (w = 0, nothing seeded there) and in tracking (the
  # raw prior's per-pixel MP rejects the features: map.feature_mp prior).
  hard_mask:
    map: {feature_mp: prior}
    mapping: {loss: {weighting: hard_mask}}
priors:
  - {source: gt-masks, name: gt}
  - {source: gt-masks, corruption: mild, name: gt-mild}
  - {source: gt-masks, corruption: severe, name: gt-severe}
