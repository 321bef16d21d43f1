//! Scenario test: a simulated keyframe stream scored against its ground-truth moving state,
//! run through the real engine (feature MP, association, fusion, temporal update, labels) and
//! scheduler, for the paper's ablations, on several seeds.
//!
//! Scene (320×240, one keyframe per step, camera jittering ±6 px, compensated in e(p) as a
//! tracker would): a textured static background; a person (class 0) who stands, walks, stops,
//! walks back and stops; a printed poster of a person that never moves (the detector does not
//! flag it: see docs/mp.md for what SPEC's rules do when it does); a balloon that drifts all the
//! time and which the segmenter reports with class −1. Gaussians sit on the surfaces and move with
//! them; a surface in front hides the Gaussians behind it. Features are sampled on the visible
//! surfaces with ORB's level distribution; e(p) is the surface's image motion since the
//! previous keyframe plus Rayleigh noise (articulated limbs add spread on the walker), with 10 %
//! of features unmatched. Masks come from a simulated segmenter only when the scheduler calls
//! it: shifted by up to ±3 px, dilated or eroded by up to 2 px, missed 15 % (person) / 30 %
//! (balloon) of the time, confidences jittered; otherwise the last masks are reused. R_t is the
//! tracker's mean error over verified correspondences, modelled as the mean of e truncated at
//! a 6 px RANSAC gate, divided by e_ref.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use super::config::{FeaturelessRule, MpConfig, SchedulerPolicy, TemporalMode};
use super::engine::{update, KeyframeInput};
use super::equations::inconsistency_score;
use super::metrics::label_accuracy;
use super::scheduler::Scheduler;
use super::types::{FeatureObservation, GaussianViews, InstanceInfo, InstancePrior, MpState};

const W: usize = 320;
const H: usize = 240;
const KEYFRAMES: u32 = 65;
const PERSON_W: f32 = 80.0;
const PERSON_H: f32 = 150.0;
const PERSON_Y: f32 = 80.0;
const POSTER: [f32; 4] = [240.0, 60.0, 270.0, 120.0];
const BALLOON_R: f32 = 14.0;

#[derive(Clone, Copy, PartialEq)]
enum Surface {
    Background,
    Person,
    Poster,
    Balloon,
}

/// Person x velocity (px per keyframe) at keyframe t: stand 0–14, walk 15–26, stop 27–41,
/// walk back 42–53, stop 54–64.
fn person_velocity(t: u32) -> f32 {
    match t {
        15..=26 => 6.0,
        42..=53 => -6.0,
        _ => 0.0,
    }
}

const ONSETS: [u32; 2] = [15, 42];

struct World {
    person_x: f32,
    balloon: [f32; 2],
    balloon_v: [f32; 2],
    camera: [f32; 2],
}

impl World {
    fn surface_at(&self, x: f32, y: f32) -> Surface {
        // Surfaces in world-image coordinates; the camera offset is applied by the caller.
        let (bx, by) = (x - self.balloon[0], y - self.balloon[1]);
        if bx * bx + by * by <= BALLOON_R * BALLOON_R {
            Surface::Balloon
        } else if (self.person_x..self.person_x + PERSON_W).contains(&x)
            && (PERSON_Y..PERSON_Y + PERSON_H).contains(&y)
        {
            Surface::Person
        } else if (POSTER[0]..POSTER[2]).contains(&x) && (POSTER[1]..POSTER[3]).contains(&y) {
            Surface::Poster
        } else {
            Surface::Background
        }
    }
}

/// Gaussians: a surface, an offset on it (world-image px for static ones).
struct Gaussians {
    surface: Vec<Surface>,
    offset: Vec<[f32; 2]>,
}

fn make_gaussians() -> Gaussians {
    let mut surface = vec![];
    let mut offset = vec![];
    let mut y = -10.0;
    while y < H as f32 + 10.0 {
        let mut x = -10.0;
        while x < W as f32 + 10.0 {
            surface.push(Surface::Background);
            offset.push([x, y]);
            x += 2.0;
        }
        y += 2.0;
    }
    for (s, w, h, step) in [
        (Surface::Person, PERSON_W, PERSON_H, 1.5),
        (
            Surface::Poster,
            POSTER[2] - POSTER[0],
            POSTER[3] - POSTER[1],
            1.5,
        ),
    ] {
        let mut y = 0.5;
        while y < h {
            let mut x = 0.5;
            while x < w {
                surface.push(s);
                offset.push([x, y]);
                x += step;
            }
            y += step;
        }
    }
    let mut y = -BALLOON_R;
    while y <= BALLOON_R {
        let mut x = -BALLOON_R;
        while x <= BALLOON_R {
            if x * x + y * y <= (BALLOON_R - 0.5).powi(2) {
                surface.push(Surface::Balloon);
                offset.push([x, y]);
            }
            x += 1.5;
        }
        y += 1.5;
    }
    Gaussians { surface, offset }
}

#[derive(Debug, Clone, Copy)]
struct RunResult {
    accuracy: f32,
    flips: f32,
    calls: u32,
    poster_dynamic_share: f32,
    poster_mean_m: f32,
    balloon_dynamic_share: f32,
    triggered_after_onsets: bool,
}

fn simulate(cfg: &MpConfig, seed: u64) -> RunResult {
    simulate_scene(cfg, seed, false)
}

/// `poster_detected`: the segmenter also reports the poster as a person (class 0).
fn simulate_scene(cfg: &MpConfig, seed: u64, poster_detected: bool) -> RunResult {
    let mut rng = StdRng::seed_from_u64(seed);
    let noise = Normal::new(0.0f32, 0.4).unwrap();
    let g = make_gaussians();
    let n = g.surface.len();
    let mut state = MpState::new(n, cfg.temporal.initial_motion_prob).unwrap();
    let mut scheduler = Scheduler::new(cfg.scheduler.clone());
    let mut world = World {
        person_x: 40.0,
        balloon: [60.0, 45.0],
        balloon_v: [4.0, 1.0],
        camera: [0.0, 0.0],
    };
    let mut prior: Option<InstancePrior> = None;
    let mut last_u_bar: Option<f32> = None;
    let (mut acc_sum, mut flip_sum, mut flip_n) = (0.0, 0.0, 0);
    let mut triggered_after_onsets = true;
    let mut uv = vec![[0.0f32; 2]; n];
    let mut visible = vec![false; n];
    let mut truth = vec![false; n];
    let rayleigh = |rng: &mut StdRng, sigma: f32| -> f32 {
        let (a, b): (f32, f32) = (
            Normal::new(0.0, sigma).unwrap().sample(rng),
            Normal::new(0.0, sigma).unwrap().sample(rng),
        );
        (a * a + b * b).sqrt()
    };
    for t in 0..KEYFRAMES {
        // Advance the world.
        let vp = person_velocity(t);
        world.person_x += vp;
        for k in 0..2 {
            world.balloon[k] += world.balloon_v[k];
        }
        if world.balloon[0] < 30.0 || world.balloon[0] > 290.0 {
            world.balloon_v[0] = -world.balloon_v[0];
        }
        if world.balloon[1] < 25.0 || world.balloon[1] > 75.0 {
            world.balloon_v[1] = -world.balloon_v[1];
        }
        world.camera = [6.0 * (t as f32 * 0.4).sin(), 3.0 * (t as f32 * 0.3).cos()];
        let balloon_speed = world.balloon_v[0].hypot(world.balloon_v[1]);

        // Gaussian projections, visibility, ground truth.
        for i in 0..n {
            let o = g.offset[i];
            let (x, y) = match g.surface[i] {
                Surface::Background => (o[0], o[1]),
                Surface::Person => (world.person_x + o[0], PERSON_Y + o[1]),
                Surface::Poster => (POSTER[0] + o[0], POSTER[1] + o[1]),
                Surface::Balloon => (world.balloon[0] + o[0], world.balloon[1] + o[1]),
            };
            uv[i] = [x + world.camera[0], y + world.camera[1]];
            let inside =
                uv[i][0] >= 0.0 && uv[i][1] >= 0.0 && uv[i][0] < W as f32 && uv[i][1] < H as f32;
            visible[i] = inside && world.surface_at(x, y) == g.surface[i];
            truth[i] = match g.surface[i] {
                Surface::Person => vp != 0.0,
                Surface::Balloon => true,
                _ => false,
            };
        }

        // Features on the visible surfaces.
        let mut features = Vec::new();
        let (mut err_sum, mut err_n) = (0.0f32, 0);
        for _ in 0..500 {
            let (u, v) = (
                rng.random_range(0.0..W as f32),
                rng.random_range(0.0..H as f32),
            );
            let s = world.surface_at(u - world.camera[0], v - world.camera[1]);
            let mut level = 0u8;
            while level < 7 && rng.random_bool(0.3) {
                level += 1;
            }
            let e = match s {
                Surface::Person if vp != 0.0 => {
                    let limb = Normal::new(0.0f32, 2.0).unwrap().sample(&mut rng);
                    (vp.abs() + limb).abs() + noise.sample(&mut rng).abs()
                }
                Surface::Balloon => balloon_speed + noise.sample(&mut rng).abs(),
                _ => rayleigh(&mut rng, 0.4),
            };
            err_sum += e.min(6.0);
            err_n += 1;
            let matched = rng.random_bool(0.9);
            features.push(FeatureObservation {
                uv: [u, v],
                level,
                reprojection_error: matched.then_some(e),
            });
        }
        let r_t = inconsistency_score(err_sum / err_n as f32, cfg.scheduler.e_ref_px);

        // Scheduler → simulated segmenter.
        let decision = scheduler.decide(t, last_u_bar, r_t, None).unwrap();
        if decision.segment {
            prior = Some(segment(&world, &mut rng, poster_detected));
        }
        if ONSETS.contains(&t.saturating_sub(2)) {
            let window = t - 2..=t;
            let hit = scheduler.decisions()[*window.start() as usize..=t as usize]
                .iter()
                .any(|d| d.segment);
            triggered_after_onsets &= hit;
        }

        let report = update(
            cfg,
            &mut state,
            &KeyframeInput {
                image_width: W,
                image_height: H,
                features: &features,
                prior: prior.as_ref(),
                prior_refreshed: decision.segment,
                gaussians: GaussianViews {
                    uv: &uv,
                    visible: &visible,
                },
            },
        )
        .unwrap();
        last_u_bar = Some(report.median_uncertainty);
        if std::env::var_os("MP_SCENARIO_TRACE").is_some() {
            let share = |s: Surface| {
                let idx: Vec<usize> = (0..n)
                    .filter(|&i| g.surface[i] == s && visible[i])
                    .collect();
                idx.iter().filter(|&&i| state.dynamic[i]).count() as f32 / idx.len().max(1) as f32
            };
            let mean_m = |s: Surface| {
                let idx: Vec<usize> = (0..n)
                    .filter(|&i| g.surface[i] == s && visible[i])
                    .collect();
                idx.iter().map(|&i| state.motion_prob[i]).sum::<f32>() / idx.len().max(1) as f32
            };
            eprintln!(
                "t {t:2} seg {} S {:.3} Ubar {:.3} R {:.3} | dyn bg {:.3} person {:.2} (M {:.2}) \
                 poster {:.2} balloon {:.2} (M {:.2}) flips {:?}",
                u8::from(decision.segment),
                decision.score,
                decision.u_bar.unwrap_or(-1.0),
                r_t,
                share(Surface::Background),
                share(Surface::Person),
                mean_m(Surface::Person),
                share(Surface::Poster),
                share(Surface::Balloon),
                mean_m(Surface::Balloon),
                report.flip_ratio
            );
        }
        acc_sum += label_accuracy(&state.dynamic, &truth, &visible).unwrap_or(1.0);
        if let Some(f) = report.flip_ratio {
            flip_sum += f;
            flip_n += 1;
        }
    }
    let share = |s: Surface| {
        let idx: Vec<usize> = (0..n)
            .filter(|&i| g.surface[i] == s && visible[i])
            .collect();
        idx.iter().filter(|&&i| state.dynamic[i]).count() as f32 / idx.len().max(1) as f32
    };
    RunResult {
        accuracy: acc_sum / KEYFRAMES as f32,
        flips: flip_sum / flip_n.max(1) as f32,
        calls: scheduler.calls(),
        poster_dynamic_share: share(Surface::Poster),
        poster_mean_m: {
            let idx: Vec<usize> = (0..n)
                .filter(|&i| g.surface[i] == Surface::Poster && visible[i])
                .collect();
            idx.iter().map(|&i| state.motion_prob[i]).sum::<f32>() / idx.len().max(1) as f32
        },
        balloon_dynamic_share: share(Surface::Balloon),
        triggered_after_onsets,
    }
}

/// The simulated segmenter: noisy, shifted, sometimes missing masks of the person (class 0)
/// and the balloon (class −1).
fn segment(world: &World, rng: &mut StdRng, poster_detected: bool) -> InstancePrior {
    let mut ids = vec![0u16; W * H];
    let mut table = Vec::new();
    if rng.random_bool(0.85) {
        let (sx, sy) = (
            rng.random_range(-3.0..=3.0f32),
            rng.random_range(-3.0..=3.0f32),
        );
        let grow = rng.random_range(-2.0..=2.0f32);
        let x0 = world.person_x + world.camera[0] + sx - grow;
        let x1 = world.person_x + world.camera[0] + sx + PERSON_W + grow;
        let y0 = PERSON_Y + world.camera[1] + sy - grow;
        let y1 = PERSON_Y + world.camera[1] + sy + PERSON_H + grow;
        fill(&mut ids, 1, |x, y| x >= x0 && x < x1 && y >= y0 && y < y1);
        let confidence = (0.9 + rng.random_range(-0.08..=0.08f32)).clamp(0.0, 1.0);
        table.push((
            1,
            InstanceInfo {
                class_id: 0,
                confidence,
            },
        ));
    }
    if rng.random_bool(0.7) {
        let (cx, cy) = (
            world.balloon[0] + world.camera[0] + rng.random_range(-2.0..=2.0f32),
            world.balloon[1] + world.camera[1] + rng.random_range(-2.0..=2.0f32),
        );
        let r = BALLOON_R + rng.random_range(-2.0..=2.0f32);
        fill(&mut ids, 2, |x, y| {
            (x - cx).powi(2) + (y - cy).powi(2) <= r * r
        });
        table.push((
            2,
            InstanceInfo {
                class_id: -1,
                confidence: 0.8,
            },
        ));
    }
    if poster_detected && rng.random_bool(0.85) {
        let [x0, y0, x1, y1] = POSTER;
        let (cx, cy) = (world.camera[0], world.camera[1]);
        fill(&mut ids, 3, |x, y| {
            x >= x0 + cx && x < x1 + cx && y >= y0 + cy && y < y1 + cy
        });
        table.push((
            3,
            InstanceInfo {
                class_id: 0,
                confidence: 0.85,
            },
        ));
    }
    InstancePrior::new(W, H, &ids, &table).unwrap()
}

fn fill(ids: &mut [u16], id: u16, inside: impl Fn(f32, f32) -> bool) {
    for y in 0..H {
        for x in 0..W {
            if inside(x as f32, y as f32) {
                ids[y * W + x] = id;
            }
        }
    }
}

fn with(policy: SchedulerPolicy, mode: TemporalMode) -> MpConfig {
    let mut cfg = MpConfig::default();
    cfg.scheduler.policy = policy;
    cfg.temporal.mode = mode;
    cfg
}

const SEEDS: [u64; 3] = [1, 2, 3];

#[test]
fn scenario_temporal_ablation_orders_flips_and_accuracy() {
    // Eight seeds (not only SEEDS) so that the strict accuracy order is not one seed's luck.
    for seed in 1..=8 {
        let run = |m| simulate(&with(SchedulerPolicy::Always, m), seed);
        let instant = run(TemporalMode::Instant);
        let fixed = run(TemporalMode::Fixed);
        let adaptive = run(TemporalMode::Adaptive);
        eprintln!("seed {seed}: instant {instant:?}\n fixed {fixed:?}\n adaptive {adaptive:?}");
        assert!(adaptive.flips < fixed.flips, "seed {seed}");
        assert!(fixed.flips < instant.flips, "seed {seed}");
        assert!(adaptive.accuracy >= fixed.accuracy, "seed {seed}");
        assert!(adaptive.accuracy >= instant.accuracy, "seed {seed}");
    }
}

#[test]
fn scenario_balloon_dynamic_poster_static() {
    for seed in SEEDS {
        let r = simulate(&MpConfig::default(), seed);
        eprintln!("seed {seed}: {r:?}");
        // "Ends up dynamic": most of its visible Gaussians are labelled dynamic at the end.
        assert!(r.balloon_dynamic_share > 0.5, "seed {seed}: {r:?}");
        // The measurement behind the proposed `featureless: instance_fused` default: with
        // SPEC's rule (MP_ins, K = 0) the balloon's featureless Gaussians are pulled to
        // μ(−1) = 0.05 and the balloon ends mostly static.
        let spec_rule = MpConfig {
            featureless: FeaturelessRule::MpIns,
            ..MpConfig::default()
        };
        let s = simulate(&spec_rule, seed);
        eprintln!("seed {seed}: SPEC featureless rule {s:?}");
        assert!(s.balloon_dynamic_share < 0.5, "seed {seed}: {s:?}");
        assert!(r.poster_dynamic_share < 0.05, "seed {seed}: {r:?}");
    }
}

/// When the segmenter does report the static poster as a person, SPEC's fusion cannot make it
/// static: K = Γ_geo / (c + Γ_geo) ≤ 1 / (1 + c) because Γ_geo ≤ 1, so M_p ≥ c / (1 + c) ≈ 0.46
/// for c = 0.85, and its near-zero MP_geo only adds to that. Recorded here (and in docs/mp.md)
/// so that a change of the rule shows up; the paper relies on epipolar verification (tracking)
/// to recover such regions.
#[test]
fn scenario_detected_poster_is_held_by_the_fusion_bound() {
    let c: f32 = 0.85;
    for seed in SEEDS {
        let r = simulate_scene(&MpConfig::default(), seed, true);
        eprintln!("seed {seed}: detected poster {r:?}");
        assert!(r.poster_dynamic_share > 0.5, "seed {seed}: {r:?}");
        assert!(
            r.poster_mean_m >= c / (1.0 + c) - 0.05,
            "seed {seed}: {r:?}"
        );
    }
}

#[test]
fn scenario_scheduler_calls_onsets_and_equal_budget_accuracy() {
    for seed in SEEDS {
        let always = simulate(&with(SchedulerPolicy::Always, TemporalMode::Adaptive), seed);
        let on_demand = simulate(&MpConfig::default(), seed);
        eprintln!("seed {seed}: always {always:?}\n on-demand {on_demand:?}");
        assert!(2 * on_demand.calls <= always.calls, "seed {seed}");
        assert!(on_demand.triggered_after_onsets, "seed {seed}");
        // Fixed-N at the same number of calls: the two integer intervals whose call counts
        // bracket On-Demand's, linearly interpolated in the call count (exact when one of
        // them matches).
        let fixed_at = |n: u32| {
            let mut cfg = with(SchedulerPolicy::FixedN, TemporalMode::Adaptive);
            cfg.scheduler.fixed_interval = n;
            simulate(&cfg, seed)
        };
        let n_hi = (1..=KEYFRAMES)
            .rev()
            .find(|&n| KEYFRAMES.div_ceil(n) >= on_demand.calls)
            .unwrap();
        let more = fixed_at(n_hi);
        let fewer = fixed_at(n_hi + 1);
        assert!(more.calls >= on_demand.calls && fewer.calls <= on_demand.calls);
        let fixed_accuracy = if more.calls == fewer.calls {
            more.accuracy
        } else {
            let s = (on_demand.calls - fewer.calls) as f32 / (more.calls - fewer.calls) as f32;
            fewer.accuracy + s * (more.accuracy - fewer.accuracy)
        };
        eprintln!(
            " fixed-N {n_hi}: {more:?}\n fixed-N {}: {fewer:?}",
            n_hi + 1
        );
        eprintln!(
            " fixed-N accuracy at {} calls: {fixed_accuracy}",
            on_demand.calls
        );
        assert!(on_demand.accuracy > fixed_accuracy, "seed {seed}");
    }
}
