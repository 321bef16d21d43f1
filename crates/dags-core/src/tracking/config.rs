//! Tracking configuration: every default of `configs/tracking.yaml` (SPEC, Tracking; values
//! marked there as paper / SPEC / proposed), read from YAML like [`crate::mp::MpConfig`].
//!
//! YAML parsing uses `serde_norway` (YAML 1.2: `1.0e12` is a number); unknown fields are
//! rejected naming the field and the file, missing fields keep their defaults, and
//! [`TrackingConfig::validate`] range-checks every field, naming it (`pose.tau_min`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::epipolar::EpipolarConfig;
use super::features::OrbConfig;
use super::matching::MatchConfig;
use super::pose::PoseConfig;
use super::subpixel::SubpixelConfig;
use crate::error::{CoreError, CoreResult};

/// Keyframe policy and map window (proposed; ORB-SLAM-like).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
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
    /// Keyframes kept for relocalisation (newest first). Older ones give back their features
    /// and the points only they referred to, so this bounds the sparse map's memory: ~0.25 MB
    /// per keyframe at 320×240, reached after `max_keyframes` keyframes (docs/mapping.md).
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
            max_keyframes: 100,
        }
    }
}

/// Everything the tracker needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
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

/// A field whose value is out of range: its dotted name and why.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FieldError {
    pub field: String,
    pub reason: String,
}

impl FieldError {
    fn new(field: &str, reason: String) -> Self {
        Self {
            field: field.to_string(),
            reason,
        }
    }

    /// `invalid tracking config field `name`: reason`.
    pub(crate) fn into_core(self) -> CoreError {
        CoreError::InvalidParameter {
            what: format!("tracking config field `{}`", self.field),
            reason: self.reason,
        }
    }
}

/// `lo ≤ value ≤ hi`, finite.
pub(crate) fn check_in(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), FieldError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("{value} is outside [{lo}, {hi}]"),
        ))
    }
}

/// `0 < value ≤ hi`, finite.
pub(crate) fn check_positive(field: &str, value: f64, hi: f64) -> Result<(), FieldError> {
    if value.is_finite() && value > 0.0 && value <= hi {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("{value} is outside (0, {hi}]"),
        ))
    }
}

/// An integer count in `lo..=hi`.
pub(crate) fn check_count(
    field: &str,
    value: usize,
    lo: usize,
    hi: usize,
) -> Result<(), FieldError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("{value} is outside {lo}..={hi}"),
        ))
    }
}

/// Largest pixel distance, metre distance and iteration count a field may take: far beyond any
/// useful value, small enough that no product or allocation overflows.
const MAX_PX: f64 = 1e4;
const MAX_M: f64 = 1e4;
const MAX_ITERATIONS: usize = 100_000;
const MAX_COUNT: usize = 1_000_000;

impl TrackingConfig {
    /// Parses YAML text (a partial document keeps the defaults for missing fields) and
    /// validates it. `origin` (a file name) is named in every error.
    pub fn from_yaml_str(text: &str, origin: &str) -> CoreResult<Self> {
        let cfg: TrackingConfig = crate::config_io::parse_yaml(text, "tracking config", origin)?;
        cfg.check().map_err(|e| CoreError::InvalidParameter {
            what: format!("tracking config {origin}"),
            reason: format!("field `{}`: {}", e.field, e.reason),
        })?;
        Ok(cfg)
    }

    /// Reads and validates a YAML file such as `configs/tracking.yaml`.
    pub fn from_yaml_file(path: impl AsRef<Path>) -> CoreResult<Self> {
        let (text, origin) = crate::config_io::read_yaml_file(path.as_ref(), "tracking config")?;
        Self::from_yaml_str(&text, &origin)
    }

    /// The configuration as YAML text (all fields).
    pub fn to_yaml_string(&self) -> CoreResult<String> {
        crate::config_io::to_yaml(self, "tracking config")
    }

    /// Checks every field's range; the error names the field (`tracking config field
    /// `pose.tau_min``).
    pub fn validate(&self) -> CoreResult<()> {
        self.check().map_err(FieldError::into_core)
    }

    fn check(&self) -> Result<(), FieldError> {
        self.orb.check()?;
        let m = &self.matching;
        check_count("matching.max_distance", m.max_distance as usize, 1, 256)?;
        check_positive("matching.ratio", f64::from(m.ratio), 1.0)?;
        check_positive("matching.guided_radius", f64::from(m.guided_radius), MAX_PX)?;
        check_count(
            "matching.max_octave_diff",
            usize::from(m.max_octave_diff),
            0,
            self.orb.n_levels,
        )?;
        let p = &self.pose;
        check_positive("pose.sigma_px", p.sigma_px, MAX_PX)?;
        check_positive("pose.aligned_sigma_px", p.aligned_sigma_px, MAX_PX)?;
        check_in("pose.depth_sigma_coeff", p.depth_sigma_coeff, 0.0, 1.0)?;
        if p.depth_sigma_coeff >= 1.0 {
            return Err(FieldError::new(
                "pose.depth_sigma_coeff",
                format!("{} is outside [0, 1)", p.depth_sigma_coeff),
            ));
        }
        check_positive("pose.depth_sigma_min", p.depth_sigma_min, MAX_M)?;
        check_in("pose.tau_min", p.tau_min, 0.0, 1.0)?;
        check_count("pose.rounds", p.rounds, 1, 100)?;
        check_count("pose.iterations", p.iterations, 1, 1000)?;
        check_count(
            "pose.ransac_iterations",
            p.ransac_iterations,
            1,
            MAX_ITERATIONS,
        )?;
        check_positive("pose.ransac_threshold_px", p.ransac_threshold_px, MAX_PX)?;
        check_positive("pose.e_ref_px", p.e_ref_px, MAX_PX)?;
        let e = &self.epipolar;
        check_positive("epipolar.threshold_px", e.threshold_px, MAX_PX)?;
        check_in("epipolar.min_baseline_m", e.min_baseline_m, 0.0, MAX_M)?;
        check_count(
            "epipolar.ransac_iterations",
            e.ransac_iterations,
            1,
            MAX_ITERATIONS,
        )?;
        check_positive(
            "epipolar.ransac_threshold_px",
            e.ransac_threshold_px,
            MAX_PX,
        )?;
        let k = &self.keyframe;
        check_positive("keyframe.max_translation_m", k.max_translation_m, MAX_M)?;
        check_positive("keyframe.max_rotation_deg", k.max_rotation_deg, 180.0)?;
        check_in("keyframe.min_tracked_ratio", k.min_tracked_ratio, 0.0, 1.0)?;
        check_count("keyframe.max_frames", k.max_frames, 1, MAX_COUNT)?;
        check_count("keyframe.local_window", k.local_window, 1, MAX_COUNT)?;
        check_count("keyframe.max_keyframes", k.max_keyframes, 1, MAX_COUNT)?;
        check_count("min_inliers", self.min_inliers, 3, MAX_COUNT)?;
        check_count(
            "min_relocalisation_inliers",
            self.min_relocalisation_inliers,
            3,
            MAX_COUNT,
        )?;
        check_positive("max_view_angle_deg", self.max_view_angle_deg, 180.0)?;
        check_positive("depth_max_m", self.depth_max_m, MAX_M)?;
        check_in("depth_min_m", self.depth_min_m, 0.0, self.depth_max_m)?;
        if self.depth_min_m >= self.depth_max_m {
            return Err(FieldError::new(
                "depth_min_m",
                format!(
                    "{} must be below depth_max_m ({})",
                    self.depth_min_m, self.depth_max_m
                ),
            ));
        }
        check_in(
            "prior_support_radius_px",
            self.prior_support_radius_px,
            0.0,
            32.0,
        )?;
        let s = &self.subpixel;
        check_count("subpixel.max_iterations", s.max_iterations, 1, 100)?;
        check_positive("subpixel.max_shift_px", s.max_shift_px, 16.0)?;
        check_in("subpixel.min_zncc", s.min_zncc, -1.0, 1.0)?;
        check_in("subpixel.min_eigen_ratio", s.min_eigen_ratio, 0.0, 1.0)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo_yaml() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/tracking.yaml")
    }

    fn dotted_keys(v: &serde_norway::Value, prefix: &str, out: &mut Vec<String>) {
        if let serde_norway::Value::Mapping(m) = v {
            for (k, v) in m {
                let k = format!("{prefix}{}", k.as_str().unwrap_or("?"));
                dotted_keys(v, &format!("{k}."), out);
                out.push(k);
            }
        }
    }

    #[test]
    fn configs_yaml_equals_the_compiled_defaults_and_lists_every_field() {
        let path = repo_yaml();
        let cfg = TrackingConfig::from_yaml_file(&path).unwrap();
        assert_eq!(cfg, TrackingConfig::default());
        // Completeness: the file spells out every field (no default silently filled in).
        let text = std::fs::read_to_string(&path).unwrap();
        let file: serde_norway::Value = serde_norway::from_str(&text).unwrap();
        let full = serde_norway::to_value(TrackingConfig::default()).unwrap();
        let (mut a, mut b) = (vec![], vec![]);
        dotted_keys(&file, "", &mut a);
        dotted_keys(&full, "", &mut b);
        a.sort();
        b.sort();
        assert_eq!(a, b);
    }

    #[test]
    fn yaml_round_trip_and_partial_override() {
        let mut cfg = TrackingConfig::default();
        cfg.pose.use_motion_prob = false;
        cfg.orb.n_features = 800;
        cfg.matching.ratio = 0.7;
        let text = cfg.to_yaml_string().unwrap();
        assert_eq!(TrackingConfig::from_yaml_str(&text, "rt").unwrap(), cfg);
        let partial =
            TrackingConfig::from_yaml_str("pose:\n  use_motion_prob: false\n", "p").unwrap();
        let mut expected = TrackingConfig::default();
        expected.pose.use_motion_prob = false;
        assert_eq!(partial, expected);
        // YAML 1.2 floats: an exponent without a dot is a number.
        let far = TrackingConfig::from_yaml_str("depth_max_m: 1.0e3\n", "f").unwrap();
        assert_eq!(far.depth_max_m, 1000.0);
        assert_eq!(
            TrackingConfig::from_yaml_str("", "empty").unwrap(),
            TrackingConfig::default()
        );
    }

    #[test]
    fn unknown_fields_and_wrong_types_name_the_field_and_the_file() {
        for (text, field) in [
            ("pose:\n  use_motion_probs: true\n", "use_motion_probs"),
            ("min_inlier: 3\n", "min_inlier"),
            ("prior:\n  person: 1.0\n", "prior"),
            ("orb:\n  n_features: many\n", "orb.n_features"),
            ("orb:\n  n_features: 12.5\n", "orb.n_features"),
            ("pose:\n  use_depth: 1\n", "pose.use_depth"),
            (
                "matching:\n  max_octave_diff: 300\n",
                "matching.max_octave_diff",
            ),
            ("orb: 3\n", "orb"),
        ] {
            let err = TrackingConfig::from_yaml_str(text, "dir/t.yaml").unwrap_err();
            let msg = err.to_string();
            assert!(
                msg.contains("dir/t.yaml") && msg.contains(field),
                "{text}: {msg}"
            );
        }
        let err = TrackingConfig::from_yaml_file("/nonexistent/tracking.yaml").unwrap_err();
        assert!(
            err.to_string().contains("/nonexistent/tracking.yaml"),
            "{err}"
        );
    }

    #[test]
    fn every_field_is_range_checked() {
        // One out-of-range value per field, each refused naming that field (and the file).
        let cases: &[(&str, &str)] = &[
            ("orb.n_features", "orb:\n  n_features: 0\n"),
            ("orb.n_levels", "orb:\n  n_levels: 17\n"),
            ("orb.scale_factor", "orb:\n  scale_factor: 1.0\n"),
            ("orb.min_fast_threshold", "orb:\n  min_fast_threshold: 0\n"),
            ("orb.ini_fast_threshold", "orb:\n  ini_fast_threshold: 5\n"),
            ("matching.max_distance", "matching:\n  max_distance: 0\n"),
            ("matching.ratio", "matching:\n  ratio: 1.5\n"),
            (
                "matching.guided_radius",
                "matching:\n  guided_radius: .nan\n",
            ),
            (
                "matching.max_octave_diff",
                "matching:\n  max_octave_diff: 9\n",
            ),
            ("pose.sigma_px", "pose:\n  sigma_px: -1\n"),
            ("pose.aligned_sigma_px", "pose:\n  aligned_sigma_px: 0\n"),
            (
                "pose.depth_sigma_coeff",
                "pose:\n  depth_sigma_coeff: 1.0\n",
            ),
            ("pose.depth_sigma_min", "pose:\n  depth_sigma_min: .inf\n"),
            ("pose.tau_min", "pose:\n  tau_min: 1.5\n"),
            ("pose.rounds", "pose:\n  rounds: 0\n"),
            ("pose.iterations", "pose:\n  iterations: 0\n"),
            ("pose.ransac_iterations", "pose:\n  ransac_iterations: 0\n"),
            (
                "pose.ransac_threshold_px",
                "pose:\n  ransac_threshold_px: 0\n",
            ),
            ("pose.e_ref_px", "pose:\n  e_ref_px: -4\n"),
            ("epipolar.threshold_px", "epipolar:\n  threshold_px: 0\n"),
            (
                "epipolar.min_baseline_m",
                "epipolar:\n  min_baseline_m: -0.01\n",
            ),
            (
                "epipolar.ransac_iterations",
                "epipolar:\n  ransac_iterations: 0\n",
            ),
            (
                "epipolar.ransac_threshold_px",
                "epipolar:\n  ransac_threshold_px: 1.0e12\n",
            ),
            (
                "keyframe.max_translation_m",
                "keyframe:\n  max_translation_m: 0\n",
            ),
            (
                "keyframe.max_rotation_deg",
                "keyframe:\n  max_rotation_deg: 181\n",
            ),
            (
                "keyframe.min_tracked_ratio",
                "keyframe:\n  min_tracked_ratio: 2\n",
            ),
            ("keyframe.max_frames", "keyframe:\n  max_frames: 0\n"),
            ("keyframe.local_window", "keyframe:\n  local_window: 0\n"),
            ("keyframe.max_keyframes", "keyframe:\n  max_keyframes: 0\n"),
            ("min_inliers", "min_inliers: 2\n"),
            (
                "min_relocalisation_inliers",
                "min_relocalisation_inliers: 0\n",
            ),
            ("max_view_angle_deg", "max_view_angle_deg: 0\n"),
            ("depth_max_m", "depth_max_m: 0\n"),
            ("depth_min_m", "depth_min_m: 8.0\n"),
            ("prior_support_radius_px", "prior_support_radius_px: 33\n"),
            (
                "subpixel.max_iterations",
                "subpixel:\n  max_iterations: 0\n",
            ),
            ("subpixel.max_shift_px", "subpixel:\n  max_shift_px: 17\n"),
            ("subpixel.min_zncc", "subpixel:\n  min_zncc: -1.5\n"),
            (
                "subpixel.min_eigen_ratio",
                "subpixel:\n  min_eigen_ratio: 1.1\n",
            ),
        ];
        for (field, text) in cases {
            let err = TrackingConfig::from_yaml_str(text, "t.yaml").unwrap_err();
            let msg = err.to_string();
            assert!(
                msg.starts_with(&format!(
                    "invalid tracking config t.yaml: field `{field}`: "
                )),
                "{text}: {msg}"
            );
        }
        // Every numeric field has a case (booleans need none: serde refuses non-booleans).
        let mut numeric = vec![];
        let full = serde_norway::to_value(TrackingConfig::default()).unwrap();
        fn leaves(v: &serde_norway::Value, prefix: &str, out: &mut Vec<String>) {
            if let serde_norway::Value::Mapping(m) = v {
                for (k, v) in m {
                    let k = format!("{prefix}{}", k.as_str().unwrap_or("?"));
                    match v {
                        serde_norway::Value::Mapping(_) => leaves(v, &format!("{k}."), out),
                        serde_norway::Value::Bool(_) => {}
                        _ => out.push(k),
                    }
                }
            }
        }
        leaves(&full, "", &mut numeric);
        let mut covered: Vec<String> = cases.iter().map(|(f, _)| f.to_string()).collect();
        numeric.sort();
        covered.sort();
        assert_eq!(numeric, covered);
        // validate() names the field without a file.
        let mut c = TrackingConfig::default();
        c.matching.ratio = 0.0;
        let e = c.validate().unwrap_err().to_string();
        assert_eq!(
            e,
            "invalid tracking config field `matching.ratio`: 0 is outside (0, 1]"
        );
    }
}
