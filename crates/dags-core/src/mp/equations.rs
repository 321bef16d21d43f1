//! The scalar equations of paper §A and §B, one function each, in the order of SPEC's Motion
//! probability table. The engine ([`super::engine`]) and scheduler call these; the unit tests
//! below check each against hand-computed values and are named after the quantity.
//!
//! Every function is total: inputs outside the nominal range are clamped and 0/0 cases return
//! the documented neutral value instead of NaN.

/// Association weight w(p, G) = exp(−d² / 2σ_s²) for squared distance d² (px²).
#[inline]
pub fn association_weight(dist_sq: f32, sigma_s: f32) -> f32 {
    (-dist_sq / (2.0 * sigma_s * sigma_s)).exp()
}

/// Upper error bound e_ub = max(μ_e + λσ_e, e_min) of an instance or neighbourhood (px).
#[inline]
pub fn error_upper_bound(mean_e: f32, std_e: f32, lambda: f32, e_min: f32) -> f32 {
    (mean_e + lambda * std_e).max(e_min)
}

/// MP_geo(p) = clip(e / e_ub, 0, 1).
#[inline]
pub fn mp_geo(e: f32, e_ub: f32) -> f32 {
    if e_ub > 0.0 {
        (e / e_ub).clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// Geometric reliability Γ_geo = exp(−σ_e,k / σ_g).
#[inline]
pub fn geo_reliability(std_e: f32, sigma_g: f32) -> f32 {
    (-std_e.max(0.0) / sigma_g).exp()
}

/// Fusion gain K = Γ_geo / (Γ_ins + Γ_geo); 0 when both reliabilities are 0.
#[inline]
pub fn fusion_gain(gamma_ins: f32, gamma_geo: f32) -> f32 {
    let den = gamma_ins + gamma_geo;
    if den > 0.0 {
        (gamma_geo / den).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Fused feature MP M_p = (1 − K) MP_ins + K MP_geo.
#[inline]
pub fn fused_mp(mp_ins: f32, mp_geo: f32, gain: f32) -> f32 {
    ((1.0 - gain) * mp_ins + gain * mp_geo).clamp(0.0, 1.0)
}

/// Binary entropy −M ln(M + ε) − (1 − M) ln(1 − M + ε) (nats).
#[inline]
pub fn binary_entropy(m: f32, eps: f32) -> f32 {
    let m = m.clamp(0.0, 1.0);
    (-m * (m + eps).ln() - (1.0 - m) * (1.0 - m + eps).ln()).max(0.0)
}

/// [`binary_entropy`] tabulated on 16384 intervals of [0, 1] with linear interpolation (max
/// error ≈ 4e-5 nats next to 0 and 1, < 1e-7 inside [0.01, 0.99]): the per-Gaussian loop over a
/// million Gaussians would otherwise spend most of its time in two logarithms.
#[derive(Debug, Clone)]
pub struct EntropyTable {
    /// A fixed-size array, so that indices clamped below `INTERVALS` need no bounds check.
    values: Box<[f32; Self::INTERVALS + 1]>,
}

impl EntropyTable {
    const INTERVALS: usize = 16384;

    pub fn new(eps: f32) -> Self {
        let mut values = Box::new([0.0; Self::INTERVALS + 1]);
        for (i, v) in values.iter_mut().enumerate() {
            *v = binary_entropy(i as f32 / Self::INTERVALS as f32, eps);
        }
        Self { values }
    }

    #[inline]
    pub fn eval(&self, m: f32) -> f32 {
        let x = m.clamp(0.0, 1.0) * Self::INTERVALS as f32;
        // x ∈ [0, INTERVALS] (NaN → 0, as before): a plain truncation.
        let i = (x as u32 as usize).min(Self::INTERVALS - 1);
        let f = x - i as f32;
        self.values[i] + f * (self.values[i + 1] - self.values[i])
    }
}

/// Uncertainty U = H(M_{t−1}) + λ_u Var({M_p}).
#[inline]
pub fn uncertainty(m_prev: f32, var_mp: f32, lambda_u: f32, eps: f32) -> f32 {
    binary_entropy(m_prev, eps) + lambda_u * var_mp.max(0.0)
}

/// Ũ = U / U_max clamped to [0, 1] (SPEC's normalisation).
#[inline]
pub fn normalised_uncertainty(u: f32, u_max: f32) -> f32 {
    if u_max > 0.0 {
        (u / u_max).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Ũ = (U − min) / (max − min) within the frame (the paper's normalisation); 0 when the frame's
/// uncertainties are all equal.
#[inline]
pub fn minmax_uncertainty(u: f32, u_lo: f32, u_hi: f32) -> f32 {
    let span = u_hi - u_lo;
    if span > 0.0 {
        ((u - u_lo) / span).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Geometric consistency C = exp(−σ_e,G / σ_c).
#[inline]
pub fn geometric_consistency(std_e: f32, sigma_c: f32) -> f32 {
    (-std_e.max(0.0) / sigma_c).exp()
}

/// Adaptive rate α = clip(α_min + (α_max − α_min)(1 − Ũ) C, α_min, α_max).
#[inline]
pub fn adaptive_alpha(u_tilde: f32, consistency: f32, alpha_min: f32, alpha_max: f32) -> f32 {
    let u = u_tilde.clamp(0.0, 1.0);
    let c = consistency.clamp(0.0, 1.0);
    (alpha_min + (alpha_max - alpha_min) * (1.0 - u) * c).clamp(alpha_min, alpha_max)
}

/// Scheduler coupling α' = α when the prior was refreshed at this keyframe, ρα otherwise.
#[inline]
pub fn modulated_alpha(alpha: f32, refreshed: bool, rho: f32) -> f32 {
    if refreshed {
        alpha
    } else {
        rho * alpha
    }
}

/// Temporal update M_t = (1 − α) M_{t−1} + α M̂_t.
#[inline]
pub fn temporal_update(m_prev: f32, m_hat: f32, alpha: f32) -> f32 {
    ((1.0 - alpha) * m_prev + alpha * m_hat).clamp(0.0, 1.0)
}

/// Labelling threshold τ = max(median M, floor).
#[inline]
pub fn label_threshold(median_m: f32, floor: f32) -> f32 {
    if median_m.is_nan() {
        floor
    } else {
        median_m.max(floor)
    }
}

/// Tracking inconsistency R_t = clip(ē / e_ref, 0, 1); NaN ē (no correspondences) gives 1.
#[inline]
pub fn inconsistency_score(mean_error: f32, e_ref: f32) -> f32 {
    if mean_error.is_nan() {
        1.0
    } else {
        (mean_error / e_ref).clamp(0.0, 1.0)
    }
}

/// Trigger score S = w_u Ū + w_r R_t.
#[inline]
pub fn trigger_score(u_bar: f32, r_t: f32, w_u: f32, w_r: f32) -> f32 {
    w_u * u_bar + w_r * r_t
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn association_weight_w() {
        // d = 3 px, σ = 1.5 px: exp(−9 / 4.5) = e^−2.
        assert_abs_diff_eq!(association_weight(9.0, 1.5), 0.135_335_28, epsilon = 1e-7);
        assert_eq!(association_weight(0.0, 1.5), 1.0);
    }

    #[test]
    fn e_ub_error_upper_bound() {
        assert_abs_diff_eq!(error_upper_bound(4.0, 1.5, 2.0, 2.5), 7.0);
        assert_abs_diff_eq!(error_upper_bound(0.5, 0.3, 2.0, 2.5), 2.5); // e_min wins
    }

    #[test]
    fn mp_geo_clipped_ratio() {
        assert_abs_diff_eq!(mp_geo(3.5, 7.0), 0.5);
        assert_eq!(mp_geo(9.0, 7.0), 1.0);
        assert_eq!(mp_geo(0.0, 2.5), 0.0);
    }

    #[test]
    fn gamma_geo_reliability() {
        assert_abs_diff_eq!(geo_reliability(0.5, 1.0), 0.606_530_66, epsilon = 1e-7);
        assert_eq!(geo_reliability(0.0, 1.0), 1.0);
    }

    #[test]
    fn fusion_gain_k() {
        // Γ_ins = 0.9, Γ_geo = e^−0.5 = 0.60653: K = 0.60653 / 1.50653 = 0.40260.
        assert_abs_diff_eq!(fusion_gain(0.9, 0.606_530_66), 0.402_600_9, epsilon = 1e-6);
        assert_eq!(fusion_gain(0.0, 0.0), 0.0);
        assert_eq!(fusion_gain(0.0, 0.3), 1.0);
    }

    #[test]
    fn fused_mp_m_p() {
        // (1 − 0.25)·1.0 + 0.25·0.2 = 0.8.
        assert_abs_diff_eq!(fused_mp(1.0, 0.2, 0.25), 0.8);
    }

    #[test]
    fn binary_entropy_h() {
        assert_abs_diff_eq!(
            binary_entropy(0.5, 0.0),
            std::f32::consts::LN_2,
            epsilon = 1e-7
        );
        // M = 0.2: −0.2 ln 0.2 − 0.8 ln 0.8 = 0.321888 + 0.178515 = 0.500402.
        assert_abs_diff_eq!(binary_entropy(0.2, 0.0), 0.500_402_4, epsilon = 1e-6);
        assert_abs_diff_eq!(binary_entropy(0.0, 1e-6), 0.0, epsilon = 1e-5);
    }

    #[test]
    fn entropy_table_matches_binary_entropy() {
        let table = EntropyTable::new(1e-6);
        let mut worst_inside = 0.0f32;
        let mut worst = 0.0f32;
        for i in 0..=200_000 {
            let m = i as f32 / 200_000.0;
            let err = (table.eval(m) - binary_entropy(m, 1e-6)).abs();
            worst = worst.max(err);
            if (0.01..=0.99).contains(&m) {
                worst_inside = worst_inside.max(err);
            }
        }
        assert!(worst < 5e-5, "{worst}");
        assert!(worst_inside < 1e-6, "{worst_inside}");
    }

    #[test]
    fn uncertainty_u() {
        // H(0.2) + 1·0.04 = 0.540402.
        assert_abs_diff_eq!(
            uncertainty(0.2, 0.04, 1.0, 0.0),
            0.540_402_4,
            epsilon = 1e-6
        );
    }

    #[test]
    fn u_tilde_normalised_uncertainty() {
        // U_max = ln 2 + 1/4 = 0.943147; 0.540402 / 0.943147 = 0.572978.
        let u_max = std::f32::consts::LN_2 + 0.25;
        assert_abs_diff_eq!(
            normalised_uncertainty(0.540_402_4, u_max),
            0.572_978,
            epsilon = 1e-5
        );
        assert_eq!(normalised_uncertainty(2.0, u_max), 1.0);
        assert_abs_diff_eq!(minmax_uncertainty(0.3, 0.1, 0.5), 0.5, epsilon = 1e-7);
        assert_eq!(minmax_uncertainty(0.3, 0.3, 0.3), 0.0);
    }

    #[test]
    fn consistency_c() {
        assert_abs_diff_eq!(
            geometric_consistency(1.0, 1.0),
            0.367_879_44,
            epsilon = 1e-7
        );
    }

    #[test]
    fn alpha_adaptive_rate() {
        // 0.05 + 0.55·(1 − 0.4)·0.5 = 0.215.
        assert_abs_diff_eq!(adaptive_alpha(0.4, 0.5, 0.05, 0.6), 0.215, epsilon = 1e-7);
        assert_abs_diff_eq!(adaptive_alpha(0.0, 1.0, 0.05, 0.6), 0.6);
        assert_abs_diff_eq!(adaptive_alpha(1.0, 1.0, 0.05, 0.6), 0.05);
    }

    #[test]
    fn alpha_prime_modulated() {
        assert_abs_diff_eq!(modulated_alpha(0.4, false, 0.5), 0.2);
        assert_abs_diff_eq!(modulated_alpha(0.4, true, 0.5), 0.4);
    }

    #[test]
    fn m_t_temporal_update() {
        // 0.7·0.2 + 0.3·0.9 = 0.41.
        assert_abs_diff_eq!(temporal_update(0.2, 0.9, 0.3), 0.41, epsilon = 1e-7);
    }

    #[test]
    fn tau_label_threshold() {
        assert_eq!(label_threshold(0.3, 0.5), 0.5);
        assert_eq!(label_threshold(0.7, 0.5), 0.7);
        assert_eq!(label_threshold(f32::NAN, 0.5), 0.5);
    }

    #[test]
    fn r_t_inconsistency() {
        assert_abs_diff_eq!(inconsistency_score(1.0, 4.0), 0.25);
        assert_eq!(inconsistency_score(9.0, 4.0), 1.0);
    }

    #[test]
    fn s_trigger_score() {
        // 0.5·0.3 + 0.5·0.5 = 0.4.
        assert_abs_diff_eq!(trigger_score(0.3, 0.5, 0.5, 0.5), 0.4);
    }
}
