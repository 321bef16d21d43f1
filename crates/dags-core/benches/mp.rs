//! One MP update (feature MP + association + fusion + temporal update + labels + medians) for
//! 100k and 1M Gaussians with 1500 features on a 640×480 keyframe (SPEC targets on 2 cores:
//! ≤ 3 ms and ≤ 20 ms). All Gaussians visible; a person instance covers a fifth of the image;
//! 1500 features with ORB's level mix, 10 % unmatched.
//!
//! Layouts: `raster` stores Gaussians in the order mapping creates them (back-projected pixels
//! in raster order, SPEC's "SLAM-like" scenes, sub-pixel jitter); `shuffled` is the same set in
//! random order, the cache worst case; `reordered` is the shuffled set stored in a
//! [`GaussianMap`] (means back-projected on a 2 m plane with ±5 cm relief) after
//! `GaussianMap::reorder` (Morton order of the means), what a grown map runs in. Updates go through `update_with_workspace` with one
//! `MpWorkspace` kept across iterations, as the owner of the state (mapping) would.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Benchmark binary: a failed set-up aborts it.

use criterion::{criterion_group, criterion_main, Criterion};
#[path = "common/mp_scene.rs"]
mod mp_scene;

use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::Pose;
use dags_core::map::views::project_views;
use dags_core::map::{GaussianMap, GaussianOrigin};
use dags_core::mp::{update_with_workspace, MpConfig, MpWorkspace};
use dags_core::raster::Gaussians;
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
    // The shuffled 1M set, stored in a Gaussian map and Morton-reordered.
    let n = 1_000_000;
    let (uv, state) = gaussians(&cfg, n, "shuffled", &mut rng);
    let k = PinholeCamera::new(525.0, 525.0, 319.5, 239.5, 640, 480).unwrap();
    let mut g = Gaussians::default();
    for (i, p) in uv.iter().enumerate() {
        let z = 2.0 + 0.05 * ((i % 97) as f64 / 97.0 - 0.5);
        let pc = k.unproject(f64::from(p[0]), f64::from(p[1]), z);
        g.means.push([pc.x as f32, pc.y as f32, pc.z as f32]);
        g.log_scales.push([-5.0; 3]);
        g.quats.push([1.0, 0.0, 0.0, 0.0]);
        g.opacity_logits.push(0.0);
        g.sh.push([0.0; 3]);
        g.motion_prob.push(state.motion_prob[i]);
    }
    let origin = vec![
        GaussianOrigin {
            keyframe: 0,
            pixel: [0, 0]
        };
        n
    ];
    let mut map = GaussianMap::new(0).unwrap();
    map.extend(g, &origin).unwrap();
    map.reorder().unwrap();
    let views = project_views(&k, &Pose::identity(), &map.params().means, None, 0.01);
    let visible = vec![true; n];
    let mut workspace = MpWorkspace::new();
    let input = keyframe_input(&features, &prior, &views.uv, &visible);
    group.bench_function(format!("{n}_gaussians_1500_features_reordered"), |b| {
        b.iter(|| update_with_workspace(&cfg, map.mp_mut(), &input, &mut workspace).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench_update);
criterion_main!(benches);
