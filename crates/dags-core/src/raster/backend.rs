//! The `Rasterizer` trait every backend implements, the backend choice `auto | cpu | wgpu`
//! and the factory that builds one.
//!
//! `dags-core` cannot depend on the wgpu crate (that crate depends on this one), so the GPU
//! backend registers a constructor at start-up with [`register_gpu_backend`]; the factory
//! uses it when asked for `wgpu` or `auto`.

use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

use crate::error::{CoreError, CoreResult};

use super::cpu::CpuRasterizer;
use super::types::{Gaussians, OutputGrads, ParamGrads, RenderCamera, RenderOptions, RenderOutput};

/// A differentiable Gaussian rasteriser (SPEC, Rasteriser).
///
/// `backward` differentiates the render of the **preceding `forward` call on the same
/// rasteriser** and must be given the same Gaussians, camera and options: backends keep what
/// the forward pass computed (tile lists, per-pixel state) and reuse it. Both calls validate
/// their input and return an error for bad data; neither panics.
pub trait Rasterizer: Send {
    /// Short backend name ("cpu", "wgpu").
    fn name(&self) -> &'static str;

    /// Renders colour, accumulated depth, alpha, static weight and contribution records.
    fn forward(
        &mut self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> CoreResult<RenderOutput>;

    /// Gradients of a loss with respect to the Gaussian parameters and the pose, given the
    /// loss gradients `grads` with respect to colour, accumulated depth and alpha.
    fn backward(
        &mut self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
        grads: &OutputGrads,
    ) -> CoreResult<ParamGrads>;
}

/// Which backend to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BackendChoice {
    /// The wgpu backend when it is built in and an adapter exists, else the CPU (one log line).
    Auto,
    Cpu,
    Wgpu,
}

impl FromStr for BackendChoice {
    type Err = CoreError;

    fn from_str(s: &str) -> CoreResult<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Auto),
            "cpu" => Ok(Self::Cpu),
            "wgpu" | "gpu" => Ok(Self::Wgpu),
            other => Err(CoreError::InvalidParameter {
                what: "rasteriser backend".into(),
                reason: format!("expected one of auto, cpu, wgpu; got {other:?}"),
            }),
        }
    }
}

/// Builds a GPU rasteriser, or says why none is available (no adapter, driver failure...).
pub type GpuBackendFactory = fn() -> CoreResult<Box<dyn Rasterizer>>;

static GPU_FACTORY: OnceLock<GpuBackendFactory> = OnceLock::new();
static AUTO_FALLBACK_LOGGED: AtomicBool = AtomicBool::new(false);

/// Registers the wgpu backend's constructor (called once by the crate that links it in).
/// Returns false when one was registered already (the first stays).
pub fn register_gpu_backend(factory: GpuBackendFactory) -> bool {
    GPU_FACTORY.set(factory).is_ok()
}

/// Whether a GPU backend has been registered in this process.
pub fn gpu_backend_registered() -> bool {
    GPU_FACTORY.get().is_some()
}

/// Builds the chosen backend. `Wgpu` fails with [`CoreError::BackendUnavailable`] when no GPU
/// backend is registered or it cannot start; `Auto` then falls back to the CPU and logs one
/// line to stderr (once per process).
pub fn create_rasterizer(choice: BackendChoice) -> CoreResult<Box<dyn Rasterizer>> {
    match choice {
        BackendChoice::Cpu => Ok(Box::new(CpuRasterizer::new())),
        BackendChoice::Wgpu => match GPU_FACTORY.get() {
            Some(factory) => factory(),
            None => Err(CoreError::BackendUnavailable {
                backend: "wgpu".into(),
                reason:
                    "this build has no wgpu rasteriser registered (dags-raster-wgpu not linked)"
                        .into(),
            }),
        },
        BackendChoice::Auto => {
            let gpu = match GPU_FACTORY.get() {
                Some(factory) => factory(),
                None => Err(CoreError::BackendUnavailable {
                    backend: "wgpu".into(),
                    reason: "not built in".into(),
                }),
            };
            match gpu {
                Ok(r) => Ok(r),
                Err(err) => {
                    if !AUTO_FALLBACK_LOGGED.swap(true, Ordering::Relaxed) {
                        eprintln!("dags-slam rasteriser: {err}; using the CPU backend");
                    }
                    Ok(Box::new(CpuRasterizer::new()))
                }
            }
        }
    }
}
