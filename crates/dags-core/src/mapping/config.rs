//! Configuration of the Gaussian mapping back-end (`configs/mapping.yaml`): loss weights and
//! normalisation choices (SPEC, Mapping), Adam learning rates (3DGS defaults), the keyframe
//! window, iterations and resolution, densification / pruning thresholds and the backend.
//!
//! YAML through `serde_norway` like the other subsystem configs: unknown fields are errors and
//! every error names the source and the field.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, CoreResult};

/// Per-pixel weight of the photometric, depth and edge terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StaticWeighting {
    /// w(u) = 1 − M blended (the rasteriser's `static_weight`, stop-gradient): the method.
    Mp,
    /// w ≡ 1 (MP weighting off: the ablation).
    None,
    /// The hard-mask comparator (SPEC): w = 0 inside the keyframe's instance masks, 1
    /// elsewhere; no Gaussian is seeded inside a mask and the exported map keeps every
    /// Gaussian (M plays no part).
    HardMask,
}

/// What L_edge compares the rendered depth of keyframe j with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeDepthReference {
    /// The z of frame i's back-projected edge point moved into camera j (geometrically
    /// consistent between keyframes a few cm apart; the default).
    Transferred,
    /// D_i(u) itself, SPEC's formula read literally (equal to `transferred` only for
    /// a pure sideways / rotational motion).
    SensorI,
}

/// What L_edge's sum of Huber terms is divided by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeNormalisation {
    /// The pixel count of the rendered view, as L_pho (pixels off the edges add
    /// 0): the default. Per edge pixel this weighs λ4 / λ1 ≈ 330 times L_pho's pull, not the
    /// ≈ 10⁵ times a mean over the few thousand edge samples gives at 640×480, which cost
    /// 2.5 dB of held-out PSNR on `static` (docs/mapping.md).
    Pixels,
    /// The number of edge samples (SPEC's "mean over edge pixels", read literally).
    Samples,
}

/// How λ3 follows the keyframe's reliability 1 − R_t.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MpReliabilityRule {
    /// λ3 · (1 − R_t): an inconsistent keyframe (R_t → 1) regularises less.
    Scale,
    /// λ3 as it is.
    Constant,
}

/// L_G = λ1 L_pho + λ2 L_depth + λ3 L_MP + λ4 L_edge (SPEC, Mapping).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossConfig {
    pub pho: f64,
    pub depth: f64,
    pub mp: f64,
    pub edge: f64,
    pub mp_reliability: MpReliabilityRule,
    pub weighting: StaticWeighting,
    /// Under `mp` weighting, each keyframe remembers w(u) of its first render (after its
    /// own MP update and seeding) and its later renders use min(that, the current w). Without
    /// it, a pixel where that keyframe saw a person turns static once the person's Gaussians
    /// are carved or fuse towards static, and the background there learns the person.
    pub keyframe_weight_memory: bool,
    /// L_depth counts pixels with sensor depth and rendered alpha above this (SPEC: 0.5).
    pub depth_min_alpha: f64,
    /// Huber δ of L_edge (m).
    pub edge_huber_m: f64,
    pub edge_depth: EdgeDepthReference,
    pub edge_normalisation: EdgeNormalisation,
    /// Canny hysteresis thresholds (cv2 semantics, 3×3 Sobel) on the keyframe's grey image.
    pub canny_low: f64,
    pub canny_high: f64,
}

impl Default for LossConfig {
    fn default() -> Self {
        Self {
            pho: 0.9,
            depth: 0.1,
            mp: 500.0,
            edge: 300.0,
            mp_reliability: MpReliabilityRule::Scale,
            weighting: StaticWeighting::Mp,
            keyframe_weight_memory: true,
            depth_min_alpha: 0.5,
            edge_huber_m: 0.02,
            edge_depth: EdgeDepthReference::Transferred,
            edge_normalisation: EdgeNormalisation::Pixels,
            canny_low: 50.0,
            canny_high: 150.0,
        }
    }
}

/// Adam learning rates per parameter group and for keyframe poses. Means, rotation, SH bands
/// and poses take the 3DGS / issue defaults; SH DC (×4), opacity (×2) and log-scale (×10) are
/// faster, because a keyframe gets tens of iterations here instead of 3DGS's 30k (measured on
/// `static` 640×480: one keyframe view after 50 iterations, 25.6 dB at the 3DGS rates,
/// 31.0 dB at these; docs/mapping.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearningRates {
    /// Means, multiplied by the scene scale (the first keyframe's median depth, m).
    pub means: f64,
    pub sh_dc: f64,
    /// Higher SH bands: `sh_dc / sh_rest_divisor`.
    pub sh_rest_divisor: f64,
    pub opacity: f64,
    pub log_scale: f64,
    pub rotation: f64,
    /// Keyframe pose, rotation part φ (rad) and translation part ρ (m).
    pub pose_rotation: f64,
    pub pose_translation: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub epsilon: f64,
}

impl Default for LearningRates {
    fn default() -> Self {
        Self {
            means: 1.6e-4,
            sh_dc: 0.01,
            sh_rest_divisor: 20.0,
            opacity: 0.1,
            log_scale: 0.05,
            rotation: 1e-3,
            pose_rotation: 3e-3,
            pose_translation: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-15,
        }
    }
}

/// Which keyframes (of those still holding images) each keyframe's mapping step optimises.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindowConfig {
    /// The newest keyframes (the current one included).
    pub newest: usize,
    /// Besides, the older ones sharing most map points with the current keyframe.
    pub covisible: usize,
    /// Besides, random older ones (against forgetting).
    pub random: usize,
}

impl Default for WindowConfig {
    fn default() -> Self {
        Self {
            newest: 4,
            covisible: 2,
            random: 2,
        }
    }
}

/// 3DGS densification and pruning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DensifyConfig {
    /// Densify and prune after every this many keyframes (0 = never).
    pub every_keyframes: usize,
    /// Clone / split when the mean view-space positional gradient (NDC units, as 3DGS:
    /// ∂L/∂u · W/2, ∂L/∂v · H/2) reaches this.
    pub grad_threshold: f64,
    /// Clone when the largest scale is at most this fraction of the scene scale, else split.
    pub percent_dense: f64,
    /// A split makes this many children with scales divided by `split_scale_divisor`.
    pub split_children: usize,
    pub split_scale_divisor: f64,
    /// Prune when the opacity falls below this ...
    pub prune_opacity: f64,
    /// ... or the largest scale exceeds this fraction of the scene scale ...
    pub prune_world_scale: f64,
    /// ... or the 3σ screen radius exceeded this many pixels at mapping resolution.
    pub prune_screen_px: f64,
    /// Free-space carving (`densify::free_space_carve_mask`): at every keyframe, a Gaussian
    /// whose mean its sensor depth sees through by more than this (m) is removed when it is
    /// dynamic (M > τ) ...; 0 switches carving off.
    #[serde(alias = "carve_dynamic_margin_m")]
    pub carve_margin_m: f64,
    /// ... or when this many keyframes in a row saw through it, whatever its M (0: dynamic
    /// ones only).
    pub carve_free_space_views: u8,
}

impl Default for DensifyConfig {
    fn default() -> Self {
        Self {
            every_keyframes: 5,
            grad_threshold: 2e-4,
            percent_dense: 0.01,
            split_children: 2,
            split_scale_divisor: 1.6,
            prune_opacity: 0.005,
            prune_world_scale: 0.25,
            prune_screen_px: 120.0,
            carve_margin_m: 0.1,
            carve_free_space_views: 2,
        }
    }
}

/// Everything the mapping back-end reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MappingConfig {
    /// Optimisation iterations (one rendered view each) per keyframe.
    pub iterations: usize,
    /// Iterations of the closing refinement over every keyframe still holding images, run
    /// once at the end of a sequence (`MappingLoop::refine`; MonoGS's final refinement).
    pub final_iterations: usize,
    /// Mapping resolution: the image divided by this integer factor.
    pub downscale: usize,
    /// Refine the window's keyframe poses jointly (the first keyframe stays fixed).
    pub refine_poses: bool,
    /// Sort the Gaussians spatially (`GaussianMap::reorder`) every this many keyframes.
    pub reorder_every_keyframes: usize,
    /// Seed of the window's random keyframes and of split sampling.
    pub seed: u64,
    /// Rasteriser backend: `cpu`, `wgpu` or `auto`.
    pub backend: String,
    pub loss: LossConfig,
    pub lr: LearningRates,
    pub window: WindowConfig,
    pub densify: DensifyConfig,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            iterations: 40,
            final_iterations: 0,
            downscale: 1,
            refine_poses: true,
            reorder_every_keyframes: 10,
            seed: 0,
            backend: "cpu".into(),
            loss: LossConfig::default(),
            lr: LearningRates::default(),
            window: WindowConfig::default(),
            densify: DensifyConfig::default(),
        }
    }
}

fn invalid(field: &str, reason: String) -> CoreError {
    CoreError::InvalidParameter {
        what: format!("mapping config field `{field}`"),
        reason,
    }
}

fn non_negative(field: &str, v: f64) -> CoreResult<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be >= 0 and finite, got {v}")))
    }
}

fn positive(field: &str, v: f64) -> CoreResult<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be positive and finite, got {v}"),
        ))
    }
}

impl MappingConfig {
    /// Checks every value's range; errors name the field.
    pub fn validate(&self) -> CoreResult<()> {
        if !(1..=16).contains(&self.downscale) {
            return Err(invalid(
                "downscale",
                format!("must be in 1..=16, got {}", self.downscale),
            ));
        }
        if self.window.newest == 0 {
            return Err(invalid("window.newest", "must be at least 1".into()));
        }
        self.backend
            .parse::<crate::raster::BackendChoice>()
            .map_err(|e| invalid("backend", e.to_string()))?;
        let l = &self.loss;
        for (f, v) in [
            ("loss.pho", l.pho),
            ("loss.depth", l.depth),
            ("loss.mp", l.mp),
            ("loss.edge", l.edge),
        ] {
            non_negative(f, v)?;
        }
        if !(0.0..1.0).contains(&l.depth_min_alpha) {
            return Err(invalid(
                "loss.depth_min_alpha",
                format!("must be in [0, 1), got {}", l.depth_min_alpha),
            ));
        }
        positive("loss.edge_huber_m", l.edge_huber_m)?;
        non_negative("loss.canny_low", l.canny_low)?;
        non_negative("loss.canny_high", l.canny_high)?;
        let r = &self.lr;
        for (f, v) in [
            ("lr.means", r.means),
            ("lr.sh_dc", r.sh_dc),
            ("lr.opacity", r.opacity),
            ("lr.log_scale", r.log_scale),
            ("lr.rotation", r.rotation),
            ("lr.pose_rotation", r.pose_rotation),
            ("lr.pose_translation", r.pose_translation),
        ] {
            non_negative(f, v)?;
        }
        positive("lr.sh_rest_divisor", r.sh_rest_divisor)?;
        positive("lr.epsilon", r.epsilon)?;
        for (f, v) in [("lr.beta1", r.beta1), ("lr.beta2", r.beta2)] {
            if !(0.0..1.0).contains(&v) {
                return Err(invalid(f, format!("must be in [0, 1), got {v}")));
            }
        }
        let d = &self.densify;
        positive("densify.grad_threshold", d.grad_threshold)?;
        positive("densify.percent_dense", d.percent_dense)?;
        if !(2..=8).contains(&d.split_children) {
            return Err(invalid(
                "densify.split_children",
                format!("must be in 2..=8, got {}", d.split_children),
            ));
        }
        if !(d.split_scale_divisor.is_finite() && d.split_scale_divisor > 1.0) {
            return Err(invalid(
                "densify.split_scale_divisor",
                format!("must exceed 1, got {}", d.split_scale_divisor),
            ));
        }
        if !(0.0..1.0).contains(&d.prune_opacity) {
            return Err(invalid(
                "densify.prune_opacity",
                format!("must be in [0, 1), got {}", d.prune_opacity),
            ));
        }
        positive("densify.prune_world_scale", d.prune_world_scale)?;
        positive("densify.prune_screen_px", d.prune_screen_px)?;
        non_negative("densify.carve_margin_m", d.carve_margin_m)?;
        Ok(())
    }

    /// Parses YAML text (missing fields keep the defaults) and validates it; `origin` names
    /// the source in errors.
    pub fn from_yaml_str(text: &str, origin: &str) -> CoreResult<Self> {
        let cfg: MappingConfig = crate::config_io::parse_yaml(text, "mapping config", origin)?;
        cfg.validate().map_err(|e| CoreError::InvalidParameter {
            what: format!("mapping config {origin}"),
            reason: e.to_string(),
        })?;
        Ok(cfg)
    }

    /// Reads and validates a YAML file such as `configs/mapping.yaml`.
    pub fn from_yaml_file(path: impl AsRef<Path>) -> CoreResult<Self> {
        let (text, origin) = crate::config_io::read_yaml_file(path.as_ref(), "mapping config")?;
        Self::from_yaml_str(&text, &origin)
    }

    /// The configuration as YAML text (all fields).
    pub fn to_yaml_string(&self) -> CoreResult<String> {
        crate::config_io::to_yaml(self, "mapping config")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_yaml_equals_the_defaults() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/mapping.yaml");
        assert_eq!(
            MappingConfig::from_yaml_file(path).unwrap(),
            MappingConfig::default()
        );
    }

    #[test]
    fn errors_name_the_source_and_field() {
        let e = MappingConfig::from_yaml_str("downscale: 0\n", "x.yaml").unwrap_err();
        let s = e.to_string();
        assert!(s.contains("x.yaml") && s.contains("downscale"), "{s}");
        let e = MappingConfig::from_yaml_str("loss: {weighting: soft}\n", "y").unwrap_err();
        assert!(e.to_string().contains("soft"), "{e}");
        let e = MappingConfig::from_yaml_str("lr: {beta1: 1.0}\n", "z").unwrap_err();
        assert!(e.to_string().contains("lr.beta1"), "{e}");
        assert!(MappingConfig::from_yaml_str("backend: tpu\n", "b").is_err());
        assert!(MappingConfig::from_yaml_str("itterations: 3\n", "c").is_err());
    }
}
