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
pub mod scan;
pub mod sort;
pub mod testing;

pub use context::{gpu_required, ContextOptions, GpuContext, REQUIRE_GPU_ENV};
pub use error::{WgpuError, WgpuResult};

/// Whether this build carries a working wgpu backend.
pub const GPU_BACKEND_AVAILABLE: bool = true;

#[cfg(test)]
mod primitives_tests;
