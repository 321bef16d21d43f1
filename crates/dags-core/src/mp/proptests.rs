//! Property tests: M ∈ [0, 1], α ∈ [α_min, α_max], α' ∈ [ρα_min, α_max], τ ≥ 0.5 and no NaN
//! for arbitrary inputs, including empty association sets, zero-variance instances, features
//! outside the image and degenerate priors.

use proptest::prelude::*;

use super::config::{FusionMode, MpConfig, TemporalMode, UncertaintyNorm};
use super::engine::{update, KeyframeInput};
use super::equations::{adaptive_alpha, modulated_alpha};
use super::types::{FeatureObservation, GaussianViews, InstanceInfo, InstancePrior, MpState};

const W: usize = 32;
const H: usize = 24;

fn feature() -> impl Strategy<Value = FeatureObservation> {
    (
        -4.0f32..36.0,
        -4.0f32..28.0,
        0u8..8,
        prop_oneof![
            Just(None),
            Just(Some(0.0f32)),
            (0.0f32..50.0).prop_map(Some)
        ],
    )
        .prop_map(|(u, v, level, e)| FeatureObservation {
            uv: [u, v],
            level,
            reprojection_error: e,
        })
}

fn prior() -> impl Strategy<Value = Option<InstancePrior>> {
    prop_oneof![
        Just(None),
        (
            proptest::collection::vec(0u16..4, W * H),
            proptest::collection::vec((-1i32..80, 0.0f32..=1.0), 3),
        )
            .prop_map(|(ids, infos)| {
                let table: Vec<_> = infos
                    .into_iter()
                    .enumerate()
                    .map(|(i, (class_id, confidence))| {
                        (
                            i as u16 + 1,
                            InstanceInfo {
                                class_id,
                                confidence,
                            },
                        )
                    })
                    .collect();
                InstancePrior::new(W, H, &ids, &table).ok()
            }),
    ]
}

fn config() -> impl Strategy<Value = MpConfig> {
    (
        0usize..3,
        0usize..3,
        any::<bool>(),
        0.0f32..0.5,
        0.5f32..1.0,
        0.01f32..1.0,
    )
        .prop_map(|(fusion, mode, minmax, a_lo, a_hi, rho)| {
            let mut cfg = MpConfig {
                fusion: [FusionMode::Fusion, FusionMode::InsOnly, FusionMode::GeoOnly][fusion],
                ..MpConfig::default()
            };
            cfg.temporal.mode = [
                TemporalMode::Adaptive,
                TemporalMode::Fixed,
                TemporalMode::Instant,
            ][mode];
            if minmax {
                cfg.temporal.uncertainty_norm = UncertaintyNorm::FrameMinmax;
            }
            cfg.temporal.alpha_min = a_lo;
            cfg.temporal.alpha_max = a_hi;
            cfg.scheduler.rho = rho;
            cfg
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn mp_update_stays_in_range_without_nan(
        cfg in config(),
        features in proptest::collection::vec(feature(), 0..40),
        prior in prior(),
        gauss in proptest::collection::vec(
            ((-2.0f32..34.0, -2.0f32..26.0), any::<bool>(), 0.0f32..=1.0), 0..60),
        refreshed in proptest::collection::vec(any::<bool>(), 1..4),
    ) {
        let uv: Vec<[f32; 2]> = gauss.iter().map(|((u, v), _, _)| [*u, *v]).collect();
        let visible: Vec<bool> = gauss.iter().map(|(_, v, _)| *v).collect();
        let mut state = MpState::new(gauss.len(), 0.05).unwrap();
        state.motion_prob = gauss.iter().map(|(_, _, m)| *m).collect();
        for &r in &refreshed {
            let rep = update(&cfg, &mut state, &KeyframeInput {
                image_width: W,
                image_height: H,
                features: &features,
                prior: prior.as_ref(),
                prior_refreshed: r,
                gaussians: GaussianViews { uv: &uv, visible: &visible },
            }).unwrap();
            prop_assert!(rep.tau >= 0.5 && rep.tau <= 1.0);
            prop_assert!((0.0..=1.0).contains(&rep.median_uncertainty));
            if let Some(f) = rep.flip_ratio { prop_assert!((0.0..=1.0).contains(&f)); }
            for fm in &rep.features {
                prop_assert!((0.0..=1.0).contains(&fm.m));
                prop_assert!((0.0..=1.0).contains(&fm.gain));
            }
            let t = &cfg.temporal;
            for i in 0..state.len() {
                prop_assert!((0.0..=1.0).contains(&state.motion_prob[i]));
                prop_assert!((0.0..=1.0).contains(&state.uncertainty[i]));
                if state.last_observed_keyframe[i] == rep.keyframe
                    && t.mode == TemporalMode::Adaptive
                {
                    let a = state.alpha[i];
                    prop_assert!(a >= cfg.scheduler.rho * t.alpha_min - 1e-6
                        && a <= t.alpha_max + 1e-6, "α' = {}", a);
                    if r {
                        prop_assert!(a >= t.alpha_min - 1e-6, "α = {}", a);
                    }
                }
                if state.last_observed_keyframe[i] != u32::MAX {
                    prop_assert!(!state.last_observation[i].is_nan());
                }
                prop_assert_eq!(state.dynamic[i], state.motion_prob[i] > rep.tau);
            }
        }
    }

    #[test]
    fn alpha_and_alpha_prime_bounds(
        u in -1.0f32..2.0, c in -1.0f32..2.0, a_lo in 0.0f32..0.5, span in 0.0f32..0.5,
        rho in 0.0f32..1.0, refreshed in any::<bool>(),
    ) {
        let a_hi = a_lo + span;
        let a = adaptive_alpha(u, c, a_lo, a_hi);
        prop_assert!(a >= a_lo && a <= a_hi);
        let ap = modulated_alpha(a, refreshed, rho);
        prop_assert!(ap >= rho * a_lo - 1e-7 && ap <= a_hi);
    }

    #[test]
    fn zero_variance_instance_is_finite(e in 0.0f32..20.0, n in 1usize..6) {
        // Every feature of one instance has the same error: σ_e = 0.
        let ids = vec![1u16; W * H];
        let prior = InstancePrior::new(W, H, &ids,
            &[(1, InstanceInfo { class_id: 0, confidence: 0.0 })]).unwrap();
        let features: Vec<_> = (0..n).map(|i| FeatureObservation {
            uv: [2.0 + 3.0 * i as f32, 5.0], level: 0, reprojection_error: Some(e),
        }).collect();
        let cfg = MpConfig::default();
        let out = super::observation::feature_motion(&cfg, &features, Some(&prior));
        for f in out {
            prop_assert!(f.m.is_finite() && f.gain == 1.0);
            prop_assert!((f.mp_geo.unwrap() - (e / e.max(2.5))).abs() < 1e-6);
        }
    }
}
