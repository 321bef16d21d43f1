//! Sub-pixel refinement of guided correspondences.
//!
//! ORB keypoints sit on the integer grid of their pyramid level, so a level-s keypoint is
//! quantised to 1.2^s full-resolution pixels (up to ±1.8 px at level 7). Each map point keeps
//! the grey patch around the keypoint that created it; when the point is matched again, the
//! patch is aligned to the current image by Gauss–Newton (Lucas–Kanade) over the patch
//! centre, with the patch's shape warped by the affine map the predicted pose induces
//! (fronto-parallel plane at the point's depth in the reference view) and zero-mean
//! residuals (insensitive to a brightness offset). The aligned centre replaces the keypoint in
//! the pose residuals; an alignment that drifts, stays ambiguous or correlates poorly keeps the
//! keypoint. This is the feature-alignment step of semi-direct odometry (SVO), written here
//! because kornia's ORB exposes neither sub-pixel positions nor its pyramid.

use nalgebra::{Matrix2, Point3, Vector2};

use crate::geometry::camera::PinholeCamera;
use crate::geometry::se3::Pose;

/// Half width of the square reference patch, full-resolution pixels (patch 2h+1 wide).
pub const PATCH_HALF: usize = 3;
/// Samples per reference patch.
pub const PATCH_LEN: usize = (2 * PATCH_HALF + 1) * (2 * PATCH_HALF + 1);

/// Settings of the alignment (defaults: `configs/tracking.yaml`, `subpixel`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SubpixelConfig {
    /// Refine guided correspondences at all.
    pub enabled: bool,
    /// Gauss–Newton iterations at most.
    pub max_iterations: usize,
    /// Largest distance (px, ×1.2^octave) the aligned centre may end from the keypoint.
    pub max_shift_px: f64,
    /// Smallest zero-mean normalised cross-correlation an accepted alignment reaches.
    pub min_zncc: f64,
    /// Smallest ratio of the normal matrix's eigenvalues (weak / strong gradient direction):
    /// below it the patch is an edge or flat and has no stable 2D position.
    pub min_eigen_ratio: f64,
}

impl Default for SubpixelConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_iterations: 10,
            max_shift_px: 1.5,
            min_zncc: 0.8,
            min_eigen_ratio: 0.05,
        }
    }
}

/// A row-major grey image, sampled bilinearly as floats.
#[derive(Clone, Copy)]
pub struct GrayView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
}

impl<'a> GrayView<'a> {
    /// Wraps `data` (`width × height` bytes); `None` when the length does not match.
    pub fn new(data: &'a [u8], width: usize, height: usize) -> Option<Self> {
        (width.checked_mul(height) == Some(data.len())).then_some(Self {
            data,
            width,
            height,
        })
    }

    /// Bilinear sample with its gradient; `None` where the 2×2 support leaves the image (or a
    /// coordinate is not finite).
    fn sample(&self, x: f64, y: f64) -> Option<(f64, f64, f64)> {
        // Compared as floats before any cast, so huge or infinite coordinates cannot overflow.
        if !(x >= 0.0
            && y >= 0.0
            && x < self.width.saturating_sub(1) as f64
            && y < self.height.saturating_sub(1) as f64)
        {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let at = |u: usize, v: usize| self.data[v * self.width + u] as f64;
        let (a, b) = (at(x0, y0), at(x0 + 1, y0));
        let (c, d) = (at(x0, y0 + 1), at(x0 + 1, y0 + 1));
        let top = a + fx * (b - a);
        let bottom = c + fx * (d - c);
        let value = top + fy * (bottom - top);
        let gx = (b - a) + fy * ((d - c) - (b - a));
        let gy = bottom - top;
        Some((value, gx, gy))
    }
}

/// The affine map from reference-patch offsets to this view's pixels, and the reference
/// keypoint's predicted position: the keypoint's neighbourhood is taken as a fronto-parallel
/// plane at `reference_depth` in the reference camera and moved by
/// `current_from_reference = camera_from_world · reference_camera_from_world⁻¹`. `None` when
/// the point or its neighbours fall behind the camera.
pub fn predicted_warp(
    camera: &PinholeCamera,
    reference_camera_from_world: &Pose,
    reference_uv: [f64; 2],
    reference_depth: f64,
    camera_from_world: &Pose,
) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let current_from_reference = camera_from_world * reference_camera_from_world.inverse();
    let project = |du: f64, dv: f64| {
        let pc = camera.unproject(reference_uv[0] + du, reference_uv[1] + dv, reference_depth);
        camera.project(&(current_from_reference * Point3::from(pc)).coords)
    };
    let centre = project(0.0, 0.0)?;
    let warp = Matrix2::from_columns(&[project(1.0, 0.0)? - centre, project(0.0, 1.0)? - centre]);
    Some((centre, warp))
}

/// Grey values of the patch centred at `uv` (axis-aligned, 1 px spacing); `None` near borders.
pub fn extract_patch(image: &GrayView<'_>, uv: [f64; 2]) -> Option<Box<[f32]>> {
    let h = PATCH_HALF as f64;
    let mut out = Vec::with_capacity(PATCH_LEN);
    for j in 0..=2 * PATCH_HALF {
        for i in 0..=2 * PATCH_HALF {
            let (v, _, _) = image.sample(uv[0] + i as f64 - h, uv[1] + j as f64 - h)?;
            out.push(v as f32);
        }
    }
    Some(out.into_boxed_slice())
}

/// Aligns `reference` (from [`extract_patch`]) to `image`: the reference offset `o` maps to
/// `centre + warp·o`. Starts at `start`; returns the aligned centre and its ZNCC, or `None`
/// when the patch leaves the image, the normal matrix is singular or the shift exceeds
/// `max_shift` pixels.
pub fn align_patch(
    image: &GrayView<'_>,
    reference: &[f32],
    warp: &Matrix2<f64>,
    start: Vector2<f64>,
    max_shift: f64,
    config: &SubpixelConfig,
) -> Option<(Vector2<f64>, f64)> {
    if reference.len() != PATCH_LEN
        || !warp.iter().all(|v| v.is_finite())
        || !start.iter().all(|v| v.is_finite())
    {
        return None;
    }
    let n = PATCH_LEN as f64;
    let ref_mean = reference.iter().map(|&v| v as f64).sum::<f64>() / n;
    let h = PATCH_HALF as f64;
    let mut warped = [Vector2::zeros(); PATCH_LEN];
    for (k, w) in warped.iter_mut().enumerate() {
        let o = Vector2::new(
            (k % (2 * PATCH_HALF + 1)) as f64 - h,
            (k / (2 * PATCH_HALF + 1)) as f64 - h,
        );
        *w = warp * o;
    }
    let mut centre = start;
    let mut samples = [(0.0, 0.0, 0.0); PATCH_LEN];
    let sample_all = |centre: Vector2<f64>, samples: &mut [(f64, f64, f64); PATCH_LEN]| {
        for (s, o) in samples.iter_mut().zip(&warped) {
            *s = image.sample(centre.x + o.x, centre.y + o.y)?;
        }
        Some(())
    };
    for _ in 0..config.max_iterations {
        sample_all(centre, &mut samples)?;
        let (mut sv, mut sgx, mut sgy) = (0.0, 0.0, 0.0);
        for s in &samples {
            sv += s.0;
            sgx += s.1;
            sgy += s.2;
        }
        let (cur_mean, gx_mean, gy_mean) = (sv / n, sgx / n, sgy / n);
        let (mut hxx, mut hxy, mut hyy, mut bx, mut by) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (s, &r) in samples.iter().zip(reference) {
            // d/dc of the zero-mean residual: the gradient minus its patch mean.
            let (gx, gy) = (s.1 - gx_mean, s.2 - gy_mean);
            let residual = (s.0 - cur_mean) - (r as f64 - ref_mean);
            hxx += gx * gx;
            hxy += gx * gy;
            hyy += gy * gy;
            bx += gx * residual;
            by += gy * residual;
        }
        let det = hxx * hyy - hxy * hxy;
        // A flat or one-dimensional patch (an edge) has no stable 2D position: the weak
        // gradient direction must carry a share of the strong one.
        let half_trace = 0.5 * (hxx + hyy);
        let spread = (half_trace * half_trace - det).max(0.0).sqrt();
        let (weak, strong) = (half_trace - spread, half_trace + spread);
        if !(strong > 0.0 && weak >= config.min_eigen_ratio * strong) {
            return None;
        }
        let step = Vector2::new(hyy * bx - hxy * by, hxx * by - hxy * bx) / det;
        centre -= step;
        if (centre - start).norm() > max_shift {
            return None;
        }
        if step.norm() < 0.01 {
            break;
        }
    }
    sample_all(centre, &mut samples)?;
    Some((centre, zncc(samples.iter().map(|s| s.0), reference)))
}

/// Zero-mean normalised cross-correlation of a sample sequence with a reference patch.
fn zncc(values: impl Iterator<Item = f64>, reference: &[f32]) -> f64 {
    let mut cur = [0.0; PATCH_LEN];
    for (c, v) in cur.iter_mut().zip(values) {
        *c = v;
    }
    let n = PATCH_LEN as f64;
    let (mc, mr) = (
        cur.iter().sum::<f64>() / n,
        reference.iter().map(|&v| v as f64).sum::<f64>() / n,
    );
    let (mut num, mut dc, mut dr) = (0.0, 0.0, 0.0);
    for (&c, &r) in cur.iter().zip(reference) {
        let (a, b) = (c - mc, r as f64 - mr);
        num += a * b;
        dc += a * a;
        dr += b * b;
    }
    if dc <= 0.0 || dr <= 0.0 {
        return 0.0;
    }
    num / (dc * dr).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 96;
    const H: usize = 80;

    /// A smooth, corner-rich intensity field (sums of Gaussian blobs), band-limited so that
    /// bilinear sampling of its raster is accurate to well below 0.05 px.
    fn field(x: f64, y: f64) -> f64 {
        let blobs = [
            (40.0, 35.0, 4.0, 90.0),
            (47.0, 41.0, 3.0, -70.0),
            (36.0, 44.0, 3.5, 60.0),
            (52.0, 30.0, 5.0, 50.0),
        ];
        let mut v = 100.0;
        for (cx, cy, s, a) in blobs {
            let d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
            v += a * (-d2 / (2.0 * s * s)).exp();
        }
        v
    }

    /// Raster of `field` seen through `image_from_field` (pixel (u, v) shows field(map(u, v))).
    fn raster(map: impl Fn(f64, f64) -> (f64, f64)) -> Vec<u8> {
        let mut out = Vec::with_capacity(W * H);
        for v in 0..H {
            for u in 0..W {
                let (x, y) = map(u as f64, v as f64);
                out.push(field(x, y).round().clamp(0.0, 255.0) as u8);
            }
        }
        out
    }

    fn view(data: &[u8]) -> GrayView<'_> {
        GrayView::new(data, W, H).unwrap()
    }

    /// `align_patch` with the identity warp, 2 px of travel and the default settings.
    fn align_unwarped(
        image: &[u8],
        reference: &[f32],
        start: Vector2<f64>,
    ) -> Option<(Vector2<f64>, f64)> {
        align_patch(
            &view(image),
            reference,
            &Matrix2::identity(),
            start,
            2.0,
            &SubpixelConfig::default(),
        )
    }

    #[test]
    fn recovers_a_known_subpixel_shift() {
        let first = raster(|u, v| (u, v));
        let (dx, dy) = (0.37, -0.61);
        // The second image shows the field shifted by (dx, dy): a field point at p appears at p + d.
        let second = raster(|u, v| (u - dx, v - dy));
        let reference = extract_patch(&view(&first), [44.0, 38.0]).unwrap();
        let start = Vector2::new(44.0, 38.0); // the integer keypoint, 0.71 px off
        let (uv, score) = align_unwarped(&second, &reference, start).unwrap();
        let err = (uv - Vector2::new(44.0 + dx, 38.0 + dy)).norm();
        assert!(err < 0.05, "aligned {uv:?}, error {err} px");
        assert!(score > 0.99, "zncc {score}");
    }

    #[test]
    fn follows_a_rotated_and_scaled_view_with_the_predicted_warp() {
        let first = raster(|u, v| (u, v));
        // Second view: similarity about (44, 38), 12 degrees and 1.15x, plus a shift.
        let (angle, scale) = (12f64.to_radians(), 1.15);
        let (c, s) = (angle.cos(), angle.sin());
        let a = Matrix2::new(c, -s, s, c) * scale; // field offset -> image offset
        let a_inv = a.try_inverse().unwrap();
        let shift = Vector2::new(0.8, -0.45);
        let centre = Vector2::new(44.0, 38.0);
        let second = raster(|u, v| {
            let f = centre + a_inv * (Vector2::new(u, v) - centre - shift);
            (f.x, f.y)
        });
        let reference = extract_patch(&view(&first), [44.0, 38.0]).unwrap();
        let cfg = SubpixelConfig::default();
        let truth = centre + shift;
        let start = Vector2::new(truth.x.round(), truth.y.round());
        let (uv, _) = align_patch(&view(&second), &reference, &a, start, 2.0, &cfg).unwrap();
        assert!(
            (uv - truth).norm() < 0.08,
            "aligned {uv:?}, truth {truth:?}"
        );
        // Without the warp the same alignment is worse.
        let plain = align_unwarped(&second, &reference, start)
            .map_or(f64::INFINITY, |(p, _)| (p - truth).norm());
        assert!(plain > (uv - truth).norm(), "identity warp {plain} px");
    }

    #[test]
    fn refuses_flat_edge_border_and_far_alignments() {
        let cfg = SubpixelConfig::default();
        let id = Matrix2::identity();
        // True when the alignment of `patch` in `image` from `start` is refused.
        let refused =
            |image: &[u8], patch: &[f32], warp: &Matrix2<f64>, start: [f64; 2], max_shift: f64| {
                align_patch(
                    &view(image),
                    patch,
                    warp,
                    Vector2::new(start[0], start[1]),
                    max_shift,
                    &cfg,
                )
                .is_none()
            };
        let flat = vec![120u8; W * H];
        let patch = extract_patch(&view(&flat), [40.0, 40.0]).unwrap();
        assert!(refused(&flat, &patch, &id, [40.0, 40.0], 2.0));
        // A vertical edge fixes u but not v: no 2D position, also under ±2 grey levels of
        // noise (which gives the normal matrix a small second eigenvalue).
        let edge: Vec<u8> = (0..W * H)
            .map(|i| {
                let noise = ((i * 7919) % 5) as u8; // 0..=4, deterministic
                if (i % W) < 40 {
                    58 + noise
                } else {
                    178 + noise
                }
            })
            .collect();
        let patch = extract_patch(&view(&edge), [40.0, 30.0]).unwrap();
        assert!(refused(&edge, &patch, &id, [40.3, 30.0], 2.0));
        // Patches that leave the image.
        let img = raster(|u, v| (u, v));
        assert!(extract_patch(&view(&img), [1.0, 40.0]).is_none());
        assert!(extract_patch(&view(&img), [40.0, (H - 2) as f64]).is_none());
        let patch = extract_patch(&view(&img), [44.0, 38.0]).unwrap();
        assert!(refused(&img, &patch, &id, [1.0, 1.0], 2.0));
        // The true position lies 3 px away but only 1 px of travel is allowed.
        let shifted = raster(|u, v| (u - 3.0, v));
        assert!(refused(&shifted, &patch, &id, [44.0, 38.0], 1.0));
        // Huge, infinite or NaN warps and starts are refused, not an overflow or a panic.
        for bad in [1e19, -1e19, f64::INFINITY, f64::NAN] {
            let warp = Matrix2::new(bad, 0.0, 0.0, 1.0);
            assert!(refused(&img, &patch, &warp, [44.0, 38.0], 2.0));
            assert!(refused(&img, &patch, &id, [bad, 38.0], 2.0));
        }
        assert!(GrayView::new(&img, W, H - 1).is_none());
        assert!(GrayView::new(&[], 0, 0).is_some_and(|v| v.sample(0.0, 0.0).is_none()));
        // A wrong-length reference is refused.
        assert!(refused(&img, &patch[..10], &id, [44.0, 38.0], 2.0));
    }

    #[test]
    fn zncc_ignores_gain_and_offset() {
        let a: Vec<f32> = (0..PATCH_LEN).map(|i| ((i * 37) % 101) as f32).collect();
        let b = a.iter().map(|&v| 2.5 * v as f64 + 17.0);
        assert!((zncc(b, &a) - 1.0).abs() < 1e-12);
        let neg = a.iter().map(|&v| -(v as f64));
        assert!((zncc(neg, &a) + 1.0).abs() < 1e-12);
    }

    fn errors_of(warp: &Matrix2<f64>, expected: &Matrix2<f64>) -> f64 {
        (warp - expected).abs().max()
    }

    #[test]
    fn predicted_warp_matches_analytic_motions() {
        use crate::geometry::so3;
        use nalgebra::Vector3;
        let camera = PinholeCamera::new(500.0, 500.0, 320.0, 240.0, 640, 480).unwrap();
        let reference = Pose::identity();
        // Roll about the optical axis through the principal point: the patch turns by the
        // same angle (the camera turns by +θ, the image by −θ).
        let theta = 8f64.to_radians();
        let rolled = Pose::from_parts(
            nalgebra::Translation3::identity(),
            nalgebra::UnitQuaternion::from_matrix(
                so3::exp(&Vector3::new(0.0, 0.0, theta)).matrix(),
            ),
        )
        .inverse();
        let (centre, warp) =
            predicted_warp(&camera, &reference, [320.0, 240.0], 2.0, &rolled).unwrap();
        assert!((centre - Vector2::new(320.0, 240.0)).norm() < 1e-9);
        let (c, s) = (theta.cos(), theta.sin());
        let rotation = Matrix2::new(c, s, -s, c);
        assert!(errors_of(&warp, &rotation) < 1e-6, "{warp}");
        // Moving 0.5 m towards a plane 2 m away magnifies it by 2 / 1.5 about the centre.
        let closer = Pose::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, -0.5),
            Default::default(),
        );
        let (centre, warp) =
            predicted_warp(&camera, &reference, [320.0, 240.0], 2.0, &closer).unwrap();
        assert!((centre - Vector2::new(320.0, 240.0)).norm() < 1e-9);
        assert!(
            errors_of(&warp, &(Matrix2::identity() * (2.0 / 1.5))) < 1e-9,
            "{warp}"
        );
        // A point that ends behind the camera has no warp.
        let behind = Pose::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, -3.0),
            Default::default(),
        );
        assert!(predicted_warp(&camera, &reference, [320.0, 240.0], 2.0, &behind).is_none());
    }
}
