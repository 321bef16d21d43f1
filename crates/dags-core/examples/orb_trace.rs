//! Wall and process-CPU time of ORB extraction and of the whole tracker per rendered 640×480
//! frame (the CPU figure is what one core costs on a loaded machine). Run with
//! `RAYON_NUM_THREADS=1`; KORNIA_ORB_TRACE=1 prints kornia's per-level breakdown.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Example binary: a failed set-up aborts it.
use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::se3::Pose;
use dags_core::tracking::features::{rgb_to_gray, OrbConfig, OrbExtractor};
use dags_core::tracking::test_scene::render;
use dags_core::tracking::{FrameInput, Tracker, TrackingConfig};
use kornia_image::{Image, ImageSize};
use kornia_imgproc::filter::gaussian_blur_u8;
use kornia_imgproc::interpolation::InterpolationMode;
use kornia_imgproc::resize::resize_fast_u8;

fn ms(t: std::time::Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Process CPU time (user + system) in ms, from /proc/self/stat (10 ms ticks).
fn cpu_ms() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) * 10.0
}

fn main() {
    let cam = PinholeCamera::new(525.0, 525.0, 319.5, 239.5, 640, 480).unwrap();
    let f = render(&cam, &Pose::identity(), None);
    let orb = OrbExtractor::new(OrbConfig::default()).unwrap();
    let g = rgb_to_gray(&f.rgb, 640, 480).unwrap();
    let img = Image::<u8, 1>::new(
        ImageSize {
            width: 640,
            height: 480,
        },
        g.clone(),
    )
    .unwrap();
    let (c0, t0) = (cpu_ms(), std::time::Instant::now());
    let n = 30;
    for _ in 0..n {
        std::hint::black_box(orb.extract(&g, 640, 480).unwrap());
    }
    println!(
        "ORB x{n}: wall {:.1} ms/frame, process CPU {:.1} ms/frame",
        ms(t0) / n as f64,
        (cpu_ms() - c0) / n as f64
    );
    // Whole tracker on a rendered path, forward and back.
    let path = |i: usize| {
        let t = i as f64;
        dags_core::geometry::se3::from_rt(
            dags_core::geometry::so3::exp(&nalgebra::Vector3::new(
                0.004 * t,
                0.006 * t,
                -0.002 * t,
            ))
            .matrix(),
            &nalgebra::Vector3::new(0.012 * t, -0.005 * t, 0.01 * t),
        )
        .inverse()
    };
    let frames: Vec<_> = (0..6).map(|i| render(&cam, &path(i), None)).collect();
    let mut tracker = Tracker::new(cam, TrackingConfig::default()).unwrap();
    let mut map = dags_core::map::SlamMap::new(dags_core::map::MapConfig::default()).unwrap();
    let (c0, t0) = (cpu_ms(), std::time::Instant::now());
    let mut split = [0.0f64; 3];
    for i in 0..n {
        let k = [0, 1, 2, 3, 4, 5, 4, 3, 2, 1][i % 10];
        let r = tracker
            .track(
                &mut map,
                &FrameInput::new(i as f64, &frames[k].rgb, &frames[k].depth),
            )
            .unwrap();
        split[0] += r.features_ms;
        split[1] += r.matching_ms;
        split[2] += r.pose_ms;
    }
    println!(
        "track x{n}: wall {:.1} ms/frame (features {:.1}, matching {:.1}, pose {:.1}), process CPU {:.1} ms/frame",
        ms(t0) / n as f64,
        split[0] / n as f64,
        split[1] / n as f64,
        split[2] / n as f64,
        (cpu_ms() - c0) / n as f64
    );
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let mut small = Image::from_size_val(
            ImageSize {
                width: 533,
                height: 400,
            },
            0u8,
        )
        .unwrap();
        resize_fast_u8(&img, &mut small, InterpolationMode::Bilinear).unwrap();
        let t_resize = ms(t);
        let t = std::time::Instant::now();
        let mut blurred = Image::from_size_val(img.size(), 0u8).unwrap();
        gaussian_blur_u8(&img, &mut blurred, (7, 7), (2.0, 2.0)).unwrap();
        let t_blur = ms(t);
        let t = std::time::Instant::now();
        let feats = orb.extract(&g, 640, 480).unwrap();
        println!(
            "resize 640->533 {t_resize:.2} ms, blur7 640x480 {t_blur:.2} ms, orb {:.2} ms, {} features",
            ms(t),
            feats.len()
        );
    }
}
