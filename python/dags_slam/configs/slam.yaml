# The run profile of the system (dags_slam.System, `dags-slam run`, `dags-slam demo`): overrides
# of the subsystem defaults in configs/<section>.yaml, in the format of `dags-slam run --config`
# (sections tracking / mp / map / mapping / system, each optional). A user's --config file is
# applied on top of this one. Numbers behind each choice: docs/system.md.

tracking:
  keyframe:
    # A keyframe when the frame matches fewer than 15 % of the last keyframe's map points
    # (configs/tracking.yaml: 30 %). At 30 % this trigger, not motion, made a keyframe every
    # 2.5-3.6 frames on walking_halfsphere (5 cm / 5 degrees alone: every ~5), and mapping set the
    # pace. 300 frames 640x480, concurrent, two batches: 20.1-41.8 FPS in every run instead of
    # 11.8-34.7; clean ATE means walking_halfsphere 1.11 -> 0.88 cm, walking_xyz 0.26 -> 0.32,
    # person_tracking 0.33 -> 0.40 (the masks in force are older between keyframes); the
    # 320x240 demo clip 1.8 -> 6.6 cm (docs/system.md, "The keyframe rule").
    min_tracked_ratio: 0.15

map:
  # M flows back to tracking through the Gaussians' feature links (SPEC, data flow), and the
  # frame's prior still holds where the map has not caught up: a correspondence takes the
  # larger of the two. Against `map` alone (300 frames 640x480, --gt-masks, concurrent):
  # walking_xyz s1 Severe 4.05 -> 1.06 cm, walking_halfsphere Severe 3.91 -> 0.91 cm,
  # person_tracking Severe 8.08 -> 2.75 cm (docs/system.md).
  feature_mp: map_and_prior
  seeding:
    # One Gaussian per 8x8 pixels where the map does not explain the keyframe (2 in the
    # offline profile): mapping's cost per iteration grows with the Gaussian count, and
    # mapping sets the pace (150 frames of walking_xyz at 640x480: stride 4 11.5 FPS, stride 8
    # 18.0 FPS, ATE 0.44 / 0.22 cm).
    stride: 8
    # Between segmentations the masks in force are the last ones, and a walker has moved out
    # of them: what is seeded in front of the mapped scene starts dynamic (docs/system.md).
    in_front_motion_prob: 0.7
    # The side rule of configs/map.yaml (initial M from the features on the pixel's side of
    # the masks) is off here: at this profile's seeding it did not raise the map's static
    # PSNR (walking_xyz s0 anti-aliased, deterministic: 19.42 dB with it, 19.84 without) and
    # moved the ATE by -28 % to +34 % across nine deterministic runs, 3 % higher on average
    # (docs/system.md, Configuration). `dags-slam map` keeps it (+1.0 dB, docs/mapping.md).
    same_instance_observation: false
    # configs/map.yaml's rule that outside every freshly segmented mask only static Gaussians
    # explain a pixel is off here: a walker the detector misses is covered by its own dynamic
    # Gaussians outside every mask, and the rule would seed it again, static
    # (system::tests::what_is_seeded_in_front_of_the_map_outside_the_masks_starts_dynamic).
    dynamic_cover_needs_mask: false
    # Likewise the depth rule for mask pixels behind the person (configs/map.yaml): dags-slam
    # map gains 1.2 dB under Severe masks with it, but here it moved the ATE by -16 % to
    # +20 % across eight deterministic runs, 2 % higher on average (docs/system.md).
    mask_depth_margin_m: 0.0
  # The MP update's two depth rules (configs/map.yaml; dags-slam map's static PSNR on
  # walking_xyz s1: +0.8 dB clean from the hole rule, +0.6 dB Severe from the mask rule on top
  # of it) raised the Severe ATE here (clean ATE fell a little): deterministic, walking_halfsphere
  # seeds 0, 1, 3, 4 mean 1.039 cm without them, 1.061 with the hole rule alone, 1.464 with
  # both; person_tracking s0 1.971, 5.059, 2.000 cm (docs/system.md, Configuration).
  occlusion_hole_radius_px: 0
  observation_depth_margin_m: 0.0

mp:
  scheduler:
    # On-Demand also segments when the last keyframe showed more than 1 % of its seeding grid
    # standing in front of the mapped surface outside every mask in force: a walker that left
    # the stale masks, which neither U_bar nor R_t registers (docs/system.md). With fresh masks
    # the share stays at or below 0.4 %; people_photo with YOLOv8n-seg went 1.68 -> 0.57 cm with
    # 26 instead of 28 calls.
    staleness_trigger: 0.01
    # The first 3 keyframes all segment. The first call may return nothing (the corrupted
    # prior's delay gives frame 0 no masks; a detector that answers late does the same), and
    # with the 15 % keyframe trigger the next On-Demand call may come keyframes later (the
    # demo clip: at frame 16), while walkers are seeded static. Deterministic, seeds 0, 1, 3, 4, Severe means, 0 -> 3:
    # walking_xyz 0.759 -> 0.481 cm, walking_halfsphere 0.952 -> 1.039, person_tracking s0
    # 2.638 -> 1.971 (docs/system.md, "The keyframe rule").
    warmup_keyframes: 3

mapping:
  # Real-time budget: 4 iterations a keyframe at half resolution.
  iterations: 4
  downscale: 2
  # At this budget, refining keyframe poses raised the ATE (docs/system.md); the offline
  # profile (configs/offline.yaml) turns it back on.
  refine_poses: false

system:
  # Deterministic runs model the concurrent runner's mapping budget on a 2-core machine:
  # there mapping sets the pace and the back-log rule leaves a keyframe 2.1-3.0 of its 4
  # iterations on average, 0.48-0.52 per frame since the previous keyframe (walking_xyz
  # s0/s3/s4: 2.50 / 3.04 / 3.00 iterations at a keyframe every 5.2 / 5.8 / 5.8 frames);
  # 0.55 maps 0.1-0.4 iterations a keyframe more than the concurrent runs. Unpaced, the
  # deterministic ATE ran 18 % above the concurrent one on walking_xyz, paced 1 %
  # (docs/system.md).
  deterministic_iterations_per_frame: 0.55
