//! Criterion benchmark of the Brown–Conrady undistortion remap at 640×480 with TUM freiburg1's
//! calibration: building the table (once per sequence), and remapping one colour frame
//! (bilinear, RGB) and one depth frame (nearest).

#![allow(clippy::unwrap_used, clippy::expect_used)] // Benchmark binary: a failed set-up aborts it.

use criterion::{criterion_group, criterion_main, Criterion};
use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::distortion::{BrownConrady, UndistortMap};
use std::hint::black_box;
use std::time::Duration;

fn bench_undistort(c: &mut Criterion) {
    let camera = PinholeCamera::new(517.3, 516.5, 318.6, 255.3, 640, 480).expect("camera");
    let model = BrownConrady::new([0.2624, -0.9531, -0.0054, 0.0026, 1.1633]).expect("model");
    let map = UndistortMap::new(&camera, model).expect("table");
    let pixels = 640 * 480;
    let rgb: Vec<u8> = (0..pixels * 3).map(|i| (i * 31 % 251) as u8).collect();
    let depth: Vec<f32> = (0..pixels)
        .map(|i| {
            if i % 17 == 0 {
                0.0
            } else {
                0.5 + (i % 4000) as f32 * 1e-3
            }
        })
        .collect();
    let mut group = c.benchmark_group("undistort_640x480");
    group
        .sample_size(30)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    group.bench_function("table", |b| {
        b.iter(|| UndistortMap::new(black_box(&camera), model).expect("table"))
    });
    group.bench_function("colour_rgb", |b| {
        b.iter(|| map.remap_colour(black_box(&rgb), 3).expect("colour"))
    });
    group.bench_function("depth", |b| {
        b.iter(|| map.remap_depth(black_box(&depth)).expect("depth"))
    });
    group.finish();
}

criterion_group!(benches, bench_undistort);
criterion_main!(benches);
