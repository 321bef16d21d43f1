//! The Gaussian mapping back-end's algorithms (paper §C–§D; SPEC, Mapping): the loss L_G and
//! its gradients ([`losses`]), Adam ([`adam`]), 3DGS densification / pruning with the hard
//! budget ([`densify`]) and the config ([`config`], `configs/mapping.yaml`). The per-keyframe
//! orchestration lives in [`crate::pipeline::MappingLoop`].

pub mod adam;
pub mod config;
pub mod densify;
pub mod losses;

pub use config::{
    DensifyConfig, EdgeDepthReference, EdgeNormalisation, LearningRates, LossConfig, MappingConfig,
    MpReliabilityRule, StaticWeighting, WindowConfig,
};
