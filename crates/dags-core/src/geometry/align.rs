//! Least-squares similarity / rigid alignment of corresponding 3-D point sets (Umeyama 1991).
//!
//! Finds (s, R, t) minimising Σ ‖dst_i − (s R src_i + t)‖²: with centred sets X, Y and
//! Σ_xy = Y Xᵀ / n = U D Vᵀ, R = U S Vᵀ (S fixes det R = +1), s = tr(D S) / σ_x² (or 1 for
//! the rigid variant, Horn's problem), t = μ_y − s R μ_x. This is the alignment of the TUM ATE
//! protocol.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::error::{CoreError, CoreResult};

/// Iteration cap of the 3×3 SVD (it converges in a handful; the cap only bounds bad input).
const SVD_MAX_ITERATIONS: usize = 1000;

/// Coordinates up to this magnitude keep the covariance finite in f64.
pub const MAX_COORDINATE: f64 = 1e150;

/// dst ≈ scale · rotation · src + translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity3 {
    pub rotation: Rotation3<f64>,
    pub translation: Vector3<f64>,
    pub scale: f64,
}

impl Similarity3 {
    /// Applies the transform to a point.
    pub fn transform(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p * self.scale + self.translation
    }
}

/// Umeyama alignment of `src` onto `dst`; `with_scale = false` gives the rigid (SE(3)) fit.
pub fn umeyama(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    with_scale: bool,
) -> CoreResult<Similarity3> {
    if src.len() != dst.len() {
        return Err(CoreError::Shape {
            what: "umeyama dst".into(),
            expected: format!("{} points (as src)", src.len()),
            got: format!("{} points", dst.len()),
        });
    }
    if src.len() < 3 {
        return Err(CoreError::TooFewSamples {
            what: "umeyama".into(),
            needed: 3,
            got: src.len(),
        });
    }
    for (name, set) in [("src", src), ("dst", dst)] {
        if let Some(i) = set.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(CoreError::NonFinite {
                what: format!("umeyama {name}"),
                index: i,
            });
        }
    }
    for (name, set) in [("src", src), ("dst", dst)] {
        if let Some(i) = set.iter().position(|p| p.amax() > MAX_COORDINATE) {
            return Err(CoreError::InvalidParameter {
                what: format!("umeyama {name}[{i}]"),
                reason: format!("|coordinate| must not exceed {MAX_COORDINATE:e}"),
            });
        }
    }
    let n = src.len() as f64;
    let mean_src = src.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let mean_dst = dst.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let mut cov = Matrix3::zeros();
    let mut var_src = 0.0;
    for (s, d) in src.iter().zip(dst) {
        let xs = s - mean_src;
        let xd = d - mean_dst;
        cov += xd * xs.transpose();
        var_src += xs.norm_squared();
    }
    cov /= n;
    var_src /= n;
    if var_src <= f64::EPSILON * mean_src.norm_squared().max(1.0) {
        return Err(CoreError::Degenerate {
            what: "umeyama src".into(),
            reason: "all points coincide".into(),
        });
    }
    if !(var_src.is_finite() && cov.iter().all(|v| v.is_finite())) {
        return Err(CoreError::InvalidParameter {
            what: "umeyama src/dst".into(),
            reason: format!(
                "coordinates too large: their covariance overflows f64 (|coordinate| must stay \
                 below {MAX_COORDINATE:e})"
            ),
        });
    }
    // An iteration cap: nalgebra's plain `svd` iterates until convergence without one.
    let svd = cov.try_svd(true, true, f64::EPSILON, SVD_MAX_ITERATIONS);
    let Some((Some(u), Some(v_t), mut sv)) = svd.map(|s| (s.u, s.v_t, s.singular_values)) else {
        return Err(CoreError::Degenerate {
            what: "umeyama".into(),
            reason: "SVD did not converge".into(),
        });
    };
    // Rank below 2 leaves the rotation undetermined (collinear points).
    let max_sv = sv.max();
    if sv
        .iter()
        .filter(|&&x| x > 1e-12 * max_sv.max(1e-300))
        .count()
        < 2
    {
        return Err(CoreError::Degenerate {
            what: "umeyama".into(),
            reason: "points are collinear".into(),
        });
    }
    let mut s_fix = Matrix3::identity();
    if (u.determinant() * v_t.determinant()) < 0.0 {
        s_fix[(2, 2)] = -1.0;
        sv[2] = -sv[2];
    }
    let rotation = Rotation3::from_matrix_unchecked(u * s_fix * v_t);
    let scale = if with_scale { sv.sum() / var_src } else { 1.0 };
    let translation = mean_dst - rotation * mean_src * scale;
    Ok(Similarity3 {
        rotation,
        translation,
        scale,
    })
}

/// Convenience: aligns point slices and returns the residual RMSE after alignment.
pub fn aligned_rmse(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    with_scale: bool,
) -> CoreResult<(Similarity3, f64)> {
    let sim = umeyama(src, dst, with_scale)?;
    let sq: f64 = src
        .iter()
        .zip(dst)
        .map(|(s, d)| (sim.transform(s) - d).norm_squared())
        .sum();
    Ok((sim, (sq / src.len() as f64).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::so3;
    use approx::assert_relative_eq;
    use rand::{Rng, SeedableRng};

    fn cloud(n: usize, seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(0.5..4.0),
                )
            })
            .collect()
    }

    #[test]
    fn recovers_known_rigid_transform() {
        let src = cloud(50, 1);
        let r = so3::exp(&Vector3::new(0.4, -1.2, 2.0));
        let t = Vector3::new(1.0, -3.0, 0.25);
        let dst: Vec<_> = src.iter().map(|p| r * p + t).collect();
        let sim = umeyama(&src, &dst, false).unwrap();
        assert_relative_eq!(sim.rotation.matrix(), r.matrix(), epsilon = 1e-10);
        assert_relative_eq!(sim.translation, t, epsilon = 1e-10);
        assert_relative_eq!(sim.scale, 1.0);
    }

    #[test]
    fn recovers_known_similarity() {
        let src = cloud(20, 2);
        let r = so3::exp(&Vector3::new(-0.3, 0.2, 3.0));
        let t = Vector3::new(-0.5, 0.5, 2.0);
        let s = 2.7;
        let dst: Vec<_> = src.iter().map(|p| r * p * s + t).collect();
        let (sim, rmse) = aligned_rmse(&src, &dst, true).unwrap();
        assert_relative_eq!(sim.scale, s, epsilon = 1e-10);
        assert_relative_eq!(sim.rotation.matrix(), r.matrix(), epsilon = 1e-10);
        assert_relative_eq!(sim.translation, t, epsilon = 1e-9);
        assert!(rmse < 1e-10);
    }

    #[test]
    fn handles_reflection_case_with_proper_rotation() {
        // Planar points: the covariance has a zero singular value; R must still be a rotation.
        let src: Vec<_> = (0..10)
            .map(|i| Vector3::new(i as f64, (i * i) as f64 * 0.1, 0.0))
            .collect();
        let r = so3::exp(&Vector3::new(0.0, 0.0, 0.7));
        let dst: Vec<_> = src.iter().map(|p| r * p).collect();
        let sim = umeyama(&src, &dst, false).unwrap();
        assert_relative_eq!(sim.rotation.matrix().determinant(), 1.0, epsilon = 1e-12);
        assert_relative_eq!(sim.rotation.matrix(), r.matrix(), epsilon = 1e-9);
    }

    #[test]
    fn rejects_bad_input() {
        let p = cloud(5, 3);
        assert!(matches!(
            umeyama(&p, &p[..4], false),
            Err(CoreError::Shape { .. })
        ));
        assert!(matches!(
            umeyama(&p[..2], &p[..2], false),
            Err(CoreError::TooFewSamples { .. })
        ));
        let mut q = p.clone();
        q[3].x = f64::NAN;
        assert!(matches!(
            umeyama(&p, &q, false),
            Err(CoreError::NonFinite { index: 3, .. })
        ));
        let same = vec![Vector3::new(1.0, 2.0, 3.0); 5];
        assert!(matches!(
            umeyama(&same, &p, false),
            Err(CoreError::Degenerate { .. })
        ));
        let line: Vec<_> = (0..5).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
        assert!(matches!(
            umeyama(&line, &line, false),
            Err(CoreError::Degenerate { .. })
        ));
    }
}
