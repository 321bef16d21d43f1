//! Rasteriser tests: forward against an independent per-pixel brute force (`naive`), central
//! finite-difference checks of every gradient in f64, analytic single-Gaussian values and the
//! edge cases SPEC lists.

use nalgebra::{Matrix2, Matrix3, Quaternion, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::*;
use crate::error::CoreError;
use crate::geometry::{camera::PinholeCamera, se3, Pose, Twist};

/// Independent reference: for each pixel, every Gaussian projected with nalgebra in f64,
/// sorted by (depth as f32, id), blended by the SPEC rules. No tiles, no shared code with
/// the backend except the SH basis (tested on its own in `sh`).
mod naive {
    use super::*;

    pub struct Splat {
        pub id: usize,
        pub mean: [f64; 2],
        pub conic: Matrix2<f64>,
        pub radius: [f64; 2],
        pub depth: f64,
        pub opacity: f64,
        pub color: [f64; 3],
        pub static_prob: f64,
    }

    pub fn splats(g: &Gaussians<f64>, cam: &RenderCamera, o: &RenderOptions) -> Vec<Splat> {
        let k = &cam.intrinsics;
        let w = cam
            .camera_from_world
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let centre = cam.world_from_camera().translation.vector;
        let kc = g.sh_coeffs();
        let mut out = Vec::new();
        for i in 0..g.len() {
            let mu = Vector3::from(g.means[i]);
            let t = cam.camera_from_world * nalgebra::Point3::from(mu);
            if t.z < o.near {
                continue;
            }
            let q = g.quats[i];
            let rot = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
                .to_rotation_matrix()
                .into_inner();
            let s = Matrix3::from_diagonal(&Vector3::from(g.log_scales[i]).map(f64::exp));
            let sigma = rot * s * s * rot.transpose();
            let lim_x = (
                (-0.15 * k.width as f64 - k.cx) / k.fx,
                (1.15 * k.width as f64 - k.cx) / k.fx,
            );
            let lim_y = (
                (-0.15 * k.height as f64 - k.cy) / k.fy,
                (1.15 * k.height as f64 - k.cy) / k.fy,
            );
            let tx = (t.x / t.z).clamp(lim_x.0, lim_x.1) * t.z;
            let ty = (t.y / t.z).clamp(lim_y.0, lim_y.1) * t.z;
            let j = nalgebra::Matrix2x3::new(
                k.fx / t.z,
                0.0,
                -k.fx * tx / (t.z * t.z),
                0.0,
                k.fy / t.z,
                -k.fy * ty / (t.z * t.z),
            );
            let cov =
                j * w * sigma * w.transpose() * j.transpose() + Matrix2::identity() * o.low_pass;
            let Some(conic) = cov.try_inverse() else {
                continue;
            };
            if cov.determinant() <= 0.0 {
                continue;
            }
            let opacity = 1.0 / (1.0 + (-g.opacity_logits[i]).exp());
            if opacity < o.alpha_min {
                continue;
            }
            let dir = mu - centre;
            let color = if kc == 1 {
                let f = g.sh[i];
                [0, 1, 2].map(|c| (0.5 + sh::SH_C0 * f[c]).max(0.0))
            } else {
                let n = dir.normalize();
                let b = sh::sh_basis(kc, [n.x, n.y, n.z]);
                let mut rgb = [0.5; 3];
                for kk in 0..kc {
                    for c in 0..3 {
                        rgb[c] += g.sh[i * kc + kk][c] * b[kk];
                    }
                }
                rgb.map(|v| v.max(0.0))
            };
            out.push(Splat {
                id: i,
                mean: [k.fx * t.x / t.z + k.cx, k.fy * t.y / t.z + k.cy],
                conic,
                radius: [
                    o.extent_sigma * cov[(0, 0)].sqrt(),
                    o.extent_sigma * cov[(1, 1)].sqrt(),
                ],
                depth: t.z,
                opacity,
                color,
                static_prob: 1.0 - g.motion_prob[i],
            });
        }
        out.sort_by(|a, b| {
            (a.depth as f32)
                .partial_cmp(&(b.depth as f32))
                .unwrap()
                .then(a.id.cmp(&b.id))
        });
        out
    }

    /// (colour, D_acc, A, static weight) per pixel and blending weights per Gaussian.
    pub struct Image {
        pub color: Vec<[f64; 3]>,
        pub depth: Vec<f64>,
        pub alpha: Vec<f64>,
        pub static_weight: Vec<f64>,
        pub gaussian_weight: Vec<f64>,
        pub weights: Vec<Vec<(usize, f64)>>,
    }

    pub fn render(g: &Gaussians<f64>, cam: &RenderCamera, o: &RenderOptions) -> Image {
        let sp = splats(g, cam, o);
        let (w, h) = (cam.width() as usize, cam.height() as usize);
        let mut img = Image {
            color: vec![[0.0; 3]; w * h],
            depth: vec![0.0; w * h],
            alpha: vec![0.0; w * h],
            static_weight: vec![1.0; w * h],
            gaussian_weight: vec![0.0; g.len()],
            weights: vec![Vec::new(); w * h],
        };
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                let mut trans = 1.0;
                let mut stat = 0.0;
                for s in &sp {
                    let d = nalgebra::Vector2::new(x as f64 - s.mean[0], y as f64 - s.mean[1]);
                    if d.x.abs() > s.radius[0] || d.y.abs() > s.radius[1] {
                        continue;
                    }
                    let m2 = (d.transpose() * s.conic * d)[0];
                    if m2 > o.extent_sigma * o.extent_sigma {
                        continue;
                    }
                    let alpha = (s.opacity * (-0.5 * m2).exp()).min(o.alpha_max);
                    if alpha < o.alpha_min {
                        continue;
                    }
                    if trans * (1.0 - alpha) < o.transmittance_min {
                        break;
                    }
                    let wgt = alpha * trans;
                    for c in 0..3 {
                        img.color[p][c] += wgt * s.color[c];
                    }
                    img.depth[p] += wgt * s.depth;
                    img.alpha[p] += wgt;
                    stat += wgt * s.static_prob;
                    img.gaussian_weight[s.id] += wgt;
                    img.weights[p].push((s.id, wgt));
                    trans *= 1.0 - alpha;
                }
                if img.alpha[p] > 0.0 {
                    img.static_weight[p] = stat / img.alpha[p];
                }
            }
        }
        img
    }
}

fn camera(w: u32, h: u32, f: f64, camera_from_world: Pose) -> RenderCamera {
    let k = PinholeCamera::new(f, f * 1.05, w as f64 * 0.47, h as f64 * 0.53, w, h).unwrap();
    RenderCamera::new(k, camera_from_world)
}

fn small_pose() -> Pose {
    se3::exp(&Twist::new(0.03, -0.02, 0.05, 0.02, -0.03, 0.01))
}

/// A random scene in front of `cam`: screen sizes of a few pixels, some Gaussians near or past
/// the borders, SH of the given degree.
fn random_scene(rng: &mut StdRng, n: usize, degree: u32, cam: &RenderCamera) -> Gaussians<f64> {
    let k = &cam.intrinsics;
    let wfc = cam.world_from_camera();
    let kc = sh_coeff_count(degree);
    let mut g = Gaussians::<f64>::default();
    for _ in 0..n {
        let z = rng.random_range(1.5..3.0);
        let u = rng.random_range(-0.2..1.2) * k.width as f64;
        let v = rng.random_range(-0.2..1.2) * k.height as f64;
        let pc = k.unproject(u, v, z);
        let pw = wfc * nalgebra::Point3::from(pc);
        g.means.push([pw.x, pw.y, pw.z]);
        let base = (rng.random_range(1.5..5.0) * z / k.fx).ln();
        g.log_scales
            .push([0, 1, 2].map(|_| base + rng.random_range(-0.4..0.4)));
        let q: [f64; 4] = [0, 1, 2, 3].map(|_| rng.random_range(-1.0..1.0));
        g.quats.push(q.map(|v| v * 1.7));
        g.opacity_logits.push(rng.random_range(-1.5..2.5));
        g.motion_prob.push(rng.random_range(0.0..1.0));
        for c in 0..kc {
            let amp = if c == 0 { 1.2 } else { 0.3 };
            g.sh.push([0, 1, 2].map(|_| rng.random_range(-amp..amp)));
        }
    }
    g
}

fn smooth_options() -> RenderOptions {
    RenderOptions {
        alpha_min: 0.0,
        transmittance_min: 0.0,
        extent_sigma: 12.0,
        ..Default::default()
    }
}

fn max_abs(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, |m, x| m.max(x.abs()))
}

#[test]
fn forward_matches_naive_reference() {
    let mut rng = StdRng::seed_from_u64(7);
    for (w, h, degree, opts) in [
        (37u32, 29u32, 1u32, RenderOptions::default()),
        (48, 32, 3, RenderOptions::default()),
        (33, 17, 0, smooth_options()),
        (
            40,
            40,
            2,
            RenderOptions {
                transmittance_min: 0.2,
                ..Default::default()
            },
        ),
    ] {
        let cam = camera(w, h, 0.9 * w as f64, small_pose());
        let g = random_scene(&mut rng, 120, degree, &cam);
        let reference = naive::render(&g, &cam, &opts);
        let mut r = CpuRenderer::<f64>::new();
        let out = r.forward(&g, &cam, &opts).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        for p in 0..(w * h) as usize {
            for c in 0..3 {
                assert!(
                    close(out.color[p][c], reference.color[p][c]),
                    "colour at pixel {p}"
                );
            }
            assert!(
                close(out.depth[p], reference.depth[p]),
                "depth at pixel {p}"
            );
            assert!(
                close(out.alpha[p], reference.alpha[p]),
                "alpha at pixel {p}"
            );
            assert!(
                close(out.static_weight[p], reference.static_weight[p]),
                "static at {p}"
            );
        }
        for i in 0..g.len() {
            assert!(close(out.gaussian_weight[i], reference.gaussian_weight[i]));
        }
        // The image is not trivially empty or saturated.
        let mean_alpha: f64 = out.alpha.iter().sum::<f64>() / out.alpha.len() as f64;
        assert!(
            mean_alpha > 0.2 && mean_alpha < 0.999,
            "mean alpha {mean_alpha}"
        );
        // f32 agrees with f64 to single precision.
        let mut r32 = CpuRasterizer::new();
        let out32 = r32.forward(&g.cast::<f32>(), &cam, &opts).unwrap();
        let diff = max_abs((0..out.alpha.len()).map(|p| out32.alpha[p] as f64 - out.alpha[p]));
        assert!(diff < 1e-3, "f32 alpha differs by {diff}");
    }
}

#[test]
fn contributor_records_match_naive_weights() {
    let mut rng = StdRng::seed_from_u64(11);
    let cam = camera(40, 30, 36.0, small_pose());
    let g = random_scene(&mut rng, 80, 0, &cam);
    let opts = RenderOptions {
        contributor_pixels: vec![[0, 0], [17, 13], [39, 29], [20, 5]],
        top_k: 3,
        ..Default::default()
    };
    let reference = naive::render(&g, &cam, &opts);
    let out = CpuRenderer::<f64>::new().forward(&g, &cam, &opts).unwrap();
    assert_eq!(out.contributors.len(), 4);
    for rec in &out.contributors {
        let p = (rec.pixel[1] * 40 + rec.pixel[0]) as usize;
        let mut expected = reference.weights[p].clone();
        expected.sort_by(|a, b| b.1.partial_cmp(&a.1).unwrap().then(a.0.cmp(&b.0)));
        expected.truncate(3);
        assert_eq!(
            rec.ids,
            expected.iter().map(|e| e.0 as u32).collect::<Vec<_>>()
        );
        for (w, e) in rec.weights.iter().zip(expected.iter()) {
            assert!((w - e.1).abs() < 1e-12);
        }
    }
    assert!(out.contributors.iter().any(|c| c.ids.len() == 3));
}

/// Loss L = Σ gC·C + gD·D_acc + gA·A with fixed random output gradients.
struct Loss {
    color: Vec<[f64; 3]>,
    depth: Vec<f64>,
    alpha: Vec<f64>,
}

impl Loss {
    fn random(rng: &mut StdRng, pixels: usize) -> Self {
        Self {
            color: (0..pixels)
                .map(|_| [0, 1, 2].map(|_| rng.random_range(-1.0..1.0)))
                .collect(),
            depth: (0..pixels).map(|_| rng.random_range(-1.0..1.0)).collect(),
            alpha: (0..pixels).map(|_| rng.random_range(-1.0..1.0)).collect(),
        }
    }

    fn eval(&self, g: &Gaussians<f64>, cam: &RenderCamera, o: &RenderOptions) -> f64 {
        let out = CpuRenderer::<f64>::new().forward(g, cam, o).unwrap();
        let mut l = 0.0;
        for p in 0..out.alpha.len() {
            for c in 0..3 {
                l += self.color[p][c] * out.color[p][c];
            }
            l += self.depth[p] * out.depth[p] + self.alpha[p] * out.alpha[p];
        }
        l
    }

    fn grads(&self) -> OutputGrads<f64> {
        OutputGrads {
            color: self.color.clone(),
            depth: self.depth.clone(),
            alpha: self.alpha.clone(),
        }
    }
}

/// Compares analytic and central-difference gradients of one parameter group: every entry
/// within 1e-3 relative error (relative to max(|numeric|, 1e-2 × the group's largest)).
fn check_group(name: &str, analytic: &[f64], numeric: &[f64]) {
    let scale = max_abs(numeric.iter().copied());
    assert!(
        scale > 1e-6,
        "{name}: gradient is identically zero, test is vacuous"
    );
    for (i, (a, n)) in analytic.iter().zip(numeric.iter()).enumerate() {
        let denom = n.abs().max(1e-2 * scale);
        let rel = (a - n).abs() / denom;
        assert!(
            rel <= 1e-3,
            "{name}[{i}]: analytic {a:e} vs numeric {n:e} (rel {rel:e})"
        );
    }
}

fn fd_check(seed: u64, n: usize, degree: u32, opts: &RenderOptions, extra: &[Gaussians<f64>]) {
    let mut rng = StdRng::seed_from_u64(seed);
    let cam = camera(36, 28, 30.0, small_pose());
    let mut g = random_scene(&mut rng, n, degree, &cam);
    for e in extra {
        g.means.extend_from_slice(&e.means);
        g.log_scales.extend_from_slice(&e.log_scales);
        g.quats.extend_from_slice(&e.quats);
        g.opacity_logits.extend_from_slice(&e.opacity_logits);
        g.sh.extend_from_slice(&e.sh);
        g.motion_prob.extend_from_slice(&e.motion_prob);
    }
    let loss = Loss::random(&mut rng, cam.pixel_count());
    let mut r = CpuRenderer::<f64>::new();
    r.forward(&g, &cam, opts).unwrap();
    let grads = r.backward(&g, &cam, opts, &loss.grads()).unwrap();
    let h = 1e-6;

    type Access = fn(&mut Gaussians<f64>) -> &mut [f64];
    let groups: [(&str, Access, Vec<f64>); 5] = [
        (
            "means",
            |g| g.means.as_flattened_mut(),
            grads.means.as_flattened().to_vec(),
        ),
        (
            "log_scales",
            |g| g.log_scales.as_flattened_mut(),
            grads.log_scales.as_flattened().to_vec(),
        ),
        (
            "quats",
            |g| g.quats.as_flattened_mut(),
            grads.quats.as_flattened().to_vec(),
        ),
        (
            "opacity_logits",
            |g| g.opacity_logits.as_mut_slice(),
            grads.opacity_logits.clone(),
        ),
        (
            "sh",
            |g| g.sh.as_flattened_mut(),
            grads.sh.as_flattened().to_vec(),
        ),
    ];
    for (name, access, analytic) in groups {
        let len = access(&mut g.clone()).len();
        let numeric: Vec<f64> = (0..len)
            .map(|j| {
                let mut gp = g.clone();
                access(&mut gp)[j] += h;
                let mut gm = g.clone();
                access(&mut gm)[j] -= h;
                (loss.eval(&gp, &cam, opts) - loss.eval(&gm, &cam, opts)) / (2.0 * h)
            })
            .collect();
        check_group(name, &analytic, &numeric);
    }
    let numeric_pose: Vec<f64> = (0..6)
        .map(|j| {
            let mut xi = Twist::zeros();
            xi[j] = h;
            let plus = RenderCamera::new(cam.intrinsics, se3::exp(&xi) * cam.camera_from_world);
            let minus = RenderCamera::new(cam.intrinsics, se3::exp(&-xi) * cam.camera_from_world);
            (loss.eval(&g, &plus, opts) - loss.eval(&g, &minus, opts)) / (2.0 * h)
        })
        .collect();
    check_group("pose", &grads.pose, &numeric_pose);
    // The 2-D mean gradient is consistent with the mean gradient: ∂L/∂μ includes ∂L/∂uv·∂uv/∂μ,
    // checked indirectly above; here only that it is populated for visible Gaussians.
    assert!(grads.means2d.iter().any(|m| m[0] != 0.0));
}

#[test]
fn gradients_match_finite_differences_degree0() {
    fd_check(1, 10, 0, &smooth_options(), &[]);
}

#[test]
fn gradients_match_finite_differences_degree1() {
    fd_check(2, 8, 1, &smooth_options(), &[]);
}

#[test]
fn gradients_match_finite_differences_degree3_with_clamped_cases() {
    // One Gaussian far left of the image (its J ratios clamped) but wide enough to reach it,
    // and one with opacity near 1 whose centre hits the 0.99 α clamp.
    let extra = Gaussians::<f64> {
        means: vec![[-4.5, 0.1, 2.0], [0.2, 0.1, 2.2]],
        log_scales: vec![[0.9, 0.6, 0.4], [-1.6, -1.4, -1.5]],
        quats: vec![[0.9, 0.1, 0.3, -0.2], [0.3, -0.5, 0.2, 0.6]],
        opacity_logits: vec![1.0, 7.0],
        sh: [[0.4, -0.2, 0.1]; 32].to_vec(),
        motion_prob: vec![0.3, 0.9],
    };
    fd_check(3, 6, 3, &smooth_options(), &[extra]);
}

#[test]
fn gradients_match_finite_differences_with_default_thresholds_on_wide_gaussians() {
    // With SPEC thresholds, Gaussians much larger than the image keep every pixel far from
    // the 3σ and α cut-offs, so finite differences see a smooth function.
    let extra = Gaussians::<f64> {
        means: vec![[0.1, -0.1, 2.0], [-0.2, 0.15, 2.5], [0.05, 0.0, 3.0]],
        log_scales: vec![[0.3, 0.5, 0.4], [0.6, 0.2, 0.5], [0.8, 0.7, 0.9]],
        quats: vec![
            [0.9, 0.1, 0.3, -0.2],
            [0.3, -0.5, 0.2, 0.6],
            [1.0, 0.0, 0.0, 0.0],
        ],
        opacity_logits: vec![0.2, -0.3, 1.0],
        sh: vec![[0.4, -0.2, 0.1], [-0.5, 0.3, 0.8], [0.1, 0.1, -0.6]],
        motion_prob: vec![0.3, 0.9, 0.0],
    };
    fd_check(4, 0, 0, &RenderOptions::default(), &[extra]);
}

#[test]
fn isotropic_gaussian_centre_pixel_is_analytic() {
    // Mean projects exactly onto pixel (10, 7): α there is min(0.99, sigmoid(logit)).
    let cam = RenderCamera::new(
        PinholeCamera::new(50.0, 50.0, 10.0, 7.0, 21, 15).unwrap(),
        Pose::identity(),
    );
    for logit in [-2.0f64, 0.0, 1.5, 8.0] {
        let g = Gaussians::<f64> {
            means: vec![[0.0, 0.0, 2.0]],
            log_scales: vec![[(0.05f64).ln(); 3]],
            quats: vec![[1.0, 0.0, 0.0, 0.0]],
            opacity_logits: vec![logit],
            sh: vec![[0.3, -0.1, 0.7]],
            motion_prob: vec![0.25],
        };
        let out = CpuRenderer::<f64>::new()
            .forward(&g, &cam, &RenderOptions::default())
            .unwrap();
        let p = 7 * 21 + 10;
        let alpha = (1.0 / (1.0 + (-logit).exp())).min(0.99);
        assert!((out.alpha[p] - alpha).abs() < 1e-12);
        assert!((out.depth[p] - 2.0 * alpha).abs() < 1e-12);
        for (c, f) in [0.3, -0.1, 0.7].iter().enumerate() {
            assert!((out.color[p][c] - alpha * (0.5 + sh::SH_C0 * f)).abs() < 1e-12);
        }
        assert!((out.static_weight[p] - 0.75).abs() < 1e-12);
        // One pixel to the right: σ' ² = (f s / z)² + 0.3 = 1.5625 + 0.3 pixels².
        let var = (50.0f64 * 0.05 / 2.0).powi(2) + 0.3;
        let expected = (1.0 / (1.0 + (-logit).exp()) * (-0.5 / var).exp()).min(0.99);
        assert!((out.alpha[p + 1] - expected).abs() < 1e-12);
        // Empty corner: no alpha, static weight 1.
        assert_eq!(out.alpha[0], 0.0);
        assert_eq!(out.static_weight[0], 1.0);
    }
}

#[test]
fn static_weight_mixes_motion_probabilities_by_weight() {
    let cam = RenderCamera::new(
        PinholeCamera::new(50.0, 50.0, 4.0, 4.0, 9, 9).unwrap(),
        Pose::identity(),
    );
    let g = Gaussians::<f64> {
        means: vec![[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]],
        log_scales: vec![[-1.0; 3], [-1.0; 3]],
        quats: vec![[1.0, 0.0, 0.0, 0.0]; 2],
        opacity_logits: vec![0.0, 0.0], // α = 0.5 at the centre
        sh: vec![[0.0; 3]; 2],
        motion_prob: vec![1.0, 0.2],
    };
    let out = CpuRenderer::<f64>::new()
        .forward(&g, &cam, &RenderOptions::default())
        .unwrap();
    let p = 4 * 9 + 4;
    // w = (0.5, 0.25): w(u) = (0.5·0 + 0.25·0.8) / 0.75.
    assert!((out.alpha[p] - 0.75).abs() < 1e-12);
    assert!((out.static_weight[p] - 0.2 / 0.75).abs() < 1e-12);
}

fn assert_all_finite(out: &RenderOutput<f32>) {
    assert!(out.color.iter().flatten().all(|v| v.is_finite()));
    assert!(out.depth.iter().all(|v| v.is_finite()));
    assert!(out
        .alpha
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0 && *v <= 1.0));
    assert!(out.static_weight.iter().all(|v| v.is_finite()));
}

fn one_gaussian(mean: [f32; 3], log_scale: f32) -> Gaussians<f32> {
    Gaussians {
        means: vec![mean],
        log_scales: vec![[log_scale; 3]],
        quats: vec![[1.0, 0.0, 0.0, 0.0]],
        opacity_logits: vec![2.0],
        sh: vec![[0.5, 0.5, 0.5]],
        motion_prob: vec![0.0],
    }
}

#[test]
fn zero_gaussians_render_empty_image() {
    let cam = camera(20, 10, 20.0, Pose::identity());
    let mut r = CpuRasterizer::new();
    let g = Gaussians::<f32>::default();
    let out = r.forward(&g, &cam, &RenderOptions::default()).unwrap();
    assert_eq!(out.alpha.len(), 200);
    assert!(out.alpha.iter().all(|&a| a == 0.0));
    assert!(out.static_weight.iter().all(|&w| w == 1.0));
    let grads = OutputGrads {
        alpha: vec![1.0; 200],
        ..Default::default()
    };
    let pg = r
        .backward(&g, &cam, &RenderOptions::default(), &grads)
        .unwrap();
    assert!(pg.means.is_empty());
    assert_eq!(pg.pose, [0.0; 6]);
}

#[test]
fn gaussians_behind_or_at_the_camera_are_culled() {
    let cam = camera(20, 10, 20.0, Pose::identity());
    let mut g = one_gaussian([0.0, 0.0, -1.0], -1.0);
    g.means.push([0.0, 0.0, 0.005]); // in front but before the near plane
    g.log_scales.push([-1.0; 3]);
    g.quats.push([1.0, 0.0, 0.0, 0.0]);
    g.opacity_logits.push(2.0);
    g.sh.push([0.0; 3]);
    g.motion_prob.push(0.0);
    let mut r = CpuRasterizer::new();
    let out = r.forward(&g, &cam, &RenderOptions::default()).unwrap();
    assert!(out.alpha.iter().all(|&a| a == 0.0));
    assert_eq!(r.bins().intersection_count(), 0);
    let grads = OutputGrads {
        alpha: vec![1.0; 200],
        ..Default::default()
    };
    let pg = r
        .backward(&g, &cam, &RenderOptions::default(), &grads)
        .unwrap();
    assert!(pg.means.iter().flatten().all(|&v| v == 0.0));
}

#[test]
fn degenerate_scales_give_finite_images() {
    let cam = camera(32, 24, 30.0, Pose::identity());
    // Beyond LOG_SCALE_MAX the input is refused (it used to be silently dropped).
    for log_scale in [30.0f32, 80.0] {
        let err = CpuRasterizer::new()
            .forward(
                &one_gaussian([0.0, 0.0, 2.0], log_scale),
                &cam,
                &RenderOptions::default(),
            )
            .unwrap_err();
        assert!(err.to_string().contains("gaussians.log_scales[0]"), "{err}");
    }
    for log_scale in [-80.0f32, -30.0, 19.0, types::LOG_SCALE_MAX as f32] {
        let mut g = one_gaussian([0.0, 0.0, 2.0], log_scale);
        // Flat Gaussian: one axis collapsed.
        g.means.push([0.1, 0.0, 2.0]);
        g.log_scales.push([-0.5, -0.5, log_scale]);
        g.quats.push([0.8, 0.2, 0.1, 0.3]);
        g.opacity_logits.push(1.0);
        g.sh.push([0.1; 3]);
        g.motion_prob.push(0.5);
        let mut r = CpuRasterizer::new();
        let out = r.forward(&g, &cam, &RenderOptions::default()).unwrap();
        assert_all_finite(&out);
        let grads = OutputGrads {
            color: vec![[1.0; 3]; cam.pixel_count()],
            depth: vec![0.5; cam.pixel_count()],
            alpha: vec![1.0; cam.pixel_count()],
        };
        let pg = r
            .backward(&g, &cam, &RenderOptions::default(), &grads)
            .unwrap();
        let all = pg
            .means
            .iter()
            .flatten()
            .chain(pg.log_scales.iter().flatten())
            .chain(pg.quats.iter().flatten())
            .chain(pg.opacity_logits.iter())
            .chain(pg.pose.iter());
        for v in all {
            assert!(v.is_finite(), "log_scale {log_scale}: non-finite gradient");
        }
    }
    // A point-like Gaussian is still seen (the 0.3 px² low-pass gives it a footprint).
    let g = one_gaussian([0.0, 0.0, 2.0], -30.0);
    let out = CpuRasterizer::new()
        .forward(&g, &cam, &RenderOptions::default())
        .unwrap();
    assert!(out.alpha.iter().any(|&a| a > 0.5));
}

#[test]
fn non_finite_or_malformed_parameters_are_errors() {
    let cam = camera(16, 16, 20.0, Pose::identity());
    let o = RenderOptions::default();
    let mut r = CpuRasterizer::new();
    let bad: Vec<(&str, Gaussians<f32>)> = vec![
        ("means", {
            let mut g = one_gaussian([0.0, 0.0, 2.0], -1.0);
            g.means[0][1] = f32::NAN;
            g
        }),
        ("log_scales", {
            let mut g = one_gaussian([0.0, 0.0, 2.0], -1.0);
            g.log_scales[0][0] = f32::INFINITY;
            g
        }),
        ("quats", {
            let mut g = one_gaussian([0.0, 0.0, 2.0], -1.0);
            g.quats[0][3] = f32::NEG_INFINITY;
            g
        }),
        ("quats", {
            let mut g = one_gaussian([0.0, 0.0, 2.0], -1.0);
            g.quats[0] = [0.0; 4];
            g
        }),
        ("opacity_logits", {
            let mut g = one_gaussian([0.0, 0.0, 2.0], -1.0);
            g.opacity_logits[0] = f32::NAN;
            g
        }),
        ("sh", {
            let mut g = one_gaussian([0.0, 0.0, 2.0], -1.0);
            g.sh[0][2] = f32::NAN;
            g
        }),
        ("sh", {
            let mut g = one_gaussian([0.0, 0.0, 2.0], -1.0);
            g.sh.push([0.0; 3]);
            g
        }),
        ("motion_prob", {
            let mut g = one_gaussian([0.0, 0.0, 2.0], -1.0);
            g.motion_prob[0] = 1.5;
            g
        }),
        ("motion_prob", {
            let mut g = one_gaussian([0.0, 0.0, 2.0], -1.0);
            g.motion_prob.clear();
            g
        }),
    ];
    for (field, g) in bad {
        let err = r.forward(&g, &cam, &o).unwrap_err();
        assert!(err.to_string().contains(field), "{field}: {err}");
        let grads = OutputGrads::default();
        assert!(r.backward(&g, &cam, &o, &grads).is_err());
    }
    let g = one_gaussian([0.0, 0.0, 2.0], -1.0);
    let grads = OutputGrads {
        depth: vec![f32::NAN; 256],
        ..Default::default()
    };
    assert!(matches!(
        r.backward(&g, &cam, &o, &grads),
        Err(CoreError::NonFinite { .. })
    ));
    let grads = OutputGrads {
        depth: vec![0.0; 255],
        ..Default::default()
    };
    assert!(matches!(
        r.backward(&g, &cam, &o, &grads),
        Err(CoreError::Shape { .. })
    ));
    let mut bad_cam = cam;
    bad_cam.camera_from_world.translation.vector.x = f64::NAN;
    assert!(r.forward(&g, &bad_cam, &o).is_err());
    let bad_opts = RenderOptions {
        contributor_pixels: vec![[16, 0]],
        ..Default::default()
    };
    assert!(r.forward(&g, &cam, &bad_opts).is_err());
}

#[test]
fn gaussian_larger_than_the_image_covers_every_tile() {
    let cam = camera(70, 50, 60.0, Pose::identity());
    let g = one_gaussian([0.05, 0.0, 1.0], 1.5).cast::<f64>();
    let mut r = CpuRenderer::<f64>::new();
    let out = r.forward(&g, &cam, &RenderOptions::default()).unwrap();
    assert_eq!(r.bins().intersection_count(), 5 * 4);
    let reference = naive::render(&g, &cam, &RenderOptions::default());
    for p in 0..out.alpha.len() {
        assert!((out.alpha[p] - reference.alpha[p]).abs() < 1e-12);
        assert!(out.alpha[p] > 0.8);
    }
}

#[test]
fn odd_image_sizes_match_naive_reference() {
    let mut rng = StdRng::seed_from_u64(5);
    for (w, h) in [(1u32, 1u32), (1, 23), (17, 1), (15, 15), (16, 16), (17, 33)] {
        let cam = camera(w, h, 0.9 * w.max(h) as f64, Pose::identity());
        let mut g = random_scene(&mut rng, 30, 0, &cam);
        g.means.push([0.0, 0.0, 2.0]); // at least one Gaussian on the image
        g.log_scales.push([-1.0; 3]);
        g.quats.push([1.0, 0.0, 0.0, 0.0]);
        g.opacity_logits.push(1.0);
        g.sh.push([0.2; 3]);
        g.motion_prob.push(0.1);
        let opts = RenderOptions::default();
        let reference = naive::render(&g, &cam, &opts);
        let out = CpuRenderer::<f64>::new().forward(&g, &cam, &opts).unwrap();
        assert_eq!(out.alpha.len(), (w * h) as usize);
        for p in 0..out.alpha.len() {
            assert!(
                (out.alpha[p] - reference.alpha[p]).abs() < 1e-12,
                "{w}x{h} pixel {p}"
            );
            assert!((out.color[p][0] - reference.color[p][0]).abs() < 1e-12);
        }
        assert!(out.alpha.iter().any(|&a| a > 0.0), "{w}x{h}: empty image");
    }
}

#[test]
fn many_intersections_grow_the_buffers() {
    // 4000 wide Gaussians over a 160×120 image: 4000 × 80 = 320k intersections after a frame
    // with one; then back. Pixels still match the reference (transmittance ends them early).
    let cam = camera(160, 120, 140.0, Pose::identity());
    let mut r = CpuRenderer::<f64>::new();
    let small = one_gaussian([0.0, 0.0, 2.0], -2.0).cast::<f64>();
    r.forward(&small, &cam, &RenderOptions::default()).unwrap();
    let first = r.bins().intersection_count();
    let mut rng = StdRng::seed_from_u64(9);
    let mut g = Gaussians::<f64>::default();
    for i in 0..4000 {
        g.means.push([
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
            1.0 + i as f64 * 1e-3,
        ]);
        g.log_scales.push([1.0; 3]);
        g.quats.push([1.0, 0.0, 0.0, 0.0]);
        g.opacity_logits.push(-3.0);
        g.sh.push([0.1, 0.2, 0.3]);
        g.motion_prob.push(0.5);
    }
    let out = r.forward(&g, &cam, &RenderOptions::default()).unwrap();
    assert_eq!(r.bins().intersection_count(), 4000 * 80);
    assert!(r.bins().intersection_count() > 1000 * first);
    let reference = naive::render(&g, &cam, &RenderOptions::default());
    for p in [0usize, 5000, 9655, 19199] {
        assert!((out.alpha[p] - reference.alpha[p]).abs() < 1e-9);
        assert!((out.depth[p] - reference.depth[p]).abs() < 1e-9);
    }
    r.forward(&small, &cam, &RenderOptions::default()).unwrap();
    assert_eq!(r.bins().intersection_count(), first);
}

#[test]
fn trait_backward_agrees_with_f64_and_recomputes_without_forward() {
    let mut rng = StdRng::seed_from_u64(21);
    let cam = camera(40, 30, 36.0, small_pose());
    let g = random_scene(&mut rng, 40, 1, &cam);
    let loss = Loss::random(&mut rng, cam.pixel_count());
    let opts = RenderOptions::default();
    let g64 = CpuRenderer::<f64>::new()
        .backward(&g, &cam, &opts, &loss.grads())
        .unwrap();
    let mut r: Box<dyn Rasterizer> = create_rasterizer(BackendChoice::Cpu).unwrap();
    assert_eq!(r.name(), "cpu");
    let g32 = g.cast::<f32>();
    let grads32 = OutputGrads {
        color: loss.color.iter().map(|c| c.map(|v| v as f32)).collect(),
        depth: loss.depth.iter().map(|&v| v as f32).collect(),
        alpha: loss.alpha.iter().map(|&v| v as f32).collect(),
    };
    // No forward first: the backend renders itself.
    let a = r.backward(&g32, &cam, &opts, &grads32).unwrap();
    r.forward(&g32, &cam, &opts).unwrap();
    let b = r.backward(&g32, &cam, &opts, &grads32).unwrap();
    assert_eq!(a, b);
    let scale = max_abs(g64.means.iter().flatten().copied());
    let diff = max_abs(
        a.means
            .iter()
            .flatten()
            .zip(g64.means.iter().flatten())
            .map(|(x, y)| *x as f64 - y),
    );
    assert!(
        diff < 1e-3 * scale,
        "f32 vs f64 mean gradients differ by {diff} (scale {scale})"
    );
    let pdiff = max_abs((0..6).map(|i| a.pose[i] as f64 - g64.pose[i]));
    assert!(pdiff < 1e-3 * max_abs(g64.pose.iter().copied()));
}

#[test]
fn backend_choice_parses_and_factory_falls_back() {
    assert_eq!(
        "auto".parse::<BackendChoice>().unwrap(),
        BackendChoice::Auto
    );
    assert_eq!(
        " CPU ".parse::<BackendChoice>().unwrap(),
        BackendChoice::Cpu
    );
    assert_eq!(
        "wgpu".parse::<BackendChoice>().unwrap(),
        BackendChoice::Wgpu
    );
    assert!("cuda".parse::<BackendChoice>().is_err());
    if !gpu_backend_registered() {
        assert!(matches!(
            create_rasterizer(BackendChoice::Wgpu),
            Err(CoreError::BackendUnavailable { .. })
        ));
        assert_eq!(
            create_rasterizer(BackendChoice::Auto).unwrap().name(),
            "cpu"
        );
    }
}

#[test]
fn conic_of_matches_f64_inverse_including_overflowing_determinants() {
    use super::project::conic_of;
    // Σ' = [a b; b c] with a·c beyond f32::MAX: the scaled path still inverts it.
    for (a, b, c) in [
        (2.0f32, 0.5, 3.0),
        (1e20, 3e19, 2e20),
        (3e30, -1e30, 1e30),
        (1e36, 0.0, 0.3),
    ] {
        let conic = conic_of(a, b, c).unwrap();
        let m = Matrix2::new(f64::from(a), f64::from(b), f64::from(b), f64::from(c));
        let inv = m.try_inverse().unwrap();
        for (got, want) in conic.iter().zip([inv[(0, 0)], inv[(0, 1)], inv[(1, 1)]]) {
            let scale = inv.abs().max();
            assert!(
                (f64::from(*got) - want).abs() <= 1e-5 * scale,
                "({a}, {b}, {c}): {got} vs {want}"
            );
        }
    }
    assert!(conic_of(1.0f32, 2.0, 1.0).is_none(), "indefinite");
    assert!(conic_of(f32::INFINITY, 0.0, 1.0).is_none());
    assert!(
        conic_of(3e38f32, 3e38, 3e38).is_none(),
        "singular after scaling"
    );
}

#[test]
fn large_log_scales_cover_the_image_and_beyond_the_bound_are_refused() {
    let k = PinholeCamera::new(20.0, 20.0, 8.0, 6.0, 16, 12).unwrap();
    let camera = RenderCamera::new(k, Pose::identity());
    let scene = |log_scale: f32| Gaussians {
        means: vec![[0.0, 0.0, 0.5]],
        log_scales: vec![[log_scale; 3]],
        quats: vec![[1.0, 0.0, 0.0, 0.0]],
        opacity_logits: vec![0.0],
        sh: vec![[0.0; 3]],
        motion_prob: vec![0.0],
    };
    let options = RenderOptions::default();
    // σ from 22 km to the bound: α = sigmoid(0) = 0.5 on every pixel, as the limit of the
    // Gaussian's falloff (exp(−½ dᵀΣ'⁻¹d) → 1) says.
    for log_scale in [10.0, 15.0, 19.0, types::LOG_SCALE_MAX as f32] {
        let out = CpuRasterizer::new()
            .forward(&scene(log_scale), &camera, &options)
            .unwrap();
        assert!(
            out.alpha.iter().all(|&a| (a - 0.5).abs() < 1e-5),
            "log_scale {log_scale}"
        );
    }
    let err = CpuRasterizer::new()
        .forward(&scene(30.0), &camera, &options)
        .unwrap_err();
    assert!(
        matches!(&err, CoreError::InvalidParameter { what, .. } if what == "gaussians.log_scales[0]"),
        "{err}"
    );
    // Tiny scales are the low-pass: rendered, finite.
    let out = CpuRasterizer::new()
        .forward(&scene(-80.0), &camera, &options)
        .unwrap();
    assert!(out.alpha.iter().all(|a| a.is_finite()) && out.alpha.iter().any(|&a| a > 0.0));
}

#[test]
fn upstream_gradients_beyond_the_bound_are_refused_and_finite_ones_give_finite_output() {
    let k = PinholeCamera::new(20.0, 20.0, 8.0, 6.0, 16, 12).unwrap();
    let camera = RenderCamera::new(k, Pose::identity());
    let g = Gaussians {
        means: vec![[0.1, -0.1, 1.0], [0.0, 0.0, 2.0]],
        log_scales: vec![[-1.5; 3], [-1.0; 3]],
        quats: vec![[1.0, 0.1, 0.0, 0.0]; 2],
        opacity_logits: vec![1.0, 0.5],
        sh: vec![[0.3; 3]; 2],
        motion_prob: vec![0.0; 2],
    };
    let options = RenderOptions::default();
    let pixels = camera.pixel_count();
    let at_bound = OutputGrads {
        color: vec![[types::GRAD_ABS_MAX as f32; 3]; pixels],
        depth: vec![-(types::GRAD_ABS_MAX as f32); pixels],
        alpha: vec![types::GRAD_ABS_MAX as f32; pixels],
    };
    let mut cpu = CpuRasterizer::new();
    cpu.forward(&g, &camera, &options).unwrap();
    let out = cpu.backward(&g, &camera, &options, &at_bound).unwrap();
    assert!(out.means.iter().flatten().all(|v| v.is_finite()));
    assert!(out.pose.iter().all(|v| v.is_finite()));
    let mut beyond = at_bound.clone();
    beyond.depth[7] = 3e38;
    let err = cpu.backward(&g, &camera, &options, &beyond).unwrap_err();
    assert!(
        matches!(&err, CoreError::InvalidParameter { what, .. } if what == "grads.depth[7]"),
        "{err}"
    );
}
