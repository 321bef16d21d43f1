//! SLAM-like benchmark scenes (SPEC, Rasteriser): a procedural 640×480 RGB-D frame of a box
//! room with a sphere, back-projected to one Gaussian per sampled pixel with a pixel-footprint
//! scale, subsampled to N, and viewed from a nearby pose. Shared by the CPU and GPU benchmarks
//! so both measure the same scene.
//!
//! Scale: an isotropic σ = (z / f)·√(P / N) (P = pixel count), the footprint of a pixel of the
//! subsampled grid, which is what seeding a map from every √(P/N)-th pixel gives; at N ≈ P it
//! is exactly z / f.

use nalgebra::Vector3;

use crate::geometry::{camera::PinholeCamera, se3, Pose, Twist};

use super::sh::SH_C0;
use super::types::{Gaussians, RenderCamera};

/// Depth (metres along the optical axis) and colour of the procedural room at pixel (u, v)
/// seen from the origin (camera frame = world frame for the source view).
fn room_sample(k: &PinholeCamera, u: f64, v: f64) -> (f64, [f64; 3]) {
    let d = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
    // Walls: x = ±2.0, floor y = 1.2 (y down), ceiling y = −1.6, back wall z = 4.5.
    let mut best = (f64::INFINITY, 0usize);
    let planes = [(0usize, -2.0), (0, 2.0), (1, 1.2), (1, -1.6), (2, 4.5)];
    for (i, &(axis, offset)) in planes.iter().enumerate() {
        let t = offset / d[axis];
        if t > 0.0 && t < best.0 {
            best = (t, i);
        }
    }
    // A sphere of radius 0.5 at (0.3, 0.2, 2.5).
    let c = Vector3::new(0.3, 0.2, 2.5);
    let (a, b, cc) = (d.dot(&d), -2.0 * d.dot(&c), c.dot(&c) - 0.25);
    let disc = b * b - 4.0 * a * cc;
    if disc > 0.0 {
        let t = (-b - disc.sqrt()) / (2.0 * a);
        if t > 0.0 && t < best.0 {
            best = (t, 5);
        }
    }
    let p = d * best.0;
    let base = [
        [0.8, 0.3, 0.2],
        [0.2, 0.6, 0.8],
        [0.5, 0.5, 0.45],
        [0.9, 0.9, 0.85],
        [0.3, 0.7, 0.3],
        [0.9, 0.7, 0.1],
    ][best.1];
    let checker = ((p.x * 4.0).floor() + (p.y * 4.0).floor() + (p.z * 4.0).floor()) as i64 % 2;
    let stripes = 0.5 + 0.5 * (p.x * 17.0 + p.y * 11.0 + p.z * 13.0).sin();
    let shade = 0.6 + 0.25 * checker.abs() as f64 + 0.15 * stripes;
    (p.z, base.map(|b| (b * shade).clamp(0.0, 1.0)))
}

/// A SLAM-like scene of (about) `n` Gaussians at `width × height` (fx = fy = 525·width/640),
/// and the camera it is rendered from (5 cm and ~2° away from the source view).
pub fn slam_scene(n: usize, width: u32, height: u32) -> (Gaussians<f32>, RenderCamera) {
    let f = 525.0 * width as f64 / 640.0;
    let k = PinholeCamera {
        fx: f,
        fy: f,
        cx: (width as f64 - 1.0) / 2.0,
        cy: (height as f64 - 1.0) / 2.0,
        width,
        height,
    };
    let pixels = width as usize * height as usize;
    let stride = (pixels as f64 / n.max(1) as f64).sqrt();
    let mut g = Gaussians::<f32>::default();
    // Low-discrepancy sampling of pixel positions (R2 sequence) so any N covers the frame.
    let (a1, a2) = (0.754_877_666_246_692_7, 0.569_840_290_998_053_3);
    for i in 0..n {
        let u = ((0.5 + a1 * i as f64) % 1.0) * width as f64 - 0.5;
        let v = ((0.5 + a2 * i as f64) % 1.0) * height as f64 - 0.5;
        let (z, rgb) = room_sample(&k, u, v);
        let p = k.unproject(u, v, z);
        g.means.push([p.x as f32, p.y as f32, p.z as f32]);
        let s = (z / f * stride).ln() as f32;
        g.log_scales.push([s; 3]);
        g.quats.push([1.0, 0.0, 0.0, 0.0]);
        g.opacity_logits.push(2.0 + (i % 7) as f32 * 0.3);
        g.sh.push(rgb.map(|c| ((c - 0.5) / SH_C0) as f32));
        g.motion_prob.push(((i % 10) as f32) / 10.0);
    }
    let world_from_source = Pose::identity();
    let nearby = world_from_source * se3::exp(&Twist::new(0.05, -0.02, 0.03, 0.01, -0.03, 0.015));
    (g, RenderCamera::from_world_from_camera(k, &nearby))
}
