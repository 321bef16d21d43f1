//! Stable GPU radix sort of `(u32 key, u32 value)` pairs, 4 bits per pass, sorting only the
//! low `key_bits` bits (depth keys need 32, tile ids only as many as the tile count needs).
//! Stability makes the per-tile order of equal depths follow the Gaussian index, as on the
//! CPU. Written here (no wgpu sort crate without subgroups fits); tested against `sort_by_key`.

use crate::buffers::{GrowBuffer, STORAGE};
use crate::context::GpuContext;
use crate::error::WgpuResult;
use crate::kernels::{groups, Kernel, UniformPool};
use crate::scan::Scanner;

/// Elements per sort workgroup (256 threads x 4).
pub const SORT_BLOCK: u32 = 1024;
const RADIX: u32 = 16;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SortParams {
    n: u32,
    shift: u32,
    blocks: u32,
    _pad: u32,
}

/// Radix-sort kernels and persistent scratch (ping-pong keys/values, digit histogram).
#[derive(Debug)]
pub struct RadixSorter {
    histogram: Kernel,
    scatter: Kernel,
    scratch_keys: GrowBuffer,
    scratch_values: GrowBuffer,
    hist: GrowBuffer,
}

impl RadixSorter {
    pub fn new(ctx: &GpuContext) -> WgpuResult<Self> {
        let source = include_str!("shaders/radix_sort.wgsl");
        Ok(Self {
            histogram: Kernel::new(ctx, "radix_histogram", source, "radix_histogram")?,
            scatter: Kernel::new(ctx, "radix_scatter", source, "radix_scatter")?,
            scratch_keys: GrowBuffer::storage(ctx, "sort scratch keys", 4 * 4096),
            scratch_values: GrowBuffer::storage(ctx, "sort scratch values", 4 * 4096),
            hist: GrowBuffer::new(ctx, "sort histogram", STORAGE, 4 * 4096),
        })
    }

    /// Records a stable sort of the first `n` pairs of `keys`/`values` by the low `key_bits`
    /// bits of the key; the result is left in `keys`/`values`.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &mut self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        uniforms: &mut UniformPool,
        scanner: &mut Scanner,
        keys: &wgpu::Buffer,
        values: &wgpu::Buffer,
        n: u32,
        key_bits: u32,
    ) -> WgpuResult<()> {
        if n <= 1 || key_bits == 0 {
            return Ok(());
        }
        let blocks = groups(n, SORT_BLOCK);
        self.scratch_keys.ensure(ctx, 4 * u64::from(n))?;
        self.scratch_values.ensure(ctx, 4 * u64::from(n))?;
        self.hist.ensure(ctx, 4 * u64::from(blocks * RADIX))?;
        let passes = key_bits.min(32).div_ceil(4);
        for pass in 0..passes {
            let (keys_in, values_in, keys_out, values_out) = if pass % 2 == 0 {
                (
                    keys,
                    values,
                    self.scratch_keys.buffer(),
                    self.scratch_values.buffer(),
                )
            } else {
                (
                    self.scratch_keys.buffer(),
                    self.scratch_values.buffer(),
                    keys,
                    values,
                )
            };
            let params = SortParams {
                n,
                shift: 4 * pass,
                blocks,
                _pad: 0,
            };
            let params = uniforms.push(ctx, &params).clone();
            let histogram_group = self.histogram.bind(
                ctx,
                &[
                    (0, params.as_entire_binding()),
                    (1, keys_in.as_entire_binding()),
                    (3, self.hist.buffer().as_entire_binding()),
                ],
            );
            self.histogram
                .dispatch(ctx, encoder, &histogram_group, blocks);
            scanner.record(ctx, encoder, uniforms, self.hist.buffer(), blocks * RADIX)?;
            let scatter_group = self.scatter.bind(
                ctx,
                &[
                    (0, params.as_entire_binding()),
                    (1, keys_in.as_entire_binding()),
                    (2, values_in.as_entire_binding()),
                    (3, self.hist.buffer().as_entire_binding()),
                    (4, keys_out.as_entire_binding()),
                    (5, values_out.as_entire_binding()),
                ],
            );
            self.scatter.dispatch(ctx, encoder, &scatter_group, blocks);
        }
        if passes % 2 == 1 {
            let bytes = 4 * u64::from(n);
            encoder.copy_buffer_to_buffer(self.scratch_keys.buffer(), 0, keys, 0, bytes);
            encoder.copy_buffer_to_buffer(self.scratch_values.buffer(), 0, values, 0, bytes);
        }
        Ok(())
    }
}

/// Number of key bits needed to represent values up to `max_value`.
pub fn bits_for(max_value: u32) -> u32 {
    32 - max_value.leading_zeros()
}
