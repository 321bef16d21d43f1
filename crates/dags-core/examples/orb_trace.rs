//! Times ORB extraction on a rendered 640×480 frame and its kornia building blocks (set
//! KORNIA_ORB_TRACE=1 for kornia's per-level breakdown).
use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::se3::Pose;
use dags_core::tracking::features::{rgb_to_gray, OrbConfig, OrbExtractor};
use dags_core::tracking::test_scene::render;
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
