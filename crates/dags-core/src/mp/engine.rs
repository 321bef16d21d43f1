//! One MP update per keyframe (paper §A; SPEC, Motion probability and Data flow):
//! feature-level M_p ([`super::observation`]) → association ([`super::association`]) →
//! Gaussian-level observation M̂_G (Eq. mp_obs) → uncertainty U, Ũ, consistency C and rate α
//! (Eqs. mp_uncertainty, alpha_rule), the scheduler coupling α' = ρα (Eq. alpha_mod) →
//! temporal update (Eq. mp_temporal) → τ and labels (Eq. tau) → flip ratio.
//!
//! SPEC rules applied here:
//! - A visible Gaussian with no associated feature observes the covering instance's value
//!   ([`super::observation::instance_motion`]: SPEC's MP_ins with K = 0, or the proposed
//!   instance-level fusion) and keeps its state when no instance covers its pixel.
//! - Var({M_p}) and σ_e,G are population statistics of N(G); both are 0 for an empty N(G).
//! - Ũ is computed for every visible Gaussian (from M_{t−1}), also when it is not observed, so
//!   that Ū is a median over all of V^t.
//! - Labels M > τ are refreshed for every Gaussian with the keyframe's τ.

use rayon::prelude::*;

use super::association::FeatureGrid;
use super::config::{MpConfig, TemporalMode, UncertaintyNorm};
use super::equations::{
    adaptive_alpha, geometric_consistency, label_threshold, minmax_uncertainty, modulated_alpha,
    normalised_uncertainty, temporal_update, EntropyTable,
};
use super::median::masked_median_of_count;
use super::observation::{feature_motion, instance_motion, validate_features, FeatureMp};
use super::types::{FeatureObservation, GaussianViews, InstancePrior, MpState};
use crate::error::{CoreError, CoreResult};

const CHUNK: usize = 4096;

/// Everything one keyframe contributes to the MP update.
#[derive(Debug, Clone, Copy)]
pub struct KeyframeInput<'a> {
    pub image_width: usize,
    pub image_height: usize,
    pub features: &'a [FeatureObservation],
    /// The latest instance prior (refreshed at this keyframe or reused), `None` without any.
    pub prior: Option<&'a InstancePrior>,
    /// Whether segmentation ran for this keyframe (else α' = ρα).
    pub prior_refreshed: bool,
    pub gaussians: GaussianViews<'a>,
}

/// Summary of one update (also the scheduler's Ū input).
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateReport {
    /// Index of this keyframe among MP updates (0-based).
    pub keyframe: u32,
    /// τ = max(median M over visible, 0.5).
    pub tau: f32,
    /// Ū = median Ũ over visible Gaussians (0 when none is visible).
    pub median_uncertainty: f32,
    pub visible: usize,
    /// Visible Gaussians that received an observation M̂.
    pub observed: usize,
    /// Visible Gaussians labelled dynamic.
    pub visible_dynamic: usize,
    /// Share of Gaussians visible at this and the previous keyframe whose label changed
    /// (`None` when none is visible in both).
    pub flip_ratio: Option<f32>,
    /// Per-feature intermediate values, in input order.
    pub features: Vec<FeatureMp>,
}

/// Observation of one visible Gaussian: raw U, and (M̂, C) when observed.
#[inline]
fn observe(
    cfg: &MpConfig,
    entropy: &EntropyTable,
    grid: &FeatureGrid,
    prior_mp_ins: &impl Fn([f32; 2]) -> Option<f32>,
    uv: [f32; 2],
    m_prev: f32,
) -> (f32, Option<(f32, f32)>) {
    let t = &cfg.temporal;
    let a = grid.associate(uv);
    match a.observation() {
        Some(m_hat) => {
            let u = entropy.eval(m_prev) + t.lambda_u * a.mp_variance();
            let c = geometric_consistency(a.error_std(), t.sigma_c_px);
            (u, Some((m_hat, c)))
        }
        None => {
            let u = entropy.eval(m_prev);
            (u, prior_mp_ins(uv).map(|m| (m, 1.0)))
        }
    }
}

/// α' for an observed Gaussian.
#[inline]
fn rate(cfg: &MpConfig, u_tilde: f32, consistency: f32, refreshed: bool) -> f32 {
    let t = &cfg.temporal;
    let rho = cfg.scheduler.rho;
    match t.mode {
        TemporalMode::Instant => 1.0,
        TemporalMode::Fixed if t.rho_applies_to_fixed => {
            modulated_alpha(t.fixed_alpha, refreshed, rho)
        }
        TemporalMode::Fixed => t.fixed_alpha,
        TemporalMode::Adaptive => modulated_alpha(
            adaptive_alpha(u_tilde, consistency, t.alpha_min, t.alpha_max),
            refreshed,
            rho,
        ),
    }
}

fn check_inputs(cfg: &MpConfig, state: &MpState, input: &KeyframeInput<'_>) -> CoreResult<()> {
    let n = state.len();
    for (what, len) in [
        ("gaussian uv", input.gaussians.uv.len()),
        ("gaussian visible", input.gaussians.visible.len()),
    ] {
        if len != n {
            return Err(CoreError::Shape {
                what: what.into(),
                expected: format!("{n} (MpState length)"),
                got: len.to_string(),
            });
        }
    }
    if let Some(p) = input.prior {
        if p.width() != input.image_width || p.height() != input.image_height {
            return Err(CoreError::Shape {
                what: "instance prior".into(),
                expected: format!("{}×{}", input.image_width, input.image_height),
                got: format!("{}×{}", p.width(), p.height()),
            });
        }
    }
    let bad = input
        .gaussians
        .uv
        .par_chunks(CHUNK)
        .zip(input.gaussians.visible.par_chunks(CHUNK))
        .enumerate()
        .filter_map(|(c, (uv, vis))| {
            uv.iter()
                .zip(vis)
                .position(|(uv, &v)| v && !(uv[0].is_finite() && uv[1].is_finite()))
                .map(|i| c * CHUNK + i)
        })
        .min();
    if let Some(index) = bad {
        return Err(CoreError::NonFinite {
            what: format!("uv of visible gaussian {index}"),
            index,
        });
    }
    validate_features(cfg, input.features)
}

/// Runs one keyframe's MP update on `state` (see the module header for the steps).
pub fn update(
    cfg: &MpConfig,
    state: &mut MpState,
    input: &KeyframeInput<'_>,
) -> CoreResult<UpdateReport> {
    check_inputs(cfg, state, input)?;
    let keyframe = state.keyframes;
    let features = feature_motion(cfg, input.features, input.prior);
    let grid = FeatureGrid::build(
        cfg,
        input.image_width,
        input.image_height,
        input.features,
        &features,
    );
    let per_instance = instance_motion(cfg, input.features, &features, input.prior);
    let semantic_at = |uv: [f32; 2]| -> Option<f32> {
        let k = input.prior?.instance_at(uv)?;
        per_instance[k]
    };
    let refreshed = input.prior_refreshed;
    let u_max = cfg.uncertainty_max();
    let visible = input.gaussians.visible;
    let uvs = input.gaussians.uv;

    // Pass 1: observe (M̂ → last_observation, C → alpha scratch, raw U → uncertainty). With
    // SPEC's fixed normalisation the update is applied in the same pass.
    let fused = cfg.temporal.uncertainty_norm == UncertaintyNorm::SpecMax;
    let entropy = EntropyTable::new(cfg.temporal.epsilon);
    let floor = cfg.labels.tau_floor;
    let (observed, visible_count, mut at_most_floor) = (
        state.motion_prob.par_chunks_mut(CHUNK),
        state.last_observation.par_chunks_mut(CHUNK),
        state.last_observed_keyframe.par_chunks_mut(CHUNK),
        state.uncertainty.par_chunks_mut(CHUNK),
        state.alpha.par_chunks_mut(CHUNK),
        uvs.par_chunks(CHUNK),
        visible.par_chunks(CHUNK),
    )
        .into_par_iter()
        .map(|(m, obs, kf, unc, alpha, uv, vis)| {
            let (mut count, mut nv, mut low) = (0usize, 0usize, 0usize);
            let rows = m
                .iter_mut()
                .zip(obs.iter_mut())
                .zip(kf.iter_mut())
                .zip(unc.iter_mut())
                .zip(alpha.iter_mut())
                .zip(uv.iter().zip(vis));
            for (((((m, obs), kf), unc), alpha), (uv, &vis)) in rows {
                if !vis {
                    continue;
                }
                nv += 1;
                let (u, o) = observe(cfg, &entropy, &grid, &semantic_at, *uv, *m);
                if fused {
                    let u_tilde = normalised_uncertainty(u, u_max);
                    *unc = u_tilde;
                    if let Some((m_hat, c)) = o {
                        let a = rate(cfg, u_tilde, c, refreshed);
                        *m = temporal_update(*m, m_hat, a);
                        *alpha = a;
                        *obs = m_hat;
                        *kf = keyframe;
                        count += 1;
                    }
                    low += usize::from(*m <= floor);
                } else {
                    *unc = u;
                    if let Some((m_hat, c)) = o {
                        *alpha = c;
                        *obs = m_hat;
                        *kf = keyframe;
                        count += 1;
                    }
                }
            }
            (count, nv, low)
        })
        .reduce(|| (0, 0, 0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));

    if !fused {
        // The paper's per-frame min–max normalisation over the visible Gaussians.
        let (lo, hi) = state
            .uncertainty
            .par_iter()
            .zip(visible.par_iter())
            .filter(|(_, &v)| v)
            .map(|(u, _)| (*u, *u))
            .reduce(
                || (f32::INFINITY, f32::NEG_INFINITY),
                |a, b| (a.0.min(b.0), a.1.max(b.1)),
            );
        at_most_floor = (
            state.motion_prob.par_chunks_mut(CHUNK),
            state.last_observation.par_chunks(CHUNK),
            state.last_observed_keyframe.par_chunks(CHUNK),
            state.uncertainty.par_chunks_mut(CHUNK),
            state.alpha.par_chunks_mut(CHUNK),
            visible.par_chunks(CHUNK),
        )
            .into_par_iter()
            .map(|(m, obs, kf, unc, alpha, vis)| {
                let mut low = 0usize;
                for i in 0..m.len() {
                    if !vis[i] {
                        continue;
                    }
                    unc[i] = minmax_uncertainty(unc[i], lo, hi);
                    if kf[i] == keyframe {
                        let a = rate(cfg, unc[i], alpha[i], refreshed);
                        m[i] = temporal_update(m[i], obs[i], a);
                        alpha[i] = a;
                    }
                    low += usize::from(m[i] <= floor);
                }
                low
            })
            .sum();
    }

    // τ = max(median, floor) is the floor whenever the upper middle value is ≤ floor, which
    // the counts decide without a selection.
    let tau = if visible_count == 0 || at_most_floor > visible_count / 2 {
        floor
    } else {
        let median_m = masked_median_of_count(&state.motion_prob, visible, visible_count);
        label_threshold(median_m.unwrap_or(f32::NAN), floor)
    };
    let median_uncertainty =
        masked_median_of_count(&state.uncertainty, visible, visible_count).unwrap_or(0.0);

    // Labels for every Gaussian, flips over those visible now and at the previous keyframe.
    let (_, visible_dynamic, both, flips) = (
        state.dynamic.par_chunks_mut(CHUNK),
        state.visible_prev.par_chunks_mut(CHUNK),
        state.motion_prob.par_chunks(CHUNK),
        visible.par_chunks(CHUNK),
    )
        .into_par_iter()
        .map(|(lab, prev, m, vis)| {
            let (mut nv, mut nd, mut nb, mut nf) = (0usize, 0usize, 0usize, 0usize);
            for i in 0..m.len() {
                let new = m[i] > tau;
                if vis[i] {
                    nv += 1;
                    nd += usize::from(new);
                    if prev[i] {
                        nb += 1;
                        nf += usize::from(new != lab[i]);
                    }
                }
                lab[i] = new;
                prev[i] = vis[i];
            }
            (nv, nd, nb, nf)
        })
        .reduce(
            || (0, 0, 0, 0),
            |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2, a.3 + b.3),
        );
    state.keyframes += 1;
    Ok(UpdateReport {
        keyframe,
        tau,
        median_uncertainty,
        visible: visible_count,
        observed,
        visible_dynamic,
        flip_ratio: (both > 0).then(|| flips as f32 / both as f32),
        features,
    })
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

    /// 40×20 image; person (class 0, c 0.9) covers x < 10.
    fn person_prior() -> InstancePrior {
        let ids: Vec<u16> = (0..40 * 20)
            .map(|i| if i % 40 < 10 { 1 } else { 0 })
            .collect();
        let info = InstanceInfo {
            class_id: 0,
            confidence: 0.9,
        };
        InstancePrior::new(40, 20, &ids, &[(1, info)]).unwrap()
    }

    #[test]
    fn m_hat_observation_and_adaptive_update() {
        let cfg = MpConfig::default();
        // One background feature at (30, 10) with e = 0.5: alone → μ = 0.5, σ = 0 → mean rule,
        // MP_geo = 0.5 / 2.5 = 0.2, Γ_geo = 1, K = 1 / 1.1, M_p = 0.05/11 + 0.2·10/11 = 0.186364.
        let features = [feat(30.0, 10.0, Some(0.5))];
        let uv = [[30.0, 11.0], [5.0, 5.0], [20.0, 5.0], [30.0, 10.0]];
        let visible = [true, true, true, false];
        let mut state = MpState::new(4, 0.2);
        let prior = person_prior();
        let r = update(
            &cfg,
            &mut state,
            &KeyframeInput {
                image_width: 40,
                image_height: 20,
                features: &features,
                prior: Some(&prior),
                prior_refreshed: true,
                gaussians: GaussianViews {
                    uv: &uv,
                    visible: &visible,
                },
            },
        )
        .unwrap();
        let m_p = 0.05 / 11.0 + 0.2 * 10.0 / 11.0;
        assert_abs_diff_eq!(r.features[0].m, m_p, epsilon = 1e-6);
        // G0: one feature → M̂ = M_p, Var = 0, σ_e,G = 0 → C = 1;
        // U = H(0.2) = 0.500402, Ũ = 0.500402 / 0.943147 = 0.530566;
        // α = 0.05 + 0.55·(1 − 0.530566) = 0.308189; M = 0.2 + α (M_p − 0.2).
        let u_tilde = 0.500_402_4 / (std::f32::consts::LN_2 + 0.25);
        let alpha = 0.05 + 0.55 * (1.0 - u_tilde);
        assert_abs_diff_eq!(state.uncertainty[0], u_tilde, epsilon = 1e-5);
        assert_abs_diff_eq!(state.alpha[0], alpha, epsilon = 1e-5);
        assert_abs_diff_eq!(
            state.motion_prob[0],
            0.2 + alpha * (m_p - 0.2),
            epsilon = 1e-5
        );
        // G1: no feature, inside the person mask → M̂ = MP_ins = 1 with C = 1.
        assert_abs_diff_eq!(state.last_observation[1], 1.0);
        assert_abs_diff_eq!(state.motion_prob[1], 0.2 + alpha * 0.8, epsilon = 1e-5);
        // G2: no feature, no instance → state kept; G3 invisible → untouched.
        assert_eq!(state.motion_prob[2], 0.2);
        assert_eq!(state.motion_prob[3], 0.2);
        assert!(state.last_observation[2].is_nan());
        assert_eq!(r.observed, 2);
        assert_eq!(r.visible, 3);
        // τ: median of visible M {0.1886, 0.4465, 0.2} = 0.2 → τ = 0.5; nothing dynamic.
        assert_eq!(r.tau, 0.5);
        assert_eq!(r.visible_dynamic, 0);
        assert_eq!(r.flip_ratio, None);
        assert_abs_diff_eq!(r.median_uncertainty, u_tilde, epsilon = 1e-5);
    }

    #[test]
    fn alpha_prime_when_prior_not_refreshed_and_ablation_modes() {
        let mut cfg = MpConfig::default();
        let features = [feat(30.0, 10.0, Some(0.5))];
        let uv = [[30.0, 10.0]];
        let run = |cfg: &MpConfig, refreshed: bool| {
            let mut state = MpState::new(1, 0.2);
            update(
                cfg,
                &mut state,
                &KeyframeInput {
                    image_width: 40,
                    image_height: 20,
                    features: &features,
                    prior: None,
                    prior_refreshed: refreshed,
                    gaussians: GaussianViews {
                        uv: &uv,
                        visible: &[true],
                    },
                },
            )
            .unwrap();
            state
        };
        let fresh = run(&cfg, true);
        let stale = run(&cfg, false);
        assert_abs_diff_eq!(stale.alpha[0], 0.5 * fresh.alpha[0], epsilon = 1e-6);
        let m_p = 0.05 / 11.0 + 0.2 * 10.0 / 11.0;
        cfg.temporal.mode = TemporalMode::Instant;
        assert_abs_diff_eq!(run(&cfg, false).motion_prob[0], m_p, epsilon = 1e-6);
        cfg.temporal.mode = TemporalMode::Fixed;
        assert_abs_diff_eq!(
            run(&cfg, true).motion_prob[0],
            0.7 * 0.2 + 0.3 * m_p,
            epsilon = 1e-6
        );
        assert_abs_diff_eq!(run(&cfg, false).alpha[0], 0.15, epsilon = 1e-6);
    }

    #[test]
    fn frame_minmax_normalisation() {
        let mut cfg = MpConfig::default();
        cfg.temporal.uncertainty_norm = UncertaintyNorm::FrameMinmax;
        // Two visible Gaussians without features or prior: U = H(M) only; M = 0.5 → max, 0.1 →
        // min: Ũ = 1 and 0.
        let mut state = MpState::new(2, 0.0);
        state.motion_prob = vec![0.5, 0.1];
        let uv = [[1.0, 1.0], [2.0, 2.0]];
        let r = update(
            &cfg,
            &mut state,
            &KeyframeInput {
                image_width: 40,
                image_height: 20,
                features: &[],
                prior: None,
                prior_refreshed: false,
                gaussians: GaussianViews {
                    uv: &uv,
                    visible: &[true, true],
                },
            },
        )
        .unwrap();
        assert_eq!(state.uncertainty, vec![1.0, 0.0]);
        assert_abs_diff_eq!(r.median_uncertainty, 0.5);
    }

    #[test]
    fn flip_ratio_between_adjacent_keyframes() {
        let cfg = MpConfig::default();
        let prior = person_prior();
        // G0, G1 in the person mask start at M = 0.3; G2, G3 outside keep M = 0.1. Update 1:
        // Ũ = H(0.3)/U_max = 0.647685, α = 0.05 + 0.55·0.352315 = 0.243773, M = 0.470641 (static,
        // τ = 0.5). Update 2: Ũ = H(0.470641)/U_max = 0.733099, α = 0.196796,
        // M = 0.574817 > τ = 0.5 → G0, G1 flip: ratio 2/4.
        let mut state = MpState::new(4, 0.0);
        state.motion_prob = vec![0.3, 0.3, 0.1, 0.1];
        let uv = [[2.0, 2.0], [3.0, 3.0], [30.0, 3.0], [31.0, 3.0]];
        let input = KeyframeInput {
            image_width: 40,
            image_height: 20,
            features: &[],
            prior: Some(&prior),
            prior_refreshed: true,
            gaussians: GaussianViews {
                uv: &uv,
                visible: &[true; 4],
            },
        };
        let r1 = update(&cfg, &mut state, &input).unwrap();
        assert_eq!(r1.flip_ratio, None);
        assert_abs_diff_eq!(state.motion_prob[0], 0.470_641, epsilon = 1e-4);
        assert_eq!(state.dynamic, vec![false; 4]);
        let r2 = update(&cfg, &mut state, &input).unwrap();
        assert_abs_diff_eq!(state.motion_prob[0], 0.574_817, epsilon = 1e-4);
        assert_eq!(state.dynamic, vec![true, true, false, false]);
        assert_eq!(r2.flip_ratio, Some(0.5));
    }

    #[test]
    fn wrong_sizes_and_nan_are_errors() {
        let cfg = MpConfig::default();
        let mut state = MpState::new(2, 0.05);
        let uv = [[1.0, 1.0], [f32::NAN, 0.0]];
        let mut input = KeyframeInput {
            image_width: 40,
            image_height: 20,
            features: &[],
            prior: None,
            prior_refreshed: true,
            gaussians: GaussianViews {
                uv: &uv,
                visible: &[true, true],
            },
        };
        let err = update(&cfg, &mut state, &input).unwrap_err();
        assert!(err.to_string().contains("gaussian 1"), "{err}");
        input.gaussians.visible = &[true];
        assert!(update(&cfg, &mut state, &input).is_err());
        let prior = person_prior();
        input.gaussians.visible = &[true, false];
        input.prior = Some(&prior);
        input.image_width = 39;
        assert!(update(&cfg, &mut state, &input).is_err());
    }
}
