//! CPU time (not wall time) of one MP update, from /proc/self/stat: on a shared machine the wall
//! time of `benches/mp.rs` mostly measures the other builders' load, while the CPU time of the
//! same work is close to what an idle machine needs. Same scene as `benches/mp.rs` (raster and
//! shuffled layouts). Run with `RAYON_NUM_THREADS=1` for the single-core cost; the 2-core
//! wall-time estimate is that cost / 2 (the update is data-parallel over Gaussians except for
//! the per-feature step, < 0.5 ms).

#![allow(clippy::unwrap_used, clippy::expect_used)] // Benchmark binary: a failed set-up aborts it.

#[path = "common/mp_scene.rs"]
mod mp_scene;

use dags_core::mp::{update_with_workspace, MpConfig, MpWorkspace};
use mp_scene::{gaussians, keyframe, keyframe_input};
use rand::SeedableRng;

fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let fields: Vec<&str> = after.split_whitespace().collect();
    // Fields 14 and 15 of stat (utime, stime) are at 11 and 12 after the command name.
    let ticks: f64 = fields
        .get(11..13)
        .map(|f| f.iter().filter_map(|x| x.parse::<f64>().ok()).sum())
        .unwrap_or(0.0);
    ticks / 100.0
}

fn main() {
    let cfg = MpConfig::default();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let (features, prior) = keyframe(&mut rng);
    for (n, layout, reps) in [
        (100_000usize, "raster", 200),
        (1_000_000, "raster", 30),
        (100_000, "shuffled", 200),
        (1_000_000, "shuffled", 30),
    ] {
        let (uv, mut state) = gaussians(&cfg, n, layout, &mut rng);
        let visible = vec![true; n];
        let mut workspace = MpWorkspace::new();
        let input = keyframe_input(&features, &prior, &uv, &visible);
        update_with_workspace(&cfg, &mut state, &input, &mut workspace).expect("warm-up");
        let (c0, t0) = (cpu_seconds(), std::time::Instant::now());
        for _ in 0..reps {
            update_with_workspace(&cfg, &mut state, &input, &mut workspace).expect("update");
        }
        let cpu_ms = (cpu_seconds() - c0) * 1e3 / reps as f64;
        let wall_ms = t0.elapsed().as_secs_f64() * 1e3 / reps as f64;
        let c1 = cpu_seconds();
        for _ in 0..reps {
            std::hint::black_box(dags_core::mp::masked_median(&state.uncertainty, &visible));
        }
        let median_ms = (cpu_seconds() - c1) * 1e3 / reps as f64;
        println!("  of which one Ū median ≈ {median_ms:.2} ms cpu");
        println!(
            "{n:>8} gaussians {layout:>8}: cpu {cpu_ms:7.2} ms/update, wall {wall_ms:7.2} ms \
             ({} threads)",
            rayon::current_num_threads()
        );
    }
}
