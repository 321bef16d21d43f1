//! Uncertainty-aware semantic-on-demand scheduler (paper §B, Eqs. U_bar, R_def,
//! trigger_score, trigger_rule; SPEC, Motion probability: scheduler row). Decides per keyframe
//! whether the semantic thread refreshes the instance prior; every decision is recorded.
//!
//! Timing: the decision for keyframe t is taken before its MP update, so it uses Ū of the most
//! recent MP update (keyframe t−1) and R_t of the tracker at t. The first keyframe always
//! segments (there is no prior to reuse). Δt counts keyframes since the last refresh. Without MP
//! (`u_bar = None`, the paper's "w/o MP" ablation) S = R_t.
//!
//! Extension (not in the paper; off unless `staleness_trigger` > 0): On-Demand also segments when
//! the last MP update saw more than `staleness_trigger` of its keyframe standing in front of the
//! mapped surface outside every mask in force (`KeyframeReport::uncovered_in_front`): a walker
//! that left the masks, which neither Ū nor R_t registers (docs/system.md).
//!
//! Extension (off unless `warmup_keyframes` > 1): the first `warmup_keyframes` keyframes all
//! segment. Until the MP state has seen a few keyframes, Ū and R_t say little, and the first
//! call may have returned nothing (a delayed detector; the corrupted-prior protocol's delay).

use serde::Serialize;

use super::config::{SchedulerConfig, SchedulerPolicy};
use super::equations::trigger_score;
use crate::error::{CoreError, CoreResult};

/// Why a keyframe did or did not segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecisionReason {
    /// First keyframe: no prior yet.
    Initial,
    /// Always policy.
    Always,
    /// Fixed-N policy, Δt = N.
    FixedInterval,
    /// On-Demand: S > θ.
    Score,
    /// On-Demand: Δt ≥ N_max.
    MaxInterval,
    /// On-Demand: the staleness signal above `staleness_trigger`.
    Staleness,
    /// One of the first `warmup_keyframes` keyframes.
    Warmup,
    /// Prior reused.
    Skip,
}

/// One recorded decision (for logs and plots).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Decision {
    /// Keyframe index.
    pub keyframe: u32,
    /// S (R_t alone without MP).
    pub score: f32,
    pub u_bar: Option<f32>,
    pub r_t: f32,
    /// The staleness signal of the last MP update (None before it or without MP).
    pub staleness: Option<f32>,
    /// Keyframes since the last refresh, before this decision.
    pub keyframes_since_refresh: Option<u32>,
    pub segment: bool,
    pub reason: DecisionReason,
}

/// Scheduler state: counters and the decision log.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Scheduler {
    cfg: SchedulerConfig,
    since_refresh: Option<u32>,
    calls: u32,
    decisions: Vec<Decision>,
}

impl Scheduler {
    pub fn new(cfg: SchedulerConfig) -> Self {
        Self {
            cfg,
            since_refresh: None,
            calls: 0,
            decisions: Vec::new(),
        }
    }

    pub fn config(&self) -> &SchedulerConfig {
        &self.cfg
    }

    /// Decides for keyframe `keyframe`; `u_bar` is Ū of the last MP update (None without MP),
    /// `r_t` the tracker's inconsistency, `staleness` the last update's uncovered in-front share
    /// (None: not known). All are in [0, 1]; a NaN or out-of-range value is an error naming the
    /// argument (and nothing is recorded).
    pub fn decide(
        &mut self,
        keyframe: u32,
        u_bar: Option<f32>,
        r_t: f32,
        staleness: Option<f32>,
    ) -> CoreResult<Decision> {
        let unit = |what: &str, v: f32| {
            if (0.0..=1.0).contains(&v) {
                Ok(v)
            } else {
                Err(CoreError::InvalidParameter {
                    what: what.into(),
                    reason: format!("must lie in [0, 1], got {v}"),
                })
            }
        };
        let r_t = unit("r_t", r_t)?;
        let u_bar = u_bar.map(|u| unit("u_bar", u)).transpose()?;
        let staleness = staleness.map(|s| unit("staleness", s)).transpose()?;
        let stale = self.cfg.staleness_trigger > 0.0
            && staleness.is_some_and(|s| s > self.cfg.staleness_trigger);
        let score = match u_bar {
            Some(u) => trigger_score(u, r_t, self.cfg.w_u, self.cfg.w_r),
            None => r_t,
        };
        // Δt at this keyframe: keyframes elapsed since the refresh.
        let dt = self.since_refresh.map(|d| d + 1);
        let reason = match (dt, self.cfg.policy) {
            (None, _) => DecisionReason::Initial,
            (Some(_), SchedulerPolicy::Always) => DecisionReason::Always,
            (Some(_), _) if self.decisions.len() < self.cfg.warmup_keyframes as usize => {
                DecisionReason::Warmup
            }
            (Some(d), SchedulerPolicy::FixedN) if d >= self.cfg.fixed_interval => {
                DecisionReason::FixedInterval
            }
            (Some(_), SchedulerPolicy::OnDemand) if score > self.cfg.theta => DecisionReason::Score,
            (Some(_), SchedulerPolicy::OnDemand) if stale => DecisionReason::Staleness,
            (Some(d), SchedulerPolicy::OnDemand) if d >= self.cfg.n_max => {
                DecisionReason::MaxInterval
            }
            _ => DecisionReason::Skip,
        };
        let segment = reason != DecisionReason::Skip;
        let decision = Decision {
            keyframe,
            score,
            u_bar,
            r_t,
            staleness,
            keyframes_since_refresh: dt,
            segment,
            reason,
        };
        if segment {
            self.calls += 1;
            self.since_refresh = Some(0);
        } else {
            self.since_refresh = dt;
        }
        self.decisions.push(decision);
        Ok(decision)
    }

    /// Segmentation calls so far.
    pub fn calls(&self) -> u32 {
        self.calls
    }

    pub fn decisions(&self) -> &[Decision] {
        &self.decisions
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(policy: SchedulerPolicy) -> SchedulerConfig {
        SchedulerConfig {
            policy,
            ..SchedulerConfig::default()
        }
    }

    #[test]
    fn s_threshold_and_n_max_rule() {
        let mut s = Scheduler::new(cfg(SchedulerPolicy::OnDemand));
        assert_eq!(
            s.decide(0, None, 0.0, None).unwrap().reason,
            DecisionReason::Initial
        );
        // S = 0.5·0.2 + 0.5·0.3 = 0.25 ≤ 0.35: skip.
        let d = s.decide(1, Some(0.2), 0.3, None).unwrap();
        assert!((d.score - 0.25).abs() < 1e-6 && !d.segment);
        // S = 0.5·0.4 + 0.5·0.4 = 0.4 > 0.35: segment.
        assert_eq!(
            s.decide(2, Some(0.4), 0.4, None).unwrap().reason,
            DecisionReason::Score
        );
        // Then 9 skips (Δt = 1..9) and the 10th keyframe forced by N_max = 10.
        for k in 3..12 {
            assert!(
                !s.decide(k, Some(0.0), 0.0, None).unwrap().segment,
                "keyframe {k}"
            );
        }
        let d = s.decide(12, Some(0.0), 0.0, None).unwrap();
        assert_eq!(
            (d.reason, d.keyframes_since_refresh),
            (DecisionReason::MaxInterval, Some(10))
        );
        assert_eq!(s.calls(), 3);
        assert_eq!(s.decisions().len(), 13);
    }

    #[test]
    fn the_first_warmup_keyframes_segment_whatever_s() {
        for policy in [SchedulerPolicy::OnDemand, SchedulerPolicy::FixedN] {
            let mut s = Scheduler::new(SchedulerConfig {
                warmup_keyframes: 3,
                ..cfg(policy)
            });
            let reasons: Vec<_> = (0..5)
                .map(|k| s.decide(k, Some(0.0), 0.0, None).unwrap().reason)
                .collect();
            assert_eq!(
                reasons,
                [
                    DecisionReason::Initial,
                    DecisionReason::Warmup,
                    DecisionReason::Warmup,
                    DecisionReason::Skip,
                    DecisionReason::Skip
                ],
                "{policy:?}"
            );
            // Δt restarts at the last warm-up call.
            assert_eq!(s.decisions()[4].keyframes_since_refresh, Some(2));
        }
    }

    #[test]
    fn always_and_fixed_n_counts() {
        let mut a = Scheduler::new(cfg(SchedulerPolicy::Always));
        let mut f = Scheduler::new(cfg(SchedulerPolicy::FixedN));
        for k in 0..31 {
            a.decide(k, Some(1.0), 1.0, None).unwrap();
            f.decide(k, Some(1.0), 1.0, None).unwrap();
        }
        assert_eq!(a.calls(), 31);
        // Keyframes 0, 10, 20, 30.
        assert_eq!(f.calls(), 4);
        assert!(f.decisions()[10].segment && !f.decisions()[9].segment);
    }

    #[test]
    fn without_mp_the_score_is_r_t() {
        let mut s = Scheduler::new(cfg(SchedulerPolicy::OnDemand));
        s.decide(0, None, 0.0, None).unwrap();
        let d = s.decide(1, None, 0.36, None).unwrap();
        assert!(d.segment && (d.score - 0.36).abs() < 1e-7);
        for (u_bar, r_t, name) in [
            (Some(f32::NAN), 0.5, "u_bar"),
            (Some(1.5), 0.5, "u_bar"),
            (Some(-0.1), 0.5, "u_bar"),
            (None, f32::NAN, "r_t"),
            (None, f32::INFINITY, "r_t"),
            (Some(0.5), -1.0, "r_t"),
        ] {
            let e = s.decide(2, u_bar, r_t, None).unwrap_err().to_string();
            assert!(e.contains(name) && e.contains("[0, 1]"), "{e}");
        }
        assert_eq!(s.decisions().len(), 2, "refused decisions are not recorded");
    }

    #[test]
    fn staleness_triggers_on_demand_only_when_switched_on_and_above_its_threshold() {
        let mut cfg = SchedulerConfig::default();
        let mut off = Scheduler::new(cfg.clone());
        cfg.staleness_trigger = 0.05;
        let mut on = Scheduler::new(cfg.clone());
        for s in [&mut off, &mut on] {
            s.decide(0, None, 0.0, None).unwrap();
        }
        // Below θ on S; staleness 0.08 > 0.05.
        assert_eq!(
            off.decide(1, Some(0.1), 0.1, Some(0.08)).unwrap().reason,
            DecisionReason::Skip
        );
        let d = on.decide(1, Some(0.1), 0.1, Some(0.08)).unwrap();
        assert_eq!(d.reason, DecisionReason::Staleness);
        assert!(d.segment && d.staleness == Some(0.08));
        // At the threshold, or unknown, it does not trigger.
        assert_eq!(
            on.decide(2, Some(0.1), 0.1, Some(0.05)).unwrap().reason,
            DecisionReason::Skip
        );
        assert_eq!(
            on.decide(3, Some(0.1), 0.1, None).unwrap().reason,
            DecisionReason::Skip
        );
        // Other policies ignore it.
        cfg.policy = SchedulerPolicy::FixedN;
        let mut fixed = Scheduler::new(cfg);
        fixed.decide(0, None, 0.0, None).unwrap();
        assert_eq!(
            fixed.decide(1, Some(0.1), 0.1, Some(0.9)).unwrap().reason,
            DecisionReason::Skip
        );
        let e = on
            .decide(4, Some(0.1), 0.1, Some(f32::NAN))
            .unwrap_err()
            .to_string();
        assert!(e.contains("staleness"), "{e}");
    }
}
