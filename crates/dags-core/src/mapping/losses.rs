//! The mapping loss L_G = λ1 L_pho + λ2 L_depth + λ3 L_MP + λ4 L_edge (paper §D, Eq. for L_G;
//! SPEC, Mapping, with its normalisations) and its gradients with respect to the rendered
//! colour, accumulated depth D_acc and alpha A (what [`crate::raster::Rasterizer::backward`]
//! takes) and, for L_MP, the means.
//!
//! - L_pho = mean over pixels of w(u)·|C − C_gt|₁ / 3 (colour in [0, 1]).
//! - L_depth = mean over pixels with sensor depth and A > `depth_min_alpha` of w(u)·|D − D_gt|,
//!   D = D_acc / A.
//! - L_MP = mean over Gaussians of (1 − M_k)‖μ_k − μ_k^{prev}‖² (μ^{prev}: the means before
//!   this keyframe's mapping step; a world-frame map propagates the previous mean unchanged).
//! - L_edge = sum over the edge pixels u of keyframe i that warp validly into keyframe j of
//!   Huber_δ(w_j(u')·(D_j(u') − D_ref)), D_j the rendered expected depth of j (bilinear in
//!   D_acc / A over the four pixels around u', each with A > `depth_min_alpha`), w_j the
//!   static weight of j (bilinear), D_ref the z of the edge point moved into camera j
//!   (`transferred`) or D_i(u) (`sensor_i`, SPEC read literally). Huber_δ(r) = r²/2 for
//!   |r| ≤ δ, else δ(|r| − δ/2), divided by the view's pixel count (`pixels`, the default,
//!   like L_pho) or by the number of samples (`samples`, SPEC's "mean over edge
//!   pixels": see [`EdgeNormalisation`]). The warp's dependence on the poses is not
//!   differentiated.
//!
//! w(u) carries no gradient (SPEC, Rasteriser): it is read from the render's `static_weight`
//! (or is 1, or the hard mask: [`StaticWeighting`]). Every L1 term uses sign(0) = 0.

use nalgebra::Vector3;

use super::config::{EdgeDepthReference, EdgeNormalisation, StaticWeighting};
use crate::error::{CoreError, CoreResult};
use crate::geometry::camera::PinholeCamera;
use crate::geometry::Pose;
use crate::raster::real::Real;
use crate::raster::{OutputGrads, RenderOutput};

/// One keyframe's targets at mapping resolution.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct FrameTargets {
    pub width: usize,
    pub height: usize,
    /// RGB in [0, 1].
    pub rgb: Vec<[f32; 3]>,
    /// Sensor depth (m), 0 = missing.
    pub depth: Vec<f32>,
    /// Pixels inside an instance mask (the hard-mask comparator); empty = none.
    pub instance_mask: Vec<bool>,
}

impl FrameTargets {
    fn check(&self, pixels: usize) -> CoreResult<()> {
        let lens = [
            ("targets.rgb", self.rgb.len()),
            ("targets.depth", self.depth.len()),
        ];
        for (what, len) in lens {
            if len != pixels || self.width * self.height != pixels {
                return Err(CoreError::Shape {
                    what: what.into(),
                    expected: format!("{pixels} pixels"),
                    got: len.to_string(),
                });
            }
        }
        if !self.instance_mask.is_empty() && self.instance_mask.len() != pixels {
            return Err(CoreError::Shape {
                what: "targets.instance_mask".into(),
                expected: format!("{pixels} pixels or empty"),
                got: self.instance_mask.len().to_string(),
            });
        }
        Ok(())
    }
}

/// Edge pixels of keyframe i with sensor depth (SPEC, L_edge), in camera i's frame.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct EdgeSamples {
    /// Back-projected edge points in camera i (m).
    pub points: Vec<[f64; 3]>,
    /// D_i(u) at each (m).
    pub sensor_depth: Vec<f64>,
}

impl EdgeSamples {
    /// Canny edges (cv2 semantics through kornia) of a grey image, kept where depth exists.
    pub fn from_images(
        camera: &PinholeCamera,
        gray: &[u8],
        depth: &[f32],
        canny_low: f64,
        canny_high: f64,
    ) -> CoreResult<Self> {
        use kornia_image::{Image, ImageSize};
        let (w, h) = (camera.width as usize, camera.height as usize);
        if gray.len() != w * h || depth.len() != w * h {
            return Err(CoreError::Shape {
                what: "edge images (grey, depth)".into(),
                expected: format!("{} pixels each", w * h),
                got: format!("{} / {}", gray.len(), depth.len()),
            });
        }
        let size = ImageSize {
            width: w,
            height: h,
        };
        let err = |e: kornia_image::ImageError| CoreError::InvalidParameter {
            what: "Canny edges".into(),
            reason: e.to_string(),
        };
        let src = Image::<u8, 1>::new(size, gray.to_vec()).map_err(err)?;
        let mut dst = Image::<u8, 1>::from_size_val(size, 0).map_err(err)?;
        kornia_imgproc::canny::canny(&src, &mut dst, canny_low, canny_high, false).map_err(err)?;
        let mut out = Self::default();
        for (i, &e) in dst.as_slice().iter().enumerate() {
            let z = depth[i];
            if e == 0 || !(z > 0.0 && z.is_finite()) {
                continue;
            }
            let p = camera.unproject((i % w) as f64, (i / w) as f64, f64::from(z));
            out.points.push([p.x, p.y, p.z]);
            out.sensor_depth.push(f64::from(z));
        }
        Ok(out)
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// Loss values of one view (each term unweighted, `total` with the λs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LossTerms {
    pub pho: f64,
    pub depth: f64,
    pub mp: f64,
    pub edge: f64,
    pub total: f64,
    /// Pixels counted by L_depth and edge samples counted by L_edge.
    pub depth_pixels: usize,
    pub edge_samples: usize,
}

impl LossTerms {
    /// Adds `other` term by term (a running sum over iterations).
    pub fn add(&mut self, other: &LossTerms) {
        self.pho += other.pho;
        self.depth += other.depth;
        self.mp += other.mp;
        self.edge += other.edge;
        self.total += other.total;
        self.depth_pixels += other.depth_pixels;
        self.edge_samples += other.edge_samples;
    }

    /// Divides a sum over `n` iterations by `n` (nothing for `n = 0`).
    pub fn average(&mut self, n: usize) {
        if n == 0 {
            return;
        }
        let k = n as f64;
        self.pho /= k;
        self.depth /= k;
        self.mp /= k;
        self.edge /= k;
        self.total /= k;
        self.depth_pixels /= n;
        self.edge_samples /= n;
    }
}

/// The per-pixel weight w(u) under `weighting`.
pub fn pixel_weights<T: Real>(
    render: &RenderOutput<T>,
    targets: &FrameTargets,
    weighting: StaticWeighting,
) -> Vec<f64> {
    let n = render.alpha.len();
    match weighting {
        StaticWeighting::Mp => render.static_weight.iter().map(|w| w.to_f64()).collect(),
        StaticWeighting::None => vec![1.0; n],
        StaticWeighting::HardMask => (0..n)
            .map(|i| {
                if targets.instance_mask.get(i).copied().unwrap_or(false) {
                    0.0
                } else {
                    1.0
                }
            })
            .collect(),
    }
}

fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// L_pho and L_depth of a render against `targets` with weights `w`; adds λ-scaled gradients
/// into `grads` (buffers sized to the image).
pub fn photometric_and_depth<T: Real>(
    render: &RenderOutput<T>,
    targets: &FrameTargets,
    w: &[f64],
    depth_min_alpha: f64,
    lambda_pho: f64,
    lambda_depth: f64,
    grads: &mut OutputGrads<T>,
) -> CoreResult<(f64, f64, usize)> {
    let n = render.alpha.len();
    targets.check(n)?;
    ensure_grad_buffers(grads, n);
    let inv_n = 1.0 / n.max(1) as f64;
    let mut pho = 0.0;
    for (i, (c, gt)) in render.color.iter().zip(&targets.rgb).enumerate() {
        let mut s = 0.0;
        for k in 0..3 {
            let d = c[k].to_f64() - f64::from(gt[k]);
            s += d.abs();
            let g = lambda_pho * w[i] * sign(d) / 3.0 * inv_n;
            grads.color[i][k] += T::from_f64(g);
        }
        pho += w[i] * s / 3.0;
    }
    pho *= inv_n;
    let valid: Vec<usize> = (0..n)
        .filter(|&i| targets.depth[i] > 0.0 && render.alpha[i].to_f64() > depth_min_alpha)
        .collect();
    let inv_v = 1.0 / valid.len().max(1) as f64;
    let mut depth = 0.0;
    for &i in &valid {
        let a = render.alpha[i].to_f64();
        let d_acc = render.depth[i].to_f64();
        let r = d_acc / a - f64::from(targets.depth[i]);
        depth += w[i] * r.abs();
        let g = lambda_depth * w[i] * sign(r) * inv_v;
        grads.depth[i] += T::from_f64(g / a);
        grads.alpha[i] += T::from_f64(-g * d_acc / (a * a));
    }
    depth *= inv_v;
    Ok((pho, depth, valid.len()))
}

fn ensure_grad_buffers<T: Real>(grads: &mut OutputGrads<T>, n: usize) {
    if grads.color.len() != n {
        grads.color = vec![[T::ZERO; 3]; n];
    }
    if grads.depth.len() != n {
        grads.depth = vec![T::ZERO; n];
    }
    if grads.alpha.len() != n {
        grads.alpha = vec![T::ZERO; n];
    }
}

/// L_MP over all Gaussians; adds λ-scaled ∂/∂μ into `grad_means`.
pub fn motion_regulariser(
    means: &[[f32; 3]],
    previous: &[[f32; 3]],
    motion_prob: &[f32],
    lambda: f64,
    grad_means: &mut [[f32; 3]],
) -> CoreResult<f64> {
    let n = means.len();
    if previous.len() != n || motion_prob.len() != n || grad_means.len() != n {
        return Err(CoreError::Shape {
            what: "L_MP previous means / M / gradient".into(),
            expected: format!("{n} each"),
            got: format!(
                "{} / {} / {}",
                previous.len(),
                motion_prob.len(),
                grad_means.len()
            ),
        });
    }
    if n == 0 {
        return Ok(0.0);
    }
    let inv_n = 1.0 / n as f64;
    let mut value = 0.0;
    for k in 0..n {
        let s = 1.0 - f64::from(motion_prob[k]);
        for a in 0..3 {
            let d = f64::from(means[k][a]) - f64::from(previous[k][a]);
            value += s * d * d;
            grad_means[k][a] += (lambda * 2.0 * s * d * inv_n) as f32;
        }
    }
    Ok(value * inv_n)
}

fn huber(r: f64, delta: f64) -> (f64, f64) {
    if r.abs() <= delta {
        (0.5 * r * r, r)
    } else {
        (delta * (r.abs() - 0.5 * delta), delta * sign(r))
    }
}

/// L_edge of the edge samples of keyframe i against the render of keyframe j
/// (`j_from_i` = camera_j_from_camera_i); adds λ-scaled gradients into `grads`.
#[allow(clippy::too_many_arguments)]
pub fn edge_loss<T: Real>(
    render_j: &RenderOutput<T>,
    camera_j: &PinholeCamera,
    j_from_i: &Pose,
    edges: &EdgeSamples,
    w_j: &[f64],
    reference: EdgeDepthReference,
    normalisation: EdgeNormalisation,
    delta: f64,
    depth_min_alpha: f64,
    lambda: f64,
    grads: &mut OutputGrads<T>,
) -> CoreResult<(f64, usize)> {
    let (w, h) = (camera_j.width as usize, camera_j.height as usize);
    let n = w * h;
    if render_j.alpha.len() != n || w_j.len() != n {
        return Err(CoreError::Shape {
            what: "L_edge render / weights of keyframe j".into(),
            expected: format!("{n} pixels"),
            got: format!("{} / {}", render_j.alpha.len(), w_j.len()),
        });
    }
    ensure_grad_buffers(grads, n);
    struct Sample {
        corners: [usize; 4],
        bilinear: [f64; 4],
        residual: f64,
    }
    let mut samples = Vec::new();
    for (p, &d_i) in edges.points.iter().zip(&edges.sensor_depth) {
        let pj = j_from_i * nalgebra::Point3::from(Vector3::new(p[0], p[1], p[2]));
        let Some(uv) = camera_j.project(&pj.coords) else {
            continue;
        };
        let (x0, y0) = (uv.x.floor(), uv.y.floor());
        if !(x0 >= 0.0 && y0 >= 0.0 && x0 + 1.0 < w as f64 && y0 + 1.0 < h as f64) {
            continue;
        }
        let (fx, fy) = (uv.x - x0, uv.y - y0);
        let (x0, y0) = (x0 as usize, y0 as usize);
        let corners = [
            y0 * w + x0,
            y0 * w + x0 + 1,
            (y0 + 1) * w + x0,
            (y0 + 1) * w + x0 + 1,
        ];
        let bilinear = [
            (1.0 - fx) * (1.0 - fy),
            fx * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * fy,
        ];
        if corners
            .iter()
            .any(|&c| render_j.alpha[c].to_f64() <= depth_min_alpha)
        {
            continue;
        }
        let mut d_j = 0.0;
        let mut weight = 0.0;
        for (c, b) in corners.iter().zip(bilinear) {
            d_j += b * render_j.depth[*c].to_f64() / render_j.alpha[*c].to_f64();
            weight += b * w_j[*c];
        }
        let d_ref = match reference {
            EdgeDepthReference::Transferred => pj.z,
            EdgeDepthReference::SensorI => d_i,
        };
        samples.push(Sample {
            corners,
            bilinear,
            residual: weight * (d_j - d_ref),
        });
        // The weight multiplies the residual; keep it for the gradient below.
        if let Some(s) = samples.last_mut() {
            s.bilinear = bilinear.map(|b| b * weight);
        }
    }
    if samples.is_empty() {
        return Ok((0.0, 0));
    }
    let inv = match normalisation {
        EdgeNormalisation::Pixels => 1.0 / n as f64,
        EdgeNormalisation::Samples => 1.0 / samples.len() as f64,
    };
    let mut value = 0.0;
    for s in &samples {
        let (v, dv) = huber(s.residual, delta);
        value += v;
        for (c, wb) in s.corners.iter().zip(s.bilinear) {
            let a = render_j.alpha[*c].to_f64();
            let d_acc = render_j.depth[*c].to_f64();
            let g = lambda * dv * wb * inv;
            grads.depth[*c] += T::from_f64(g / a);
            grads.alpha[*c] += T::from_f64(-g * d_acc / (a * a));
        }
    }
    Ok((value * inv, samples.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::se3;
    use crate::raster::{CpuRenderer, Gaussians, RenderCamera, RenderOptions};
    use nalgebra::Vector6;

    /// A tiny scene: a few Gaussians in front of a 24×18 camera.
    fn scene() -> (Gaussians<f64>, RenderCamera) {
        let mut g = Gaussians::<f64>::default();
        for i in 0..12 {
            let x = -0.6 + 0.11 * i as f64;
            let y = -0.3 + 0.05 * (i % 5) as f64;
            g.means.push([x, y, 2.0 + 0.037 * i as f64]);
            g.log_scales
                .push([(0.18f64).ln(), (0.14f64).ln(), (0.1f64).ln()]);
            g.quats.push([1.0, 0.1 * i as f64, -0.05, 0.02]);
            g.opacity_logits.push(0.4 + 0.1 * (i % 4) as f64);
            g.sh.push([0.3 - 0.05 * i as f64, 0.1, -0.2 + 0.03 * i as f64]);
            g.motion_prob.push(0.1 * (i % 7) as f64);
        }
        let k = PinholeCamera::new(20.0, 20.0, 11.5, 8.5, 24, 18).unwrap();
        (g, RenderCamera::new(k, Pose::identity()))
    }

    fn smooth_options() -> RenderOptions {
        RenderOptions {
            extent_sigma: 8.0,
            alpha_min: 1e-9,
            transmittance_min: 1e-12,
            ..RenderOptions::default()
        }
    }

    fn targets(n: usize, w: usize, h: usize) -> FrameTargets {
        FrameTargets {
            width: w,
            height: h,
            rgb: (0..n)
                .map(|i| [(i % 7) as f32 / 7.0, 0.4, ((i * 3) % 11) as f32 / 11.0])
                .collect(),
            depth: (0..n)
                .map(|i| {
                    if i % 9 == 0 {
                        0.0
                    } else {
                        1.9 + 0.01 * (i % 13) as f32
                    }
                })
                .collect(),
            instance_mask: Vec::new(),
        }
    }

    /// Total of L_pho, L_depth and L_edge (against a second view) for the f64 scene, and the
    /// analytic gradient with respect to every parameter.
    fn total(
        g: &Gaussians<f64>,
        with_grad: bool,
        lambdas: [f64; 3],
    ) -> (f64, Option<crate::raster::ParamGrads<f64>>) {
        let (_, cam) = scene();
        let mut r = CpuRenderer::<f64>::new();
        let opts = smooth_options();
        let out = r.forward(g, &cam, &opts).unwrap();
        let (w, h) = (24, 18);
        let t = targets(w * h, w, h);
        // The weights are those of the unperturbed scene (stop-gradient).
        let (g0, _) = scene();
        let mut r0 = CpuRenderer::<f64>::new();
        let w_fixed = pixel_weights(
            &r0.forward(&g0, &cam, &opts).unwrap(),
            &t,
            StaticWeighting::Mp,
        );
        let mut grads = OutputGrads::<f64>::default();
        let (pho, depth, _) =
            photometric_and_depth(&out, &t, &w_fixed, 0.5, lambdas[0], lambdas[1], &mut grads)
                .unwrap();
        // Edge samples of a frame i 3 cm to the side, seen by this view j.
        let i_from_j = se3::exp(&Vector6::new(0.03, 0.0, 0.0, 0.0, 0.01, 0.0));
        let edges = EdgeSamples {
            points: (0..40)
                .map(|k| {
                    let pj = cam.intrinsics.unproject(
                        3.3 + 0.41 * k as f64,
                        4.2 + 0.23 * (k % 37) as f64,
                        1.95,
                    );
                    let pi = i_from_j * nalgebra::Point3::from(pj);
                    [pi.x, pi.y, pi.z]
                })
                .collect(),
            sensor_depth: vec![1.95; 40],
        };
        let (edge, count) = edge_loss(
            &out,
            &cam.intrinsics,
            &i_from_j.inverse(),
            &edges,
            &w_fixed,
            EdgeDepthReference::Transferred,
            EdgeNormalisation::Samples,
            0.02,
            0.5,
            lambdas[2],
            &mut grads,
        )
        .unwrap();
        assert!(count > 10, "{count} edge samples");
        let value = lambdas[0] * pho + lambdas[1] * depth + lambdas[2] * edge;
        let grad = with_grad.then(|| r.backward(g, &cam, &opts, &grads).unwrap());
        (value, grad)
    }

    #[test]
    fn loss_gradients_match_finite_differences() {
        for lambdas in [
            [0.9, 0.0, 0.0],
            [0.0, 0.1, 0.0],
            [0.0, 0.0, 300.0],
            [0.9, 0.1, 300.0],
        ] {
            check_gradients(lambdas);
        }
    }

    fn check_gradients(lambdas: [f64; 3]) {
        let (g, _) = scene();
        let (_, grad) = total(&g, true, lambdas);
        let grad = grad.unwrap();
        let eps = 1e-6;
        let mut checked = 0;
        for i in [0usize, 3, 7, 11] {
            type Perturb = Box<dyn Fn(&mut Gaussians<f64>, f64)>;
            let cases: Vec<(&str, Perturb, f64)> = vec![
                (
                    "mean x",
                    Box::new(move |g, d| g.means[i][0] += d),
                    grad.means[i][0],
                ),
                (
                    "mean z",
                    Box::new(move |g, d| g.means[i][2] += d),
                    grad.means[i][2],
                ),
                (
                    "log-scale y",
                    Box::new(move |g, d| g.log_scales[i][1] += d),
                    grad.log_scales[i][1],
                ),
                (
                    "opacity",
                    Box::new(move |g, d| g.opacity_logits[i] += d),
                    grad.opacity_logits[i],
                ),
                ("sh b", Box::new(move |g, d| g.sh[i][2] += d), grad.sh[i][2]),
                (
                    "quat x",
                    Box::new(move |g, d| g.quats[i][1] += d),
                    grad.quats[i][1],
                ),
            ];
            for (name, perturb, analytic) in cases {
                let mut gp = g.clone();
                perturb(&mut gp, eps);
                let mut gm = g.clone();
                perturb(&mut gm, -eps);
                let fd =
                    (total(&gp, false, lambdas).0 - total(&gm, false, lambdas).0) / (2.0 * eps);
                let tol = 1e-4 * fd.abs().max(analytic.abs()) + 1e-7;
                assert!(
                    (fd - analytic).abs() <= tol,
                    "λ {lambdas:?}, Gaussian {i} {name}: finite difference {fd} vs analytic {analytic}"
                );
                checked += usize::from(analytic.abs() > 1e-6);
            }
        }
        assert!(checked > 8, "only {checked} non-trivial gradients checked");
    }

    #[test]
    fn motion_regulariser_value_and_gradient() {
        let means = [[1.0f32, 2.0, 3.0], [0.0, 0.0, 1.0]];
        let prev = [[1.5f32, 2.0, 2.0], [0.0, 0.0, 1.0]];
        let m = [0.2f32, 0.9];
        let mut g = [[0.0f32; 3]; 2];
        let v = motion_regulariser(&means, &prev, &m, 500.0, &mut g).unwrap();
        // (1 − 0.2)(0.25 + 1) / 2
        assert!((v - 0.8 * 1.25 / 2.0).abs() < 1e-6);
        assert!((g[0][0] - 500.0 * 2.0 * 0.8 * -0.5 / 2.0).abs() < 1e-3);
        assert_eq!(g[1], [0.0; 3]);
        assert!(motion_regulariser(&means, &prev[..1], &m, 1.0, &mut g).is_err());
    }

    #[test]
    fn huber_branches_and_hard_mask_weights() {
        assert_eq!(huber(0.01, 0.02), (0.5 * 0.01 * 0.01, 0.01));
        let (v, d) = huber(-0.05, 0.02);
        assert!((v - 0.02 * (0.05 - 0.01)).abs() < 1e-12 && d == -0.02);
        let render = RenderOutput::<f32> {
            alpha: vec![1.0; 4],
            static_weight: vec![0.25; 4],
            ..RenderOutput::default()
        };
        let t = FrameTargets {
            instance_mask: vec![true, false, false, true],
            ..FrameTargets::default()
        };
        assert_eq!(
            pixel_weights(&render, &t, StaticWeighting::HardMask),
            vec![0.0, 1.0, 1.0, 0.0]
        );
        assert_eq!(
            pixel_weights(&render, &t, StaticWeighting::Mp),
            vec![0.25; 4]
        );
        assert_eq!(
            pixel_weights(&render, &t, StaticWeighting::None),
            vec![1.0; 4]
        );
    }
}
