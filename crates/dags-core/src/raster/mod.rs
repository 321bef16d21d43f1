//! Differentiable Gaussian rasteriser (SPEC, Rasteriser; paper §Method, 3DGS rendering).
//!
//! EWA splatting Σ' = J W Σ Wᵀ Jᵀ + 0.3 I, 16 × 16 tiles, per-tile front-to-back order,
//! α = min(0.99, o·exp(−½ dᵀΣ'⁻¹d)), skip α < 1/255, stop before T < 1e-4. Outputs colour,
//! D_acc = Σ wᵢzᵢ, A = Σ wᵢ, the static weight w(u) = Σ ωᵢ(1 − Mᵢ) and contribution records;
//! backward gives gradients for every Gaussian parameter and the pose (left perturbation of
//! camera_from_world, translation first).
//!
//! [`Rasterizer`] is the backend interface; [`cpu::CpuRasterizer`] the reference backend. The
//! stages it runs are public so other backends can be tested stage by stage:
//! [`project::project_gaussians`] → [`tiles::bin_gaussians`] → [`rasterize::rasterize_forward`]
//! / [`rasterize::rasterize_backward`] → [`project::project_backward_one`].

// Index loops over small fixed arrays mirror the maths (and the WGSL kernels) more plainly
// than iterator chains; negated comparisons are deliberate: `!(x >= 0)` is also true for NaN.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod backend;
pub mod cpu;
pub mod project;
pub mod rasterize;
pub mod real;
pub mod sh;
pub mod synthetic;
pub mod tiles;
pub mod types;

#[cfg(test)]
mod tests;

pub use backend::{
    create_rasterizer, gpu_backend_registered, register_gpu_backend, BackendChoice,
    GpuBackendFactory, Rasterizer,
};
pub use cpu::{CpuRasterizer, CpuRenderer};
pub use project::{CameraParams, ProjectedGaussian, TILE_SIZE};
pub use real::Real;
pub use tiles::TileBins;
pub use types::{
    sh_coeff_count, Gaussians, OutputGrads, ParamGrads, PixelContributors, RenderCamera,
    RenderOptions, RenderOutput, GRAD_ABS_MAX, INTRINSICS_ABS_MAX, LOG_SCALE_MAX, PARAM_ABS_MAX,
};
