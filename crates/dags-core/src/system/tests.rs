//! The system against the serial pipeline (a second driver of the same stages), repeated
//! runs, the concurrent runner and its failure paths.

use super::*;
use crate::geometry::camera::PinholeCamera;
use crate::map::MapConfig;
use crate::mapping::MappingConfig;
use crate::mp::{InstanceInfo, InstancePrior, MpConfig};
use crate::tracking::test_scene::{render, small_camera, small_path, Actor};
use crate::tracking::{FrameInput, TrackingConfig};
use nalgebra::Vector3;

fn camera() -> PinholeCamera {
    small_camera().unwrap()
}

fn actor() -> Actor {
    Actor {
        min: Vector3::new(-0.3, -0.4, 1.8),
        max: Vector3::new(0.1, 0.4, 2.1),
    }
}

fn frame(i: usize) -> FrameData {
    let r = render(&camera(), &small_path(i), Some(&actor()));
    FrameData {
        index: i,
        timestamp: i as f64 / 30.0,
        rgb: r.rgb,
        depth: r.depth,
        known_camera_from_world: None,
    }
}

fn pipeline() -> SlamPipeline {
    let mapping = MappingConfig {
        iterations: 4,
        ..MappingConfig::default()
    };
    SlamPipeline::new(
        camera(),
        TrackingConfig::default(),
        MapConfig::default(),
        MpConfig::default(),
        Some(mapping),
    )
    .unwrap()
}

/// The actor's mask as a person (class 0), computed from the scene; fails or panics on
/// request.
struct ActorSegmenter {
    calls: Vec<usize>,
    fail_at: Option<usize>,
    panic: bool,
}

impl ActorSegmenter {
    fn new() -> Self {
        Self {
            calls: Vec::new(),
            fail_at: None,
            panic: false,
        }
    }
}

fn actor_prior(i: usize) -> InstancePrior {
    let cam = camera();
    let r = render(&cam, &small_path(i), Some(&actor()));
    let ids: Vec<u16> = r.actor_mask.iter().map(|&m| u16::from(m)).collect();
    let info = InstanceInfo {
        class_id: 0,
        confidence: 0.9,
    };
    InstancePrior::new(cam.width as usize, cam.height as usize, &ids, &[(1, info)]).unwrap()
}

impl Segmenter for ActorSegmenter {
    fn segment(&mut self, request: &SegmentationRequest<'_>) -> CoreResult<InstancePrior> {
        self.calls.push(request.frame_index);
        if self.panic {
            panic!("segmenter exploded");
        }
        if self.fail_at == Some(request.frame_index) {
            return Err(CoreError::FileFormat {
                path: format!("masks/{}.png", request.frame_index),
                reason: "corrupt".into(),
            });
        }
        Ok(actor_prior(request.frame_index))
    }
}

struct Run {
    poses: Vec<Pose>,
    failed: Vec<usize>,
    mapped: Vec<MappedKeyframe>,
    finished: Finished,
}

fn run(mode: ExecutionMode, segmenter: Option<ActorSegmenter>, frames: usize) -> Run {
    let config = SystemConfig {
        mode,
        ..SystemConfig::default()
    };
    let seg = segmenter.map(|s| Box::new(s) as Box<dyn Segmenter>);
    let mut system = System::start(pipeline(), seg, config, None).unwrap();
    let mut events = Vec::new();
    for i in 0..frames {
        let mut f = frame(i);
        if i == 3 {
            f.depth.pop(); // a frame of the wrong size
        }
        system.push(f).unwrap();
        events.extend(system.poll());
    }
    let finished = system.finish().unwrap();
    events.extend(finished.events.iter().cloned());
    let (mut poses, mut failed, mut mapped) = (Vec::new(), Vec::new(), Vec::new());
    for e in events {
        match e {
            SystemEvent::Tracked(t) => poses.push(t.result.camera_from_world),
            SystemEvent::FrameFailed { index, .. } => failed.push(index),
            SystemEvent::Mapped(m) => mapped.push(*m),
        }
    }
    Run {
        poses,
        failed,
        mapped,
        finished,
    }
}

#[test]
fn deterministic_mode_equals_the_serial_pipeline_without_a_prior() {
    let frames = 8;
    let system = run(ExecutionMode::Deterministic, None, frames);
    assert_eq!(
        system.failed,
        vec![3],
        "the short depth image fails its frame only"
    );
    let mut serial = pipeline();
    let mut poses = Vec::new();
    for i in (0..frames).filter(|&i| i != 3) {
        let f = frame(i);
        let out = serial
            .process(&FrameInput::new(f.timestamp, &f.rgb, &f.depth))
            .unwrap();
        poses.push(out.tracking.camera_from_world);
    }
    assert_eq!(system.poses, poses);
    let p = &system.finished.pipeline;
    assert_eq!(
        p.map().gaussians.params().means,
        serial.map().gaussians.params().means
    );
    assert_eq!(system.mapped.len(), serial.map().keyframes.len());
    assert!(system
        .mapped
        .iter()
        .all(|m| matches!(m.mapping, Some(Ok(_)))));
}

#[test]
fn deterministic_runs_with_a_segmenter_are_bit_identical() {
    let a = run(
        ExecutionMode::Deterministic,
        Some(ActorSegmenter::new()),
        10,
    );
    let b = run(
        ExecutionMode::Deterministic,
        Some(ActorSegmenter::new()),
        10,
    );
    assert_eq!(a.poses, b.poses);
    assert_eq!(
        a.finished.pipeline.map().gaussians.params().means,
        b.finished.pipeline.map().gaussians.params().means
    );
    let stats = &a.finished.stats;
    assert!(stats.segmentation_calls >= 1);
    assert!(stats.segmentation_calls <= stats.keyframes + 1);
    assert_eq!(a.finished.decisions.len(), stats.keyframes);
    // The first keyframe's prior is its own frame's; every keyframe that asked got its own.
    let store = &a.finished.pipeline.map().keyframes;
    assert!(store
        .get(0)
        .is_some_and(|k| k.prior_refreshed && k.had_prior));
    for m in &a.mapped {
        assert!(m.segmentation_error.is_none());
        assert!(matches!(m.mp, Some(Ok(_))));
    }
}

#[test]
fn concurrent_mode_tracks_and_maps_every_keyframe() {
    let r = run(ExecutionMode::Concurrent, Some(ActorSegmenter::new()), 12);
    assert_eq!(r.failed, vec![3]);
    assert_eq!(r.poses.len(), 11);
    let stats = &r.finished.stats;
    assert_eq!(r.mapped.len(), stats.keyframes);
    assert_eq!(stats.keyframes, r.finished.pipeline.map().keyframes.len());
    assert!(stats.max_mapping_queue <= SystemConfig::default().max_mapping_queue);
    assert!(r.mapped.iter().all(|m| m.latency_ms >= 0.0));
    for m in &r.mapped {
        assert!(matches!(m.mapping, Some(Ok(_))), "{:?}", m.mapping);
    }
    let frames: Vec<usize> = (0..12).filter(|&i| i != 3).collect();
    for (pose, &i) in r.poses.iter().zip(&frames) {
        let err =
            (pose.inverse().translation.vector - small_path(i).inverse().translation.vector).norm();
        assert!(err < 0.03, "frame {i}: {err} m");
    }
}

#[test]
fn a_failed_segmentation_keeps_the_prior_and_the_run() {
    for mode in [ExecutionMode::Deterministic, ExecutionMode::Concurrent] {
        // Frame 0's segmentation fails: frame 0 fails, frame 1 is segmented instead.
        let mut seg = ActorSegmenter::new();
        seg.fail_at = Some(0);
        let r = run(mode, Some(seg), 6);
        assert_eq!(r.failed, vec![0, 3], "{mode:?}");
        assert!(!r.poses.is_empty());
        assert!(r.mapped.iter().all(|m| m.segmentation_error.is_none()));
    }
}

#[test]
fn a_panicking_segmenter_stops_the_concurrent_system_with_an_error() {
    let mut seg = ActorSegmenter::new();
    seg.panic = true;
    let config = SystemConfig::default();
    let mut system = System::start(pipeline(), Some(Box::new(seg)), config, None).unwrap();
    // The first frame waits for the (dead) semantic thread: it fails, nothing hangs.
    let mut pushed = 0;
    for i in 0..4 {
        if system.push(frame(i)).is_err() {
            break;
        }
        pushed += 1;
    }
    assert!(pushed >= 1);
    match system.finish() {
        Err(CoreError::Stage { stage, reason }) => {
            assert!(stage.contains("semantic"), "{stage}");
            assert!(reason.contains("exploded"), "{reason}");
        }
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("a panicked stage must fail finish"),
    }
}

#[test]
fn the_mapping_queue_stays_bounded_and_backlog_cuts_iterations() {
    let mapping = MappingConfig {
        iterations: 60,
        ..MappingConfig::default()
    };
    let pipeline = SlamPipeline::new(
        camera(),
        TrackingConfig::default(),
        MapConfig::default(),
        MpConfig::default(),
        Some(mapping),
    )
    .unwrap();
    let config = SystemConfig {
        max_mapping_queue: 1,
        ..SystemConfig::default()
    };
    let mut system = System::start(pipeline, None, config, None).unwrap();
    let mut queues = Vec::new();
    for i in 0..16 {
        system.push(frame(i)).unwrap();
    }
    let finished = system.finish().unwrap();
    for e in &finished.events {
        if let SystemEvent::Mapped(m) = e {
            queues.push(m.mapping_queue);
        }
    }
    let stats = &finished.stats;
    assert!(stats.max_mapping_queue <= 1, "{stats:?}");
    assert!(queues.iter().all(|&q| q <= 1), "{queues:?}");
    assert_eq!(stats.keyframes, finished.pipeline.map().keyframes.len());
    // Mapping (60 iterations a keyframe) is far slower than tracking 160×120 frames: keyframes
    // queue up and the back-log rule cuts them (after at least `backlog_iterations`).
    assert!(stats.cut_keyframes >= 1, "{stats:?}");
    for e in &finished.events {
        if let SystemEvent::Mapped(m) = e {
            if m.stopped_early {
                let its = m.mapping.as_ref().unwrap().as_ref().unwrap().iterations;
                assert!(
                    its >= SystemConfig::default().backlog_iterations && its < 60,
                    "{its}"
                );
            }
        }
    }
}

/// Share of the Gaussians whose means lie in (or within 3 cm of) `box_` that are static
/// (M ≤ τ), and how many there are.
fn static_share_in(p: &SlamPipeline, box_: &Actor) -> (f64, usize) {
    let g = &p.map().gaussians;
    let tau = p.tau();
    let (mut inside, mut static_) = (0usize, 0usize);
    for (m, &mp) in g.params().means.iter().zip(g.motion_prob()) {
        let v = Vector3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
        let near = (0..3).all(|k| v[k] >= box_.min[k] - 0.03 && v[k] <= box_.max[k] + 0.03);
        if near {
            inside += 1;
            static_ += usize::from(mp <= tau);
        }
    }
    (static_ as f64 / inside.max(1) as f64, inside)
}

/// The actor as a person segmented at every frame; `moving`: it slides sideways 2 cm a frame.
/// The person's mask at the requested frame, or at frame `frozen_at` whatever the frame (a
/// prior gone stale).
struct PersonSegmenter {
    moving: bool,
    frozen_at: Option<usize>,
    /// The mask grown by this many pixels in each direction (a mask spread onto the
    /// background, as the Severe corruption does).
    dilate_px: usize,
}

fn person_actor(i: usize, moving: bool) -> Actor {
    let shift = if moving { 0.02 * i as f64 } else { 0.0 };
    Actor {
        min: Vector3::new(-0.3 + shift, -0.4, 1.8),
        max: Vector3::new(0.1 + shift, 0.4, 2.1),
    }
}

impl Segmenter for PersonSegmenter {
    fn segment(&mut self, request: &SegmentationRequest<'_>) -> CoreResult<InstancePrior> {
        let cam = camera();
        let i = self.frozen_at.unwrap_or(request.frame_index);
        let r = render(&cam, &small_path(i), Some(&person_actor(i, self.moving)));
        let (w, h) = (cam.width as usize, cam.height as usize);
        let d = self.dilate_px as isize;
        let covered = |x: usize, y: usize| {
            (-d..=d).any(|dy| {
                (-d..=d).any(|dx| {
                    let (xx, yy) = (x as isize + dx, y as isize + dy);
                    xx >= 0
                        && yy >= 0
                        && (xx as usize) < w
                        && (yy as usize) < h
                        && r.actor_mask[yy as usize * w + xx as usize]
                })
            })
        };
        let ids: Vec<u16> = (0..w * h)
            .map(|i| u16::from(covered(i % w, i / w)))
            .collect();
        let info = InstanceInfo {
            class_id: 0,
            confidence: 0.9,
        };
        InstancePrior::new(cam.width as usize, cam.height as usize, &ids, &[(1, info)])
    }
}

/// Deterministic system with known poses and the person segmented at every keyframe (Always):
/// the finished run with every event.
fn run_person_system(map: MapConfig, segmenter: PersonSegmenter, frames: usize) -> Finished {
    let moving = segmenter.moving;
    let mut mp = MpConfig::default();
    mp.scheduler.policy = crate::mp::config::SchedulerPolicy::Always;
    let mapping = MappingConfig {
        iterations: 2,
        ..MappingConfig::default()
    };
    let pipeline =
        SlamPipeline::new(camera(), TrackingConfig::default(), map, mp, Some(mapping)).unwrap();
    let config = SystemConfig {
        mode: ExecutionMode::Deterministic,
        ..SystemConfig::default()
    };
    let mut system = System::start(pipeline, Some(Box::new(segmenter)), config, None).unwrap();
    let mut events = Vec::new();
    for i in 0..frames {
        let r = render(&camera(), &small_path(i), Some(&person_actor(i, moving)));
        system
            .push(FrameData {
                index: i,
                timestamp: i as f64 / 30.0,
                rgb: r.rgb,
                depth: r.depth,
                known_camera_from_world: Some(small_path(i)),
            })
            .unwrap();
        events.extend(system.poll());
    }
    let mut finished = system.finish().unwrap();
    events.append(&mut finished.events);
    finished.events = events;
    finished
}

/// Per keyframe, the MP update's uncovered in-front share, for a person walking sideways and
/// segmented at every keyframe with fresh masks or with the first frame's mask.
fn uncovered_shares(frozen_at: Option<usize>, frames: usize) -> Vec<f32> {
    let segmenter = PersonSegmenter {
        moving: true,
        frozen_at,
        dilate_px: 0,
    };
    run_person_system(MapConfig::default(), segmenter, frames)
        .events
        .into_iter()
        .filter_map(|e| match e {
            SystemEvent::Mapped(m) => m.mp.and_then(|r| r.ok()).map(|r| r.uncovered_in_front),
            _ => None,
        })
        .collect()
}

#[test]
fn a_walker_outside_the_masks_in_force_shows_as_uncovered_in_front() {
    let frames = 40;
    let fresh = uncovered_shares(None, frames);
    let stale = uncovered_shares(Some(0), frames);
    eprintln!("uncovered in front, fresh masks: {fresh:.3?}\nfirst frame's mask: {stale:.3?}");
    assert!(fresh.len() >= 4 && stale.len() >= 4);
    let after_first = |v: &[f32]| v[1..].iter().copied().fold(0.0f32, f32::max);
    // With the walker masked, what stands in front of the map is inside the masks.
    assert!(after_first(&fresh) < 0.01, "fresh masks: {fresh:?}");
    // As it leaves the first frame's mask it stands in front of the wall, unmarked (later its
    // own new Gaussians are the surface the map renders there).
    assert!(after_first(&stale) > 0.02, "stale mask: {stale:?}");
    assert!(fresh.iter().chain(&stale).all(|s| (0.0..=1.0).contains(s)));
}

/// The free-space rule (`map.seeding.in_front_motion_prob`): a walker that has left the masks
/// in force (the first frame's) stands in front of the mapped wall; what is seeded on it starts
/// at the floor even where features near it carry a low fused observation, so at the end its
/// Gaussians are dynamic. Without the rule they take the unmasked observation and stay static.
/// The segmenter here returns the first frame's mask at every call (a detector that misses the
/// walker), so `seeding.dynamic_cover_needs_mask` takes the walker, covered by its own dynamic
/// Gaussians outside every fresh mask, for mislabelled background and seeds it again from the
/// unmasked observation: the run profile keeps that rule off.
#[test]
fn what_is_seeded_in_front_of_the_map_outside_the_masks_starts_dynamic() {
    let frames = 30;
    let last = person_actor(frames - 1, true);
    let first = person_actor(0, true);
    // The walker's last position, clear of the first frame's mask.
    let clear = Actor {
        min: Vector3::new(first.max.x + 0.05, last.min.y, last.min.z),
        max: last.max,
    };
    let share_with = |floor: f32, cover_needs_mask: bool| {
        let mut map = MapConfig::default();
        map.seeding.in_front_motion_prob = floor;
        map.seeding.dynamic_cover_needs_mask = cover_needs_mask;
        let segmenter = PersonSegmenter {
            moving: true,
            frozen_at: Some(0),
            dilate_px: 0,
        };
        static_share_in(&run_person_system(map, segmenter, frames).pipeline, &clear)
    };
    let (with, n_with) = share_with(0.7, false);
    let (without, n_without) = share_with(0.0, false);
    let (reseeded, _) = share_with(0.7, true);
    eprintln!("walker outside the stale mask: static share {with:.3} ({n_with}) with the rule, {without:.3} ({n_without}) without, {reseeded:.3} with dynamic_cover_needs_mask");
    assert!(n_with > 20 && n_without > 20, "{n_with} / {n_without}");
    assert!(with <= 0.2, "with the rule: {with}");
    assert!(without >= 0.5, "without the rule: {without}");
    assert!(reseeded > with + 0.15, "{reseeded} against {with}");
}

/// One frame of the person system (its first keyframe; no MP update follows, so every
/// Gaussian keeps its initial M), the mask segmented grown by `dilate_px`: the keyframe's
/// instance prior and each seeded Gaussian's pixel with its M.
fn first_keyframe_seeds(
    map: MapConfig,
    dilate_px: usize,
) -> (InstancePrior, Vec<([usize; 2], f32)>) {
    let segmenter = PersonSegmenter {
        moving: true,
        frozen_at: None,
        dilate_px,
    };
    let p = run_person_system(map, segmenter, 1).pipeline;
    let map = p.map();
    let prior = map.keyframes.last().and_then(|k| k.prior.clone()).unwrap();
    let seeds = map
        .gaussians
        .origin()
        .iter()
        .zip(map.gaussians.motion_prob())
        .map(|(o, &m)| ([o.pixel[0] as usize, o.pixel[1] as usize], m))
        .collect();
    (prior, seeds)
}

/// `map.seeding.same_instance_observation`: a Gaussian seeded inside the person's mask takes
/// its initial M from the features inside that mask only, and one seeded outside every mask
/// from the features outside them. At the first keyframe no feature has a reprojection error
/// yet, so each carries its side's prior (μ(person) in the mask, μ(bg) outside), and the
/// Gaussians seeded there keep their initial M (no update follows in a one-frame run).
#[test]
fn a_seeded_gaussian_reads_the_features_on_its_own_side_of_the_mask() {
    let semantic = MpConfig::default().semantic;
    let (person, background) = (semantic.class_prior(0), semantic.background);
    // (Gaussians seeded inside the mask below μ(person), outside it above μ(bg), inside, all)
    let crossed = |same: bool| {
        let mut map = MapConfig::default();
        map.seeding.same_instance_observation = same;
        // The mask's own edge pixels that see the wall would count as outside: the side rule
        // alone here.
        map.seeding.mask_depth_margin_m = 0.0;
        let (prior, seeds) = first_keyframe_seeds(map, 0);
        let (mut low_inside, mut high_outside, mut inside) = (0, 0, 0);
        for &([x, y], m) in &seeds {
            if prior.instance_at([x as f32, y as f32]).is_some() {
                inside += 1;
                low_inside += usize::from(m < person - 1e-6);
            } else {
                high_outside += usize::from(m > background + 1e-6);
            }
        }
        (low_inside, high_outside, inside, seeds.len())
    };
    let with = crossed(true);
    let without = crossed(false);
    eprintln!("(inside below mu(person), outside above mu(bg), inside, all): with the rule {with:?}, without {without:?}");
    assert!(with.2 > 20 && with.3 > with.2, "{with:?}");
    assert_eq!(
        (with.2, with.3),
        (without.2, without.3),
        "the same Gaussians are seeded"
    );
    assert!(
        without.0 + without.1 > 0,
        "nothing crosses the boundary to test: {without:?}"
    );
    assert_eq!((with.0, with.1), (0, 0), "with the rule: {with:?}");
}

/// `map.seeding.mask_depth_margin_m`: a mask spread 6 px onto the wall behind the person. At
/// the first keyframe (each feature carries its side's prior, nothing updates M after), the
/// wall pixels under the spread seed at μ(bg) with the margin, at μ(person) without it.
#[test]
fn a_spread_mask_s_background_behind_the_person_seeds_as_background() {
    let semantic = MpConfig::default().semantic;
    let (person, background) = (semantic.class_prior(0), semantic.background);
    let exact = render(&camera(), &small_path(0), Some(&person_actor(0, true))).actor_mask;
    let w = camera().width as usize;
    // (wall Gaussians under the spread at μ(bg), at μ(person), all of them)
    let under_spread = |margin: f32| {
        let mut map = MapConfig::default();
        map.seeding.mask_depth_margin_m = margin;
        let (prior, seeds) = first_keyframe_seeds(map, 6);
        let (mut at_bg, mut at_person, mut n) = (0, 0, 0);
        for &([x, y], m) in &seeds {
            let spread = prior.instance_at([x as f32, y as f32]).is_some() && !exact[y * w + x];
            if spread {
                n += 1;
                at_bg += usize::from((m - background).abs() < 1e-6);
                at_person += usize::from(m >= person - 1e-6);
            }
        }
        (at_bg, at_person, n)
    };
    let with = under_spread(0.5);
    let without = under_spread(0.0);
    eprintln!("wall Gaussians under the spread (at mu(bg), at mu(person), all): margin 0.5 {with:?}, off {without:?}");
    assert!(with.2 > 10 && with.2 == without.2, "{with:?} / {without:?}");
    assert_eq!(with.0, with.2, "with the margin: {with:?}");
    assert!(without.1 * 2 > without.2, "without the margin: {without:?}");
}

/// `map.mp_update: false` (SPEC's w/o backend): no association-based update, so every
/// Gaussian keeps the M it was seeded with from the prior alone, μ(person) inside the masks
/// and μ(bg) outside; with the update on, M takes the fused values in between.
#[test]
fn without_the_mp_update_gaussians_keep_the_prior_they_were_seeded_with() {
    let semantic = MpConfig::default().semantic;
    let (person, background) = (semantic.class_prior(0), semantic.background);
    let run = |mp_update: bool| {
        let map = MapConfig {
            mp_update,
            ..MapConfig::default()
        };
        let segmenter = PersonSegmenter {
            moving: true,
            frozen_at: None,
            dilate_px: 0,
        };
        run_person_system(map, segmenter, 16).pipeline
    };
    let off = run(false);
    let m = off.map().gaussians.motion_prob();
    assert!(m.len() > 100, "{} Gaussians", m.len());
    assert!(
        m.iter().all(|&v| v == person || v == background),
        "an M other than the two priors without the update"
    );
    let on_person = m.iter().filter(|&&v| v == person).count();
    assert!(on_person > 20, "{on_person} Gaussians seeded on the person");
    // Labels follow M > τ (τ = 0.5 without an update), the seeded ones included.
    let labels = off.map().gaussians.mp().dynamic.clone();
    assert!(labels.iter().zip(m).all(|(&d, &v)| d == (v > 0.5)));
    assert_eq!(labels.iter().filter(|&&d| d).count(), on_person);
    assert!(off
        .map()
        .gaussians
        .densify_stats()
        .recovered_views
        .iter()
        .all(|&s| s == 0));
    let on = run(true);
    let fused = on
        .map()
        .gaussians
        .motion_prob()
        .iter()
        .filter(|&&v| v != person && v != background)
        .count();
    assert!(
        fused > 20,
        "{fused} Gaussians with a fused M with the update on"
    );
}

fn run_person(moving: bool, recovery: bool, frames: usize) -> SlamPipeline {
    let map = MapConfig {
        recovery: crate::map::RecoveryConfig {
            enabled: recovery,
            ..crate::map::RecoveryConfig::default()
        },
        ..MapConfig::default()
    };
    let segmenter = PersonSegmenter {
        moving,
        frozen_at: None,
        dilate_px: 0,
    };
    run_person_system(map, segmenter, frames).pipeline
}

#[test]
fn epipolar_recovery_makes_a_static_detected_person_static_and_leaves_a_mover_dynamic() {
    let frames = 40;
    let last = person_actor(frames - 1, false);
    let (with, n_with) = static_share_in(&run_person(false, true, frames), &last);
    let (without, n_without) = static_share_in(&run_person(false, false, frames), &last);
    eprintln!("static person: static share {with:.3} ({n_with}) with recovery, {without:.3} ({n_without}) without");
    assert!(n_with > 20 && n_without > 20);
    // Recovery needs `keyframes` (2) passed checks in a row and then a few geometry-only
    // updates; the Gaussians seeded in the last keyframes before the box leaves the view
    // have not had them (the 80 % target is over a long sequence: docs/map.md).
    assert!(with >= 0.6, "with recovery: {with}");
    assert!(without <= 0.2, "without recovery: {without}");
    // The volume the mover swept (its Gaussians left behind stay dynamic or are carved).
    let swept = Actor {
        min: person_actor(0, true).min,
        max: person_actor(frames - 1, true).max,
    };
    let (mover, n_mover) = static_share_in(&run_person(true, true, frames), &swept);
    assert!(n_mover > 20, "{n_mover} Gaussians on the mover");
    eprintln!("moving person: static share {mover:.3} ({n_mover}) with recovery");
    assert!(mover <= 0.2, "a mover recovered: {mover}");
}

fn tracked_poses(events: impl IntoIterator<Item = SystemEvent>) -> Vec<Pose> {
    events
        .into_iter()
        .filter_map(|e| match e {
            SystemEvent::Tracked(t) => Some(t.result.camera_from_world),
            _ => None,
        })
        .collect()
}

/// Each mapped keyframe's iterations, in keyframe order.
fn mapped_iterations(events: &[SystemEvent]) -> Vec<usize> {
    events
        .iter()
        .filter_map(|e| match e {
            SystemEvent::Mapped(m) => m.mapping.as_ref()?.as_ref().ok().map(|r| r.iterations),
            _ => None,
        })
        .collect()
}

fn feed(system: &mut System, frames: std::ops::Range<usize>) -> Vec<SystemEvent> {
    let mut events = Vec::new();
    for i in frames {
        let mut f = frame(i);
        if i == 3 {
            f.depth.pop(); // as `run` does
        }
        system.push(f).unwrap();
        events.extend(system.poll());
    }
    events
}

#[test]
fn a_saved_session_continues_as_the_uninterrupted_run() {
    let (frames, cut) = (12, 6);
    // Paced, so the continuation must also carry the last keyframe's frame over.
    let config = SystemConfig {
        mode: ExecutionMode::Deterministic,
        deterministic_iterations_per_frame: 0.3,
        ..SystemConfig::default()
    };
    let seg = || Some(Box::new(ActorSegmenter::new()) as Box<dyn Segmenter>);
    let mut uninterrupted = System::start(pipeline(), seg(), config.clone(), None).unwrap();
    let mut whole_events = feed(&mut uninterrupted, 0..frames);
    let whole = uninterrupted.finish().unwrap();
    whole_events.extend(whole.events.iter().cloned());
    let mut first = System::start(pipeline(), seg(), config.clone(), None).unwrap();
    let mut events = feed(&mut first, 0..cut);
    let finished = first.finish().unwrap();
    events.extend(finished.events.iter().cloned());
    let dir = std::env::temp_dir().join(format!("dags-session-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.session");
    Session::from_finished(&finished).write(&path).unwrap();
    drop(finished);

    let (pipeline, front, stats) = Session::read(&path).unwrap().into_pipeline().unwrap();
    assert_eq!(stats.frames, cut);
    let mut second = System::resume(pipeline, front, seg(), config, None).unwrap();
    events.extend(feed(&mut second, cut..frames));
    let done = second.finish().unwrap();
    events.extend(done.events.iter().cloned());

    assert_eq!(mapped_iterations(&events), mapped_iterations(&whole_events));
    assert_eq!(tracked_poses(events), tracked_poses(whole_events));
    let (a, b) = (done.pipeline.map(), whole.pipeline.map());
    assert_eq!(a.gaussians.params().means, b.gaussians.params().means);
    assert_eq!(a.gaussians.motion_prob(), b.gaussians.motion_prob());
    assert_eq!(a.keyframes.len(), b.keyframes.len());
    // The scheduler carried over: the continued run's decisions are the uninterrupted run's.
    assert_eq!(done.decisions, whole.decisions);

    // Damaged files are refused with the file named.
    let bytes = std::fs::read(&path).unwrap();
    let cut_file = dir.join("cut.session");
    std::fs::write(&cut_file, &bytes[..bytes.len() / 2]).unwrap();
    let err = Session::read(&cut_file).unwrap_err().to_string();
    assert!(
        err.contains("cut.session") && err.contains("truncated"),
        "{err}"
    );
    let other = dir.join("other.session");
    std::fs::write(&other, b"PK\x03\x04 not a session").unwrap();
    let err = Session::read(&other).unwrap_err().to_string();
    assert!(err.contains("not a dags-slam session"), "{err}");
    let mut newer = bytes.clone();
    newer[8] = 99;
    std::fs::write(&other, &newer).unwrap();
    let err = Session::read(&other).unwrap_err().to_string();
    assert!(err.contains("format version 99"), "{err}");
    let err = Session::read(&dir.join("missing.session")).unwrap_err();
    assert!(matches!(
        err,
        CoreError::Io {
            kind: std::io::ErrorKind::NotFound,
            ..
        }
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_paced_deterministic_run_maps_each_keyframe_the_budget_of_its_gap() {
    let rate = 0.3;
    let config = SystemConfig {
        mode: ExecutionMode::Deterministic,
        deterministic_iterations_per_frame: rate,
        ..SystemConfig::default()
    };
    let mut system = System::start(pipeline(), None, config, None).unwrap();
    for i in 0..24 {
        system.push(frame(i)).unwrap();
    }
    let finished = system.finish().unwrap();
    let mut keyframe_frames = Vec::new();
    let mut mapped = Vec::new();
    for e in &finished.events {
        match e {
            SystemEvent::Tracked(t) if t.keyframe.is_some() => keyframe_frames.push(t.index),
            SystemEvent::Mapped(m) => mapped.push(m),
            _ => {}
        }
    }
    assert!(mapped.len() >= 3, "{} keyframes", mapped.len());
    assert_eq!(mapped.len(), keyframe_frames.len());
    let mut cut = 0;
    for (k, m) in mapped.iter().enumerate() {
        assert_eq!(m.frame_index, keyframe_frames[k]);
        let its = m.mapping.as_ref().unwrap().as_ref().unwrap().iterations;
        // By hand: the first keyframe maps the whole budget (4), the others
        // clamp(round(0.3 × gap), 2, 4).
        let expected = if k == 0 {
            4
        } else {
            let gap = (keyframe_frames[k] - keyframe_frames[k - 1]) as f64;
            ((rate * gap).round() as usize).clamp(2, 4)
        };
        assert_eq!(its, expected, "keyframe {k} (frame {})", m.frame_index);
        assert_eq!(m.stopped_early, its < 4);
        cut += usize::from(its < 4);
    }
    assert_eq!(finished.stats.cut_keyframes, cut);
    // The scene's keyframes come every few frames: pacing cuts some of them.
    assert!(cut >= 1, "no keyframe cut: {keyframe_frames:?}");
}
