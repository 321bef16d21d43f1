//! Test support shared by unit tests, integration tests and benches: opening the GPU context
//! under the `DAGS_REQUIRE_GPU` policy (a missing adapter fails loudly unless it is `0`).

use std::sync::Arc;

use crate::context::{gpu_required, ContextOptions, GpuContext, REQUIRE_GPU_ENV};

/// Opens a context for a test. Without an adapter: panics with the reason (CI must not
/// silently skip), or returns `None` when `DAGS_REQUIRE_GPU=0`.
pub fn context_for_test(options: ContextOptions) -> Option<Arc<GpuContext>> {
    match GpuContext::with_options(options) {
        Ok(ctx) => Some(ctx),
        Err(error) if !gpu_required() => {
            eprintln!("skipping GPU test ({REQUIRE_GPU_ENV}=0): {error}");
            None
        }
        Err(error) => panic!(
            "GPU test needs a wgpu adapter and found none: {error}. Set {REQUIRE_GPU_ENV}=0 to \
             let GPU tests pass on a machine without Vulkan."
        ),
    }
}

/// [`context_for_test`] with default options (honours `DAGS_WGPU_FORCE_CAS_ATOMICS`).
pub fn default_context_for_test() -> Option<Arc<GpuContext>> {
    let force = std::env::var(crate::context::FORCE_CAS_ATOMICS_ENV).is_ok_and(|v| v == "1");
    context_for_test(ContextOptions {
        force_cas_atomics: force,
    })
}

use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::Pose;
use dags_core::raster::{sh_coeff_count, Gaussians, RenderCamera};
use dags_core::CoreResult;
use nalgebra::{Translation3, UnitQuaternion, Vector3};

/// Small deterministic generator (SplitMix64) so that scenes need no `rand` dependency in
/// the library; tests and benches get identical scenes on every machine.
#[derive(Debug, Clone)]
pub struct SceneRng(u64);

impl SceneRng {
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let unit = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * unit
    }
}

/// A camera looking down +z from a slightly perturbed pose.
pub fn test_camera(width: u32, height: u32, rng: &mut SceneRng) -> CoreResult<RenderCamera> {
    let f = 0.9 * f64::from(width.max(height)).max(1.0);
    let intrinsics = PinholeCamera::new(
        f,
        f * 1.02,
        0.5 * f64::from(width) - 0.3,
        0.5 * f64::from(height) + 0.2,
        width,
        height,
    )?;
    let rotation = UnitQuaternion::from_euler_angles(
        rng.uniform(-0.05, 0.05),
        rng.uniform(-0.05, 0.05),
        rng.uniform(-0.05, 0.05),
    );
    let translation = Translation3::new(
        rng.uniform(-0.05, 0.05),
        rng.uniform(-0.05, 0.05),
        rng.uniform(-0.05, 0.05),
    );
    Ok(RenderCamera::new(
        intrinsics,
        Pose::from_parts(translation, rotation),
    ))
}

/// Random Gaussians in the camera's view (plus a few behind it and beside it): means at depth
/// 0.5–4 m across the frustum, scales 1–30 cm, random rotations, opacities and SH colour.
pub fn random_scene(seed: u64, n: usize, sh_degree: u32, camera: &RenderCamera) -> Gaussians {
    let mut rng = SceneRng::new(seed);
    let k = sh_coeff_count(sh_degree);
    let world_from_camera = camera.world_from_camera();
    let intr = &camera.intrinsics;
    let mut g = Gaussians::default();
    for i in 0..n {
        let z = if i % 17 == 3 {
            rng.uniform(-2.0, 0.005)
        } else {
            rng.uniform(0.5, 4.0)
        };
        let u = rng.uniform(-0.2, 1.2) * f64::from(intr.width);
        let v = rng.uniform(-0.2, 1.2) * f64::from(intr.height);
        let p_cam = Vector3::new(
            (u - intr.cx) / intr.fx * z.abs(),
            (v - intr.cy) / intr.fy * z.abs(),
            z,
        );
        let p = world_from_camera * nalgebra::Point3::from(p_cam);
        g.means.push([p.x as f32, p.y as f32, p.z as f32]);
        g.log_scales
            .push([0, 1, 2].map(|_| rng.uniform(0.01f64.ln(), 0.3f64.ln()) as f32));
        g.quats
            .push([0, 1, 2, 3].map(|_| rng.uniform(-1.0, 1.0) as f32 + 0.01));
        g.opacity_logits.push(rng.uniform(-2.0, 4.0) as f32);
        for c in 0..k {
            let spread = if c == 0 { 1.5 } else { 0.3 };
            g.sh.push([0, 1, 2].map(|_| rng.uniform(-spread, spread) as f32));
        }
        g.motion_prob.push(rng.uniform(0.0, 1.0) as f32);
    }
    g
}

/// Depth and colour of a synthetic 640x480-style RGB-D frame at pixel (u, v): a room with a
/// back wall, a floor, and two boxes, like the frames mapping back-projects.
fn synthetic_surface(u: f64, v: f64, width: f64, height: f64) -> (f64, [f64; 3]) {
    let x = u / width;
    let y = v / height;
    let mut depth = 4.0 - 0.6 * x;
    let mut rgb = [0.7, 0.65, 0.6];
    if y > 0.65 {
        // Floor: depth grows towards the horizon.
        depth = (1.2 / (y - 0.45)).min(depth);
        rgb = [0.45, 0.35, 0.25];
    }
    if (0.15..0.4).contains(&x) && (0.35..0.8).contains(&y) {
        depth = 2.0 + 0.3 * x;
        rgb = [0.2, 0.4, 0.8];
    }
    if (0.55..0.85).contains(&x) && (0.2..0.6).contains(&y) {
        depth = 1.4 + 0.2 * y;
        rgb = [0.8, 0.3, 0.2];
    }
    let texture = 0.08 * ((u * 0.3).sin() * (v * 0.2).cos());
    (depth, rgb.map(|c| (c + texture).clamp(0.0, 1.0)))
}

/// SPEC "SLAM-like" benchmark scene: back-projects a synthetic `width x height` RGB-D frame
/// with pixel-footprint scales (z / f), subsamples it to `n` Gaussians, and returns them with a
/// camera at a nearby pose (3 cm, ~1° away). Degree-0 colour, opacity 0.9, thin along the
/// viewing ray.
pub fn slam_like_scene(
    n: usize,
    width: u32,
    height: u32,
    seed: u64,
) -> CoreResult<(Gaussians, RenderCamera)> {
    let f = 525.0 * f64::from(width) / 640.0;
    let intrinsics = PinholeCamera::new(
        f,
        f,
        0.5 * f64::from(width) - 0.5,
        0.5 * f64::from(height) - 0.5,
        width,
        height,
    )?;
    let pixels = width as usize * height as usize;
    let mut rng = SceneRng::new(seed);
    // Keep each pixel with probability n / pixels (then trim or top up to exactly n).
    let mut chosen: Vec<usize> = (0..pixels)
        .filter(|_| rng.uniform(0.0, 1.0) < n as f64 / pixels as f64)
        .collect();
    while chosen.len() < n {
        chosen.push((rng.next_u64() % pixels as u64) as usize);
    }
    chosen.truncate(n);
    let c0 = dags_core::raster::sh::SH_C0;
    let mut g = Gaussians::default();
    for &p in &chosen {
        let u = (p % width as usize) as f64 + rng.uniform(-0.5, 0.5);
        let v = (p / width as usize) as f64 + rng.uniform(-0.5, 0.5);
        let (z, rgb) = synthetic_surface(u, v, f64::from(width), f64::from(height));
        let x = (u - intrinsics.cx) / intrinsics.fx * z;
        let y = (v - intrinsics.cy) / intrinsics.fy * z;
        g.means.push([x as f32, y as f32, z as f32]);
        let footprint = (z / f).ln() as f32;
        g.log_scales.push([footprint, footprint, footprint - 1.0]);
        g.quats.push([1.0, 0.0, 0.0, 0.0]);
        g.opacity_logits.push(2.2);
        g.sh.push(rgb.map(|c| ((c - 0.5) / c0) as f32));
        g.motion_prob.push(if rng.uniform(0.0, 1.0) < 0.1 {
            0.9
        } else {
            0.05
        });
    }
    // The reference frame is the world frame; render from a nearby pose.
    let world_from_camera = Pose::from_parts(
        Translation3::new(0.03, -0.02, 0.01),
        UnitQuaternion::from_euler_angles(0.01, -0.015, 0.005),
    );
    Ok((
        g,
        RenderCamera::from_world_from_camera(intrinsics, &world_from_camera),
    ))
}
