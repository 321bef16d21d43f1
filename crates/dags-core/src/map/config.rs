//! Configuration of the map model (`configs/map.yaml`): which keyframes keep their images, where
//! tracking reads feature MP from, the co-visible keyframe rule for e(p) and the seeding of
//! Gaussians from keyframe depth (used until the mapping back-end inserts them).
//!
//! YAML through `serde_norway` like the other subsystem configs: unknown fields are errors and
//! every error names the source and the field.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, CoreResult};

/// Where tracking takes a correspondence's MP from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureMpSource {
    /// SPEC's Feature-MP rule: the map point's links to the Gaussian map (association-weighted
    /// M, or 1 − w(u) at the keypoint where no Gaussian is associated), refreshed at keyframes.
    Map,
    /// The tracker before the map model: the per-pixel prior image (map point's prior at its
    /// latest verified keyframe, max the frame's prior at the keypoint). Byte-identical to it.
    Prior,
    /// The larger of the two: the map's M through the links (as `map`) and the frame's prior
    /// at the keypoint (as `prior`). The map carries M where the masks are stale, late or
    /// missing; the prior covers a mover before the map has linked anything to it.
    MapAndPrior,
}

/// Which keyframes keep rgb, grey and depth images.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImageRetention {
    /// The newest keyframes, all kept (the mapping window).
    pub window: usize,
    /// Older keyframes kept besides, a uniform random sample of all older ones (reservoir
    /// sampling; mapping replays them against forgetting).
    pub sampled_older: usize,
    /// Seed of the reservoir sampling (runs are reproducible).
    pub seed: u64,
}

impl Default for ImageRetention {
    fn default() -> Self {
        Self {
            window: 10,
            sampled_older: 10,
            seed: 0,
        }
    }
}

/// Gaussians created from a keyframe's depth where the map does not explain it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SeedingConfig {
    /// One Gaussian per `stride`-th pixel in each direction.
    pub stride: usize,
    /// A pixel is explained when the rendered alpha reaches this ...
    pub min_alpha: f32,
    /// ... and the sensor depth lies no more than max(`max_depth_gap_m`,
    /// `depth_error_median_factor` × the median |sensor − rendered depth| over the pixels with
    /// both) in front of the rendered depth (m).
    pub max_depth_gap_m: f32,
    pub depth_error_median_factor: f32,
    /// Opacity of a new Gaussian.
    pub opacity: f32,
    /// Isotropic σ = `scale_factor` · stride · z / f (the footprint of one seeding cell).
    pub scale_factor: f32,
    /// Depth range seeded from (m).
    pub depth_min_m: f32,
    pub depth_max_m: f32,
    /// Lowest initial M of a Gaussian seeded where the sensor sees something in front of a
    /// surface the map renders there (alpha ≥ `min_alpha`): space the map saw through is now
    /// occupied, a free-space violation, which a static scene does not produce. 0 = the
    /// keyframe's observation alone.
    pub in_front_motion_prob: f32,
    /// The initial M observation reads only the features on the same side of the instance
    /// masks as the seeded pixel (inside the same mask, or outside every mask). false: every
    /// feature within r_s, so Gaussians along a mask's boundary average the person's and the
    /// background's M_p.
    pub same_instance_observation: bool,
    /// A pixel inside an instance mask whose sensor depth lies more than this behind the
    /// median sensor depth of the mask is seeded as outside every mask (m): what a mask's
    /// edge or a spread mask covers of the background behind the person. 0 = off.
    pub mask_depth_margin_m: f32,
    /// At a keyframe segmented afresh, dynamic Gaussians explain a pixel (at their depth) only
    /// inside an instance mask, where the person they are is still seen. Outside every mask the
    /// static part of the map must explain it, so background that Gaussians labelled dynamic
    /// cover (the mask's edge, a person's former place) is seeded again as static. Masks reused
    /// from an earlier keyframe do not count (a walker has left them). false: dynamic coverage
    /// explains a pixel anywhere its depth matches.
    pub dynamic_cover_needs_mask: bool,
}

impl Default for SeedingConfig {
    fn default() -> Self {
        Self {
            stride: 2,
            min_alpha: 0.5,
            max_depth_gap_m: 0.1,
            depth_error_median_factor: 10.0,
            opacity: 0.9,
            scale_factor: 0.5,
            depth_min_m: 0.1,
            depth_max_m: 8.0,
            in_front_motion_prob: 0.0,
            same_instance_observation: true,
            mask_depth_margin_m: 0.5,
            dynamic_cover_needs_mask: true,
        }
    }
}

/// Everything the map model reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    pub feature_mp: FeatureMpSource,
    /// t* (SPEC, e(p)): the keyframe with most shared matches among those at least this far
    /// from the current camera (m); the previous keyframe when none is.
    pub covisible_min_baseline_m: f64,
    pub images: ImageRetention,
    pub seeding: SeedingConfig,
    /// The hard Gaussian budget: past it, new Gaussians (seeded or densified) take the slots
    /// of the least-contributing ones, so the count never exceeds it.
    pub max_gaussians: usize,
    /// A Gaussian whose pixel's sensor depth lies more than this in front of its mean (m) is
    /// occluded at the keyframe and takes no MP observation there: a person walking in front
    /// of the background is in the image before the map holds them, so the render alone
    /// counts the background behind them as visible, inside their mask. 0 = off (SPEC's
    /// render-based visibility alone). Such a Gaussian is also out of the within-r_s feature
    /// links; the links' fallback to the render's contributors at a keypoint still counts it.
    pub occlusion_margin_m: f64,
    /// Where a Gaussian's pixel has no sensor depth, the smallest valid depth within this
    /// many pixels (a square window) decides whether it is occluded
    /// (`map::views::occlusion_agreement`): sensors lose depth along a person's silhouette.
    /// 0 = the pixel alone. Only with `occlusion_margin_m` > 0.
    pub occlusion_hole_radius_px: usize,
    /// The MP update reads each instance mask without its pixels whose sensor depth lies more
    /// than this (m) behind the mask's median sensor depth: the background that a mask's edge,
    /// a mask reused from an earlier keyframe or a spread mask covers behind the person (the
    /// rule `seeding.mask_depth_margin_m` applies to seeding). 0 = the masks as given.
    pub observation_depth_margin_m: f64,
    /// Epipolar verification and static recovery in the MP loop ([`super::recovery`]).
    pub recovery: super::recovery::RecoveryConfig,
    /// The MP loop's association-based update of M at each keyframe (paper §A) and with it
    /// the static recovery. `false` is SPEC's "w/o backend": Gaussians keep the M they were
    /// seeded with, from the instance prior alone (MP_ins of the covering instance, else μ(bg),
    /// the free-space floor still applying), labelled by M > τ with τ left where it was (0.5
    /// for a new loop); the scheduler gets no Ū.
    pub mp_update: bool,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            feature_mp: FeatureMpSource::Prior,
            covisible_min_baseline_m: 0.05,
            images: ImageRetention::default(),
            seeding: SeedingConfig::default(),
            max_gaussians: 200_000,
            occlusion_margin_m: 0.1,
            occlusion_hole_radius_px: 3,
            observation_depth_margin_m: 0.5,
            recovery: super::recovery::RecoveryConfig::default(),
            mp_update: true,
        }
    }
}

/// Largest `occlusion_hole_radius_px`: a depth hole wider than this is a surface without
/// depth, not a silhouette.
const MAX_HOLE_RADIUS_PX: usize = 32;

fn invalid(field: &str, reason: String) -> CoreError {
    CoreError::InvalidParameter {
        what: format!("map config field `{field}`"),
        reason,
    }
}

impl MapConfig {
    /// Checks every value's range; errors name the field.
    pub fn validate(&self) -> CoreResult<()> {
        let s = &self.seeding;
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    field,
                    format!("must be positive and finite, got {v}"),
                ))
            }
        };
        if !(self.covisible_min_baseline_m.is_finite() && self.covisible_min_baseline_m >= 0.0) {
            return Err(invalid(
                "covisible_min_baseline_m",
                format!("must be >= 0, got {}", self.covisible_min_baseline_m),
            ));
        }
        if self.images.window == 0 {
            return Err(invalid("images.window", "must be at least 1".into()));
        }
        if s.stride == 0 || s.stride > 64 {
            return Err(invalid(
                "seeding.stride",
                format!("must be in 1..=64, got {}", s.stride),
            ));
        }
        if !(0.0..=1.0).contains(&s.min_alpha) {
            return Err(invalid(
                "seeding.min_alpha",
                format!("must be in [0, 1], got {}", s.min_alpha),
            ));
        }
        if !(s.mask_depth_margin_m >= 0.0 && s.mask_depth_margin_m.is_finite()) {
            return Err(invalid(
                "seeding.mask_depth_margin_m",
                format!("must be a finite value >= 0, got {}", s.mask_depth_margin_m),
            ));
        }
        if !(0.0..=1.0).contains(&s.in_front_motion_prob) {
            return Err(invalid(
                "seeding.in_front_motion_prob",
                format!("must be in [0, 1], got {}", s.in_front_motion_prob),
            ));
        }
        if !(s.opacity > 0.0 && s.opacity < 1.0) {
            return Err(invalid(
                "seeding.opacity",
                format!("must be in (0, 1), got {}", s.opacity),
            ));
        }
        positive("seeding.max_depth_gap_m", f64::from(s.max_depth_gap_m))?;
        if !(s.depth_error_median_factor.is_finite() && s.depth_error_median_factor >= 0.0) {
            return Err(invalid(
                "seeding.depth_error_median_factor",
                format!("must be >= 0, got {}", s.depth_error_median_factor),
            ));
        }
        if self.max_gaussians == 0 || self.max_gaussians > u32::MAX as usize {
            return Err(invalid(
                "max_gaussians",
                format!("must be in 1..=2^32-1, got {}", self.max_gaussians),
            ));
        }
        positive("seeding.scale_factor", f64::from(s.scale_factor))?;
        positive("seeding.depth_min_m", f64::from(s.depth_min_m))?;
        positive("seeding.depth_max_m", f64::from(s.depth_max_m))?;
        if s.depth_max_m <= s.depth_min_m {
            return Err(invalid(
                "seeding.depth_max_m",
                format!("must exceed depth_min_m = {}", s.depth_min_m),
            ));
        }
        if !(self.occlusion_margin_m.is_finite() && self.occlusion_margin_m >= 0.0) {
            return Err(invalid(
                "occlusion_margin_m",
                format!("must be finite and >= 0, got {}", self.occlusion_margin_m),
            ));
        }
        if !(self.observation_depth_margin_m.is_finite() && self.observation_depth_margin_m >= 0.0)
        {
            return Err(invalid(
                "observation_depth_margin_m",
                format!(
                    "must be finite and >= 0, got {}",
                    self.observation_depth_margin_m
                ),
            ));
        }
        if self.occlusion_hole_radius_px > MAX_HOLE_RADIUS_PX {
            return Err(invalid(
                "occlusion_hole_radius_px",
                format!(
                    "must be at most {MAX_HOLE_RADIUS_PX}, got {}",
                    self.occlusion_hole_radius_px
                ),
            ));
        }
        self.recovery.validate()
    }

    /// Parses YAML text (missing fields keep the defaults) and validates it; `origin` names
    /// the source in errors.
    pub fn from_yaml_str(text: &str, origin: &str) -> CoreResult<Self> {
        let cfg: MapConfig = crate::config_io::parse_yaml(text, "map config", origin)?;
        cfg.validate().map_err(|e| CoreError::InvalidParameter {
            what: format!("map config {origin}"),
            reason: e.to_string(),
        })?;
        Ok(cfg)
    }

    /// Reads and validates a YAML file such as `configs/map.yaml`.
    pub fn from_yaml_file(path: impl AsRef<Path>) -> CoreResult<Self> {
        let (text, origin) = crate::config_io::read_yaml_file(path.as_ref(), "map config")?;
        Self::from_yaml_str(&text, &origin)
    }

    /// The configuration as YAML text (all fields).
    pub fn to_yaml_string(&self) -> CoreResult<String> {
        crate::config_io::to_yaml(self, "map config")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_yaml_equals_the_defaults() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/map.yaml");
        assert_eq!(
            MapConfig::from_yaml_file(path).unwrap(),
            MapConfig::default()
        );
    }

    #[test]
    fn errors_name_the_source_and_field() {
        let e = MapConfig::from_yaml_str("seeding:\n  stride: 0\n", "x.yaml").unwrap_err();
        let s = e.to_string();
        assert!(s.contains("x.yaml") && s.contains("seeding.stride"), "{s}");
        let e = MapConfig::from_yaml_str("imagez: {}\n", "y.yaml").unwrap_err();
        assert!(e.to_string().contains("imagez"), "{e}");
        let e = MapConfig::from_yaml_str("feature_mp: both\n", "z.yaml").unwrap_err();
        assert!(e.to_string().contains("both"), "{e}");
        assert!(MapConfig::from_yaml_str("images: {window: 0}\n", "w").is_err());
        for (text, field) in [
            ("occlusion_hole_radius_px: 33\n", "occlusion_hole_radius_px"),
            (
                "observation_depth_margin_m: -0.1\n",
                "observation_depth_margin_m",
            ),
            (
                "observation_depth_margin_m: .nan\n",
                "observation_depth_margin_m",
            ),
        ] {
            let e = MapConfig::from_yaml_str(text, "m.yaml")
                .unwrap_err()
                .to_string();
            assert!(e.contains("m.yaml") && e.contains(field), "{e}");
        }
        assert!(MapConfig::from_yaml_str("occlusion_hole_radius_px: 32\n", "m").is_ok());
    }
}
