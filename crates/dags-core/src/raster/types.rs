//! Data exchanged with a rasteriser backend: Gaussian parameters (SPEC, Conventions), the
//! render camera, options (SPEC, Rasteriser thresholds), the rendered outputs and gradients.
//!
//! All per-pixel buffers are row-major, `width × height` entries; per-Gaussian buffers have
//! one entry per Gaussian in input order. The scalar defaults to `f32` (what every backend
//! computes in); the CPU backend also runs in `f64` for finite-difference checks.

use rayon::prelude::*;

use crate::error::{CoreError, CoreResult};
use crate::geometry::{camera::PinholeCamera, Pose};

use super::real::Real;

/// Number of SH coefficients per colour channel for a degree (0..=3): (d + 1)².
pub const fn sh_coeff_count(degree: u32) -> usize {
    ((degree + 1) * (degree + 1)) as usize
}

/// Largest accepted log-scale: σ ≤ e²⁰ ≈ 4.9e8 m. Beyond it the screen covariance of a
/// Gaussian near the camera overflows f32, which the rasteriser could only drop; such inputs
/// are refused naming the Gaussian (there is no lower bound: tiny scales fall to the low-pass).
pub const LOG_SCALE_MAX: f64 = 20.0;

/// Largest accepted magnitude of a Gaussian mean, an SH coefficient and the camera
/// translation (metres / colour units): keeps every f32 intermediate finite.
pub const PARAM_ABS_MAX: f64 = 1e15;

/// Largest accepted magnitude of fx, fy, cx, cy of a render camera, pixels.
pub const INTRINSICS_ABS_MAX: f64 = 1e8;

/// Largest accepted magnitude of an upstream gradient (∂L/∂colour, depth, alpha per pixel):
/// larger ones would overflow f32 in the backward pass.
pub const GRAD_ABS_MAX: f64 = 1e10;

/// Gaussian parameters, structure of arrays (SPEC, Conventions).
///
/// `sh` holds `len() * K` RGB triples, Gaussian-major (`sh[i * K + k]` is coefficient `k` of
/// Gaussian `i`), K = (degree + 1)², coefficient 0 the DC term f_dc (colour = 0.5 + C0·f_dc at
/// degree 0, the INRIA convention). Quaternions are (w, x, y, z) and need not be unit: they are
/// normalised inside (gradients are with respect to the stored, unnormalised values).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Gaussians<T: Real = f32> {
    pub means: Vec<[T; 3]>,
    pub log_scales: Vec<[T; 3]>,
    pub quats: Vec<[T; 4]>,
    pub opacity_logits: Vec<T>,
    pub sh: Vec<[T; 3]>,
    /// Motion probability M in [0, 1] (state, not optimised; feeds only `static_weight`).
    pub motion_prob: Vec<T>,
}

impl<T: Real> Gaussians<T> {
    /// Number of Gaussians (length of `means`).
    pub fn len(&self) -> usize {
        self.means.len()
    }

    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    /// SH coefficients per channel, K = sh.len() / len() (1 when empty).
    pub fn sh_coeffs(&self) -> usize {
        if self.means.is_empty() {
            1
        } else {
            self.sh.len() / self.means.len()
        }
    }

    /// SH degree (0..=3) implied by the `sh` layout; errors when it is not (d + 1)² per Gaussian.
    pub fn sh_degree(&self) -> CoreResult<u32> {
        let n = self.len();
        let k = self.sh_coeffs();
        let degree = (0..=3).find(|&d| sh_coeff_count(d) == k);
        match degree {
            Some(d) if self.sh.len() == n * k => Ok(d),
            _ => Err(CoreError::Shape {
                what: "gaussians.sh".into(),
                expected: format!("N x K x 3 with N = {n} and K in {{1, 4, 9, 16}}"),
                got: format!("{} RGB triples", self.sh.len()),
            }),
        }
    }

    /// Checks array lengths, finiteness, non-zero quaternions and M in [0, 1]. Returns the SH
    /// degree. Every backend calls this before rendering, so bad input is an error, never a NaN
    /// image or a panic.
    pub fn validate(&self) -> CoreResult<u32> {
        let n = self.len();
        let lens = [
            ("gaussians.log_scales", self.log_scales.len()),
            ("gaussians.quats", self.quats.len()),
            ("gaussians.opacity_logits", self.opacity_logits.len()),
            ("gaussians.motion_prob", self.motion_prob.len()),
        ];
        for (what, len) in lens {
            if len != n {
                return Err(CoreError::Shape {
                    what: what.into(),
                    expected: format!("{n} entries (one per mean)"),
                    got: format!("{len}"),
                });
            }
        }
        let degree = self.sh_degree()?;
        // Fast path: branch-free parallel scans; the indexed searches below run only to name
        // the first offending entry.
        let clean = all_finite(self.means.as_flattened())
            && all_finite(self.log_scales.as_flattened())
            && all_finite(self.quats.as_flattened())
            && all_finite(&self.opacity_logits)
            && all_finite(self.sh.as_flattened())
            && self.quats.par_chunks(SCAN_CHUNK).all(|c| {
                c.iter().fold(true, |ok, q| {
                    let norm2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
                    ok & (norm2.to_f64() > 1e-24) & norm2.is_finite()
                })
            })
            && self.motion_prob.par_chunks(SCAN_CHUNK).all(|c| {
                c.iter()
                    .fold(true, |ok, &m| ok & (m >= T::ZERO) & (m <= T::ONE))
            })
            && all_at_most(self.means.as_flattened(), PARAM_ABS_MAX)
            && all_at_most(self.sh.as_flattened(), PARAM_ABS_MAX)
            && self
                .log_scales
                .as_flattened()
                .par_chunks(SCAN_CHUNK)
                .all(|c| {
                    c.iter()
                        .fold(true, |ok, s| ok & (s.to_f64() <= LOG_SCALE_MAX))
                });
        if clean {
            return Ok(degree);
        }
        check_finite("gaussians.means", self.means.iter().map(|v| v.as_slice()))?;
        check_finite(
            "gaussians.log_scales",
            self.log_scales.iter().map(|v| v.as_slice()),
        )?;
        check_finite("gaussians.quats", self.quats.iter().map(|v| v.as_slice()))?;
        check_finite("gaussians.opacity_logits", self.opacity_logits.chunks(1))?;
        check_finite("gaussians.sh", self.sh.iter().map(|v| v.as_slice()))?;
        check_finite("gaussians.motion_prob", self.motion_prob.chunks(1))?;
        for (i, q) in self.quats.iter().enumerate() {
            let norm2: T = q.iter().map(|&v| v * v).sum();
            if !(norm2.to_f64() > 1e-24) || !norm2.is_finite() {
                return Err(CoreError::Degenerate {
                    what: format!("gaussians.quats[{i}]"),
                    reason: format!(
                        "the quaternion's squared norm must be positive and finite in f32, got \
                         {norm2:?}"
                    ),
                });
            }
        }
        for (i, &m) in self.motion_prob.iter().enumerate() {
            if !(m >= T::ZERO && m <= T::ONE) {
                return Err(CoreError::InvalidParameter {
                    what: format!("gaussians.motion_prob[{i}]"),
                    reason: format!("must lie in [0, 1], got {m:?}"),
                });
            }
        }
        check_at_most(
            "gaussians.means",
            self.means.iter().map(|v| v.as_slice()),
            PARAM_ABS_MAX,
        )?;
        check_at_most(
            "gaussians.sh",
            self.sh.iter().map(|v| v.as_slice()),
            PARAM_ABS_MAX,
        )?;
        for (i, s) in self.log_scales.iter().enumerate() {
            if let Some(v) = s.iter().find(|v| v.to_f64() > LOG_SCALE_MAX) {
                return Err(CoreError::InvalidParameter {
                    what: format!("gaussians.log_scales[{i}]"),
                    reason: format!(
                        "{v:?} exceeds the largest accepted log-scale {LOG_SCALE_MAX} \
                         (σ = e^{LOG_SCALE_MAX} ≈ 4.9e8 m)"
                    ),
                });
            }
        }
        Ok(degree)
    }

    /// Converts the scalar type (f32 ↔ f64).
    pub fn cast<U: Real>(&self) -> Gaussians<U> {
        let c3 = |v: &[T; 3]| v.map(|x| U::from_f64(x.to_f64()));
        Gaussians {
            means: self.means.iter().map(c3).collect(),
            log_scales: self.log_scales.iter().map(c3).collect(),
            quats: self
                .quats
                .iter()
                .map(|q| q.map(|x| U::from_f64(x.to_f64())))
                .collect(),
            opacity_logits: self
                .opacity_logits
                .iter()
                .map(|&x| U::from_f64(x.to_f64()))
                .collect(),
            sh: self.sh.iter().map(c3).collect(),
            motion_prob: self
                .motion_prob
                .iter()
                .map(|&x| U::from_f64(x.to_f64()))
                .collect(),
        }
    }
}

/// Entries per parallel chunk of the validation scans.
const SCAN_CHUNK: usize = 1 << 14;

/// Whether every value is finite (parallel, branch-free within chunks).
fn all_finite<T: Real>(values: &[T]) -> bool {
    values
        .par_chunks(SCAN_CHUNK)
        .all(|c| c.iter().fold(true, |ok, v| ok & v.is_finite()))
}

/// Whether every |value| ≤ `max` (parallel, branch-free within chunks).
fn all_at_most<T: Real>(values: &[T], max: f64) -> bool {
    values
        .par_chunks(SCAN_CHUNK)
        .all(|c| c.iter().fold(true, |ok, v| ok & (v.to_f64().abs() <= max)))
}

/// Errors naming the first row (`what[i]`) holding a value with |value| > `max`.
fn check_at_most<'a, T: Real, I: Iterator<Item = &'a [T]>>(
    what: &str,
    rows: I,
    max: f64,
) -> CoreResult<()> {
    for (i, row) in rows.enumerate() {
        if let Some(v) = row.iter().find(|v| !(v.to_f64().abs() <= max)) {
            return Err(CoreError::InvalidParameter {
                what: format!("{what}[{i}]"),
                reason: format!("|{v:?}| exceeds the largest accepted magnitude {max:e}"),
            });
        }
    }
    Ok(())
}

fn check_finite<'a, T: Real, I: Iterator<Item = &'a [T]>>(what: &str, rows: I) -> CoreResult<()> {
    for (i, row) in rows.enumerate() {
        if row.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::NonFinite {
                what: what.into(),
                index: i,
            });
        }
    }
    Ok(())
}

/// The camera a frame is rendered from: intrinsics, image size and `camera_from_world`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderCamera {
    pub intrinsics: PinholeCamera,
    pub camera_from_world: Pose,
}

impl RenderCamera {
    pub fn new(intrinsics: PinholeCamera, camera_from_world: Pose) -> Self {
        Self {
            intrinsics,
            camera_from_world,
        }
    }

    /// Builds the camera from its `world_from_camera` pose (what TUM files store).
    pub fn from_world_from_camera(intrinsics: PinholeCamera, world_from_camera: &Pose) -> Self {
        Self::new(intrinsics, world_from_camera.inverse())
    }

    pub fn world_from_camera(&self) -> Pose {
        self.camera_from_world.inverse()
    }

    pub fn width(&self) -> u32 {
        self.intrinsics.width
    }

    pub fn height(&self) -> u32 {
        self.intrinsics.height
    }

    /// Pixels in the image (width × height).
    pub fn pixel_count(&self) -> usize {
        self.intrinsics.width as usize * self.intrinsics.height as usize
    }

    /// Checks the intrinsics (`PinholeCamera::new`, its fields are public, and
    /// |fx|, |fy|, |cx|, |cy| ≤ [`INTRINSICS_ABS_MAX`]) and that the pose is finite with a
    /// translation of at most [`PARAM_ABS_MAX`] metres.
    pub fn validate(&self) -> CoreResult<()> {
        let k = &self.intrinsics;
        PinholeCamera::new(k.fx, k.fy, k.cx, k.cy, k.width, k.height)?;
        for (name, v) in [("fx", k.fx), ("fy", k.fy), ("cx", k.cx), ("cy", k.cy)] {
            if v.abs() > INTRINSICS_ABS_MAX {
                return Err(CoreError::InvalidParameter {
                    what: format!("camera {name}"),
                    reason: format!(
                        "|{v}| exceeds the largest accepted value {INTRINSICS_ABS_MAX:e} pixels"
                    ),
                });
            }
        }
        let m = self.camera_from_world.to_homogeneous();
        if let Some(index) = m.transpose().iter().position(|v| !v.is_finite()) {
            return Err(CoreError::NonFinite {
                what: "camera.camera_from_world".into(),
                index,
            });
        }
        let far = self.world_from_camera().translation.vector.amax();
        if far > PARAM_ABS_MAX {
            return Err(CoreError::InvalidParameter {
                what: "camera.world_from_camera translation".into(),
                reason: format!("|{far}| exceeds the largest accepted {PARAM_ABS_MAX:e} m"),
            });
        }
        Ok(())
    }
}

/// Rasterisation thresholds (SPEC, Rasteriser defaults) and contribution-record requests.
///
/// Tests of gradients widen `extent_sigma` and lower `alpha_min` / `transmittance_min`, which
/// turns the hard cut-offs (discontinuities that finite differences cannot see through) into
/// negligible ones; the function differentiated is otherwise identical.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// A Gaussian contributes to a pixel only when α ≥ `alpha_min` (SPEC: 1/255).
    pub alpha_min: f64,
    /// α is clamped to at most `alpha_max` (SPEC: 0.99).
    pub alpha_max: f64,
    /// A Gaussian that would bring the transmittance below this is not blended and ends the
    /// pixel (SPEC: 1e-4).
    pub transmittance_min: f64,
    /// Gaussians contribute inside their `extent_sigma`·σ ellipse (Mahalanobis distance in the
    /// 2-D screen covariance) and are culled when its bounding box misses the image (SPEC: 3).
    pub extent_sigma: f64,
    /// Near plane in metres: camera-frame depth below it culls the Gaussian (SPEC: 0.01).
    pub near: f64,
    /// Screen-space low-pass added to the 2-D covariance diagonal, pixels² (SPEC: 0.3).
    pub low_pass: f64,
    /// Pixels (u, v) for which the top contributors are recorded in
    /// [`RenderOutput::contributors`].
    pub contributor_pixels: Vec<[u32; 2]>,
    /// How many contributors to keep per recorded pixel (largest blending weights first).
    pub top_k: usize,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            alpha_min: 1.0 / 255.0,
            alpha_max: 0.99,
            transmittance_min: 1e-4,
            extent_sigma: 3.0,
            near: 0.01,
            low_pass: 0.3,
            contributor_pixels: Vec::new(),
            top_k: 8,
        }
    }
}

impl RenderOptions {
    /// Rejects thresholds outside their meaningful ranges and recorded pixels off the image.
    pub fn validate(&self, camera: &RenderCamera) -> CoreResult<()> {
        let bad = |what: &str, reason: String| {
            Err(CoreError::InvalidParameter {
                what: format!("render option {what}"),
                reason,
            })
        };
        if !(self.alpha_min >= 0.0 && self.alpha_min < 1.0) {
            return bad(
                "alpha_min",
                format!("must be in [0, 1), got {}", self.alpha_min),
            );
        }
        if !(self.alpha_max > 0.0 && self.alpha_max < 1.0) {
            return bad(
                "alpha_max",
                format!("must be in (0, 1), got {}", self.alpha_max),
            );
        }
        if !(self.transmittance_min >= 0.0 && self.transmittance_min < 1.0) {
            return bad(
                "transmittance_min",
                format!("must be in [0, 1), got {}", self.transmittance_min),
            );
        }
        if !(self.extent_sigma > 0.0 && self.extent_sigma.is_finite()) {
            return bad(
                "extent_sigma",
                format!("must be positive and finite, got {}", self.extent_sigma),
            );
        }
        if !(self.near > 0.0 && self.near.is_finite()) {
            return bad(
                "near",
                format!("must be positive and finite, got {}", self.near),
            );
        }
        if !(self.low_pass >= 0.0 && self.low_pass.is_finite()) {
            return bad(
                "low_pass",
                format!("must be >= 0 and finite, got {}", self.low_pass),
            );
        }
        for p in &self.contributor_pixels {
            if p[0] >= camera.width() || p[1] >= camera.height() {
                return bad(
                    "contributor_pixels",
                    format!(
                        "pixel ({}, {}) outside the {}x{} image",
                        p[0],
                        p[1],
                        camera.width(),
                        camera.height()
                    ),
                );
            }
        }
        Ok(())
    }
}

/// The Gaussians that contributed most to one pixel, largest blending weight first.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PixelContributors<T: Real = f32> {
    pub pixel: [u32; 2],
    pub ids: Vec<u32>,
    pub weights: Vec<T>,
}

/// Forward outputs (SPEC, Rasteriser).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RenderOutput<T: Real = f32> {
    pub width: u32,
    pub height: u32,
    /// RGB Σ wᵢ cᵢ (no background term: empty space is black).
    pub color: Vec<[T; 3]>,
    /// Accumulated depth D_acc = Σ wᵢ zᵢ (expected depth is D_acc / A where A > 0).
    pub depth: Vec<T>,
    /// Alpha A = Σ wᵢ.
    pub alpha: Vec<T>,
    /// Static weight w(u) = Σ ωᵢ (1 − Mᵢ), ωᵢ = wᵢ / A; 1 where A = 0. Carries no gradient.
    pub static_weight: Vec<T>,
    /// Per Gaussian: its blending weight wᵢ summed over all pixels (0 for culled Gaussians).
    pub gaussian_weight: Vec<T>,
    /// Top contributors of each pixel in `RenderOptions::contributor_pixels`, same order.
    pub contributors: Vec<PixelContributors<T>>,
}

impl<T: Real> RenderOutput<T> {
    /// Errors when an output buffer holds a non-finite value. Inputs within the documented
    /// bounds never trigger it; it guarantees that no backend returns NaN or Inf silently.
    pub fn check_finite(&self) -> CoreResult<()> {
        let buffers: [(&str, &[T]); 5] = [
            ("render output color", self.color.as_flattened()),
            ("render output depth", &self.depth),
            ("render output alpha", &self.alpha),
            ("render output static_weight", &self.static_weight),
            ("render output gaussian_weight", &self.gaussian_weight),
        ];
        check_outputs(&buffers)
    }
}

/// The first non-finite entry of any buffer, as an error naming the buffer (f32 overflow).
fn check_outputs<T: Real>(buffers: &[(&str, &[T])]) -> CoreResult<()> {
    for (what, values) in buffers {
        if !all_finite(values) {
            let index = values.iter().position(|v| !v.is_finite()).unwrap_or(0);
            return Err(CoreError::Degenerate {
                what: format!("{what}[{index}]"),
                reason: "the value overflowed f32; reduce the magnitude of the inputs".into(),
            });
        }
    }
    Ok(())
}

/// Gradients of a scalar loss with respect to the forward outputs. An empty buffer means zero;
/// otherwise each must have one entry per pixel. `static_weight` has no gradient (SPEC).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OutputGrads<T: Real = f32> {
    pub color: Vec<[T; 3]>,
    pub depth: Vec<T>,
    pub alpha: Vec<T>,
}

impl<T: Real> OutputGrads<T> {
    /// Checks each non-empty buffer has one finite entry per pixel.
    pub fn validate(&self, pixels: usize) -> CoreResult<()> {
        let lens = [
            ("grads.color", self.color.len()),
            ("grads.depth", self.depth.len()),
            ("grads.alpha", self.alpha.len()),
        ];
        for (what, len) in lens {
            if len != 0 && len != pixels {
                return Err(CoreError::Shape {
                    what: what.into(),
                    expected: format!("{pixels} pixels (or empty for zero)"),
                    got: format!("{len}"),
                });
            }
        }
        if all_at_most(self.color.as_flattened(), GRAD_ABS_MAX)
            && all_at_most(&self.depth, GRAD_ABS_MAX)
            && all_at_most(&self.alpha, GRAD_ABS_MAX)
        {
            return Ok(());
        }
        check_finite("grads.color", self.color.iter().map(|v| v.as_slice()))?;
        check_finite("grads.depth", self.depth.chunks(1))?;
        check_finite("grads.alpha", self.alpha.chunks(1))?;
        check_at_most(
            "grads.color",
            self.color.iter().map(|v| v.as_slice()),
            GRAD_ABS_MAX,
        )?;
        check_at_most("grads.depth", self.depth.chunks(1), GRAD_ABS_MAX)?;
        check_at_most("grads.alpha", self.alpha.chunks(1), GRAD_ABS_MAX)?;
        Ok(())
    }
}

/// Gradients of the loss with respect to the Gaussian parameters and the camera pose.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ParamGrads<T: Real = f32> {
    pub means: Vec<[T; 3]>,
    pub log_scales: Vec<[T; 3]>,
    /// With respect to the stored (unnormalised) quaternion (w, x, y, z).
    pub quats: Vec<[T; 4]>,
    pub opacity_logits: Vec<T>,
    /// Same layout as `Gaussians::sh`.
    pub sh: Vec<[T; 3]>,
    /// With respect to the projected 2-D mean in pixels (3DGS densification statistic).
    pub means2d: Vec<[T; 2]>,
    /// ∂L/∂ξ for the left perturbation camera_from_world ← exp(ξ) camera_from_world,
    /// ξ = (ρ, φ), translation first (SPEC, Conventions).
    pub pose: [T; 6],
}

impl<T: Real> ParamGrads<T> {
    /// Errors when a gradient overflowed f32 (see [`RenderOutput::check_finite`]).
    pub fn check_finite(&self) -> CoreResult<()> {
        let buffers: [(&str, &[T]); 7] = [
            ("gradient means", self.means.as_flattened()),
            ("gradient log_scales", self.log_scales.as_flattened()),
            ("gradient quats", self.quats.as_flattened()),
            ("gradient opacity_logits", &self.opacity_logits),
            ("gradient sh", self.sh.as_flattened()),
            ("gradient means2d", self.means2d.as_flattened()),
            ("gradient pose", &self.pose),
        ];
        check_outputs(&buffers)
    }

    /// All-zero gradients for `n` Gaussians with `k` SH coefficients each.
    pub fn zeros(n: usize, k: usize) -> Self {
        Self {
            means: vec![[T::ZERO; 3]; n],
            log_scales: vec![[T::ZERO; 3]; n],
            quats: vec![[T::ZERO; 4]; n],
            opacity_logits: vec![T::ZERO; n],
            sh: vec![[T::ZERO; 3]; n * k],
            means2d: vec![[T::ZERO; 2]; n],
            pose: [T::ZERO; 6],
        }
    }
}
