# Offline-quality profile for `dags-slam run --config configs/offline.yaml`: applied on top of
# configs/slam.yaml. Serialised stages, the mapping defaults of configs/mapping.yaml (40
# iterations at full resolution, pose refinement), dense seeding and the seeding side rule.

system:
  mode: deterministic
  # Every keyframe maps all its iterations (the run profile's pacing models a real-time
  # budget).
  deterministic_iterations_per_frame: 0.0

tracking:
  keyframe:
    # The tracker's covisibility trigger, as the offline figures were measured (the run
    # profile's 15 % trades ATE for speed: docs/system.md, The keyframe rule).
    min_tracked_ratio: 0.3

mp:
  scheduler:
    # The paper's rule, as measured (no warm-up).
    warmup_keyframes: 0

map:
  seeding:
    stride: 2
    # The mapper's seeding rules (configs/map.yaml), off in the run profile: walking_xyz s1
    # anti-aliased, 120 frames: static PSNR 28.63 dB with all three, 27.01 without the
    # dynamic-cover rule, 26.62 with the side rule alone, 25.99 with none (docs/system.md,
    # Offline profile).
    same_instance_observation: true
    mask_depth_margin_m: 0.5
    dynamic_cover_needs_mask: true
  # The MP update's depth rules (configs/map.yaml) stay off as in the run profile: on, this
  # profile gave 28.52 dB and ATE 0.236 cm on that sequence instead of 28.63 dB and 0.227 cm.

mapping:
  iterations: 40
  downscale: 1
  refine_poses: true
  final_iterations: 200
