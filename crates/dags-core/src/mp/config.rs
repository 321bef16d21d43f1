//! Configuration of the motion-probability engine and the semantic-on-demand scheduler, with the
//! defaults of SPEC (Motion probability) and the paper's ablation switches. `configs/mp.yaml`
//! holds the same values with a source comment per value; a test checks that the two agree.
//!
//! YAML parsing uses `serde_norway` (a maintained fork of serde_yaml); unknown fields are
//! rejected and every error names the offending field (`temporal.alpha_min: …`).

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::classes::{coco_group, coco_id, coco_name, MotionGroup};
use crate::error::{CoreError, CoreResult};

/// Everything the MP engine and scheduler read; nested by subsystem step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpConfig {
    pub association: AssociationConfig,
    pub semantic: SemanticConfig,
    pub geometric: GeometricConfig,
    /// Which cue the instantaneous observation uses (paper Ablation II).
    pub fusion: FusionMode,
    /// Observation of a visible Gaussian with no associated feature inside an instance.
    pub featureless: FeaturelessRule,
    pub temporal: TemporalConfig,
    pub labels: LabelConfig,
    pub scheduler: SchedulerConfig,
}

/// Gaussian–feature association over the pyramid: r_s = r_0·f^s, σ_s = k·r_s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AssociationConfig {
    /// r_0, level-0 pixels.
    pub radius_level0_px: f32,
    /// Pyramid scale factor f.
    pub level_scale: f32,
    /// Number of pyramid levels; features with a higher level are rejected.
    pub num_levels: u8,
    /// σ_s / r_s of the association kernel exp(−d²/2σ_s²).
    pub kernel_sigma_ratio: f32,
    /// Side of the spatial-hash cells, level-0 pixels (performance only).
    pub grid_cell_px: f32,
    /// N(G) holds only the features on the Gaussian's side of the instance masks: inside the
    /// mask its projected mean falls in, the features in that mask; outside every mask, the
    /// features outside them. false: every feature within r_s (SPEC), so the background just
    /// outside a silhouette averages in the person's M_p.
    pub same_instance: bool,
}

/// MP_ins: class-to-motion prior table and semantic confidences.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SemanticConfig {
    pub person: f32,
    pub animal: f32,
    pub vehicle: f32,
    pub hand_held: f32,
    pub chair: f32,
    pub furniture: f32,
    /// μ(bg): outside every mask.
    pub background: f32,
    /// μ of class −1 instances (movers no COCO class names).
    pub unknown_class: f32,
    /// Γ_ins outside every mask (c_bg); also used for class −1 instances, whose semantic
    /// prior is the background's.
    pub background_confidence: f32,
    /// Per-class μ by COCO class name, replacing the group value.
    pub class_overrides: BTreeMap<String, f32>,
}

/// MP_geo: per-instance normalisation of the reprojection error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeometricConfig {
    /// λ in e_ub = max(μ_e + λσ_e, e_min).
    pub lambda: f32,
    /// e_min, pixels.
    pub e_min_px: f32,
    /// Below this σ_e (pixels) every feature of the instance takes the instance-mean error.
    pub mean_rule_sigma_px: f32,
    /// σ_g of Γ_geo = exp(−σ_e,k / σ_g), pixels.
    pub sigma_g_px: f32,
}

/// Fusion ablation (paper Ablation II).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FusionMode {
    /// K = Γ_geo / (Γ_ins + Γ_geo).
    Fusion,
    /// K = 0.
    InsOnly,
    /// K = 1.
    GeoOnly,
}

/// What a visible Gaussian without associated features observes inside an instance mask
/// (see [`super::observation::instance_motion`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeaturelessRule {
    /// SPEC: MP_ins at the projected pixel (K = 0).
    MpIns,
    /// Proposed: the instance-level fusion of MP_ins with the instance's mean MP_geo.
    InstanceFused,
}

/// Temporal update rule (paper Ablation I).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TemporalMode {
    /// M ← M̂.
    Instant,
    /// M ← (1 − α) M + α M̂ with α = `fixed_alpha`.
    Fixed,
    /// α from uncertainty and geometric consistency (Eq. alpha_rule).
    Adaptive,
}

/// Normalisation of the uncertainty U to Ũ ∈ [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UncertaintyNorm {
    /// Ũ = U / U_max, U_max = ln 2 + λ_u/4 (SPEC deviation).
    SpecMax,
    /// Per-frame min–max over visible Gaussians (the paper's text).
    FrameMinmax,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TemporalConfig {
    pub mode: TemporalMode,
    /// α of the fixed-α ablation.
    pub fixed_alpha: f32,
    pub alpha_min: f32,
    pub alpha_max: f32,
    /// λ_u, weight of Var(M_p) in U.
    pub lambda_u: f32,
    /// σ_c of C = exp(−σ_e,G / σ_c), pixels.
    pub sigma_c_px: f32,
    /// ε inside the entropy's logarithms.
    pub epsilon: f32,
    pub uncertainty_norm: UncertaintyNorm,
    /// Apply α' = ρα (scheduler coupling) also in fixed-α mode.
    pub rho_applies_to_fixed: bool,
    /// M of a Gaussian before its first observation.
    pub initial_motion_prob: f32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LabelConfig {
    /// Lower bound of τ = max(median M, floor).
    pub tau_floor: f32,
}

/// Scheduler policy (paper Ablation III).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SchedulerPolicy {
    /// Segment at every keyframe.
    Always,
    /// Segment every `fixed_interval` keyframes.
    FixedN,
    /// Segment when S > θ or Δt ≥ N_max.
    OnDemand,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SchedulerConfig {
    pub policy: SchedulerPolicy,
    pub w_u: f32,
    pub w_r: f32,
    /// θ, trigger threshold on S.
    pub theta: f32,
    /// N_max, keyframes.
    pub n_max: u32,
    /// N of the Fixed-N policy, keyframes.
    pub fixed_interval: u32,
    /// ρ of α' = ρα when the prior was not refreshed.
    pub rho: f32,
    /// e_ref of R_t = clip(ē / e_ref, 0, 1), pixels (tracking computes R_t with it).
    pub e_ref_px: f32,
    /// On-Demand also segments when the last MP update's uncovered in-front share exceeds this
    /// (0: off, the paper's rule; [`super::scheduler`]).
    pub staleness_trigger: f32,
    /// On-Demand and Fixed-N segment each of the first this many keyframes (0 or 1: only the
    /// first, the paper's rule; [`super::scheduler`]).
    pub warmup_keyframes: u32,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            radius_level0_px: 3.0,
            level_scale: 1.2,
            num_levels: 8,
            kernel_sigma_ratio: 0.5,
            grid_cell_px: 4.0,
            same_instance: false,
        }
    }
}

impl Default for SemanticConfig {
    fn default() -> Self {
        Self {
            person: 1.0,
            animal: 0.9,
            vehicle: 0.7,
            hand_held: 0.5,
            chair: 0.3,
            furniture: 0.1,
            background: 0.05,
            unknown_class: 0.05,
            background_confidence: 0.1,
            class_overrides: BTreeMap::new(),
        }
    }
}

impl Default for GeometricConfig {
    fn default() -> Self {
        Self {
            lambda: 2.0,
            e_min_px: 2.5,
            mean_rule_sigma_px: 0.5,
            sigma_g_px: 1.0,
        }
    }
}

impl Default for TemporalConfig {
    fn default() -> Self {
        Self {
            mode: TemporalMode::Adaptive,
            fixed_alpha: 0.3,
            alpha_min: 0.05,
            alpha_max: 0.6,
            lambda_u: 1.0,
            sigma_c_px: 1.0,
            epsilon: 1e-6,
            uncertainty_norm: UncertaintyNorm::SpecMax,
            rho_applies_to_fixed: true,
            initial_motion_prob: 0.05,
        }
    }
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self { tau_floor: 0.5 }
    }
}

impl Default for SchedulerConfig {
    fn default() -> Self {
        Self {
            policy: SchedulerPolicy::OnDemand,
            w_u: 0.5,
            w_r: 0.5,
            theta: 0.35,
            n_max: 10,
            fixed_interval: 10,
            rho: 0.5,
            e_ref_px: 4.0,
            staleness_trigger: 0.0,
            warmup_keyframes: 0,
        }
    }
}

impl Default for MpConfig {
    fn default() -> Self {
        Self {
            association: AssociationConfig::default(),
            semantic: SemanticConfig::default(),
            geometric: GeometricConfig::default(),
            fusion: FusionMode::Fusion,
            featureless: FeaturelessRule::InstanceFused,
            temporal: TemporalConfig::default(),
            labels: LabelConfig::default(),
            scheduler: SchedulerConfig::default(),
        }
    }
}

fn invalid(field: &str, reason: impl Into<String>) -> CoreError {
    CoreError::InvalidParameter {
        what: format!("mp config field `{field}`"),
        reason: reason.into(),
    }
}

fn check_range(field: &str, value: f32, lo: f32, hi: f32) -> CoreResult<()> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(invalid(field, format!("{value} is outside [{lo}, {hi}]")))
    }
}

fn check_positive(field: &str, value: f32) -> CoreResult<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("{value} must be finite and > 0")))
    }
}

impl SemanticConfig {
    /// μ(cls) for a 0-based COCO class id; class −1 and ids outside the table take
    /// `unknown_class`.
    pub fn class_prior(&self, class_id: i32) -> f32 {
        if let Some(name) = coco_name(class_id) {
            if let Some(mu) = self.class_overrides.get(name) {
                return *mu;
            }
        }
        match coco_group(class_id) {
            Some(group) => self.group_prior(group),
            None => self.unknown_class,
        }
    }

    /// μ of a motion group.
    pub fn group_prior(&self, group: MotionGroup) -> f32 {
        match group {
            MotionGroup::Person => self.person,
            MotionGroup::Animal => self.animal,
            MotionGroup::Vehicle => self.vehicle,
            MotionGroup::HandHeld => self.hand_held,
            MotionGroup::Chair => self.chair,
            MotionGroup::Furniture => self.furniture,
        }
    }
}

impl MpConfig {
    /// Parses YAML text (a partial document keeps the defaults for missing fields) and
    /// validates it. `origin` names the source in error messages.
    pub fn from_yaml_str(text: &str, origin: &str) -> CoreResult<Self> {
        let cfg: MpConfig = crate::config_io::parse_yaml(text, "mp config", origin)?;
        // Range errors name the source too: `invalid mp config <origin>: field `x`: …`.
        cfg.validate().map_err(|e| match e {
            CoreError::InvalidParameter { what, reason } => CoreError::InvalidParameter {
                what: format!("mp config {origin}"),
                reason: format!("{}: {reason}", what.trim_start_matches("mp config ")),
            },
            other => other,
        })?;
        Ok(cfg)
    }

    /// Reads and validates a YAML file such as `configs/mp.yaml`.
    pub fn from_yaml_file(path: impl AsRef<Path>) -> CoreResult<Self> {
        let (text, origin) = crate::config_io::read_yaml_file(path.as_ref(), "mp config")?;
        Self::from_yaml_str(&text, &origin)
    }

    /// The configuration as YAML text (all fields).
    pub fn to_yaml_string(&self) -> CoreResult<String> {
        crate::config_io::to_yaml(self, "mp config")
    }

    /// Checks every value's range; errors name the field.
    pub fn validate(&self) -> CoreResult<()> {
        let a = &self.association;
        check_positive("association.radius_level0_px", a.radius_level0_px)?;
        check_range("association.level_scale", a.level_scale, 1.0, 4.0)?;
        if a.num_levels == 0 || a.num_levels > 32 {
            return Err(invalid(
                "association.num_levels",
                format!("{} is outside [1, 32]", a.num_levels),
            ));
        }
        check_positive("association.kernel_sigma_ratio", a.kernel_sigma_ratio)?;
        check_range("association.grid_cell_px", a.grid_cell_px, 0.5, 1024.0)?;
        let s = &self.semantic;
        for (field, v) in [
            ("semantic.person", s.person),
            ("semantic.animal", s.animal),
            ("semantic.vehicle", s.vehicle),
            ("semantic.hand_held", s.hand_held),
            ("semantic.chair", s.chair),
            ("semantic.furniture", s.furniture),
            ("semantic.background", s.background),
            ("semantic.unknown_class", s.unknown_class),
        ] {
            check_range(field, v, 0.0, 1.0)?;
        }
        check_positive("semantic.background_confidence", s.background_confidence)?;
        check_range(
            "semantic.background_confidence",
            s.background_confidence,
            0.0,
            1.0,
        )?;
        for (name, v) in &s.class_overrides {
            if coco_id(name).is_none() {
                return Err(invalid(
                    &format!("semantic.class_overrides.{name}"),
                    "not a COCO class name (see mp::classes::COCO_CLASS_NAMES)",
                ));
            }
            check_range(&format!("semantic.class_overrides.{name}"), *v, 0.0, 1.0)?;
        }
        let g = &self.geometric;
        check_range("geometric.lambda", g.lambda, 0.0, 100.0)?;
        check_positive("geometric.e_min_px", g.e_min_px)?;
        check_range(
            "geometric.mean_rule_sigma_px",
            g.mean_rule_sigma_px,
            0.0,
            1e6,
        )?;
        check_positive("geometric.sigma_g_px", g.sigma_g_px)?;
        let t = &self.temporal;
        check_range("temporal.alpha_min", t.alpha_min, 0.0, 1.0)?;
        check_range("temporal.alpha_max", t.alpha_max, t.alpha_min, 1.0)?;
        check_range("temporal.fixed_alpha", t.fixed_alpha, 0.0, 1.0)?;
        check_range("temporal.lambda_u", t.lambda_u, 0.0, 1e6)?;
        check_positive("temporal.sigma_c_px", t.sigma_c_px)?;
        check_range("temporal.epsilon", t.epsilon, 0.0, 0.1)?;
        check_range(
            "temporal.initial_motion_prob",
            t.initial_motion_prob,
            0.0,
            1.0,
        )?;
        check_range("labels.tau_floor", self.labels.tau_floor, 0.0, 1.0)?;
        let c = &self.scheduler;
        check_range("scheduler.w_u", c.w_u, 0.0, 1.0)?;
        check_range("scheduler.w_r", c.w_r, 0.0, 1.0)?;
        check_range("scheduler.theta", c.theta, 0.0, 1.0)?;
        check_range("scheduler.staleness_trigger", c.staleness_trigger, 0.0, 1.0)?;
        check_range("scheduler.rho", c.rho, 0.0, 1.0)?;
        check_positive("scheduler.e_ref_px", c.e_ref_px)?;
        if c.n_max == 0 {
            return Err(invalid("scheduler.n_max", "must be ≥ 1 keyframe"));
        }
        if c.fixed_interval == 0 {
            return Err(invalid("scheduler.fixed_interval", "must be ≥ 1 keyframe"));
        }
        Ok(())
    }

    /// r_s, σ_s for pyramid level s (level-0 pixels).
    pub fn level_radius(&self, level: u8) -> (f32, f32) {
        let a = &self.association;
        let r = a.radius_level0_px * a.level_scale.powi(i32::from(level));
        (r, r * a.kernel_sigma_ratio)
    }

    /// [`Self::level_radius`] of every level 0..num_levels (index = level).
    pub fn level_radii(&self) -> Vec<(f32, f32)> {
        (0..self.association.num_levels)
            .map(|s| self.level_radius(s))
            .collect()
    }

    /// U_max = ln 2 + λ_u / 4: the largest entropy plus the largest variance of values in [0, 1].
    pub fn uncertainty_max(&self) -> f32 {
        std::f32::consts::LN_2 + self.temporal.lambda_u / 4.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo_yaml() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/mp.yaml")
    }

    #[test]
    fn yaml_file_equals_default_and_lists_every_field() {
        let path = repo_yaml();
        let cfg = MpConfig::from_yaml_file(&path).unwrap();
        assert_eq!(cfg, MpConfig::default());
        // Completeness: the file spells out every field the struct has (defaults are not
        // silently filled in).
        let text = std::fs::read_to_string(&path).unwrap();
        let file: serde_norway::Value = serde_norway::from_str(&text).unwrap();
        let full: serde_norway::Value = serde_norway::to_value(MpConfig::default()).unwrap();
        fn keys(v: &serde_norway::Value, prefix: &str, out: &mut Vec<String>) {
            if let serde_norway::Value::Mapping(m) = v {
                for (k, v) in m {
                    let k = format!("{prefix}{}", k.as_str().unwrap_or("?"));
                    keys(v, &format!("{k}."), out);
                    out.push(k);
                }
            }
        }
        let (mut a, mut b) = (vec![], vec![]);
        keys(&file, "", &mut a);
        keys(&full, "", &mut b);
        a.sort();
        b.sort();
        assert_eq!(a, b);
    }

    #[test]
    fn yaml_errors_name_the_field() {
        let err = MpConfig::from_yaml_str("temporal:\n  alpha_mn: 0.1\n", "test").unwrap_err();
        assert!(err.to_string().contains("alpha_mn"), "{err}");
        let err = MpConfig::from_yaml_str("temporal:\n  alpha_min: high\n", "test").unwrap_err();
        assert!(err.to_string().contains("alpha_min"), "{err}");
        let err = MpConfig::from_yaml_str("temporal:\n  alpha_min: 0.9\n", "test").unwrap_err();
        assert!(err.to_string().contains("temporal.alpha_max"), "{err}");
        let err = MpConfig::from_yaml_str("semantic:\n  class_overrides: {persn: 1.0}\n", "t")
            .unwrap_err();
        assert!(err.to_string().contains("persn"), "{err}");
        let err = MpConfig::from_yaml_str("fusion: both\n", "test").unwrap_err();
        assert!(err.to_string().contains("fusion"), "{err}");
        let err = MpConfig::from_yaml_file("/nonexistent/mp.yaml").unwrap_err();
        assert!(err.to_string().contains("/nonexistent/mp.yaml"), "{err}");
    }

    #[test]
    fn yaml_round_trip_and_partial_override() {
        let mut cfg = MpConfig::default();
        cfg.scheduler.policy = SchedulerPolicy::FixedN;
        cfg.semantic.class_overrides.insert("dog".into(), 0.2);
        let text = cfg.to_yaml_string().unwrap();
        assert_eq!(MpConfig::from_yaml_str(&text, "rt").unwrap(), cfg);
        let partial = MpConfig::from_yaml_str("temporal:\n  mode: instant\n", "p").unwrap();
        assert_eq!(partial.temporal.mode, TemporalMode::Instant);
        assert_eq!(partial.temporal.alpha_max, 0.6);
    }

    #[test]
    fn class_prior_mu_table() {
        let s = SemanticConfig::default();
        assert_eq!(s.class_prior(0), 1.0); // person
        assert_eq!(s.class_prior(16), 0.9); // dog
        assert_eq!(s.class_prior(2), 0.7); // car
        assert_eq!(s.class_prior(41), 0.5); // cup
        assert_eq!(s.class_prior(56), 0.3); // chair
        assert_eq!(s.class_prior(57), 0.1); // couch
        assert_eq!(s.class_prior(-1), 0.05);
        let mut s = s;
        s.class_overrides.insert("dog".into(), 0.25);
        assert_eq!(s.class_prior(16), 0.25);
    }

    #[test]
    fn level_radius_and_uncertainty_max() {
        let cfg = MpConfig::default();
        let (r, s) = cfg.level_radius(2);
        assert!((r - 3.0 * 1.44).abs() < 1e-6 && (s - 1.5 * 1.44).abs() < 1e-6);
        assert!((cfg.uncertainty_max() - (std::f32::consts::LN_2 + 0.25)).abs() < 1e-6);
    }
}
