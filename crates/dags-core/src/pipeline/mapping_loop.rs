//! The mapping back-end at one keyframe (paper §C–§D; SPEC, Mapping) on the same [`SlamMap`]
//! as the MP loop ([`super::MpLoop`]: M update and insertion): its carving (step 0 below)
//! runs before the MP loop, steps 1–5 after it ([`super::SlamPipeline`] keeps that order):
//!
//! 1. the keyframe's targets at mapping resolution (image ÷ `downscale`: box-averaged RGB and
//!    grey, depth averaged where all samples agree within 5 cm, else missing) and its Canny
//!    edge samples, cached while the store keeps the keyframe's images;
//! 2. the window: the newest keyframes, the most co-visible older ones (shared map points)
//!    and a few random older ones, all still holding images;
//! 3. `iterations` steps, every other one on the new keyframe and the rest cycling through the
//!    window's older keyframes, each one render → L_G
//!    ([`crate::mapping::losses`]; L_edge against the view's adjacent keyframe in time) →
//!    backward → sparse Adam on the Gaussians and Adam on the view's pose (the store's first
//!    keyframe fixed; `refine_poses: false` holds all fixed), with 3DGS statistics;
//! 4. refined poses written back to the keyframe store ([`crate::map::KeyframeStore::set_pose`]);
//! 5. every `densify.every_keyframes` keyframes densification and pruning, every
//!    `reorder_every_keyframes` the spatial reorder.
//!
//! Step 0, before the keyframe's MP update ([`MappingLoop::carve`]): free-space carving
//! ([`crate::mapping::densify::free_space_carve_mask`]). The Gaussians the keyframe's sensor
//! depth sees through go when they are dynamic (M > τ of the last update, under MP weighting
//! only) or when `densify.carve_free_space_views` keyframes in a row saw through them. It
//! runs before the update because a person's Gaussians left behind project onto unmasked
//! background there and would fuse towards static first.
//!
//! Under `mp` weighting with `loss.keyframe_weight_memory` (the default), a view's w(u) is
//! min(w of its first render, the current w): the first render follows the keyframe's own MP
//! update and seeding, so the pixels where it saw a person stay down-weighted after the
//! person's Gaussians are carved (step 0) or fuse towards static (deviation from SPEC's
//! w = 1 − M alone, measured in docs/mapping.md).
//!
//! λ3 follows the mapped keyframe's reliability 1 − R_t (`loss.mp_reliability: scale`):
//! λ3_eff = λ3 · (1 − R_t), so an inconsistent keyframe (R_t → 1) pulls static Gaussians back
//! to their previous means less. The scene scale (for the means' learning rate and the
//! densification thresholds) is the median sensor depth of the first mapped keyframe.

use std::collections::HashMap;
use std::time::Instant;

use crate::error::{CoreError, CoreResult};
use crate::geometry::camera::PinholeCamera;
use crate::geometry::Pose;
use crate::map::keyframes::splitmix64;
use crate::map::views::depth_agreement;
use crate::map::{KeyframeImages, SlamMap};
use crate::mapping::adam::{step_rows, AdamHyper, PoseAdam};
use crate::mapping::config::{MpReliabilityRule, StaticWeighting};
use crate::mapping::densify::{
    accumulate_view, densify_and_prune, free_space_carve_mask, retain_carved, DensifyReport,
};
use crate::mapping::losses::{
    edge_loss, motion_regulariser, photometric_and_depth, pixel_weights, EdgeSamples, FrameTargets,
    LossTerms,
};
use crate::mapping::MappingConfig;
use crate::mp::InstancePrior;
use crate::raster::{
    create_rasterizer, BackendChoice, Gaussians, OutputGrads, ParamGrads, Rasterizer, RenderCamera,
    RenderOptions, RenderOutput, LOG_SCALE_MAX,
};

/// A keyframe's optimisation targets at mapping resolution.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct KeyframeTargets {
    targets: FrameTargets,
    edges: EdgeSamples,
    /// w(u) of the view's first render, quantised to u8 (`loss.keyframe_weight_memory`);
    /// empty until then.
    first_weight: Vec<u8>,
}

/// What one keyframe's mapping step did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MappingReport {
    pub keyframe: usize,
    pub iterations: usize,
    /// The window's keyframe ids (newest first).
    pub window: Vec<usize>,
    /// Loss terms averaged over the iterations.
    pub loss: LossTerms,
    pub densify: Option<DensifyReport>,
    /// Dynamic Gaussians removed because the keyframe's depth sees through them.
    pub carved: usize,
    pub gaussians: usize,
    /// Largest pose change written back to the store (m).
    pub max_pose_update_m: f64,
    pub ms: f64,
    pub ms_per_iteration: f64,
}

/// [`MappingLoop::carve`] with `config` (the threaded system carves in the tracking thread,
/// apart from the mapping loop).
pub fn carve_keyframe(
    map: &mut SlamMap,
    camera: &PinholeCamera,
    keyframe: usize,
    tau: f32,
    config: &MappingConfig,
) -> CoreResult<usize> {
    let margin = config.densify.carve_margin_m;
    if margin <= 0.0 {
        return Ok(0);
    }
    // The agreement borrows the keyframe's depth in place; the map changes only after.
    let agreement = match map.keyframes.get(keyframe) {
        Some(k) => match &k.images {
            Some(images) => depth_agreement(
                &map.gaussians.params().means,
                camera,
                &k.camera_from_world,
                &images.depth,
                margin,
            )?,
            None => return Ok(0),
        },
        None => {
            return Err(CoreError::InvalidParameter {
                what: "carving keyframe".into(),
                reason: format!("keyframe {keyframe} is not in the store"),
            })
        }
    };
    // Only a mapper that weights by M removes a dynamic Gaussian at first sight.
    let dynamic: Vec<bool> = match config.loss.weighting {
        StaticWeighting::Mp => map
            .gaussians
            .motion_prob()
            .iter()
            .map(|&m| m > tau)
            .collect(),
        _ => vec![false; agreement.len()],
    };
    let keep = free_space_carve_mask(
        &agreement,
        &dynamic,
        &mut map.gaussians.densify_stats_mut().free_space_views,
        config.densify.carve_free_space_views,
    )?;
    retain_carved(map, &keep)
}

/// A keyframe being mapped: its window, working poses and the iterations done
/// ([`MappingLoop::begin_keyframe`] → [`MappingLoop::iterate`] → [`MappingLoop::finish_keyframe`]).
#[derive(Debug)]
pub struct KeyframeJob {
    keyframe: usize,
    start: Instant,
    mapping_camera: PinholeCamera,
    window: Vec<usize>,
    first_keyframe: Option<usize>,
    poses: HashMap<usize, Pose>,
    previous_means: Vec<[f32; 3]>,
    /// [`SlamMap::row_generation`] of the rows `previous_means` belongs to.
    rows_generation: u64,
    lambda_mp: f64,
    scene_scale: f64,
    iterations: usize,
    done: usize,
    sum: LossTerms,
    iter_ms: f64,
}

impl KeyframeJob {
    /// The keyframe being mapped.
    pub fn keyframe(&self) -> usize {
        self.keyframe
    }

    /// Iterations done so far.
    pub fn done(&self) -> usize {
        self.done
    }

    /// Ends the job after the iterations done so far (the threaded system's back-log rule).
    pub fn stop(&mut self) {
        self.iterations = self.done;
    }

    /// Lowers the job's iterations to at most `n` (never below those done): the deterministic
    /// runner's paced budget ([`crate::system::SystemConfig::deterministic_iterations`]).
    pub fn limit_iterations(&mut self, n: usize) {
        self.iterations = self.iterations.min(n.max(self.done));
    }

    /// The iterations the job runs in all (fewer once stopped or limited).
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// Takes the map's current means as the L_MP reference: the Gaussians changed under the
    /// job (the threaded system's tracking thread carved or seeded between two iterations).
    pub fn rebase(&mut self, map: &SlamMap) {
        self.previous_means = map.gaussians.params().means.clone();
        self.rows_generation = map.row_generation();
    }

    /// Whether the map's Gaussian rows are no longer the ones the L_MP reference belongs to
    /// (rows moved, dropped, relocated or appended since): [`Self::rebase`] first.
    pub fn is_stale(&self, map: &SlamMap) -> bool {
        self.rows_generation != map.row_generation()
            || self.previous_means.len() != map.gaussians.len()
    }
}

/// Mapping state across keyframes.
pub struct MappingLoop {
    config: MappingConfig,
    rasterizer: Box<dyn Rasterizer>,
    options: RenderOptions,
    targets: HashMap<usize, KeyframeTargets>,
    pose_adam: HashMap<usize, PoseAdam>,
    steps: u64,
    keyframes_mapped: usize,
    scene_scale: Option<f64>,
    rng: u64,
    /// Gaussians [`Self::carve`] removed since the last report.
    carved_pending: usize,
}

/// What a [`MappingLoop`] carries between keyframes (a saved session): targets, pose
/// moments, counters and the random state; the rasteriser is rebuilt from `config.backend`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct MappingLoopState {
    config: MappingConfig,
    targets: Vec<(usize, KeyframeTargets)>,
    pose_adam: Vec<(usize, PoseAdam)>,
    steps: u64,
    keyframes_mapped: usize,
    scene_scale: Option<f64>,
    rng: u64,
    carved_pending: usize,
}

/// `loss.keyframe_weight_memory`: the first call stores `w` (quantised to u8), later ones
/// lower `w` to the stored value where it is smaller.
fn remember_first_weight(w: &mut [f64], first: &mut Vec<u8>) {
    if first.len() != w.len() {
        *first = w
            .iter()
            .map(|&x| (x.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        return;
    }
    for (x, &f) in w.iter_mut().zip(first.iter()) {
        *x = x.min(f64::from(f) / 255.0);
    }
}

/// `camera` divided by `s`, pixel centres kept (u' = (u + ½)/s − ½).
pub fn downscaled_camera(camera: &PinholeCamera, s: usize) -> CoreResult<PinholeCamera> {
    let f = s as f64;
    let (w, h) = (camera.width / s as u32, camera.height / s as u32);
    PinholeCamera::new(
        camera.fx / f,
        camera.fy / f,
        (camera.cx + 0.5) / f - 0.5,
        (camera.cy + 0.5) / f - 0.5,
        w.max(1),
        h.max(1),
    )
}

/// Box-downscaled targets (module header, step 1) and the instance mask of `prior` sampled at
/// each output pixel's centre.
fn downscale(
    images: &KeyframeImages,
    prior: Option<&InstancePrior>,
    s: usize,
    with_mask: bool,
) -> (FrameTargets, Vec<u8>) {
    let (w, h) = (images.width / s, images.height / s);
    let mut t = FrameTargets {
        width: w,
        height: h,
        rgb: vec![[0.0; 3]; w * h],
        depth: vec![0.0; w * h],
        instance_mask: Vec::new(),
    };
    let mut gray = vec![0u8; w * h];
    let area = (s * s) as f32;
    for y in 0..h {
        for x in 0..w {
            let mut rgb = [0.0f32; 3];
            let mut g = 0.0f32;
            let (mut zsum, mut zmin, mut zmax, mut valid) = (0.0f32, f32::MAX, 0.0f32, 0usize);
            for dy in 0..s {
                for dx in 0..s {
                    let i = (y * s + dy) * images.width + x * s + dx;
                    for (k, c) in rgb.iter_mut().enumerate() {
                        *c += f32::from(images.rgb[3 * i + k]);
                    }
                    g += f32::from(images.gray[i]);
                    let z = images.depth[i];
                    if z > 0.0 && z.is_finite() {
                        zsum += z;
                        zmin = zmin.min(z);
                        zmax = zmax.max(z);
                        valid += 1;
                    }
                }
            }
            let o = y * w + x;
            t.rgb[o] = rgb.map(|c| c / area / 255.0);
            gray[o] = (g / area).round() as u8;
            if valid == s * s && zmax - zmin <= 0.05 {
                t.depth[o] = zsum / valid as f32;
            }
        }
    }
    if with_mask {
        if let Some(p) = prior {
            let half = (s as f32 - 1.0) * 0.5;
            t.instance_mask = (0..w * h)
                .map(|o| {
                    let uv = [(o % w * s) as f32 + half, (o / w * s) as f32 + half];
                    p.instance_at(uv).is_some()
                })
                .collect();
        }
    }
    (t, gray)
}

/// The map's Gaussians with their M: with `static_only`, the static map — M ≤ τ (`tau` from
/// the MP engine's last update), dynamic Gaussians left out; under the hard-mask comparator
/// every Gaussian, with M reported as 0 (M plays no part there).
pub fn static_gaussians(
    map: &SlamMap,
    tau: f32,
    weighting: StaticWeighting,
    static_only: bool,
) -> Gaussians {
    let hard_mask = weighting == StaticWeighting::HardMask;
    let p = map.gaussians.params();
    let c = map.gaussians.sh_coeffs();
    let m = map.gaussians.motion_prob();
    let mut out = Gaussians::default();
    for (i, &mi) in m.iter().enumerate() {
        if static_only && !hard_mask && mi > tau {
            continue;
        }
        out.means.push(p.means[i]);
        out.log_scales.push(p.log_scales[i]);
        out.quats.push(p.quats[i]);
        out.opacity_logits.push(p.opacity_logits[i]);
        out.sh.extend_from_slice(&p.sh[i * c..(i + 1) * c]);
        out.motion_prob.push(if hard_mask { 0.0 } else { mi });
    }
    out
}

impl MappingLoop {
    /// Heap bytes of the per-keyframe targets and edge samples it keeps (capacities).
    pub fn target_bytes(&self) -> usize {
        use crate::map::vec_bytes;
        self.targets
            .values()
            .map(|t| {
                vec_bytes(&t.targets.rgb)
                    + vec_bytes(&t.targets.depth)
                    + vec_bytes(&t.targets.instance_mask)
                    + vec_bytes(&t.edges.points)
                    + vec_bytes(&t.edges.sensor_depth)
                    + vec_bytes(&t.first_weight)
            })
            .sum()
    }

    /// Keyframes whose targets it keeps.
    pub fn target_keyframes(&self) -> usize {
        self.targets.len()
    }

    /// Free-space carving against keyframe `keyframe`'s sensor depth (module header, step 0):
    /// to be called once the keyframe is in the store and before its MP update, with `tau` of
    /// the last update, so that a person's Gaussians the depth now sees through are still
    /// labelled as they were when they were seen. Returns how many went; the next
    /// [`Self::on_keyframe`] reports them. A keyframe without images carves nothing.
    pub fn carve(
        &mut self,
        map: &mut SlamMap,
        camera: &PinholeCamera,
        keyframe: usize,
        tau: f32,
    ) -> CoreResult<usize> {
        let carved = carve_keyframe(map, camera, keyframe, tau, &self.config)?;
        self.carved_pending += carved;
        Ok(carved)
    }

    /// Validates the config and builds its rasteriser backend.
    pub fn new(config: MappingConfig) -> CoreResult<Self> {
        config.validate()?;
        let choice: BackendChoice = config.backend.parse()?;
        let rasterizer = create_rasterizer(choice)?;
        Ok(Self::with_rasterizer(config, rasterizer))
    }

    /// The loop's state, for a saved session (maps in key order, so equal states write
    /// equal bytes).
    pub fn state(&self) -> MappingLoopState {
        let mut targets: Vec<_> = self.targets.iter().map(|(&k, t)| (k, t.clone())).collect();
        targets.sort_by_key(|(k, _)| *k);
        let mut pose_adam: Vec<_> = self.pose_adam.iter().map(|(&k, a)| (k, *a)).collect();
        pose_adam.sort_by_key(|(k, _)| *k);
        MappingLoopState {
            config: self.config.clone(),
            targets,
            pose_adam,
            steps: self.steps,
            keyframes_mapped: self.keyframes_mapped,
            scene_scale: self.scene_scale,
            rng: self.rng,
            carved_pending: self.carved_pending,
        }
    }

    /// A loop continuing from `state` (its backend created as [`Self::new`] does).
    pub fn from_state(state: MappingLoopState) -> CoreResult<Self> {
        let mut mapping = Self::new(state.config)?;
        mapping.targets = state.targets.into_iter().collect();
        mapping.pose_adam = state.pose_adam.into_iter().collect();
        mapping.steps = state.steps;
        mapping.keyframes_mapped = state.keyframes_mapped;
        mapping.scene_scale = state.scene_scale;
        mapping.rng = state.rng;
        mapping.carved_pending = state.carved_pending;
        Ok(mapping)
    }

    /// As [`Self::new`] with a given rasteriser (tests, shared backends).
    pub fn with_rasterizer(config: MappingConfig, rasterizer: Box<dyn Rasterizer>) -> Self {
        let rng = config.seed ^ 0x006d_6170_7069_6e67;
        Self {
            config,
            rasterizer,
            options: RenderOptions::default(),
            targets: HashMap::new(),
            pose_adam: HashMap::new(),
            steps: 0,
            keyframes_mapped: 0,
            scene_scale: None,
            carved_pending: 0,
            rng,
        }
    }

    pub fn config(&self) -> &MappingConfig {
        &self.config
    }

    /// The rasteriser backend's name.
    pub fn backend(&self) -> &'static str {
        self.rasterizer.name()
    }

    /// The scene scale in use (None before the first keyframe).
    pub fn scene_scale(&self) -> Option<f64> {
        self.scene_scale
    }

    fn window(&mut self, map: &SlamMap, current: usize) -> Vec<usize> {
        let w = &self.config.window;
        let mut eligible: Vec<usize> = self.targets.keys().copied().collect();
        eligible.sort_unstable_by(|a, b| b.cmp(a));
        let mut window: Vec<usize> = Vec::new();
        if eligible.contains(&current) {
            window.push(current);
        }
        for &id in &eligible {
            if window.len() >= w.newest {
                break;
            }
            if !window.contains(&id) {
                window.push(id);
            }
        }
        let shared_with_current: std::collections::HashSet<u64> = map
            .keyframes
            .get(current)
            .map(|k| k.features.iter().filter_map(|f| f.point_id).collect())
            .unwrap_or_default();
        let mut older: Vec<(usize, usize)> = eligible
            .iter()
            .filter(|id| !window.contains(id))
            .map(|&id| {
                let shared = map.keyframes.get(id).map_or(0, |k| {
                    k.features
                        .iter()
                        .filter(|f| f.point_id.is_some_and(|p| shared_with_current.contains(&p)))
                        .count()
                });
                (shared, id)
            })
            .collect();
        older.sort_unstable_by(|a, b| b.cmp(a));
        for &(shared, id) in older.iter().take(w.covisible) {
            if shared > 0 {
                window.push(id);
            }
        }
        let mut rest: Vec<usize> = eligible
            .iter()
            .copied()
            .filter(|id| !window.contains(id))
            .collect();
        for _ in 0..w.random {
            if rest.is_empty() {
                break;
            }
            let k = (splitmix64(&mut self.rng) % rest.len() as u64) as usize;
            window.push(rest.swap_remove(k));
        }
        window
    }

    /// Maps keyframe `keyframe` of `map` (module header). `inconsistency` is its R_t; `tau`
    /// the MP engine's last τ (for the dynamic labels of densification). The same as
    /// [`Self::begin_keyframe`], [`Self::iterate`] until it returns false, then
    /// [`Self::finish_keyframe`] (the threaded system locks the map per iteration that way).
    pub fn on_keyframe(
        &mut self,
        map: &mut SlamMap,
        camera: &PinholeCamera,
        keyframe: usize,
        inconsistency: f64,
        tau: f32,
    ) -> CoreResult<MappingReport> {
        let mut job = self.begin_keyframe(map, camera, keyframe, inconsistency)?;
        while self.iterate(map, &mut job)? {}
        self.finish_keyframe(map, job, tau)
    }

    /// Steps 1–2 (module header) for keyframe `keyframe`: targets, window and working poses.
    pub fn begin_keyframe(
        &mut self,
        map: &SlamMap,
        camera: &PinholeCamera,
        keyframe: usize,
        inconsistency: f64,
    ) -> CoreResult<KeyframeJob> {
        let start = Instant::now();
        let s = self.config.downscale;
        let mapping_camera = downscaled_camera(camera, s)?;
        // 1. Targets of the new keyframe; drop those whose images the store released.
        let kf = map
            .keyframes
            .get(keyframe)
            .ok_or_else(|| CoreError::InvalidParameter {
                what: "mapping keyframe".into(),
                reason: format!("keyframe {keyframe} is not in the store"),
            })?;
        let images = kf
            .images
            .as_ref()
            .ok_or_else(|| CoreError::InvalidParameter {
                what: format!("mapping keyframe {keyframe}"),
                reason: "its images were already dropped by the retention rule".into(),
            })?;
        if (images.width, images.height) != (camera.width as usize, camera.height as usize) {
            return Err(CoreError::Shape {
                what: format!("keyframe {keyframe} images"),
                expected: format!("{}x{}", camera.height, camera.width),
                got: format!("{}x{}", images.height, images.width),
            });
        }
        let hard_mask = self.config.loss.weighting == StaticWeighting::HardMask;
        let (targets, gray) = downscale(images, kf.prior.as_ref(), s, hard_mask);
        if self.scene_scale.is_none() {
            let mut z: Vec<f32> = images.depth.iter().copied().filter(|&z| z > 0.0).collect();
            if !z.is_empty() {
                let mid = z.len() / 2;
                self.scene_scale =
                    Some(f64::from(*z.select_nth_unstable_by(mid, f32::total_cmp).1));
            }
        }
        let edges = EdgeSamples::from_images(
            &mapping_camera,
            &gray,
            &targets.depth,
            self.config.loss.canny_low,
            self.config.loss.canny_high,
        )?;
        self.targets.insert(
            keyframe,
            KeyframeTargets {
                targets,
                edges,
                first_weight: Vec::new(),
            },
        );
        self.targets
            .retain(|id, _| map.keyframes.get(*id).is_some_and(|k| k.images.is_some()));
        let scene_scale = self.scene_scale.unwrap_or(1.0);

        // 2. Window and working poses.
        let window = self.window(map, keyframe);
        let first_keyframe = map.keyframes.keyframes().first().map(|k| k.id);
        let poses: HashMap<usize, Pose> = window
            .iter()
            .filter_map(|&id| map.keyframes.get(id).map(|k| (id, k.camera_from_world)))
            .collect();
        let previous_means = map.gaussians.params().means.clone();
        let lambda_mp = match self.config.loss.mp_reliability {
            MpReliabilityRule::Scale => self.config.loss.mp * (1.0 - inconsistency.clamp(0.0, 1.0)),
            MpReliabilityRule::Constant => self.config.loss.mp,
        };
        let iterations = if map.gaussians.is_empty() || window.is_empty() {
            0
        } else {
            self.config.iterations
        };
        Ok(KeyframeJob {
            keyframe,
            start,
            mapping_camera,
            window,
            first_keyframe,
            poses,
            previous_means,
            rows_generation: map.row_generation(),
            lambda_mp,
            scene_scale,
            iterations,
            done: 0,
            sum: LossTerms::default(),
            iter_ms: 0.0,
        })
    }

    /// Step 3 (module header): one optimisation iteration of `job`; false (and nothing done)
    /// once its iterations are done. The map's Gaussians must be the ones `job` began with
    /// (only mapping and the MP loop change them).
    pub fn iterate(&mut self, map: &mut SlamMap, job: &mut KeyframeJob) -> CoreResult<bool> {
        let Some(plan) = self.plan_iteration(map, job)? else {
            return Ok(false);
        };
        let t = Instant::now();
        let camera = job.mapping_camera;
        let terms = self.step(
            map,
            &camera,
            plan.view,
            &mut job.poses,
            &job.previous_means,
            job.lambda_mp,
            job.scene_scale,
            plan.fixed,
        )?;
        job.sum.add(&terms);
        job.done += 1;
        job.iter_ms += t.elapsed().as_secs_f64() * 1e3;
        Ok(job.done < job.iterations)
    }

    /// The view and pose of `job`'s next iteration, None once its iterations are done.
    fn plan_iteration(&self, map: &SlamMap, job: &KeyframeJob) -> CoreResult<Option<Plan>> {
        if job.done >= job.iterations {
            return Ok(None);
        }
        if job.previous_means.len() != map.gaussians.len() {
            return Err(CoreError::InvalidParameter {
                what: format!("mapping keyframe {}", job.keyframe),
                reason: "the Gaussians changed between iterations".into(),
            });
        }
        let it = job.done;
        // Every other iteration on the new keyframe (its Gaussians are untrained), the rest
        // cycling through the window.
        let window = &job.window;
        let view = if it.is_multiple_of(2) || window.len() == 1 {
            window[0]
        } else {
            window[1 + (it / 2) % (window.len() - 1)]
        };
        Ok(Some(Plan {
            view,
            fixed: job.first_keyframe == Some(view),
        }))
    }

    /// The first half of [`Self::iterate`] for a runner that renders without holding the map:
    /// a copy of what `job`'s next iteration renders (the Gaussians with their M, the view's
    /// working pose and its neighbour's), None once the iterations are done. Render it with
    /// [`Self::render_iteration`] and hand the result to [`Self::apply_iteration`], which
    /// follows the rows if the Gaussian set changed meanwhile.
    pub fn snapshot_iteration(
        &self,
        map: &SlamMap,
        job: &KeyframeJob,
    ) -> CoreResult<Option<IterationInput>> {
        let Some(plan) = self.plan_iteration(map, job)? else {
            return Ok(None);
        };
        let start = Instant::now();
        let mut gaussians = map.gaussians.params().clone();
        gaussians.motion_prob = map.gaussians.motion_prob().to_vec();
        let pose = job.poses[&plan.view];
        let neighbour = self
            .neighbour(plan.view)
            .and_then(|id| neighbour_pose(&job.poses, map, id).map(|p| (id, p)));
        Ok(Some(IterationInput {
            plan,
            gaussians,
            pose,
            neighbour,
            start,
            generation: map.row_generation(),
        }))
    }

    /// The render, losses and backward pass of a snapshot (no map needed).
    pub fn render_iteration(
        &mut self,
        input: IterationInput,
        job: &KeyframeJob,
    ) -> CoreResult<IterationGradients> {
        let camera = job.mapping_camera;
        let gradients = self.gradients(
            &input.gaussians,
            &camera,
            input.plan.view,
            &input.pose,
            input.neighbour,
        )?;
        Ok(IterationGradients {
            plan: input.plan,
            pose: input.pose,
            gradients,
            start: input.start,
            gaussians: input.gaussians.len(),
            generation: input.generation,
        })
    }

    /// The last half of [`Self::iterate`]: L_MP, the densification statistics and the Adam
    /// steps of a rendered snapshot, on the map's current parameters. When the Gaussian set
    /// changed since the snapshot, its gradients follow the rows to where they are now
    /// ([`SlamMap::rows_since`]; rows added since get none, and the job takes the current
    /// means as its L_MP reference). Returns whether iterations remain, or None (nothing done)
    /// when the map no longer knows where the snapshot's rows went.
    pub fn apply_iteration(
        &mut self,
        map: &mut SlamMap,
        job: &mut KeyframeJob,
        mut rendered: IterationGradients,
    ) -> CoreResult<Option<bool>> {
        let n = map.gaussians.len();
        if rendered.generation != map.row_generation() || rendered.gaussians != n {
            let Some(rows) = map.rows_since(rendered.generation, rendered.gaussians) else {
                return Ok(None);
            };
            rendered
                .gradients
                .remap_rows(&rows, n, map.gaussians.sh_coeffs());
            job.rebase(map);
        }
        if job.previous_means.len() != n {
            return Err(CoreError::InvalidParameter {
                what: format!("mapping keyframe {}", job.keyframe),
                reason: "the Gaussians changed between iterations".into(),
            });
        }
        let camera = job.mapping_camera;
        let terms = self.apply(
            map,
            &camera,
            rendered.plan.view,
            &rendered.pose,
            rendered.gradients,
            &mut job.poses,
            &job.previous_means,
            job.lambda_mp,
            job.scene_scale,
            rendered.plan.fixed,
        )?;
        job.sum.add(&terms);
        job.done += 1;
        job.iter_ms += rendered.start.elapsed().as_secs_f64() * 1e3;
        Ok(Some(job.done < job.iterations))
    }

    /// Steps 4–5 (module header) after `job`'s iterations (those done so far: a job may stop
    /// early, [`KeyframeJob::stop`]).
    pub fn finish_keyframe(
        &mut self,
        map: &mut SlamMap,
        job: KeyframeJob,
        tau: f32,
    ) -> CoreResult<MappingReport> {
        let KeyframeJob {
            keyframe,
            start,
            window,
            poses,
            done: iterations,
            mut sum,
            iter_ms,
            scene_scale,
            ..
        } = job;
        sum.average(iterations);
        // 4. Pose write-back.
        let mut max_update = 0.0f64;
        if self.config.refine_poses {
            // All or nothing, in window order: a non-finite pose leaves the store untouched.
            let refined: Vec<(usize, Pose)> = window
                .iter()
                .filter_map(|id| poses.get(id).map(|p| (*id, *p)))
                .collect();
            if let Some((id, _)) = refined
                .iter()
                .find(|(_, p)| p.to_homogeneous().iter().any(|v| !v.is_finite()))
            {
                return Err(CoreError::NonFinite {
                    what: format!("refined pose of keyframe {id}"),
                    index: 0,
                });
            }
            for (id, pose) in refined {
                if let Some(k) = map.keyframes.get(id) {
                    let moved = (k.centre_world() - pose.inverse().translation.vector).norm();
                    max_update = max_update.max(moved);
                }
                map.keyframes.set_pose(id, pose)?;
            }
        }
        // Pose moments of keyframes no longer mapped go with their targets.
        let targets = &self.targets;
        self.pose_adam.retain(|id, _| targets.contains_key(id));

        // 5. Densify / prune, reorder (carving ran before the keyframe's MP update).
        let carved = std::mem::take(&mut self.carved_pending);
        self.keyframes_mapped += 1;
        let every = self.config.densify.every_keyframes;
        let densify = if every > 0 && self.keyframes_mapped.is_multiple_of(every) {
            let dynamic: Vec<bool> = match self.config.loss.weighting {
                StaticWeighting::HardMask => vec![false; map.gaussians.len()],
                _ => map
                    .gaussians
                    .motion_prob()
                    .iter()
                    .map(|&m| m > tau)
                    .collect(),
            };
            Some(densify_and_prune(
                map,
                &self.config.densify,
                scene_scale,
                &dynamic,
                &mut self.rng,
            )?)
        } else {
            None
        };
        let reorder = self.config.reorder_every_keyframes;
        if reorder > 0 && self.keyframes_mapped.is_multiple_of(reorder) {
            map.reorder_gaussians()?;
        }
        Ok(MappingReport {
            keyframe,
            iterations,
            window,
            loss: sum,
            densify,
            carved,
            gaussians: map.gaussians.len(),
            max_pose_update_m: max_update,
            ms: start.elapsed().as_secs_f64() * 1e3,
            ms_per_iteration: if iterations > 0 {
                iter_ms / iterations as f64
            } else {
                0.0
            },
        })
    }

    /// The closing refinement (SPEC, Mapping; MonoGS's final colour refinement):
    /// `iterations` steps cycling in id order through every mapped keyframe that still holds
    /// images, Gaussians only (poses stay as the store has them), λ3 as configured against the
    /// means at the start, no densification (its views still add to the densification
    /// statistics, as every rendered view does). Returns what it did as a [`MappingReport`] whose
    /// `keyframe` is the newest refined one.
    pub fn refine(
        &mut self,
        map: &mut SlamMap,
        camera: &PinholeCamera,
        iterations: usize,
    ) -> CoreResult<MappingReport> {
        let start = Instant::now();
        let mapping_camera = downscaled_camera(camera, self.config.downscale)?;
        self.targets
            .retain(|id, _| map.keyframes.get(*id).is_some_and(|k| k.images.is_some()));
        let mut views: Vec<usize> = self.targets.keys().copied().collect();
        views.sort_unstable();
        let iterations = if map.gaussians.is_empty() || views.is_empty() {
            0
        } else {
            iterations
        };
        let mut poses: HashMap<usize, Pose> = views
            .iter()
            .filter_map(|&id| map.keyframes.get(id).map(|k| (id, k.camera_from_world)))
            .collect();
        let previous_means = map.gaussians.params().means.clone();
        let scene_scale = self.scene_scale.unwrap_or(1.0);
        let lambda_mp = self.config.loss.mp;
        let mut sum = LossTerms::default();
        for it in 0..iterations {
            let terms = self.step(
                map,
                &mapping_camera,
                views[it % views.len()],
                &mut poses,
                &previous_means,
                lambda_mp,
                scene_scale,
                true,
            )?;
            sum.add(&terms);
        }
        let ms = start.elapsed().as_secs_f64() * 1e3;
        sum.average(iterations);
        Ok(MappingReport {
            keyframe: views.last().copied().unwrap_or(0),
            iterations,
            window: views.into_iter().rev().collect(),
            loss: sum,
            densify: None,
            carved: 0,
            gaussians: map.gaussians.len(),
            max_pose_update_m: 0.0,
            ms,
            ms_per_iteration: if iterations > 0 {
                ms / iterations as f64
            } else {
                0.0
            },
        })
    }

    /// The adjacent keyframe in time with targets (L_edge's frame i).
    fn neighbour(&self, view: usize) -> Option<usize> {
        self.targets
            .keys()
            .copied()
            .filter(|&id| id < view)
            .max()
            .or_else(|| self.targets.keys().copied().filter(|&id| id > view).min())
    }

    /// One optimisation step on `view` (module header, step 3).
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        map: &mut SlamMap,
        camera: &PinholeCamera,
        view: usize,
        poses: &mut HashMap<usize, Pose>,
        previous_means: &[[f32; 3]],
        lambda_mp: f64,
        scene_scale: f64,
        fixed: bool,
    ) -> CoreResult<LossTerms> {
        let pose = poses[&view];
        let neighbour = self
            .neighbour(view)
            .and_then(|id| neighbour_pose(poses, map, id).map(|p| (id, p)));
        let gradients = map
            .gaussians
            .with_render_view(|g| self.gradients(g, camera, view, &pose, neighbour))?;
        self.apply(
            map,
            camera,
            view,
            &pose,
            gradients,
            poses,
            previous_means,
            lambda_mp,
            scene_scale,
            fixed,
        )
    }

    /// Render → L_pho + L_depth (+ L_edge against `neighbour`, the adjacent keyframe and its
    /// working pose) → backward, on `gaussians` (M in their `motion_prob`) seen from `pose`.
    fn gradients(
        &mut self,
        gaussians: &Gaussians,
        camera: &PinholeCamera,
        view: usize,
        pose: &Pose,
        neighbour: Option<(usize, Pose)>,
    ) -> CoreResult<Gradients> {
        let render_camera = RenderCamera::new(*camera, *pose);
        let remember = self.config.loss.weighting == StaticWeighting::Mp
            && self.config.loss.keyframe_weight_memory;
        let mut first_weight = self
            .targets
            .get_mut(&view)
            .map(|t| std::mem::take(&mut t.first_weight))
            .unwrap_or_default();
        let loss_cfg = &self.config.loss;
        let rasterizer = &mut self.rasterizer;
        let options = &self.options;
        let targets = &self.targets;
        let rendered = (|| {
            let target = targets
                .get(&view)
                .ok_or_else(|| CoreError::InvalidParameter {
                    what: "mapping view".into(),
                    reason: format!("keyframe {view} has no targets"),
                })?;
            let render = rasterizer.forward(gaussians, &render_camera, options)?;
            let mut w = pixel_weights(&render, &target.targets, loss_cfg.weighting);
            if remember {
                remember_first_weight(&mut w, &mut first_weight);
            }
            let mut out = OutputGrads::<f32>::default();
            let (pho, depth, depth_pixels) = photometric_and_depth(
                &render,
                &target.targets,
                &w,
                loss_cfg.depth_min_alpha,
                loss_cfg.pho,
                loss_cfg.depth,
                &mut out,
            )?;
            let mut terms = LossTerms {
                pho,
                depth,
                depth_pixels,
                ..LossTerms::default()
            };
            if let Some((i, pose_i)) = neighbour {
                if loss_cfg.edge > 0.0 {
                    let j_from_i = *pose * pose_i.inverse();
                    let (edge, samples) = edge_loss(
                        &render,
                        camera,
                        &j_from_i,
                        &targets[&i].edges,
                        &w,
                        loss_cfg.edge_depth,
                        loss_cfg.edge_normalisation,
                        loss_cfg.edge_huber_m,
                        loss_cfg.depth_min_alpha,
                        loss_cfg.edge,
                        &mut out,
                    )?;
                    terms.edge = edge;
                    terms.edge_samples = samples;
                }
            }
            let grads = rasterizer.backward(gaussians, &render_camera, options, &out)?;
            Ok::<_, CoreError>(Gradients {
                render,
                grads,
                terms,
            })
        })();
        // Put the memory back before any error leaves: a reset would make the next render
        // the "first" one, after the keyframe's people may have been carved.
        if let Some(t) = self.targets.get_mut(&view) {
            t.first_weight = first_weight;
        }
        rendered
    }

    /// L_MP on the map's means, the densification statistics and the Adam steps of one
    /// view's [`Gradients`].
    #[allow(clippy::too_many_arguments)]
    fn apply(
        &mut self,
        map: &mut SlamMap,
        camera: &PinholeCamera,
        view: usize,
        pose: &Pose,
        gradients: Gradients,
        poses: &mut HashMap<usize, Pose>,
        previous_means: &[[f32; 3]],
        lambda_mp: f64,
        scene_scale: f64,
        fixed: bool,
    ) -> CoreResult<LossTerms> {
        let cfg = &self.config;
        let loss_cfg = &cfg.loss;
        let Gradients {
            render,
            mut grads,
            mut terms,
        } = gradients;
        terms.mp = motion_regulariser(
            &map.gaussians.params().means,
            previous_means,
            map.gaussians.motion_prob(),
            lambda_mp,
            &mut grads.means,
        )?;
        terms.total = loss_cfg.pho * terms.pho
            + loss_cfg.depth * terms.depth
            + lambda_mp * terms.mp
            + loss_cfg.edge * terms.edge;
        accumulate_view(map, camera, pose, &render, &grads)?;
        // Sparse Adam over the Gaussians this view rendered. A Gaussian out of view keeps its
        // parameters and moments: stepping it on L_MP's gradient alone would let its stale
        // first moments drive every group (colour, opacity, scale) with no image behind them,
        // and Adam's normalisation makes even L_MP's 1/N-sized gradient a full-size step.
        self.steps += 1;
        let t = self.steps;
        let lr = &cfg.lr;
        let h = AdamHyper {
            beta1: lr.beta1,
            beta2: lr.beta2,
            epsilon: lr.epsilon,
        };
        let n = map.gaussians.len();
        let active: Vec<bool> = (0..n).map(|i| render.gaussian_weight[i] > 0.0).collect();
        let c = map.gaussians.sh_coeffs();
        let mut sh_lr = vec![lr.sh_dc / lr.sh_rest_divisor; 3 * c];
        sh_lr[..3].fill(lr.sh_dc);
        let means_lr = [lr.means * scene_scale; 3];
        let (params, moments) = map.gaussians.params_and_moments_mut();
        step_rows(
            params.means.as_flattened_mut(),
            grads.means.as_flattened(),
            &mut moments.means,
            &active,
            &means_lr,
            &h,
            t,
        );
        step_rows(
            params.log_scales.as_flattened_mut(),
            grads.log_scales.as_flattened(),
            &mut moments.log_scales,
            &active,
            &[lr.log_scale; 3],
            &h,
            t,
        );
        step_rows(
            params.quats.as_flattened_mut(),
            grads.quats.as_flattened(),
            &mut moments.quats,
            &active,
            &[lr.rotation; 4],
            &h,
            t,
        );
        step_rows(
            &mut params.opacity_logits,
            &grads.opacity_logits,
            &mut moments.opacity_logits,
            &active,
            &[lr.opacity],
            &h,
            t,
        );
        step_rows(
            params.sh.as_flattened_mut(),
            grads.sh.as_flattened(),
            &mut moments.sh,
            &active,
            &sh_lr,
            &h,
            t,
        );
        // Keep parameters inside the rasteriser's accepted ranges.
        let max_log = LOG_SCALE_MAX as f32;
        for s in params.log_scales.iter_mut() {
            for v in s.iter_mut() {
                *v = v.min(max_log).max(-30.0);
            }
        }
        for q in params.quats.iter_mut() {
            let norm = q.iter().map(|v| v * v).sum::<f32>().sqrt();
            if norm > 1e-6 && norm.is_finite() {
                q.iter_mut().for_each(|v| *v /= norm);
            } else {
                *q = [1.0, 0.0, 0.0, 0.0];
            }
        }
        for o in params.opacity_logits.iter_mut() {
            *o = o.clamp(-20.0, 20.0);
        }
        if cfg.refine_poses && !fixed {
            let g = grads.pose.map(f64::from);
            let rates = [
                lr.pose_translation,
                lr.pose_translation,
                lr.pose_translation,
                lr.pose_rotation,
                lr.pose_rotation,
                lr.pose_rotation,
            ];
            let state = self.pose_adam.entry(view).or_default();
            let updated = state.step(pose, &g, &rates, &h);
            poses.insert(view, updated);
        }
        Ok(terms)
    }
}

/// The view of an iteration and whether its pose is held fixed.
#[derive(Debug, Clone, Copy)]
struct Plan {
    view: usize,
    fixed: bool,
}

/// What one view's render gives the update: the render (for the densification statistics),
/// the parameter and pose gradients, the image losses.
struct Gradients {
    render: RenderOutput,
    grads: ParamGrads,
    terms: LossTerms,
}

impl Gradients {
    /// Moves every per-Gaussian value to row `rows[i]` of a set of `n` Gaussians with
    /// `coeffs` SH coefficients each; rows nothing maps to get zeros (no gradient, no weight).
    fn remap_rows(&mut self, rows: &[Option<u32>], n: usize, coeffs: usize) {
        fn moved<T: Copy + Default>(v: &[T], rows: &[Option<u32>], n: usize, k: usize) -> Vec<T> {
            let mut out = vec![T::default(); n * k];
            for (i, r) in rows.iter().enumerate() {
                if let Some(j) = r.map(|j| j as usize).filter(|&j| j < n) {
                    if (i + 1) * k <= v.len() {
                        out[j * k..(j + 1) * k].copy_from_slice(&v[i * k..(i + 1) * k]);
                    }
                }
            }
            out
        }
        let g = &mut self.grads;
        g.means = moved(&g.means, rows, n, 1);
        g.log_scales = moved(&g.log_scales, rows, n, 1);
        g.quats = moved(&g.quats, rows, n, 1);
        g.opacity_logits = moved(&g.opacity_logits, rows, n, 1);
        g.sh = moved(&g.sh, rows, n, coeffs);
        g.means2d = moved(&g.means2d, rows, n, 1);
        self.render.gaussian_weight = moved(&self.render.gaussian_weight, rows, n, 1);
        // Per-pixel contributor ids would point at old rows; the update does not read them.
        self.render.contributors.clear();
    }
}

/// A mapping iteration's inputs copied from the map ([`MappingLoop::snapshot_iteration`]).
pub struct IterationInput {
    plan: Plan,
    gaussians: Gaussians,
    pose: Pose,
    neighbour: Option<(usize, Pose)>,
    start: Instant,
    /// [`SlamMap::row_generation`] of the copy.
    generation: u64,
}

/// A rendered snapshot waiting for its update ([`MappingLoop::apply_iteration`]).
pub struct IterationGradients {
    plan: Plan,
    pose: Pose,
    gradients: Gradients,
    start: Instant,
    /// The snapshot's Gaussian count and row generation.
    gaussians: usize,
    generation: u64,
}

/// Keyframe `id`'s working pose, else the store's.
fn neighbour_pose(poses: &HashMap<usize, Pose>, map: &SlamMap, id: usize) -> Option<Pose> {
    poses
        .get(&id)
        .copied()
        .or_else(|| map.keyframes.get(id).map(|k| k.camera_from_world))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::se3;
    use crate::map::MapConfig;
    use crate::mapping::losses::{photometric_and_depth, pixel_weights};
    use crate::mp::MpConfig;
    use crate::pipeline::MpLoop;
    use crate::raster::CpuRasterizer;
    use crate::tracking::test_scene::{render, small_camera, small_path};
    use crate::tracking::{FrameInput, Tracker, TrackingConfig};
    use nalgebra::Vector6;

    fn camera() -> PinholeCamera {
        small_camera().unwrap()
    }

    fn path(i: usize) -> Pose {
        small_path(i)
    }

    /// L_pho + L_depth of the map at a keyframe's store pose against its own images.
    fn view_loss(map: &mut SlamMap, cam: &PinholeCamera, id: usize) -> f64 {
        let kf = map.keyframes.get(id).unwrap();
        let images = kf.images.clone().unwrap();
        let pose = kf.camera_from_world;
        let (t, _) = downscale(&images, None, 1, false);
        let out = map
            .gaussians
            .render(
                &mut CpuRasterizer::new(),
                &RenderCamera::new(*cam, pose),
                &RenderOptions::default(),
            )
            .unwrap();
        let w = pixel_weights(&out, &t, StaticWeighting::None);
        let (pho, depth, _) =
            photometric_and_depth(&out, &t, &w, 0.5, 0.9, 0.1, &mut OutputGrads::default())
                .unwrap();
        0.9 * pho + 0.1 * depth
    }

    /// Tracks `frames` frames at known poses, running the MP loop and `mapping` at keyframes;
    /// returns the keyframe ids.
    fn run(
        map: &mut SlamMap,
        mapping: &mut MappingLoop,
        frames: std::ops::Range<usize>,
        tracker: &mut Tracker,
        mp_loop: &mut MpLoop,
    ) -> Vec<usize> {
        let mut ids = Vec::new();
        for i in frames {
            let r = render(tracker.camera(), &path(i), None);
            let mut input = FrameInput::new(i as f64 / 30.0, &r.rgb, &r.depth);
            input.known_camera_from_world = Some(path(i));
            let res = tracker.track(map, &input).unwrap();
            assert_eq!(res.camera_from_world, path(i), "the known pose is kept");
            if let Some(packet) = res.keyframe {
                mapping
                    .carve(map, tracker.camera(), packet.keyframe, 0.5)
                    .unwrap();
                let rep = mp_loop.on_keyframe(map, tracker.camera(), &packet).unwrap();
                mapping
                    .on_keyframe(map, tracker.camera(), packet.keyframe, 0.0, rep.update.tau)
                    .unwrap();
                ids.push(packet.keyframe);
            }
        }
        ids
    }

    #[test]
    fn a_keyframe_remembers_the_weight_of_its_first_render() {
        let mut first = Vec::new();
        let mut w = vec![0.0, 0.5, 1.0, 0.2];
        remember_first_weight(&mut w, &mut first);
        assert_eq!(first, [0, 128, 255, 51]);
        assert_eq!(
            w,
            [0.0, 0.5, 1.0, 0.2],
            "the first render's w is used as it is"
        );
        // Later: a person's pixel (0) whose Gaussians went stays down; a rise elsewhere is
        // capped at the first value, a fall is taken.
        let mut later = vec![1.0, 1.0, 0.3, 0.9];
        remember_first_weight(&mut later, &mut first);
        let expected = [0.0, 128.0 / 255.0, 0.3, 51.0 / 255.0];
        for (a, b) in later.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "{later:?}");
        }
        assert_eq!(first, [0, 128, 255, 51], "only the first render is stored");
        // A view whose size changed starts again.
        let mut other = vec![0.4; 2];
        remember_first_weight(&mut other, &mut first);
        assert_eq!(first, [102, 102]);
    }

    #[test]
    fn mapping_lowers_the_loss_refines_a_perturbed_pose_and_holds_the_budget() {
        let cam = camera();
        let mut map = SlamMap::new(MapConfig {
            max_gaussians: 2500,
            ..MapConfig::default()
        })
        .unwrap();
        let mut tracker = Tracker::new(cam, TrackingConfig::default()).unwrap();
        let mut mp_loop = MpLoop::new(MpConfig::default(), Box::new(CpuRasterizer::new())).unwrap();
        let config = MappingConfig {
            iterations: 0,
            downscale: 1,
            ..MappingConfig::default()
        };
        let mut idle = MappingLoop::with_rasterizer(config.clone(), Box::new(CpuRasterizer::new()));
        // Keyframe 0 inserted, not optimised: its loss, then after 30 iterations.
        run(&mut map, &mut idle, 0..1, &mut tracker, &mut mp_loop);
        let before = view_loss(&mut map, &cam, 0);
        let mut mapping = MappingLoop::with_rasterizer(
            MappingConfig {
                iterations: 30,
                ..config
            },
            Box::new(CpuRasterizer::new()),
        );
        let first_pose = map.keyframes.get(0).unwrap().camera_from_world;
        mapping.on_keyframe(&mut map, &cam, 0, 0.0, 0.5).unwrap();
        let after = view_loss(&mut map, &cam, 0);
        assert!(after < 0.8 * before, "loss {before} → {after}");
        assert_eq!(
            map.keyframes.get(0).unwrap().camera_from_world,
            first_pose,
            "first fixed"
        );
        // More keyframes; the budget holds.
        let ids = run(&mut map, &mut mapping, 1..12, &mut tracker, &mut mp_loop);
        assert!(ids.len() >= 2, "keyframes {ids:?}");
        assert!(map.gaussians.len() <= 2500);
        assert!(map.gaussians.densify_stats().contribution.len() == map.gaussians.len());
        // A keyframe pose pushed 1.5 cm off is pulled back by the joint refinement.
        let id = *ids.last().unwrap();
        let truth = map.keyframes.get(id).unwrap().camera_from_world;
        let off = se3::exp(&Vector6::new(0.015, 0.0, 0.0, 0.0, 0.0, 0.0)) * truth;
        map.keyframes.set_pose(id, off).unwrap();
        // Pose error as image misalignment: mean reprojection offset of the Gaussian means
        // between the true and the stored pose (translation and rotation trade off in it).
        let error = |map: &SlamMap| {
            let est = map.keyframes.get(id).unwrap().camera_from_world;
            let (mut sum, mut n) = (0.0, 0usize);
            for m in &map.gaussians.params().means {
                let p = nalgebra::Point3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
                if let (Some(a), Some(b)) = (
                    cam.project(&(truth * p).coords),
                    cam.project(&(est * p).coords),
                ) {
                    sum += (a - b).norm();
                    n += 1;
                }
            }
            sum / n.max(1) as f64
        };
        let e0 = error(&map);
        // The window's other keyframes hold the Gaussians where they are.
        let mut refine = MappingLoop::with_rasterizer(
            MappingConfig {
                iterations: 80,
                downscale: 1,
                ..MappingConfig::default()
            },
            Box::new(CpuRasterizer::new()),
        );
        refine.on_keyframe(&mut map, &cam, id, 0.0, 0.5).unwrap();
        let e1 = error(&map);
        assert!(e1 < 0.5 * e0, "pose misalignment {e0} → {e1} px");
    }

    /// A map of a few keyframes (mapped with 2 iterations each), its mapping loop and the
    /// newest keyframe.
    fn mapped_scene() -> (SlamMap, MappingLoop, usize) {
        let cam = camera();
        let mut map = SlamMap::new(MapConfig::default()).unwrap();
        let mut tracker = Tracker::new(cam, TrackingConfig::default()).unwrap();
        let mut mp_loop = MpLoop::new(MpConfig::default(), Box::new(CpuRasterizer::new())).unwrap();
        let config = MappingConfig {
            iterations: 2,
            downscale: 1,
            ..MappingConfig::default()
        };
        let mut mapping = MappingLoop::with_rasterizer(config, Box::new(CpuRasterizer::new()));
        let ids = run(&mut map, &mut mapping, 0..12, &mut tracker, &mut mp_loop);
        assert!(ids.len() >= 2, "keyframes {ids:?}");
        (map, mapping, *ids.last().unwrap())
    }

    /// The same map and mapping state twice, each with a job begun on `keyframe`.
    fn twins() -> [(SlamMap, MappingLoop, KeyframeJob); 2] {
        let (mut map, mapping, id) = mapped_scene();
        map.keep_row_log(true);
        let twin = MappingLoop::from_state(mapping.state()).unwrap();
        [(map.clone(), mapping), (map, twin)].map(|(map, mut mapping)| {
            let job = mapping.begin_keyframe(&map, &camera(), id, 0.0).unwrap();
            (map, mapping, job)
        })
    }

    fn rows(map: &SlamMap) -> Vec<String> {
        let p = map.gaussians.params();
        (0..map.gaussians.len())
            .map(|i| {
                format!(
                    "{:?} {:?} {:?} {:?} {:?}",
                    p.means[i], p.log_scales[i], p.quats[i], p.opacity_logits[i], p.sh[i]
                )
            })
            .collect()
    }

    #[test]
    fn a_snapshot_rendered_apart_and_applied_equals_the_iteration_in_place() {
        let [(mut map_a, mut loop_a, mut job_a), (mut map_b, mut loop_b, mut job_b)] = twins();
        assert_eq!(job_a.window, job_b.window);
        for _ in 0..2 {
            loop_a.iterate(&mut map_a, &mut job_a).unwrap();
            let input = loop_b.snapshot_iteration(&map_b, &job_b).unwrap().unwrap();
            let rendered = loop_b.render_iteration(input, &job_b).unwrap();
            assert!(loop_b
                .apply_iteration(&mut map_b, &mut job_b, rendered)
                .unwrap()
                .is_some());
        }
        assert_eq!(rows(&map_a), rows(&map_b), "bit-identical parameters");
        assert_eq!(job_a.done(), job_b.done());
        assert!(
            loop_b.snapshot_iteration(&map_b, &job_b).unwrap().is_none(),
            "the job's two iterations are done"
        );
    }

    #[test]
    fn an_update_landing_after_carving_and_seeding_moves_each_gaussian_as_before_them() {
        let [(mut before, mut loop_a, mut job_a), (mut after, mut loop_b, mut job_b)] = twins();
        let n = before.gaussians.len();
        assert!(n > 20, "{n} Gaussians");
        let keep: Vec<bool> = (0..n).map(|i| i % 3 != 1).collect();
        // Truth: the update applied at once, then every third Gaussian dropped.
        let input = loop_a.snapshot_iteration(&before, &job_a).unwrap().unwrap();
        let rendered = loop_a.render_iteration(input, &job_a).unwrap();
        loop_a
            .apply_iteration(&mut before, &mut job_a, rendered)
            .unwrap()
            .unwrap();
        before.retain_gaussians(&keep).unwrap();
        let survivors = rows(&before);
        // The same render landing after the drop and five Gaussians appended.
        let input = loop_b.snapshot_iteration(&after, &job_b).unwrap().unwrap();
        let rendered = loop_b.render_iteration(input, &job_b).unwrap();
        after.retain_gaussians(&keep).unwrap();
        let kept = after.gaussians.len();
        let p = after.gaussians.params();
        let extra = Gaussians {
            means: p.means[..5]
                .iter()
                .map(|m| [m[0] + 0.01, m[1], m[2]])
                .collect(),
            log_scales: p.log_scales[..5].to_vec(),
            quats: p.quats[..5].to_vec(),
            opacity_logits: p.opacity_logits[..5].to_vec(),
            sh: p.sh[..5].to_vec(),
            motion_prob: vec![0.1; 5],
        };
        let origin = vec![
            crate::map::GaussianOrigin {
                keyframe: 0,
                pixel: [0, 0],
            };
            5
        ];
        after.gaussians.extend(extra.clone(), &origin).unwrap();
        assert!(loop_b
            .apply_iteration(&mut after, &mut job_b, rendered)
            .unwrap()
            .is_some());
        let now = rows(&after);
        assert_eq!(now.len(), kept + 5);
        assert_eq!(
            &now[..kept],
            &survivors[..],
            "survivors moved as if before the change"
        );
        let p = after.gaussians.params();
        assert_eq!(
            &p.means[kept..],
            &extra.means[..],
            "appended rows untouched"
        );
        assert_eq!(&p.sh[kept..], &extra.sh[..]);
        // A render older than the map's row log cannot land.
        let input = loop_b.snapshot_iteration(&after, &job_b).unwrap().unwrap();
        let rendered = loop_b.render_iteration(input, &job_b).unwrap();
        for _ in 0..9 {
            after.reorder_gaussians().unwrap();
        }
        assert!(loop_b
            .apply_iteration(&mut after, &mut job_b, rendered)
            .unwrap()
            .is_none());
    }

    #[test]
    fn closing_refinement_lowers_every_retained_view_loss_and_keeps_poses() {
        let cam = camera();
        let mut map = SlamMap::new(MapConfig::default()).unwrap();
        let mut tracker = Tracker::new(cam, TrackingConfig::default()).unwrap();
        let mut mp_loop = MpLoop::new(MpConfig::default(), Box::new(CpuRasterizer::new())).unwrap();
        let mut mapping = MappingLoop::with_rasterizer(
            MappingConfig {
                iterations: 4,
                ..MappingConfig::default()
            },
            Box::new(CpuRasterizer::new()),
        );
        let ids = run(&mut map, &mut mapping, 0..12, &mut tracker, &mut mp_loop);
        assert!(ids.len() >= 2, "keyframes {ids:?}");
        let poses: Vec<Pose> = ids
            .iter()
            .map(|&id| map.keyframes.get(id).unwrap().camera_from_world)
            .collect();
        let before: Vec<f64> = ids
            .iter()
            .map(|&id| view_loss(&mut map, &cam, id))
            .collect();
        let count = map.gaussians.len();
        let report = mapping.refine(&mut map, &cam, 20 * ids.len()).unwrap();
        assert_eq!(report.iterations, 20 * ids.len());
        assert_eq!(
            report.window.len(),
            ids.len(),
            "every keyframe holding images"
        );
        assert_eq!(map.gaussians.len(), count, "no densification");
        for (k, &id) in ids.iter().enumerate() {
            let after = view_loss(&mut map, &cam, id);
            assert!(after < before[k], "keyframe {id}: {} → {after}", before[k]);
            assert_eq!(map.keyframes.get(id).unwrap().camera_from_world, poses[k]);
        }
        assert_eq!(mapping.refine(&mut map, &cam, 0).unwrap().iterations, 0);
    }
}
