//! Errors of the wgpu backend: no adapter, device request failures, GPU validation or
//! out-of-memory errors caught by error scopes, failed buffer mapping, and bad inputs.

use thiserror::Error;

/// Errors raised by the wgpu rasteriser. None of its routines panic on a missing GPU.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WgpuError {
    /// No Vulkan adapter was found (no GPU driver, no lavapipe).
    #[error(
        "no wgpu Vulkan adapter found ({reason}); install a Vulkan driver (e.g. apt \
         mesa-vulkan-drivers libvulkan1 for the lavapipe CPU driver) or use the cpu backend"
    )]
    NoAdapter { reason: String },
    /// The adapter refused the device request.
    #[error("wgpu device request failed: {0}")]
    RequestDevice(String),
    /// A GPU validation, out-of-memory or internal error caught by an error scope.
    #[error("wgpu error during {stage}: {message}")]
    Gpu { stage: String, message: String },
    /// Reading a buffer back from the GPU failed.
    #[error("reading GPU buffer {label} failed: {reason}")]
    Readback { label: String, reason: String },
    /// A request exceeds what the adapter can hold (buffer binding size, dispatch size).
    #[error("{what} needs {needed} but the adapter allows at most {limit}")]
    Limit {
        what: String,
        needed: u64,
        limit: u64,
    },
    /// Invalid input (sizes, non-finite values) detected before anything reached the GPU.
    #[error(transparent)]
    Input(#[from] dags_core::CoreError),
}

/// Result alias for the wgpu backend.
pub type WgpuResult<T> = Result<T, WgpuError>;
