//! Feature-level instantaneous MP (paper §A, Eqs. MP_ins, e_stats, mp_geo, vwf, gain):
//! MP_ins and Γ_ins from the instance prior, MP_geo and Γ_geo from the reprojection-error
//! statistics of the feature's instance (or of its association neighbourhood when no instance
//! covers it), and the fused M_p = (1 − K) MP_ins + K MP_geo.
//!
//! Rules filled in here (SPEC, Motion probability):
//! - e_ub = max(μ_e + λσ_e, e_min); when σ_e < 0.5 px every feature of the group takes the
//!   group's mean error (the paper's boundary-fluctuation rule).
//! - Statistics are population mean / std of e over the group's features that have e.
//! - The neighbourhood of an uncovered feature p is every uncovered feature q with e and
//!   ‖q − p‖ ≤ r_s(p) + r_s(q): the features that can share an associated Gaussian with p.
//! - A class −1 instance is a mover no COCO class names: MP_ins = μ(−1) with the background's
//!   confidence c_bg (semantics know nothing about it), while its mask still groups its
//!   features for MP_geo.
//! - A feature without e has no geometric cue: K = 0 (fusion, MP_ins only); in the MP_geo-only
//!   ablation it is not used at all.

use super::config::{FeaturelessRule, FusionMode, MpConfig};
use super::equations::{
    error_upper_bound, fused_mp, fusion_gain, geo_reliability, geometric_consistency, mp_geo,
};
use super::types::{FeatureObservation, InstancePrior};
use crate::error::{CoreError, CoreResult};

/// Per-feature intermediate quantities (kept for diagnostics, plots and the tracking side's
/// feature MP).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureMp {
    /// Index into the prior's instances of the mask covering the feature.
    pub instance: Option<usize>,
    pub mp_ins: f32,
    pub gamma_ins: f32,
    /// MP_geo(p); `None` without a reprojection error.
    pub mp_geo: Option<f32>,
    pub gamma_geo: f32,
    /// Fusion gain K actually applied (0 / 1 in the ablations).
    pub gain: f32,
    /// Fused M_p.
    pub m: f32,
    /// Whether the feature contributes to the Gaussian-level observation.
    pub used: bool,
}

/// Mean and population std of a group's errors.
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    n: u32,
    sum: f64,
    sum_sq: f64,
}

impl Moments {
    fn push(&mut self, e: f32) {
        self.n += 1;
        self.sum += f64::from(e);
        self.sum_sq += f64::from(e) * f64::from(e);
    }

    fn mean_std(&self) -> Option<(f32, f32)> {
        (self.n > 0).then(|| {
            let n = f64::from(self.n);
            let mean = self.sum / n;
            let var = (self.sum_sq / n - mean * mean).max(0.0);
            (mean as f32, var.sqrt() as f32)
        })
    }
}

/// Checks the features; errors name the feature index and field.
pub fn validate_features(cfg: &MpConfig, features: &[FeatureObservation]) -> CoreResult<()> {
    for (i, f) in features.iter().enumerate() {
        if !(f.uv[0].is_finite() && f.uv[1].is_finite()) {
            return Err(CoreError::NonFinite {
                what: format!("feature {i} uv"),
                index: i,
            });
        }
        if f.level >= cfg.association.num_levels {
            return Err(CoreError::InvalidParameter {
                what: format!("feature {i} level"),
                reason: format!(
                    "{} ≥ association.num_levels = {}",
                    f.level, cfg.association.num_levels
                ),
            });
        }
        if let Some(e) = f.reprojection_error {
            if !(e.is_finite() && e >= 0.0) {
                return Err(CoreError::InvalidParameter {
                    what: format!("feature {i} reprojection_error"),
                    reason: format!("{e} is not a finite non-negative pixel error"),
                });
            }
        }
    }
    Ok(())
}

/// Group statistics (μ_e, σ_e) for every feature: its instance's, or its neighbourhood's.
fn group_moments(
    cfg: &MpConfig,
    features: &[FeatureObservation],
    instance: &[Option<usize>],
    num_instances: usize,
) -> Vec<Option<(f32, f32)>> {
    let mut per_instance = vec![Moments::default(); num_instances];
    for (f, k) in features.iter().zip(instance) {
        if let (Some(k), Some(e)) = (k, f.reprojection_error) {
            per_instance[*k].push(e);
        }
    }
    let instance_stats: Vec<_> = per_instance.iter().map(Moments::mean_std).collect();

    // Neighbourhood statistics for uncovered features with e, through a uniform grid whose cell
    // is the largest possible pair distance 2·r_max. The occupied cells are found by sorting the
    // features by (cell row, cell column, index): the three cells of one row of p's 3×3
    // neighbourhood are then one contiguous run (visited in the same order as cell by cell).
    let radii = cfg.level_radii();
    let radius = |i: usize| {
        let level = features[i].level;
        radii
            .get(usize::from(level))
            .map_or_else(|| cfg.level_radius(level).0, |r| r.0)
    };
    let mut neighbourhood = vec![None; features.len()];
    let uncovered = || {
        (0..features.len())
            .filter(|&i| instance[i].is_none() && features[i].reprojection_error.is_some())
    };
    if uncovered().next().is_some() {
        let r_max = cfg.level_radius(cfg.association.num_levels - 1).0;
        let cell = 2.0 * r_max;
        let (mut x0, mut y0) = (f32::INFINITY, f32::INFINITY);
        for i in uncovered() {
            x0 = x0.min(features[i].uv[0]);
            y0 = y0.min(features[i].uv[1]);
        }
        let cell_of = |i: usize| {
            (
                ((features[i].uv[1] - y0) / cell) as i64,
                ((features[i].uv[0] - x0) / cell) as i64,
            )
        };
        let mut sorted: Vec<((i64, i64), usize)> = uncovered().map(|i| (cell_of(i), i)).collect();
        sorted.sort_unstable();
        for &((cy, cx), p) in &sorted {
            let mut m = Moments::default();
            for dy in -1..=1 {
                let row = cy.saturating_add(dy);
                let first = (row, cx.saturating_sub(1));
                let last = (row, cx.saturating_add(1));
                let start = sorted.partition_point(|(key, _)| *key < first);
                for &(_, q) in sorted[start..].iter().take_while(|(key, _)| *key <= last) {
                    let du = features[q].uv[0] - features[p].uv[0];
                    let dv = features[q].uv[1] - features[p].uv[1];
                    let reach = radius(p) + radius(q);
                    if du * du + dv * dv <= reach * reach {
                        if let Some(e) = features[q].reprojection_error {
                            m.push(e);
                        }
                    }
                }
            }
            neighbourhood[p] = m.mean_std();
        }
    }
    (0..features.len())
        .map(|i| match instance[i] {
            Some(k) => instance_stats[k],
            None => neighbourhood[i],
        })
        .collect()
}

/// The fused M_p of every feature (inputs validated by [`validate_features`]).
pub fn feature_motion(
    cfg: &MpConfig,
    features: &[FeatureObservation],
    prior: Option<&InstancePrior>,
) -> Vec<FeatureMp> {
    let sem = &cfg.semantic;
    let geo = &cfg.geometric;
    let instance: Vec<Option<usize>> = features
        .iter()
        .map(|f| prior.and_then(|p| p.instance_at(f.uv)))
        .collect();
    let num_instances = prior.map_or(0, |p| p.instances().len());
    let moments = group_moments(cfg, features, &instance, num_instances);
    features
        .iter()
        .zip(instance.iter().zip(&moments))
        .map(|(f, (&k, &stats))| {
            let (mp_ins, gamma_ins) = match (k, prior) {
                (Some(k), Some(p)) => {
                    let info = p.instances()[k].1;
                    if info.class_id < 0 {
                        (sem.unknown_class, sem.background_confidence)
                    } else {
                        (sem.class_prior(info.class_id), info.confidence)
                    }
                }
                _ => (sem.background, sem.background_confidence),
            };
            let geo_cue = f.reprojection_error.zip(stats).map(|(e, (mean, std))| {
                let e_ub = error_upper_bound(mean, std, geo.lambda, geo.e_min_px);
                let e_used = if std < geo.mean_rule_sigma_px {
                    mean
                } else {
                    e
                };
                (mp_geo(e_used, e_ub), geo_reliability(std, geo.sigma_g_px))
            });
            let (mp_geo_v, gamma_geo) = match geo_cue {
                Some((m, g)) => (Some(m), g),
                None => (None, 0.0),
            };
            let (gain, used) = match (cfg.fusion, mp_geo_v) {
                (FusionMode::Fusion, Some(_)) => (fusion_gain(gamma_ins, gamma_geo), true),
                (FusionMode::Fusion, None) | (FusionMode::InsOnly, _) => (0.0, true),
                (FusionMode::GeoOnly, Some(_)) => (1.0, true),
                (FusionMode::GeoOnly, None) => (1.0, false),
            };
            FeatureMp {
                instance: k,
                mp_ins,
                gamma_ins,
                mp_geo: mp_geo_v,
                gamma_geo,
                gain,
                m: fused_mp(mp_ins, mp_geo_v.unwrap_or(0.0), gain),
                used,
            }
        })
        .collect()
}

/// The geometric consistency C of the observation a featureless Gaussian takes inside each
/// instance (index = instance), for its adaptive rate α (Eq. alpha_rule).
///
/// With [`FeaturelessRule::InstanceFused`] that observation is built from the instance's
/// feature errors, so its consistency is theirs: C_k = exp(−σ_e,k / σ_c) with the instance's
/// population std of e (1 when none of its features has an error). With SPEC's
/// [`FeaturelessRule::MpIns`] the observation carries no geometric cue and C = 1.
pub fn instance_consistency(
    cfg: &MpConfig,
    features: &[FeatureObservation],
    mps: &[FeatureMp],
    prior: Option<&InstancePrior>,
) -> Vec<f32> {
    let Some(prior) = prior else {
        return Vec::new();
    };
    let mut moments = vec![Moments::default(); prior.instances().len()];
    if cfg.featureless == FeaturelessRule::InstanceFused {
        for (f, mp) in features.iter().zip(mps) {
            if let (Some(k), Some(e)) = (mp.instance, f.reprojection_error) {
                moments[k].push(e);
            }
        }
    }
    moments
        .iter()
        .map(|m| {
            m.mean_std().map_or(1.0, |(_, std)| {
                geometric_consistency(std, cfg.temporal.sigma_c_px)
            })
        })
        .collect()
}

/// The observation M̂ a visible Gaussian without associated features takes inside each
/// instance of the prior (index = instance), or `None` for no observation.
///
/// - [`FeaturelessRule::MpIns`] (SPEC): MP_ins of the instance (K = 0); none in the MP_geo-only
///   ablation.
/// - [`FeaturelessRule::InstanceFused`] (proposed deviation): the instance-level fusion
///   (1 − K_k) μ(cls_k) + K_k clip(μ_e / e_ub), K_k = Γ_geo,k / (Γ_ins,k + Γ_geo,k), from the
///   instance's feature statistics; it reduces to the SPEC rule when no feature of the instance
///   has an error. Without it an untextured mover that only geometry sees (a class −1 balloon)
///   is pulled to μ(−1) = 0.05 wherever no feature lies within r_s.
pub fn instance_motion(
    cfg: &MpConfig,
    features: &[FeatureObservation],
    mps: &[FeatureMp],
    prior: Option<&InstancePrior>,
) -> Vec<Option<f32>> {
    let Some(prior) = prior else {
        return Vec::new();
    };
    let sem = &cfg.semantic;
    let geo = &cfg.geometric;
    let mut moments = vec![Moments::default(); prior.instances().len()];
    for (f, mp) in features.iter().zip(mps) {
        if let (Some(k), Some(e)) = (mp.instance, f.reprojection_error) {
            moments[k].push(e);
        }
    }
    prior
        .instances()
        .iter()
        .zip(&moments)
        .map(|((_, info), m)| {
            let (mp_ins, gamma_ins) = if info.class_id < 0 {
                (sem.unknown_class, sem.background_confidence)
            } else {
                (sem.class_prior(info.class_id), info.confidence)
            };
            let geo_cue = match cfg.featureless {
                FeaturelessRule::MpIns => None,
                FeaturelessRule::InstanceFused => m.mean_std().map(|(mean, std)| {
                    let e_ub = error_upper_bound(mean, std, geo.lambda, geo.e_min_px);
                    (mp_geo(mean, e_ub), geo_reliability(std, geo.sigma_g_px))
                }),
            };
            match (cfg.fusion, geo_cue) {
                (FusionMode::GeoOnly, Some((g, _))) => Some(g),
                (FusionMode::GeoOnly, None) => None,
                (FusionMode::InsOnly, _) | (FusionMode::Fusion, None) => Some(mp_ins),
                (FusionMode::Fusion, Some((g, gamma_geo))) => {
                    Some(fused_mp(mp_ins, g, fusion_gain(gamma_ins, gamma_geo)))
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mp::types::InstanceInfo;
    use approx::assert_abs_diff_eq;

    fn feat(u: f32, v: f32, e: Option<f32>) -> FeatureObservation {
        FeatureObservation {
            uv: [u, v],
            level: 0,
            reprojection_error: e,
        }
    }

    /// 20×10 image, person (id 5, class 0, c 0.9) covering x in [0, 9], balloon (id 9, class −1,
    /// c 0.8) covering x in [10, 14]; background beyond.
    fn prior() -> InstancePrior {
        let (w, h) = (20, 10);
        let ids: Vec<u16> = (0..w * h)
            .map(|i| match i % w {
                0..=9 => 5,
                10..=14 => 9,
                _ => 0,
            })
            .collect();
        InstancePrior::new(
            w,
            h,
            &ids,
            &[
                (
                    5,
                    InstanceInfo {
                        class_id: 0,
                        confidence: 0.9,
                    },
                ),
                (
                    9,
                    InstanceInfo {
                        class_id: -1,
                        confidence: 0.8,
                    },
                ),
            ],
        )
        .unwrap()
    }

    #[test]
    fn mp_ins_and_gamma_ins() {
        let cfg = MpConfig::default();
        let f = [
            feat(2.0, 2.0, None),
            feat(12.0, 2.0, None),
            feat(18.0, 2.0, None),
        ];
        let out = feature_motion(&cfg, &f, Some(&prior()));
        assert_eq!((out[0].mp_ins, out[0].gamma_ins), (1.0, 0.9));
        assert_eq!((out[1].mp_ins, out[1].gamma_ins), (0.05, 0.1)); // class −1
        assert_eq!((out[2].mp_ins, out[2].gamma_ins), (0.05, 0.1)); // background
                                                                    // No geometric cue: K = 0, M_p = MP_ins.
        assert!(out.iter().all(|o| o.gain == 0.0 && o.m == o.mp_ins));
        let none = feature_motion(&cfg, &f, None);
        assert!(none.iter().all(|o| o.mp_ins == 0.05 && o.gamma_ins == 0.1));
    }

    #[test]
    fn mp_geo_instance_statistics_and_fusion() {
        let cfg = MpConfig::default();
        // Person errors 2, 4, 6: μ = 4, σ = sqrt(8/3) = 1.632993, e_ub = 4 + 2σ = 7.265986.
        let f = [
            feat(1.0, 1.0, Some(2.0)),
            feat(3.0, 5.0, Some(4.0)),
            feat(8.0, 8.0, Some(6.0)),
        ];
        let out = feature_motion(&cfg, &f, Some(&prior()));
        let e_ub = 4.0 + 2.0 * (8.0f32 / 3.0).sqrt();
        assert_abs_diff_eq!(out[0].mp_geo.unwrap(), 2.0 / e_ub, epsilon = 1e-6);
        assert_abs_diff_eq!(out[2].mp_geo.unwrap(), 6.0 / e_ub, epsilon = 1e-6);
        let gamma_geo = (-(8.0f32 / 3.0).sqrt()).exp(); // 0.195382
        assert_abs_diff_eq!(out[1].gamma_geo, gamma_geo, epsilon = 1e-6);
        let k = gamma_geo / (0.9 + gamma_geo);
        assert_abs_diff_eq!(out[1].gain, k, epsilon = 1e-6);
        assert_abs_diff_eq!(out[1].m, (1.0 - k) + k * 4.0 / e_ub, epsilon = 1e-6);
    }

    #[test]
    fn mp_geo_instance_mean_rule_and_e_min() {
        let cfg = MpConfig::default();
        // Errors 1.0 and 1.6 in the person: μ = 1.3, σ = 0.3 < 0.5 → both use μ;
        // e_ub = max(1.9, 2.5) = 2.5 → MP_geo = 0.52.
        let f = [feat(1.0, 1.0, Some(1.0)), feat(5.0, 5.0, Some(1.6))];
        let out = feature_motion(&cfg, &f, Some(&prior()));
        assert_abs_diff_eq!(out[0].mp_geo.unwrap(), 0.52, epsilon = 1e-6);
        assert_abs_diff_eq!(out[1].mp_geo.unwrap(), 0.52, epsilon = 1e-6);
    }

    #[test]
    fn mp_geo_neighbourhood_fallback() {
        let cfg = MpConfig::default();
        // Two uncovered level-0 features 5 px apart (≤ 3 + 3) share a neighbourhood, a third
        // one 40 px away is alone. Errors 3 and 5: μ = 4, σ = 1, e_ub = 6.
        let f = [
            feat(100.0, 100.0, Some(3.0)),
            feat(104.0, 103.0, Some(5.0)),
            feat(140.0, 100.0, Some(10.0)),
        ];
        let out = feature_motion(&cfg, &f, None);
        assert_abs_diff_eq!(out[0].mp_geo.unwrap(), 0.5, epsilon = 1e-6);
        assert_abs_diff_eq!(out[1].mp_geo.unwrap(), 5.0 / 6.0, epsilon = 1e-6);
        assert_abs_diff_eq!(out[0].gamma_geo, (-1.0f32).exp(), epsilon = 1e-6);
        // Alone: μ = 10, σ = 0 → e_ub = 10, MP_geo = 1, Γ_geo = 1, K = 1 / 1.1.
        assert_abs_diff_eq!(out[2].mp_geo.unwrap(), 1.0);
        assert_abs_diff_eq!(out[2].gain, 1.0 / 1.1, epsilon = 1e-6);
    }

    #[test]
    fn fusion_mode_ablations_fix_k() {
        let mut cfg = MpConfig::default();
        let f = [feat(1.0, 1.0, Some(2.0)), feat(3.0, 3.0, None)];
        cfg.fusion = FusionMode::InsOnly;
        let out = feature_motion(&cfg, &f, Some(&prior()));
        assert!(out.iter().all(|o| o.gain == 0.0 && o.m == 1.0 && o.used));
        cfg.fusion = FusionMode::GeoOnly;
        let out = feature_motion(&cfg, &f, Some(&prior()));
        assert_eq!(out[0].gain, 1.0);
        assert_eq!(out[0].m, out[0].mp_geo.unwrap());
        assert!(!out[1].used);
    }

    /// Two balloon (class −1) features with errors 4 and 5 and a person feature without one.
    fn balloon_and_person_features() -> [FeatureObservation; 3] {
        [
            feat(11.0, 1.0, Some(4.0)),
            feat(13.0, 8.0, Some(5.0)),
            feat(2.0, 2.0, None),
        ]
    }

    #[test]
    fn featureless_instance_observation() {
        let mut cfg = MpConfig::default();
        // Balloon (class −1) features with e = 4 and 5: μ = 4.5, σ = 0.5 → e_ub = 5.5,
        // MP_geo,k = 4.5 / 5.5, Γ_geo = e^−0.5, Γ_ins = c_bg = 0.1. Person has no error → μ = 1.
        let f = balloon_and_person_features();
        let p = prior();
        let mps = feature_motion(&cfg, &f, Some(&p));
        let inst = instance_motion(&cfg, &f, &mps, Some(&p));
        let g = (-0.5f32).exp();
        let k = g / (0.1 + g);
        assert_abs_diff_eq!(
            inst[1].unwrap(),
            (1.0 - k) * 0.05 + k * 4.5 / 5.5,
            epsilon = 1e-6
        );
        assert_eq!(inst[0], Some(1.0));
        cfg.featureless = FeaturelessRule::MpIns;
        let inst = instance_motion(&cfg, &f, &mps, Some(&p));
        assert_eq!(inst, vec![Some(1.0), Some(0.05)]);
        cfg.fusion = FusionMode::GeoOnly;
        assert_eq!(instance_motion(&cfg, &f, &mps, Some(&p)), vec![None, None]);
        assert!(instance_motion(&cfg, &f, &mps, None).is_empty());
    }

    #[test]
    fn featureless_observation_consistency_c() {
        // Balloon errors 4 and 5: σ_e,k = 0.5 → C_k = e^−0.5 (σ_c = 1); the person has no
        // error → C = 1. SPEC's MP_ins rule carries no geometry: C = 1 everywhere.
        let mut cfg = MpConfig::default();
        let f = balloon_and_person_features();
        let p = prior();
        let mps = feature_motion(&cfg, &f, Some(&p));
        let c = instance_consistency(&cfg, &f, &mps, Some(&p));
        assert_eq!(c.len(), 2);
        assert_eq!(c[0], 1.0);
        assert_abs_diff_eq!(c[1], (-0.5f32).exp(), epsilon = 1e-6);
        cfg.featureless = FeaturelessRule::MpIns;
        assert_eq!(
            instance_consistency(&cfg, &f, &mps, Some(&p)),
            vec![1.0, 1.0]
        );
        assert!(instance_consistency(&cfg, &f, &mps, None).is_empty());
    }

    #[test]
    fn invalid_features_are_named() {
        let cfg = MpConfig::default();
        let err = validate_features(&cfg, &[feat(f32::NAN, 0.0, None)]).unwrap_err();
        assert!(err.to_string().contains("feature 0"));
        let err = validate_features(&cfg, &[feat(0.0, 0.0, Some(-1.0))]).unwrap_err();
        assert!(err.to_string().contains("reprojection_error"));
        let mut f = feat(0.0, 0.0, None);
        f.level = 8;
        assert!(validate_features(&cfg, &[f]).is_err());
    }
}
