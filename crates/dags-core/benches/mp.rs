//! One MP update (feature MP + association + fusion + temporal update + labels + medians) for
//! 100k and 1M Gaussians with 1500 features on a 640×480 keyframe (SPEC targets on 2 cores:
//! ≤ 3 ms and ≤ 20 ms). All Gaussians visible; a person instance covers a fifth of the image;
//! 1500 features with ORB's level mix, 10 % unmatched.
//!
//! Layouts: `raster` stores Gaussians in the order mapping creates them (back-projected pixels
//! in raster order, SPEC's "SLAM-like" scenes, sub-pixel jitter); `shuffled` is the same set in
//! random order, the cache worst case.

use criterion::{criterion_group, criterion_main, Criterion};
use dags_core::mp::{
    update, FeatureObservation, GaussianViews, InstanceInfo, InstancePrior, KeyframeInput,
    MpConfig, MpState,
};
use rand::{Rng, SeedableRng};

const W: usize = 640;
const H: usize = 480;

fn bench_update(c: &mut Criterion) {
    let cfg = MpConfig::default();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let features: Vec<FeatureObservation> = (0..1500)
        .map(|_| {
            let mut level = 0u8;
            while level < 7 && rng.random_bool(0.3) {
                level += 1;
            }
            FeatureObservation {
                uv: [
                    rng.random_range(0.0..W as f32),
                    rng.random_range(0.0..H as f32),
                ],
                level,
                reprojection_error: rng.random_bool(0.9).then(|| rng.random_range(0.0..3.0)),
            }
        })
        .collect();
    let ids: Vec<u16> = (0..W * H)
        .map(|i| {
            let (x, y) = (i % W, i / W);
            u16::from((200..360).contains(&x) && (100..460).contains(&y))
        })
        .collect();
    let prior = InstancePrior::new(
        W,
        H,
        &ids,
        &[(
            1,
            InstanceInfo {
                class_id: 0,
                confidence: 0.9,
            },
        )],
    )
    .unwrap();
    let mut group = c.benchmark_group("mp_update");
    group.sample_size(20);
    for (n, layout) in [
        (100_000usize, "raster"),
        (1_000_000, "raster"),
        (100_000, "shuffled"),
        (1_000_000, "shuffled"),
    ] {
        let step = ((W * H) as f64 / n as f64).sqrt() as f32;
        let per_row = (W as f32 / step) as usize;
        let mut uv: Vec<[f32; 2]> = (0..n)
            .map(|i| {
                let (x, y) = ((i % per_row) as f32 * step, (i / per_row) as f32 * step);
                [
                    (x + rng.random_range(0.0..step)).min(W as f32 - 1.0),
                    (y + rng.random_range(0.0..step)).min(H as f32 - 1.0),
                ]
            })
            .collect();
        if layout == "shuffled" {
            use rand::seq::SliceRandom;
            uv.shuffle(&mut rng);
        }
        let visible = vec![true; n];
        let mut state = MpState::new(n, cfg.temporal.initial_motion_prob);
        for m in state.motion_prob.iter_mut() {
            *m = rng.random_range(0.0..1.0);
        }
        let input = KeyframeInput {
            image_width: W,
            image_height: H,
            features: &features,
            prior: Some(&prior),
            prior_refreshed: false,
            gaussians: GaussianViews {
                uv: &uv,
                visible: &visible,
            },
        };
        group.bench_function(format!("{n}_gaussians_1500_features_{layout}"), |b| {
            b.iter(|| update(&cfg, &mut state, &input).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench_update);
criterion_main!(benches);
