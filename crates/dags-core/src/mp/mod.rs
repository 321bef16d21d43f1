//! Motion-probability (MP) engine and semantic-on-demand scheduler (paper §A and §B; SPEC,
//! Motion probability). Everything here runs once per keyframe (SPEC, Data flow).
//!
//! - [`types`]: inputs (features with e(p), instance prior, projected Gaussians) and the
//!   per-Gaussian [`MpState`] (structure of arrays).
//! - [`observation`]: feature-level MP_ins, MP_geo, fusion gain K and M_p.
//! - [`association`]: Gaussian–feature association through a spatial hash.
//! - [`engine`]: Gaussian-level observation, adaptive temporal update, τ and labels.
//! - [`scheduler`]: S = w_u Ū + w_r R_t, the trigger rule and the decision log.
//! - [`equations`]: the scalar equations, one function each.
//! - [`metrics`]: label flip ratio and label accuracy against ground truth.
//! - [`config`]: [`MpConfig`] with SPEC's defaults (`configs/mp.yaml`).

pub mod association;
pub mod classes;
pub mod config;
pub mod engine;
pub mod equations;
mod median;
pub mod metrics;
pub mod observation;
pub mod scheduler;
pub mod types;

#[cfg(test)]
mod proptests;
#[cfg(test)]
mod scenario;

pub use config::{
    FeaturelessRule, FusionMode, MpConfig, SchedulerConfig, SchedulerPolicy, TemporalMode,
    UncertaintyNorm,
};
pub use engine::{update, update_with_workspace, KeyframeInput, MpWorkspace, UpdateReport};
pub use median::masked_median;
pub use scheduler::{Decision, DecisionReason, Scheduler};
pub use types::{FeatureObservation, GaussianViews, InstanceInfo, InstancePrior, MpState};
