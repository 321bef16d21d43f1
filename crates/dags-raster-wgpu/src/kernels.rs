//! Compute-pipeline helpers: WGSL composition (the float-atomic prelude), pipelines with
//! layouts derived from the shader, bind groups, small per-dispatch uniform slots, and
//! dispatches split over two grid dimensions when a 1-D grid would exceed the adapter limit.

use crate::context::GpuContext;
use crate::error::WgpuResult;

/// Float atomics on `array<AtomicF32>`: native `atomic<f32>` where the device has
/// `SHADER_FLOAT32_ATOMIC`, otherwise a compare-exchange loop on the `u32` bit pattern.
/// Shaders declare `var<storage, read_write> NAME: array<AtomicF32>;` and add with
/// `atomic_add_f32(&NAME[i], v)` which the prelude rewrites per variant.
const ATOMIC_NATIVE: &str = r"
alias AtomicF32 = atomic<f32>;
";

const ATOMIC_CAS: &str = r"
alias AtomicF32 = atomic<u32>;
";

/// Body of the compare-exchange float add, instantiated once per atomic buffer name
/// (WGSL cannot pass storage pointers to functions without an extension).
fn cas_add_function(buffer: &str) -> String {
    format!(
        r"
fn atomic_add_f32_{buffer}(index: u32, value: f32) {{
    var old = atomicLoad(&{buffer}[index]);
    loop {{
        let updated = bitcast<u32>(bitcast<f32>(old) + value);
        let result = atomicCompareExchangeWeak(&{buffer}[index], old, updated);
        if result.exchanged {{ break; }}
        old = result.old_value;
    }}
}}
"
    )
}

fn native_add_function(buffer: &str) -> String {
    format!(
        r"
fn atomic_add_f32_{buffer}(index: u32, value: f32) {{
    atomicAdd(&{buffer}[index], value);
}}
"
    )
}

/// Composes a shader: the atomic prelude, one add function per atomic buffer in
/// `atomic_buffers`, the shared `common` source, and the kernel source.
pub fn compose(ctx: &GpuContext, sources: &[&str], atomic_buffers: &[&str]) -> String {
    let mut text = String::new();
    text.push_str(if ctx.native_float_atomics {
        ATOMIC_NATIVE
    } else {
        ATOMIC_CAS
    });
    for source in sources {
        text.push_str(source);
        text.push('\n');
    }
    for buffer in atomic_buffers {
        text.push_str(&if ctx.native_float_atomics {
            native_add_function(buffer)
        } else {
            cas_add_function(buffer)
        });
    }
    text
}

/// A compute pipeline with the layout wgpu derives from the shader.
#[derive(Debug)]
pub struct Kernel {
    pub label: &'static str,
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
}

impl Kernel {
    /// Compiles `source` and builds the pipeline for `entry_point`; shader errors surface as
    /// [`crate::WgpuError::Gpu`].
    pub fn new(
        ctx: &GpuContext,
        label: &'static str,
        source: &str,
        entry_point: &str,
    ) -> WgpuResult<Self> {
        ctx.scoped(label, || {
            let module = ctx
                .device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(label),
                    source: wgpu::ShaderSource::Wgsl(source.into()),
                });
            let pipeline = ctx
                .device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(label),
                    layout: None,
                    module: &module,
                    entry_point: Some(entry_point),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    cache: None,
                });
            let layout = pipeline.get_bind_group_layout(0);
            Ok(Self {
                label,
                pipeline,
                layout,
            })
        })
    }

    /// A bind group for group 0 from `(binding, resource)` pairs; only the bindings the entry
    /// point uses may be given (the layout is derived from the shader).
    pub fn bind(
        &self,
        ctx: &GpuContext,
        resources: &[(u32, wgpu::BindingResource<'_>)],
    ) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry<'_>> = resources
            .iter()
            .map(|(binding, resource)| wgpu::BindGroupEntry {
                binding: *binding,
                resource: resource.clone(),
            })
            .collect();
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.label),
            layout: &self.layout,
            entries: &entries,
        })
    }

    /// Records a dispatch of `workgroups` workgroups (split over x and y when above the
    /// per-dimension limit; shaders index groups as `wid.x + wid.y * nwg.x` and bound-check).
    pub fn dispatch(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        bind_group: &wgpu::BindGroup,
        workgroups: u32,
    ) {
        if workgroups == 0 {
            return;
        }
        let (x, y) = grid(workgroups, ctx.limits.max_compute_workgroups_per_dimension);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(self.label),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }
}

/// Splits `workgroups` into an (x, y) grid with x ≤ `max_per_dimension`.
pub fn grid(workgroups: u32, max_per_dimension: u32) -> (u32, u32) {
    let max = max_per_dimension.max(1);
    if workgroups <= max {
        (workgroups, 1)
    } else {
        let y = workgroups.div_ceil(max);
        (workgroups.div_ceil(y), y)
    }
}

/// Per-dispatch uniform parameters: a pool of 256-byte uniform buffers reused across frames.
/// Each slot may be used once per submission; call [`UniformPool::reset`] after submitting.
#[derive(Debug, Default)]
pub struct UniformPool {
    slots: Vec<wgpu::Buffer>,
    cursor: usize,
}

/// Size of one uniform slot in bytes.
pub const UNIFORM_SLOT_BYTES: u64 = 256;

impl UniformPool {
    /// Writes `data` (at most 256 bytes) into the next free slot and returns that slot.
    pub fn push<T: bytemuck::Pod>(&mut self, ctx: &GpuContext, data: &T) -> &wgpu::Buffer {
        if self.cursor == self.slots.len() {
            self.slots
                .push(ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("kernel params"),
                    size: UNIFORM_SLOT_BYTES,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }));
        }
        let slot = &self.slots[self.cursor];
        self.cursor += 1;
        ctx.queue.write_buffer(slot, 0, bytemuck::bytes_of(data));
        slot
    }

    /// Makes every slot available again (after the submission that used them).
    pub fn reset(&mut self) {
        self.cursor = 0;
    }
}

/// Number of workgroups of `size` threads covering `items` items.
pub fn groups(items: u32, size: u32) -> u32 {
    items.div_ceil(size)
}

#[cfg(test)]
mod tests {
    use super::grid;

    #[test]
    fn grid_splits_only_above_the_limit() {
        assert_eq!(grid(10, 65535), (10, 1));
        let (x, y) = grid(100_000, 65535);
        assert!(x <= 65535 && x * y >= 100_000 && y == 2);
    }
}
