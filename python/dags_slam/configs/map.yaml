# Map model (crates/dags-core/src/map/config.rs; docs/map.md). Values are the defaults.

# Where tracking takes a correspondence's MP from:
#   map   - SPEC's Feature-MP rule: association-weighted M of the Gaussians linked to the map
#           point (1 - w(u) at the keypoint where none is associated), refreshed per keyframe;
#   prior - the per-pixel prior only (the tracker before the map model, byte-identical);
#   map_and_prior - the larger of the two at each correspondence (the run profile,
#           configs/slam.yaml; docs/system.md).
# `prior` is the default while the loop, without a mapping back-end, tracks worse (README,
# benches/mp_loop.py); `map` and `map_and_prior` run the loop.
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

# Insertion: Gaussians seeded at every keyframe from its depth where the map does not explain
# the frame: rendered alpha below min_alpha, or sensor depth in front of the rendered depth by
# more than max(max_depth_gap_m, depth_error_median_factor x the frame's median depth error).
# sigma = scale_factor * stride * z / f; colour from RGB (SH DC); M from the keyframe's
# observation (docs/map.md).
seeding:
  stride: 2
  min_alpha: 0.5
  max_depth_gap_m: 0.1
  depth_error_median_factor: 10.0
  opacity: 0.9
  scale_factor: 0.5
  depth_min_m: 0.1
  depth_max_m: 8.0
  # Lowest initial M where the sensor sees something in front of a surface the map renders
  # there (space the map saw through is now occupied: a free-space violation). 0 = the
  # keyframe's observation alone; the run profile (configs/slam.yaml) raises it.
  in_front_motion_prob: 0.0
  # The initial M observation reads only the features inside the same instance mask as the
  # seeded pixel (or, outside every mask, only those outside every mask): along a mask's
  # boundary neither side averages the other's M_p (docs/mapping.md, Insertion).
  same_instance_observation: true
  # A pixel inside an instance mask whose sensor depth lies more than this (m) behind the
  # mask's median sensor depth is seeded as outside every mask: the background that a mask's
  # edge, or a mask spread by a detector, covers behind the person. 0 = off.
  mask_depth_margin_m: 0.5
  # At a keyframe segmented afresh, dynamic Gaussians explain a pixel at their depth only
  # inside an instance mask; outside every mask only the static part of the map does, so the
  # background that Gaussians labelled dynamic still cover is seeded again as static
  # (docs/mapping.md, Insertion). Off in the run profile (a walker the detector misses).
  dynamic_cover_needs_mask: true

# Hard Gaussian budget (docs/mapping.md): past it, a new Gaussian (seeded or densified) takes
# the slot of the least-contributing one, so the count never exceeds it and memory stays flat.
# A 640x480 room mapped at the defaults reaches it (README, Mapping).
max_gaussians: 200000
# A Gaussian whose pixel's sensor depth lies more than this in front of its mean (m) is occluded
# at that keyframe and takes no MP observation: a person walking in front of the background is
# in the image before the map holds them. 0 = off (render-based visibility alone).
occlusion_margin_m: 0.1
# Where a Gaussian's pixel has no sensor depth, the smallest valid depth within this many pixels
# decides whether it is occluded: sensors lose depth along a person's silhouette, and the
# background there would otherwise take the person's observation. 0 = the pixel alone. Only
# with occlusion_margin_m > 0.
occlusion_hole_radius_px: 3
# The MP update reads each instance mask without its pixels whose sensor depth lies more than
# this (m) behind the mask's median sensor depth: the background a mask's edge, a reused mask or
# a spread mask covers behind the person (seeding.mask_depth_margin_m does the same for seeding).
# 0 = the masks as given.
observation_depth_margin_m: 0.5

# The MP loop's association-based update of M at each keyframe (paper §A), static recovery
# included. false: SPEC's "w/o backend" (with feature_mp: prior and mapping.loss mp: 0,
# edge: 0): Gaussians keep the M they were seeded with, from the instance prior alone.
mp_update: true

# Epipolar verification and static recovery (paper §C; docs/map.md, "Static recovery"):
# dynamic Gaussians inside the keyframe's instance masks (dilated by boundary_px) whose nearby
# features' depth-transfer error e(p) has a median below threshold_px on `keyframes`
# consecutive keyframes take geometry-only observations (rate alpha) until a check fails, and
# the uncovered mask pixels near passing features are densified every densify_stride px.
# A feature counts for a Gaussian only when its sensor depth is within same_surface_m of the
# Gaussian's depth (its own surface: wall features around a person's silhouette do not vouch
# for the person; 0 = every feature within radius_px).
# enabled: false is the paper's "w/o epi-verify" ablation.
recovery:
  enabled: true
  threshold_px: 1.5
  radius_px: 10.0
  boundary_px: 10
  min_features: 2
  keyframes: 2
  alpha: 0.5
  densify_stride: 4
  instance_pass_ratio: 0.9
  instance_min_checks: 10
  same_surface_m: 0.1
