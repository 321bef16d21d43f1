//! Gaussians seeded from a keyframe's RGB-D where the map does not explain it (the map model's
//! stand-in for the mapping back-end's insertion): on a `stride` grid, pixels with sensor depth
//! whose rendered alpha is below `min_alpha`, or whose sensor depth lies in front of the
//! rendered expected depth by more than max(`max_depth_gap_m`, `depth_error_median_factor` ×
//! the median depth error of the explained grid pixels) (something new in front of the map,
//! e.g. a person walking in; SplaTAM's rule is 50 × the median). Under [`Coverage::Static`]
//! the alpha that explains a pixel in full is the static part A · w(u) = Σ wᵢ(1 − Mᵢ): a pixel
//! that dynamic Gaussians cover is explained only while its sensor depth matches theirs and
//! the caller says a dynamic object may be there (inside an instance mask), so the background
//! they hid is seeded once it shows, background mislabelled dynamic outside the masks is
//! seeded again as static, and a person still there is not seeded again. Pixels `exclude`
//! names (the hard-mask comparator's instance masks) are never seeded. Each new Gaussian:
//! mean = the back-projected pixel, isotropic σ = scale_factor · stride · z / f, colour from RGB as the SH DC term (INRIA convention),
//! opacity `opacity`, and an initial M given by the caller (the keyframe's observation).
//! [`instance_median_depths`] gives the caller each mask's median sensor depth, against which
//! it tells a mask pixel on the person from the background behind it.

use nalgebra::Point3;

use super::config::SeedingConfig;
use super::gaussians::GaussianOrigin;
use crate::error::{CoreError, CoreResult};
use crate::geometry::camera::PinholeCamera;
use crate::geometry::se3::Pose;
use crate::mp::InstancePrior;
use crate::raster::{sh::SH_C0, Gaussians, RenderOutput};

/// Which part of the rendered map explains a pixel in full.
pub enum Coverage<'a> {
    /// Every Gaussian's alpha A.
    All,
    /// The static part A · w(u). Dynamic Gaussians explain a pixel only while its sensor depth
    /// matches theirs, and only where `dynamic_may_cover([u, v])` holds (e.g. inside an
    /// instance mask, where the person they are is still seen).
    Static {
        dynamic_may_cover: &'a dyn Fn([f32; 2]) -> bool,
    },
}

impl Coverage<'_> {
    /// The alpha that explains pixel `i` of `r` in full: A, or its static part A · w(u).
    fn explaining_alpha(&self, r: &RenderOutput, i: usize) -> f32 {
        match self {
            Coverage::All => r.alpha[i],
            Coverage::Static { .. } => r.alpha[i] * r.static_weight.get(i).copied().unwrap_or(1.0),
        }
    }
}

/// New Gaussians for keyframe `keyframe` and where each came from. `render` is the map
/// rendered at the keyframe pose (`None` when the map is empty: every pixel is unexplained).
#[allow(clippy::too_many_arguments)]
pub fn seed_from_depth(
    cfg: &SeedingConfig,
    camera: &PinholeCamera,
    camera_from_world: &Pose,
    keyframe: u32,
    rgb: &[u8],
    depth: &[f32],
    render: Option<&RenderOutput>,
    initial_motion_prob: impl Fn([f32; 2], bool) -> f32,
    exclude: impl Fn([f32; 2]) -> bool,
    coverage_rule: Coverage<'_>,
) -> CoreResult<(Gaussians, Vec<GaussianOrigin>)> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let sizes = [
        ("rgb", rgb.len(), 3 * w * h),
        ("depth", depth.len(), w * h),
        (
            "rendered alpha",
            render.map_or(w * h, |r| r.alpha.len()),
            w * h,
        ),
        (
            "rendered depth",
            render.map_or(w * h, |r| r.depth.len()),
            w * h,
        ),
    ];
    for (what, got, expected) in sizes {
        if got != expected {
            return Err(CoreError::Shape {
                what: format!("seeding {what}"),
                expected: format!("{expected} values ({w}x{h})"),
                got: got.to_string(),
            });
        }
    }
    if cfg.stride == 0 {
        return Err(CoreError::InvalidParameter {
            what: "seeding.stride".into(),
            reason: "must be at least 1".into(),
        });
    }
    let world_from_camera = camera_from_world.inverse();
    let focal = 0.5 * (camera.fx + camera.fy);
    let opacity_logit = (cfg.opacity / (1.0 - cfg.opacity)).ln();
    let mut g = Gaussians::default();
    let mut origin = Vec::new();
    let offset = cfg.stride / 2;
    let in_range = |z: f32| z >= cfg.depth_min_m && z <= cfg.depth_max_m;
    let gap = match render {
        Some(r) => {
            let mut errors: Vec<f32> = Vec::new();
            for v in (offset..h).step_by(cfg.stride) {
                for u in (offset..w).step_by(cfg.stride) {
                    let i = v * w + u;
                    let covered = coverage_rule.explaining_alpha(r, i);
                    if in_range(depth[i]) && covered >= cfg.min_alpha {
                        errors.push((depth[i] - r.depth[i] / r.alpha[i]).abs());
                    }
                }
            }
            let median = upper_median(&mut errors).unwrap_or(0.0);
            cfg.max_depth_gap_m
                .max(cfg.depth_error_median_factor * median)
        }
        None => cfg.max_depth_gap_m,
    };
    for v in (offset..h).step_by(cfg.stride) {
        for u in (offset..w).step_by(cfg.stride) {
            let i = v * w + u;
            let z = depth[i];
            if !in_range(z) || exclude([u as f32, v as f32]) {
                continue;
            }
            let mut in_front = false;
            if let Some(r) = render {
                // Only the static part of the map explains a pixel in full: alpha
                // Σ wᵢ(1 − Mᵢ) = A · w(u). Where dynamic Gaussians carry the coverage, the
                // pixel is explained while the sensor still sees them (depth within the gap:
                // the person is still there, and seeding them again would only pile up
                // copies) and unexplained once it sees past them (the person left and the
                // background shows) or something new in front.
                // The expected depth stays depth / A: dividing by A · w(u) would place a
                // mapped wall behind itself and re-seed it on every keyframe.
                let alpha = r.alpha[i];
                let coverage = coverage_rule.explaining_alpha(r, i);
                let expected_depth = r.depth[i] / alpha.max(f32::MIN_POSITIVE);
                let explained = if coverage >= cfg.min_alpha {
                    z + gap >= expected_depth
                } else {
                    let dynamic_may_cover = match &coverage_rule {
                        Coverage::All => true,
                        Coverage::Static { dynamic_may_cover } => {
                            dynamic_may_cover([u as f32, v as f32])
                        }
                    };
                    alpha >= cfg.min_alpha && (z - expected_depth).abs() <= gap && dynamic_may_cover
                };
                if explained {
                    continue;
                }
                // Something now stands in space the map saw through: a free-space violation.
                in_front = alpha >= cfg.min_alpha && z + gap < expected_depth;
            }
            let pc = camera.unproject(u as f64, v as f64, f64::from(z));
            let pw = world_from_camera * Point3::from(pc);
            g.means.push([pw.x as f32, pw.y as f32, pw.z as f32]);
            let sigma = f64::from(cfg.scale_factor) * cfg.stride as f64 * f64::from(z) / focal;
            g.log_scales.push([sigma.ln() as f32; 3]);
            g.quats.push([1.0, 0.0, 0.0, 0.0]);
            g.opacity_logits.push(opacity_logit);
            let c = |k: usize| (f32::from(rgb[3 * i + k]) / 255.0 - 0.5) / SH_C0 as f32;
            g.sh.push([c(0), c(1), c(2)]);
            g.motion_prob
                .push(initial_motion_prob([u as f32, v as f32], in_front).clamp(0.0, 1.0));
            origin.push(GaussianOrigin {
                keyframe,
                pixel: [u as u32, v as u32],
            });
        }
    }
    Ok((g, origin))
}

/// Per instance of `prior` (in [`InstancePrior::instances`] order), the median of the
/// sensor depths > 0 its mask covers in `depth` (row-major, the prior's size); `None` for an
/// instance with no valid depth. Errors when the sizes differ.
pub fn instance_median_depths(
    prior: &InstancePrior,
    depth: &[f32],
) -> CoreResult<Vec<Option<f32>>> {
    let (w, h) = (prior.width(), prior.height());
    if depth.len() != w * h {
        return Err(CoreError::Shape {
            what: "depth for the instance medians".into(),
            expected: format!("{h}x{w}"),
            got: format!("{} values", depth.len()),
        });
    }
    let mut per_instance: Vec<Vec<f32>> = vec![Vec::new(); prior.instances().len()];
    for (i, &z) in depth.iter().enumerate() {
        if z > 0.0 {
            if let Some(k) = prior.instance_at([(i % w) as f32, (i / w) as f32]) {
                per_instance[k].push(z);
            }
        }
    }
    Ok(per_instance.iter_mut().map(|zs| upper_median(zs)).collect())
}

/// The value at index n / 2 of the sorted values (the median for an odd count, the upper of
/// the two middle ones for an even count), in linear time; `None` when empty.
fn upper_median(values: &mut [f32]) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    Some(*values.select_nth_unstable_by(mid, f32::total_cmp).1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instance_medians_take_each_mask_s_valid_depths() {
        use crate::mp::{InstanceInfo, InstancePrior};
        // 4×2: instance 1 covers x < 2 (depths 1, 2, 0 (missing), 5), instance 2 the pixel
        // (3, 1) with no depth; the rest is background.
        let ids = [1u16, 1, 0, 0, 1, 1, 0, 2];
        let info = InstanceInfo {
            class_id: 0,
            confidence: 0.9,
        };
        let prior = InstancePrior::new(4, 2, &ids, &[(1, info), (2, info)]).unwrap();
        let depth = [1.0f32, 2.0, 9.0, 9.0, 0.0, 5.0, 9.0, 0.0];
        let medians = instance_median_depths(&prior, &depth).unwrap();
        // Valid depths of instance 1: {1, 2, 5}, median 2.
        assert_eq!(medians, vec![Some(2.0), None]);
        assert!(instance_median_depths(&prior, &depth[..7]).is_err());
    }

    #[test]
    fn seeds_unexplained_pixels_with_back_projected_means() {
        let k = PinholeCamera::new(100.0, 100.0, 7.5, 7.5, 16, 16).unwrap();
        let cfg = SeedingConfig {
            stride: 4,
            ..SeedingConfig::default()
        };
        let rgb = vec![255u8; 16 * 16 * 3];
        let mut depth = vec![2.0f32; 256];
        depth[2 * 16 + 2] = 0.0; // missing: not seeded
        let (g, origin) = seed_from_depth(
            &cfg,
            &k,
            &Pose::identity(),
            3,
            &rgb,
            &depth,
            None,
            |_, _| 0.25,
            |_| false,
            Coverage::All,
        )
        .unwrap();
        assert_eq!(g.len(), 15);
        assert_eq!(
            origin[0],
            GaussianOrigin {
                keyframe: 3,
                pixel: [6, 2]
            }
        );
        let m = g.means[0];
        assert!((m[0] - (6.0 - 7.5) / 100.0 * 2.0).abs() < 1e-6 && (m[2] - 2.0).abs() < 1e-6);
        assert!((g.log_scales[0][0] - (0.5f32 * 4.0 * 2.0 / 100.0).ln()).abs() < 1e-6);
        assert!((0.5 + SH_C0 as f32 * g.sh[0][1] - 1.0).abs() < 1e-6);
        assert!(g.motion_prob.iter().all(|&m| m == 0.25));
        // A render that explains everything but one pixel, which has something 0.5 m in front.
        let mut r = RenderOutput {
            width: 16,
            height: 16,
            alpha: vec![1.0; 256],
            depth: vec![2.0; 256],
            ..RenderOutput::default()
        };
        r.depth[10 * 16 + 10] = 2.5;
        // ... and one the map does not cover (alpha 0): seeded, but not "in front".
        r.alpha[6 * 16 + 2] = 0.0;
        r.depth[6 * 16 + 2] = 0.0;
        let (g, origin) = seed_from_depth(
            &cfg,
            &k,
            &Pose::identity(),
            3,
            &rgb,
            &depth,
            Some(&r),
            |_, in_front| if in_front { 0.9 } else { 0.1 },
            |_| false,
            Coverage::All,
        )
        .unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(origin[0].pixel, [2, 6]);
        assert_eq!(origin[1].pixel, [10, 10]);
        // The free-space violation is told apart from the uncovered pixel.
        assert_eq!(g.motion_prob, vec![0.1, 0.9]);
        let short = seed_from_depth(
            &cfg,
            &k,
            &Pose::identity(),
            3,
            &rgb[..10],
            &depth,
            None,
            |_, _| 0.0,
            |_| false,
            Coverage::All,
        );
        assert!(short.unwrap_err().to_string().contains("rgb"));
        // Excluded pixels (an instance mask under the hard-mask comparator) are not seeded.
        let (g, _) = seed_from_depth(
            &cfg,
            &k,
            &Pose::identity(),
            3,
            &rgb,
            &depth,
            None,
            |_, _| 0.0,
            |uv| uv[0] < 8.0,
            Coverage::All,
        )
        .unwrap();
        assert_eq!(g.len(), 8);
        // The median rule: with every pixel off by 0.3 m but one (1 m in front), a gap of
        // 10 × median (3 m) explains all of them; without the factor the 0.1 m gap explains none.
        let mut r = RenderOutput {
            width: 16,
            height: 16,
            alpha: vec![1.0; 256],
            depth: vec![2.3; 256],
            ..RenderOutput::default()
        };
        r.depth[10 * 16 + 10] = 3.0;
        let seeded = |factor: f32| {
            let cfg = SeedingConfig {
                depth_error_median_factor: factor,
                ..cfg.clone()
            };
            seed_from_depth(
                &cfg,
                &k,
                &Pose::identity(),
                3,
                &rgb,
                &depth,
                Some(&r),
                |_, _| 0.0,
                |_| false,
                Coverage::All,
            )
            .unwrap()
            .0
            .len()
        };
        assert_eq!(seeded(10.0), 0);
        // Dynamic Gaussians alone (w(u) = 0.2: A · w = 0.2 < 0.5) explain a pixel under
        // `static_alpha` only while the sensor still sees them: rendered 0.5 m in front of
        // the sensor's 2 m (the person left, the wall shows), every pixel is seeded; at the
        // sensor's depth (the person is still there), none is.
        let dynamic = |rendered: f32| RenderOutput {
            static_weight: vec![0.2; 256],
            depth: vec![rendered; 256],
            ..r.clone()
        };
        let tight = SeedingConfig {
            depth_error_median_factor: 0.0,
            max_depth_gap_m: 0.1,
            ..cfg.clone()
        };
        let anywhere = |_: [f32; 2]| true;
        let with = |static_alpha: bool, rendered: f32| {
            let rule = if static_alpha {
                Coverage::Static {
                    dynamic_may_cover: &anywhere,
                }
            } else {
                Coverage::All
            };
            seed_from_depth(
                &tight,
                &k,
                &Pose::identity(),
                3,
                &rgb,
                &depth,
                Some(&dynamic(rendered)),
                |_, _| 0.0,
                |_| false,
                rule,
            )
            .unwrap()
            .0
            .len()
        };
        assert_eq!((with(true, 1.5), with(false, 1.5)), (15, 0));
        assert_eq!((with(true, 2.0), with(false, 2.0)), (0, 0));
        // Where dynamic coverage may not explain a pixel (here u >= 8, "outside every mask"),
        // only the static part does: at the sensor's depth the 8 grid pixels right of u = 8
        // are seeded, the 7 left of it (one has no depth) are not.
        let left = |uv: [f32; 2]| uv[0] < 8.0;
        let (_, right_only) = seed_from_depth(
            &tight,
            &k,
            &Pose::identity(),
            3,
            &rgb,
            &depth,
            Some(&dynamic(2.0)),
            |_, _| 0.0,
            |_| false,
            Coverage::Static {
                dynamic_may_cover: &left,
            },
        )
        .unwrap();
        assert_eq!(right_only.len(), 8);
        assert!(right_only.iter().all(|o| o.pixel[0] >= 10));
        // A mostly static map (w(u) = 0.95) whose depth matches the sensor explains the frame
        // under `static_alpha` too: nothing is seeded again.
        let mostly_static = RenderOutput {
            static_weight: vec![0.95; 256],
            depth: vec![2.0; 256],
            ..r.clone()
        };
        let again = seed_from_depth(
            &tight,
            &k,
            &Pose::identity(),
            3,
            &rgb,
            &depth,
            Some(&mostly_static),
            |_, _| 0.0,
            |_| false,
            Coverage::Static {
                dynamic_may_cover: &anywhere,
            },
        )
        .unwrap()
        .0
        .len();
        assert_eq!(again, 0);
        assert_eq!(seeded(0.0), 15);
        assert_eq!(seeded(2.0), 1);
    }
}
