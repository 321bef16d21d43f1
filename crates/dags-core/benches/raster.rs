//! Criterion benchmarks of the CPU rasteriser at 640×480 on SLAM-like scenes (SPEC,
//! Rasteriser): forward, and forward + backward, for 20k, 100k and 300k Gaussians.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Benchmark binary: a failed set-up aborts it.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dags_core::raster::synthetic::slam_scene;
use dags_core::raster::{CpuRasterizer, OutputGrads, RenderOptions};
use std::time::Duration;

fn bench_raster(c: &mut Criterion) {
    let mut group = c.benchmark_group("raster_cpu_640x480");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4));
    let opts = RenderOptions::default();
    for n in [20_000usize, 100_000, 300_000] {
        let (g, cam) = slam_scene(n, 640, 480);
        let mut r = CpuRasterizer::new();
        let out = r.forward(&g, &cam, &opts).expect("render");
        let pixels = cam.pixel_count();
        // A photometric-style loss gradient: sign of (render − 0.5) per channel, plus depth.
        let grads = OutputGrads {
            color: out
                .color
                .iter()
                .map(|c| c.map(|v| if v > 0.5 { 1.0 } else { -1.0 } / pixels as f32))
                .collect(),
            depth: vec![0.1 / pixels as f32; pixels],
            alpha: Vec::new(),
        };
        group.bench_with_input(BenchmarkId::new("forward", n), &n, |b, _| {
            b.iter(|| r.forward(&g, &cam, &opts).expect("render"))
        });
        group.bench_with_input(BenchmarkId::new("forward_backward", n), &n, |b, _| {
            b.iter(|| {
                r.forward(&g, &cam, &opts).expect("render");
                r.backward(&g, &cam, &opts, &grads).expect("backward")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_raster);
criterion_main!(benches);
