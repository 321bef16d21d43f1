//! Epipolar verification and static recovery (paper §C, "Densification with Epipolar-Geometry
//! Verification"; SPEC, Tracking: depth transfer at small baselines).
//!
//! The MP engine alone cannot make a confidently detected static person (a poster, someone
//! seated) static: MP_ins keeps pulling M up at every refresh (docs/mp.md). Here, at each
//! keyframe:
//!
//! 1. candidates are Gaussians labelled dynamic (M > τ) whose projection lies inside an
//!    instance mask of the keyframe, dilated by `boundary_px` (so the band a loose mask spills
//!    onto background is included);
//! 2. each candidate's check is the median e(p) of the keyframe's features within
//!    `radius_px` of its projection and, with `same_surface_m` > 0, whose sensor depth lies
//!    within `same_surface_m` of the Gaussian's camera-z depth in the keyframe (the features
//!    on its own surface: a person's Gaussian is not judged by the wall features around its
//!    silhouette), each
//!    divided by 1.2^level of its keypoint: e(p) is the
//!    packet's depth-transfer error of the feature
//!    against the co-visible keyframe t* (the feature's t* observation back-projected with its
//!    depth, moved by the relative pose, projected: [`crate::map::packet`]); static when below
//!    `threshold_px` with at least `min_features` features. It is a stricter test than the
//!    point-to-epipolar-line distance of [`crate::tracking::epipolar`] (2D instead of 1D) and
//!    holds at every baseline where depth exists;
//! 3. a passed check extends the Gaussian's streak (`DensifyStats::recovered_views`), a
//!    failed one resets it; a candidate without `min_features` features (on its surface) takes
//!    its instance's verdict when the instance has enough checks, else keeps its streak;
//! 4. a Gaussian whose streak reached `keyframes` is *recovered*: it takes no fused
//!    observation from the engine at this keyframe but a geometry-only one (K = 1): M ← M +
//!    α (M̂_geo − M), M̂_geo the median MP_geo of the features near it — until a check fails;
//! 5. the recovered region (mask pixels within `radius_px` of passing features, with sensor
//!    depth, that the keyframe's render leaves uncovered, alpha < 0.5) is densified with
//!    static Gaussians ([`crate::mapping::densify::densify_recovered_region`]).
//!
//! `enabled: false` is the paper's "w/o epi-verify" ablation.

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, CoreResult};
use crate::mp::observation::FeatureMp;
use crate::mp::{FeatureObservation, InstancePrior};

/// The ORB pyramid's scale factor (SPEC, Tracking: 8 levels, 1.2).
const ORB_SCALE: f32 = 1.2;

/// Settings of the recovery (`map.recovery` in `configs/map.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecoveryConfig {
    pub enabled: bool,
    /// A check passes when the median e(p) near the Gaussian is below this (px). The paper's
    /// ε = 1 px bounds a point-to-line distance (1D); e(p) is a 2D transfer error, about √2
    /// larger for the same isotropic keypoint noise, hence 1.5.
    pub threshold_px: f32,
    /// Features within this distance of a Gaussian's projection are its matches (px).
    pub radius_px: f32,
    /// Candidates lie inside the instance masks dilated by this (px).
    pub boundary_px: usize,
    /// Fewest features behind a check.
    pub min_features: usize,
    /// Consecutive passed checks before a Gaussian is recovered.
    pub keyframes: u8,
    /// Rate of the geometry-only observation.
    pub alpha: f32,
    /// Pixel stride of the recovered region's densification (0 = none).
    pub densify_stride: usize,
    /// A candidate without `min_features` features of its own takes its instance's verdict:
    /// passed when at least this share of the instance's checks passed (with at least
    /// `instance_min_checks` of them), failed below half of it.
    pub instance_pass_ratio: f32,
    pub instance_min_checks: usize,
    /// A feature is one of a Gaussian's matches only when its sensor depth is within this of
    /// the Gaussian's depth in the keyframe (m); features without depth then never are.
    /// 0 = off (every feature within `radius_px`).
    pub same_surface_m: f32,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            threshold_px: 1.5,
            radius_px: 10.0,
            boundary_px: 10,
            min_features: 2,
            keyframes: 2,
            alpha: 0.5,
            densify_stride: 4,
            instance_pass_ratio: 0.9,
            instance_min_checks: 10,
            same_surface_m: 0.1,
        }
    }
}

impl RecoveryConfig {
    pub fn validate(&self) -> CoreResult<()> {
        let bad = |field: &str, reason: String| CoreError::InvalidParameter {
            what: format!("map config field `recovery.{field}`"),
            reason,
        };
        for (field, v) in [
            ("threshold_px", self.threshold_px),
            ("radius_px", self.radius_px),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, format!("must be positive and finite, got {v}")));
            }
        }
        if !(0.0..=1.0).contains(&self.instance_pass_ratio) {
            return Err(bad(
                "instance_pass_ratio",
                format!("must be in [0, 1], got {}", self.instance_pass_ratio),
            ));
        }
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(bad(
                "alpha",
                format!("must be in (0, 1], got {}", self.alpha),
            ));
        }
        if !(self.same_surface_m.is_finite() && self.same_surface_m >= 0.0) {
            return Err(bad(
                "same_surface_m",
                format!(
                    "must be non-negative and finite, got {}",
                    self.same_surface_m
                ),
            ));
        }
        if self.keyframes == 0 {
            return Err(bad("keyframes", "must be at least 1".into()));
        }
        if self.min_features == 0 {
            return Err(bad("min_features", "must be at least 1".into()));
        }
        if self.boundary_px > 256 {
            return Err(bad(
                "boundary_px",
                format!("must be at most 256, got {}", self.boundary_px),
            ));
        }
        Ok(())
    }
}

/// Features bucketed on a grid of `radius`-sized cells, for the neighbours of a point.
struct FeatureBuckets {
    cell: f32,
    cols: usize,
    rows: usize,
    buckets: Vec<Vec<u32>>,
}

impl FeatureBuckets {
    fn new(features: &[FeatureObservation], width: usize, height: usize, cell: f32) -> Self {
        let cols = (width as f32 / cell).ceil().max(1.0) as usize;
        let rows = (height as f32 / cell).ceil().max(1.0) as usize;
        let mut buckets = vec![Vec::new(); cols * rows];
        for (i, f) in features.iter().enumerate() {
            let (cx, cy) = ((f.uv[0] / cell).floor(), (f.uv[1] / cell).floor());
            if cx >= 0.0 && cy >= 0.0 && (cx as usize) < cols && (cy as usize) < rows {
                buckets[cy as usize * cols + cx as usize].push(i as u32);
            }
        }
        Self {
            cell,
            cols,
            rows,
            buckets,
        }
    }

    /// Indices of the features within `radius` of `uv`.
    fn near<'a>(
        &'a self,
        features: &'a [FeatureObservation],
        uv: [f32; 2],
        radius: f32,
    ) -> impl Iterator<Item = usize> + 'a {
        let (cx, cy) = ((uv[0] / self.cell).floor(), (uv[1] / self.cell).floor());
        let (cx, cy) = (cx as i64, cy as i64);
        let r2 = radius * radius;
        (cy - 1..=cy + 1)
            .flat_map(move |y| (cx - 1..=cx + 1).map(move |x| (x, y)))
            .filter(move |&(x, y)| {
                x >= 0 && y >= 0 && (x as usize) < self.cols && (y as usize) < self.rows
            })
            .flat_map(move |(x, y)| self.buckets[y as usize * self.cols + x as usize].iter())
            .map(|&i| i as usize)
            .filter(move |&i| {
                let f = &features[i];
                let (dx, dy) = (f.uv[0] - uv[0], f.uv[1] - uv[1]);
                dx * dx + dy * dy <= r2
            })
    }
}

/// The instance masks of `prior` dilated by `radius` px (square window).
fn dilated_mask(prior: &InstancePrior, radius: usize) -> Vec<bool> {
    let (w, h) = (prior.width(), prior.height());
    let mut mask: Vec<bool> = (0..w * h)
        .map(|i| {
            prior
                .instance_at([(i % w) as f32, (i / w) as f32])
                .is_some()
        })
        .collect();
    if radius == 0 {
        return mask;
    }
    // Separable max filter: rows, then columns, with running counts.
    let mut tmp = vec![false; w * h];
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        let mut count = 0usize;
        count += row.iter().take(radius).filter(|&&v| v).count();
        for x in 0..w {
            if x + radius < w {
                count += usize::from(row[x + radius]);
            }
            tmp[y * w + x] = count > 0;
            if x >= radius {
                count -= usize::from(row[x - radius]);
            }
        }
    }
    for x in 0..w {
        let mut count = 0usize;
        count += (0..radius.min(h)).filter(|&y| tmp[y * w + x]).count();
        for y in 0..h {
            if y + radius < h {
                count += usize::from(tmp[(y + radius) * w + x]);
            }
            mask[y * w + x] = count > 0;
            if y >= radius {
                count -= usize::from(tmp[(y - radius) * w + x]);
            }
        }
    }
    mask
}

fn median(values: &mut [f32]) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f32::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}

/// The checks of one keyframe (steps 1–3 of the module header).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecoveryChecks {
    /// Per Gaussian: recovered at this keyframe (streak ≥ `keyframes` after this check).
    pub recovered: Vec<bool>,
    /// Candidates checked, passed and failed.
    pub checked: usize,
    pub passed: usize,
    pub failed: usize,
    /// Candidates without features of their own that took their instance's passing verdict.
    pub inherited: usize,
    /// Per feature: a passing check used it (the densification region's seeds).
    pub passing_features: Vec<bool>,
}

/// The Gaussians as the keyframe sees them: projection, visibility and depth (camera z, m).
#[derive(Debug, Clone, Copy)]
pub struct CandidateViews<'a> {
    pub uv: &'a [[f32; 2]],
    pub visible: &'a [bool],
    pub depth: &'a [f32],
}

/// The keyframe's features with their sensor depth (m), in the same order.
#[derive(Debug, Clone, Copy)]
pub struct CheckFeatures<'a> {
    pub observations: &'a [FeatureObservation],
    pub depth: &'a [Option<f32>],
}

/// Steps 1–3: checks every candidate and updates `streaks` in place.
pub fn check_candidates(
    config: &RecoveryConfig,
    motion_prob: &[f32],
    tau: f32,
    views: CandidateViews<'_>,
    features: CheckFeatures<'_>,
    prior: &InstancePrior,
    streaks: &mut [u8],
) -> CoreResult<RecoveryChecks> {
    let n = motion_prob.len();
    let CandidateViews { uv, visible, depth } = views;
    let feature_depth = features.depth;
    let features = features.observations;
    if feature_depth.len() != features.len() {
        return Err(CoreError::Shape {
            what: "recovery feature depth".into(),
            expected: features.len().to_string(),
            got: feature_depth.len().to_string(),
        });
    }
    for (what, len) in [
        ("uv", uv.len()),
        ("visible", visible.len()),
        ("depth", depth.len()),
        ("streaks", streaks.len()),
    ] {
        if len != n {
            return Err(CoreError::Shape {
                what: format!("recovery {what}"),
                expected: n.to_string(),
                got: len.to_string(),
            });
        }
    }
    let (w, h) = (prior.width(), prior.height());
    let region = dilated_mask(prior, config.boundary_px);
    let buckets = FeatureBuckets::new(features, w, h, config.radius_px);
    let mut out = RecoveryChecks {
        recovered: vec![false; n],
        passing_features: vec![false; features.len()],
        ..RecoveryChecks::default()
    };
    let mut errors: Vec<f32> = Vec::new();
    let mut near: Vec<usize> = Vec::new();
    // Per instance: checks passed and made (for the candidates without features).
    let mut per_instance = vec![(0usize, 0usize); prior.instances().len()];
    // Candidates left for their instance's verdict, with that instance.
    let mut unchecked: Vec<(usize, Option<usize>)> = Vec::new();
    for i in 0..n {
        let p = uv[i];
        let in_region = visible[i]
            && p[0] >= 0.0
            && p[1] >= 0.0
            && (p[0] as usize) < w
            && (p[1] as usize) < h
            && region[p[1] as usize * w + p[0] as usize];
        // A recovered Gaussian stays a candidate after its M fell below τ: its checks go on
        // until one fails.
        let candidate = in_region && (motion_prob[i] > tau || streaks[i] >= config.keyframes);
        if !candidate {
            if motion_prob[i] <= tau && streaks[i] < config.keyframes {
                streaks[i] = 0;
            }
            continue;
        }
        let instance = prior.instance_at(p);
        errors.clear();
        near.clear();
        let same_surface = |k: usize| {
            config.same_surface_m <= 0.0
                || feature_depth[k].is_some_and(|z| (z - depth[i]).abs() <= config.same_surface_m)
        };
        for k in buckets.near(features, p, config.radius_px) {
            if !same_surface(k) {
                continue;
            }
            if let Some(e) = features[k].reprojection_error.filter(|e| e.is_finite()) {
                // In level-0 pixels of the feature's pyramid level: a keypoint of level l is
                // located to 1.2^l px.
                errors.push(e / ORB_SCALE.powi(i32::from(features[k].level)));
                near.push(k);
            }
        }
        if errors.len() < config.min_features {
            unchecked.push((i, instance));
            continue;
        }
        out.checked += 1;
        let passed = median(&mut errors).is_some_and(|m| m < config.threshold_px);
        if let Some(k) = instance {
            per_instance[k].0 += usize::from(passed);
            per_instance[k].1 += 1;
        }
        if passed {
            out.passed += 1;
            streaks[i] = streaks[i].saturating_add(1);
            for &k in &near {
                let e = features[k].reprojection_error.unwrap_or(f32::INFINITY)
                    / ORB_SCALE.powi(i32::from(features[k].level));
                out.passing_features[k] |= e < config.threshold_px;
            }
        } else {
            out.failed += 1;
            streaks[i] = 0;
        }
        out.recovered[i] = streaks[i] >= config.keyframes;
    }
    for (i, instance) in unchecked {
        let verdict = instance.and_then(|k| {
            let (passed, made) = per_instance[k];
            (made >= config.instance_min_checks).then(|| passed as f32 / made as f32)
        });
        match verdict {
            Some(r) if r >= config.instance_pass_ratio => {
                streaks[i] = streaks[i].saturating_add(1);
                out.inherited += 1;
            }
            Some(r) if r < 0.5 * config.instance_pass_ratio => streaks[i] = 0,
            _ => {}
        }
        out.recovered[i] = streaks[i] >= config.keyframes;
    }
    Ok(out)
}

/// Step 4: the geometry-only observation of the recovered Gaussians, from the MP_geo of the
/// features near each (the engine's per-feature values of this keyframe). Returns how many
/// took one.
#[allow(clippy::too_many_arguments)]
pub fn geometry_only_update(
    config: &RecoveryConfig,
    recovered: &[bool],
    uv: &[[f32; 2]],
    features: &[FeatureObservation],
    feature_mp: &[FeatureMp],
    prior: &InstancePrior,
    motion_prob: &mut [f32],
) -> usize {
    let (width, height) = (prior.width(), prior.height());
    let buckets = FeatureBuckets::new(features, width, height, config.radius_px);
    // A Gaussian without features near it takes its instance's median MP_geo.
    let mut by_instance: Vec<Vec<f32>> = vec![Vec::new(); prior.instances().len()];
    for (f, mp) in features.iter().zip(feature_mp) {
        if let (Some(k), Some(g)) = (prior.instance_at(f.uv), mp.mp_geo) {
            by_instance[k].push(g);
        }
    }
    let instance_geo: Vec<Option<f32>> = by_instance.iter_mut().map(|v| median(v)).collect();
    let mut geo: Vec<f32> = Vec::new();
    let mut updated = 0;
    for i in (0..motion_prob.len()).filter(|&i| recovered[i]) {
        geo.clear();
        geo.extend(
            buckets
                .near(features, uv[i], config.radius_px)
                .filter_map(|k| feature_mp.get(k).and_then(|f| f.mp_geo)),
        );
        let m_hat =
            median(&mut geo).or_else(|| prior.instance_at(uv[i]).and_then(|k| instance_geo[k]));
        if let Some(m_hat) = m_hat {
            let m = &mut motion_prob[i];
            *m = (*m + config.alpha * (m_hat - *m)).clamp(0.0, 1.0);
            updated += 1;
        }
    }
    updated
}

/// Step 5's region: mask pixels within `radius_px` of a passing feature, where `alpha`
/// (the keyframe's render) is below 0.5.
pub fn recovered_region(
    config: &RecoveryConfig,
    prior: &InstancePrior,
    features: &[FeatureObservation],
    passing: &[bool],
    alpha: Option<&[f32]>,
) -> Vec<bool> {
    let (w, h) = (prior.width(), prior.height());
    let mut region = vec![false; w * h];
    let r = config.radius_px;
    for (f, _) in features.iter().zip(passing).filter(|(_, &p)| p) {
        let (x0, x1) = (
            (f.uv[0] - r).max(0.0) as usize,
            ((f.uv[0] + r) as usize).min(w - 1),
        );
        let (y0, y1) = (
            (f.uv[1] - r).max(0.0) as usize,
            ((f.uv[1] + r) as usize).min(h - 1),
        );
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f32 - f.uv[0], y as f32 - f.uv[1]);
                if dx * dx + dy * dy <= r * r
                    && prior.instance_at([x as f32, y as f32]).is_some()
                    && alpha.is_none_or(|a| a[y * w + x] < 0.5)
                {
                    region[y * w + x] = true;
                }
            }
        }
    }
    region
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mp::InstanceInfo;

    fn prior(w: usize, h: usize, x0: usize, x1: usize) -> InstancePrior {
        let ids: Vec<u16> = (0..w * h)
            .map(|i| u16::from((x0..x1).contains(&(i % w))))
            .collect();
        let info = InstanceInfo {
            class_id: 0,
            confidence: 0.9,
        };
        InstancePrior::new(w, h, &ids, &[(1, info)]).unwrap()
    }

    fn feature(u: f32, v: f32, e: Option<f32>) -> FeatureObservation {
        FeatureObservation {
            uv: [u, v],
            level: 0,
            reprojection_error: e,
        }
    }

    /// Checks with every Gaussian and every feature at 1 m (one surface).
    fn check(
        cfg: &RecoveryConfig,
        m: &[f32],
        uv: &[[f32; 2]],
        visible: &[bool],
        feats: &[FeatureObservation],
        p: &InstancePrior,
        streaks: &mut [u8],
    ) -> CoreResult<RecoveryChecks> {
        let depth = vec![1.0; uv.len()];
        let feature_depth = vec![Some(1.0); feats.len()];
        check_candidates(
            cfg,
            m,
            0.5,
            CandidateViews {
                uv,
                visible,
                depth: &depth,
            },
            CheckFeatures {
                observations: feats,
                depth: &feature_depth,
            },
            p,
            streaks,
        )
    }

    #[test]
    fn dilation_widens_the_mask_by_the_radius() {
        let p = prior(20, 3, 8, 10);
        let m = dilated_mask(&p, 2);
        let row: Vec<bool> = m[20..40].to_vec();
        let expected: Vec<bool> = (0..20).map(|x| (6..12).contains(&x)).collect();
        assert_eq!(row, expected);
    }

    #[test]
    fn passing_checks_recover_after_consecutive_keyframes_and_a_failure_resets() {
        let cfg = RecoveryConfig::default();
        let p = prior(40, 20, 10, 30);
        // Gaussian 0: dynamic, inside the mask, static features around it.
        // Gaussian 1: dynamic, inside, moving features (large e(p)).
        // Gaussian 2: dynamic, outside the image (no check).
        // Gaussian 3: static (M ≤ τ): never a candidate.
        let m = [0.9, 0.9, 0.9, 0.1];
        let uv = [[15.0, 10.0], [28.0, 10.0], [2.0 - 10.0, 10.0], [15.0, 10.0]];
        let visible = [true; 4];
        let feats = vec![
            feature(14.0, 9.0, Some(0.3)),
            feature(16.0, 11.0, Some(0.5)),
            feature(15.0, 12.0, None),
            feature(27.0, 10.0, Some(6.0)),
            feature(29.0, 9.0, Some(4.0)),
        ];
        let mut streaks = [0u8; 4];
        let first = check(&cfg, &m, &uv, &visible, &feats, &p, &mut streaks).unwrap();
        assert_eq!(streaks, [1, 0, 0, 0]);
        assert_eq!(first.recovered, [false; 4]);
        assert_eq!((first.checked, first.passed, first.failed), (2, 1, 1));
        assert_eq!(first.passing_features, [true, true, false, false, false]);
        let second = check(&cfg, &m, &uv, &visible, &feats, &p, &mut streaks).unwrap();
        assert_eq!(streaks, [2, 0, 0, 0]);
        assert_eq!(second.recovered, [true, false, false, false]);
        // A failed check ends the recovery.
        let moved = vec![
            feature(14.0, 9.0, Some(3.0)),
            feature(16.0, 11.0, Some(2.5)),
        ];
        let third = check(&cfg, &m, &uv, &visible, &moved, &p, &mut streaks).unwrap();
        assert_eq!(streaks[0], 0);
        assert!(!third.recovered[0]);
        // Too few features: no check, the streak stays.
        let mut s = [1u8, 0, 0, 0];
        let lone = vec![feature(14.0, 9.0, Some(0.1))];
        let r = check(&cfg, &m, &uv, &visible, &lone, &p, &mut s).unwrap();
        assert_eq!((r.checked, s[0]), (0, 1));
        assert!(check(&cfg, &m[..3], &uv, &visible, &feats, &p, &mut streaks).is_err());
    }

    #[test]
    fn only_features_on_the_gaussians_own_surface_judge_it() {
        // A person's Gaussian at 1.2 m inside its mask; around it, wall features at 3 m that
        // transfer well (static) and features on the person at 1.25 m that do not.
        let p = prior(40, 20, 10, 30);
        let m = [0.9f32];
        let uv = [[20.0f32, 10.0]];
        let feats = vec![
            feature(18.0, 9.0, Some(0.2)),
            feature(22.0, 11.0, Some(0.3)),
            feature(20.0, 13.0, Some(0.4)),
            feature(19.0, 10.0, Some(5.0)),
            feature(21.0, 9.0, Some(7.0)),
        ];
        let feature_depth = [Some(3.0), Some(3.0), Some(3.0), Some(1.25), Some(1.25)];
        let run = |same_surface_m: f32, gaussian_depth: f32| {
            let cfg = RecoveryConfig {
                same_surface_m,
                keyframes: 1,
                ..RecoveryConfig::default()
            };
            let mut streaks = [0u8];
            check_candidates(
                &cfg,
                &m,
                0.5,
                CandidateViews {
                    uv: &uv,
                    visible: &[true],
                    depth: &[gaussian_depth],
                },
                CheckFeatures {
                    observations: &feats,
                    depth: &feature_depth,
                },
                &p,
                &mut streaks,
            )
            .unwrap()
        };
        let verdict = |c: RecoveryChecks| (c.passed, c.failed, c.recovered[0]);
        // Gate on: the two person features (median 6 px) fail it.
        assert_eq!(verdict(run(0.1, 1.2)), (0, 1, false));
        // Gate off: the median of all five (0.4 px) passes and recovers the person.
        assert_eq!(verdict(run(0.0, 1.2)), (1, 0, true));
        // A Gaussian with unknown depth has no same-surface features: no check.
        assert_eq!(run(0.1, f32::NAN).checked, 0);
        let bad = RecoveryConfig {
            same_surface_m: -1.0,
            ..RecoveryConfig::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("same_surface_m"));
    }

    #[test]
    fn the_geometry_only_observation_moves_m_by_alpha_towards_the_median_mp_geo() {
        let cfg = RecoveryConfig::default();
        let feats = vec![feature(5.0, 5.0, Some(0.2)), feature(7.0, 5.0, Some(0.4))];
        let fmp = |g: Option<f32>| FeatureMp {
            instance: Some(0),
            mp_ins: 0.9,
            gamma_ins: 0.9,
            mp_geo: g,
            gamma_geo: 1.0,
            gain: 0.5,
            m: 0.5,
            used: true,
        };
        let feature_mp = vec![fmp(Some(0.1)), fmp(Some(0.3))];
        let mut m = [0.9f32, 0.9];
        let p = prior(20, 20, 0, 20);
        let n = geometry_only_update(
            &cfg,
            &[true, false],
            &[[6.0, 5.0], [6.0, 5.0]],
            &feats,
            &feature_mp,
            &p,
            &mut m,
        );
        assert_eq!(n, 1);
        // Median MP_geo 0.2: 0.9 + 0.5 (0.2 - 0.9) = 0.55; the other untouched.
        assert!((m[0] - 0.55).abs() < 1e-6, "{}", m[0]);
        assert_eq!(m[1], 0.9);
    }

    #[test]
    fn the_region_is_uncovered_mask_pixels_near_passing_features() {
        let cfg = RecoveryConfig {
            radius_px: 2.0,
            ..RecoveryConfig::default()
        };
        let p = prior(20, 10, 5, 15);
        let feats = vec![feature(5.0, 5.0, Some(0.1)), feature(12.0, 5.0, Some(0.1))];
        let mut alpha = vec![0.0f32; 200];
        alpha[5 * 20 + 12] = 0.9; // covered already
        let region = recovered_region(&cfg, &p, &feats, &[true, false], Some(&alpha));
        // Around (5, 5) only, and only mask pixels (x ≥ 5).
        assert!(region[5 * 20 + 5] && region[5 * 20 + 7] && !region[5 * 20 + 4]);
        assert!(!region[5 * 20 + 12] && !region[5 * 20 + 11]);
        // The half disc x ≥ 5 of radius 2: 5 + 3 + 1 pixels.
        assert_eq!(region.iter().filter(|&&r| r).count(), 9);
    }
}
