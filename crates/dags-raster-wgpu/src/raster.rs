//! The wgpu [`Rasterizer`]: uploads the Gaussians, runs projection → depth sort → tile
//! intersection emission → tile sort → blending on the GPU, and reads the outputs back.
//! The backward pass reuses the forward's tile lists and per-pixel finals on the GPU.
//!
//! Decisions (culling, extent box, α thresholds, termination, tie order) follow the CPU
//! reference in `dags_core::raster` exactly, so both backends render the same function up to
//! f32 rounding (SPEC, Rasteriser).

use std::sync::Arc;

use dags_core::raster::{
    CameraParams, Gaussians, OutputGrads, ParamGrads, PixelContributors, Rasterizer, RenderCamera,
    RenderOptions, RenderOutput, TILE_SIZE,
};
use dags_core::{CoreError, CoreResult};

use crate::buffers::{GrowBuffer, Readback};
use crate::context::GpuContext;
use crate::error::{WgpuError, WgpuResult};
use crate::kernels::{compose, groups, Kernel, UniformPool};
use crate::scan::Scanner;
use crate::sort::{bits_for, RadixSorter};

const GAUSSIAN_STRIDE: usize = 12;
const PROJECTED_STRIDE: u64 = 16;
const PIXEL_STRIDE: usize = 8;
const PIXEL_GRAD_STRIDE: usize = 5;
const PROJECTED_GRAD_STRIDE: u64 = 10;
const PARAM_GRAD_STRIDE: usize = 20;

/// Render parameters as the shaders' `RenderParams` uniform (common.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct RenderParams {
    intrinsics: [f32; 4],
    rot0: [f32; 4],
    rot1: [f32; 4],
    rot2: [f32; 4],
    translation: [f32; 4],
    center: [f32; 4],
    tan_limits: [f32; 4],
    thresholds: [f32; 4],
    extra: [f32; 4],
    dims: [u32; 4],
    counts: [u32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct BinParams {
    n: u32,
    intersections: u32,
    tiles_x: u32,
    tiles: u32,
}

#[derive(Debug)]
struct Kernels {
    project: Kernel,
    gather_counts: Kernel,
    emit: Kernel,
    tile_ranges: Kernel,
    forward: Kernel,
    backward: Kernel,
    project_backward: Kernel,
    contributors: Kernel,
}

impl Kernels {
    fn new(ctx: &GpuContext) -> WgpuResult<Self> {
        let common = include_str!("shaders/common.wgsl");
        let geometry = include_str!("shaders/geometry.wgsl");
        let sh = include_str!("shaders/sh.wgsl");
        let raster_common = include_str!("shaders/raster_common.wgsl");
        let project = compose(
            ctx,
            &[common, geometry, sh, include_str!("shaders/project.wgsl")],
            &[],
        );
        let binning = compose(ctx, &[common, include_str!("shaders/binning.wgsl")], &[]);
        let forward = compose(
            ctx,
            &[
                common,
                raster_common,
                include_str!("shaders/raster_forward.wgsl"),
            ],
            &["gaussian_weight"],
        );
        let backward = compose(
            ctx,
            &[
                common,
                raster_common,
                include_str!("shaders/raster_backward.wgsl"),
            ],
            &["projected_grads"],
        );
        let project_backward = compose(
            ctx,
            &[
                common,
                geometry,
                sh,
                include_str!("shaders/sh_backward.wgsl"),
                include_str!("shaders/project_backward.wgsl"),
            ],
            &[],
        );
        let contributors = compose(
            ctx,
            &[common, include_str!("shaders/contributors.wgsl")],
            &[],
        );
        Ok(Self {
            project: Kernel::new(ctx, "project", &project, "project")?,
            gather_counts: Kernel::new(ctx, "gather_counts", &binning, "gather_counts")?,
            emit: Kernel::new(ctx, "emit_intersections", &binning, "emit_intersections")?,
            tile_ranges: Kernel::new(ctx, "find_tile_ranges", &binning, "find_tile_ranges")?,
            forward: Kernel::new(ctx, "rasterize_forward", &forward, "rasterize_forward")?,
            backward: Kernel::new(ctx, "rasterize_backward", &backward, "rasterize_backward")?,
            project_backward: Kernel::new(
                ctx,
                "project_backward",
                &project_backward,
                "project_backward",
            )?,
            contributors: Kernel::new(
                ctx,
                "pixel_contributors",
                &contributors,
                "pixel_contributors",
            )?,
        })
    }
}

/// Persistent GPU buffers; each grows on demand and is reused across calls.
#[derive(Debug)]
struct Buffers {
    render_params: wgpu::Buffer,
    gaussians: GrowBuffer,
    sh: GrowBuffer,
    projected: GrowBuffer,
    tile_counts: GrowBuffer,
    depth_keys: GrowBuffer,
    sorted_ids: GrowBuffer,
    offsets: GrowBuffer,
    tile_keys: GrowBuffer,
    tile_values: GrowBuffer,
    tile_ranges: GrowBuffer,
    pixels: GrowBuffer,
    gaussian_weight: GrowBuffer,
    pixel_grads: GrowBuffer,
    projected_grads: GrowBuffer,
    param_grads: GrowBuffer,
    sh_grads: GrowBuffer,
    contributor_request: GrowBuffer,
    contributor_records: GrowBuffer,
}

impl Buffers {
    fn new(ctx: &GpuContext) -> Self {
        let s = |label| GrowBuffer::storage(ctx, label, 4096);
        Self {
            render_params: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("render params"),
                size: std::mem::size_of::<RenderParams>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            gaussians: s("gaussians"),
            sh: s("sh"),
            projected: s("projected"),
            tile_counts: s("tile counts"),
            depth_keys: s("depth keys"),
            sorted_ids: s("sorted ids"),
            offsets: s("intersection offsets"),
            tile_keys: s("tile keys"),
            tile_values: s("tile values"),
            tile_ranges: s("tile ranges"),
            pixels: s("pixels"),
            gaussian_weight: s("gaussian weight"),
            pixel_grads: s("pixel grads"),
            projected_grads: s("projected grads"),
            param_grads: s("param grads"),
            sh_grads: s("sh grads"),
            contributor_request: s("contributor request"),
            contributor_records: s("contributor records"),
        }
    }
}

/// What the last forward pass left on the GPU, for the backward pass.
#[derive(Debug, Clone)]
struct ForwardState {
    n: usize,
    sh_coeffs: usize,
    camera: RenderCamera,
    options: RenderOptions,
    intersections: u32,
}

/// Sizes of one render.
#[derive(Debug, Clone, Copy)]
struct Frame {
    n: u32,
    sh_coeffs: u32,
    width: u32,
    height: u32,
    tiles_x: u32,
    tiles_y: u32,
}

impl Frame {
    fn pixels(&self) -> u32 {
        self.width * self.height
    }

    fn tiles(&self) -> u32 {
        self.tiles_x * self.tiles_y
    }
}

/// Counters of the GPU work, for tests and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RenderStats {
    /// Tile intersections of the last forward pass.
    pub intersections: u32,
    /// Total buffer reallocations so far (growth events).
    pub reallocations: u32,
}

/// The wgpu compute-shader rasteriser.
#[derive(Debug)]
pub struct WgpuRasterizer {
    ctx: Arc<GpuContext>,
    kernels: Kernels,
    scanner: Scanner,
    sorter: RadixSorter,
    uniforms: UniformPool,
    readback: Readback,
    buffers: Buffers,
    last: Option<ForwardState>,
}

impl WgpuRasterizer {
    /// Opens the default adapter and compiles the kernels.
    pub fn new() -> WgpuResult<Self> {
        Self::with_context(GpuContext::new()?)
    }

    /// Builds the rasteriser on an existing context.
    pub fn with_context(ctx: Arc<GpuContext>) -> WgpuResult<Self> {
        let kernels = Kernels::new(&ctx)?;
        Ok(Self {
            scanner: Scanner::new(&ctx)?,
            sorter: RadixSorter::new(&ctx)?,
            uniforms: UniformPool::default(),
            readback: Readback::new(&ctx),
            buffers: Buffers::new(&ctx),
            kernels,
            last: None,
            ctx,
        })
    }

    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// Intersection count of the last forward and buffer growth events so far.
    pub fn stats(&self) -> RenderStats {
        let b = &self.buffers;
        let reallocations = [
            &b.gaussians,
            &b.sh,
            &b.projected,
            &b.tile_counts,
            &b.depth_keys,
            &b.sorted_ids,
            &b.offsets,
            &b.tile_keys,
            &b.tile_values,
            &b.tile_ranges,
            &b.pixels,
            &b.gaussian_weight,
            &b.pixel_grads,
            &b.projected_grads,
            &b.param_grads,
            &b.sh_grads,
            &b.contributor_request,
            &b.contributor_records,
        ]
        .iter()
        .map(|buffer| buffer.reallocations)
        .sum();
        RenderStats {
            intersections: self.last.as_ref().map_or(0, |s| s.intersections),
            reallocations,
        }
    }

    /// Capacity in bytes of the tile-intersection key buffer (tests of growth).
    pub fn intersection_capacity_bytes(&self) -> u64 {
        self.buffers.tile_keys.capacity()
    }

    fn validate(
        &self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> CoreResult<Frame> {
        gaussians.validate()?;
        camera.validate()?;
        options.validate(camera)?;
        let width = camera.width();
        let height = camera.height();
        if width > 65_535 || height > 65_535 {
            return Err(CoreError::InvalidParameter {
                what: "camera size".into(),
                reason: format!(
                    "the wgpu backend renders at most 65535 x 65535, got {width} x {height}"
                ),
            });
        }
        let n = u32::try_from(gaussians.len()).map_err(|_| CoreError::InvalidParameter {
            what: "gaussians".into(),
            reason: format!("at most {} Gaussians, got {}", u32::MAX, gaussians.len()),
        })?;
        Ok(Frame {
            n,
            sh_coeffs: gaussians.sh_coeffs() as u32,
            width,
            height,
            tiles_x: width.div_ceil(TILE_SIZE),
            tiles_y: height.div_ceil(TILE_SIZE),
        })
    }

    fn render_params(
        &self,
        frame: &Frame,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> RenderParams {
        let cam = CameraParams::<f32>::new(camera);
        let row = |r: [f32; 3]| [r[0], r[1], r[2], 0.0];
        let v3 = |v: [f32; 3]| [v[0], v[1], v[2], 0.0];
        RenderParams {
            intrinsics: [cam.fx, cam.fy, cam.cx, cam.cy],
            rot0: row(cam.rotation[0]),
            rot1: row(cam.rotation[1]),
            rot2: row(cam.rotation[2]),
            translation: v3(cam.translation),
            center: v3(cam.center),
            tan_limits: cam.tan_limits,
            thresholds: [
                options.alpha_min as f32,
                options.alpha_max as f32,
                options.transmittance_min as f32,
                (-0.5 * options.extent_sigma * options.extent_sigma) as f32,
            ],
            extra: [
                options.extent_sigma as f32,
                options.near as f32,
                options.low_pass as f32,
                0.0,
            ],
            dims: [frame.width, frame.height, frame.tiles_x, frame.tiles_y],
            counts: [
                frame.n,
                frame.sh_coeffs,
                options.contributor_pixels.len() as u32,
                options.top_k as u32,
            ],
        }
    }

    fn upload_gaussians(&mut self, gaussians: &Gaussians) -> WgpuResult<()> {
        let mut packed = Vec::with_capacity(gaussians.len() * GAUSSIAN_STRIDE);
        for i in 0..gaussians.len() {
            packed.extend_from_slice(&gaussians.means[i]);
            packed.extend_from_slice(&gaussians.log_scales[i]);
            packed.extend_from_slice(&gaussians.quats[i]);
            packed.push(gaussians.opacity_logits[i]);
            packed.push(gaussians.motion_prob[i]);
        }
        self.buffers.gaussians.upload(&self.ctx, &packed)?;
        let sh: &[f32] = bytemuck::cast_slice(&gaussians.sh);
        self.buffers.sh.upload(&self.ctx, sh)?;
        Ok(())
    }

    /// Runs the forward pass on the GPU, leaving everything on the device.
    fn run_forward(
        &mut self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> WgpuResult<Frame> {
        let frame = self.validate(gaussians, camera, options)?;
        let ctx = self.ctx.clone();
        let params = self.render_params(&frame, camera, options);
        ctx.scoped("forward upload", || {
            self.upload_gaussians(gaussians)?;
            ctx.queue
                .write_buffer(&self.buffers.render_params, 0, bytemuck::bytes_of(&params));
            let n = u64::from(frame.n);
            let b = &mut self.buffers;
            b.projected.ensure(&ctx, 4 * PROJECTED_STRIDE * n)?;
            b.tile_counts.ensure(&ctx, 4 * n)?;
            b.depth_keys.ensure(&ctx, 4 * n)?;
            b.sorted_ids.ensure(&ctx, 4 * n)?;
            b.offsets.ensure(&ctx, 4 * n)?;
            b.gaussian_weight.ensure(&ctx, 4 * n)?;
            b.tile_ranges.ensure(&ctx, 8 * u64::from(frame.tiles()))?;
            b.pixels
                .ensure(&ctx, 4 * PIXEL_STRIDE as u64 * u64::from(frame.pixels()))?;
            Ok(())
        })?;
        // Submission 1: projection, depth sort, per-Gaussian intersection offsets.
        let total = ctx.scoped("projection and depth sort", || {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            let b = &self.buffers;
            let bin_params = BinParams {
                n: frame.n,
                intersections: 0,
                tiles_x: frame.tiles_x,
                tiles: frame.tiles(),
            };
            let bin_uniform = self.uniforms.push(&ctx, &bin_params).clone();
            let project_group = self.kernels.project.bind(
                &ctx,
                &[
                    (0, b.render_params.as_entire_binding()),
                    (1, b.gaussians.buffer().as_entire_binding()),
                    (2, b.sh.buffer().as_entire_binding()),
                    (3, b.projected.buffer().as_entire_binding()),
                    (4, b.tile_counts.buffer().as_entire_binding()),
                    (5, b.depth_keys.buffer().as_entire_binding()),
                    (6, b.sorted_ids.buffer().as_entire_binding()),
                ],
            );
            self.kernels
                .project
                .dispatch(&ctx, &mut encoder, &project_group, groups(frame.n, 256));
            self.sorter.record(
                &ctx,
                &mut encoder,
                &mut self.uniforms,
                &mut self.scanner,
                b.depth_keys.buffer(),
                b.sorted_ids.buffer(),
                frame.n,
                32,
            )?;
            let gather_group = self.kernels.gather_counts.bind(
                &ctx,
                &[
                    (0, bin_uniform.as_entire_binding()),
                    (1, b.tile_counts.buffer().as_entire_binding()),
                    (2, b.sorted_ids.buffer().as_entire_binding()),
                    (3, b.offsets.buffer().as_entire_binding()),
                ],
            );
            self.kernels.gather_counts.dispatch(
                &ctx,
                &mut encoder,
                &gather_group,
                groups(frame.n, 256),
            );
            self.scanner.record(
                &ctx,
                &mut encoder,
                &mut self.uniforms,
                b.offsets.buffer(),
                frame.n,
            )?;
            ctx.queue.submit([encoder.finish()]);
            self.uniforms.reset();
            let total_buffer = self.scanner.total_buffer().ok_or_else(|| WgpuError::Gpu {
                stage: "prefix sum".into(),
                message: "no total buffer".into(),
            })?;
            let total = self.readback.read::<u32>(&ctx, &[(total_buffer, 1)])?;
            Ok(total[0][0])
        })?;
        // Growth, never overflow: the intersection buffers take whatever this frame needs.
        let intersections = if frame.n == 0 { 0 } else { total };
        ctx.scoped("intersection buffers", || {
            let bytes = 4 * u64::from(intersections);
            self.buffers.tile_keys.ensure(&ctx, bytes)?;
            self.buffers.tile_values.ensure(&ctx, bytes)?;
            Ok(())
        })?;
        // Submission 2: intersections, tile sort, tile ranges, blending.
        ctx.scoped("binning and blending", || {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            let b = &self.buffers;
            let bin_params = BinParams {
                n: frame.n,
                intersections,
                tiles_x: frame.tiles_x,
                tiles: frame.tiles(),
            };
            let bin_uniform = self.uniforms.push(&ctx, &bin_params).clone();
            let emit_group = self.kernels.emit.bind(
                &ctx,
                &[
                    (0, bin_uniform.as_entire_binding()),
                    (1, b.tile_counts.buffer().as_entire_binding()),
                    (2, b.sorted_ids.buffer().as_entire_binding()),
                    (3, b.offsets.buffer().as_entire_binding()),
                    (4, b.projected.buffer().as_entire_binding()),
                    (5, b.tile_keys.buffer().as_entire_binding()),
                    (6, b.tile_values.buffer().as_entire_binding()),
                ],
            );
            self.kernels
                .emit
                .dispatch(&ctx, &mut encoder, &emit_group, groups(frame.n, 256));
            self.sorter.record(
                &ctx,
                &mut encoder,
                &mut self.uniforms,
                &mut self.scanner,
                b.tile_keys.buffer(),
                b.tile_values.buffer(),
                intersections,
                bits_for(frame.tiles().saturating_sub(1)).max(1),
            )?;
            encoder.clear_buffer(b.tile_ranges.buffer(), 0, None);
            let ranges_group = self.kernels.tile_ranges.bind(
                &ctx,
                &[
                    (0, bin_uniform.as_entire_binding()),
                    (5, b.tile_keys.buffer().as_entire_binding()),
                    (7, b.tile_ranges.buffer().as_entire_binding()),
                ],
            );
            self.kernels.tile_ranges.dispatch(
                &ctx,
                &mut encoder,
                &ranges_group,
                groups(intersections, 256),
            );
            encoder.clear_buffer(b.gaussian_weight.buffer(), 0, None);
            let forward_group = self.kernels.forward.bind(
                &ctx,
                &[
                    (0, b.render_params.as_entire_binding()),
                    (1, b.tile_ranges.buffer().as_entire_binding()),
                    (2, b.tile_values.buffer().as_entire_binding()),
                    (3, b.projected.buffer().as_entire_binding()),
                    (4, b.pixels.buffer().as_entire_binding()),
                    (5, b.gaussian_weight.buffer().as_entire_binding()),
                ],
            );
            self.kernels
                .forward
                .dispatch(&ctx, &mut encoder, &forward_group, frame.tiles());
            ctx.queue.submit([encoder.finish()]);
            self.uniforms.reset();
            Ok(())
        })?;
        self.last = Some(ForwardState {
            n: gaussians.len(),
            sh_coeffs: gaussians.sh_coeffs(),
            camera: *camera,
            options: options.clone(),
            intersections,
        });
        Ok(frame)
    }

    fn read_contributors(&mut self, options: &RenderOptions) -> WgpuResult<Vec<PixelContributors>> {
        let requested = options.contributor_pixels.len();
        if requested == 0 {
            return Ok(Vec::new());
        }
        let ctx = self.ctx.clone();
        let record_len = 1 + 2 * options.top_k;
        ctx.scoped("contribution records", || {
            let request: Vec<u32> = options
                .contributor_pixels
                .iter()
                .flat_map(|p| [p[0], p[1]])
                .collect();
            self.buffers.contributor_request.upload(&ctx, &request)?;
            self.buffers
                .contributor_records
                .ensure(&ctx, 4 * (requested * record_len) as u64)?;
            let b = &self.buffers;
            let group = self.kernels.contributors.bind(
                &ctx,
                &[
                    (0, b.render_params.as_entire_binding()),
                    (1, b.tile_ranges.buffer().as_entire_binding()),
                    (2, b.tile_values.buffer().as_entire_binding()),
                    (3, b.projected.buffer().as_entire_binding()),
                    (4, b.contributor_request.buffer().as_entire_binding()),
                    (5, b.contributor_records.buffer().as_entire_binding()),
                ],
            );
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            self.kernels.contributors.dispatch(
                &ctx,
                &mut encoder,
                &group,
                groups(requested as u32, 64),
            );
            ctx.queue.submit([encoder.finish()]);
            let records = self.readback.read::<u32>(
                &ctx,
                &[(b.contributor_records.buffer(), requested * record_len)],
            )?;
            Ok(records[0]
                .chunks(record_len)
                .zip(&options.contributor_pixels)
                .map(|(record, &pixel)| {
                    let count = (record[0] as usize).min(options.top_k);
                    let pairs = &record[1..1 + 2 * count];
                    PixelContributors {
                        pixel,
                        ids: pairs.chunks(2).map(|p| p[0]).collect(),
                        weights: pairs.chunks(2).map(|p| f32::from_bits(p[1])).collect(),
                    }
                })
                .collect())
        })
    }

    /// Forward pass with [`WgpuError`] errors.
    pub fn render(
        &mut self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> WgpuResult<RenderOutput> {
        let frame = self.run_forward(gaussians, camera, options)?;
        let ctx = self.ctx.clone();
        let pixel_count = frame.pixels() as usize;
        let read = ctx.scoped("forward readback", || {
            self.readback.read::<f32>(
                &ctx,
                &[
                    (self.buffers.pixels.buffer(), pixel_count * PIXEL_STRIDE),
                    (self.buffers.gaussian_weight.buffer(), frame.n as usize),
                ],
            )
        })?;
        let (pixels, gaussian_weight) = (&read[0], &read[1]);
        let mut out = RenderOutput {
            width: frame.width,
            height: frame.height,
            color: Vec::with_capacity(pixel_count),
            depth: Vec::with_capacity(pixel_count),
            alpha: Vec::with_capacity(pixel_count),
            static_weight: Vec::with_capacity(pixel_count),
            gaussian_weight: gaussian_weight.clone(),
            contributors: Vec::new(),
        };
        for p in pixels.chunks_exact(PIXEL_STRIDE) {
            out.color.push([p[0], p[1], p[2]]);
            out.depth.push(p[3]);
            out.alpha.push(p[4]);
            out.static_weight.push(p[5]);
        }
        out.contributors = self.read_contributors(options)?;
        Ok(out)
    }

    /// Backward pass with [`WgpuError`] errors.
    pub fn render_backward(
        &mut self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
        grads: &OutputGrads,
    ) -> WgpuResult<ParamGrads> {
        let fresh = self.last.as_ref().is_some_and(|s| {
            s.n == gaussians.len()
                && s.sh_coeffs == gaussians.sh_coeffs()
                && s.camera == *camera
                && s.options == *options
        });
        let frame = if fresh {
            self.validate(gaussians, camera, options)?
        } else {
            self.run_forward(gaussians, camera, options)?
        };
        grads.validate(camera.pixel_count())?;
        let ctx = self.ctx.clone();
        let n = frame.n as usize;
        let k = frame.sh_coeffs as usize;
        let pixel_count = frame.pixels() as usize;
        let mut packed = vec![0f32; pixel_count * PIXEL_GRAD_STRIDE];
        for (p, chunk) in packed.chunks_exact_mut(PIXEL_GRAD_STRIDE).enumerate() {
            if let Some(c) = grads.color.get(p) {
                chunk[..3].copy_from_slice(c);
            }
            if let Some(&d) = grads.depth.get(p) {
                chunk[3] = d;
            }
            if let Some(&a) = grads.alpha.get(p) {
                chunk[4] = a;
            }
        }
        let read = ctx.scoped("backward", || {
            self.buffers.pixel_grads.upload(&ctx, &packed)?;
            let b = &mut self.buffers;
            b.projected_grads
                .ensure(&ctx, 4 * PROJECTED_GRAD_STRIDE * n as u64)?;
            b.param_grads
                .ensure(&ctx, 4 * (PARAM_GRAD_STRIDE * n) as u64)?;
            b.sh_grads.ensure(&ctx, 4 * (3 * k * n) as u64)?;
            let b = &self.buffers;
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            encoder.clear_buffer(b.projected_grads.buffer(), 0, None);
            let backward_group = self.kernels.backward.bind(
                &ctx,
                &[
                    (0, b.render_params.as_entire_binding()),
                    (1, b.tile_ranges.buffer().as_entire_binding()),
                    (2, b.tile_values.buffer().as_entire_binding()),
                    (3, b.projected.buffer().as_entire_binding()),
                    (4, b.pixels.buffer().as_entire_binding()),
                    (5, b.pixel_grads.buffer().as_entire_binding()),
                    (6, b.projected_grads.buffer().as_entire_binding()),
                ],
            );
            self.kernels
                .backward
                .dispatch(&ctx, &mut encoder, &backward_group, frame.tiles());
            let project_group = self.kernels.project_backward.bind(
                &ctx,
                &[
                    (0, b.render_params.as_entire_binding()),
                    (1, b.gaussians.buffer().as_entire_binding()),
                    (2, b.sh.buffer().as_entire_binding()),
                    (3, b.projected.buffer().as_entire_binding()),
                    (4, b.projected_grads.buffer().as_entire_binding()),
                    (5, b.param_grads.buffer().as_entire_binding()),
                    (6, b.sh_grads.buffer().as_entire_binding()),
                ],
            );
            self.kernels.project_backward.dispatch(
                &ctx,
                &mut encoder,
                &project_group,
                groups(frame.n, 256),
            );
            ctx.queue.submit([encoder.finish()]);
            self.readback.read::<f32>(
                &ctx,
                &[
                    (b.param_grads.buffer(), PARAM_GRAD_STRIDE * n),
                    (b.sh_grads.buffer(), 3 * k * n),
                ],
            )
        })?;
        let (params, sh) = (&read[0], &read[1]);
        let mut out = ParamGrads::zeros(n, k);
        let mut pose = [0f64; 6];
        for (i, g) in params.chunks_exact(PARAM_GRAD_STRIDE).enumerate() {
            out.means[i] = [g[0], g[1], g[2]];
            out.log_scales[i] = [g[3], g[4], g[5]];
            out.quats[i] = [g[6], g[7], g[8], g[9]];
            out.opacity_logits[i] = g[10];
            out.means2d[i] = [g[11], g[12]];
            for (a, p) in pose.iter_mut().enumerate() {
                *p += f64::from(g[13 + a]);
            }
        }
        for (dst, src) in out.sh.iter_mut().zip(sh.chunks_exact(3)) {
            *dst = [src[0], src[1], src[2]];
        }
        out.pose = pose.map(|p| p as f32);
        Ok(out)
    }
}

/// Maps backend errors onto the engine's error type (input errors pass through unchanged).
pub fn to_core_error(error: WgpuError) -> CoreError {
    match error {
        WgpuError::Input(e) => e,
        other => CoreError::BackendUnavailable {
            backend: "wgpu".into(),
            reason: other.to_string(),
        },
    }
}

impl Rasterizer for WgpuRasterizer {
    fn name(&self) -> &'static str {
        "wgpu"
    }

    fn forward(
        &mut self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> CoreResult<RenderOutput> {
        let out = self
            .render(gaussians, camera, options)
            .map_err(to_core_error)?;
        out.check_finite()?;
        Ok(out)
    }

    fn backward(
        &mut self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
        grads: &OutputGrads,
    ) -> CoreResult<ParamGrads> {
        let out = self
            .render_backward(gaussians, camera, options, grads)
            .map_err(to_core_error)?;
        out.check_finite()?;
        Ok(out)
    }
}
