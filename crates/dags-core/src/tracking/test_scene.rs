//! Procedural textured RGB-D scene for the tracking tests and benchmarks (not part of the
//! method): a box room with blocky random texture on its walls, optionally a textured box
//! "actor", ray-cast with 2×2 supersampling into RGB, depth (camera z) and the actor's mask.

use nalgebra::{Point3, Vector3};

use crate::geometry::camera::PinholeCamera;
use crate::geometry::se3::Pose;

/// An axis-aligned textured box in world coordinates.
#[derive(Debug, Clone, Copy)]
pub struct Actor {
    pub min: Vector3<f64>,
    pub max: Vector3<f64>,
}

/// A rendered RGB-D frame.
pub struct Rendered {
    pub rgb: Vec<u8>,
    pub depth: Vec<f32>,
    /// True where the actor is seen.
    pub actor_mask: Vec<bool>,
}

fn hash(a: i64, b: i64, seed: u64) -> f64 {
    let mut z = (a as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(seed.wrapping_mul(0x1656_67B1_9E37_79F9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// Grey value in [0, 1] of the texture at surface coordinates (a, b) (metres).
pub fn texture(a: f64, b: f64, seed: u64) -> f64 {
    let cell = |s: f64, k: u64| hash((a / s).floor() as i64, (b / s).floor() as i64, seed * 7 + k);
    0.55 * cell(0.11, 1) + 0.3 * cell(0.045, 2) + 0.15 * cell(0.019, 3)
}

/// Half-extents of the room around the world origin: x ∈ ±2.2, y ∈ [−1.6, 1.3], z ∈ [−1, 4].
const ROOM_MIN: [f64; 3] = [-2.2, -1.6, -1.0];
const ROOM_MAX: [f64; 3] = [2.2, 1.3, 4.0];

/// Nearest surface hit along a world ray: (distance along `dir`, grey value, actor hit).
fn cast(origin: &Vector3<f64>, dir: &Vector3<f64>, actor: Option<&Actor>) -> (f64, f64, bool) {
    let mut best = (f64::INFINITY, 0.5, false);
    // Room walls from inside: the exit plane on each axis.
    for k in 0..3 {
        if dir[k].abs() < 1e-12 {
            continue;
        }
        let wall = if dir[k] > 0.0 {
            ROOM_MAX[k]
        } else {
            ROOM_MIN[k]
        };
        let s = (wall - origin[k]) / dir[k];
        if s > 0.0 && s < best.0 {
            let p = origin + dir * s;
            let (a, b) = match k {
                0 => (p.y, p.z),
                1 => (p.x, p.z),
                _ => (p.x, p.y),
            };
            let seed = (k as u64) * 2 + u64::from(dir[k] > 0.0);
            best = (s, texture(a, b, seed), false);
        }
    }
    if let Some(box_) = actor {
        // Slab test.
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        let mut axis = 0;
        for k in 0..3 {
            let inv = 1.0 / dir[k];
            let (mut a, mut b) = (
                (box_.min[k] - origin[k]) * inv,
                (box_.max[k] - origin[k]) * inv,
            );
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            if a > t0 {
                t0 = a;
                axis = k;
            }
            t1 = t1.min(b);
        }
        if t0 <= t1 && t0 > 0.0 && t0 < best.0 {
            // Texture in box coordinates so that it moves with the box.
            let p = origin + dir * t0 - box_.min;
            let (a, b) = match axis {
                0 => (p.y, p.z),
                1 => (p.x, p.z),
                _ => (p.x, p.y),
            };
            best = (t0, 0.2 + 0.8 * texture(a, b, 11 + axis as u64), true);
        }
    }
    best
}

/// Renders the room (and actor) seen by `camera_from_world`.
pub fn render(camera: &PinholeCamera, camera_from_world: &Pose, actor: Option<&Actor>) -> Rendered {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let world_from_camera = camera_from_world.inverse();
    let origin = world_from_camera.translation.vector;
    let rot = world_from_camera.rotation;
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![0f32; w * h];
    let mut actor_mask = vec![false; w * h];
    for v in 0..h {
        for u in 0..w {
            let mut grey = 0.0;
            let mut hits_actor = 0;
            for (du, dv) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
                let d_cam = Vector3::new(
                    (u as f64 + du - camera.cx) / camera.fx,
                    (v as f64 + dv - camera.cy) / camera.fy,
                    1.0,
                );
                let (_, g, a) = cast(&origin, &(rot * d_cam), actor);
                grey += 0.25 * g;
                hits_actor += usize::from(a);
            }
            let d_cam = Vector3::new(
                (u as f64 - camera.cx) / camera.fx,
                (v as f64 - camera.cy) / camera.fy,
                1.0,
            );
            let (s, _, a) = cast(&origin, &(rot * d_cam), actor);
            let i = v * w + u;
            // Along d_cam (z = 1) the ray parameter is the camera depth.
            depth[i] = s as f32;
            actor_mask[i] = a || hits_actor >= 2;
            let g = (grey * 255.0).round().clamp(0.0, 255.0) as u8;
            rgb[3 * i..3 * i + 3].copy_from_slice(&[g, g, g]);
        }
    }
    Rendered {
        rgb,
        depth,
        actor_mask,
    }
}

/// World point seen at pixel (u, v) with depth z by camera_from_world (test helper).
pub fn world_point(
    camera: &PinholeCamera,
    camera_from_world: &Pose,
    u: f64,
    v: f64,
    z: f64,
) -> Vector3<f64> {
    (camera_from_world.inverse() * Point3::from(camera.unproject(u, v, z))).coords
}

/// The small camera (160×120) the pipeline tests render this scene with.
pub fn small_camera() -> crate::error::CoreResult<PinholeCamera> {
    PinholeCamera::new(200.0, 200.0, 79.5, 59.5, 160, 120)
}

/// Frame `i` of the pipeline tests' path: 2 cm / 5 mm of translation and 0.01 rad of yaw per
/// frame.
pub fn small_path(i: usize) -> Pose {
    crate::geometry::se3::exp(&nalgebra::Vector6::new(
        0.02 * i as f64,
        0.005 * i as f64,
        0.0,
        0.0,
        0.01 * i as f64,
        0.0,
    ))
}
