# Tracking front-end defaults (SPEC, Tracking). Every value names its source:
# paper = DAGS-SLAM paper, SPEC = /SPEC.md, proposed = ours (tune only on `dags-slam synth` presets),
# ORB-SLAM = the value ORB-SLAM2/3 use (SPEC leaves it open).
# Read by dags_core::tracking::TrackingConfig (YAML 1.2; unknown fields are errors, missing fields
# keep these defaults, every value is range-checked); a test checks this file equals Default.
orb:
  n_features: 1200          # SPEC (proposed): ~1200 features
  n_levels: 8               # SPEC (proposed): 8 pyramid levels
  scale_factor: 1.2         # SPEC (proposed): factor 1.2
  ini_fast_threshold: 20    # ORB-SLAM: FAST threshold (out of 255) tried first
  min_fast_threshold: 7     # ORB-SLAM: fallback FAST threshold
matching:
  max_distance: 64          # proposed: max Hamming distance (ORB-SLAM TH_LOW 50 / TH_HIGH 100)
  ratio: 0.8                # proposed: Lowe ratio best/second (ORB-SLAM 0.6-0.9)
  guided_radius: 15.0       # ORB-SLAM: guided search radius at level 0 (px, x1.2^octave)
  max_octave_diff: 1        # ORB-SLAM: octave gate of guided matching
pose:
  sigma_px: 1.0             # proposed: reprojection sigma of a keypoint at level 0 (px, x1.2^octave)
  aligned_sigma_px: 0.5     # proposed: reprojection sigma of a sub-pixel aligned keypoint (level-0 px, any octave)
  depth_sigma_coeff: 0.0025 # proposed: depth sigma k*z^2 (1 cm at 2 m, Kinect-like)
  depth_sigma_min: 0.005    # proposed: lower bound of the depth sigma (m)
  use_depth: true           # SPEC: reprojection (+ depth) residuals
  use_motion_prob: true     # SPEC: weight by (1 - MP), reject MP > tau
  tau_min: 0.5              # paper: tau = max(median MP, 0.5)
  rounds: 4                 # ORB-SLAM: outlier-classification rounds
  iterations: 10            # ORB-SLAM: LM iterations per round
  ransac_iterations: 100    # proposed: RANSAC hypotheses (3-point rigid fits)
  ransac_threshold_px: 8.0  # proposed: RANSAC inlier / geometric-verification gate (px)
  e_ref_px: 4.0             # SPEC (proposed): e_ref of R_t = clip(e / e_ref, 0, 1)
epipolar:
  threshold_px: 1.0         # paper: epsilon = 1 px
  min_baseline_m: 0.01      # SPEC: depth-transfer fallback below 1 cm baseline
  ransac_iterations: 200    # proposed: 8-point RANSAC hypotheses
  ransac_threshold_px: 1.0  # proposed: 8-point RANSAC inlier distance (px)
keyframe:
  max_translation_m: 0.05   # proposed: new keyframe after 5 cm ...
  max_rotation_deg: 5.0     # proposed: ... or 5 degrees ...
  min_tracked_ratio: 0.3    # proposed: ... or < 30 % of the last keyframe's points tracked
  max_frames: 20            # proposed: ... or 20 frames
  local_window: 6           # proposed: points of the last 6 keyframes form the local map
  max_keyframes: 100        # keyframes kept for relocalisation, with their features and points
min_inliers: 20             # proposed: pose inlier support sum(1 - MP) below this = lost
min_relocalisation_inliers: 40  # proposed: inlier support sum(1 - MP) a relocalisation needs
max_view_angle_deg: 60.0    # ORB-SLAM: relocalisation inliers seen within 60 deg of the keyframe's view
depth_min_m: 0.1            # proposed: valid sensor depth range (m)
depth_max_m: 8.0            # proposed
prior_support_radius_px: 3.0  # proposed: keypoint prior = max over the FAST circle (3 px x1.2^octave)
subpixel:                   # guided correspondences aligned to their map point's grey patch
  enabled: true             # proposed: sub-pixel refinement on (ORB keypoints sit on the level grid)
  max_iterations: 10        # proposed: Gauss-Newton iterations of the patch alignment
  max_shift_px: 1.5         # proposed: aligned centre within 1.5 px x1.2^octave of the keypoint
  min_zncc: 0.8             # proposed: zero-mean NCC an accepted alignment reaches
  min_eigen_ratio: 0.05     # proposed: weak/strong gradient eigenvalue ratio (edges, flat patches refused)
# The per-pixel MP prior the tracker weights keypoints with (until the MP engine supplies
# per-point MP) takes mu per class from configs/mp.yaml's `semantic` section (one table).
