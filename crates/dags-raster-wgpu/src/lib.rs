//! wgpu compute-shader backend of the Gaussian rasteriser (SPEC: Rasteriser).
//!
//! The backend arrives with the rasteriser issue; until then this crate only reserves its
//! place in the workspace and reports that no GPU backend is built in.

/// Whether this build carries a working wgpu backend.
pub const GPU_BACKEND_AVAILABLE: bool = false;
