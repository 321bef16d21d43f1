//! Headless wgpu device set-up (Vulkan preferred) shared by every kernel of the backend.
//!
//! One [`GpuContext`] owns the instance, adapter, device and queue. It records whether the
//! adapter offers `SHADER_FLOAT32_ATOMIC` (native float atomics) so that kernels can choose
//! between native `atomicAdd` on `f32` and a compare-exchange loop on `u32` bit patterns
//! (SPEC: Rasteriser, float atomics). No subgroup operations are requested or used.

use std::sync::Arc;

use crate::error::{WgpuError, WgpuResult};

/// Environment variable that, set to `0`, lets GPU tests pass on machines without any Vulkan
/// adapter (developer machines). Unset or any other value: a missing adapter fails the tests.
pub const REQUIRE_GPU_ENV: &str = "DAGS_REQUIRE_GPU";

/// Environment variable that forces the portable compare-exchange float atomics even where the
/// adapter has native ones (`1`): lets one machine test both code paths.
pub const FORCE_CAS_ATOMICS_ENV: &str = "DAGS_WGPU_FORCE_CAS_ATOMICS";

/// A headless wgpu device and queue plus the facts about the adapter that kernels need.
#[derive(Debug, Clone)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    /// Native `atomic<f32>` add is enabled on this device.
    pub native_float_atomics: bool,
}

/// Options for [`GpuContext::with_options`].
#[derive(Debug, Clone, Copy, Default)]
pub struct ContextOptions {
    /// Use the compare-exchange float atomics even if native ones exist.
    pub force_cas_atomics: bool,
}

impl GpuContext {
    /// Opens the first suitable adapter (Vulkan, high performance preferred); honours
    /// `DAGS_WGPU_FORCE_CAS_ATOMICS=1`.
    pub fn new() -> WgpuResult<Arc<Self>> {
        let force = std::env::var(FORCE_CAS_ATOMICS_ENV).is_ok_and(|v| v == "1");
        Self::with_options(ContextOptions {
            force_cas_atomics: force,
        })
    }

    /// Opens the adapter with explicit options.
    pub fn with_options(options: ContextOptions) -> WgpuResult<Arc<Self>> {
        ensure_runtime_dir();
        let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle();
        descriptor.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(descriptor);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| WgpuError::NoAdapter {
            reason: e.to_string(),
        })?;
        let info = adapter.get_info();
        let adapter_features = adapter.features();
        let native_float_atomics = !options.force_cas_atomics
            && adapter_features.contains(wgpu::Features::SHADER_FLOAT32_ATOMIC);
        let mut required_features = wgpu::Features::empty();
        if native_float_atomics {
            required_features |= wgpu::Features::SHADER_FLOAT32_ATOMIC;
        }
        // The adapter's own limits: large storage buffers and many bindings per stage.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("dags-raster-wgpu"),
            required_features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| WgpuError::RequestDevice(e.to_string()))?;
        // Errors inside our calls are caught by error scopes; anything escaping them is logged
        // instead of wgpu's default panic.
        device.on_uncaptured_error(Arc::new(|error| {
            log::error!("uncaptured wgpu error: {error}");
        }));
        Ok(Arc::new(Self {
            device,
            queue,
            info,
            limits,
            native_float_atomics,
        }))
    }

    /// One line describing the adapter, for logs.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?}, driver {} {}), float atomics: {}",
            self.info.name,
            self.info.backend,
            self.info.device_type,
            self.info.driver,
            self.info.driver_info,
            if self.native_float_atomics {
                "native"
            } else {
                "compare-exchange"
            }
        )
    }

    /// Runs `work` inside validation, out-of-memory and internal error scopes and turns any
    /// caught error into [`WgpuError::Gpu`] naming `stage`.
    pub fn scoped<T>(&self, stage: &str, work: impl FnOnce() -> WgpuResult<T>) -> WgpuResult<T> {
        let internal = self.device.push_error_scope(wgpu::ErrorFilter::Internal);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let result = work();
        let errors = [
            pollster::block_on(validation.pop()),
            pollster::block_on(oom.pop()),
            pollster::block_on(internal.pop()),
        ];
        if let Some(error) = errors.into_iter().flatten().next() {
            return Err(WgpuError::Gpu {
                stage: stage.to_string(),
                message: error.to_string(),
            });
        }
        result
    }

    /// Blocks until all submitted work has finished.
    pub fn wait(&self) -> WgpuResult<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| WgpuError::Gpu {
                stage: "device poll".into(),
                message: e.to_string(),
            })
    }
}

/// Points `XDG_RUNTIME_DIR` at a private directory when it is unset or not an absolute path to
/// a directory, once per process and before the first Vulkan instance exists.
///
/// The Vulkan loader brings in Mesa's window-system code, whose libwayland prints "error:
/// XDG_RUNTIME_DIR is invalid or not set in the environment." to stderr on every instance it
/// creates without one (headless servers, containers, CI). Nothing here uses a display; the
/// directory only silences that. It is `$TMPDIR/dags-slam-runtime-<uid>`, mode 0700.
pub fn ensure_runtime_dir() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let usable = std::env::var_os("XDG_RUNTIME_DIR")
            .map(std::path::PathBuf::from)
            .is_some_and(|p| p.is_absolute() && p.is_dir());
        if usable {
            return;
        }
        if let Some(dir) = private_runtime_dir() {
            std::env::set_var("XDG_RUNTIME_DIR", dir);
        }
    });
}

/// Creates (or reuses) the per-user private directory of [`ensure_runtime_dir`].
fn private_runtime_dir() -> Option<std::path::PathBuf> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
        let uid = std::fs::metadata("/proc/self").map(|m| m.uid()).ok()?;
        let dir = std::env::temp_dir().join(format!("dags-slam-runtime-{uid}"));
        match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(_) => return None,
        }
        // Only a directory of ours that nobody else can write.
        let meta = std::fs::symlink_metadata(&dir).ok()?;
        let private = meta.is_dir() && meta.uid() == uid && meta.permissions().mode() & 0o077 == 0;
        private.then_some(dir)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// Whether tests must fail when no adapter exists (`DAGS_REQUIRE_GPU` unset or not `0`).
pub fn gpu_required() -> bool {
    std::env::var(REQUIRE_GPU_ENV).map_or(true, |v| v != "0")
}
