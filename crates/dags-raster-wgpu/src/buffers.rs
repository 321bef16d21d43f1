//! Persistent GPU buffers that grow on demand and are reused across calls, plus blocking
//! readback through a persistent staging buffer.
//!
//! A [`GrowBuffer`] keeps its allocation between frames and reallocates only when a request
//! exceeds its capacity (growing by 1.5x so that slowly rising intersection counts do not
//! reallocate every frame). Nothing large is allocated per call.

use crate::context::GpuContext;
use crate::error::{WgpuError, WgpuResult};

/// Storage buffers used by kernels: read/write in shaders, copy source and destination.
pub const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_DST)
    .union(wgpu::BufferUsages::COPY_SRC);

/// A buffer that persists across calls and grows when a call needs more room.
#[derive(Debug)]
pub struct GrowBuffer {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: wgpu::Buffer,
    capacity: u64,
    /// Number of reallocations so far (tests check that growth happens and then stops).
    pub reallocations: u32,
}

impl GrowBuffer {
    /// A storage buffer with an initial capacity in bytes (at least 16).
    pub fn storage(ctx: &GpuContext, label: &'static str, bytes: u64) -> Self {
        Self::new(ctx, label, STORAGE, bytes)
    }

    /// A buffer with explicit usage.
    pub fn new(
        ctx: &GpuContext,
        label: &'static str,
        usage: wgpu::BufferUsages,
        bytes: u64,
    ) -> Self {
        let capacity = round_up(bytes.max(16), 256);
        let buffer = allocate(ctx, label, usage, capacity);
        Self {
            label,
            usage,
            buffer,
            capacity,
            reallocations: 0,
        }
    }

    /// Makes room for `bytes`; returns whether the buffer was reallocated (contents lost).
    pub fn ensure(&mut self, ctx: &GpuContext, bytes: u64) -> WgpuResult<bool> {
        if bytes <= self.capacity {
            return Ok(false);
        }
        let limit =
            ctx.limits
                .max_buffer_size
                .min(if self.usage.contains(wgpu::BufferUsages::STORAGE) {
                    ctx.limits.max_storage_buffer_binding_size
                } else {
                    u64::MAX
                });
        if bytes > limit {
            return Err(WgpuError::Limit {
                what: format!("buffer {}", self.label),
                needed: bytes,
                limit,
            });
        }
        let capacity = round_up((bytes + bytes / 2).min(limit).max(bytes), 256).min(limit);
        self.buffer = allocate(ctx, self.label, self.usage, capacity);
        self.capacity = capacity;
        self.reallocations += 1;
        Ok(true)
    }

    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }

    pub fn capacity(&self) -> u64 {
        self.capacity
    }

    /// Binding of the first `bytes` (at least 4) of the buffer.
    pub fn binding(&self, bytes: u64) -> wgpu::BindingResource<'_> {
        wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: &self.buffer,
            offset: 0,
            size: std::num::NonZeroU64::new(round_up(bytes.max(4), 4).min(self.capacity)),
        })
    }

    /// Uploads `data` to the start of the buffer, growing it first when needed.
    pub fn upload<T: bytemuck::Pod>(&mut self, ctx: &GpuContext, data: &[T]) -> WgpuResult<()> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        self.ensure(ctx, bytes.len() as u64)?;
        if !bytes.is_empty() {
            // write_buffer needs a multiple of 4 bytes; every Pod type used here is 4-aligned.
            ctx.queue.write_buffer(&self.buffer, 0, bytes);
        }
        Ok(())
    }
}

fn allocate(ctx: &GpuContext, label: &str, usage: wgpu::BufferUsages, bytes: u64) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes,
        usage,
        mapped_at_creation: false,
    })
}

/// `value` rounded up to a multiple of `multiple`.
pub fn round_up(value: u64, multiple: u64) -> u64 {
    value.div_ceil(multiple) * multiple
}

/// A persistent staging buffer for reading GPU results back to the host.
#[derive(Debug)]
pub struct Readback {
    staging: GrowBuffer,
}

impl Readback {
    pub fn new(ctx: &GpuContext) -> Self {
        Self {
            staging: GrowBuffer::new(
                ctx,
                "readback staging",
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                1 << 16,
            ),
        }
    }

    /// Copies the first `count` elements of each source buffer to the host, in one submission.
    /// Returns one vector per source.
    pub fn read<T: bytemuck::Pod>(
        &mut self,
        ctx: &GpuContext,
        sources: &[(&wgpu::Buffer, usize)],
    ) -> WgpuResult<Vec<Vec<T>>> {
        let element = std::mem::size_of::<T>() as u64;
        let mut offsets = Vec::with_capacity(sources.len());
        let mut total = 0u64;
        for &(_, count) in sources {
            offsets.push(total);
            total = round_up(total + count as u64 * element, 256);
        }
        if total == 0 {
            return Ok(sources.iter().map(|_| Vec::new()).collect());
        }
        self.staging.ensure(ctx, total)?;
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("readback"),
            });
        for (&(source, count), &offset) in sources.iter().zip(&offsets) {
            let bytes = round_up(count as u64 * element, 4);
            if bytes > 0 {
                encoder.copy_buffer_to_buffer(source, 0, self.staging.buffer(), offset, bytes);
            }
        }
        ctx.queue.submit([encoder.finish()]);
        let slice = self.staging.buffer().slice(0..total);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |result| {
            // The receiver outlives this callback: poll below waits for it.
            let _ = sender.send(result);
        });
        ctx.wait()?;
        let mapped = receiver
            .recv()
            .map_err(|e| readback_error(e.to_string()))?
            .map_err(|e| readback_error(e.to_string()));
        mapped?;
        let result = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| readback_error(e.to_string()))?;
            sources
                .iter()
                .zip(&offsets)
                .map(|(&(_, count), &offset)| {
                    let start = offset as usize;
                    let end = start + count * element as usize;
                    bytemuck::pod_collect_to_vec(&view[start..end])
                })
                .collect()
        };
        self.staging.buffer().unmap();
        Ok(result)
    }
}

fn readback_error(reason: String) -> WgpuError {
    WgpuError::Readback {
        label: "readback staging".into(),
        reason,
    }
}
