//! Exclusive prefix sum of `u32` arrays on the GPU (in place), any length: block scans of 512
//! values, recursively scanned block totals, offsets added back. Used for tile-intersection
//! offsets and by the radix sort. Written here because no wgpu scan crate fits our device
//! set-up (persistent buffers, no subgroups).

use crate::buffers::GrowBuffer;
use crate::context::GpuContext;
use crate::error::WgpuResult;
use crate::kernels::{groups, Kernel, UniformPool};

/// Values per scan block (256 threads x 2).
pub const SCAN_BLOCK: u32 = 512;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ScanParams {
    n: u32,
    _pad: [u32; 3],
}

/// Prefix-sum kernels and their persistent per-level scratch buffers.
#[derive(Debug)]
pub struct Scanner {
    scan_blocks: Kernel,
    add_offsets: Kernel,
    levels: Vec<GrowBuffer>,
    /// Index of the level holding the total of the last recorded scan.
    top: usize,
}

impl Scanner {
    pub fn new(ctx: &GpuContext) -> WgpuResult<Self> {
        let source = include_str!("shaders/scan.wgsl");
        Ok(Self {
            scan_blocks: Kernel::new(ctx, "scan_blocks", source, "scan_blocks")?,
            add_offsets: Kernel::new(ctx, "add_block_offsets", source, "add_block_offsets")?,
            levels: Vec::new(),
            top: 0,
        })
    }

    /// Records an in-place exclusive scan of the first `n` values of `data`. Afterwards the
    /// total of all `n` values is at index 0 of [`Scanner::total_buffer`] (valid when n > 0).
    pub fn record(
        &mut self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        uniforms: &mut UniformPool,
        data: &wgpu::Buffer,
        n: u32,
    ) -> WgpuResult<()> {
        // Level sizes: n, ceil(n/512), ... down to 1 block.
        let mut sizes = vec![n];
        while let Some(&last) = sizes.last() {
            let blocks = groups(last, SCAN_BLOCK);
            sizes.push(blocks.max(1));
            if blocks <= 1 {
                break;
            }
        }
        // sizes[k + 1] block totals of level k live in self.levels[k].
        while self.levels.len() < sizes.len() - 1 {
            self.levels
                .push(GrowBuffer::storage(ctx, "scan block sums", 4 * 1024));
        }
        for (k, &size) in sizes.iter().enumerate().skip(1) {
            self.levels[k - 1].ensure(ctx, 4 * u64::from(size))?;
        }
        let levels = sizes.len() - 1;
        self.top = levels - 1;
        if n == 0 {
            encoder.clear_buffer(self.levels[self.top].buffer(), 0, Some(4));
            return Ok(());
        }
        let mut bind_groups = Vec::with_capacity(levels);
        for (level, &size) in sizes.iter().enumerate().take(levels) {
            let params = uniforms.push(
                ctx,
                &ScanParams {
                    n: size,
                    _pad: [0; 3],
                },
            );
            let level_data = if level == 0 {
                data
            } else {
                self.levels[level - 1].buffer()
            };
            let resources = [
                (0, params.as_entire_binding()),
                (1, level_data.as_entire_binding()),
                (2, self.levels[level].buffer().as_entire_binding()),
            ];
            bind_groups.push((
                self.scan_blocks.bind(ctx, &resources),
                self.add_offsets.bind(ctx, &resources),
                groups(size, SCAN_BLOCK),
            ));
        }
        for (scan_group, _, blocks) in &bind_groups {
            self.scan_blocks.dispatch(ctx, encoder, scan_group, *blocks);
        }
        // Add offsets top-down, skipping the top level (a single block needs none).
        for (_, add_group, blocks) in bind_groups.iter().rev().skip(1) {
            self.add_offsets.dispatch(ctx, encoder, add_group, *blocks);
        }
        Ok(())
    }

    /// The buffer whose first value is the total of the last scan.
    pub fn total_buffer(&self) -> Option<&wgpu::Buffer> {
        self.levels.get(self.top).map(|level| level.buffer())
    }
}
