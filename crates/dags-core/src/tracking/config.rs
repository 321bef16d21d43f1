//! Tracking configuration: every default of `configs/tracking.yaml` (SPEC, Tracking; values
//! marked there as paper / SPEC / proposed), settable by dotted name so the Python side can
//! pass a flattened YAML file without a YAML parser in the engine.

use super::epipolar::EpipolarConfig;
use super::features::OrbConfig;
use super::matching::MatchConfig;
use super::pose::PoseConfig;
use super::subpixel::SubpixelConfig;
use crate::error::{CoreError, CoreResult};

/// Keyframe policy and map window (proposed; ORB-SLAM-like).
#[derive(Debug, Clone, PartialEq)]
pub struct KeyframeConfig {
    /// New keyframe when the camera moved this far from the last keyframe (m).
    pub max_translation_m: f64,
    /// ... or turned this much (degrees).
    pub max_rotation_deg: f64,
    /// ... or when the frame tracks fewer than this share of the last keyframe's map points
    /// (covisibility).
    pub min_tracked_ratio: f64,
    /// ... or after this many frames.
    pub max_frames: usize,
    /// Map points whose last keyframe is within this many keyframes form the local map.
    pub local_window: usize,
    /// Keyframes kept for relocalisation.
    pub max_keyframes: usize,
}

impl Default for KeyframeConfig {
    fn default() -> Self {
        Self {
            max_translation_m: 0.05,
            max_rotation_deg: 5.0,
            min_tracked_ratio: 0.3,
            max_frames: 20,
            local_window: 6,
            max_keyframes: 200,
        }
    }
}

/// Everything the tracker needs.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingConfig {
    pub orb: OrbConfig,
    pub matching: MatchConfig,
    pub pose: PoseConfig,
    pub epipolar: EpipolarConfig,
    pub keyframe: KeyframeConfig,
    /// A pose whose inlier support Σ (1 − MP) is below this is not accepted: the frame is lost
    /// (proposed 20).
    pub min_inliers: usize,
    /// Inlier support Σ (1 − MP) a relocalisation needs, in RANSAC and after LM (proposed 40).
    pub min_relocalisation_inliers: usize,
    /// After LM, a relocalisation counts only the inliers it sees within this angle of the
    /// direction the matched keyframe saw them from (ORB-SLAM's viewing-angle test: 60°).
    pub max_view_angle_deg: f64,
    /// Sensor depth accepted for map points and depth residuals (m).
    pub depth_min_m: f64,
    pub depth_max_m: f64,
    /// A keypoint's MP prior is the maximum of the prior image over the FAST circle of this
    /// radius (level-0 px at octave 0, × scale_factor^octave) around it, not only at its centre:
    /// FAST decides from that circle, so a corner whose circle reaches onto a mover's silhouette
    /// is made by the mover (proposed: 3, the FAST-9 circle; 0 = the centre pixel only).
    pub prior_support_radius_px: f64,
    pub subpixel: SubpixelConfig,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            orb: OrbConfig::default(),
            matching: MatchConfig::default(),
            pose: PoseConfig::default(),
            epipolar: EpipolarConfig::default(),
            keyframe: KeyframeConfig::default(),
            min_inliers: 20,
            min_relocalisation_inliers: 40,
            max_view_angle_deg: 60.0,
            depth_min_m: 0.1,
            depth_max_m: 8.0,
            prior_support_radius_px: 3.0,
            subpixel: SubpixelConfig::default(),
        }
    }
}

fn invalid(name: &str, reason: &str) -> CoreError {
    CoreError::InvalidParameter {
        what: format!("tracking config `{name}`"),
        reason: reason.to_string(),
    }
}

fn as_count(name: &str, v: f64) -> CoreResult<usize> {
    if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v < 1e9 {
        Ok(v as usize)
    } else {
        Err(invalid(
            name,
            &format!("expected a non-negative integer, got {v}"),
        ))
    }
}

fn as_bool(name: &str, v: f64) -> CoreResult<bool> {
    match v {
        0.0 => Ok(false),
        1.0 => Ok(true),
        _ => Err(invalid(name, &format!("expected true/false, got {v}"))),
    }
}

fn as_real(name: &str, v: f64) -> CoreResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(name, "not a finite number"))
    }
}

impl TrackingConfig {
    /// Dotted names accepted by [`set`](Self::set), as in `configs/tracking.yaml`.
    pub const FIELDS: &'static [&'static str] = &[
        "orb.n_features",
        "orb.n_levels",
        "orb.scale_factor",
        "orb.ini_fast_threshold",
        "orb.min_fast_threshold",
        "matching.max_distance",
        "matching.ratio",
        "matching.guided_radius",
        "matching.max_octave_diff",
        "pose.sigma_px",
        "pose.aligned_sigma_px",
        "pose.depth_sigma_coeff",
        "pose.depth_sigma_min",
        "pose.use_depth",
        "pose.use_motion_prob",
        "pose.tau_min",
        "pose.rounds",
        "pose.iterations",
        "pose.ransac_iterations",
        "pose.ransac_threshold_px",
        "pose.e_ref_px",
        "epipolar.threshold_px",
        "epipolar.min_baseline_m",
        "epipolar.ransac_iterations",
        "epipolar.ransac_threshold_px",
        "keyframe.max_translation_m",
        "keyframe.max_rotation_deg",
        "keyframe.min_tracked_ratio",
        "keyframe.max_frames",
        "keyframe.local_window",
        "keyframe.max_keyframes",
        "min_inliers",
        "min_relocalisation_inliers",
        "max_view_angle_deg",
        "depth_min_m",
        "depth_max_m",
        "prior_support_radius_px",
        "subpixel.enabled",
        "subpixel.max_iterations",
        "subpixel.max_shift_px",
        "subpixel.min_zncc",
        "subpixel.min_eigen_ratio",
    ];

    /// Sets one field by dotted name (booleans as 0/1); unknown names are an error.
    pub fn set(&mut self, name: &str, v: f64) -> CoreResult<()> {
        match name {
            "orb.n_features" => self.orb.n_features = as_count(name, v)?,
            "orb.n_levels" => self.orb.n_levels = as_count(name, v)?,
            "orb.scale_factor" => self.orb.scale_factor = as_real(name, v)? as f32,
            "orb.ini_fast_threshold" => self.orb.ini_fast_threshold = as_real(name, v)? as f32,
            "orb.min_fast_threshold" => self.orb.min_fast_threshold = as_real(name, v)? as f32,
            "matching.max_distance" => self.matching.max_distance = as_count(name, v)? as u32,
            "matching.ratio" => self.matching.ratio = as_real(name, v)? as f32,
            "matching.guided_radius" => self.matching.guided_radius = as_real(name, v)? as f32,
            "matching.max_octave_diff" => {
                self.matching.max_octave_diff = as_count(name, v)?.min(255) as u8
            }
            "pose.sigma_px" => self.pose.sigma_px = as_real(name, v)?,
            "pose.aligned_sigma_px" => self.pose.aligned_sigma_px = as_real(name, v)?,
            "pose.depth_sigma_coeff" => self.pose.depth_sigma_coeff = as_real(name, v)?,
            "pose.depth_sigma_min" => self.pose.depth_sigma_min = as_real(name, v)?,
            "pose.use_depth" => self.pose.use_depth = as_bool(name, v)?,
            "pose.use_motion_prob" => self.pose.use_motion_prob = as_bool(name, v)?,
            "pose.tau_min" => self.pose.tau_min = as_real(name, v)?,
            "pose.rounds" => self.pose.rounds = as_count(name, v)?,
            "pose.iterations" => self.pose.iterations = as_count(name, v)?,
            "pose.ransac_iterations" => self.pose.ransac_iterations = as_count(name, v)?,
            "pose.ransac_threshold_px" => self.pose.ransac_threshold_px = as_real(name, v)?,
            "pose.e_ref_px" => self.pose.e_ref_px = as_real(name, v)?,
            "epipolar.threshold_px" => self.epipolar.threshold_px = as_real(name, v)?,
            "epipolar.min_baseline_m" => self.epipolar.min_baseline_m = as_real(name, v)?,
            "epipolar.ransac_iterations" => self.epipolar.ransac_iterations = as_count(name, v)?,
            "epipolar.ransac_threshold_px" => self.epipolar.ransac_threshold_px = as_real(name, v)?,
            "keyframe.max_translation_m" => self.keyframe.max_translation_m = as_real(name, v)?,
            "keyframe.max_rotation_deg" => self.keyframe.max_rotation_deg = as_real(name, v)?,
            "keyframe.min_tracked_ratio" => self.keyframe.min_tracked_ratio = as_real(name, v)?,
            "keyframe.max_frames" => self.keyframe.max_frames = as_count(name, v)?,
            "keyframe.local_window" => self.keyframe.local_window = as_count(name, v)?,
            "keyframe.max_keyframes" => self.keyframe.max_keyframes = as_count(name, v)?,
            "min_inliers" => self.min_inliers = as_count(name, v)?,
            "min_relocalisation_inliers" => self.min_relocalisation_inliers = as_count(name, v)?,
            "max_view_angle_deg" => self.max_view_angle_deg = as_real(name, v)?,
            "depth_min_m" => self.depth_min_m = as_real(name, v)?,
            "depth_max_m" => self.depth_max_m = as_real(name, v)?,
            "prior_support_radius_px" => self.prior_support_radius_px = as_real(name, v)?,
            "subpixel.enabled" => self.subpixel.enabled = as_bool(name, v)?,
            "subpixel.max_iterations" => self.subpixel.max_iterations = as_count(name, v)?,
            "subpixel.max_shift_px" => self.subpixel.max_shift_px = as_real(name, v)?,
            "subpixel.min_zncc" => self.subpixel.min_zncc = as_real(name, v)?,
            "subpixel.min_eigen_ratio" => self.subpixel.min_eigen_ratio = as_real(name, v)?,
            _ => return Err(invalid(name, "unknown field")),
        }
        Ok(())
    }

    /// Checks value ranges; the error names the field.
    pub fn validate(&self) -> CoreResult<()> {
        self.orb.validate()?;
        let positive = [
            ("matching.ratio", self.matching.ratio as f64),
            ("matching.guided_radius", self.matching.guided_radius as f64),
            ("pose.sigma_px", self.pose.sigma_px),
            ("pose.aligned_sigma_px", self.pose.aligned_sigma_px),
            ("pose.depth_sigma_min", self.pose.depth_sigma_min),
            ("pose.ransac_threshold_px", self.pose.ransac_threshold_px),
            ("pose.e_ref_px", self.pose.e_ref_px),
            ("epipolar.threshold_px", self.epipolar.threshold_px),
            (
                "epipolar.ransac_threshold_px",
                self.epipolar.ransac_threshold_px,
            ),
            (
                "keyframe.max_translation_m",
                self.keyframe.max_translation_m,
            ),
            ("keyframe.max_rotation_deg", self.keyframe.max_rotation_deg),
            ("depth_max_m", self.depth_max_m),
        ];
        for (name, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(invalid(name, &format!("must be > 0, got {v}")));
            }
        }
        if self.matching.ratio > 1.0 {
            return Err(invalid("matching.ratio", "must be ≤ 1"));
        }
        if !(0.0..=1.0).contains(&self.pose.tau_min) {
            return Err(invalid("pose.tau_min", "must be in [0, 1]"));
        }
        if !(0.0..=1.0).contains(&self.keyframe.min_tracked_ratio) {
            return Err(invalid("keyframe.min_tracked_ratio", "must be in [0, 1]"));
        }
        if self.depth_min_m < 0.0 || self.depth_min_m >= self.depth_max_m {
            return Err(invalid("depth_min_m", "need 0 ≤ depth_min_m < depth_max_m"));
        }
        if self.pose.rounds == 0 || self.pose.iterations == 0 {
            return Err(invalid("pose.rounds / pose.iterations", "must be ≥ 1"));
        }
        if self.keyframe.local_window == 0 || self.keyframe.max_keyframes == 0 {
            return Err(invalid(
                "keyframe.local_window / max_keyframes",
                "must be ≥ 1",
            ));
        }
        if !(0.0..=32.0).contains(&self.prior_support_radius_px) {
            return Err(invalid("prior_support_radius_px", "must be in [0, 32]"));
        }
        if !(self.subpixel.max_shift_px > 0.0 && self.subpixel.max_shift_px <= 16.0) {
            return Err(invalid("subpixel.max_shift_px", "must be in (0, 16]"));
        }
        if !(-1.0..=1.0).contains(&self.subpixel.min_zncc) {
            return Err(invalid("subpixel.min_zncc", "must be in [-1, 1]"));
        }
        if !(1..=100).contains(&self.subpixel.max_iterations) {
            return Err(invalid("subpixel.max_iterations", "must be in 1..=100"));
        }
        if !(0.0..=1.0).contains(&self.subpixel.min_eigen_ratio) {
            return Err(invalid("subpixel.min_eigen_ratio", "must be in [0, 1]"));
        }
        if !(self.pose.depth_sigma_coeff >= 0.0 && self.pose.depth_sigma_coeff < 1.0) {
            return Err(invalid("pose.depth_sigma_coeff", "must be in [0, 1)"));
        }
        if !(self.max_view_angle_deg > 0.0 && self.max_view_angle_deg <= 180.0) {
            return Err(invalid("max_view_angle_deg", "must be in (0, 180]"));
        }
        if self.min_inliers < 3 {
            return Err(invalid("min_inliers", "must be ≥ 3"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_field_is_settable_and_defaults_validate() {
        let c = TrackingConfig::default();
        c.validate().unwrap();
        for name in TrackingConfig::FIELDS {
            let mut probe = c.clone();
            // 2 is a valid count and real and differs from every default; booleans take 0
            // (all default to true).
            if probe.set(name, 2.0).is_err() {
                probe.set(name, 0.0).unwrap();
            }
            assert_ne!(probe, c, "{name} did not change anything");
        }
    }

    #[test]
    fn bad_values_name_the_field() {
        let mut c = TrackingConfig::default();
        let e = c.set("orb.n_features", 2.5).unwrap_err().to_string();
        assert!(e.contains("orb.n_features"), "{e}");
        assert!(c.set("pose.use_depth", 0.5).is_err());
        assert!(c.set("no.such.field", 1.0).is_err());
        c.set("matching.ratio", 0.0).unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("matching.ratio"), "{e}");
    }

    fn flatten(prefix: &str, value: &serde_norway::Value, out: &mut Vec<(String, f64)>) {
        match value {
            serde_norway::Value::Mapping(map) => {
                for (k, v) in map {
                    let key = k.as_str().unwrap();
                    let name = if prefix.is_empty() {
                        key.to_string()
                    } else {
                        format!("{prefix}.{key}")
                    };
                    flatten(&name, v, out);
                }
            }
            serde_norway::Value::Bool(b) => out.push((prefix.to_string(), f64::from(u8::from(*b)))),
            other => out.push((prefix.to_string(), other.as_f64().unwrap())),
        }
    }

    #[test]
    fn configs_yaml_equals_the_compiled_defaults() {
        // The shipped YAML (read by the Python wrapper) and `Default` must not drift apart.
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/tracking.yaml");
        let text = std::fs::read_to_string(&path).unwrap();
        let mut root: serde_norway::Value = serde_norway::from_str(&text).unwrap();
        // `prior` is the Python-side class table, not an engine field.
        root.as_mapping_mut().unwrap().remove("prior");
        let mut values = Vec::new();
        flatten("", &root, &mut values);
        let mut from_yaml = TrackingConfig::default();
        for (name, v) in &values {
            from_yaml.set(name, *v).unwrap();
        }
        assert_eq!(from_yaml, TrackingConfig::default());
        let mut names: Vec<&str> = values.iter().map(|(n, _)| n.as_str()).collect();
        names.sort_unstable();
        let mut fields = TrackingConfig::FIELDS.to_vec();
        fields.sort_unstable();
        assert_eq!(names, fields, "configs/tracking.yaml must list every field");
    }
}
