//! Stage 1: per-Gaussian EWA projection (SPEC, Rasteriser) and its backward pass.
//!
//! Σ = R S Sᵀ Rᵀ (R from the normalised quaternion, S = diag(exp(log_scale))), camera-frame
//! Σ_c = W Σ Wᵀ with W the rotation of camera_from_world, screen covariance
//! Σ' = J Σ_c Jᵀ + low_pass·I with J the perspective Jacobian at the camera-frame mean (its
//! x/z, y/z clamped to 15 % beyond the image borders as 3DGS does, which keeps J bounded for
//! Gaussians far off-screen). A Gaussian is culled when its depth is below the near plane,
//! Σ' is not positive definite or not finite, its opacity is below `alpha_min`, or the bounding
//! box of its `extent_sigma` ellipse (±k·√Σ'ₓₓ, ±k·√Σ'ᵧᵧ) contains no pixel centre.
//!
//! The pixel box kept per Gaussian is that of the smaller of two ellipses: the k-σ one and
//! the one outside which α = o·exp(power) < α_min (power ≥ ln(α_min / o)); outside either the
//! Gaussian cannot contribute, so this only saves work (low-opacity Gaussians touch fewer
//! tiles) and changes no output.

use rayon::prelude::*;

use super::real::Real;
use super::sh::{sh_color, sh_color_backward};
use super::types::{Gaussians, RenderCamera, RenderOptions};

/// Tile edge in pixels (SPEC: 16 × 16 tiles).
pub const TILE_SIZE: u32 = 16;

/// Camera parameters converted to the working scalar.
#[derive(Debug, Clone, Copy)]
pub struct CameraParams<T: Real> {
    pub fx: T,
    pub fy: T,
    pub cx: T,
    pub cy: T,
    pub width: u32,
    pub height: u32,
    /// Rotation W of camera_from_world, row-major.
    pub rotation: [[T; 3]; 3],
    pub translation: [T; 3],
    /// Camera centre in world coordinates (−Wᵀ t).
    pub center: [T; 3],
    /// Clamp range of x/z and y/z used in J: [min_x, max_x, min_y, max_y].
    pub tan_limits: [T; 4],
}

impl<T: Real> CameraParams<T> {
    pub fn new(camera: &RenderCamera) -> Self {
        let k = &camera.intrinsics;
        let r = camera
            .camera_from_world
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let t = camera.camera_from_world.translation.vector;
        let c = -(r.transpose() * t);
        let f = T::from_f64;
        let (w, h) = (k.width as f64, k.height as f64);
        Self {
            fx: f(k.fx),
            fy: f(k.fy),
            cx: f(k.cx),
            cy: f(k.cy),
            width: k.width,
            height: k.height,
            rotation: [
                [f(r[(0, 0)]), f(r[(0, 1)]), f(r[(0, 2)])],
                [f(r[(1, 0)]), f(r[(1, 1)]), f(r[(1, 2)])],
                [f(r[(2, 0)]), f(r[(2, 1)]), f(r[(2, 2)])],
            ],
            translation: [f(t.x), f(t.y), f(t.z)],
            center: [f(c.x), f(c.y), f(c.z)],
            tan_limits: [
                f((-0.15 * w - k.cx) / k.fx),
                f((1.15 * w - k.cx) / k.fx),
                f((-0.15 * h - k.cy) / k.fy),
                f((1.15 * h - k.cy) / k.fy),
            ],
        }
    }

    pub fn tiles_x(&self) -> u32 {
        self.width.div_ceil(TILE_SIZE)
    }

    pub fn tiles_y(&self) -> u32 {
        self.height.div_ceil(TILE_SIZE)
    }
}

/// One Gaussian after projection. Culled Gaussians have an empty tile rectangle.
///
/// Laid out (`repr(C)`, 64-byte aligned) so that everything the blending loops read sits in
/// the first 64 bytes, one cache line for f32: the tile kernels fetch these records in
/// depth order, i.e. at random, and a second line per record was a measurable share of the
/// forward pass.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(64))]
pub struct ProjectedGaussian<T: Real> {
    /// Projected mean (u, v) in pixels.
    pub mean2d: [T; 2],
    /// Inverse of Σ' (a, b, c): Mahalanobis² = a dx² + 2 b dx dy + c dy².
    pub conic: [T; 3],
    /// Lowest power = −½ dᵀΣ'⁻¹d at which the Gaussian can contribute:
    /// max(−½ k², ln(α_min / o)) less 1e-4 of slack (a filter before the exact tests).
    pub power_floor: T,
    /// Camera-frame depth z of the mean (the sort key and the value D_acc accumulates).
    pub depth: T,
    /// sigmoid(opacity logit).
    pub opacity: T,
    pub color: [T; 3],
    /// 1 − motion probability.
    pub static_prob: T,
    /// Inclusive pixel bounds [x_min, y_min, x_max, y_max] of the extent ellipse's box, clipped
    /// to the image.
    pub pixel_rect: [u32; 4],
    /// Screen covariance Σ' (xx, xy, yy), low-pass included.
    pub cov2d: [T; 3],
    /// Tile bounds [x0, y0, x1, y1), x1/y1 exclusive; x0 == x1 for culled Gaussians.
    pub tile_rect: [u32; 4],
}

impl<T: Real> ProjectedGaussian<T> {
    pub fn is_visible(&self) -> bool {
        self.tile_rect[2] > self.tile_rect[0] && self.tile_rect[3] > self.tile_rect[1]
    }

    /// Number of tiles the Gaussian touches.
    pub fn tile_count(&self) -> usize {
        if self.is_visible() {
            (self.tile_rect[2] - self.tile_rect[0]) as usize
                * (self.tile_rect[3] - self.tile_rect[1]) as usize
        } else {
            0
        }
    }
}

type Mat3<T> = [[T; 3]; 3];

#[inline(always)]
fn matmul3<T: Real>(a: &Mat3<T>, b: &Mat3<T>) -> Mat3<T> {
    let mut m = [[T::ZERO; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    m
}

#[inline(always)]
fn transpose3<T: Real>(a: &Mat3<T>) -> Mat3<T> {
    [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ]
}

#[inline(always)]
fn matvec3<T: Real>(a: &Mat3<T>, v: &[T; 3]) -> [T; 3] {
    [0, 1, 2].map(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

#[inline(always)]
fn sigmoid<T: Real>(x: T) -> T {
    T::ONE / (T::ONE + (-x).exp())
}

/// Rotation matrix of the normalised quaternion (w, x, y, z); returns it and the unit quat.
#[inline(always)]
fn quat_to_rotation<T: Real>(q: &[T; 4]) -> (Mat3<T>, [T; 4], T) {
    let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = q.map(|v| v / norm);
    let two = T::from_f64(2.0);
    let one = T::ONE;
    (
        [
            [
                one - two * (y * y + z * z),
                two * (x * y - w * z),
                two * (x * z + w * y),
            ],
            [
                two * (x * y + w * z),
                one - two * (x * x + z * z),
                two * (y * z - w * x),
            ],
            [
                two * (x * z - w * y),
                two * (y * z + w * x),
                one - two * (x * x + y * y),
            ],
        ],
        [w, x, y, z],
        norm,
    )
}

/// Clamps x/z and y/z for the Jacobian; returns the clamped ratios and whether each was free.
#[inline(always)]
fn clamped_ratios<T: Real>(t: &[T; 3], cam: &CameraParams<T>) -> ([T; 2], [bool; 2]) {
    let rx = t[0] / t[2];
    let ry = t[1] / t[2];
    let [xmin, xmax, ymin, ymax] = cam.tan_limits;
    let cx = rx.max(xmin).min(xmax);
    let cy = ry.max(ymin).min(ymax);
    (
        [cx, cy],
        [rx >= xmin && rx <= xmax, ry >= ymin && ry <= ymax],
    )
}

/// Intermediate values of one Gaussian's projection, shared by forward and backward.
struct Geometry<T: Real> {
    t: [T; 3],
    rotation: Mat3<T>,
    unit_quat: [T; 4],
    quat_norm: T,
    scale: [T; 3],
    cov_cam: Mat3<T>,
    jac: [[T; 3]; 2],
    ratios_free: [bool; 2],
    ratios: [T; 2],
    cov2d: [T; 3],
}

#[inline(always)]
fn geometry<T: Real>(
    g: &Gaussians<T>,
    i: usize,
    cam: &CameraParams<T>,
    low_pass: T,
    near: T,
) -> Option<Geometry<T>> {
    let m = g.means[i];
    let tw = matvec3(&cam.rotation, &m);
    let t = [0, 1, 2].map(|a| tw[a] + cam.translation[a]);
    if !(t[2] >= near) {
        return None;
    }
    let (rotation, unit_quat, quat_norm) = quat_to_rotation(&g.quats[i]);
    let scale = g.log_scales[i].map(|s| s.exp());
    // M = R S, Σ = M Mᵀ; camera frame: (W M)(W M)ᵀ.
    let mut rs = rotation;
    for row in rs.iter_mut() {
        for (v, s) in row.iter_mut().zip(scale.iter()) {
            *v *= *s;
        }
    }
    let wm = matmul3(&cam.rotation, &rs);
    let cov_cam = matmul3(&wm, &transpose3(&wm));
    let (ratios, ratios_free) = clamped_ratios(&t, cam);
    let iz = T::ONE / t[2];
    let jac = [
        [cam.fx * iz, T::ZERO, -cam.fx * ratios[0] * iz],
        [T::ZERO, cam.fy * iz, -cam.fy * ratios[1] * iz],
    ];
    // Σ' = J Σ_c Jᵀ.
    let mut jc = [[T::ZERO; 3]; 2];
    for r in 0..2 {
        for c in 0..3 {
            jc[r][c] =
                jac[r][0] * cov_cam[0][c] + jac[r][1] * cov_cam[1][c] + jac[r][2] * cov_cam[2][c];
        }
    }
    let dot = |a: &[T; 3], b: &[T; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let cov2d = [
        dot(&jc[0], &jac[0]) + low_pass,
        dot(&jc[0], &jac[1]),
        dot(&jc[1], &jac[1]) + low_pass,
    ];
    Some(Geometry {
        t,
        rotation,
        unit_quat,
        quat_norm,
        scale,
        cov_cam,
        jac,
        ratios_free,
        ratios,
        cov2d,
    })
}

/// max(−½ k², ln(α_min / o)) − 1e-4: below it no pixel passes the extent and α tests.
pub fn power_floor<T: Real>(opacity: T, options: &RenderOptions) -> T {
    let extent = T::from_f64(-0.5 * options.extent_sigma * options.extent_sigma);
    if options.alpha_min > 0.0 {
        let lo = (T::from_f64(options.alpha_min) / opacity).ln() - T::from_f64(1e-4);
        lo.max(extent)
    } else {
        extent
    }
}

/// The conic Σ'⁻¹ = (c, −b, a) / det of Σ' = [a b; b c], or `None` when Σ' is not finite and
/// positive definite. When a·c overflows (a Gaussian far larger than the image) the determinant
/// is formed from Σ' / max(a, c) instead, so large Gaussians cover the image rather than being
/// dropped (the wgpu kernel `project.wgsl` does the same).
#[inline(always)]
pub fn conic_of<T: Real>(a: T, b: T, c: T) -> Option<[T; 3]> {
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return None;
    }
    let det = a * c - b * b;
    if det.is_finite() {
        if !(det > T::ZERO) {
            return None;
        }
        let inv_det = T::ONE / det;
        return Some([c * inv_det, -b * inv_det, a * inv_det]);
    }
    let s = a.max(c);
    let (an, bn, cn) = (a / s, b / s, c / s);
    let det_n = an * cn - bn * bn;
    if !(det_n > T::ZERO) {
        return None;
    }
    let k = T::ONE / (det_n * s);
    Some([cn * k, -bn * k, an * k])
}

/// Projects Gaussian `i`; a culled Gaussian comes back with an empty tile rectangle.
pub fn project_one<T: Real>(
    g: &Gaussians<T>,
    i: usize,
    cam: &CameraParams<T>,
    options: &RenderOptions,
) -> ProjectedGaussian<T> {
    let culled = ProjectedGaussian::default();
    let near = T::from_f64(options.near);
    let Some(geo) = geometry(g, i, cam, T::from_f64(options.low_pass), near) else {
        return culled;
    };
    let [a, b, c] = geo.cov2d;
    let Some(conic) = conic_of(a, b, c) else {
        return culled;
    };
    let opacity = sigmoid(g.opacity_logits[i]);
    if opacity.to_f64() < options.alpha_min {
        return culled;
    }
    let t = geo.t;
    let mean2d = [cam.fx * t[0] / t[2] + cam.cx, cam.fy * t[1] / t[2] + cam.cy];
    let floor = power_floor(opacity, options);
    // Half-extents of the ellipse power ≥ floor: √(−2·floor·Σ'ₓₓ), √(−2·floor·Σ'ᵧᵧ).
    let r2 = T::from_f64(-2.0) * floor;
    let slack = T::from_f64(1e-3);
    let (rx, ry) = ((r2 * a).sqrt() + slack, (r2 * c).sqrt() + slack);
    // Pixel centres (integers) inside [mean − r, mean + r], clipped to the image (in float
    // first: huge Gaussians must not overflow the integer conversion).
    let (w, h) = (
        T::from_f64(cam.width as f64 - 1.0),
        T::from_f64(cam.height as f64 - 1.0),
    );
    let x_lo = (mean2d[0] - rx).ceil().max(T::ZERO);
    let x_hi = (mean2d[0] + rx).floor().min(w);
    let y_lo = (mean2d[1] - ry).ceil().max(T::ZERO);
    let y_hi = (mean2d[1] + ry).floor().min(h);
    if !(x_lo <= x_hi && y_lo <= y_hi) {
        return culled;
    }
    let pixel_rect = [
        x_lo.to_f64() as u32,
        y_lo.to_f64() as u32,
        x_hi.to_f64() as u32,
        y_hi.to_f64() as u32,
    ];
    let tile_rect = [
        pixel_rect[0] / TILE_SIZE,
        pixel_rect[1] / TILE_SIZE,
        pixel_rect[2] / TILE_SIZE + 1,
        pixel_rect[3] / TILE_SIZE + 1,
    ];
    let kcoef = g.sh_coeffs();
    let coeffs = &g.sh[i * kcoef..(i + 1) * kcoef];
    let dir = [0, 1, 2].map(|d| g.means[i][d] - cam.center[d]);
    let (color, _) = sh_color(coeffs, dir);
    ProjectedGaussian {
        mean2d,
        cov2d: geo.cov2d,
        conic,
        power_floor: floor,
        depth: t[2],
        opacity,
        color,
        static_prob: T::ONE - g.motion_prob[i],
        pixel_rect,
        tile_rect,
    }
}

/// Stage 1 over all Gaussians (rayon), into a reused buffer.
pub fn project_gaussians<T: Real>(
    g: &Gaussians<T>,
    cam: &CameraParams<T>,
    options: &RenderOptions,
    out: &mut Vec<ProjectedGaussian<T>>,
) {
    out.clear();
    out.resize(g.len(), ProjectedGaussian::default());
    out.par_iter_mut()
        .with_min_len(1024)
        .enumerate()
        .for_each(|(i, p)| *p = project_one(g, i, cam, options));
}

/// Gradients of the loss with respect to one Gaussian's projected quantities, summed over
/// the pixels it touched (what the rasteriser's backward pass produces).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ProjectedGrads<T: Real> {
    pub mean2d: [T; 2],
    /// With respect to the conic (a, b, c) as the parameters of power = −½(a dx² + 2b dxdy + c dy²).
    pub conic: [T; 3],
    pub opacity: T,
    pub color: [T; 3],
    pub depth: T,
}

impl<T: Real> ProjectedGrads<T> {
    pub fn add(&mut self, o: &Self) {
        for a in 0..2 {
            self.mean2d[a] += o.mean2d[a];
        }
        for a in 0..3 {
            self.conic[a] += o.conic[a];
            self.color[a] += o.color[a];
        }
        self.opacity += o.opacity;
        self.depth += o.depth;
    }
}

/// Parameter gradients of one Gaussian and its contribution to the pose gradient.
#[derive(Debug, Clone, Copy, Default)]
pub struct GaussianGrads<T: Real> {
    pub mean: [T; 3],
    pub log_scale: [T; 3],
    pub quat: [T; 4],
    pub opacity_logit: T,
    pub pose: [T; 6],
}

/// Backward of [`project_one`]: chains the projected gradients of visible Gaussian `i` to its
/// parameters (SH gradients are added to `grad_sh`, its K coefficients) and to the pose.
pub fn project_backward_one<T: Real>(
    g: &Gaussians<T>,
    i: usize,
    cam: &CameraParams<T>,
    options: &RenderOptions,
    pg: &ProjectedGaussian<T>,
    dl: &ProjectedGrads<T>,
    grad_sh: &mut [[T; 3]],
) -> GaussianGrads<T> {
    let mut out = GaussianGrads::default();
    let near = T::from_f64(options.near);
    let Some(geo) = geometry(g, i, cam, T::from_f64(options.low_pass), near) else {
        return out;
    };
    let two = T::from_f64(2.0);
    let half = T::from_f64(0.5);
    let t = geo.t;

    // Opacity: o = sigmoid(logit).
    out.opacity_logit = dl.opacity * pg.opacity * (T::ONE - pg.opacity);

    // Colour (SH) → coefficients and view direction dir = mean − centre = Wᵀ t.
    let kcoef = g.sh_coeffs();
    let coeffs = &g.sh[i * kcoef..(i + 1) * kcoef];
    let dir = [0, 1, 2].map(|d| g.means[i][d] - cam.center[d]);
    let (_, active) = sh_color(coeffs, dir);
    let g_dir = sh_color_backward(coeffs, dir, active, dl.color, grad_sh);

    // Conic Q = Σ'⁻¹ → Σ': ∂L/∂Σ' = −Q Ḡ Q with Ḡ the symmetric-matrix gradient of Q.
    let [qa, qb, qc] = pg.conic;
    let gq = [
        [dl.conic[0], half * dl.conic[1]],
        [half * dl.conic[1], dl.conic[2]],
    ];
    let q = [[qa, qb], [qb, qc]];
    let mut qg = [[T::ZERO; 2]; 2];
    for r in 0..2 {
        for c in 0..2 {
            qg[r][c] = q[r][0] * gq[0][c] + q[r][1] * gq[1][c];
        }
    }
    let mut g2 = [[T::ZERO; 2]; 2];
    for r in 0..2 {
        for c in 0..2 {
            g2[r][c] = -(qg[r][0] * q[0][c] + qg[r][1] * q[1][c]);
        }
    }
    // Σ' = J Σ_c Jᵀ: Ḡ_c = Jᵀ Ḡ₂ J, Ḡ_J = 2 Ḡ₂ J Σ_c.
    let jac = geo.jac;
    let mut g2j = [[T::ZERO; 3]; 2];
    for r in 0..2 {
        for c in 0..3 {
            g2j[r][c] = g2[r][0] * jac[0][c] + g2[r][1] * jac[1][c];
        }
    }
    let mut g_cov_cam = [[T::ZERO; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            g_cov_cam[r][c] = jac[0][r] * g2j[0][c] + jac[1][r] * g2j[1][c];
        }
    }
    let mut g_jac = [[T::ZERO; 3]; 2];
    for r in 0..2 {
        for c in 0..3 {
            g_jac[r][c] = two
                * (g2j[r][0] * geo.cov_cam[0][c]
                    + g2j[r][1] * geo.cov_cam[1][c]
                    + g2j[r][2] * geo.cov_cam[2][c]);
        }
    }

    // J and the projected mean → camera-frame mean t.
    let iz = T::ONE / t[2];
    let iz2 = iz * iz;
    let mut g_t = [T::ZERO; 3];
    g_t[2] += dl.depth;
    g_t[0] += dl.mean2d[0] * cam.fx * iz;
    g_t[1] += dl.mean2d[1] * cam.fy * iz;
    g_t[2] -= (dl.mean2d[0] * cam.fx * t[0] + dl.mean2d[1] * cam.fy * t[1]) * iz2;
    g_t[2] -= (g_jac[0][0] * cam.fx + g_jac[1][1] * cam.fy) * iz2;
    // J[0][2] = −fx·rx/z, rx = x/z when free (then −fx x / z²) or a constant when clamped.
    for (row, f, axis) in [(0usize, cam.fx, 0usize), (1, cam.fy, 1)] {
        let gj = g_jac[row][2];
        if geo.ratios_free[axis] {
            g_t[axis] -= gj * f * iz2;
            g_t[2] += gj * two * f * t[axis] * iz2 * iz;
        } else {
            g_t[2] += gj * f * geo.ratios[axis] * iz2;
        }
    }

    // Σ_c = W Σ Wᵀ: Ḡ_Σ = Wᵀ Ḡ_c W; rotating the camera by φ adds 2 tr(Ḡ_c [e_k]× Σ_c).
    let w = cam.rotation;
    let wt = transpose3(&w);
    let g_cov = matmul3(&matmul3(&wt, &g_cov_cam), &w);
    let p = matmul3(&geo.cov_cam, &g_cov_cam);
    let pose_rot_cov = [
        two * (p[1][2] - p[2][1]),
        two * (p[2][0] - p[0][2]),
        two * (p[0][1] - p[1][0]),
    ];

    // Σ = M Mᵀ, M = R S: Ḡ_M = 2 Ḡ_Σ M.
    let r = geo.rotation;
    let s = geo.scale;
    let mut m = r;
    for row in m.iter_mut() {
        for (v, sc) in row.iter_mut().zip(s.iter()) {
            *v *= *sc;
        }
    }
    let gm = matmul3(&g_cov, &m).map(|row| row.map(|v| two * v));
    for j in 0..3 {
        let ds = gm[0][j] * r[0][j] + gm[1][j] * r[1][j] + gm[2][j] * r[2][j];
        out.log_scale[j] = ds * s[j];
    }
    let gr = [0, 1, 2].map(|a| [0, 1, 2].map(|b| gm[a][b] * s[b]));
    let [qw, qx, qy, qz] = geo.unit_quat;
    let four = T::from_f64(4.0);
    let gqn = [
        two * (-qz * gr[0][1] + qy * gr[0][2] + qz * gr[1][0] - qx * gr[1][2] - qy * gr[2][0]
            + qx * gr[2][1]),
        two * (qy * gr[0][1] + qz * gr[0][2] + qy * gr[1][0] - qw * gr[1][2]
            + qz * gr[2][0]
            + qw * gr[2][1])
            - four * qx * (gr[1][1] + gr[2][2]),
        two * (qx * gr[0][1] + qw * gr[0][2] + qx * gr[1][0] + qz * gr[1][2] - qw * gr[2][0]
            + qz * gr[2][1])
            - four * qy * (gr[0][0] + gr[2][2]),
        two * (-qw * gr[0][1]
            + qx * gr[0][2]
            + qw * gr[1][0]
            + qy * gr[1][2]
            + qx * gr[2][0]
            + qy * gr[2][1])
            - four * qz * (gr[0][0] + gr[1][1]),
    ];
    let dot = gqn[0] * qw + gqn[1] * qx + gqn[2] * qy + gqn[3] * qz;
    let un = geo.unit_quat;
    for a in 0..4 {
        out.quat[a] = (gqn[a] - un[a] * dot) / geo.quat_norm;
    }

    // t = W μ + t_cw: ∂L/∂μ = Wᵀ g_t (+ g_dir from the view direction).
    let gm_t = matvec3(&wt, &g_t);
    for a in 0..3 {
        out.mean[a] = gm_t[a] + g_dir[a];
    }
    // Pose, left perturbation: δt = ρ + φ × t, δdir = Wᵀ ρ.
    let w_gdir = matvec3(&w, &g_dir);
    let cross = [
        t[1] * g_t[2] - t[2] * g_t[1],
        t[2] * g_t[0] - t[0] * g_t[2],
        t[0] * g_t[1] - t[1] * g_t[0],
    ];
    for a in 0..3 {
        out.pose[a] = g_t[a] + w_gdir[a];
        out.pose[3 + a] = cross[a] + pose_rot_cov[a];
    }
    out
}
