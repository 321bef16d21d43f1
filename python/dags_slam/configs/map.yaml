# Map model (crates/dags-core/src/map/config.rs; docs/map.md). Values are the defaults.

# Where tracking takes a correspondence's MP from:
#   map   - SPEC's Feature-MP rule: association-weighted M of the Gaussians linked to the map
#           point (1 - w(u) at the keypoint where none is associated), refreshed per keyframe;
#   prior - the per-pixel prior only (the tracker before the map model, byte-identical).
# `prior` is the default while the loop, without a mapping back-end, tracks worse (README,
# benches/mp_loop.py); `map` runs the loop.
feature_mp: prior

# t* for e(p) (SPEC, Motion probability): the keyframe sharing most matches among those at
# least this far from the current camera (m), else the previous keyframe.
covisible_min_baseline_m: 0.05

# Keyframes that keep rgb / grey / depth: the newest `window`, plus `sampled_older` drawn
# uniformly from all older ones (reservoir sampling with `seed`). Memory stays bounded.
images:
  window: 10
  sampled_older: 10
  seed: 0

# Gaussians seeded from keyframe depth where the map does not explain the frame (until the
# mapping back-end inserts them): rendered alpha below min_alpha, or sensor depth more than
# max_depth_gap_m in front of the rendered depth.
seeding:
  stride: 4
  min_alpha: 0.5
  max_depth_gap_m: 0.1
  opacity: 0.9
  scale_factor: 0.5
  depth_min_m: 0.1
  depth_max_m: 8.0
