# Motion-probability engine and semantic-on-demand scheduler (paper §A, §B; SPEC, Motion
# probability). Every value is counted in keyframes where it is a count. Loaded by
# dags_core::mp::MpConfig (Rust) and dags_slam.mp.MpConfig (Python); missing fields keep these
# defaults, unknown fields are an error.

association:
  radius_level0_px: 3.0      # r_0, level-0 px (SPEC, proposed)
  level_scale: 1.2           # r_s = r_0 * 1.2^s, the ORB pyramid factor (SPEC, proposed)
  num_levels: 8              # pyramid levels of the tracker (SPEC Tracking, proposed)
  kernel_sigma_ratio: 0.5    # sigma_s = r_s / 2 of the weight exp(-d^2 / 2 sigma_s^2) (SPEC, proposed)
  grid_cell_px: 4.0          # spatial-hash cell side, performance only (proposed)
  same_instance: false       # true: N(G) only from the features on the Gaussian's side of the instance masks
                             # (inside its mask / outside every mask); false: every feature within r_s (SPEC).
                             # dags-slam map, walking_xyz s1 120 frames: clean 29.46 -> 29.78 dB static PSNR,
                             # Severe 23.82 -> 23.27 (a corrupted mask puts features on the wrong side): off

semantic:
  person: 1.0                # mu(person) (SPEC, proposed)
  animal: 0.9                # mu of COCO ids 14-23 (SPEC, proposed)
  vehicle: 0.7               # mu of COCO ids 1-8 (SPEC, proposed)
  hand_held: 0.5             # mu of hand-held objects, see mp::classes (SPEC, proposed)
  chair: 0.3                 # mu(chair) (SPEC, proposed)
  furniture: 0.1             # mu of furniture / fixtures / appliances (SPEC, proposed)
  background: 0.05           # mu(bg) outside every mask (SPEC, proposed)
  unknown_class: 0.05        # mu of class -1 instances = mu(bg) (SPEC, proposed)
  background_confidence: 0.1 # c_bg, Gamma_ins outside masks and for class -1 (SPEC, proposed)
  class_overrides: {}        # per-class mu by COCO name, e.g. {dog: 0.95} (proposed)

geometric:
  lambda: 2.0                # e_ub = max(mu_e + lambda sigma_e, e_min) (SPEC, proposed)
  e_min_px: 2.5              # e_min, px (SPEC, proposed)
  mean_rule_sigma_px: 0.5    # use the instance-mean error when sigma_e < 0.5 px (SPEC)
  sigma_g_px: 1.0            # Gamma_geo = exp(-sigma_e,k / sigma_g) (SPEC, proposed)

fusion: fusion               # fusion | ins_only (K = 0) | geo_only (K = 1) (paper Ablation II)
featureless: instance_fused  # visible Gaussian without features inside a mask: mp_ins (SPEC, K = 0) |
                             # instance_fused (proposed: instance-level fusion; scenario test, docs/mp.md)

temporal:
  mode: adaptive             # instant | fixed | adaptive (paper Ablation I)
  fixed_alpha: 0.3           # alpha of the fixed-alpha ablation, about (alpha_min + alpha_max)/2 (proposed)
  alpha_min: 0.05            # (SPEC, proposed)
  alpha_max: 0.6             # (SPEC, proposed)
  lambda_u: 1.0              # weight of Var(M_p) in U (SPEC, proposed)
  sigma_c_px: 1.0            # C = exp(-sigma_e,G / sigma_c) (SPEC, proposed)
  epsilon: 1.0e-6            # epsilon of the entropy (SPEC, proposed)
  uncertainty_norm: spec_max # spec_max (U / (ln 2 + lambda_u/4), SPEC deviation) | frame_minmax (paper)
  rho_applies_to_fixed: true # alpha' = rho alpha also for the fixed-alpha ablation (proposed)
  initial_motion_prob: 0.05  # M of a new Gaussian = mu(bg) (proposed)

labels:
  tau_floor: 0.5             # tau = max(median M over visible, 0.5) (paper)

scheduler:
  policy: on_demand          # always | fixed_n | on_demand (paper Ablation III)
  w_u: 0.5                   # S = w_u U_bar + w_r R_t (SPEC, proposed)
  w_r: 0.5                   # (SPEC, proposed)
  theta: 0.35                # segment when S > theta (SPEC, proposed)
  n_max: 10                  # or when >= N_max keyframes since the last refresh (SPEC, proposed)
  fixed_interval: 10         # N of Fixed-N, keyframes (paper Ablation III)
  rho: 0.5                   # alpha' = rho alpha when the prior was not refreshed (SPEC, proposed)
  e_ref_px: 4.0              # R_t = clip(e_bar / e_ref, 0, 1) (SPEC Tracking, proposed)
  staleness_trigger: 0.0     # On-Demand also segments when the last keyframe's uncovered in-front
                             # share exceeds this (0 = off, the paper's rule; docs/system.md)
  warmup_keyframes: 0        # On-Demand / Fixed-N segment each of the first this many keyframes
                             # (0 or 1 = only the first, the paper's rule; docs/system.md)
