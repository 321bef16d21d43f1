//! dags-cli's integration tests, in one test binary: each `tests/*.rs` file would be its own
//! binary linking tract and the engine (with LTO in release, minutes of CI each).
//!
//! - `dataset_parity`: the TUM / BONN reader against the literal expectations the Python
//!   dataset test shares;
//! - `dataset_shared`: the reader on the real TUM frame under `../shared/data`;
//! - `models`: tract inference and the decoders against the Python rules and onnxruntime's
//!   detections.

mod dataset_parity;
mod dataset_shared;
mod models;
