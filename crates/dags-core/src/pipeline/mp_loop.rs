//! The MP loop at one keyframe (SPEC, Data flow: "MP flows back to tracking"):
//!
//! 1. render the Gaussian map at the keyframe pose (the one full render per keyframe), with
//!    the blending contributors recorded at the keyframe's keypoints;
//! 2. projected means and SPEC's visibility (summed blending weight > 0.5), less the
//!    Gaussians the keyframe's depth shows occluded (`map.occlusion_margin_m`; in a depth hole,
//!    by the smallest depth within `map.occlusion_hole_radius_px`);
//! 3. the MP engine's update from the tracker's [`KeyframePacket`] as it is, with the instance
//!    prior stored in the keyframe, read without the mask pixels more than
//!    `map.observation_depth_margin_m` behind their mask's median depth
//!    ([`mp::update_with_workspace`]), after the static
//!    recovery's checks ([`recovery`]); `map.mp_update: false` (SPEC's w/o backend) skips
//!    both, so the Gaussians keep the M they were seeded with;
//! 4. insertion: Gaussians seeded from the keyframe's depth where the map does not explain it,
//!    within the map's Gaussian budget (relocating the least-contributing ones past it),
//!    initial M = the keyframe's observation at the pixel: the association-weighted M_p of
//!    the features within r_s (with `map.seeding.same_instance_observation`, only those in
//!    the pixel's own instance mask, or outside every mask for a pixel outside them), else
//!    MP_ins of the covering instance, else μ(bg) (the engine's own observation rule); a mask
//!    pixel whose sensor depth lies `map.seeding.mask_depth_margin_m` behind the mask's median
//!    ([`instance_median_depths`]) counts as outside it; where the sensor sees something in
//!    front of a surface the map renders (a free-space violation), at least
//!    `map.seeding.in_front_motion_prob`, features nearby or not (a walker entering the view
//!    unmasked has features whose fused M is low: no mask, no match in t* yet);
//! 5. each map point seen by the keyframe is linked to its Gaussians (association weights, or
//!    the blend weights at the keypoint: [`crate::map::views::feature_links`]); tracking reads
//!    its MP live from M through those links until the point's next keyframe.

use std::time::Instant;

use crate::error::{CoreError, CoreResult};
use crate::geometry::camera::PinholeCamera;
use crate::map::recovery;
use crate::map::seeding::{instance_median_depths, seed_from_depth, Coverage};
use crate::map::views::{feature_links, occlusion_agreement, project_views, DepthAgreement};
use crate::map::{KeyframePacket, SlamMap};
use crate::mapping::densify::densify_recovered_region;
use crate::mp::association::{FeatureGrid, NO_INSTANCE};
use crate::mp::{self, GaussianViews, KeyframeInput, MpConfig, MpState, MpWorkspace, UpdateReport};
use crate::raster::{PixelContributors, Rasterizer, RenderCamera, RenderOptions};

/// What one keyframe's loop step did.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyframeReport {
    pub update: UpdateReport,
    /// Gaussians before seeding, and how many were seeded.
    pub gaussians_before: usize,
    pub seeded: usize,
    /// Map points whose links were refreshed, and how many of them found no Gaussian.
    pub linked_points: usize,
    pub unlinked_points: usize,
    /// Static recovery ([`crate::map::recovery`]): candidates checked, checks passed,
    /// Gaussians under geometry-only observation, Gaussians densified in recovered regions.
    pub recovery_checked: usize,
    pub recovery_passed: usize,
    pub recovered: usize,
    pub recovery_densified: usize,
    /// Share of the seeding grid where the sensor sees something in front of the surface the
    /// map renders and no instance mask in force covers it: something moved into view that the
    /// prior does not mark (the scheduler's staleness signal, `scheduler.staleness_trigger`).
    pub uncovered_in_front: f32,
    pub render_ms: f64,
    pub mp_ms: f64,
    pub seed_ms: f64,
    pub link_ms: f64,
}

/// The loop's state across keyframes: MP config, the engine's scratch memory and a rasteriser.
pub struct MpLoop {
    config: MpConfig,
    workspace: MpWorkspace,
    rasterizer: Box<dyn Rasterizer>,
    options: RenderOptions,
    /// Seed nothing inside the keyframe's instance masks (the hard-mask comparator).
    exclude_instances: bool,
    /// τ of the last update (static recovery's candidates are M > τ).
    tau: f32,
}

/// What an [`MpLoop`] carries between keyframes (a saved session); the workspace is scratch
/// and the rasteriser is given again.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MpLoopState {
    config: MpConfig,
    exclude_instances: bool,
    tau: f32,
}

/// The report of a keyframe whose MP update is off (`map.mp_update: false`): nothing observed,
/// τ as it was, every Gaussian labelled by M > τ (the seeded ones included). Ū is reported as
/// 0; the system hands the scheduler no Ū for such a keyframe.
fn unobserved(state: &mut MpState, visible: &[bool], tau: f32, keyframe: u32) -> UpdateReport {
    for (d, &m) in state.dynamic.iter_mut().zip(&state.motion_prob) {
        *d = m > tau;
    }
    let motion_prob = &state.motion_prob;
    let seen = || motion_prob.iter().zip(visible).filter(|(_, &v)| v);
    UpdateReport {
        keyframe,
        tau,
        median_uncertainty: 0.0,
        visible: seen().count(),
        observed: 0,
        visible_dynamic: seen().filter(|(&m, _)| m > tau).count(),
        flip_ratio: None,
        features: Vec::new(),
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl MpLoop {
    /// Validates the MP config.
    pub fn new(config: MpConfig, rasterizer: Box<dyn Rasterizer>) -> CoreResult<Self> {
        config.validate()?;
        Ok(Self {
            config,
            workspace: MpWorkspace::new(),
            rasterizer,
            options: RenderOptions::default(),
            exclude_instances: false,
            tau: 0.5,
        })
    }

    /// The loop's state, for a saved session.
    pub fn state(&self) -> MpLoopState {
        MpLoopState {
            config: self.config.clone(),
            exclude_instances: self.exclude_instances,
            tau: self.tau,
        }
    }

    /// A loop continuing from `state`, rendering with `rasterizer`.
    pub fn from_state(state: MpLoopState, rasterizer: Box<dyn Rasterizer>) -> CoreResult<Self> {
        let mut mp_loop = Self::new(state.config, rasterizer)?;
        mp_loop.exclude_instances = state.exclude_instances;
        mp_loop.tau = state.tau;
        Ok(mp_loop)
    }

    /// Whether seeding skips pixels inside the keyframe's instance masks (the hard-mask
    /// comparator, `mapping.loss.weighting: hard_mask`).
    pub fn set_exclude_instances(&mut self, exclude: bool) {
        self.exclude_instances = exclude;
    }

    pub fn config(&self) -> &MpConfig {
        &self.config
    }

    /// Runs steps 1–5 (module header) for `packet`, a keyframe of `map` that still holds its
    /// images (the newest always does).
    pub fn on_keyframe(
        &mut self,
        map: &mut SlamMap,
        camera: &PinholeCamera,
        packet: &KeyframePacket,
    ) -> CoreResult<KeyframeReport> {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let kf = map
            .keyframes
            .get(packet.keyframe)
            .ok_or_else(|| CoreError::InvalidParameter {
                what: "keyframe packet".into(),
                reason: format!("keyframe {} is not in the store", packet.keyframe),
            })?;
        let images = kf
            .images
            .as_ref()
            .ok_or_else(|| CoreError::InvalidParameter {
                what: format!("keyframe {}", packet.keyframe),
                reason: "its images were already dropped by the retention rule".into(),
            })?;
        if (images.width, images.height) != (w, h) {
            return Err(CoreError::Shape {
                what: format!("keyframe {} images", packet.keyframe),
                expected: format!("{h}x{w}"),
                got: format!("{}x{}", images.height, images.width),
            });
        }

        // 1. Render, recording contributors at the keypoints.
        let t = Instant::now();
        let keypoints: Vec<([f32; 2], u8)> =
            packet.features.iter().map(|f| (f.uv, f.level)).collect();
        self.options.contributor_pixels = keypoints
            .iter()
            .map(|(uv, _)| {
                let px = |x: f32, n: u32| (x.round().max(0.0) as u32).min(n.saturating_sub(1));
                [px(uv[0], camera.width), px(uv[1], camera.height)]
            })
            .collect();
        // The store's pose: mapping may have refined it since the packet was made.
        let pose = kf.camera_from_world;
        let render_camera = RenderCamera::new(*camera, pose);
        let render = if map.gaussians.is_empty() {
            None
        } else {
            Some(
                map.gaussians
                    .render(&mut *self.rasterizer, &render_camera, &self.options)?,
            )
        };
        let render_ms = ms(t);

        // 2–3. Views and the MP update.
        let t = Instant::now();
        let mut views = project_views(
            camera,
            &pose,
            &map.gaussians.params().means,
            render.as_ref().map(|r| r.gaussian_weight.as_slice()),
            self.options.near,
        );
        let margin = map.config().occlusion_margin_m;
        if margin > 0.0 {
            let agreement = occlusion_agreement(
                &map.gaussians.params().means,
                camera,
                &pose,
                &images.depth,
                margin,
                map.config().occlusion_hole_radius_px,
            )?;
            for (visible, a) in views.visible.iter_mut().zip(agreement) {
                *visible &= a != DepthAgreement::Occluded;
            }
        }
        let prior = kf.prior.as_ref();
        // Static recovery, steps 1–3: recovered Gaussians take no fused observation.
        let recovery = map.config().recovery.clone();
        let checks = match prior {
            Some(p) if recovery.enabled && map.config().mp_update => {
                let motion = map.gaussians.motion_prob().to_vec();
                // The store keeps the keyframe's features in the packet's order; a keyframe
                // that left the relocalisation set has dropped them (no depth: no checks).
                let feature_depth: Vec<Option<f32>> = if kf.features.len() == packet.features.len()
                {
                    kf.features.iter().map(|f| f.depth).collect()
                } else {
                    vec![None; packet.features.len()]
                };
                let c = recovery::check_candidates(
                    &recovery,
                    &motion,
                    self.tau,
                    recovery::CandidateViews {
                        uv: &views.uv,
                        visible: &views.visible,
                        depth: &views.depth,
                    },
                    recovery::CheckFeatures {
                        observations: &packet.features,
                        depth: &feature_depth,
                    },
                    p,
                    &mut map.gaussians.densify_stats_mut().recovered_views,
                )?;
                for (v, &r) in views.visible.iter_mut().zip(&c.recovered) {
                    *v &= !r;
                }
                Some(c)
            }
            _ => None,
        };
        // Each mask's median sensor depth, for the observation's and the seeding's depth rules.
        let depth_margin = map.config().seeding.mask_depth_margin_m;
        let observation_margin = map.config().observation_depth_margin_m;
        let median_depths = match prior {
            Some(p) if depth_margin > 0.0 || observation_margin > 0.0 => {
                instance_median_depths(p, &images.depth)?
            }
            _ => Vec::new(),
        };
        // Whether the sensor depth at a pixel lies more than the margin behind mask k's median:
        // the background behind the person.
        let behind_mask = |k: usize, pixel: usize, margin: f32| {
            median_depths
                .get(k)
                .copied()
                .flatten()
                .is_some_and(|median| {
                    images
                        .depth
                        .get(pixel)
                        .is_some_and(|&z| z > median + margin)
                })
        };
        // The MP update reads the masks without the background they cover behind the person.
        let observed_prior = match prior {
            Some(p) if observation_margin > 0.0 => {
                Some(p.without_pixels(|i, k| behind_mask(k, i, observation_margin as f32)))
            }
            _ => None,
        };
        let input = KeyframeInput {
            image_width: w,
            image_height: h,
            features: &packet.features,
            prior: observed_prior.as_ref().or(prior),
            prior_refreshed: kf.prior_refreshed,
            gaussians: GaussianViews {
                uv: &views.uv,
                visible: &views.visible,
            },
        };
        let update = if map.config().mp_update {
            mp::update_with_workspace(
                &self.config,
                map.gaussians.mp_mut(),
                &input,
                &mut self.workspace,
            )?
        } else {
            unobserved(
                map.gaussians.mp_mut(),
                &views.visible,
                self.tau,
                packet.keyframe as u32,
            )
        };
        self.tau = update.tau;
        // Step 4: their geometry-only observation.
        let recovered = match (checks.as_ref(), prior) {
            (Some(c), Some(p)) => {
                let state = map.gaussians.mp_mut();
                let n = recovery::geometry_only_update(
                    &recovery,
                    &c.recovered,
                    &views.uv,
                    &packet.features,
                    &update.features,
                    p,
                    &mut state.motion_prob,
                );
                for (i, &r) in c.recovered.iter().enumerate() {
                    if r {
                        state.dynamic[i] = state.motion_prob[i] > update.tau;
                    }
                }
                n
            }
            _ => 0,
        };
        let mp_ms = ms(t);

        // 4. Seeding with the keyframe's observation as initial M.
        let t = Instant::now();
        let labelled = map.config().seeding.same_instance_observation && prior.is_some();
        let grid = if labelled {
            FeatureGrid::build_labelled(&self.config, w, h, &packet.features, &update.features)
        } else {
            FeatureGrid::build(&self.config, w, h, &packet.features, &update.features)
        };
        let semantic = &self.config.semantic;
        let in_front_floor = map.config().seeding.in_front_motion_prob;
        let uncovered = std::cell::Cell::new(0usize);
        // The mask covering a seeded pixel (integer coordinates), unless its sensor depth lies
        // more than the margin behind the mask's median: the background behind the person.
        let instance_of = |uv: [f32; 2]| {
            let k = prior.and_then(|p| p.instance_at(uv))?;
            let pixel = uv[1] as usize * w + uv[0] as usize;
            let behind = depth_margin > 0.0 && behind_mask(k, pixel, depth_margin);
            (!behind).then_some(k)
        };
        let initial = |uv: [f32; 2], in_front: bool| {
            let instance = instance_of(uv);
            let covering = prior.zip(instance).map(|(p, k)| p.instances()[k].1);
            if in_front && covering.is_none() {
                uncovered.set(uncovered.get() + 1);
            }
            let association = if labelled {
                grid.associate_within(uv, instance.map_or(NO_INSTANCE, |k| k as u32))
            } else {
                grid.associate(uv)
            };
            let observed = association.observation().unwrap_or_else(|| {
                covering.map_or(semantic.background, |info| {
                    semantic.class_prior(info.class_id)
                })
            });
            if in_front {
                observed.max(in_front_floor)
            } else {
                observed
            }
        };
        // Only a segmentation of this keyframe says where no person is: a walker outside masks
        // reused from an earlier keyframe is still covered by its own dynamic Gaussians.
        let needs_mask = map.config().seeding.dynamic_cover_needs_mask && kf.prior_refreshed;
        let dynamic_may_cover = |uv: [f32; 2]| !needs_mask || instance_of(uv).is_some();
        let coverage_rule = if self.exclude_instances {
            Coverage::All
        } else {
            Coverage::Static {
                dynamic_may_cover: &dynamic_may_cover,
            }
        };
        let (seeded, origin) = seed_from_depth(
            &map.config().seeding,
            camera,
            &pose,
            packet.keyframe as u32,
            &images.rgb,
            &images.depth,
            render.as_ref(),
            initial,
            |uv| self.exclude_instances && prior.is_some_and(|p| p.instance_at(uv).is_some()),
            coverage_rule,
        )?;
        let stride = map.config().seeding.stride.max(1);
        let grid_samples = w.div_ceil(stride) * h.div_ceil(stride);
        let uncovered_in_front = uncovered.get() as f32 / grid_samples.max(1) as f32;
        let gaussians_before = map.gaussians.len();
        let insertion = map.insert_gaussians(seeded, &origin, &[])?;
        if !map.config().mp_update {
            // No later update labels them: label the new Gaussians by their seeded M now.
            let state = map.gaussians.mp_mut();
            for &slot in &insertion.slots {
                let i = slot as usize;
                state.dynamic[i] = state.motion_prob[i] > self.tau;
            }
        }
        let n_seeded = insertion.slots.len();
        views.uv.resize(map.gaussians.len(), [f32::NAN; 2]);
        views.visible.resize(map.gaussians.len(), false);
        views.depth.resize(map.gaussians.len(), f32::NAN);
        for &slot in &insertion.slots {
            let o = map.gaussians.origin()[slot as usize];
            views.uv[slot as usize] = [o.pixel[0] as f32, o.pixel[1] as f32];
            views.visible[slot as usize] = true;
        }
        let seed_ms = ms(t);

        // 5. Links of the keyframe's map points.
        let t = Instant::now();
        let rendered = render
            .as_ref()
            .map_or(&[][..], |r| r.contributors.as_slice());
        // The render predates the insertion: a slot it recorded that the budget has since
        // relocated holds a new Gaussian, which the keypoint never observed.
        let relocated: std::collections::HashSet<u32> =
            insertion.replaced.iter().copied().collect();
        let filtered: Vec<PixelContributors>;
        let contributors = if relocated.is_empty() {
            rendered
        } else {
            filtered = rendered
                .iter()
                .map(|c| {
                    let (ids, weights) = c
                        .ids
                        .iter()
                        .zip(&c.weights)
                        .filter(|(id, _)| !relocated.contains(id))
                        .map(|(&id, &w)| (id, w))
                        .unzip();
                    PixelContributors {
                        pixel: c.pixel,
                        ids,
                        weights,
                    }
                })
                .collect();
            &filtered
        };
        let links = feature_links(&self.config, &views, w, h, &keypoints, contributors);
        let point_ids: Vec<Option<u64>> = map
            .keyframes
            .get(packet.keyframe)
            .map_or_else(Vec::new, |k| {
                k.features.iter().map(|f| f.point_id).collect()
            });
        let (mut linked, mut unlinked) = (0, 0);
        for (id, links) in point_ids.iter().zip(links) {
            let Some(p) = id.and_then(|id| map.keyframes.point_mut(id)) else {
                continue;
            };
            linked += 1;
            unlinked += usize::from(links.is_empty());
            p.gaussian_links = links;
        }
        // Step 5: densify the recovered regions the render left uncovered.
        let mut recovery_densified = 0;
        if let Some(c) = checks
            .as_ref()
            .filter(|c| c.passed > 0 && recovery.densify_stride > 0)
        {
            let region = map.keyframes.get(packet.keyframe).and_then(|k| {
                let region = recovery::recovered_region(
                    &recovery,
                    k.prior.as_ref()?,
                    &packet.features,
                    &c.passing_features,
                    render.as_ref().map(|r| r.alpha.as_slice()),
                );
                let images = k.images.as_ref()?;
                region
                    .iter()
                    .any(|&r| r)
                    .then(|| (region, images.rgb.clone(), images.depth.clone()))
            });
            if let Some((region, rgb, depth)) = region {
                recovery_densified = densify_recovered_region(
                    map,
                    camera,
                    &pose,
                    packet.keyframe as u32,
                    &rgb,
                    &depth,
                    &region,
                    recovery.densify_stride,
                    self.config.semantic.background,
                )?;
            }
        }
        Ok(KeyframeReport {
            update,
            gaussians_before,
            seeded: n_seeded,
            linked_points: linked,
            unlinked_points: unlinked,
            recovery_checked: checks.as_ref().map_or(0, |c| c.checked),
            recovery_passed: checks.as_ref().map_or(0, |c| c.passed),
            recovered,
            recovery_densified,
            uncovered_in_front,
            render_ms,
            mp_ms,
            seed_ms,
            link_ms: ms(t),
        })
    }
}
