//! Criterion benchmarks of the wgpu rasteriser (SPEC, Rasteriser benchmark scenes): forward
//! and forward + backward at 640x480 on SLAM-like scenes of 20k, 100k and 300k Gaussians
//! (`dags_core::raster::synthetic::slam_scene`, the scene the CPU benchmarks use: a
//! back-projected synthetic RGB-D frame with pixel-footprint scales, seen from a nearby pose). Times include uploading the Gaussians and reading every output back, as the
//! `Rasterizer` trait does.
//!
//! `DAGS_BENCH_SIZES=20000,100000` picks the scene sizes; `DAGS_BENCH_SECONDS` the measurement
//! time per benchmark (default 5). Without an adapter the benchmark fails loudly unless
//! `DAGS_REQUIRE_GPU=0`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Benchmark binary: a failed set-up aborts it.

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use dags_core::raster::{OutputGrads, Rasterizer, RenderOptions};
use dags_raster_wgpu::testing::{default_context_for_test, slam_scene};
use dags_raster_wgpu::WgpuRasterizer;

fn sizes() -> Vec<usize> {
    std::env::var("DAGS_BENCH_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![20_000, 100_000, 300_000])
}

fn bench(c: &mut Criterion) {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    eprintln!("wgpu adapter: {}", ctx.describe());
    let seconds: u64 = std::env::var("DAGS_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let mut rasterizer = WgpuRasterizer::with_context(ctx).expect("wgpu rasteriser");
    let options = RenderOptions::default();
    let mut group = c.benchmark_group("wgpu_raster_640x480");
    group.sample_size(10);
    group.warm_up_time(Duration::from_secs(1));
    group.measurement_time(Duration::from_secs(seconds));
    for n in sizes() {
        let (gaussians, camera) = slam_scene(n, 640, 480);
        let pixels = camera.pixel_count();
        let grads = OutputGrads {
            color: vec![[0.01, -0.02, 0.015]; pixels],
            depth: vec![0.005; pixels],
            alpha: vec![-0.01; pixels],
        };
        let out = rasterizer
            .forward(&gaussians, &camera, &options)
            .expect("forward");
        let covered = out.alpha.iter().filter(|&&a| a > 0.5).count();
        eprintln!(
            "scene {n}: {} intersections, {:.1} % of pixels with alpha > 0.5",
            rasterizer.stats().intersections,
            100.0 * covered as f64 / pixels as f64
        );
        group.bench_function(BenchmarkId::new("forward", n), |b| {
            b.iter(|| {
                rasterizer
                    .forward(&gaussians, &camera, &options)
                    .expect("forward")
            })
        });
        group.bench_function(BenchmarkId::new("forward_backward", n), |b| {
            b.iter(|| {
                rasterizer
                    .forward(&gaussians, &camera, &options)
                    .expect("forward");
                rasterizer
                    .backward(&gaussians, &camera, &options, &grads)
                    .expect("backward")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
