//! wgpu compute-shader backend of the Gaussian rasteriser (SPEC: Rasteriser).
//!
//! WGSL kernels on a headless device (Vulkan; Mesa lavapipe in CI): projection, a stable GPU
//! radix sort by depth and tile, per-tile blending forward and backward, and the projection
//! backward. Float gradients are accumulated with native `f32` atomics where the adapter has
//! `SHADER_FLOAT32_ATOMIC` and with a compare-exchange loop on `u32` bit patterns otherwise; no
//! subgroup operations are used. Every GPU buffer persists across calls and grows on demand.

pub mod buffers;
pub mod context;
pub mod error;
pub mod kernels;
pub mod raster;
pub mod scan;
pub mod sort;
pub mod testing;

pub use context::{gpu_required, ContextOptions, GpuContext, REQUIRE_GPU_ENV};
pub use error::{WgpuError, WgpuResult};
pub use raster::{to_core_error, RenderStats, WgpuRasterizer};

use dags_core::raster::{register_gpu_backend, Rasterizer};

fn build_gpu_backend() -> dags_core::CoreResult<Box<dyn Rasterizer>> {
    let rasterizer = WgpuRasterizer::new().map_err(to_core_error)?;
    log::info!("wgpu rasteriser on {}", rasterizer.context().describe());
    Ok(Box::new(rasterizer))
}

/// Registers this backend with `dags_core::raster::create_rasterizer`, so that `wgpu` and
/// `auto` find it. Call once at start-up (the Python module does); later calls are no-ops.
pub fn register() {
    register_gpu_backend(build_gpu_backend);
}

/// Whether this build carries a working wgpu backend.
pub const GPU_BACKEND_AVAILABLE: bool = true;

#[cfg(test)]
mod primitives_tests;

#[cfg(test)]
mod raster_tests;
