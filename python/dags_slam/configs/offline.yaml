# Offline-quality profile for `dags-slam run --config configs/offline.yaml`: applied on top of
# configs/slam.yaml. Serialised stages, the mapping defaults of configs/mapping.yaml (40
# iterations at full resolution, pose refinement), dense seeding and the seeding side rule.

system:
  mode: deterministic

map:
  seeding:
    stride: 2
    # The mapper's two seeding rules for the initial M (configs/map.yaml), off in the run
    # profile: walking_xyz s1 anti-aliased, 120 frames: static PSNR 27.01 dB with both, 26.62
    # with the side rule alone, 25.99 with neither (docs/system.md, Offline profile).
    same_instance_observation: true
    mask_depth_margin_m: 0.5

mapping:
  iterations: 40
  downscale: 1
  refine_poses: true
  final_iterations: 200
