//! Brown–Conrady (radial–tangential) lens distortion and the undistortion remap of RGB-D frames.
//!
//! The model is OpenCV's (and the TUM RGB-D / BONN calibrations'), coefficients in the order
//! (k1, k2, p1, p2, k3). For undistorted normalised coordinates (x, y) = ((u − cx)/fx,
//! (v − cy)/fy) and r² = x² + y², the distorted normalised coordinates are
//!
//! ```text
//! x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
//! y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y
//! ```
//!
//! and the distorted pixel is (fx x_d + cx, fy y_d + cy) (Brown 1966; Bradski & Kaehler,
//! "Learning OpenCV", eq. 11-5/11-6).
//!
//! [`UndistortMap`] is the remap table of one camera: for every pixel of the undistorted output
//! image it stores the distorted source coordinate (the forward model above, no iteration), the
//! bilinear taps used for colour and the nearest source pixel used for depth and label images.
//! It is computed once per sequence. The undistorted camera keeps the distorted camera's K (no
//! rescaling or cropping, as the TUM benchmark tools and ORB-SLAM do): output pixels whose source
//! falls outside the stored image (a few pixels at the borders for TUM fr1/fr2) get colour 0 and
//! depth 0 (invalid). Depth is sampled nearest, so no value is ever interpolated across a depth
//! edge and an invalid (0) source stays invalid.
//!
//! The table is only built for coefficients that do not fold the image: at every output pixel
//! the radial factor 1 + k1 r² + k2 r⁴ + k3 r⁶ must be positive (no point is sent through the
//! centre) and the Jacobian of the distortion must have a positive determinant, otherwise two
//! output pixels could show the same scene point and the coefficients cannot describe a real
//! lens.
//! At least half of the output pixels must have a source inside the stored image (TUM fr1:
//! about 98 %), so coefficients that push the picture out of frame are refused rather than
//! producing blank frames.

use nalgebra::Matrix2;
use rayon::prelude::*;

use super::camera::PinholeCamera;
use crate::error::{CoreError, CoreResult};

/// Names of the coefficients, in the order they are stored and accepted.
pub const COEFFICIENT_NAMES: [&str; 5] = ["k1", "k2", "p1", "p2", "k3"];

/// Newton iterations allowed when inverting the model ([`BrownConrady::undistort`]).
const MAX_UNDISTORT_ITERATIONS: usize = 30;

/// Brown–Conrady distortion coefficients (k1, k2, p1, p2, k3), OpenCV/TUM order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrownConrady {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl BrownConrady {
    /// Validated constructor from `[k1, k2, p1, p2, k3]`: every coefficient must be finite.
    pub fn new(coefficients: [f64; 5]) -> CoreResult<Self> {
        for (name, value) in COEFFICIENT_NAMES.iter().zip(coefficients) {
            if !value.is_finite() {
                return Err(CoreError::InvalidParameter {
                    what: format!("distortion {name}"),
                    reason: format!("must be finite, got {value}"),
                });
            }
        }
        let [k1, k2, p1, p2, k3] = coefficients;
        Ok(Self { k1, k2, p1, p2, k3 })
    }

    /// Validated constructor from a slice that must hold exactly five coefficients.
    pub fn from_slice(coefficients: &[f64]) -> CoreResult<Self> {
        let array: [f64; 5] = coefficients
            .try_into()
            .map_err(|_| CoreError::InvalidParameter {
                what: "distortion".into(),
                reason: format!(
                    "expected 5 coefficients [k1, k2, p1, p2, k3], got {}",
                    coefficients.len()
                ),
            })?;
        Self::new(array)
    }

    /// The coefficients as `[k1, k2, p1, p2, k3]`.
    pub fn coefficients(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// True when every coefficient is zero (the model is the identity).
    pub fn is_identity(&self) -> bool {
        self.coefficients().iter().all(|&c| c == 0.0)
    }

    /// The radial factor 1 + k1 r² + k2 r⁴ + k3 r⁶ at (x, y).
    pub fn radial_factor(&self, x: f64, y: f64) -> f64 {
        let r2 = x * x + y * y;
        1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
    }

    /// Distorted normalised coordinates of undistorted normalised coordinates (x, y).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// ∂(x_d, y_d)/∂(x, y) of [`Self::distort`] at (x, y).
    pub fn distort_jacobian(&self, x: f64, y: f64) -> Matrix2<f64> {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r²)
        let radial_r2 = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        // d(r²)/dx = 2x, d(r²)/dy = 2y
        let dxd_dx = radial + x * radial_r2 * 2.0 * x + 2.0 * self.p1 * y + self.p2 * 6.0 * x;
        let dxd_dy = x * radial_r2 * 2.0 * y + 2.0 * self.p1 * x + self.p2 * 2.0 * y;
        let dyd_dx = y * radial_r2 * 2.0 * x + self.p1 * 2.0 * x + 2.0 * self.p2 * y;
        let dyd_dy = radial + y * radial_r2 * 2.0 * y + self.p1 * 6.0 * y + 2.0 * self.p2 * x;
        Matrix2::new(dxd_dx, dxd_dy, dyd_dx, dyd_dy)
    }

    /// Undistorted normalised coordinates of distorted ones: Newton's method on
    /// distort(x, y) = (x_d, y_d) from (x_d, y_d), at most 30 iterations; an error when it does
    /// not converge to 1e-12 (coefficients outside the model's invertible range).
    pub fn undistort(&self, xd: f64, yd: f64) -> CoreResult<(f64, f64)> {
        if !(xd.is_finite() && yd.is_finite()) {
            return Err(CoreError::NonFinite {
                what: "distorted coordinate".into(),
                index: 0,
            });
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..MAX_UNDISTORT_ITERATIONS {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs().max(ey.abs()) < 1e-12 {
                return Ok((x, y));
            }
            let step = self
                .distort_jacobian(x, y)
                .try_inverse()
                .ok_or_else(|| not_invertible(xd, yd))?
                * nalgebra::Vector2::new(ex, ey);
            x -= step.x;
            y -= step.y;
            if !(x.is_finite() && y.is_finite()) {
                return Err(not_invertible(xd, yd));
            }
        }
        let (fx, fy) = self.distort(x, y);
        if (fx - xd).abs().max((fy - yd).abs()) < 1e-12 {
            Ok((x, y))
        } else {
            Err(not_invertible(xd, yd))
        }
    }
}

fn not_invertible(xd: f64, yd: f64) -> CoreError {
    CoreError::Degenerate {
        what: "undistortion".into(),
        reason: format!("the distortion model cannot be inverted at ({xd}, {yd})"),
    }
}

/// Marks an output pixel whose source lies outside the stored image.
const OUTSIDE: u32 = u32::MAX;

/// Bilinear tap of one output pixel: index of the top-left source pixel and the weights of the
/// right and lower neighbours.
#[derive(Debug, Clone, Copy)]
struct BilinearTap {
    top_left: u32,
    weight_x: f32,
    weight_y: f32,
}

/// Remap table of one distorted camera onto its undistorted counterpart (same K, same size).
#[derive(Debug, Clone)]
pub struct UndistortMap {
    camera: PinholeCamera,
    distortion: BrownConrady,
    source_x: Vec<f32>,
    source_y: Vec<f32>,
    bilinear: Vec<BilinearTap>,
    nearest: Vec<u32>,
}

impl UndistortMap {
    /// Builds the table for images of `camera` stored with `distortion`. Fails when the
    /// coefficients fold the image (non-positive Jacobian determinant at some output pixel) or
    /// send a pixel to a non-finite source.
    pub fn new(camera: &PinholeCamera, distortion: BrownConrady) -> CoreResult<Self> {
        let width = camera.width as usize;
        let height = camera.height as usize;
        let pixels = width
            .checked_mul(height)
            .filter(|&n| n < OUTSIDE as usize)
            .ok_or_else(|| CoreError::InvalidParameter {
                what: "camera size".into(),
                reason: format!("{width}x{height} is too large for a remap table"),
            })?;
        let mut source_x = vec![0f32; pixels];
        let mut source_y = vec![0f32; pixels];
        let cam = *camera;
        // Rows in parallel; the first failing row in row-major order is reported, so the
        // message does not depend on thread scheduling.
        let rows: Vec<CoreResult<()>> = source_x
            .par_chunks_mut(width)
            .zip(source_y.par_chunks_mut(width))
            .enumerate()
            .map(|(v, (row_x, row_y))| -> CoreResult<()> {
                let y = (v as f64 - cam.cy) / cam.fy;
                for (u, (sx, sy)) in row_x.iter_mut().zip(row_y.iter_mut()).enumerate() {
                    let x = (u as f64 - cam.cx) / cam.fx;
                    let (xd, yd) = distortion.distort(x, y);
                    let (su, sv) = (cam.fx * xd + cam.cx, cam.fy * yd + cam.cy);
                    let det = distortion.distort_jacobian(x, y).determinant();
                    let radial = distortion.radial_factor(x, y);
                    let problem = if !(su.is_finite() && sv.is_finite()) {
                        Some("non-finite source".to_string())
                    } else if radial.is_nan() || radial <= 0.0 {
                        Some(format!("radial factor {radial:.3e} <= 0"))
                    } else if det.is_nan() || det <= 0.0 {
                        Some(format!("Jacobian determinant {det:.3e} <= 0"))
                    } else {
                        None
                    };
                    if let Some(problem) = problem {
                        return Err(CoreError::InvalidParameter {
                            what: "distortion".into(),
                            reason: format!(
                                "coefficients {:?} fold the image at pixel ({u}, {v}) \
                                 ({problem}); they cannot describe this {}x{} camera",
                                distortion.coefficients(),
                                cam.width,
                                cam.height
                            ),
                        });
                    }
                    *sx = su as f32;
                    *sy = sv as f32;
                }
                Ok(())
            })
            .collect();
        rows.into_iter().collect::<CoreResult<Vec<()>>>()?;
        let (bilinear, nearest) = taps(&source_x, &source_y, width, height);
        let covered = nearest.iter().filter(|&&i| i != OUTSIDE).count();
        if covered * 2 < pixels {
            return Err(CoreError::InvalidParameter {
                what: "distortion".into(),
                reason: format!(
                    "coefficients {:?} leave {:.0} % of the undistorted {}x{} image without a \
                     source pixel (at most 50 % allowed); they cannot describe this camera",
                    distortion.coefficients(),
                    100.0 * (pixels - covered) as f64 / pixels as f64,
                    cam.width,
                    cam.height
                ),
            });
        }
        Ok(Self {
            camera: cam,
            distortion,
            source_x,
            source_y,
            bilinear,
            nearest,
        })
    }

    /// The undistorted camera: the distorted camera's K and size.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// The coefficients the table was built from.
    pub fn distortion(&self) -> &BrownConrady {
        &self.distortion
    }

    /// Distorted source coordinates (x, y), row-major, one per output pixel.
    pub fn source_coordinates(&self) -> (&[f32], &[f32]) {
        (&self.source_x, &self.source_y)
    }

    fn pixels(&self) -> usize {
        self.nearest.len()
    }

    fn check_len(&self, what: &str, len: usize, channels: usize) -> CoreResult<()> {
        let expected = self.pixels() * channels;
        if len != expected {
            return Err(CoreError::Shape {
                what: what.into(),
                expected: format!(
                    "{expected} values ({}x{}x{channels})",
                    self.camera.width, self.camera.height
                ),
                got: format!("{len}"),
            });
        }
        Ok(())
    }

    /// Undistorts an interleaved 8-bit image (row-major, `channels` values per pixel) by bilinear
    /// interpolation; pixels whose source is outside the image become 0.
    pub fn remap_colour(&self, image: &[u8], channels: usize) -> CoreResult<Vec<u8>> {
        if channels == 0 {
            return Err(CoreError::InvalidParameter {
                what: "colour channels".into(),
                reason: "must be at least 1".into(),
            });
        }
        self.check_len("colour image", image.len(), channels)?;
        let width = self.camera.width as usize;
        let step_x = usize::from(width > 1) * channels;
        let step_y = usize::from(self.camera.height > 1) * width * channels;
        let mut out = vec![0u8; image.len()];
        out.par_chunks_mut(width * channels)
            .zip(self.bilinear.par_chunks(width))
            .for_each(|(row, taps)| {
                for (pixel, tap) in row.chunks_exact_mut(channels).zip(taps) {
                    if tap.top_left == OUTSIDE {
                        continue;
                    }
                    let i00 = tap.top_left as usize * channels;
                    let (wx, wy) = (tap.weight_x, tap.weight_y);
                    for (c, value) in pixel.iter_mut().enumerate() {
                        let i = i00 + c;
                        let top =
                            f32::from(image[i]) * (1.0 - wx) + f32::from(image[i + step_x]) * wx;
                        let bottom = f32::from(image[i + step_y]) * (1.0 - wx)
                            + f32::from(image[i + step_y + step_x]) * wx;
                        let v = top * (1.0 - wy) + bottom * wy;
                        *value = (v + 0.5).clamp(0.0, 255.0) as u8;
                    }
                }
            });
        Ok(out)
    }

    /// Undistorts a depth image (metres, 0 = no measurement) by nearest-neighbour sampling:
    /// every output value is a value of the input or 0 (source outside the image). Depths must
    /// be finite and non-negative.
    pub fn remap_depth(&self, depth: &[f32]) -> CoreResult<Vec<f32>> {
        self.check_len("depth image", depth.len(), 1)?;
        if let Some(index) = depth.iter().position(|d| !d.is_finite()) {
            return Err(CoreError::NonFinite {
                what: "depth image".into(),
                index,
            });
        }
        if let Some(index) = depth.iter().position(|&d| d < 0.0) {
            let width = self.camera.width as usize;
            return Err(CoreError::InvalidParameter {
                what: "depth image".into(),
                reason: format!(
                    "negative depth {} at pixel ({}, {}) (0 marks a missing measurement)",
                    depth[index],
                    index % width,
                    index / width
                ),
            });
        }
        Ok(self.remap_nearest(depth, 0.0))
    }

    /// Undistorts a label image (instance ids, mask values) by nearest-neighbour sampling; 0
    /// where the source is outside the image.
    pub fn remap_labels(&self, labels: &[u16]) -> CoreResult<Vec<u16>> {
        self.check_len("label image", labels.len(), 1)?;
        Ok(self.remap_nearest(labels, 0))
    }

    fn remap_nearest<T: Copy + Send + Sync>(&self, image: &[T], outside: T) -> Vec<T> {
        self.nearest
            .par_iter()
            .map(|&i| {
                if i == OUTSIDE {
                    outside
                } else {
                    image[i as usize]
                }
            })
            .collect()
    }
}

/// Bilinear taps and nearest source pixels of a coordinate table. A source is inside the image
/// when it lies within the pixel area [−½, W − ½) × [−½, H − ½) (pixel centres at integers), the
/// same region for both samplers; bilinear taps clamp to the edge pixels in the outer half pixel.
fn taps(
    source_x: &[f32],
    source_y: &[f32],
    width: usize,
    height: usize,
) -> (Vec<BilinearTap>, Vec<u32>) {
    let (w, h) = (width as f32, height as f32);
    let max_x0 = width.saturating_sub(2);
    let max_y0 = height.saturating_sub(2);
    source_x
        .par_iter()
        .zip(source_y.par_iter())
        .map(|(&sx, &sy)| {
            let inside = sx >= -0.5 && sx < w - 0.5 && sy >= -0.5 && sy < h - 0.5;
            if !inside {
                let tap = BilinearTap {
                    top_left: OUTSIDE,
                    weight_x: 0.0,
                    weight_y: 0.0,
                };
                return (tap, OUTSIDE);
            }
            let cx = sx.clamp(0.0, w - 1.0);
            let cy = sy.clamp(0.0, h - 1.0);
            let x0 = (cx.floor() as usize).min(max_x0);
            let y0 = (cy.floor() as usize).min(max_y0);
            let tap = BilinearTap {
                top_left: (y0 * width + x0) as u32,
                weight_x: cx - x0 as f32,
                weight_y: cy - y0 as f32,
            };
            // Round half up, so a coordinate exactly between two pixels takes the right/lower.
            let nx = ((sx + 0.5).floor() as usize).min(width - 1);
            let ny = ((sy + 0.5).floor() as usize).min(height - 1);
            (tap, (ny * width + nx) as u32)
        })
        .unzip()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// TUM RGB-D freiburg1 (File Formats page).
    const FR1: [f64; 5] = [0.2624, -0.9531, -0.0054, 0.0026, 1.1633];

    fn fr1_camera(width: u32, height: u32) -> PinholeCamera {
        let s = f64::from(width) / 640.0;
        PinholeCamera::new(517.3 * s, 516.5 * s, 318.6 * s, 255.3 * s, width, height)
            .expect("valid camera")
    }

    #[test]
    fn zero_coefficients_are_the_identity() {
        let cam = fr1_camera(64, 48);
        let map =
            UndistortMap::new(&cam, BrownConrady::new([0.0; 5]).expect("finite")).expect("table");
        let (sx, sy) = map.source_coordinates();
        for v in 0..48usize {
            for u in 0..64usize {
                assert_relative_eq!(sx[v * 64 + u], u as f32, epsilon = 1e-4);
                assert_relative_eq!(sy[v * 64 + u], v as f32, epsilon = 1e-4);
            }
        }
        let image: Vec<u8> = (0..64 * 48 * 3).map(|i| (i * 7 % 251) as u8).collect();
        assert_eq!(map.remap_colour(&image, 3).expect("colour"), image);
        let depth: Vec<f32> = (0..64 * 48).map(|i| (i % 13) as f32 * 0.5).collect();
        assert_eq!(map.remap_depth(&depth).expect("depth"), depth);
        let labels: Vec<u16> = (0..64 * 48).map(|i| (i % 5) as u16).collect();
        assert_eq!(map.remap_labels(&labels).expect("labels"), labels);
    }

    #[test]
    fn pure_k1_matches_the_formula() {
        // With only k1 the source of output pixel (u, v) is c + f (1 + k1 r²) (x, y).
        let cam = PinholeCamera::new(100.0, 110.0, 40.0, 30.0, 80, 60).expect("camera");
        let k1 = -0.2;
        let map = UndistortMap::new(
            &cam,
            BrownConrady::new([k1, 0.0, 0.0, 0.0, 0.0]).expect("ok"),
        )
        .expect("table");
        let (sx, sy) = map.source_coordinates();
        for (u, v) in [(0usize, 0usize), (79, 59), (40, 30), (10, 50), (70, 5)] {
            let x = (u as f64 - 40.0) / 100.0;
            let y = (v as f64 - 30.0) / 110.0;
            let scale = 1.0 + k1 * (x * x + y * y);
            assert_relative_eq!(
                f64::from(sx[v * 80 + u]),
                40.0 + 100.0 * x * scale,
                epsilon = 1e-4
            );
            assert_relative_eq!(
                f64::from(sy[v * 80 + u]),
                30.0 + 110.0 * y * scale,
                epsilon = 1e-4
            );
        }
        // Barrel distortion (k1 < 0) pulls sources towards the centre: the corner's source is
        // inside the image, so the whole output is covered.
        assert!(map.nearest.iter().all(|&i| i != OUTSIDE));
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let model = BrownConrady::new(FR1).expect("finite");
        let h = 1e-6;
        for (x, y) in [(0.0, 0.0), (0.3, -0.2), (-0.55, 0.45), (0.1, 0.4)] {
            let j = model.distort_jacobian(x, y);
            let (xp, yp) = model.distort(x + h, y);
            let (xm, ym) = model.distort(x - h, y);
            let (xq, yq) = model.distort(x, y + h);
            let (xn, yn) = model.distort(x, y - h);
            assert_relative_eq!(j[(0, 0)], (xp - xm) / (2.0 * h), epsilon = 1e-7);
            assert_relative_eq!(j[(1, 0)], (yp - ym) / (2.0 * h), epsilon = 1e-7);
            assert_relative_eq!(j[(0, 1)], (xq - xn) / (2.0 * h), epsilon = 1e-7);
            assert_relative_eq!(j[(1, 1)], (yq - yn) / (2.0 * h), epsilon = 1e-7);
        }
    }

    #[test]
    fn undistort_inverts_distort_over_the_fr1_image() {
        let model = BrownConrady::new(FR1).expect("finite");
        let cam = fr1_camera(640, 480);
        for v in (0..480).step_by(37) {
            for u in (0..640).step_by(41) {
                let x = (f64::from(u) - cam.cx) / cam.fx;
                let y = (f64::from(v) - cam.cy) / cam.fy;
                let (xd, yd) = model.distort(x, y);
                let (xu, yu) = model.undistort(xd, yd).expect("converges");
                assert_relative_eq!(xu, x, epsilon = 1e-10);
                assert_relative_eq!(yu, y, epsilon = 1e-10);
            }
        }
    }

    #[test]
    fn round_trip_through_a_distorted_image_returns_the_original() {
        // Distort a smooth image by sampling it at the undistorted source of each distorted
        // pixel (the inverse model), then undistort it with the table: away from the borders the
        // result matches the original to interpolation accuracy.
        let (w, h) = (160usize, 120usize);
        let cam = fr1_camera(w as u32, h as u32);
        let model = BrownConrady::new(FR1).expect("finite");
        let smooth = |x: f64, y: f64| 128.0 + 60.0 * (x / 9.0).sin() * (y / 7.0).cos();
        let mut distorted = vec![0u8; w * h];
        for v in 0..h {
            for u in 0..w {
                let xd = (u as f64 - cam.cx) / cam.fx;
                let yd = (v as f64 - cam.cy) / cam.fy;
                let (x, y) = model.undistort(xd, yd).expect("converges");
                let value = smooth(cam.fx * x + cam.cx, cam.fy * y + cam.cy);
                distorted[v * w + u] = value.round() as u8;
            }
        }
        let map = UndistortMap::new(&cam, model).expect("table");
        let restored = map.remap_colour(&distorted, 1).expect("colour");
        let mut worst = 0.0f64;
        for v in 12..h - 12 {
            for u in 12..w - 12 {
                let err = (f64::from(restored[v * w + u]) - smooth(u as f64, v as f64)).abs();
                worst = worst.max(err);
            }
        }
        assert!(worst <= 2.0, "worst grey-level error {worst}");
    }

    #[test]
    fn depth_is_sampled_nearest_and_invalid_stays_invalid() {
        let (w, h) = (64usize, 48usize);
        let cam = fr1_camera(w as u32, h as u32);
        let map = UndistortMap::new(&cam, BrownConrady::new(FR1).expect("ok")).expect("table");
        // Every input depth is unique, so each output identifies its source pixel.
        let mut depth: Vec<f32> = (0..w * h).map(|i| 1.0 + i as f32 * 1e-3).collect();
        depth[(20 * w)..(20 * w + w)]
            .iter_mut()
            .for_each(|d| *d = 0.0);
        let out = map.remap_depth(&depth).expect("depth");
        let (sx, sy) = map.source_coordinates();
        for i in 0..w * h {
            let inside = sx[i] >= -0.5 && sx[i] < w as f32 - 0.5 && sy[i] >= -0.5;
            let inside = inside && sy[i] < h as f32 - 0.5;
            if !inside {
                assert_eq!(out[i], 0.0);
                continue;
            }
            let nx = (sx[i] + 0.5).floor() as usize;
            let ny = (sy[i] + 0.5).floor() as usize;
            assert_eq!(out[i], depth[ny * w + nx], "pixel {i}");
        }
        // Outputs sourced from the zero row are zero, and no value is a blend.
        assert!(out.contains(&0.0));
        assert!(out.iter().all(|d| *d == 0.0 || depth.contains(d)));
    }

    #[test]
    fn bad_inputs_are_refused_with_the_field_named() {
        let err = BrownConrady::new([0.1, f64::NAN, 0.0, 0.0, 0.0]).expect_err("nan");
        assert!(err.to_string().contains("distortion k2"), "{err}");
        let err = BrownConrady::from_slice(&[0.1, 0.2]).expect_err("count");
        assert!(err.to_string().contains("expected 5 coefficients"), "{err}");
        // A strongly negative k1 folds the image (r (1 + k1 r²) turns back inside it).
        let cam = fr1_camera(640, 480);
        let folding = BrownConrady::new([-5.0, 0.0, 0.0, 0.0, 0.0]).expect("finite");
        let err = UndistortMap::new(&cam, folding).expect_err("fold");
        assert!(err.to_string().contains("fold the image"), "{err}");
        let huge = BrownConrady::new([1e300, 1e300, 0.0, 0.0, 1e300]).expect("finite");
        assert!(UndistortMap::new(&cam, huge).is_err());
        // Monotone but pushing nearly every pixel out of frame: refused, not blank frames.
        let out_of_frame = BrownConrady::new([1e30, 0.0, 0.0, 0.0, 1e30]).expect("finite");
        let err = UndistortMap::new(&cam, out_of_frame).expect_err("coverage");
        assert!(err.to_string().contains("without a source pixel"), "{err}");
        // The reported fold pixel is the first in row-major order, whatever the threads do.
        let first = UndistortMap::new(&cam, folding)
            .expect_err("fold")
            .to_string();
        assert!(first.contains("at pixel (0, 0)"), "{first}");
        let map = UndistortMap::new(&fr1_camera(64, 48), BrownConrady::new(FR1).expect("ok"))
            .expect("table");
        let err = map.remap_colour(&[0u8; 10], 3).expect_err("size");
        assert!(
            err.to_string()
                .contains("colour image: expected 9216 values"),
            "{err}"
        );
        let mut depth = vec![1.0f32; 64 * 48];
        depth[65] = f32::NAN;
        let err = map.remap_depth(&depth).expect_err("nan depth");
        assert_eq!(err.to_string(), "depth image: non-finite value at index 65");
        depth[65] = -1.0;
        let err = map.remap_depth(&depth).expect_err("negative depth");
        assert!(
            err.to_string()
                .contains("negative depth -1 at pixel (1, 1)"),
            "{err}"
        );
        assert!(map.remap_colour(&[], 0).is_err());
        assert!(map.remap_labels(&[0u16; 3]).is_err());
    }

    #[test]
    fn undistort_reports_a_stationary_start_instead_of_looping() {
        // k1 = −1/3: r (1 − r²/3) is stationary at r = 1, where Newton starts for x_d = 1; the
        // step is singular (or overflows), which is reported.
        let model = BrownConrady::new([-1.0 / 3.0, 0.0, 0.0, 0.0, 0.0]).expect("finite");
        let err = model.undistort(1.0, 0.0).expect_err("stationary");
        assert!(
            err.to_string().contains("cannot be inverted at (1, 0)"),
            "{err}"
        );
        assert!(model.undistort(f64::NAN, 0.0).is_err());
        // A regular point still inverts.
        let (x, y) = model.undistort(0.3, -0.1).expect("regular");
        let (xd, yd) = model.distort(x, y);
        assert_relative_eq!(xd, 0.3, epsilon = 1e-12);
        assert_relative_eq!(yd, -0.1, epsilon = 1e-12);
    }
}
