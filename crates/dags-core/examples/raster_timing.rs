//! Per-stage timings of the CPU rasteriser on the SLAM-like benchmark scene:
//! `cargo run -p dags-core --release --example raster_timing -- [N] [repeats]`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Example binary: a failed set-up aborts it.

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
    // Per stage: mean and minimum wall time over the repeats (the minimum is what a shared
    // machine's load disturbs least), and mean process CPU time (all threads).
    let mut t = [0.0f64; 4];
    let mut t_min = [f64::INFINITY; 4];
    let mut cpu = [0.0f64; 4];
    let mut stage = |i: usize, f: &mut dyn FnMut()| {
        let s = Instant::now();
        let c = cpu_seconds();
        f();
        let e = s.elapsed().as_secs_f64();
        t[i] += e;
        t_min[i] = t_min[i].min(e);
        cpu[i] += cpu_seconds() - c;
    };
    for _ in 0..repeats {
        stage(0, &mut || {
            project_gaussians(&g, &params, &opts, &mut projected)
        });
        stage(1, &mut || {
            bin_gaussians(&projected, params.tiles_x(), params.tiles_y(), &mut bins)
        });
        stage(2, &mut || {
            rasterize_forward(
                &projected,
                &bins,
                640,
                480,
                &opts,
                &mut pixels,
                &mut weights,
            )
        });
        stage(3, &mut || {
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
            )
        });
    }
    let ms = |x: f64| 1e3 * x / repeats as f64;
    let names = ["project", "bin+sort", "blend", "blend backward"];
    println!("N={n}: intersections {}", bins.intersection_count());
    for i in 0..4 {
        println!(
            "  {:<15} mean {:7.2} ms  min {:7.2} ms  CPU {:7.1} ms",
            names[i],
            ms(t[i]),
            1e3 * t_min[i],
            ms(cpu[i])
        );
    }
    let mut r = CpuRasterizer::new();
    let (mut f, mut fb) = (0.0, 0.0);
    let (mut f_min, mut b_min) = (f64::INFINITY, f64::INFINITY);
    let c0 = cpu_seconds();
    for _ in 0..repeats {
        let s = Instant::now();
        let out = r.forward(&g, &cam, &opts).expect("render");
        let e = s.elapsed().as_secs_f64();
        f += e;
        f_min = f_min.min(e);
        let mean_alpha: f32 = out.alpha.iter().sum::<f32>() / out.alpha.len() as f32;
        std::hint::black_box(mean_alpha);
        let s = Instant::now();
        r.backward(&g, &cam, &opts, &grads).expect("backward");
        let e = s.elapsed().as_secs_f64();
        fb += e;
        b_min = b_min.min(e);
    }
    let full_cpu = cpu_seconds() - c0;
    let out = r.forward(&g, &cam, &opts).expect("render");
    let mean_alpha: f32 = out.alpha.iter().sum::<f32>() / out.alpha.len() as f32;
    println!(
        "  full forward mean {:.2} ms (min {:.2}), backward mean {:.2} ms (min {:.2}), \
         forward+backward mean {:.2} ms (min {:.2}); mean alpha {mean_alpha:.3}",
        ms(f),
        1e3 * f_min,
        ms(fb),
        1e3 * b_min,
        ms(f + fb),
        1e3 * (f_min + b_min)
    );
    println!("  CPU time forward+backward {:.1} ms", ms(full_cpu));
}
