//! One MP update (feature MP + association + fusion + temporal update + labels + medians) for
//! 100k and 1M Gaussians with 1500 features on a 640×480 keyframe (SPEC targets on 2 cores:
//! ≤ 3 ms and ≤ 20 ms). All Gaussians visible; a person instance covers a fifth of the image;
//! 1500 features with ORB's level mix, 10 % unmatched.
//!
//! Layouts: `raster` stores Gaussians in the order mapping creates them (back-projected pixels
//! in raster order, SPEC's "SLAM-like" scenes, sub-pixel jitter); `shuffled` is the same set in
//! random order, the cache worst case. Updates go through `update_with_workspace` with one
//! `MpWorkspace` kept across iterations, as the owner of the state (mapping) would.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Benchmark binary: a failed set-up aborts it.

use criterion::{criterion_group, criterion_main, Criterion};
#[path = "common/mp_scene.rs"]
mod mp_scene;

use dags_core::mp::{update_with_workspace, MpConfig, MpWorkspace};
use mp_scene::{gaussians, keyframe, keyframe_input};
use rand::SeedableRng;

fn bench_update(c: &mut Criterion) {
    let cfg = MpConfig::default();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let (features, prior) = keyframe(&mut rng);
    let mut group = c.benchmark_group("mp_update");
    group.sample_size(20);
    for (n, layout) in [
        (100_000usize, "raster"),
        (1_000_000, "raster"),
        (100_000, "shuffled"),
        (1_000_000, "shuffled"),
    ] {
        let (uv, mut state) = gaussians(&cfg, n, layout, &mut rng);
        let visible = vec![true; n];
        let mut workspace = MpWorkspace::new();
        let input = keyframe_input(&features, &prior, &uv, &visible);
        group.bench_function(format!("{n}_gaussians_1500_features_{layout}"), |b| {
            b.iter(|| update_with_workspace(&cfg, &mut state, &input, &mut workspace).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench_update);
criterion_main!(benches);
