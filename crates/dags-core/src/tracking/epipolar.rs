//! Epipolar verification (paper §C "Densification with Epipolar-Geometry Verification", Eqs.
//! epi_dist and agg_epi; SPEC, Tracking).
//!
//! * F = K⁻ᵀ [t]ₓ R K⁻¹ with (R, t) = camera2_from_camera1, or a RANSAC 8-point estimate
//!   (Hartley-normalised, rank 2 enforced) from matches.
//! * d = |p₂ᵀ F p₁| / √(a² + b²), (a, b, c) = F p₁: pixel distance of p₂ to the epipolar line.
//! * Per Gaussian: median d over its matches; static when below ε = 1 px (paper).
//! * When the baseline is below 1 cm (pure rotation, still camera) F is ill-conditioned: the
//!   depth-based transfer error (back-project p₁ with its depth, move by camera2_from_camera1,
//!   project, distance to p₂) replaces d, same threshold (SPEC).
//!
//! [`verify_gaussians`] is the entry point the MP engine and mapping call on ambiguous
//! (MP-suppressed, near-boundary) Gaussians.

use nalgebra::{DMatrix, Matrix3, Point3, Vector2, Vector3};

use super::pose::SplitMix;
use crate::error::{CoreError, CoreResult};
use crate::geometry::camera::PinholeCamera;
use crate::geometry::se3::Pose;
use crate::geometry::so3::hat;

/// Verification settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpipolarConfig {
    /// ε: a Gaussian is static when its median distance is below this (paper: 1 px).
    pub threshold_px: f64,
    /// Baseline below which the depth-transfer error replaces F (SPEC: 1 cm).
    pub min_baseline_m: f64,
    /// RANSAC iterations of the 8-point estimate.
    pub ransac_iterations: usize,
    /// RANSAC inlier distance, pixels.
    pub ransac_threshold_px: f64,
}

impl Default for EpipolarConfig {
    fn default() -> Self {
        Self {
            threshold_px: 1.0,
            min_baseline_m: 0.01,
            ransac_iterations: 200,
            ransac_threshold_px: 1.0,
        }
    }
}

/// Rejects NaN, negative or infinite thresholds (each must be finite and > 0, the baseline
/// finite and ≥ 0), naming the field, so that no comparison silently fails.
fn check_thresholds(config: &EpipolarConfig) -> CoreResult<()> {
    for (what, v, zero_ok) in [
        ("epipolar threshold_px", config.threshold_px, false),
        (
            "epipolar ransac_threshold_px",
            config.ransac_threshold_px,
            false,
        ),
        ("epipolar min_baseline_m", config.min_baseline_m, true),
    ] {
        let ok = v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0));
        if !ok {
            return Err(CoreError::InvalidParameter {
                what: what.into(),
                reason: format!(
                    "must be finite and {}, got {v}",
                    if zero_ok { ">= 0" } else { "> 0" }
                ),
            });
        }
    }
    if config.ransac_iterations == 0 {
        return Err(CoreError::InvalidParameter {
            what: "epipolar ransac_iterations".into(),
            reason: "must be at least 1".into(),
        });
    }
    Ok(())
}

/// F = K₂⁻ᵀ [t]ₓ R K₁⁻¹ for (R, t) = camera2_from_camera1; p₂ᵀ F p₁ = 0 for true matches.
pub fn fundamental_from_pose(
    camera1: &PinholeCamera,
    camera2: &PinholeCamera,
    camera2_from_camera1: &Pose,
) -> CoreResult<Matrix3<f64>> {
    let k1_inv = camera1
        .k()
        .try_inverse()
        .ok_or_else(|| CoreError::Degenerate {
            what: "camera1 intrinsics".into(),
            reason: "K is singular".into(),
        })?;
    let k2_inv = camera2
        .k()
        .try_inverse()
        .ok_or_else(|| CoreError::Degenerate {
            what: "camera2 intrinsics".into(),
            reason: "K is singular".into(),
        })?;
    let r = camera2_from_camera1
        .rotation
        .to_rotation_matrix()
        .into_inner();
    let t = camera2_from_camera1.translation.vector;
    let essential = hat(&t) * r;
    let f = k2_inv.transpose() * essential * k1_inv;
    // Finite but extreme intrinsics or translations (|fx| or |t| near f64::MAX) overflow.
    if !f.iter().all(|v| v.is_finite()) {
        return Err(CoreError::Degenerate {
            what: "fundamental_from_pose".into(),
            reason: "F overflows f64: intrinsics or translation too extreme".into(),
        });
    }
    Ok(f)
}

/// Distance (pixels) of p₂ to the epipolar line F p₁; infinite when the line is undefined.
pub fn epipolar_distance(f: &Matrix3<f64>, p1: &Vector2<f64>, p2: &Vector2<f64>) -> f64 {
    let line = f * Vector3::new(p1.x, p1.y, 1.0);
    let norm = (line.x * line.x + line.y * line.y).sqrt();
    if norm <= f64::EPSILON || !norm.is_finite() {
        return f64::INFINITY;
    }
    (line.dot(&Vector3::new(p2.x, p2.y, 1.0))).abs() / norm
}

/// Depth-transfer error: |π(T · π⁻¹(p₁, z₁)) − p₂| with T = camera2_from_camera1.
pub fn transfer_error(
    camera: &PinholeCamera,
    camera2_from_camera1: &Pose,
    p1: &Vector2<f64>,
    depth1: f64,
    p2: &Vector2<f64>,
) -> Option<f64> {
    if !(depth1 > 0.0 && depth1.is_finite()) {
        return None;
    }
    let x1 = camera.unproject(p1.x, p1.y, depth1);
    let x2 = camera2_from_camera1 * Point3::from(x1);
    camera.project(&x2.coords).map(|uv| (uv - p2).norm())
}

/// Iteration cap of the SVDs (they converge in tens; the cap only bounds bad input).
const SVD_MAX_ITERATIONS: usize = 10_000;

/// Similarity that centres points and scales their mean distance to √2 (Hartley).
fn normalisation(points: &[Vector2<f64>]) -> Matrix3<f64> {
    let n = points.len() as f64;
    let mean = points.iter().fold(Vector2::zeros(), |a, p| a + p) / n;
    let spread = points.iter().map(|p| (p - mean).norm()).sum::<f64>() / n;
    let s = if spread > 0.0 {
        std::f64::consts::SQRT_2 / spread
    } else {
        1.0
    };
    Matrix3::new(s, 0.0, -s * mean.x, 0.0, s, -s * mean.y, 0.0, 0.0, 1.0)
}

/// Normalised 8-point estimate of F from ≥ 8 matches (p₂ᵀ F p₁ = 0), rank 2, ‖F‖ = 1.
pub fn eight_point(p1: &[Vector2<f64>], p2: &[Vector2<f64>]) -> CoreResult<Matrix3<f64>> {
    if p1.len() != p2.len() {
        return Err(CoreError::Shape {
            what: "eight_point p2".into(),
            expected: format!("{} points (as p1)", p1.len()),
            got: format!("{} points", p2.len()),
        });
    }
    if p1.len() < 8 {
        return Err(CoreError::TooFewSamples {
            what: "eight_point".into(),
            needed: 8,
            got: p1.len(),
        });
    }
    for (i, (a, b)) in p1.iter().zip(p2).enumerate() {
        if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
            return Err(CoreError::NonFinite {
                what: "eight_point matches".into(),
                index: i,
            });
        }
    }
    let t1 = normalisation(p1);
    let t2 = normalisation(p2);
    let n = p1.len();
    let mut a = DMatrix::<f64>::zeros(n.max(9), 9);
    for (i, (x1, x2)) in p1.iter().zip(p2).enumerate() {
        let q1 = t1 * Vector3::new(x1.x, x1.y, 1.0);
        let q2 = t2 * Vector3::new(x2.x, x2.y, 1.0);
        for r in 0..3 {
            for c in 0..3 {
                a[(i, 3 * r + c)] = q2[r] * q1[c];
            }
        }
    }
    // Finite matches can still overflow the normalisation (|uv| near f64::MAX); nalgebra's
    // SVD would then iterate forever, so check and cap the iterations.
    if !a.iter().all(|v| v.is_finite()) {
        return Err(CoreError::Degenerate {
            what: "eight_point matches".into(),
            reason: "coordinates too large: the normalised system overflows f64".into(),
        });
    }
    let svd = a
        .try_svd(false, true, f64::EPSILON, SVD_MAX_ITERATIONS)
        .ok_or_else(|| CoreError::Degenerate {
            what: "eight_point".into(),
            reason: "SVD did not converge".into(),
        })?;
    let v_t = svd.v_t.ok_or_else(|| CoreError::Degenerate {
        what: "eight_point".into(),
        reason: "SVD failed".into(),
    })?;
    // Right singular vector of the smallest singular value.
    let (k, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))
        .ok_or_else(|| CoreError::Degenerate {
            what: "eight_point".into(),
            reason: "no singular values".into(),
        })?;
    let f_norm = Matrix3::from_fn(|r, c| v_t[(k, 3 * r + c)]);
    let Some(svd3) = f_norm.try_svd(true, true, f64::EPSILON, SVD_MAX_ITERATIONS) else {
        return Err(CoreError::Degenerate {
            what: "eight_point".into(),
            reason: "rank-2 projection did not converge".into(),
        });
    };
    let (Some(u), Some(vt)) = (svd3.u, svd3.v_t) else {
        return Err(CoreError::Degenerate {
            what: "eight_point".into(),
            reason: "rank-2 projection failed".into(),
        });
    };
    let mut s = svd3.singular_values;
    // nalgebra sorts singular values in decreasing order.
    s[2] = 0.0;
    let f_rank2 = u * Matrix3::from_diagonal(&s) * vt;
    let f = t2.transpose() * f_rank2 * t1;
    let norm = f.norm();
    if norm <= f64::EPSILON || !norm.is_finite() {
        return Err(CoreError::Degenerate {
            what: "eight_point".into(),
            reason: "matches are degenerate (F vanishes)".into(),
        });
    }
    Ok(f / norm)
}

/// RANSAC 8-point: the F with most matches within `ransac_threshold_px` (symmetric check on
/// the image-2 line), refitted on its inliers; `None` with fewer than 8 matches.
pub fn ransac_fundamental(
    p1: &[Vector2<f64>],
    p2: &[Vector2<f64>],
    config: &EpipolarConfig,
    seed: u64,
) -> CoreResult<Option<(Matrix3<f64>, Vec<bool>)>> {
    check_thresholds(config)?;
    if p1.len() != p2.len() {
        return Err(CoreError::Shape {
            what: "ransac_fundamental p2".into(),
            expected: format!("{} points (as p1)", p1.len()),
            got: format!("{} points", p2.len()),
        });
    }
    if p1.len() < 8 {
        return Ok(None);
    }
    let mut rng = SplitMix::new(seed);
    let inliers_of = |f: &Matrix3<f64>| -> Vec<bool> {
        p1.iter()
            .zip(p2)
            .map(|(a, b)| {
                epipolar_distance(f, a, b) < config.ransac_threshold_px
                    && epipolar_distance(&f.transpose(), b, a) < config.ransac_threshold_px
            })
            .collect()
    };
    let mut best: Option<(Matrix3<f64>, Vec<bool>, usize)> = None;
    for _ in 0..config.ransac_iterations {
        let mut idx: Vec<usize> = Vec::with_capacity(8);
        while idx.len() < 8 {
            let k = rng.below(p1.len());
            if !idx.contains(&k) {
                idx.push(k);
            }
        }
        let s1: Vec<_> = idx.iter().map(|&k| p1[k]).collect();
        let s2: Vec<_> = idx.iter().map(|&k| p2[k]).collect();
        let Ok(f) = eight_point(&s1, &s2) else {
            continue;
        };
        let inl = inliers_of(&f);
        let count = inl.iter().filter(|x| **x).count();
        if best.as_ref().is_none_or(|b| count > b.2) {
            best = Some((f, inl, count));
        }
    }
    let Some((f, inl, count)) = best else {
        return Ok(None);
    };
    if count >= 8 {
        let s1: Vec<_> = p1.iter().zip(&inl).filter(|x| *x.1).map(|x| *x.0).collect();
        let s2: Vec<_> = p2.iter().zip(&inl).filter(|x| *x.1).map(|x| *x.0).collect();
        if let Ok(refit) = eight_point(&s1, &s2) {
            let inl2 = inliers_of(&refit);
            if inl2.iter().filter(|x| **x).count() >= count {
                return Ok(Some((refit, inl2)));
            }
        }
    }
    Ok(Some((f, inl)))
}

/// One match of a Gaussian between frame 1 (e.g. a keyframe) and frame 2 (current).
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianObservation {
    /// Gaussian id (index in the map).
    pub gaussian_id: u64,
    /// Pixel in frame 1.
    pub uv1: Vector2<f64>,
    /// Pixel in frame 2.
    pub uv2: Vector2<f64>,
    /// Sensor depth at uv1 (metres), used by the depth-transfer fallback.
    pub depth1: Option<f64>,
}

/// How the distances were measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VerificationMethod {
    /// Point-to-epipolar-line distance.
    Epipolar,
    /// Depth-transfer error (baseline below `min_baseline_m`).
    DepthTransfer,
}

/// Verdict for one Gaussian.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianVerdict {
    /// Gaussian id.
    pub gaussian_id: u64,
    /// Median distance over its usable matches (NaN when none was usable).
    pub median_distance_px: f64,
    /// Number of matches behind the median.
    pub n_matches: usize,
    /// Median below ε.
    pub is_static: bool,
}

/// Result of [`verify_gaussians`].
#[derive(Debug, Clone, PartialEq)]
pub struct Verification {
    /// Method used for every match of this call.
    pub method: VerificationMethod,
    /// One verdict per distinct Gaussian id, in order of first appearance.
    pub verdicts: Vec<GaussianVerdict>,
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Verifies Gaussians by the median epipolar (or depth-transfer) distance of their matches.
/// `fundamental` overrides F from the pose (e.g. a RANSAC estimate); it is ignored when the
/// baseline is short, where the depth transfer is used.
pub fn verify_gaussians(
    camera: &PinholeCamera,
    camera2_from_camera1: &Pose,
    observations: &[GaussianObservation],
    fundamental: Option<&Matrix3<f64>>,
    config: &EpipolarConfig,
) -> CoreResult<Verification> {
    check_thresholds(config)?;
    if let Some(f) = fundamental {
        let row_major: Vec<f64> = f.transpose().iter().copied().collect();
        crate::geometry::validate::check_finite("fundamental", &row_major)?;
    }
    for (i, o) in observations.iter().enumerate() {
        if !(o.uv1.iter().chain(o.uv2.iter()).all(|v| v.is_finite())) {
            return Err(CoreError::NonFinite {
                what: "gaussian observation".into(),
                index: i,
            });
        }
    }
    let baseline = camera2_from_camera1.inverse().translation.vector.norm();
    let method = if baseline < config.min_baseline_m {
        VerificationMethod::DepthTransfer
    } else {
        VerificationMethod::Epipolar
    };
    let f = match (method, fundamental) {
        (VerificationMethod::Epipolar, Some(f)) => *f,
        (VerificationMethod::Epipolar, None) => {
            fundamental_from_pose(camera, camera, camera2_from_camera1)?
        }
        (VerificationMethod::DepthTransfer, _) => Matrix3::zeros(),
    };
    let mut order: Vec<u64> = Vec::new();
    let mut distances: std::collections::HashMap<u64, Vec<f64>> = Default::default();
    for o in observations {
        let entry = distances.entry(o.gaussian_id).or_insert_with(|| {
            order.push(o.gaussian_id);
            Vec::new()
        });
        let d = match method {
            VerificationMethod::Epipolar => Some(epipolar_distance(&f, &o.uv1, &o.uv2)),
            VerificationMethod::DepthTransfer => o
                .depth1
                .and_then(|z| transfer_error(camera, camera2_from_camera1, &o.uv1, z, &o.uv2)),
        };
        if let Some(d) = d.filter(|d| d.is_finite()) {
            entry.push(d);
        }
    }
    let verdicts = order
        .into_iter()
        .map(|id| {
            let mut d = distances.remove(&id).unwrap_or_default();
            let n = d.len();
            let m = median(&mut d);
            GaussianVerdict {
                gaussian_id: id,
                median_distance_px: m,
                n_matches: n,
                is_static: n > 0 && m < config.threshold_px,
            }
        })
        .collect();
    Ok(Verification { method, verdicts })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::se3;
    use crate::geometry::so3;

    fn camera() -> PinholeCamera {
        PinholeCamera::new(525.0, 520.0, 319.5, 239.5, 640, 480).unwrap()
    }

    fn relative() -> Pose {
        se3::from_rt(
            so3::exp(&Vector3::new(0.02, -0.05, 0.01)).matrix(),
            &Vector3::new(0.1, 0.02, -0.03),
        )
    }

    fn true_matches(rel: &Pose, n: usize) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
        let cam = camera();
        let mut p1 = Vec::new();
        let mut p2 = Vec::new();
        for i in 0..n {
            let u = 30.0 + (i * 37 % 580) as f64;
            let v = 25.0 + (i * 53 % 430) as f64;
            let z = 1.0 + (i % 7) as f64 * 0.4;
            let x1 = cam.unproject(u, v, z);
            let x2 = rel * Point3::from(x1);
            if let Some(uv2) = cam.project(&x2.coords) {
                p1.push(Vector2::new(u, v));
                p2.push(uv2);
            }
        }
        (p1, p2)
    }

    #[test]
    fn sideways_translation_gives_vertical_pixel_offset() {
        // Pure x translation with one camera: epipolar lines are the image rows, so the
        // distance is |v₂ − v₁|.
        let cam = PinholeCamera::new(500.0, 500.0, 320.0, 240.0, 640, 480).unwrap();
        let rel = se3::from_rt(&Matrix3::identity(), &Vector3::new(-0.2, 0.0, 0.0));
        let f = fundamental_from_pose(&cam, &cam, &rel).unwrap();
        for (p1, p2) in [
            ((100.0f64, 50.0f64), (180.0f64, 53.5f64)),
            ((400.0, 300.0), (10.0, 290.0)),
        ] {
            let d = epipolar_distance(&f, &Vector2::new(p1.0, p1.1), &Vector2::new(p2.0, p2.1));
            assert!((d - (p2.1 - p1.1).abs()).abs() < 1e-9, "{d}");
        }
    }

    #[test]
    fn distance_equals_offset_along_line_normal() {
        let cam = camera();
        let rel = relative();
        let f = fundamental_from_pose(&cam, &cam, &rel).unwrap();
        let (p1, p2) = true_matches(&rel, 50);
        for (a, b) in p1.iter().zip(&p2) {
            assert!(epipolar_distance(&f, a, b) < 1e-9);
            let line = f * Vector3::new(a.x, a.y, 1.0);
            let normal = Vector2::new(line.x, line.y).normalize();
            for delta in [0.3, 2.5] {
                let moved = b + normal * delta;
                let d = epipolar_distance(&f, a, &moved);
                assert!((d - delta).abs() < 1e-9, "{d} vs {delta}");
            }
        }
    }

    #[test]
    fn eight_point_agrees_with_pose_fundamental() {
        let cam = camera();
        let rel = relative();
        let f_pose = fundamental_from_pose(&cam, &cam, &rel).unwrap();
        let (p1, p2) = true_matches(&rel, 60);
        let f8 = eight_point(&p1, &p2).unwrap();
        let a = f_pose / f_pose.norm();
        let sign = if (a.component_mul(&f8)).sum() < 0.0 {
            -1.0
        } else {
            1.0
        };
        assert!((a - sign * f8).norm() < 1e-6, "{}", (a - sign * f8).norm());
    }

    #[test]
    fn ransac_fundamental_ignores_movers() {
        let cam = camera();
        let rel = relative();
        let (mut p1, mut p2) = true_matches(&rel, 120);
        let n_static = p1.len();
        // 40 "people" matches moving 6 px diagonally.
        for i in 0..40 {
            let a = Vector2::new(200.0 + i as f64 * 3.0, 150.0 + i as f64 * 2.0);
            p1.push(a);
            p2.push(a + Vector2::new(6.0, 6.0));
        }
        let (f, inl) = ransac_fundamental(&p1, &p2, &EpipolarConfig::default(), 3)
            .unwrap()
            .unwrap();
        assert!(inl[..n_static].iter().all(|x| *x));
        assert!(inl[n_static..].iter().filter(|x| **x).count() < 10);
        let f_pose = fundamental_from_pose(&cam, &cam, &rel).unwrap();
        for (a, b) in p1[..n_static].iter().zip(&p2[..n_static]) {
            assert!(epipolar_distance(&f, a, b) < 1e-6);
            assert!(epipolar_distance(&f_pose, a, b) < 1e-9);
        }
    }

    #[test]
    fn verification_labels_static_and_moving_gaussians() {
        let cam = camera();
        let rel = relative();
        let (p1, p2) = true_matches(&rel, 30);
        let f = fundamental_from_pose(&cam, &cam, &rel).unwrap();
        let mut obs = Vec::new();
        for (k, (a, b)) in p1.iter().zip(&p2).enumerate() {
            // Gaussian 7: static (exact); Gaussian 9: matches pushed 3 px off their lines.
            let line = f * Vector3::new(a.x, a.y, 1.0);
            let normal = Vector2::new(line.x, line.y).normalize();
            let (id, uv2) = if k % 2 == 0 {
                (7, *b)
            } else {
                (9, b + normal * 3.0)
            };
            obs.push(GaussianObservation {
                gaussian_id: id,
                uv1: *a,
                uv2,
                depth1: None,
            });
        }
        let v = verify_gaussians(&cam, &rel, &obs, None, &EpipolarConfig::default()).unwrap();
        assert_eq!(v.method, VerificationMethod::Epipolar);
        assert_eq!(v.verdicts.len(), 2);
        assert_eq!(v.verdicts[0].gaussian_id, 7);
        assert!(v.verdicts[0].is_static && v.verdicts[0].median_distance_px < 1e-9);
        assert!(!v.verdicts[1].is_static);
        assert!((v.verdicts[1].median_distance_px - 3.0).abs() < 1e-9);
    }

    #[test]
    fn short_baseline_uses_depth_transfer() {
        let cam = camera();
        // A pure rotation: F = 0 here, the transfer error must decide.
        let rel = se3::from_rt(
            so3::exp(&Vector3::new(0.0, 0.03, 0.0)).matrix(),
            &Vector3::zeros(),
        );
        let uv1 = Vector2::new(300.0, 200.0);
        let x2 = rel * Point3::from(cam.unproject(uv1.x, uv1.y, 2.0));
        let uv2 = cam.project(&x2.coords).unwrap();
        let obs = vec![
            GaussianObservation {
                gaussian_id: 1,
                uv1,
                uv2,
                depth1: Some(2.0),
            },
            GaussianObservation {
                gaussian_id: 2,
                uv1,
                uv2: uv2 + Vector2::new(0.0, 2.0),
                depth1: Some(2.0),
            },
            GaussianObservation {
                gaussian_id: 3,
                uv1,
                uv2,
                depth1: None,
            },
        ];
        let v = verify_gaussians(&cam, &rel, &obs, None, &EpipolarConfig::default()).unwrap();
        assert_eq!(v.method, VerificationMethod::DepthTransfer);
        assert!(v.verdicts[0].is_static);
        assert!((v.verdicts[1].median_distance_px - 2.0).abs() < 1e-9);
        assert!(!v.verdicts[1].is_static);
        assert_eq!(v.verdicts[2].n_matches, 0);
        assert!(!v.verdicts[2].is_static);
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let p = vec![Vector2::new(1.0, 2.0); 5];
        assert!(eight_point(&p, &p).is_err());
        let q = vec![Vector2::new(f64::NAN, 2.0); 9];
        assert!(eight_point(&q, &q).is_err());
        assert!(ransac_fundamental(&p, &p, &EpipolarConfig::default(), 0)
            .unwrap()
            .is_none());
    }
}
