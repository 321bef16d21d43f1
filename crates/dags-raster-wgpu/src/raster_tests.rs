//! wgpu vs CPU reference agreement (forward outputs, contribution records, every gradient
//! group and the pose) on random scenes, plus the edge cases of the rasteriser issue: zero
//! Gaussians, all behind the camera, 1x1 and non-multiple-of-16 sizes, NaN input rejected,
//! a Gaussian larger than the image, intersection-buffer growth. Both float-atomic variants.

use std::sync::Arc;

use dags_core::raster::{
    CpuRasterizer, Gaussians, OutputGrads, ParamGrads, Rasterizer, RenderCamera, RenderOptions,
    RenderOutput,
};
use dags_core::CoreError;

use crate::context::{ContextOptions, GpuContext};
use crate::raster::WgpuRasterizer;
use crate::testing::{
    context_for_test, default_context_for_test, random_scene, test_camera, SceneRng,
};

/// Largest |a - b| over two equally long sequences, and where it is.
fn max_abs_diff(
    a: impl IntoIterator<Item = f32>,
    b: impl IntoIterator<Item = f32>,
) -> (f32, usize) {
    let mut worst = (0f32, 0usize);
    for (i, (x, y)) in a.into_iter().zip(b).enumerate() {
        let d = (x - y).abs();
        assert!(d.is_finite(), "non-finite difference at {i}: {x} vs {y}");
        if d > worst.0 {
            worst = (d, i);
        }
    }
    worst
}

fn flat3(v: &[[f32; 3]]) -> Vec<f32> {
    v.iter().flatten().copied().collect()
}

fn assert_close(what: &str, gpu: &[f32], cpu: &[f32], atol: f32, rtol: f32) {
    assert_eq!(gpu.len(), cpu.len(), "{what}: lengths differ");
    let scale = cpu.iter().fold(0f32, |m, v| m.max(v.abs()));
    let (diff, at) = max_abs_diff(gpu.iter().copied(), cpu.iter().copied());
    let tol = atol + rtol * scale;
    assert!(
        diff <= tol,
        "{what}: max |gpu - cpu| = {diff} at {at} (gpu {}, cpu {}), tolerance {tol} (scale {scale})",
        gpu[at],
        cpu[at]
    );
}

fn assert_forward_agrees(gpu: &RenderOutput, cpu: &RenderOutput) {
    assert_eq!((gpu.width, gpu.height), (cpu.width, cpu.height));
    assert_close("color", &flat3(&gpu.color), &flat3(&cpu.color), 2e-4, 0.0);
    assert_close("depth (D_acc)", &gpu.depth, &cpu.depth, 2e-4, 1e-4);
    assert_close("alpha", &gpu.alpha, &cpu.alpha, 2e-4, 0.0);
    assert_close(
        "static weight",
        &gpu.static_weight,
        &cpu.static_weight,
        5e-4,
        0.0,
    );
    assert_close(
        "summed blending weight per Gaussian",
        &gpu.gaussian_weight,
        &cpu.gaussian_weight,
        1e-3,
        1e-4,
    );
    assert_eq!(gpu.contributors.len(), cpu.contributors.len());
    for (g, c) in gpu.contributors.iter().zip(&cpu.contributors) {
        assert_eq!(g.pixel, c.pixel);
        assert_eq!(g.ids.len(), c.ids.len(), "contributors of {:?}", c.pixel);
        for (k, (gw, cw)) in g.weights.iter().zip(&c.weights).enumerate() {
            assert!(
                (gw - cw).abs() <= 1e-4,
                "contributor weight {k} of {:?}",
                c.pixel
            );
        }
        // Ids agree wherever neighbouring weights are not (numerically) tied.
        for k in 0..c.ids.len() {
            let tied = |j: usize| j < c.weights.len() && (c.weights[j] - c.weights[k]).abs() < 1e-5;
            let tied_before = k > 0 && tied(k - 1);
            if !tied_before && !tied(k + 1) {
                assert_eq!(g.ids[k], c.ids[k], "contributor {k} of {:?}", c.pixel);
            }
        }
    }
}

fn assert_backward_agrees(gpu: &ParamGrads, cpu: &ParamGrads) {
    let (atol, rtol) = (1e-5, 2e-3);
    assert_close(
        "grad means",
        &flat3(&gpu.means),
        &flat3(&cpu.means),
        atol,
        rtol,
    );
    assert_close(
        "grad log_scales",
        &flat3(&gpu.log_scales),
        &flat3(&cpu.log_scales),
        atol,
        rtol,
    );
    let quats = |g: &ParamGrads| g.quats.iter().flatten().copied().collect::<Vec<f32>>();
    assert_close("grad quats", &quats(gpu), &quats(cpu), atol, rtol);
    assert_close(
        "grad opacity_logits",
        &gpu.opacity_logits,
        &cpu.opacity_logits,
        atol,
        rtol,
    );
    assert_close("grad sh", &flat3(&gpu.sh), &flat3(&cpu.sh), atol, rtol);
    let m2 = |g: &ParamGrads| g.means2d.iter().flatten().copied().collect::<Vec<f32>>();
    assert_close("grad means2d", &m2(gpu), &m2(cpu), atol, rtol);
    assert_close("grad pose", &gpu.pose, &cpu.pose, atol, rtol);
}

fn random_output_grads(seed: u64, pixels: usize) -> OutputGrads {
    let mut rng = SceneRng::new(seed);
    let mut u = || rng.uniform(-1.0, 1.0) as f32;
    OutputGrads {
        color: (0..pixels).map(|_| [u(), u(), u()]).collect(),
        depth: (0..pixels).map(|_| 0.3 * u()).collect(),
        alpha: (0..pixels).map(|_| u()).collect(),
    }
}

struct Case {
    seed: u64,
    n: usize,
    degree: u32,
    width: u32,
    height: u32,
}

fn scene(case: &Case) -> (Gaussians, RenderCamera) {
    let mut rng = SceneRng::new(case.seed);
    let camera = test_camera(case.width, case.height, &mut rng).unwrap();
    let gaussians = random_scene(case.seed, case.n, case.degree, &camera);
    (gaussians, camera)
}

fn options_with_contributors(camera: &RenderCamera) -> RenderOptions {
    let (w, h) = (camera.width(), camera.height());
    RenderOptions {
        contributor_pixels: vec![[0, 0], [w / 2, h / 2], [w - 1, h - 1], [w / 3, (2 * h) / 3]],
        top_k: 5,
        ..RenderOptions::default()
    }
}

fn check_case(gpu: &mut WgpuRasterizer, case: &Case) {
    let (gaussians, camera) = scene(case);
    let options = options_with_contributors(&camera);
    let mut cpu = CpuRasterizer::new();
    let cpu_out = cpu.forward(&gaussians, &camera, &options).unwrap();
    let gpu_out = gpu.forward(&gaussians, &camera, &options).unwrap();
    assert_forward_agrees(&gpu_out, &cpu_out);
    let grads = random_output_grads(case.seed + 1, camera.pixel_count());
    let cpu_grads = cpu.backward(&gaussians, &camera, &options, &grads).unwrap();
    let gpu_grads = gpu.backward(&gaussians, &camera, &options, &grads).unwrap();
    assert_backward_agrees(&gpu_grads, &cpu_grads);
}

fn cases() -> Vec<Case> {
    vec![
        Case {
            seed: 1,
            n: 300,
            degree: 0,
            width: 64,
            height: 48,
        },
        Case {
            seed: 2,
            n: 500,
            degree: 3,
            width: 80,
            height: 60,
        },
        Case {
            seed: 3,
            n: 200,
            degree: 1,
            width: 37,
            height: 29,
        },
        Case {
            seed: 4,
            n: 150,
            degree: 2,
            width: 16,
            height: 16,
        },
        Case {
            seed: 5,
            n: 40,
            degree: 0,
            width: 1,
            height: 1,
        },
        Case {
            seed: 6,
            n: 2000,
            degree: 0,
            width: 97,
            height: 65,
        },
    ]
}

fn gpu_for(ctx: Arc<GpuContext>) -> WgpuRasterizer {
    WgpuRasterizer::with_context(ctx).unwrap()
}

#[test]
fn forward_and_backward_agree_with_cpu_reference() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    // One rasteriser for all cases: buffers are reused and grow between scenes.
    let mut gpu = gpu_for(ctx);
    for case in cases() {
        check_case(&mut gpu, &case);
    }
}

#[test]
fn compare_exchange_float_atomics_agree_with_cpu_reference() {
    let Some(ctx) = context_for_test(ContextOptions {
        force_cas_atomics: true,
    }) else {
        return;
    };
    assert!(!ctx.native_float_atomics);
    let mut gpu = gpu_for(ctx);
    for case in cases().iter().take(3) {
        check_case(&mut gpu, case);
    }
}

#[test]
fn gradients_with_partial_output_grads_agree() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut gpu = gpu_for(ctx);
    let (gaussians, camera) = scene(&Case {
        seed: 9,
        n: 400,
        degree: 0,
        width: 48,
        height: 40,
    });
    let options = RenderOptions::default();
    let full = random_output_grads(10, camera.pixel_count());
    let mut cpu = CpuRasterizer::new();
    // Only depth, only alpha, only colour: missing buffers mean zero.
    for grads in [
        OutputGrads {
            depth: full.depth.clone(),
            ..Default::default()
        },
        OutputGrads {
            alpha: full.alpha.clone(),
            ..Default::default()
        },
        OutputGrads {
            color: full.color.clone(),
            ..Default::default()
        },
    ] {
        let c = cpu.backward(&gaussians, &camera, &options, &grads).unwrap();
        let g = gpu.backward(&gaussians, &camera, &options, &grads).unwrap();
        assert_backward_agrees(&g, &c);
    }
}

#[test]
fn zero_gaussians_render_empty_images() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut gpu = gpu_for(ctx);
    let mut rng = SceneRng::new(0);
    let camera = test_camera(33, 17, &mut rng).unwrap();
    let gaussians = Gaussians::default();
    let out = gpu
        .forward(&gaussians, &camera, &RenderOptions::default())
        .unwrap();
    assert_eq!(out.color.len(), 33 * 17);
    assert!(out.color.iter().all(|c| *c == [0.0; 3]));
    assert!(out.depth.iter().chain(&out.alpha).all(|&v| v == 0.0));
    assert!(out.static_weight.iter().all(|&w| w == 1.0));
    let grads = random_output_grads(1, camera.pixel_count());
    let g = gpu
        .backward(&gaussians, &camera, &RenderOptions::default(), &grads)
        .unwrap();
    assert!(g.means.is_empty() && g.pose == [0.0; 6]);
}

#[test]
fn gaussians_behind_the_camera_are_culled() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut gpu = gpu_for(ctx);
    let mut rng = SceneRng::new(4);
    let camera = test_camera(40, 30, &mut rng).unwrap();
    let mut gaussians = random_scene(4, 100, 0, &camera);
    // Mirror every mean through the camera centre plane: all at negative depth.
    let cfw = camera.camera_from_world;
    let wfc = camera.world_from_camera();
    for m in gaussians.means.iter_mut() {
        let p = cfw * nalgebra::Point3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
        let q = wfc * nalgebra::Point3::new(p.x, p.y, -p.z.abs() - 0.1);
        *m = [q.x as f32, q.y as f32, q.z as f32];
    }
    let options = RenderOptions::default();
    let out = gpu.forward(&gaussians, &camera, &options).unwrap();
    assert_eq!(gpu.stats().intersections, 0);
    assert!(out.alpha.iter().all(|&a| a == 0.0));
    assert!(out.gaussian_weight.iter().all(|&w| w == 0.0));
    let grads = random_output_grads(2, camera.pixel_count());
    let g = gpu.backward(&gaussians, &camera, &options, &grads).unwrap();
    assert!(g.means.iter().flatten().all(|&v| v == 0.0));
    assert_eq!(g.pose, [0.0; 6]);
}

#[test]
fn non_finite_parameters_are_rejected_without_rendering() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut gpu = gpu_for(ctx);
    let (mut gaussians, camera) = scene(&Case {
        seed: 7,
        n: 20,
        degree: 0,
        width: 32,
        height: 32,
    });
    gaussians.log_scales[5][1] = f32::NAN;
    let err = gpu
        .forward(&gaussians, &camera, &RenderOptions::default())
        .unwrap_err();
    assert!(
        matches!(err, CoreError::NonFinite { ref what, index: 5 } if what == "gaussians.log_scales")
    );
    gaussians.log_scales[5][1] = 0.0;
    gaussians.means[2][0] = f32::INFINITY;
    assert!(gpu
        .forward(&gaussians, &camera, &RenderOptions::default())
        .is_err());
    gaussians.means[2][0] = 0.0;
    let bad_grads = OutputGrads {
        depth: vec![0.0; 3],
        ..Default::default()
    };
    assert!(matches!(
        gpu.backward(&gaussians, &camera, &RenderOptions::default(), &bad_grads),
        Err(CoreError::Shape { .. })
    ));
}

#[test]
fn degenerate_and_image_sized_gaussians_agree() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut gpu = gpu_for(ctx);
    let (mut gaussians, camera) = scene(&Case {
        seed: 8,
        n: 60,
        degree: 0,
        width: 50,
        height: 34,
    });
    // Needle-thin, flat, tiny and one Gaussian far larger than the image.
    gaussians.log_scales[0] = [-12.0, -12.0, -12.0];
    gaussians.log_scales[1] = [-0.5, -14.0, -0.5];
    gaussians.log_scales[2] = [-14.0, -14.0, 0.2];
    let center = camera.world_from_camera() * nalgebra::Point3::new(0.0, 0.0, 1.5);
    gaussians.means[3] = [center.x as f32, center.y as f32, center.z as f32];
    gaussians.log_scales[3] = [2.0, 2.0, 2.0];
    gaussians.opacity_logits[3] = 0.0;
    let options = options_with_contributors(&camera);
    let mut cpu = CpuRasterizer::new();
    let c = cpu.forward(&gaussians, &camera, &options).unwrap();
    let g = gpu.forward(&gaussians, &camera, &options).unwrap();
    assert!(
        c.gaussian_weight[3] > 100.0,
        "the big Gaussian covers the image"
    );
    assert_forward_agrees(&g, &c);
    let grads = random_output_grads(3, camera.pixel_count());
    let gg = gpu.backward(&gaussians, &camera, &options, &grads).unwrap();
    // A needle with a 1.5e6 scale ratio is ill-conditioned in f32 (the CPU's own f32
    // gradients differ from its f64 ones by ~0.1 %, the GPU's by ~2 % for the needle's
    // quaternion): compare with the f64 CPU reference at 5 % of each group's scale.
    let mut reference = dags_core::raster::CpuRenderer::<f64>::new();
    let g64 = gaussians.cast::<f64>();
    let grads64 = OutputGrads::<f64> {
        color: grads.color.iter().map(|c| c.map(f64::from)).collect(),
        depth: grads.depth.iter().map(|&v| f64::from(v)).collect(),
        alpha: grads.alpha.iter().map(|&v| f64::from(v)).collect(),
    };
    reference.forward(&g64, &camera, &options).unwrap();
    let truth = reference
        .backward(&g64, &camera, &options, &grads64)
        .unwrap();
    let to32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let flat = |v: &[[f64; 3]]| to32(&v.iter().flatten().copied().collect::<Vec<f64>>());
    let q64 = to32(&truth.quats.iter().flatten().copied().collect::<Vec<f64>>());
    let q32: Vec<f32> = gg.quats.iter().flatten().copied().collect();
    assert_close(
        "needle grad means",
        &flat3(&gg.means),
        &flat(&truth.means),
        1e-5,
        5e-2,
    );
    assert_close(
        "needle grad log_scales",
        &flat3(&gg.log_scales),
        &flat(&truth.log_scales),
        1e-5,
        5e-2,
    );
    assert_close("needle grad quats", &q32, &q64, 1e-5, 5e-2);
    assert_close(
        "needle grad opacity",
        &gg.opacity_logits,
        &to32(&truth.opacity_logits),
        1e-5,
        5e-2,
    );
    assert_close(
        "needle grad sh",
        &flat3(&gg.sh),
        &flat(&truth.sh),
        1e-5,
        5e-2,
    );
    assert_close("needle grad pose", &gg.pose, &to32(&truth.pose), 1e-5, 5e-2);
}

#[test]
fn huge_gaussians_cover_the_image_on_both_backends() {
    // log-scales up to the documented bound, near the camera: Σ' = J Σ Jᵀ is ~1e26 px², so
    // det Σ' overflows f32. Both backends form the conic from the scaled matrix and agree; the
    // Gaussian covers the image with α = opacity (no drop, no NaN). Beyond the bound both
    // refuse the input naming the Gaussian.
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut gpu = gpu_for(ctx);
    let k = dags_core::geometry::camera::PinholeCamera::new(20.0, 20.0, 8.0, 6.0, 16, 12).unwrap();
    let camera = RenderCamera::new(k, dags_core::geometry::Pose::identity());
    for log_scale in [10.0f32, 15.0, 19.9] {
        let g = Gaussians {
            means: vec![[0.0, 0.0, 0.5]],
            log_scales: vec![[log_scale; 3]],
            quats: vec![[1.0, 0.0, 0.0, 0.0]],
            opacity_logits: vec![0.0],
            sh: vec![[0.0; 3]],
            motion_prob: vec![0.0],
        };
        let options = RenderOptions::default();
        let c = CpuRasterizer::new().forward(&g, &camera, &options).unwrap();
        let o = gpu.forward(&g, &camera, &options).unwrap();
        for out in [&c, &o] {
            assert!(
                out.alpha.iter().all(|&a| (a - 0.5).abs() < 1e-4),
                "log_scale {log_scale}: alpha {:?}",
                &out.alpha[..4]
            );
        }
        assert_forward_agrees(&o, &c);
        let grads = random_output_grads(9, camera.pixel_count());
        let gc = CpuRasterizer::new()
            .backward(&g, &camera, &options, &grads)
            .unwrap();
        let gg = gpu.backward(&g, &camera, &options, &grads).unwrap();
        for grads in [&gc, &gg] {
            assert!(grads.means.iter().flatten().all(|v| v.is_finite()));
            assert!(grads.log_scales.iter().flatten().all(|v| v.is_finite()));
        }
        assert_close(
            "opacity grad",
            &gg.opacity_logits,
            &gc.opacity_logits,
            1e-4,
            1e-3,
        );
    }
    let mut g = Gaussians {
        means: vec![[0.0, 0.0, 0.5]],
        log_scales: vec![[30.0; 3]],
        quats: vec![[1.0, 0.0, 0.0, 0.0]],
        opacity_logits: vec![0.0],
        sh: vec![[0.0; 3]],
        motion_prob: vec![0.0],
    };
    let options = RenderOptions::default();
    let ec = CpuRasterizer::new()
        .forward(&g, &camera, &options)
        .unwrap_err();
    let eg = gpu.forward(&g, &camera, &options).unwrap_err();
    assert_eq!(ec, eg);
    assert!(ec.to_string().contains("gaussians.log_scales[0]"), "{ec}");
    g.log_scales = vec![[0.0; 3]];
    let huge = OutputGrads {
        color: vec![[3e38; 3]; camera.pixel_count()],
        ..Default::default()
    };
    let ec = CpuRasterizer::new()
        .backward(&g, &camera, &options, &huge)
        .unwrap_err();
    let eg = gpu.backward(&g, &camera, &options, &huge).unwrap_err();
    assert_eq!(ec, eg);
    assert!(ec.to_string().contains("grads.color[0]"), "{ec}");
}

#[test]
fn intersection_buffers_grow_instead_of_overflowing() {
    let Some(ctx) = default_context_for_test() else {
        return;
    };
    let mut gpu = gpu_for(ctx);
    let small = Case {
        seed: 11,
        n: 10,
        degree: 0,
        width: 64,
        height: 64,
    };
    let (gaussians, camera) = scene(&small);
    gpu.forward(&gaussians, &camera, &RenderOptions::default())
        .unwrap();
    let capacity = gpu.intersection_capacity_bytes();
    // Large Gaussians covering most of a 160 x 128 image: far more intersections than the
    // buffers held before.
    let mut rng = SceneRng::new(12);
    let camera = test_camera(160, 128, &mut rng).unwrap();
    let mut gaussians = random_scene(12, 3000, 0, &camera);
    for s in gaussians.log_scales.iter_mut() {
        *s = [-0.7, -0.7, -0.7];
    }
    let options = RenderOptions::default();
    let before = gpu.stats().reallocations;
    let g = gpu.forward(&gaussians, &camera, &options).unwrap();
    let intersections = gpu.stats().intersections;
    assert!(
        u64::from(intersections) * 4 > capacity,
        "{intersections} intersections fit the old {capacity}-byte buffer"
    );
    assert!(gpu.stats().reallocations > before);
    assert!(gpu.intersection_capacity_bytes() >= u64::from(intersections) * 4);
    let mut cpu = CpuRasterizer::new();
    let c = cpu.forward(&gaussians, &camera, &options).unwrap();
    assert_eq!(intersections as usize, cpu.bins().intersection_count());
    assert_forward_agrees(&g, &c);
    // A second render of the same size reuses the buffers: no further growth.
    let after = gpu.stats().reallocations;
    gpu.forward(&gaussians, &camera, &options).unwrap();
    assert_eq!(gpu.stats().reallocations, after);
}

#[test]
fn factory_builds_the_wgpu_backend() {
    if default_context_for_test().is_none() {
        return;
    }
    crate::register();
    let r = dags_core::raster::create_rasterizer(dags_core::raster::BackendChoice::Wgpu).unwrap();
    assert_eq!(r.name(), "wgpu");
    let r = dags_core::raster::create_rasterizer(dags_core::raster::BackendChoice::Auto).unwrap();
    assert_eq!(r.name(), "wgpu");
}
