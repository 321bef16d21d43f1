//! Per-stage timings of the CPU rasteriser on the SLAM-like benchmark scene:
//! `cargo run -p dags-core --release --example raster_timing -- [N] [repeats]`.

use std::time::Instant;

/// Process CPU time in seconds (all threads), from /proc/self/stat (Linux; 0 elsewhere).
/// Wall time on a shared machine depends on the load; CPU time much less so.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks: f64 = fields.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0)
        + fields.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    ticks / 100.0
}

use dags_core::raster::project::{project_gaussians, CameraParams};
use dags_core::raster::rasterize::{rasterize_backward, rasterize_forward};
use dags_core::raster::synthetic::slam_scene;
use dags_core::raster::tiles::{bin_gaussians, TileBins};
use dags_core::raster::{CpuRasterizer, OutputGrads, RenderOptions};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let repeats: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10);
    let (g, cam) = slam_scene(n, 640, 480);
    let opts = RenderOptions::default();
    let params = CameraParams::<f32>::new(&cam);
    let mut projected = Vec::new();
    let mut bins = TileBins::default();
    let mut pixels = Vec::new();
    let mut weights = Vec::new();
    let mut entry_grads = Vec::new();
    let grads = OutputGrads::<f32> {
        color: vec![[1e-6; 3]; cam.pixel_count()],
        depth: vec![1e-7; cam.pixel_count()],
        alpha: Vec::new(),
    };
    let mut t = [0.0f64; 4];
    let mut cpu = [0.0f64; 4];
    for _ in 0..repeats {
        let s = Instant::now();
        let c = cpu_seconds();
        project_gaussians(&g, &params, &opts, &mut projected);
        t[0] += s.elapsed().as_secs_f64();
        cpu[0] += cpu_seconds() - c;
        let s = Instant::now();
        let c = cpu_seconds();
        bin_gaussians(&projected, params.tiles_x(), params.tiles_y(), &mut bins);
        t[1] += s.elapsed().as_secs_f64();
        cpu[1] += cpu_seconds() - c;
        let s = Instant::now();
        rasterize_forward(
            &projected,
            &bins,
            640,
            480,
            &opts,
            &mut pixels,
            &mut weights,
        );
        t[2] += s.elapsed().as_secs_f64();
        cpu[2] += cpu_seconds() - c;
        let s = Instant::now();
        let c = cpu_seconds();
        rasterize_backward(
            &projected,
            &bins,
            640,
            480,
            &opts,
            &pixels,
            &grads.color,
            &grads.depth,
            &grads.alpha,
            &mut entry_grads,
        );
        t[3] += s.elapsed().as_secs_f64();
        cpu[3] += cpu_seconds() - c;
    }
    let ms = |x: f64| 1e3 * x / repeats as f64;
    println!(
        "N={n}: intersections {}, project {:.2} ms, bin+sort {:.2} ms, blend {:.2} ms, blend backward {:.2} ms",
        bins.intersection_count(),
        ms(t[0]),
        ms(t[1]),
        ms(t[2]),
        ms(t[3])
    );
    println!(
        "  CPU time: project {:.1} ms, bin+sort {:.1} ms, blend {:.1} ms, blend backward {:.1} ms",
        ms(cpu[0]),
        ms(cpu[1]),
        ms(cpu[2]),
        ms(cpu[3])
    );
    let mut r = CpuRasterizer::new();
    let (mut f, mut fb) = (0.0, 0.0);
    let c0 = cpu_seconds();
    for _ in 0..repeats {
        let s = Instant::now();
        let out = r.forward(&g, &cam, &opts).expect("render");
        f += s.elapsed().as_secs_f64();
        let mean_alpha: f32 = out.alpha.iter().sum::<f32>() / out.alpha.len() as f32;
        std::hint::black_box(mean_alpha);
        let s = Instant::now();
        r.backward(&g, &cam, &opts, &grads).expect("backward");
        fb += s.elapsed().as_secs_f64();
    }
    let full_cpu = cpu_seconds() - c0;
    let out = r.forward(&g, &cam, &opts).expect("render");
    let mean_alpha: f32 = out.alpha.iter().sum::<f32>() / out.alpha.len() as f32;
    println!(
        "full forward {:.2} ms, backward {:.2} ms, forward+backward {:.2} ms (mean alpha {mean_alpha:.3})",
        ms(f),
        ms(fb),
        ms(f + fb)
    );
    println!("  CPU time forward+backward {:.1} ms", ms(full_cpu));
}
