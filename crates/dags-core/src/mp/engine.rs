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
//!   The consistency C of a featureless Gaussian's instance-fused observation is that of the
//!   features it is built from, exp(−σ_e,k / σ_c) of its instance
//!   ([`super::observation::instance_consistency`]; 1 under SPEC's MP_ins rule).
//! - Ũ is computed for every visible Gaussian (from M_{t−1}), also when it is not observed, so
//!   that Ū is a median over all of V^t.
//! - Labels M > τ are refreshed for every Gaussian with the keyframe's τ.
//!
//! Speed (issue #6: 1M Gaussians in ≤ 20 ms on 2 cores): the Gaussians are processed in a few
//! large blocks per thread; one pass observes, updates and histograms M and Ũ for the medians
//! ([`super::median`]); scratch memory (feature grid, entropy table, median buffers) lives in a
//! [`MpWorkspace`] that the owner of the state keeps across keyframes.

use rayon::prelude::*;

use super::association::{FeatureGrid, NO_INSTANCE};
use super::config::{MpConfig, TemporalMode, UncertaintyNorm};
use super::equations::{
    adaptive_alpha, geometric_consistency, label_threshold, minmax_uncertainty, modulated_alpha,
    normalised_uncertainty, temporal_update, EntropyTable,
};
use super::median::{
    add_histogram, bin_of, masked_median_from_histogram, Histogram, MedianScratch, BINS,
};
use super::observation::{
    feature_motion, instance_consistency, instance_motion, validate_features, FeatureMp,
};
use super::types::{FeatureObservation, GaussianViews, InstancePrior, MpState};
use crate::error::{CoreError, CoreResult};

/// Smallest block of Gaussians one task processes.
const MIN_BLOCK: usize = 8192;

/// Block length for `n` Gaussians: about four blocks per thread (enough to balance two cores
/// shared with other work, few enough that per-block histograms cost nothing).
fn block_len(n: usize) -> usize {
    let threads = rayon::current_num_threads().max(1);
    n.div_ceil(4 * threads).max(MIN_BLOCK)
}

/// Scratch memory reused across MP updates: the feature grid's buffers, the entropy table and
/// the median's candidate buffers. It carries nothing from one update to the next that changes
/// results (the table is rebuilt when ε changes), so one workspace may serve any state and
/// config; whoever owns the [`MpState`] (mapping) keeps one beside it.
#[derive(Debug, Clone, Default)]
pub struct MpWorkspace {
    grid: FeatureGrid,
    entropy: Option<(u32, EntropyTable)>,
    median: MedianScratch,
}

impl MpWorkspace {
    pub fn new() -> Self {
        Self::default()
    }
}

/// The entropy table for ε, built once and kept while ε stays the same.
fn cached_entropy(cache: &mut Option<(u32, EntropyTable)>, eps: f32) -> &EntropyTable {
    let bits = eps.to_bits();
    if cache.as_ref().is_some_and(|(b, _)| *b != bits) {
        *cache = None;
    }
    &cache
        .get_or_insert_with(|| (bits, EntropyTable::new(eps)))
        .1
}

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

/// The temporal-update constants of one keyframe, copied out of the config once so that the
/// per-Gaussian loop keeps them in registers.
#[derive(Debug, Clone, Copy)]
struct Temporal {
    mode: TemporalMode,
    rho_applies_to_fixed: bool,
    fixed_alpha: f32,
    alpha_min: f32,
    alpha_max: f32,
    rho: f32,
    refreshed: bool,
    lambda_u: f32,
    sigma_c: f32,
    u_max: f32,
}

impl Temporal {
    fn new(cfg: &MpConfig, refreshed: bool) -> Self {
        let t = &cfg.temporal;
        Self {
            mode: t.mode,
            rho_applies_to_fixed: t.rho_applies_to_fixed,
            fixed_alpha: t.fixed_alpha,
            alpha_min: t.alpha_min,
            alpha_max: t.alpha_max,
            rho: cfg.scheduler.rho,
            refreshed,
            lambda_u: t.lambda_u,
            sigma_c: t.sigma_c_px,
            u_max: cfg.uncertainty_max(),
        }
    }

    /// α' for an observed Gaussian.
    #[inline]
    fn rate(&self, u_tilde: f32, consistency: f32) -> f32 {
        match self.mode {
            TemporalMode::Instant => 1.0,
            TemporalMode::Fixed if self.rho_applies_to_fixed => {
                modulated_alpha(self.fixed_alpha, self.refreshed, self.rho)
            }
            TemporalMode::Fixed => self.fixed_alpha,
            TemporalMode::Adaptive => modulated_alpha(
                adaptive_alpha(u_tilde, consistency, self.alpha_min, self.alpha_max),
                self.refreshed,
                self.rho,
            ),
        }
    }
}

/// The observation a featureless visible Gaussian takes from the instance covering it.
#[derive(Debug, Clone, Copy)]
struct Semantic<'a> {
    prior: Option<&'a InstancePrior>,
    /// Per instance of the prior: M̂ ([`instance_motion`]) and C ([`instance_consistency`]).
    motion: &'a [Option<f32>],
    consistency: &'a [f32],
}

impl Semantic<'_> {
    /// (M̂, C) at the projected mean, `None` without an observation.
    #[inline]
    fn at(&self, uv: [f32; 2]) -> Option<(f32, f32)> {
        let k = self.prior?.instance_at(uv)?;
        let m = self.motion.get(k).copied().flatten()?;
        Some((m, self.consistency.get(k).copied().unwrap_or(1.0)))
    }
}

/// Everything the per-Gaussian pass reads besides the state.
struct Pass<'a> {
    temporal: Temporal,
    entropy: &'a EntropyTable,
    grid: &'a FeatureGrid,
    semantic: Semantic<'a>,
    keyframe: u32,
    /// SPEC's fixed normalisation: update in the same pass.
    fused: bool,
    floor: f32,
    /// N(G) from the features on the Gaussian's side of the masks (`association.same_instance`).
    labelled: bool,
}

impl Pass<'_> {
    /// Observation of one visible Gaussian: raw U, and (M̂, C) when observed.
    #[inline]
    fn observe(&self, uv: [f32; 2], m_prev: f32) -> (f32, Option<(f32, f32)>) {
        let t = &self.temporal;
        let a = if self.labelled {
            let instance = self.semantic.prior.and_then(|p| p.instance_at(uv));
            self.grid
                .associate_within(uv, instance.map_or(NO_INSTANCE, |k| k as u32))
        } else {
            self.grid.associate(uv)
        };
        match a.observation() {
            Some(m_hat) => {
                let u = self.entropy.eval(m_prev) + t.lambda_u * a.mp_variance();
                let c = geometric_consistency(a.error_std(), t.sigma_c);
                (u, Some((m_hat, c)))
            }
            None => {
                let u = self.entropy.eval(m_prev);
                (u, self.semantic.at(uv))
            }
        }
    }

    /// Pass 1 over one block of Gaussians: observe (M̂ → last_observation, C → alpha scratch,
    /// raw U → uncertainty); with SPEC's fixed normalisation also the update and the
    /// histograms. A function of its own (not a closure) so that the compiler knows the
    /// state's slices alias nothing else.
    #[allow(clippy::too_many_arguments)]
    fn observe_block(
        &self,
        m: &mut [f32],
        obs: &mut [f32],
        kf: &mut [u32],
        unc: &mut [f32],
        alpha: &mut [f32],
        uv: &[[f32; 2]],
        vis: &[bool],
    ) -> BlockTotals {
        let mut t = BlockTotals::new();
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
            t.visible += 1;
            let (u, o) = self.observe(*uv, *m);
            if self.fused {
                let u_tilde = normalised_uncertainty(u, self.temporal.u_max);
                *unc = u_tilde;
                if let Some((m_hat, c)) = o {
                    let a = self.temporal.rate(u_tilde, c);
                    *m = temporal_update(*m, m_hat, a);
                    *alpha = a;
                    *obs = m_hat;
                    *kf = self.keyframe;
                    t.observed += 1;
                }
                t.count_final(*m, u_tilde, self.floor);
            } else {
                *unc = u;
                t.u_range = (t.u_range.0.min(u), t.u_range.1.max(u));
                if let Some((m_hat, c)) = o {
                    *alpha = c;
                    *obs = m_hat;
                    *kf = self.keyframe;
                    t.observed += 1;
                }
            }
        }
        t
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
    validate_features(cfg, input.features)
}

/// Index of the first visible Gaussian with a non-finite projection, if any.
fn first_bad_projection(views: &GaussianViews<'_>) -> Option<usize> {
    let block = block_len(views.uv.len());
    views
        .uv
        .par_chunks(block)
        .zip(views.visible.par_chunks(block))
        .enumerate()
        .filter_map(|(c, (uv, vis))| {
            // Branch-free scan first (vectorises); the position only for a bad block.
            let bad = |(uv, &v): (&[f32; 2], &bool)| v & !(uv[0].is_finite() & uv[1].is_finite());
            if !uv.iter().zip(vis).fold(false, |acc, x| acc | bad(x)) {
                return None;
            }
            uv.iter().zip(vis).position(bad).map(|i| c * block + i)
        })
        .min()
}

/// Counts and histograms of one block of the per-Gaussian pass.
struct BlockTotals {
    observed: usize,
    visible: usize,
    /// Visible Gaussians with M ≤ τ floor after the update.
    at_most_floor: usize,
    /// Range of the raw U (for the frame min–max normalisation).
    u_range: (f32, f32),
    /// Histograms of the updated M and of Ũ over the visible Gaussians (when final).
    hist_m: Box<Histogram>,
    hist_u: Box<Histogram>,
}

impl BlockTotals {
    fn new() -> Self {
        Self {
            observed: 0,
            visible: 0,
            at_most_floor: 0,
            u_range: (f32::INFINITY, f32::NEG_INFINITY),
            hist_m: Box::new([0; BINS]),
            hist_u: Box::new([0; BINS]),
        }
    }

    fn merge(mut self, other: Self) -> Self {
        self.observed += other.observed;
        self.visible += other.visible;
        self.at_most_floor += other.at_most_floor;
        self.u_range = (
            self.u_range.0.min(other.u_range.0),
            self.u_range.1.max(other.u_range.1),
        );
        add_histogram(&mut self.hist_m, &other.hist_m);
        add_histogram(&mut self.hist_u, &other.hist_u);
        self
    }

    /// Counts M (after the update) and Ũ of a visible Gaussian.
    #[inline]
    fn count_final(&mut self, m: f32, u_tilde: f32, floor: f32) {
        self.at_most_floor += usize::from(m <= floor);
        self.hist_m[bin_of(m)] += u32::from(m >= 0.0);
        self.hist_u[bin_of(u_tilde)] += u32::from(u_tilde >= 0.0);
    }
}

/// Runs one keyframe's MP update on `state` (see the module header for the steps) with fresh
/// scratch memory; [`update_with_workspace`] reuses it across keyframes.
pub fn update(
    cfg: &MpConfig,
    state: &mut MpState,
    input: &KeyframeInput<'_>,
) -> CoreResult<UpdateReport> {
    update_with_workspace(cfg, state, input, &mut MpWorkspace::default())
}

/// [`update`] with the scratch memory of `workspace` (same results).
pub fn update_with_workspace(
    cfg: &MpConfig,
    state: &mut MpState,
    input: &KeyframeInput<'_>,
    workspace: &mut MpWorkspace,
) -> CoreResult<UpdateReport> {
    check_inputs(cfg, state, input)?;
    let MpWorkspace {
        grid,
        entropy,
        median,
    } = workspace;
    let entropy = cached_entropy(entropy, cfg.temporal.epsilon);
    let labelled = cfg.association.same_instance && input.prior.is_some();
    // The per-feature step is serial; it overlaps the projection check.
    let (bad, (features, per_instance)) = rayon::join(
        || first_bad_projection(&input.gaussians),
        || {
            let features = feature_motion(cfg, input.features, input.prior);
            grid.fill_cells(
                cfg,
                input.image_width,
                input.image_height,
                input.features,
                &features,
                labelled,
            );
            let per_instance = (
                instance_motion(cfg, input.features, &features, input.prior),
                instance_consistency(cfg, input.features, &features, input.prior),
            );
            (features, per_instance)
        },
    );
    if let Some(index) = bad {
        return Err(CoreError::NonFinite {
            what: format!("uv of visible gaussian {index}"),
            index,
        });
    }
    let keyframe = state.keyframes;
    let visible = input.gaussians.visible;
    let uvs = input.gaussians.uv;
    let block = block_len(state.len());
    let floor = cfg.labels.tau_floor;
    let temporal = Temporal::new(cfg, input.prior_refreshed);
    let fused = cfg.temporal.uncertainty_norm == UncertaintyNorm::SpecMax;
    let pass = Pass {
        temporal,
        entropy,
        grid,
        semantic: Semantic {
            prior: input.prior,
            motion: &per_instance.0,
            consistency: &per_instance.1,
        },
        keyframe,
        fused,
        floor,
        labelled,
    };

    // Pass 1 (with SPEC's fixed normalisation the only pass over the state before the labels).
    let mut totals = (
        state.motion_prob.par_chunks_mut(block),
        state.last_observation.par_chunks_mut(block),
        state.last_observed_keyframe.par_chunks_mut(block),
        state.uncertainty.par_chunks_mut(block),
        state.alpha.par_chunks_mut(block),
        uvs.par_chunks(block),
        visible.par_chunks(block),
    )
        .into_par_iter()
        .map(|(m, obs, kf, unc, alpha, uv, vis)| {
            pass.observe_block(m, obs, kf, unc, alpha, uv, vis)
        })
        .reduce(BlockTotals::new, BlockTotals::merge);

    if !fused {
        // The paper's per-frame min–max normalisation over the visible Gaussians.
        let (lo, hi) = totals.u_range;
        let pass2 = (
            state.motion_prob.par_chunks_mut(block),
            state.last_observation.par_chunks(block),
            state.last_observed_keyframe.par_chunks(block),
            state.uncertainty.par_chunks_mut(block),
            state.alpha.par_chunks_mut(block),
            visible.par_chunks(block),
        )
            .into_par_iter()
            .map(|(m, obs, kf, unc, alpha, vis)| {
                let mut t = BlockTotals::new();
                for i in 0..m.len() {
                    if !vis[i] {
                        continue;
                    }
                    unc[i] = minmax_uncertainty(unc[i], lo, hi);
                    if kf[i] == keyframe {
                        let a = temporal.rate(unc[i], alpha[i]);
                        m[i] = temporal_update(m[i], obs[i], a);
                        alpha[i] = a;
                    }
                    t.count_final(m[i], unc[i], floor);
                }
                t
            })
            .reduce(BlockTotals::new, BlockTotals::merge);
        totals.at_most_floor = pass2.at_most_floor;
        totals.hist_m = pass2.hist_m;
        totals.hist_u = pass2.hist_u;
    }
    let visible_count = totals.visible;

    // τ = max(median, floor) is the floor whenever the upper middle value is ≤ floor, which
    // the counts decide without a selection.
    let tau = if visible_count == 0 || totals.at_most_floor > visible_count / 2 {
        floor
    } else {
        let median_m =
            masked_median_from_histogram(&state.motion_prob, visible, &totals.hist_m, median);
        label_threshold(median_m.unwrap_or(f32::NAN), floor)
    };
    let median_uncertainty =
        masked_median_from_histogram(&state.uncertainty, visible, &totals.hist_u, median)
            .unwrap_or(0.0);

    // Labels for every Gaussian, flips over those visible now and at the previous keyframe.
    let (visible_dynamic, both, flips) = (
        state.dynamic.par_chunks_mut(block),
        state.visible_prev.par_chunks_mut(block),
        state.motion_prob.par_chunks(block),
        visible.par_chunks(block),
    )
        .into_par_iter()
        .map(|(lab, prev, m, vis)| {
            // Branch-free (non-short-circuit `&`) so that the loop vectorises.
            let (mut nd, mut nb, mut nf) = (0usize, 0usize, 0usize);
            for (((lab, prev), &m), &vis) in lab.iter_mut().zip(prev.iter_mut()).zip(m).zip(vis) {
                let new = m > tau;
                let both = vis & *prev;
                nd += usize::from(vis & new);
                nb += usize::from(both);
                nf += usize::from(both & (new != *lab));
                *lab = new;
                *prev = vis;
            }
            (nd, nb, nf)
        })
        .reduce(|| (0, 0, 0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));
    state.keyframes += 1;
    Ok(UpdateReport {
        keyframe,
        tau,
        median_uncertainty,
        visible: visible_count,
        observed: totals.observed,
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
        let mut state = MpState::new(4, 0.2).unwrap();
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
    fn same_instance_association_keeps_each_side_of_the_mask_apart() {
        // A person feature just inside the mask (x < 10) and a background feature just outside;
        // G0 lies outside the mask, G1 inside, each within r_0 = 3 px of both features.
        let features = [feat(9.0, 10.0, Some(6.0)), feat(11.5, 10.0, Some(0.2))];
        let uv = [[11.0, 10.0], [8.8, 10.0]];
        let prior = person_prior();
        let run = |same_instance: bool| {
            let mut cfg = MpConfig::default();
            cfg.temporal.mode = TemporalMode::Instant;
            cfg.association.same_instance = same_instance;
            let mut state = MpState::new(2, 0.2).unwrap();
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
                        visible: &[true, true],
                    },
                },
            )
            .unwrap();
            (state.motion_prob, [r.features[0].m, r.features[1].m])
        };
        let (m, [person, background]) = run(true);
        assert!(person > background + 0.3, "{person} {background}");
        assert_abs_diff_eq!(m[0], background, epsilon = 1e-6);
        assert_abs_diff_eq!(m[1], person, epsilon = 1e-6);
        // SPEC's association averages both sides: each Gaussian lands strictly between, at the
        // kernel-weighted mean w = exp(-d^2 / 2 sigma^2), sigma = 1.5 px.
        let (m, _) = run(false);
        let w = |d: f32| (-d * d / (2.0 * 1.5 * 1.5)).exp();
        let mean = |dp: f32, db: f32| (w(dp) * person + w(db) * background) / (w(dp) + w(db));
        assert_abs_diff_eq!(m[0], mean(2.0, 0.5), epsilon = 1e-5);
        assert_abs_diff_eq!(m[1], mean(0.2, 2.7), epsilon = 1e-5);
    }

    #[test]
    fn alpha_prime_when_prior_not_refreshed_and_ablation_modes() {
        let mut cfg = MpConfig::default();
        let features = [feat(30.0, 10.0, Some(0.5))];
        let uv = [[30.0, 10.0]];
        let run = |cfg: &MpConfig, refreshed: bool| {
            let mut state = MpState::new(1, 0.2).unwrap();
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
        let mut state = MpState::new(2, 0.0).unwrap();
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
        let mut state = MpState::new(4, 0.0).unwrap();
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
    fn reused_workspace_gives_the_results_of_fresh_scratch() {
        // One workspace serves two states, image sizes and a change of ε; every update must
        // equal the update with fresh scratch memory.
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(21);
        let prior = person_prior();
        let mut workspace = MpWorkspace::new();
        let mut cfg = MpConfig::default();
        for round in 0..6 {
            if round == 3 {
                cfg.temporal.epsilon = 1e-3;
                cfg.temporal.uncertainty_norm = UncertaintyNorm::FrameMinmax;
            }
            let (w, h) = if round % 2 == 0 { (40, 20) } else { (64, 48) };
            let n = 500 + 300 * (round % 2);
            let features: Vec<_> = (0..60)
                .map(|_| {
                    let e = rng.random_bool(0.8).then(|| rng.random_range(0.0..4.0));
                    let mut f = feat(
                        rng.random_range(0.0..w as f32),
                        rng.random_range(0.0..h as f32),
                        e,
                    );
                    f.level = rng.random_range(0..4);
                    f
                })
                .collect();
            let uv: Vec<[f32; 2]> = (0..n)
                .map(|_| {
                    [
                        rng.random_range(0.0..w as f32),
                        rng.random_range(0.0..h as f32),
                    ]
                })
                .collect();
            let visible: Vec<bool> = (0..n).map(|_| rng.random_bool(0.9)).collect();
            let mut fresh = MpState::new(n, 0.2).unwrap();
            for m in fresh.motion_prob.iter_mut() {
                *m = rng.random_range(0.0..1.0);
            }
            let mut reused = fresh.clone();
            let input = KeyframeInput {
                image_width: w,
                image_height: h,
                features: &features,
                prior: (w == 40).then_some(&prior),
                prior_refreshed: round % 3 == 0,
                gaussians: GaussianViews {
                    uv: &uv,
                    visible: &visible,
                },
            };
            for _ in 0..2 {
                let a = update(&cfg, &mut fresh, &input).unwrap();
                let b = update_with_workspace(&cfg, &mut reused, &input, &mut workspace).unwrap();
                assert_eq!(a, b);
                assert!(a.observed > 0 && a.visible > 0);
            }
            // NaN (never observed) compares unequal: compare bit patterns.
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&fresh.last_observation),
                bits(&reused.last_observation)
            );
            assert_eq!(fresh.motion_prob, reused.motion_prob);
            assert_eq!(fresh.uncertainty, reused.uncertainty);
            assert_eq!(fresh.alpha, reused.alpha);
            assert_eq!(fresh.dynamic, reused.dynamic);
        }
    }

    #[test]
    fn wrong_sizes_and_nan_are_errors() {
        let cfg = MpConfig::default();
        let mut state = MpState::new(2, 0.05).unwrap();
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
