//! The Gaussian map as one keyframe sees it, and the two things computed from that view:
//!
//! - [`project_views`]: projected means and SPEC's visibility (in front, inside the image,
//!   summed blending weight > 0.5), the MP engine's [`crate::mp::GaussianViews`];
//! - [`depth_agreement`]: where the keyframe's sensor depth puts each mean (seen through,
//!   agreeing, occluded): the MP loop takes an occluded Gaussian out of the update (SPEC's
//!   render-based visibility cannot know of a person the map does not hold yet), mapping
//!   carves what the depth sees through; [`occlusion_agreement`] also reads a depth hole's
//!   neighbourhood for the occlusion;
//! - [`feature_links`]: SPEC's Feature-MP rule (the Gaussian → feature direction) evaluated at
//!   the keyframe's keypoints only: the visible Gaussians whose projected mean lies within r_s
//!   of the keypoint, with association weight exp(−d²/2σ_s²); where none is, the Gaussians
//!   blended at the keypoint with their blending weights, so that the weighted mean of M is
//!   1 − w(u) (over the `top_k` largest contributors the rasteriser records).

use crate::error::{CoreError, CoreResult};
use crate::geometry::camera::PinholeCamera;
use crate::geometry::se3::Pose;
use crate::mp::MpConfig;
use crate::raster::PixelContributors;

use super::points::GaussianLink;

/// Projected means and visibility of every Gaussian in one view.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ProjectedViews {
    pub uv: Vec<[f32; 2]>,
    pub visible: Vec<bool>,
    /// Camera-frame z of each mean (m), behind the camera included.
    pub depth: Vec<f32>,
}

/// Visibility threshold on a Gaussian's summed blending weight (SPEC, Conventions).
pub const VISIBLE_WEIGHT: f32 = 0.5;

/// Projects `means` (world) at `camera_from_world`; `gaussian_weight` is the render's summed
/// blending weight per Gaussian (`None`: every Gaussian in front and inside counts as visible).
pub fn project_views(
    camera: &PinholeCamera,
    camera_from_world: &Pose,
    means: &[[f32; 3]],
    gaussian_weight: Option<&[f32]>,
    near: f64,
) -> ProjectedViews {
    let r = camera_from_world.rotation.to_rotation_matrix();
    let r = r.matrix();
    let t = camera_from_world.translation.vector;
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    let mut out = ProjectedViews {
        uv: Vec::with_capacity(means.len()),
        visible: Vec::with_capacity(means.len()),
        depth: Vec::with_capacity(means.len()),
    };
    for (i, m) in means.iter().enumerate() {
        let p = nalgebra::Vector3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
        let pc = r * p + t;
        let (u, v) = if pc.z > near {
            (
                camera.fx * pc.x / pc.z + camera.cx,
                camera.fy * pc.y / pc.z + camera.cy,
            )
        } else {
            (f64::NAN, f64::NAN)
        };
        let inside = u > -0.5 && v > -0.5 && u < w - 0.5 && v < h - 0.5;
        let weighted =
            gaussian_weight.is_none_or(|gw| gw.get(i).is_some_and(|&x| x > VISIBLE_WEIGHT));
        out.uv.push(if inside {
            [u as f32, v as f32]
        } else {
            [-1.0, -1.0]
        });
        out.visible.push(inside && weighted);
        out.depth.push(pc.z as f32);
    }
    out
}

/// Where a keyframe's sensor depth puts a Gaussian's mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthAgreement {
    /// The depth at the mean's pixel lies more than the margin behind it: free space.
    SeenThrough,
    /// Within the margin of it.
    Agrees,
    /// In front of it by more than the margin: something the map does not hold hides it.
    Occluded,
    /// Outside the image, behind the camera or without depth.
    Unknown,
}

/// [`DepthAgreement`] of every mean against `depth` (H×W metres, 0 = missing) seen from
/// `camera_from_world`, at the pixel nearest the projected mean.
pub fn depth_agreement(
    means: &[[f32; 3]],
    camera: &PinholeCamera,
    camera_from_world: &Pose,
    depth: &[f32],
    margin_m: f64,
) -> CoreResult<Vec<DepthAgreement>> {
    occlusion_agreement(means, camera, camera_from_world, depth, margin_m, 0)
}

/// [`depth_agreement`], except that a mean whose pixel has no depth is
/// [`DepthAgreement::Occluded`] when the smallest valid depth within `hole_radius_px` (a
/// square window) lies more than the margin in front of it. Sensors lose depth along
/// silhouettes (mixed pixels) and on dark or shiny surfaces, so a person walking in front of
/// the map leaves holes at their outline where the centre pixel alone cannot tell that the
/// background is hidden; that background would take the person's observation there. (A
/// projector shadow, visible background beside a nearer edge, is also called occluded: it
/// only loses an observation.) Such a pixel is never `SeenThrough` or `Agrees` from its
/// neighbours (carving keeps the centre-pixel rule).
pub fn occlusion_agreement(
    means: &[[f32; 3]],
    camera: &PinholeCamera,
    camera_from_world: &Pose,
    depth: &[f32],
    margin_m: f64,
    hole_radius_px: usize,
) -> CoreResult<Vec<DepthAgreement>> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    if depth.len() != w * h {
        return Err(CoreError::Shape {
            what: "depth agreement: keyframe depth".into(),
            expected: format!("{} depth pixels", w * h),
            got: depth.len().to_string(),
        });
    }
    let valid = |d: f32| d.is_finite() && d > 0.0;
    let closest_depth_around = |u: usize, v: usize| {
        let r = hole_radius_px;
        let mut closest: Option<f32> = None;
        for y in v.saturating_sub(r)..=v.saturating_add(r).min(h - 1) {
            let row = y * w;
            for &d in &depth[row + u.saturating_sub(r)..=row + u.saturating_add(r).min(w - 1)] {
                if valid(d) && closest.is_none_or(|n| d < n) {
                    closest = Some(d);
                }
            }
        }
        closest
    };
    Ok(means
        .iter()
        .map(|m| {
            let pc = camera_from_world
                * nalgebra::Point3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
            let Some(uv) = camera.project(&pc.coords) else {
                return DepthAgreement::Unknown;
            };
            let (u, v) = (uv.x.round(), uv.y.round());
            if !(u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64) {
                return DepthAgreement::Unknown;
            }
            let (u, v) = (u as usize, v as usize);
            let d = depth[v * w + u];
            if !valid(d) {
                return match (hole_radius_px > 0)
                    .then(|| closest_depth_around(u, v))
                    .flatten()
                {
                    Some(n) if f64::from(n) < pc.z - margin_m => DepthAgreement::Occluded,
                    _ => DepthAgreement::Unknown,
                };
            }
            let d = f64::from(d);
            if d > pc.z + margin_m {
                DepthAgreement::SeenThrough
            } else if d >= pc.z - margin_m {
                DepthAgreement::Agrees
            } else {
                DepthAgreement::Occluded
            }
        })
        .collect())
}

/// Uniform grid over the visible projected means.
struct MeanGrid {
    cell: f32,
    nx: usize,
    ny: usize,
    starts: Vec<u32>,
    ids: Vec<u32>,
}

impl MeanGrid {
    fn new(views: &ProjectedViews, width: usize, height: usize, cell: f32) -> Self {
        let nx = ((width as f32 / cell).ceil() as usize).max(1);
        let ny = ((height as f32 / cell).ceil() as usize).max(1);
        let cell_of = |uv: [f32; 2]| {
            let x = ((uv[0] + 0.5) / cell).max(0.0) as usize;
            let y = ((uv[1] + 0.5) / cell).max(0.0) as usize;
            x.min(nx - 1) + y.min(ny - 1) * nx
        };
        let mut counts = vec![0u32; nx * ny + 1];
        for (uv, vis) in views.uv.iter().zip(&views.visible) {
            if *vis {
                counts[cell_of(*uv) + 1] += 1;
            }
        }
        for c in 1..counts.len() {
            counts[c] += counts[c - 1];
        }
        let mut fill = counts.clone();
        let mut ids = vec![0u32; counts[nx * ny] as usize];
        for (i, (uv, vis)) in views.uv.iter().zip(&views.visible).enumerate() {
            if *vis {
                let c = cell_of(*uv);
                ids[fill[c] as usize] = i as u32;
                fill[c] += 1;
            }
        }
        Self {
            cell,
            nx,
            ny,
            starts: counts,
            ids,
        }
    }

    /// Visible Gaussians whose mean lies within `radius` of `uv`.
    fn within(&self, views: &ProjectedViews, uv: [f32; 2], radius: f32, out: &mut Vec<(u32, f32)>) {
        let r2 = radius * radius;
        let x0 = ((uv[0] + 0.5 - radius) / self.cell).floor().max(0.0) as usize;
        let y0 = ((uv[1] + 0.5 - radius) / self.cell).floor().max(0.0) as usize;
        let x1 = (((uv[0] + 0.5 + radius) / self.cell).floor().max(0.0) as usize).min(self.nx - 1);
        let y1 = (((uv[1] + 0.5 + radius) / self.cell).floor().max(0.0) as usize).min(self.ny - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let c = y * self.nx + x;
                for &g in &self.ids[self.starts[c] as usize..self.starts[c + 1] as usize] {
                    let p = views.uv[g as usize];
                    let d2 = (p[0] - uv[0]).powi(2) + (p[1] - uv[1]).powi(2);
                    if d2 <= r2 {
                        out.push((g, d2));
                    }
                }
            }
        }
    }
}

/// Links of each keypoint (`(uv, pyramid level)`) to the Gaussians of `views`; `contributors`
/// are the render's records at the keypoints' nearest pixels (same order; may be empty when the
/// map was empty at render time).
pub fn feature_links(
    cfg: &MpConfig,
    views: &ProjectedViews,
    width: usize,
    height: usize,
    keypoints: &[([f32; 2], u8)],
    contributors: &[PixelContributors],
) -> Vec<Vec<GaussianLink>> {
    let radii = cfg.level_radii();
    let max_r = radii.iter().map(|r| r.0).fold(1.0f32, f32::max);
    let grid = MeanGrid::new(views, width, height, max_r.max(4.0));
    let mut near = Vec::new();
    keypoints
        .iter()
        .enumerate()
        .map(|(i, &(uv, level))| {
            let (r, sigma) = radii
                .get(usize::from(level))
                .copied()
                .unwrap_or((max_r, max_r / 2.0));
            near.clear();
            grid.within(views, uv, r, &mut near);
            if !near.is_empty() {
                near.iter()
                    .map(|&(g, d2)| GaussianLink {
                        gaussian: g,
                        weight: crate::mp::equations::association_weight(d2, sigma),
                    })
                    .collect()
            } else {
                contributors.get(i).map_or_else(Vec::new, |c| {
                    c.ids
                        .iter()
                        .zip(&c.weights)
                        .filter(|(_, w)| **w > 0.0)
                        .map(|(&g, &w)| GaussianLink {
                            gaussian: g,
                            weight: w,
                        })
                        .collect()
                })
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> PinholeCamera {
        PinholeCamera::new(100.0, 100.0, 31.5, 23.5, 64, 48).unwrap()
    }

    #[test]
    fn visibility_needs_front_inside_and_weight() {
        let means = [
            [0.0, 0.0, 2.0],
            [0.0, 0.0, -2.0],
            [5.0, 0.0, 1.0],
            [0.1, 0.0, 2.0],
        ];
        let weight = [0.6, 1.0, 1.0, 0.4];
        let v = project_views(&camera(), &Pose::identity(), &means, Some(&weight), 0.01);
        assert_eq!(v.visible, [true, false, false, false]);
        assert_eq!(v.uv[0], [31.5, 23.5]);
        assert_eq!(v.uv[3], [36.5, 23.5]);
        let all = project_views(&camera(), &Pose::identity(), &means, None, 0.01);
        assert_eq!(all.visible, [true, false, false, true]);
    }

    #[test]
    fn a_depth_hole_is_occluded_by_the_closest_depth_around_it() {
        // The wall at 3 m; a person at 1 m covers columns 0..=33; the sensor lost the depth
        // along the person's outline (columns 34..=36) and on a patch of wall (column 50).
        let (w, h) = (64usize, 48usize);
        let mut depth = vec![3.0f32; w * h];
        for v in 0..h {
            for u in 0..w {
                if u <= 33 {
                    depth[v * w + u] = 1.0;
                }
                if (34..=36).contains(&u) || u == 50 {
                    depth[v * w + u] = 0.0;
                }
            }
        }
        let cam = camera();
        // Means on the wall (z = 3) at columns 34, 36, 50 and 60.
        let at = |u: f64, z: f64| [((u - 31.5) * z / 100.0) as f32, 0.0, z as f32];
        let means = [at(34.0, 3.0), at(36.0, 3.0), at(50.0, 3.0), at(60.0, 3.0)];
        use DepthAgreement::*;
        let pixel_only = depth_agreement(&means, &cam, &Pose::identity(), &depth, 0.1).unwrap();
        assert_eq!(pixel_only, [Unknown, Unknown, Unknown, Agrees]);
        let agreement = |radius| {
            occlusion_agreement(&means, &cam, &Pose::identity(), &depth, 0.1, radius).unwrap()
        };
        // Column 34 has the person's 1 m at column 33 beside it; column 36 reaches it at 3 px.
        assert_eq!(agreement(0), pixel_only);
        assert_eq!(agreement(1), [Occluded, Unknown, Unknown, Agrees]);
        assert_eq!(agreement(2), [Occluded, Unknown, Unknown, Agrees]);
        assert_eq!(agreement(3), [Occluded, Occluded, Unknown, Agrees]);
        // A mean at or in front of everything around its hole stays unknown, never seen
        // through: the person's own outline, and something 0.5 m in front of the person.
        let outline = [at(35.0, 1.0), at(35.0, 0.5)];
        let r = occlusion_agreement(&outline, &cam, &Pose::identity(), &depth, 0.1, 3).unwrap();
        assert_eq!(r, [Unknown, Unknown]);
        assert!(occlusion_agreement(&means, &cam, &Pose::identity(), &depth[1..], 0.1, 1).is_err());
    }

    #[test]
    fn links_are_association_weights_else_blend_weights() {
        let cfg = MpConfig::default();
        let views = ProjectedViews {
            uv: vec![[10.0, 10.0], [12.0, 10.0], [40.0, 30.0], [10.5, 10.0]],
            visible: vec![true, true, true, false],
            depth: vec![1.0; 4],
        };
        let contributors = vec![
            PixelContributors {
                pixel: [10, 10],
                ids: vec![9],
                weights: vec![0.5],
            },
            PixelContributors {
                pixel: [50, 5],
                ids: vec![2, 1],
                weights: vec![0.6, 0.2],
            },
        ];
        let links = feature_links(
            &cfg,
            &views,
            64,
            48,
            &[([10.0, 10.0], 0), ([50.0, 5.0], 0)],
            &contributors,
        );
        // Keypoint 0: r_0 = 3 px, σ = 1.5: Gaussian 0 at d = 0, Gaussian 1 at d = 2; 3 is hidden.
        let mut first: Vec<_> = links[0].iter().map(|l| (l.gaussian, l.weight)).collect();
        first.sort_by_key(|l| l.0);
        assert_eq!(first.len(), 2);
        assert_eq!(first[0], (0, 1.0));
        assert!((first[1].1 - (-4.0f32 / (2.0 * 2.25)).exp()).abs() < 1e-6);
        // Keypoint 1 has none within r_0: the blend weights at its pixel.
        assert_eq!(
            links[1],
            vec![
                GaussianLink {
                    gaussian: 2,
                    weight: 0.6
                },
                GaussianLink {
                    gaussian: 1,
                    weight: 0.2
                },
            ]
        );
    }
}
