# Offline-quality profile for `dags-slam run --config configs/offline.yaml`: applied on top of
# configs/slam.yaml. Serialised stages, the mapping defaults of configs/mapping.yaml (40
# iterations at full resolution, pose refinement) and dense seeding.

system:
  mode: deterministic

map:
  seeding:
    stride: 2

mapping:
  iterations: 40
  downscale: 1
  refine_poses: true
  final_iterations: 200
