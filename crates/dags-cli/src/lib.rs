//! The edge binary's library (`dags-slam-edge`, module docs in `main.rs`): everything the
//! system needs besides the engine, without Python — sequence folders ([`dataset`]), the
//! run profile's configuration ([`config`]), instance priors from stored masks or YOLO models
//! through tract ([`prior`], [`model`]), the run loop ([`run`]) and the outputs of
//! `dags-slam run` ([`outputs`]).
pub mod config;
pub mod dataset;
pub mod error;
pub mod instances;
pub mod model;
pub mod outputs;
pub mod prior;
pub mod run;
