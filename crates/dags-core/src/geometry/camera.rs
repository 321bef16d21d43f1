//! Pinhole camera: projection, back-projection and their Jacobians; depth image to points.
//!
//! π(p) = (fx x/z + cx, fy y/z + cy) for a point p = (x, y, z) in the OpenCV camera frame; pixel
//! centres sit at integer coordinates (SPEC, Conventions), so pixel (u, v) covers
//! [u − ½, u + ½) × [v − ½, v + ½).

use nalgebra::{Matrix2x3, Matrix2x6, Matrix3, Vector2, Vector3};

use super::se3;
use crate::error::{CoreError, CoreResult};

/// Pinhole intrinsics and image size.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PinholeCamera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

impl PinholeCamera {
    /// Validated constructor: focal lengths must be positive and finite, the principal point
    /// finite, and the image non-empty.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> CoreResult<Self> {
        for (name, v) in [("fx", fx), ("fy", fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CoreError::InvalidParameter {
                    what: format!("camera {name}"),
                    reason: format!("must be positive and finite, got {v}"),
                });
            }
        }
        for (name, v) in [("cx", cx), ("cy", cy)] {
            if !v.is_finite() {
                return Err(CoreError::InvalidParameter {
                    what: format!("camera {name}"),
                    reason: format!("must be finite, got {v}"),
                });
            }
        }
        if width == 0 || height == 0 {
            return Err(CoreError::InvalidParameter {
                what: "camera size".into(),
                reason: format!("width and height must be positive, got {width}x{height}"),
            });
        }
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        })
    }

    /// The intrinsic matrix K.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Projects a camera-frame point; `None` when it is not in front of the camera (z ≤ 0), is
    /// not finite, or its pixel position overflows f64.
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p.z > 0.0 && p.iter().all(|v| v.is_finite()) {
            let uv = Vector2::new(
                self.fx * (p.x / p.z) + self.cx,
                self.fy * (p.y / p.z) + self.cy,
            );
            uv.iter().all(|v| v.is_finite()).then_some(uv)
        } else {
            None
        }
    }

    /// ∂π/∂p at a camera-frame point with z ≠ 0.
    pub fn project_jacobian(&self, p: &Vector3<f64>) -> Matrix2x3<f64> {
        let iz = 1.0 / p.z;
        let iz2 = iz * iz;
        Matrix2x3::new(
            self.fx * iz,
            0.0,
            -self.fx * p.x * iz2,
            0.0,
            self.fy * iz,
            -self.fy * p.y * iz2,
        )
    }

    /// ∂π(exp(ξ) p)/∂ξ at ξ = 0 for a camera-frame point p: the pose Jacobian of a reprojection
    /// residual under left perturbation of `camera_from_world`.
    pub fn project_pose_jacobian(&self, p: &Vector3<f64>) -> Matrix2x6<f64> {
        self.project_jacobian(p) * se3::transformed_point_jacobian(p)
    }

    /// Back-projects pixel (u, v) at depth z (metres along the optical axis).
    pub fn unproject(&self, u: f64, v: f64, depth: f64) -> Vector3<f64> {
        Vector3::new(
            (u - self.cx) / self.fx * depth,
            (v - self.cy) / self.fy * depth,
            depth,
        )
    }

    /// ∂ unproject / ∂(u, v, depth).
    pub fn unproject_jacobian(&self, u: f64, v: f64, depth: f64) -> Matrix3<f64> {
        Matrix3::new(
            depth / self.fx,
            0.0,
            (u - self.cx) / self.fx,
            0.0,
            depth / self.fy,
            (v - self.cy) / self.fy,
            0.0,
            0.0,
            1.0,
        )
    }

    /// Whether a projected pixel position falls on the image.
    pub fn contains(&self, uv: &Vector2<f64>) -> bool {
        uv.x >= -0.5
            && uv.y >= -0.5
            && uv.x < self.width as f64 - 0.5
            && uv.y < self.height as f64 - 0.5
    }

    /// Back-projects a row-major depth image (metres, 0 or non-finite = missing) to camera-frame
    /// points, keeping depths in `[min_depth, max_depth]`. Returns `(pixel index, point)` pairs.
    pub fn backproject_depth(
        &self,
        depth: &[f32],
        min_depth: f32,
        max_depth: f32,
    ) -> CoreResult<Vec<(usize, Vector3<f32>)>> {
        let expected = self.width as usize * self.height as usize;
        if depth.len() != expected {
            return Err(CoreError::Shape {
                what: "depth image".into(),
                expected: format!("{}x{} = {expected} pixels", self.width, self.height),
                got: format!("{} pixels", depth.len()),
            });
        }
        if !(min_depth.is_finite() && min_depth >= 0.0) {
            return Err(CoreError::InvalidParameter {
                what: "min_depth".into(),
                reason: format!("must be finite and >= 0, got {min_depth}"),
            });
        }
        if max_depth.is_nan() || max_depth < min_depth {
            return Err(CoreError::InvalidParameter {
                what: "max_depth".into(),
                reason: format!("must be >= min_depth ({min_depth}), got {max_depth}"),
            });
        }
        let w = self.width as usize;
        let (fx, fy, cx, cy) = (
            self.fx as f32,
            self.fy as f32,
            self.cx as f32,
            self.cy as f32,
        );
        let points: Vec<(usize, Vector3<f32>)> = depth
            .iter()
            .enumerate()
            .filter(|(_, &z)| z.is_finite() && z > 0.0 && z >= min_depth && z <= max_depth)
            .map(|(i, &z)| {
                let (u, v) = ((i % w) as f32, (i / w) as f32);
                (i, Vector3::new((u - cx) / fx * z, (v - cy) / fy * z, z))
            })
            .collect();
        // Extreme intrinsics (fx below f32's range, |cx| near f32::MAX) overflow f32.
        if let Some((i, _)) = points
            .iter()
            .find(|(_, p)| !p.iter().all(|v| v.is_finite()))
        {
            return Err(CoreError::InvalidParameter {
                what: "camera intrinsics".into(),
                reason: format!(
                    "back-projecting pixel {i} (depth {}) overflows f32: fx = {}, fy = {}, \
                     cx = {}, cy = {}",
                    depth[*i], self.fx, self.fy, self.cx, self.cy
                ),
            });
        }
        Ok(points)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn tum_fr1() -> PinholeCamera {
        PinholeCamera::new(517.3, 516.5, 318.6, 255.3, 640, 480).unwrap()
    }

    #[test]
    fn rejects_bad_intrinsics() {
        assert!(PinholeCamera::new(0.0, 1.0, 0.0, 0.0, 1, 1).is_err());
        assert!(PinholeCamera::new(1.0, f64::NAN, 0.0, 0.0, 1, 1).is_err());
        assert!(PinholeCamera::new(1.0, 1.0, f64::INFINITY, 0.0, 1, 1).is_err());
        assert!(PinholeCamera::new(1.0, 1.0, 0.0, 0.0, 0, 1).is_err());
    }

    #[test]
    fn principal_point_and_known_pixel() {
        let cam = tum_fr1();
        let uv = cam.project(&Vector3::new(0.0, 0.0, 2.0)).unwrap();
        assert_relative_eq!(uv, Vector2::new(318.6, 255.3));
        let uv = cam.project(&Vector3::new(1.0, -0.5, 2.0)).unwrap();
        assert_relative_eq!(uv, Vector2::new(517.3 * 0.5 + 318.6, 516.5 * -0.25 + 255.3));
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn unproject_inverts_project() {
        let cam = tum_fr1();
        let p = Vector3::new(0.3, -0.7, 3.1);
        let uv = cam.project(&p).unwrap();
        assert_relative_eq!(cam.unproject(uv.x, uv.y, p.z), p, epsilon = 1e-12);
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let cam = tum_fr1();
        let p = Vector3::new(0.3, -0.7, 3.1);
        let h = 1e-6;
        let j = cam.project_jacobian(&p);
        for c in 0..3 {
            let mut d = Vector3::zeros();
            d[c] = h;
            let num = (cam.project(&(p + d)).unwrap() - cam.project(&(p - d)).unwrap()) / (2.0 * h);
            assert_relative_eq!(num, j.column(c).into_owned(), epsilon = 1e-6);
        }
        let jp = cam.project_pose_jacobian(&p);
        for c in 0..6 {
            let mut xi = se3::Twist::zeros();
            xi[c] = h;
            let plus = se3::exp(&xi) * nalgebra::Point3::from(p);
            let minus = se3::exp(&(-xi)) * nalgebra::Point3::from(p);
            let num = (cam.project(&plus.coords).unwrap() - cam.project(&minus.coords).unwrap())
                / (2.0 * h);
            assert_relative_eq!(num, jp.column(c).into_owned(), epsilon = 1e-5);
        }
        let (u, v, z) = (100.0, 400.0, 2.5);
        let ju = cam.unproject_jacobian(u, v, z);
        for c in 0..3 {
            let mut d = Vector3::zeros();
            d[c] = h;
            let num = (cam.unproject(u + d.x, v + d.y, z + d.z)
                - cam.unproject(u - d.x, v - d.y, z - d.z))
                / (2.0 * h);
            assert_relative_eq!(num, ju.column(c).into_owned(), epsilon = 1e-6);
        }
    }

    #[test]
    fn backproject_depth_filters_and_places_points() {
        let cam = PinholeCamera::new(2.0, 2.0, 1.0, 0.5, 3, 2).unwrap();
        let depth = [1.0, 0.0, f32::NAN, 2.0, 9.0, 4.0];
        let pts = cam.backproject_depth(&depth, 0.1, 5.0).unwrap();
        let idx: Vec<usize> = pts.iter().map(|p| p.0).collect();
        assert_eq!(idx, vec![0, 3, 5]);
        // pixel 3 is (u, v) = (0, 1) at z = 2: x = (0 − 1)/2·2 = −1, y = (1 − 0.5)/2·2 = 0.5.
        assert_relative_eq!(pts[1].1, Vector3::new(-1.0, 0.5, 2.0));
        assert!(cam.backproject_depth(&depth[..5], 0.1, 5.0).is_err());
    }

    #[test]
    fn contains_uses_pixel_centre_convention() {
        let cam = PinholeCamera::new(1.0, 1.0, 0.0, 0.0, 4, 3).unwrap();
        assert!(cam.contains(&Vector2::new(-0.5, -0.5)));
        assert!(cam.contains(&Vector2::new(3.49, 2.49)));
        assert!(!cam.contains(&Vector2::new(3.5, 0.0)));
        assert!(!cam.contains(&Vector2::new(0.0, -0.51)));
    }
}
