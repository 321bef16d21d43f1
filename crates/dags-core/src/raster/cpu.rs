//! The CPU reference backend: projection → tile binning → blending, forward and backward,
//! generic over f32 (the [`Rasterizer`] implementation) and f64 (gradient checks).
//!
//! Hand-written rather than borrowed: no maintained Rust crate offers a differentiable
//! 3DGS rasteriser on the CPU with these conventions (brush and gsplat are GPU-only).

use rayon::prelude::*;

use crate::error::{CoreError, CoreResult};

use super::backend::Rasterizer;
use super::project::{
    project_backward_one, project_gaussians, CameraParams, GaussianGrads, ProjectedGaussian,
    ProjectedGrads,
};
use super::rasterize::{
    pixel_contributors, rasterize_backward, rasterize_forward, tile_major_index, PixelSums,
};
use super::real::Real;
use super::tiles::{bin_gaussians, TileBins};
use super::types::{Gaussians, OutputGrads, ParamGrads, RenderCamera, RenderOptions, RenderOutput};

/// What a forward pass leaves for the backward pass.
#[derive(Debug, Clone)]
struct ForwardKey {
    n: usize,
    camera: RenderCamera,
    options: RenderOptions,
}

/// CPU renderer with buffers reused across calls.
#[derive(Debug, Default)]
pub struct CpuRenderer<T: Real> {
    projected: Vec<ProjectedGaussian<T>>,
    bins: TileBins,
    /// The forward's per-pixel sums, tile-major (what the backward pass reads).
    tile_sums: Vec<PixelSums<T>>,
    entry_weight: Vec<T>,
    entry_grads: Vec<ProjectedGrads<T>>,
    last: Option<ForwardKey>,
}

/// The f32 CPU backend.
pub type CpuRasterizer = CpuRenderer<f32>;

impl<T: Real> CpuRenderer<T> {
    pub fn new() -> Self {
        Self {
            projected: Vec::new(),
            bins: TileBins::default(),
            tile_sums: Vec::new(),
            entry_weight: Vec::new(),
            entry_grads: Vec::new(),
            last: None,
        }
    }

    /// Stage 1 results of the last forward pass.
    pub fn projected(&self) -> &[ProjectedGaussian<T>] {
        &self.projected
    }

    /// Stage 2–3 results of the last forward pass.
    pub fn bins(&self) -> &TileBins {
        &self.bins
    }

    fn validate(
        gaussians: &Gaussians<T>,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> CoreResult<()> {
        gaussians.validate()?;
        camera.validate()?;
        options.validate(camera)?;
        if gaussians.len() > u32::MAX as usize {
            return Err(CoreError::InvalidParameter {
                what: "gaussians".into(),
                reason: format!("at most {} Gaussians, got {}", u32::MAX, gaussians.len()),
            });
        }
        Ok(())
    }

    fn run_forward(
        &mut self,
        gaussians: &Gaussians<T>,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> CoreResult<()> {
        Self::validate(gaussians, camera, options)?;
        let cam = CameraParams::<T>::new(camera);
        project_gaussians(gaussians, &cam, options, &mut self.projected);
        let total: usize = self.projected.par_iter().map(|p| p.tile_count()).sum();
        if total > u32::MAX as usize {
            return Err(CoreError::InvalidParameter {
                what: "render".into(),
                reason: format!("{total} tile intersections exceed the 2^32 index range"),
            });
        }
        bin_gaussians(
            &self.projected,
            cam.tiles_x(),
            cam.tiles_y(),
            &mut self.bins,
        );
        rasterize_forward(
            &self.projected,
            &self.bins,
            cam.width,
            cam.height,
            options,
            &mut self.tile_sums,
            &mut self.entry_weight,
        );
        self.last = Some(ForwardKey {
            n: gaussians.len(),
            camera: *camera,
            options: options.clone(),
        });
        Ok(())
    }

    /// Renders the Gaussians (SPEC, Rasteriser outputs).
    pub fn forward(
        &mut self,
        gaussians: &Gaussians<T>,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> CoreResult<RenderOutput<T>> {
        self.run_forward(gaussians, camera, options)?;
        let mut gaussian_weight = vec![T::ZERO; gaussians.len()];
        for (&id, &w) in self.bins.ids.iter().zip(self.entry_weight.iter()) {
            gaussian_weight[id as usize] += w;
        }
        let (width, height) = (camera.width() as usize, camera.height() as usize);
        let n_pix = width * height;
        let mut out = RenderOutput {
            width: camera.width(),
            height: camera.height(),
            color: vec![[T::ZERO; 3]; n_pix],
            depth: vec![T::ZERO; n_pix],
            alpha: vec![T::ZERO; n_pix],
            static_weight: vec![T::ZERO; n_pix],
            gaussian_weight,
            contributors: Vec::new(),
        };
        let tiles_x = self.bins.tiles_x as usize;
        let sums = &self.tile_sums;
        out.color
            .par_chunks_mut(width)
            .zip(out.depth.par_chunks_mut(width))
            .zip(out.alpha.par_chunks_mut(width))
            .zip(out.static_weight.par_chunks_mut(width))
            .enumerate()
            .for_each(|(y, (((color, depth), alpha), static_weight))| {
                for x in 0..width {
                    let p = &sums[tile_major_index(x, y, tiles_x)];
                    color[x] = p.color;
                    depth[x] = p.depth;
                    alpha[x] = p.alpha;
                    // A = 1 − T can round just below Σw(1 − M): clamp the ratio to 1.
                    static_weight[x] = if p.alpha > T::ZERO {
                        (p.static_sum / p.alpha).min(T::ONE)
                    } else {
                        T::ONE
                    };
                }
            });
        out.contributors = options
            .contributor_pixels
            .iter()
            .map(|&px| pixel_contributors(&self.projected, &self.bins, options, px))
            .collect();
        out.check_finite()?;
        Ok(out)
    }

    /// Gradients for the render of the last `forward` call (recomputed first when this
    /// renderer has not rendered these Gaussians, camera and options).
    pub fn backward(
        &mut self,
        gaussians: &Gaussians<T>,
        camera: &RenderCamera,
        options: &RenderOptions,
        grads: &OutputGrads<T>,
    ) -> CoreResult<ParamGrads<T>> {
        let fresh = match &self.last {
            Some(k) => k.n == gaussians.len() && k.camera == *camera && k.options == *options,
            None => false,
        };
        if fresh {
            Self::validate(gaussians, camera, options)?;
        } else {
            self.run_forward(gaussians, camera, options)?;
        }
        grads.validate(camera.pixel_count())?;
        let cam = CameraParams::<T>::new(camera);
        rasterize_backward(
            &self.projected,
            &self.bins,
            cam.width,
            cam.height,
            options,
            &self.tile_sums,
            &grads.color,
            &grads.depth,
            &grads.alpha,
            &mut self.entry_grads,
        );
        let n = gaussians.len();
        let k = gaussians.sh_coeffs();
        let mut per_gaussian = vec![ProjectedGrads::<T>::default(); n];
        for (&id, g) in self.bins.ids.iter().zip(self.entry_grads.iter()) {
            per_gaussian[id as usize].add(g);
        }
        let mut out = ParamGrads::zeros(n, k);
        let projected = &self.projected;
        let chained: Vec<GaussianGrads<T>> = out
            .sh
            .par_chunks_mut(k)
            .enumerate()
            .with_min_len(512)
            .map(|(i, gsh)| {
                if !projected[i].is_visible() {
                    return GaussianGrads::default();
                }
                project_backward_one(
                    gaussians,
                    i,
                    &cam,
                    options,
                    &projected[i],
                    &per_gaussian[i],
                    gsh,
                )
            })
            .collect();
        let mut pose = [T::ZERO; 6];
        for (i, c) in chained.iter().enumerate() {
            out.means[i] = c.mean;
            out.log_scales[i] = c.log_scale;
            out.quats[i] = c.quat;
            out.opacity_logits[i] = c.opacity_logit;
            out.means2d[i] = per_gaussian[i].mean2d;
            for a in 0..6 {
                pose[a] += c.pose[a];
            }
        }
        out.pose = pose;
        out.check_finite()?;
        Ok(out)
    }
}

impl Rasterizer for CpuRenderer<f32> {
    fn name(&self) -> &'static str {
        "cpu"
    }

    fn forward(
        &mut self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
    ) -> CoreResult<RenderOutput> {
        CpuRenderer::forward(self, gaussians, camera, options)
    }

    fn backward(
        &mut self,
        gaussians: &Gaussians,
        camera: &RenderCamera,
        options: &RenderOptions,
        grads: &OutputGrads,
    ) -> CoreResult<ParamGrads> {
        CpuRenderer::backward(self, gaussians, camera, options, grads)
    }
}
