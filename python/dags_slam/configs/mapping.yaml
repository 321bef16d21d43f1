# Gaussian mapping back-end (crates/dags-core/src/mapping/config.rs; docs/mapping.md).
# Values are the defaults.

# Optimisation steps per keyframe (one rendered view each, cycling through the window) and the
# mapping resolution (image / downscale). README "Mapping" has the measured trade-off.
iterations: 40
# Closing refinement: iterations cycling through every keyframe that still holds images, once
# at the end of a sequence (Gaussians only, no densification; MonoGS's final refinement).
final_iterations: 0
downscale: 1
# Joint refinement of the window's keyframe poses (the first keyframe stays fixed), written
# back to the keyframe store. `dags-slam map --poses` holds the given poses fixed.
refine_poses: true
# Spatial reorder (Morton) of the Gaussian storage every this many keyframes.
reorder_every_keyframes: 10
seed: 0
# Rasteriser backend: cpu (default), wgpu, auto.
backend: cpu

# L_G = pho L_pho + depth L_depth + mp L_MP + edge L_edge (paper's lambdas; SPEC normalisations).
loss:
  pho: 0.9
  depth: 0.1
  mp: 500.0
  edge: 300.0
  # scale: lambda_mp * (1 - R_t) for the mapped keyframe; constant: lambda_mp as it is.
  mp_reliability: scale
  # mp: w(u) = 1 - M blended (stop-gradient); none: w = 1 (ablation); hard_mask: the
  # comparator (w = 0 inside instance masks, nothing seeded there, every Gaussian exported).
  weighting: mp
  # Under mp weighting a keyframe's later renders use min(w of its first render, current w),
  # so the pixels where it saw a person stay down-weighted after the person's Gaussians are
  # carved or fuse towards static (deviation from SPEC's w = 1 - M alone; docs/mapping.md).
  keyframe_weight_memory: true
  depth_min_alpha: 0.5
  edge_huber_m: 0.02
  # transferred: the edge point's z moved into keyframe j; sensor_i: D_i(u) (SPEC literally).
  edge_depth: transferred
  # pixels: L_edge's Huber sum divided by the view's pixel count, like L_pho;
  # samples: by the number of edge samples (SPEC's "mean over edge pixels" read literally),
  # which makes an edge pixel pull ~1e5 times harder than L_pho's and cost 2.5 dB of held-out
  # PSNR on `static` (docs/mapping.md).
  edge_normalisation: pixels
  canny_low: 50.0
  canny_high: 150.0

# Adam. Means (x scene scale = median depth of the first keyframe, m), rotation, higher SH
# bands and poses: 3DGS defaults. sh_dc (3DGS 0.0025), opacity (0.05) and log_scale (0.005)
# are faster: a keyframe gets tens of iterations here, not 30k (one 640x480 keyframe view
# after 50 iterations: 25.6 dB at the 3DGS rates, 31.0 dB at these; docs/mapping.md).
lr:
  means: 0.00016
  sh_dc: 0.01
  sh_rest_divisor: 20.0
  opacity: 0.1
  log_scale: 0.05
  rotation: 0.001
  pose_rotation: 0.003
  pose_translation: 0.001
  beta1: 0.9
  beta2: 0.999
  epsilon: 1.0e-15

# Window of keyframes that still hold images: newest (current included), most co-visible
# older ones (shared map points), random older ones (against forgetting).
window:
  newest: 4
  covisible: 2
  random: 2

# 3DGS adaptive density control (scene-scale relative), every N keyframes.
densify:
  every_keyframes: 5
  grad_threshold: 0.0002
  percent_dense: 0.01
  split_children: 2
  split_scale_divisor: 1.6
  prune_opacity: 0.005
  prune_world_scale: 0.25
  prune_screen_px: 120.0
  # Free-space carving at every keyframe: a Gaussian whose pixel's sensor depth lies more than
  # carve_margin_m behind its mean (a person's Gaussians left where they stood, a floater) is
  # removed when it is dynamic (M > tau, under mp weighting) or when carve_free_space_views
  # keyframes in a row saw through it (0 = dynamic ones only). carve_margin_m 0 = off.
  carve_margin_m: 0.1
  carve_free_space_views: 2
