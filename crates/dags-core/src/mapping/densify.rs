//! 3DGS adaptive density control for the SLAM map (Kerbl et al. 2023, §5; paper §C):
//! statistics accumulated per rendered view, clone / split of Gaussians whose mean view-space
//! positional gradient is large, pruning of transparent and oversized ones, and densification
//! of regions that epipolar verification recovered as static. Every new Gaussian goes through
//! [`SlamMap::insert_gaussians`], so the hard budget holds (relocation past it).
//!
//! - clone (largest scale ≤ `percent_dense` · scene scale): a copy of the Gaussian;
//! - split (larger): `split_children` samples from N(μ, Σ) with scales divided by
//!   `split_scale_divisor`; the first takes the parent's slot;
//! - prune: opacity < `prune_opacity`, largest scale > `prune_world_scale` · scene scale, or a
//!   3σ screen radius above `prune_screen_px` in some view.
//!
//! Dynamic Gaussians (M > τ) are neither densified nor recovered: they are suppressed softly
//! through w(u) and left out of the static map.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::config::DensifyConfig;
use crate::error::{CoreError, CoreResult};
use crate::geometry::camera::PinholeCamera;
use crate::geometry::Pose;
use crate::map::keyframes::splitmix64;
use crate::map::views::{depth_agreement, DepthAgreement};
use crate::map::{GaussianOrigin, SlamMap};
use crate::raster::{Gaussians, ParamGrads, RenderOutput};

/// Adds one rendered view's statistics: ‖∂L/∂(projected mean)‖ in NDC units (3DGS), the view
/// count, the largest 3σ screen radius and the contribution average, for every Gaussian that
/// took part in the render (summed blending weight > 0).
pub fn accumulate_view(
    map: &mut SlamMap,
    camera: &PinholeCamera,
    camera_from_world: &Pose,
    render: &RenderOutput,
    grads: &ParamGrads,
) -> CoreResult<()> {
    let n = map.gaussians.len();
    if render.gaussian_weight.len() != n || grads.means2d.len() != n {
        return Err(CoreError::Shape {
            what: "densification statistics: render weights / 2-D mean gradients".into(),
            expected: format!("{n} Gaussians"),
            got: format!("{} / {}", render.gaussian_weight.len(), grads.means2d.len()),
        });
    }
    let (half_w, half_h) = (0.5 * camera.width as f32, 0.5 * camera.height as f32);
    let focal = 0.5 * (camera.fx + camera.fy);
    let (params, stats) = map.gaussians.params_and_stats_mut();
    for i in 0..n {
        let weight = render.gaussian_weight[i];
        if weight <= 0.0 {
            continue;
        }
        let g = grads.means2d[i];
        let (gx, gy) = (g[0] * half_w, g[1] * half_h);
        stats.grad_accum[i] += (gx * gx + gy * gy).sqrt();
        stats.views[i] += 1;
        stats.contribution[i] = 0.8 * stats.contribution[i] + 0.2 * weight;
        let m = params.means[i];
        let pc = camera_from_world
            * nalgebra::Point3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
        if pc.z > 1e-3 {
            let s = params.log_scales[i];
            let sigma = f64::from(s[0].max(s[1]).max(s[2])).exp();
            let radius = (3.0 * sigma * focal / pc.z) as f32;
            stats.max_radius[i] = stats.max_radius[i].max(radius);
        }
    }
    Ok(())
}

/// What one densification pass did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DensifyReport {
    pub pruned: usize,
    pub cloned: usize,
    pub split: usize,
    /// Gaussians added for epipolar-recovered static regions.
    pub recovered: usize,
    /// Existing Gaussians whose slots new ones took (the budget was reached).
    pub relocated: usize,
}

/// Free-space carving from one keyframe: updates each Gaussian's streak of keyframes that saw
/// through it (`streak`, reset where the depth agrees) and returns which to keep. A Gaussian
/// the depth sees through goes when it is dynamic (`dynamic[i]`, M > τ) or when this is the
/// `min_views`-th keyframe in a row to see through it (`min_views` = 0: dynamic ones only).
///
/// A person's Gaussians left where they once stood are such free space. Kept, they cover the
/// background in every render, so the background under them never trains and is never
/// seeded, and they fill the budget. The MP engine does not remove them: once the person has
/// gone they project onto unmasked background and fuse towards static. Requiring consecutive
/// views spares a static Gaussian that one keyframe's depth misses (noise, a depth edge).
pub fn free_space_carve_mask(
    agreement: &[DepthAgreement],
    dynamic: &[bool],
    streak: &mut [u8],
    min_views: u8,
) -> CoreResult<Vec<bool>> {
    let n = agreement.len();
    if dynamic.len() != n || streak.len() != n {
        return Err(CoreError::Shape {
            what: "carving: dynamic labels / free-space streaks".into(),
            expected: format!("{n} Gaussians"),
            got: format!("{} / {}", dynamic.len(), streak.len()),
        });
    }
    Ok((0..n)
        .map(|i| match agreement[i] {
            DepthAgreement::SeenThrough => {
                streak[i] = streak[i].saturating_add(1);
                !(dynamic[i] || (min_views > 0 && streak[i] >= min_views))
            }
            DepthAgreement::Agrees => {
                streak[i] = 0;
                true
            }
            DepthAgreement::Occluded | DepthAgreement::Unknown => true,
        })
        .collect())
}

/// Carves the map against one keyframe's `depth` ([`depth_agreement`],
/// [`free_space_carve_mask`]); returns how many Gaussians went.
pub fn carve_free_space(
    map: &mut SlamMap,
    camera: &PinholeCamera,
    camera_from_world: &Pose,
    depth: &[f32],
    dynamic: &[bool],
    margin_m: f64,
    min_views: u8,
) -> CoreResult<usize> {
    let agreement = depth_agreement(
        &map.gaussians.params().means,
        camera,
        camera_from_world,
        depth,
        margin_m,
    )?;
    let keep = free_space_carve_mask(
        &agreement,
        dynamic,
        &mut map.gaussians.densify_stats_mut().free_space_views,
        min_views,
    )?;
    retain_carved(map, &keep)
}

/// Applies a carving mask to the map; returns how many Gaussians went.
pub fn retain_carved(map: &mut SlamMap, keep: &[bool]) -> CoreResult<usize> {
    let removed = keep.iter().filter(|&&k| !k).count();
    if removed > 0 {
        map.retain_gaussians(keep)?;
    }
    Ok(removed)
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// A standard normal sample (Box–Muller on splitmix64).
fn normal(state: &mut u64) -> f64 {
    let u1 = ((splitmix64(state) >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = ((splitmix64(state) >> 11) as f64) / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn row(g: &Gaussians, i: usize, c: usize, motion_prob: f32) -> Gaussians {
    Gaussians {
        means: vec![g.means[i]],
        log_scales: vec![g.log_scales[i]],
        quats: vec![g.quats[i]],
        opacity_logits: vec![g.opacity_logits[i]],
        sh: g.sh[i * c..(i + 1) * c].to_vec(),
        motion_prob: vec![motion_prob],
    }
}

fn append(into: &mut Gaussians, g: Gaussians) {
    into.means.extend(g.means);
    into.log_scales.extend(g.log_scales);
    into.quats.extend(g.quats);
    into.opacity_logits.extend(g.opacity_logits);
    into.sh.extend(g.sh);
    into.motion_prob.extend(g.motion_prob);
}

/// Prunes, then clones and splits by the accumulated statistics (module header), then resets
/// them. `dynamic[i]` (M > τ) excludes a Gaussian from densification. `rng` seeds the split
/// samples.
pub fn densify_and_prune(
    map: &mut SlamMap,
    cfg: &DensifyConfig,
    scene_scale: f64,
    dynamic: &[bool],
    rng: &mut u64,
) -> CoreResult<DensifyReport> {
    let mut report = DensifyReport::default();
    let n = map.gaussians.len();
    if dynamic.len() != n {
        return Err(CoreError::Shape {
            what: "densification dynamic labels".into(),
            expected: n.to_string(),
            got: dynamic.len().to_string(),
        });
    }
    let max_world = (cfg.prune_world_scale * scene_scale) as f32;
    let dense = (cfg.percent_dense * scene_scale) as f32;
    // Prune.
    let keep: Vec<bool> = {
        let p = map.gaussians.params();
        let st = map.gaussians.densify_stats();
        (0..n)
            .map(|i| {
                let s = p.log_scales[i];
                let largest = s[0].max(s[1]).max(s[2]).exp();
                sigmoid(p.opacity_logits[i]) >= cfg.prune_opacity as f32
                    && largest <= max_world
                    && f64::from(st.max_radius[i]) <= cfg.prune_screen_px
            })
            .collect()
    };
    report.pruned = keep.iter().filter(|&&k| !k).count();
    let dynamic: Vec<bool> = dynamic
        .iter()
        .zip(&keep)
        .filter(|(_, &k)| k)
        .map(|(&d, _)| d)
        .collect();
    if report.pruned > 0 {
        map.retain_gaussians(&keep)?;
    }
    // Clone / split candidates.
    let n = map.gaussians.len();
    let c = map.gaussians.sh_coeffs();
    let mut new = Gaussians::default();
    let mut origin: Vec<GaussianOrigin> = Vec::new();
    let mut protected = vec![false; n];
    {
        let candidates: Vec<usize> = {
            let st = map.gaussians.densify_stats();
            (0..n)
                .filter(|&i| {
                    st.views[i] > 0
                        && !dynamic[i]
                        && f64::from(st.grad_accum[i] / st.views[i] as f32) >= cfg.grad_threshold
                })
                .collect()
        };
        let mp: Vec<f32> = map.gaussians.motion_prob().to_vec();
        let origins = map.gaussians.origin().to_vec();
        for i in candidates {
            let s = map.gaussians.params().log_scales[i];
            let largest = s[0].max(s[1]).max(s[2]).exp();
            protected[i] = true;
            if largest <= dense {
                append(&mut new, row(map.gaussians.params(), i, c, mp[i]));
                origin.push(origins[i]);
                report.cloned += 1;
                continue;
            }
            // Split: children ~ N(μ, Σ), scales / divisor; the first replaces the parent.
            let p = map.gaussians.params_mut();
            let q = p.quats[i];
            let rot = UnitQuaternion::from_quaternion(Quaternion::new(
                f64::from(q[0]),
                f64::from(q[1]),
                f64::from(q[2]),
                f64::from(q[3]),
            ));
            let sigma = Vector3::new(
                f64::from(s[0]).exp(),
                f64::from(s[1]).exp(),
                f64::from(s[2]).exp(),
            );
            let mean = p.means[i];
            let shrink = (cfg.split_scale_divisor as f32).ln();
            let parent = row(p, i, c, mp[i]);
            for child in 0..cfg.split_children {
                let z = Vector3::new(normal(rng), normal(rng), normal(rng));
                let offset = rot * sigma.component_mul(&z);
                let m = [
                    mean[0] + offset.x as f32,
                    mean[1] + offset.y as f32,
                    mean[2] + offset.z as f32,
                ];
                let scales = s.map(|v| v - shrink);
                if child == 0 {
                    p.means[i] = m;
                    p.log_scales[i] = scales;
                } else {
                    let mut g = parent.clone();
                    g.means[0] = m;
                    g.log_scales[0] = scales;
                    append(&mut new, g);
                    origin.push(origins[i]);
                }
            }
            map.gaussians.reset_moments(i);
            // The parent's slot holds a new Gaussian: its free-space streak starts afresh.
            let stats = map.gaussians.densify_stats_mut();
            stats.free_space_views[i] = 0;
            stats.recovered_views[i] = 0;
            report.split += 1;
        }
    }
    if !new.is_empty() {
        let insertion = map.insert_gaussians(new, &origin, &protected)?;
        report.relocated = insertion.replaced.len();
    }
    let st = map.gaussians.densify_stats_mut();
    st.grad_accum.iter_mut().for_each(|v| *v = 0.0);
    st.views.iter_mut().for_each(|v| *v = 0);
    st.max_radius.iter_mut().for_each(|v| *v = 0.0);
    Ok(report)
}

/// Densifies a region that epipolar verification recovered as static (paper §C; the recovery
/// itself runs in the pipeline): one Gaussian per `stride`-th pixel of `region` (pixels of
/// the keyframe, with sensor depth) back-projected from `depth`, sized like seeding, with
/// colour from `rgb` and M = `motion_prob` (the recovered, static value). Returns how many
/// were added (within the budget).
#[allow(clippy::too_many_arguments)]
pub fn densify_recovered_region(
    map: &mut SlamMap,
    camera: &PinholeCamera,
    camera_from_world: &Pose,
    keyframe: u32,
    rgb: &[u8],
    depth: &[f32],
    region: &[bool],
    stride: usize,
    motion_prob: f32,
) -> CoreResult<usize> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    if region.len() != w * h {
        return Err(CoreError::Shape {
            what: "recovered region mask".into(),
            expected: format!("{} pixels", w * h),
            got: region.len().to_string(),
        });
    }
    let seeding = crate::map::SeedingConfig {
        stride: stride.max(1),
        ..map.config().seeding.clone()
    };
    let (g, origin) = crate::map::seeding::seed_from_depth(
        &seeding,
        camera,
        camera_from_world,
        keyframe,
        rgb,
        depth,
        None,
        |_, _| motion_prob,
        |uv| !region[uv[1] as usize * w + uv[0] as usize],
        crate::map::seeding::Coverage::All,
    )?;
    let added = g.len();
    if added > 0 {
        map.insert_gaussians(g, &origin, &[])?;
    }
    Ok(added)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::MapConfig;

    fn map_with(n: usize, budget: usize) -> SlamMap {
        let mut map = SlamMap::new(MapConfig {
            max_gaussians: budget,
            ..MapConfig::default()
        })
        .unwrap();
        let mut g = Gaussians::default();
        for i in 0..n {
            g.means.push([i as f32 * 0.1, 0.0, 2.0]);
            g.log_scales.push([(0.005f32).ln(); 3]);
            g.quats.push([1.0, 0.0, 0.0, 0.0]);
            g.opacity_logits.push(2.0);
            g.sh.push([0.1 * i as f32, 0.0, 0.0]);
            g.motion_prob.push(0.05);
        }
        let origin = vec![
            GaussianOrigin {
                keyframe: 0,
                pixel: [0, 0]
            };
            n
        ];
        map.gaussians.extend(g, &origin).unwrap();
        map
    }

    #[test]
    fn prunes_transparent_and_oversized_and_clones_small_with_large_gradient() {
        let mut map = map_with(6, 100);
        {
            let p = map.gaussians.params_mut();
            p.opacity_logits[1] = -8.0; // opacity 3e-4: pruned
            p.log_scales[2] = [(2.0f32).ln(); 3]; // 2 m at scene scale 2: > 0.25 · 2, pruned
        }
        {
            let st = map.gaussians.densify_stats_mut();
            st.max_radius[3] = 500.0; // too large on screen: pruned
            st.grad_accum[4] = 1e-3;
            st.views[4] = 2; // mean 5e-4 ≥ 2e-4: cloned (scale 5 mm ≤ 1 % of 2 m)
            st.grad_accum[5] = 1e-4;
            st.views[5] = 2; // mean 5e-5: left alone
        }
        let before_sh4 = map.gaussians.params().sh[4];
        let r = densify_and_prune(
            &mut map,
            &DensifyConfig::default(),
            2.0,
            &[false; 6],
            &mut 7,
        )
        .unwrap();
        assert_eq!((r.pruned, r.cloned, r.split), (3, 1, 0));
        assert_eq!(map.gaussians.len(), 4);
        let p = map.gaussians.params();
        assert_eq!(p.sh[3], p.sh[1]);
        assert_eq!(p.sh[1], before_sh4, "the clone copies its parent");
        assert!(map.gaussians.densify_stats().views.iter().all(|&v| v == 0));
    }

    #[test]
    fn splits_large_gaussians_into_smaller_samples_and_skips_dynamic_ones() {
        let mut map = map_with(3, 100);
        map.gaussians.params_mut().log_scales[0] = [(0.2f32).ln(), (0.05f32).ln(), (0.05f32).ln()];
        map.gaussians.params_mut().log_scales[2] = [(0.2f32).ln(); 3];
        for i in [0, 2] {
            let st = map.gaussians.densify_stats_mut();
            st.grad_accum[i] = 1.0;
            st.views[i] = 1;
        }
        map.gaussians.moments_mut().means.first.fill(0.5);
        let r = densify_and_prune(
            &mut map,
            &DensifyConfig::default(),
            2.0,
            &[false, false, true],
            &mut 7,
        )
        .unwrap();
        let first = &map.gaussians.moments().means.first;
        assert_eq!(
            first[0..3],
            [0.0; 3],
            "the split parent's slot starts fresh"
        );
        assert_eq!(
            first[6..9],
            [0.5; 3],
            "the untouched Gaussian keeps its moments"
        );
        assert_eq!(
            (r.split, r.cloned),
            (1, 0),
            "the dynamic Gaussian is not densified"
        );
        assert_eq!(map.gaussians.len(), 4);
        let p = map.gaussians.params();
        for i in [0, 3] {
            assert!((p.log_scales[i][0] - ((0.2f32).ln() - 1.6f32.ln())).abs() < 1e-6);
            // Samples of N(μ, Σ): within 5σ of the parent along x, 5 × 5 cm across.
            assert!((p.means[i][0] - 0.0).abs() < 1.0 && (p.means[i][1]).abs() < 0.25);
        }
        assert_ne!(p.means[0], p.means[3]);
    }

    #[test]
    fn carving_removes_only_dynamic_gaussians_the_depth_sees_through() {
        // Gaussians at x = 0, 0.1, …, 0.5 m, z = 2 m, in front of a camera at the origin.
        let mut map = map_with(6, 100);
        let cam = PinholeCamera::new(100.0, 100.0, 50.0, 50.0, 100, 100).unwrap();
        let pose = Pose::identity();
        let mut depth = vec![2.0f32; 100 * 100];
        let pixel = |x: f32| {
            let u = (100.0 * x / 2.0 + 50.0).round() as usize;
            50 * 100 + u
        };
        depth[pixel(0.1)] = 3.0; // seen through by 1 m
        depth[pixel(0.2)] = 2.05; // behind by less than the margin
        depth[pixel(0.3)] = 0.0; // no depth
        depth[pixel(0.4)] = 3.0; // seen through, but a static Gaussian
        depth[pixel(0.5)] = 3.0; // seen through
        let labels = [false, true, true, true, false, true];
        let sh_before: Vec<f32> = map.gaussians.params().sh.iter().map(|c| c[0]).collect();
        // min_views = 0: only the dynamic ones go, at first sight.
        let removed = carve_free_space(&mut map, &cam, &pose, &depth, &labels, 0.1, 0).unwrap();
        assert_eq!(removed, 2);
        let sh_after: Vec<f32> = map.gaussians.params().sh.iter().map(|c| c[0]).collect();
        let kept: Vec<f32> = [0, 2, 3, 4].iter().map(|&i| sh_before[i]).collect();
        assert_eq!(
            sh_after, kept,
            "Gaussians 1 and 5 removed, the rest in order"
        );
        // The static one the depth saw through carries a streak of 1; the rest 0.
        assert_eq!(map.gaussians.densify_stats().free_space_views, [0, 0, 0, 1]);
        assert!(
            carve_free_space(&mut map, &cam, &pose, &depth[..10], &[false; 4], 0.1, 0).is_err()
        );
        assert!(carve_free_space(&mut map, &cam, &pose, &depth, &[false; 3], 0.1, 0).is_err());
    }

    #[test]
    fn depth_agreement_classifies_by_the_margin() {
        let cam = PinholeCamera::new(100.0, 100.0, 50.0, 50.0, 100, 100).unwrap();
        let depth = vec![2.0f32; 100 * 100];
        let means = [
            [0.0, 0.0, 1.85], // depth 0.15 m behind: seen through
            [0.0, 0.0, 1.95], // within 0.1 m
            [0.0, 0.0, 2.08],
            [0.0, 0.0, 2.5],  // depth 0.5 m in front: occluded
            [0.0, 0.0, -1.0], // behind the camera
            [5.0, 0.0, 2.0],  // outside the image
        ];
        let a = depth_agreement(&means, &cam, &Pose::identity(), &depth, 0.1).unwrap();
        use DepthAgreement::*;
        assert_eq!(a, [SeenThrough, Agrees, Agrees, Occluded, Unknown, Unknown]);
    }

    #[test]
    fn a_static_gaussian_goes_after_consecutive_free_space_views_only() {
        use DepthAgreement::*;
        let mut streak = vec![0u8; 3];
        let stat = [false; 3];
        // Gaussian 0: seen through twice in a row; 1: seen through, then agrees, then seen
        // through; 2: seen through, then occluded, then seen through.
        let views = [
            ([SeenThrough, SeenThrough, SeenThrough], [true, true, true]),
            ([SeenThrough, Agrees, Occluded], [false, true, true]),
        ];
        for (v, expected) in views {
            let keep = free_space_carve_mask(&v, &stat, &mut streak, 2).unwrap();
            assert_eq!(keep, expected, "{v:?}");
        }
        assert_eq!(streak, [2, 0, 1]);
        let keep =
            free_space_carve_mask(&[Agrees, SeenThrough, SeenThrough], &stat, &mut streak, 2)
                .unwrap();
        // 1 has a streak of 1 again (kept); 2 reaches 2 across the occluded view (removed).
        assert_eq!(keep, [true, true, false]);
        assert_eq!(streak, [0, 1, 2]);
        // min_views = 0 never removes a static Gaussian.
        let mut s = vec![200u8];
        assert_eq!(
            free_space_carve_mask(&[SeenThrough], &[false], &mut s, 0).unwrap(),
            [true]
        );
        assert!(free_space_carve_mask(&[Agrees], &[false, true], &mut s, 2).is_err());
    }

    #[test]
    fn the_budget_holds_by_relocating_the_least_contributing() {
        let mut map = map_with(5, 6);
        map.gaussians.densify_stats_mut().contribution = vec![5.0, 0.1, 9.0, 0.2, 7.0];
        let mut g = Gaussians::default();
        for i in 0..3 {
            g.means.push([9.0 + i as f32, 0.0, 2.0]);
            g.log_scales.push([(0.01f32).ln(); 3]);
            g.quats.push([1.0, 0.0, 0.0, 0.0]);
            g.opacity_logits.push(0.0);
            g.sh.push([0.0; 3]);
            g.motion_prob.push(0.3);
        }
        let origin = vec![
            GaussianOrigin {
                keyframe: 4,
                pixel: [1, 2]
            };
            3
        ];
        let ins = map.insert_gaussians(g, &origin, &[]).unwrap();
        assert_eq!(map.gaussians.len(), 6, "one appended, two relocated");
        assert_eq!(ins.slots, vec![5, 1, 3]);
        assert_eq!(ins.replaced, vec![1, 3]);
        let p = map.gaussians.params();
        assert_eq!(p.means[1], [10.0, 0.0, 2.0]);
        assert_eq!(p.means[3], [11.0, 0.0, 2.0]);
        assert_eq!(map.gaussians.motion_prob()[3], 0.3);
        assert_eq!(map.gaussians.origin()[1].keyframe, 4);
        assert_eq!(map.gaussians.moments().means.first[3..6], [0.0; 3]);
        // More than the budget at once: an even subsample, never above the budget.
        let mut many = Gaussians::default();
        for i in 0..20 {
            many.means.push([i as f32, 1.0, 2.0]);
            many.log_scales.push([(0.01f32).ln(); 3]);
            many.quats.push([1.0, 0.0, 0.0, 0.0]);
            many.opacity_logits.push(0.0);
            many.sh.push([0.0; 3]);
            many.motion_prob.push(0.0);
        }
        let origin = vec![origin[0]; 20];
        let protected = vec![true, false, false, false, false, false];
        let ins = map.insert_gaussians(many, &origin, &protected).unwrap();
        assert_eq!(map.gaussians.len(), 6);
        assert_eq!(ins.slots.len(), 5);
        assert!(
            !ins.replaced.contains(&0),
            "a protected slot is never taken"
        );
        assert_eq!(map.gaussians.params().means[0], [0.0, 0.0, 2.0]);
    }

    #[test]
    fn recovered_regions_are_densified_with_static_motion_probability() {
        let mut map = map_with(0, 1000);
        let k = PinholeCamera::new(50.0, 50.0, 15.5, 11.5, 32, 24).unwrap();
        let rgb = vec![128u8; 32 * 24 * 3];
        let depth = vec![1.5f32; 32 * 24];
        let mut region = vec![false; 32 * 24];
        for v in 0..8 {
            for u in 0..8 {
                region[v * 32 + u] = true;
            }
        }
        let added = densify_recovered_region(
            &mut map,
            &k,
            &Pose::identity(),
            2,
            &rgb,
            &depth,
            &region,
            2,
            0.05,
        )
        .unwrap();
        assert_eq!(added, 16);
        assert!(map.gaussians.motion_prob().iter().all(|&m| m == 0.05));
        assert!(map
            .gaussians
            .origin()
            .iter()
            .all(|o| o.pixel[0] < 8 && o.pixel[1] < 8));
    }
}
