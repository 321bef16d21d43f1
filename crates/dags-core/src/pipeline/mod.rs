//! Orchestration of the engine's algorithms over the shared map model (kept apart from the
//! algorithms themselves, which live in `tracking`, `mp`, `raster`, `map` and `mapping`).
//!
//! - [`mp_loop`]: the keyframe half of the MP loop: render → MP update from the keyframe
//!   packet → insertion of Gaussians from keyframe depth → feature links back to tracking.
//! - [`mapping_loop`]: the mapping back-end per keyframe: window → L_G iterations with Adam
//!   and pose refinement → pose write-back → densification, pruning and the budget.
//! - [`slam`]: [`SlamPipeline`], one frame through tracking, carving, the MP loop and mapping
//!   in the deterministic serial order.

pub mod mapping_loop;
pub mod mp_loop;
pub mod slam;

pub use mapping_loop::{
    carve_keyframe, downscaled_camera, static_gaussians, IterationGradients, IterationInput,
    KeyframeJob, MappingLoop, MappingLoopState, MappingReport,
};
pub use mp_loop::{KeyframeReport, MpLoop, MpLoopState};
pub use slam::{FrameOutcome, PipelineParts, SlamPipeline};
