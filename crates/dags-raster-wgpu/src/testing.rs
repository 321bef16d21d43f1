//! Test support shared by unit tests, integration tests and benches: opening the GPU context
//! under the `DAGS_REQUIRE_GPU` policy (a missing adapter fails loudly unless it is `0`).

use std::sync::Arc;

use crate::context::{gpu_required, ContextOptions, GpuContext, REQUIRE_GPU_ENV};

/// Opens a context for a test. Without an adapter: panics with the reason (CI must not
/// silently skip), or returns `None` when `DAGS_REQUIRE_GPU=0`.
pub fn context_for_test(options: ContextOptions) -> Option<Arc<GpuContext>> {
    match GpuContext::with_options(options) {
        Ok(ctx) => Some(ctx),
        Err(error) if !gpu_required() => {
            eprintln!("skipping GPU test ({REQUIRE_GPU_ENV}=0): {error}");
            None
        }
        Err(error) => panic!(
            "GPU test needs a wgpu adapter and found none: {error}. Set {REQUIRE_GPU_ENV}=0 to \
             let GPU tests pass on a machine without Vulkan."
        ),
    }
}

/// [`context_for_test`] with default options (honours `DAGS_WGPU_FORCE_CAS_ATOMICS`).
pub fn default_context_for_test() -> Option<Arc<GpuContext>> {
    let force = std::env::var(crate::context::FORCE_CAS_ATOMICS_ENV).is_ok_and(|v| v == "1");
    context_for_test(ContextOptions {
        force_cas_atomics: force,
    })
}
