//! Tracking cost per 640×480 frame, split into features (grey + ORB), guided matching and pose
//! (LM on ~600 correspondences), plus the whole `Tracker::track` call on a rendered sequence.
//! Run on one core: `RAYON_NUM_THREADS=1 cargo bench -p dags-core --bench tracking`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Benchmark binary: a failed set-up aborts it.

use criterion::{criterion_group, criterion_main, Criterion};
use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::se3::{self, Pose};
use dags_core::geometry::so3;
use dags_core::tracking::features::{rgb_to_gray, OrbConfig, OrbExtractor};
use dags_core::tracking::matching::{match_guided, MatchConfig, Projection};
use dags_core::tracking::pose::{refine_pose, Correspondence, PoseConfig};
use dags_core::tracking::test_scene::{render, Rendered};
use dags_core::tracking::{FrameInput, Tracker, TrackingConfig};
use nalgebra::{Point3, Vector2, Vector3};
use std::hint::black_box;

fn camera() -> PinholeCamera {
    PinholeCamera::new(525.0, 525.0, 319.5, 239.5, 640, 480).unwrap()
}

fn path(i: usize) -> Pose {
    let t = i as f64;
    se3::from_rt(
        so3::exp(&Vector3::new(0.004 * t, 0.006 * t, -0.002 * t)).matrix(),
        &Vector3::new(0.012 * t, -0.005 * t, 0.01 * t),
    )
    .inverse()
}

fn bench(c: &mut Criterion) {
    let cam = camera();
    let frames: Vec<Rendered> = (0..8).map(|i| render(&cam, &path(i), None)).collect();
    let (w, h) = (640, 480);
    let orb = OrbExtractor::new(OrbConfig::default()).unwrap();
    let gray0 = rgb_to_gray(&frames[0].rgb, w, h).unwrap();
    let gray1 = rgb_to_gray(&frames[1].rgb, w, h).unwrap();

    c.bench_function("features_640x480", |b| {
        b.iter(|| {
            let g = rgb_to_gray(black_box(&frames[0].rgb), w, h).unwrap();
            orb.extract(&g, w, h).unwrap()
        })
    });

    // Guided matching: frame-0 features as map points, projected into frame 1.
    let f0 = orb.extract(&gray0, w, h).unwrap();
    let f1 = orb.extract(&gray1, w, h).unwrap();
    let rel = path(1) * path(0).inverse();
    let mut projections = Vec::new();
    let mut points = Vec::new();
    for i in 0..f0.len() {
        let kp = f0.keypoints[i];
        let idx = kp[1].round() as usize * w + kp[0].round() as usize;
        let z = frames[0].depth[idx.min(w * h - 1)] as f64;
        let pw =
            (path(0).inverse() * Point3::from(cam.unproject(kp[0] as f64, kp[1] as f64, z))).coords;
        let pc = rel * Point3::from(cam.unproject(kp[0] as f64, kp[1] as f64, z));
        if let Some(uv) = cam.project(&pc.coords) {
            projections.push(Projection {
                uv: [uv.x as f32, uv.y as f32],
                octave: f0.octaves[i],
                descriptor: f0.descriptors[i],
            });
            points.push(pw);
        }
    }
    let cfg = MatchConfig::default();
    c.bench_function("guided_matching_1200", |b| {
        b.iter(|| match_guided(black_box(&projections), &f1, w, h, &cfg, 1.0))
    });

    // Pose: LM from the constant-velocity guess on the guided matches.
    let matches = match_guided(&projections, &f1, w, h, &cfg, 1.0);
    let corrs: Vec<Correspondence> = matches
        .iter()
        .map(|&(pi, fi, _)| {
            let kp = f1.keypoints[fi];
            let idx = kp[1].round() as usize * w + kp[0].round() as usize;
            Correspondence {
                point_world: points[pi],
                uv: Vector2::new(kp[0] as f64, kp[1] as f64),
                depth: Some(frames[1].depth[idx.min(w * h - 1)] as f64),
                octave: f1.octaves[fi],
                aligned: false,
                motion_prob: 0.05,
            }
        })
        .collect();
    eprintln!(
        "{} features, {} projections, {} correspondences",
        f1.len(),
        projections.len(),
        corrs.len()
    );
    let guess = path(0);
    let pose_cfg = PoseConfig::default();
    c.bench_function("pose_lm", |b| {
        b.iter(|| refine_pose(&cam, black_box(&guess), &corrs, None, &pose_cfg).unwrap())
    });

    c.bench_function("track_frame_640x480", |b| {
        let mut tracker = Tracker::new(cam, TrackingConfig::default()).unwrap();
        let mut map = dags_core::map::SlamMap::new(dags_core::map::MapConfig::default()).unwrap();
        let mut i = 0usize;
        b.iter(|| {
            // Forward and back along the rendered path so the motion stays smooth.
            let k = i % 14;
            let f = &frames[if k < 8 { k } else { 14 - k }];
            i += 1;
            tracker
                .track(&mut map, &FrameInput::new(i as f64, &f.rgb, &f.depth))
                .unwrap()
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
