//! Orchestration of the engine's algorithms over the shared map model (kept apart from the
//! algorithms themselves, which live in `tracking`, `mp`, `raster` and `map`).
//!
//! - [`mp_loop`]: the keyframe half of the MP loop: render → MP update from the keyframe
//!   packet → Gaussians seeded from keyframe depth → feature links back to tracking.

pub mod mp_loop;

pub use mp_loop::{KeyframeReport, MpLoop};
