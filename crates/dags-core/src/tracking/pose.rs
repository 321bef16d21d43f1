//! RGB-D camera pose from 3D-map-point ↔ 2D-keypoint correspondences (SPEC, Tracking; paper
//! §Experiments c: poses refined with Levenberg–Marquardt).
//!
//! * Initialisation / recovery: RANSAC over minimal sets of three correspondences that have a
//!   measured depth; each hypothesis is the rigid 3D-3D fit (`geometry::align::umeyama`,
//!   Horn's problem) of the world points onto the back-projected keypoints, scored by the
//!   number of reprojection inliers. With RGB-D this replaces a 2D-3D PnP solver and is exact
//!   for noise-free data.
//! * Refinement: Levenberg–Marquardt on whitened reprojection (2) + depth (1) residuals,
//!   σ_px = σ₀·1.2^octave for a keypoint on its pyramid level's grid, σ_px = σ_aligned for one
//!   refined by sub-pixel patch alignment, and σ_z = max(k·z², σ_z,min), a Huber kernel on the
//!   whitened norm (δ² = χ²₀.₉₅ with 3 dof, 2 without depth), pose updated by left perturbation
//!   `camera_from_world ← exp(ξ)·camera_from_world` (SPEC, Conventions). ORB-SLAM-style
//!   rounds: after each round correspondences whose χ² exceeds the gate are excluded from the
//!   next one (and re-tested), the last round without the kernel.
//! * MP (SPEC, Tracking): each residual is weighted by (1 − MP); a correspondence whose MP
//!   exceeds τ = max(median MP, 0.5) (the paper's labelling rule, Eq. τ) is rejected, unless the
//!   caller passes τ from the MP engine.
//! * R_t = clip(ē / e_ref, 0, 1), ē the mean reprojection error (level-0 px) at the final pose
//!   of the correspondences that pass the geometric gate (reprojection error below the RANSAC
//!   threshold), computed over all of them **before** MP-based rejection.

use nalgebra::{Matrix6, Vector2, Vector3, Vector6};

use crate::error::{CoreError, CoreResult};
use crate::geometry::align::umeyama;
use crate::geometry::camera::PinholeCamera;
use crate::geometry::se3::{self, Pose};

/// χ²(0.95) with 2 and 3 degrees of freedom.
pub(crate) const CHI2_2DOF: f64 = 5.991;
const CHI2_3DOF: f64 = 7.815;

/// One map point observed by one keypoint of the current frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Correspondence {
    /// Map point in world coordinates (metres).
    pub point_world: Vector3<f64>,
    /// Keypoint (u, v), level-0 pixels.
    pub uv: Vector2<f64>,
    /// Sensor depth at the keypoint (metres); `None` where depth is missing.
    pub depth: Option<f64>,
    /// Pyramid level of the keypoint (sets σ_px of an unaligned keypoint).
    pub octave: u8,
    /// `uv` comes from sub-pixel patch alignment (σ_px = `aligned_sigma_px`) rather than the
    /// keypoint's pyramid grid (σ_px = `sigma_px`·1.2^octave).
    pub aligned: bool,
    /// Motion probability of the correspondence in [0, 1].
    pub motion_prob: f64,
}

/// Solver settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    /// Reprojection σ of a keypoint at level 0, pixels (proposed 1; × 1.2^octave).
    pub sigma_px: f64,
    /// Reprojection σ of a sub-pixel aligned keypoint, level-0 pixels at every octave (the
    /// patch is aligned in the full-resolution image; proposed 0.5).
    pub aligned_sigma_px: f64,
    /// Depth σ coefficient k in σ_z = k·z² (proposed 0.0025 m⁻¹: 1 cm at 2 m, Kinect-like).
    pub depth_sigma_coeff: f64,
    /// Lower bound of σ_z, metres (proposed 0.005).
    pub depth_sigma_min: f64,
    /// Use the depth residual.
    pub use_depth: bool,
    /// Weight residuals by (1 − MP) and reject MP > τ.
    pub use_motion_prob: bool,
    /// Lower bound of the dynamic threshold τ (paper: 0.5).
    pub tau_min: f64,
    /// Outlier-classification rounds (ORB-SLAM: 4).
    pub rounds: usize,
    /// LM iterations per round (ORB-SLAM: 10).
    pub iterations: usize,
    /// RANSAC hypotheses.
    pub ransac_iterations: usize,
    /// Reprojection threshold of RANSAC and of the geometric gate for R_t (level-0 px).
    pub ransac_threshold_px: f64,
    /// e_ref of R_t (SPEC: 4 px).
    pub e_ref_px: f64,
}

impl PoseConfig {
    /// Depth σ (m) of a sensor depth `z`: max(depth_sigma_coeff·z², depth_sigma_min).
    pub fn depth_sigma(&self, z: f64) -> f64 {
        (self.depth_sigma_coeff * z * z).max(self.depth_sigma_min)
    }

    /// Reprojection σ (level-0 px) of a correspondence's keypoint. The octave factor 1.2 is
    /// ORB's default `orb.scale_factor`; the solver does not follow a changed one.
    pub fn pixel_sigma(&self, c: &Correspondence) -> f64 {
        if c.aligned {
            self.aligned_sigma_px
        } else {
            self.sigma_px * 1.2f64.powi(c.octave as i32)
        }
    }
}

impl Default for PoseConfig {
    fn default() -> Self {
        Self {
            sigma_px: 1.0,
            aligned_sigma_px: 0.5,
            depth_sigma_coeff: 0.0025,
            depth_sigma_min: 0.005,
            use_depth: true,
            use_motion_prob: true,
            tau_min: 0.5,
            rounds: 4,
            iterations: 10,
            ransac_iterations: 100,
            ransac_threshold_px: 8.0,
            e_ref_px: 4.0,
        }
    }
}

/// Result of a pose estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEstimate {
    /// Estimated camera_from_world.
    pub camera_from_world: Pose,
    /// Per correspondence: inlier of the final round (and not rejected as dynamic).
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub n_inliers: usize,
    /// Σ (1 − MP) over the inliers: how much of the inlier set acts on the pose. When most
    /// correspondences lie on movers, τ = median MP = 1 rejects none of them and they stay
    /// inliers of weight 0; this counts them as nothing.
    pub support: f64,
    /// Correspondences rejected because MP > τ.
    pub n_rejected_dynamic: usize,
    /// The τ used.
    pub tau: f64,
    /// ē: mean reprojection error (px) of geometrically verified correspondences, before MP
    /// rejection.
    pub mean_verified_error_px: f64,
    /// Number of geometrically verified correspondences behind ē.
    pub n_verified: usize,
    /// R_t = clip(ē / e_ref, 0, 1).
    pub inconsistency: f64,
    /// RMS whitened residual of the inliers at the end.
    pub final_rms: f64,
}

fn check_inputs(corrs: &[Correspondence]) -> CoreResult<()> {
    for (i, c) in corrs.iter().enumerate() {
        let finite = c.point_world.iter().all(|v| v.is_finite())
            && c.uv.iter().all(|v| v.is_finite())
            && c.depth.is_none_or(|d| d.is_finite())
            && c.motion_prob.is_finite();
        if !finite {
            return Err(CoreError::NonFinite {
                what: "correspondence".into(),
                index: i,
            });
        }
    }
    Ok(())
}

/// τ = max(median MP, τ_min).
pub fn dynamic_threshold(corrs: &[Correspondence], tau_min: f64) -> f64 {
    if corrs.is_empty() {
        return tau_min;
    }
    let mut mp: Vec<f64> = corrs.iter().map(|c| c.motion_prob).collect();
    mp.sort_by(f64::total_cmp);
    let n = mp.len();
    let median = if n % 2 == 1 {
        mp[n / 2]
    } else {
        0.5 * (mp[n / 2 - 1] + mp[n / 2])
    };
    median.max(tau_min)
}

struct Residual {
    r: Vector3<f64>,
    j: nalgebra::Matrix3x6<f64>,
    info: Vector3<f64>,
    dof3: bool,
}

fn residual(
    camera: &PinholeCamera,
    pose: &Pose,
    c: &Correspondence,
    config: &PoseConfig,
) -> Option<Residual> {
    let p = pose * nalgebra::Point3::from(c.point_world);
    let p = p.coords;
    if p.z <= 1e-6 {
        return None;
    }
    let uv = camera.project(&p)?;
    let jp = camera.project_pose_jacobian(&p);
    let sigma = config.pixel_sigma(c);
    let info_px = 1.0 / (sigma * sigma);
    let mut r = Vector3::new(uv.x - c.uv.x, uv.y - c.uv.y, 0.0);
    let mut j = nalgebra::Matrix3x6::zeros();
    j.fixed_view_mut::<2, 6>(0, 0).copy_from(&jp);
    let mut info = Vector3::new(info_px, info_px, 0.0);
    let mut dof3 = false;
    if let (true, Some(d)) = (config.use_depth, c.depth) {
        if d > 0.0 {
            let sz = config.depth_sigma(d);
            r.z = p.z - d;
            let jt = se3::transformed_point_jacobian(&p);
            j.fixed_view_mut::<1, 6>(2, 0)
                .copy_from(&jt.fixed_view::<1, 6>(2, 0));
            info.z = 1.0 / (sz * sz);
            dof3 = true;
        }
    }
    Some(Residual { r, j, info, dof3 })
}

fn chi2(res: &Residual) -> f64 {
    res.r.component_mul(&res.r).dot(&res.info)
}

fn gate(res: &Residual) -> f64 {
    if res.dof3 {
        CHI2_3DOF
    } else {
        CHI2_2DOF
    }
}

/// The pose with its rotation quaternion rescaled to unit norm. nalgebra composes unit
/// quaternions without renormalising and inverts them by conjugation, so in the tracker's
/// recursion (velocity = T_t·T_{t−1}⁻¹, prediction = velocity·T_t) a norm error ε grows like 3ⁿε:
/// after ~35 frames the "rotation" visibly scales points. Every composed pose goes through this.
pub fn renormalised(pose: &Pose) -> Pose {
    let q = nalgebra::UnitQuaternion::new_normalize(pose.rotation.into_inner());
    Pose::from_parts(pose.translation, q)
}

/// Reprojection error (level-0 px) of `c` under `pose`; infinite behind the camera.
pub fn reprojection_error(camera: &PinholeCamera, pose: &Pose, c: &Correspondence) -> f64 {
    let p = (pose * nalgebra::Point3::from(c.point_world)).coords;
    match camera.project(&p) {
        Some(uv) => (uv - c.uv).norm(),
        None => f64::INFINITY,
    }
}

/// Weighted robust cost and normal equations at `pose` over `active` correspondences.
fn normal_equations(
    camera: &PinholeCamera,
    pose: &Pose,
    corrs: &[Correspondence],
    weights: &[f64],
    active: &[bool],
    robust: bool,
    config: &PoseConfig,
) -> (f64, Matrix6<f64>, Vector6<f64>) {
    let mut h = Matrix6::zeros();
    let mut g = Vector6::zeros();
    let mut cost = 0.0;
    for ((c, &w), &a) in corrs.iter().zip(weights).zip(active) {
        if !a || w <= 0.0 {
            continue;
        }
        let Some(res) = residual(camera, pose, c, config) else {
            continue;
        };
        let e2 = chi2(&res);
        let delta2 = gate(&res);
        let (rho, kernel_w) = if robust && e2 > delta2 {
            let e = e2.sqrt();
            let d = delta2.sqrt();
            (2.0 * d * e - delta2, d / e)
        } else {
            (e2, 1.0)
        };
        cost += w * rho;
        let s = w * kernel_w;
        let jt_info = res.j.transpose() * nalgebra::Matrix3::from_diagonal(&res.info);
        h += s * jt_info * res.j;
        g += s * jt_info * res.r;
    }
    (cost, h, g)
}

fn robust_cost(
    camera: &PinholeCamera,
    pose: &Pose,
    corrs: &[Correspondence],
    weights: &[f64],
    active: &[bool],
    robust: bool,
    config: &PoseConfig,
) -> f64 {
    let mut cost = 0.0;
    for ((c, &w), &a) in corrs.iter().zip(weights).zip(active) {
        if !a || w <= 0.0 {
            continue;
        }
        match residual(camera, pose, c, config) {
            Some(res) => {
                let e2 = chi2(&res);
                let delta2 = gate(&res);
                cost += w * if robust && e2 > delta2 {
                    2.0 * delta2.sqrt() * e2.sqrt() - delta2
                } else {
                    e2
                };
            }
            // A point moved behind the camera costs as much as a far outlier.
            None => cost += w * 1e6,
        }
    }
    cost
}

/// Levenberg–Marquardt with Marquardt's diagonal damping.
#[allow(clippy::too_many_arguments)]
fn levenberg_marquardt(
    camera: &PinholeCamera,
    mut pose: Pose,
    corrs: &[Correspondence],
    weights: &[f64],
    active: &[bool],
    robust: bool,
    iterations: usize,
    config: &PoseConfig,
) -> Pose {
    let mut lambda = 1e-4;
    for _ in 0..iterations {
        let (cost, h, g) = normal_equations(camera, &pose, corrs, weights, active, robust, config);
        if cost <= 0.0 || h.trace() <= 0.0 {
            break;
        }
        let mut improved = false;
        for _ in 0..8 {
            let mut damped = h;
            for k in 0..6 {
                damped[(k, k)] += lambda * h[(k, k)].max(1e-9);
            }
            let Some(step) = damped.cholesky().map(|ch| ch.solve(&(-g))) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = renormalised(&se3::left_perturb(&pose, &step));
            let new_cost = robust_cost(camera, &candidate, corrs, weights, active, robust, config);
            if new_cost < cost {
                pose = candidate;
                lambda = (lambda * 0.1).max(1e-9);
                improved = true;
                if step.norm() < 1e-10 {
                    return pose;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    pose
}

/// Per-correspondence weight (1 − MP) and the dynamic rejection mask.
fn mp_weights(corrs: &[Correspondence], tau: f64, config: &PoseConfig) -> (Vec<f64>, Vec<bool>) {
    corrs
        .iter()
        .map(|c| {
            if !config.use_motion_prob {
                (1.0, false)
            } else {
                let m = c.motion_prob.clamp(0.0, 1.0);
                ((1.0 - m).max(0.0), m > tau)
            }
        })
        .unzip()
}

/// Refines `initial` (camera_from_world) on `corrs`; `tau` overrides τ = max(median MP, 0.5).
pub fn refine_pose(
    camera: &PinholeCamera,
    initial: &Pose,
    corrs: &[Correspondence],
    tau: Option<f64>,
    config: &PoseConfig,
) -> CoreResult<PoseEstimate> {
    check_inputs(corrs)?;
    let tau = tau.unwrap_or_else(|| dynamic_threshold(corrs, config.tau_min));
    let (weights, dynamic) = mp_weights(corrs, tau, config);
    let usable = dynamic
        .iter()
        .zip(&weights)
        .filter(|(d, w)| !**d && **w > 0.0);
    if usable.count() < 3 {
        return Err(CoreError::TooFewSamples {
            what: "pose refinement (static correspondences)".into(),
            needed: 3,
            got: corrs.len() - dynamic.iter().filter(|d| **d).count(),
        });
    }
    let mut active: Vec<bool> = dynamic.iter().map(|d| !d).collect();
    let mut pose = *initial;
    let rounds = config.rounds.max(1);
    for round in 0..rounds {
        let robust = round + 1 < rounds;
        pose = levenberg_marquardt(
            camera,
            pose,
            corrs,
            &weights,
            &active,
            robust,
            config.iterations,
            config,
        );
        let mut next = active.clone();
        for (i, c) in corrs.iter().enumerate() {
            if dynamic[i] {
                continue;
            }
            next[i] = residual(camera, &pose, c, config).is_some_and(|r| chi2(&r) <= gate(&r));
        }
        // Keep the previous set when classification would leave too few constraints.
        if next.iter().filter(|a| **a).count() >= 3 {
            active = next;
        }
    }
    Ok(summarise(
        camera, pose, corrs, &weights, active, &dynamic, tau, config,
    ))
}

#[allow(clippy::too_many_arguments)]
fn summarise(
    camera: &PinholeCamera,
    pose: Pose,
    corrs: &[Correspondence],
    weights: &[f64],
    active: Vec<bool>,
    dynamic: &[bool],
    tau: f64,
    config: &PoseConfig,
) -> PoseEstimate {
    let mut sum = 0.0;
    let mut n_verified = 0;
    for c in corrs {
        let e = reprojection_error(camera, &pose, c);
        if e < config.ransac_threshold_px {
            sum += e;
            n_verified += 1;
        }
    }
    let mean = if n_verified > 0 {
        sum / n_verified as f64
    } else {
        f64::INFINITY
    };
    let inconsistency = if mean.is_finite() {
        (mean / config.e_ref_px).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let mut rss = 0.0;
    let mut nw = 0.0;
    for ((c, &a), &w) in corrs.iter().zip(&active).zip(weights) {
        if a {
            if let Some(r) = residual(camera, &pose, c, config) {
                rss += w * chi2(&r);
                nw += w;
            }
        }
    }
    PoseEstimate {
        camera_from_world: pose,
        n_inliers: active.iter().filter(|a| **a).count(),
        support: active
            .iter()
            .zip(weights)
            .filter(|(a, _)| **a)
            .map(|(_, w)| w)
            .sum(),
        inliers: active,
        n_rejected_dynamic: dynamic.iter().filter(|d| **d).count(),
        tau,
        mean_verified_error_px: mean,
        n_verified,
        inconsistency,
        final_rms: if nw > 0.0 { (rss / nw).sqrt() } else { 0.0 },
    }
}

/// Small deterministic generator (SplitMix64) for RANSAC sampling.
pub(crate) struct SplitMix(u64);

impl SplitMix {
    pub(crate) fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub(crate) fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// Uniform in [0, 1).
    pub(crate) fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The support Σ (1 − MP) of `est`'s inliers that `est`'s camera sees from within
/// `max_angle_deg` of the direction from which the `reference` camera (camera_from_world) saw
/// them. A binary descriptor does not match a surface seen from the far side, so inliers beyond
/// it (ORB-SLAM's viewing-angle test: 60°) come from repeated texture, not from the place the
/// reference saw.
pub fn view_consistent_support(
    est: &PoseEstimate,
    corrs: &[Correspondence],
    reference: &Pose,
    max_angle_deg: f64,
    config: &PoseConfig,
) -> f64 {
    let (weights, _) = mp_weights(corrs, est.tau, config);
    let centre = |pose: &Pose| pose.inverse().translation.vector;
    let (now, then) = (centre(&est.camera_from_world), centre(reference));
    let min_cos = max_angle_deg.to_radians().cos();
    corrs
        .iter()
        .zip(&est.inliers)
        .zip(&weights)
        .filter(|((c, inlier), _)| {
            let (a, b) = (c.point_world - now, c.point_world - then);
            **inlier && a.dot(&b) >= min_cos * a.norm() * b.norm()
        })
        .map(|(_, w)| w)
        .sum()
}

/// The index i with cumulative[i−1] ≤ u·total < cumulative[i] (total = the last running sum):
/// a draw ∝ weight for u uniform in [0, 1). `cumulative` is non-empty and non-decreasing.
fn weighted_index(cumulative: &[f64], u: f64) -> usize {
    let total = cumulative.last().copied().unwrap_or(0.0);
    cumulative
        .partition_point(|&c| c <= u * total)
        .min(cumulative.len().saturating_sub(1))
}

/// RANSAC over 3-point rigid 3D-3D fits; returns the camera_from_world hypothesis with the
/// largest support, Σ (1 − MP) over its reprojection inliers, and that support; `None` when no
/// hypothesis could be formed. Minimal sets are drawn with probability ∝ (1 − MP), so a frame
/// whose matches are mostly on movers (τ = median MP = 1 rejects none) still hypothesises from
/// the background, and a hypothesis that fits a moving person scores nothing. MP-rejected
/// correspondences (MP > τ) and those without depth take no part.
pub fn ransac_pose(
    camera: &PinholeCamera,
    corrs: &[Correspondence],
    tau: Option<f64>,
    config: &PoseConfig,
    seed: u64,
) -> CoreResult<Option<(Pose, f64)>> {
    check_inputs(corrs)?;
    let tau = tau.unwrap_or_else(|| dynamic_threshold(corrs, config.tau_min));
    let (weights, dynamic) = mp_weights(corrs, tau, config);
    let candidates: Vec<usize> = (0..corrs.len())
        .filter(|&i| !dynamic[i] && weights[i] > 0.0 && corrs[i].depth.is_some_and(|d| d > 0.0))
        .collect();
    if candidates.len() < 3 {
        return Ok(None);
    }
    // Cumulative (1 − MP) for sampling ∝ weight.
    let cumulative: Vec<f64> = candidates
        .iter()
        .scan(0.0, |sum, &i| {
            *sum += weights[i];
            Some(*sum)
        })
        .collect();
    let draw = |rng: &mut SplitMix| weighted_index(&cumulative, rng.unit());
    let in_camera: Vec<Vector3<f64>> = candidates
        .iter()
        .map(|&i| {
            let c = &corrs[i];
            camera.unproject(c.uv.x, c.uv.y, c.depth.unwrap_or(0.0))
        })
        .collect();
    let mut rng = SplitMix::new(seed);
    let mut best: Option<(Pose, f64)> = None;
    let thr = config.ransac_threshold_px;
    for _ in 0..config.ransac_iterations {
        let a = draw(&mut rng);
        let b = draw(&mut rng);
        let c = draw(&mut rng);
        if a == b || b == c || a == c {
            continue;
        }
        let src = [a, b, c].map(|k| corrs[candidates[k]].point_world);
        let dst = [a, b, c].map(|k| in_camera[k]);
        // Reject near-collinear samples (umeyama would return an arbitrary rotation about the line).
        let area = (src[1] - src[0]).cross(&(src[2] - src[0])).norm();
        if area < 1e-4 {
            continue;
        }
        let Ok(fit) = umeyama(&src, &dst, false) else {
            continue;
        };
        let pose = renormalised(&se3::from_rt(fit.rotation.matrix(), &fit.translation));
        let support: f64 = candidates
            .iter()
            .filter(|&&i| reprojection_error(camera, &pose, &corrs[i]) < thr)
            .map(|&i| weights[i])
            .sum();
        if best.as_ref().is_none_or(|(_, s)| support > *s) {
            best = Some((pose, support));
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::so3;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    fn camera() -> PinholeCamera {
        PinholeCamera::new(525.0, 525.0, 319.5, 239.5, 640, 480).unwrap()
    }

    fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
        let d = a.inverse() * b;
        (d.rotation.angle().to_degrees(), d.translation.vector.norm())
    }

    /// The people of [`scene`] move 12 cm sideways and 5 cm forward, turning 4° about the
    /// vertical axis, between the map and the frame.
    fn people_motion() -> Pose {
        se3::from_rt(
            so3::exp(&Vector3::new(0.0, 4f64.to_radians(), 0.0)).matrix(),
            &Vector3::new(0.12, 0.0, 0.05),
        )
    }

    /// Scene: static points and "people" points that moved coherently between map and frame.
    struct Scene {
        truth: Pose,
        corrs: Vec<Correspondence>,
    }

    fn scene(seed: u64, n: usize, dynamic_share: f64) -> Scene {
        let mut rng = StdRng::seed_from_u64(seed);
        let cam = camera();
        let truth = se3::from_rt(
            so3::exp(&Vector3::new(0.05, -0.1, 0.03)).matrix(),
            &Vector3::new(0.3, -0.1, 0.2),
        );
        let people_motion = people_motion();
        let px_noise = Normal::new(0.0, 0.5).unwrap();
        let n_dyn = (n as f64 * dynamic_share).round() as usize;
        let mut corrs = Vec::new();
        for i in 0..n {
            let is_dyn = i < n_dyn;
            let u = rng.random_range(20.0..620.0);
            let v = rng.random_range(20.0..460.0);
            let z = rng.random_range(1.5..4.0);
            let p_cam_obs = cam.unproject(u, v, z);
            // Where the point is now, in world coordinates.
            let p_world_now = truth.inverse() * nalgebra::Point3::from(p_cam_obs);
            // Where the map believes it is: the people moved since the map saw them.
            let p_world_map = if is_dyn {
                people_motion.inverse() * p_world_now
            } else {
                p_world_now
            };
            let uv = Vector2::new(u + px_noise.sample(&mut rng), v + px_noise.sample(&mut rng));
            let depth = z + Normal::new(0.0, 0.002 * z * z).unwrap().sample(&mut rng);
            // Noisy MP: dynamic U(0.5, 1), static U(0, 0.4), 10 % of each swapped.
            let swapped = rng.random_bool(0.1);
            let looks_dynamic = is_dyn != swapped;
            let motion_prob = if looks_dynamic {
                rng.random_range(0.5..1.0)
            } else {
                rng.random_range(0.0..0.4)
            };
            corrs.push(Correspondence {
                point_world: p_world_map.coords,
                uv,
                depth: Some(depth),
                octave: 0,
                aligned: false,
                motion_prob,
            });
        }
        Scene { truth, corrs }
    }

    fn perturbed(truth: &Pose) -> Pose {
        // A constant-velocity prediction off by 2 cm and 1°.
        let xi = Vector6::new(0.012, -0.01, 0.012, 0.01, -0.01, 0.01);
        se3::left_perturb(truth, &xi)
    }

    #[test]
    fn noise_free_correspondences_recover_pose_exactly() {
        let mut s = scene(1, 100, 0.0);
        let cam = camera();
        for c in &mut s.corrs {
            let p = (s.truth * nalgebra::Point3::from(c.point_world)).coords;
            c.uv = cam.project(&p).unwrap();
            c.depth = Some(p.z);
        }
        let est = refine_pose(
            &cam,
            &perturbed(&s.truth),
            &s.corrs,
            None,
            &PoseConfig::default(),
        )
        .unwrap();
        let (rot, trans) = pose_error(&est.camera_from_world, &s.truth);
        assert!(rot < 1e-6 && trans < 1e-8, "rot {rot} deg, trans {trans} m");
        // Every correspondence not rejected as dynamic by its (swapped) MP is an inlier.
        assert_eq!(est.n_inliers + est.n_rejected_dynamic, 100);
        assert!(est.n_rejected_dynamic > 0);
        assert!(est.inconsistency < 1e-6);
    }

    #[test]
    fn motion_probability_rescues_pose_from_coherent_movers() {
        let cam = camera();
        for seed in 0..6 {
            let s = scene(100 + seed, 400, 0.5);
            let init = perturbed(&s.truth);
            let with = refine_pose(&cam, &init, &s.corrs, None, &PoseConfig::default()).unwrap();
            let no_mp = PoseConfig {
                use_motion_prob: false,
                ..PoseConfig::default()
            };
            let without = refine_pose(&cam, &init, &s.corrs, None, &no_mp).unwrap();
            let (rw, tw) = pose_error(&with.camera_from_world, &s.truth);
            let (ro, to) = pose_error(&without.camera_from_world, &s.truth);
            eprintln!("seed {seed}: with MP {rw:.4} deg {tw:.5} m; without {ro:.3} deg {to:.4} m");
            assert!(
                rw < 0.1 && tw < 0.005,
                "seed {seed}: with MP {rw} deg / {tw} m"
            );
            assert!(
                ro >= 2.0 * rw && to >= 2.0 * tw,
                "seed {seed}: without MP {ro} deg / {to} m vs with {rw} / {tw}"
            );
            assert!(with.n_rejected_dynamic > 150);
            assert_eq!(without.n_rejected_dynamic, 0);
        }
    }

    /// Half the keypoints are sub-pixel aligned (0.25 px noise), half sit on the grid of
    /// octave 3 (1.2³ = 1.73 px noise). Weighting each by its own σ (the `aligned` flag) is the
    /// minimum-variance estimate; flagging all as grid keypoints must do worse on average.
    #[test]
    fn aligned_keypoints_weigh_by_their_own_sigma() {
        let cam = camera();
        let config = PoseConfig {
            use_motion_prob: false,
            ..PoseConfig::default()
        };
        let mut probe = Correspondence {
            point_world: Vector3::zeros(),
            uv: Vector2::zeros(),
            depth: None,
            octave: 3,
            aligned: false,
            motion_prob: 0.0,
        };
        assert_eq!(config.pixel_sigma(&probe), 1.2f64.powi(3));
        probe.aligned = true;
        assert_eq!(config.pixel_sigma(&probe), config.aligned_sigma_px);
        let (mut sq_flagged, mut sq_unflagged) = (0.0, 0.0);
        for seed in 0..20 {
            let mut rng = StdRng::seed_from_u64(300 + seed);
            let mut s = scene(300 + seed, 200, 0.0);
            for (i, c) in s.corrs.iter_mut().enumerate() {
                let p = (s.truth * nalgebra::Point3::from(c.point_world)).coords;
                let aligned = i % 2 == 0;
                let sigma = if aligned { 0.25 } else { 1.2f64.powi(3) };
                let noise = Normal::new(0.0, sigma).unwrap();
                c.uv = cam.project(&p).unwrap()
                    + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng));
                c.depth = None;
                c.octave = if aligned { 0 } else { 3 };
                c.aligned = aligned;
            }
            let init = perturbed(&s.truth);
            let flagged = refine_pose(&cam, &init, &s.corrs, None, &config).unwrap();
            for c in &mut s.corrs {
                c.aligned = false;
                c.octave = 3;
            }
            let unflagged = refine_pose(&cam, &init, &s.corrs, None, &config).unwrap();
            sq_flagged += pose_error(&flagged.camera_from_world, &s.truth).1.powi(2);
            sq_unflagged += pose_error(&unflagged.camera_from_world, &s.truth).1.powi(2);
        }
        let (rms_flagged, rms_unflagged) =
            ((sq_flagged / 20.0).sqrt(), (sq_unflagged / 20.0).sqrt());
        assert!(
            rms_flagged < 0.8 * rms_unflagged,
            "RMS translation error {rms_flagged} m with the flag, {rms_unflagged} m without"
        );
    }

    #[test]
    fn ransac_then_refine_recovers_pose_from_identity() {
        let cam = camera();
        for seed in 0..3 {
            let s = scene(200 + seed, 300, 0.5);
            let cfg = PoseConfig::default();
            let (init, support) = ransac_pose(&cam, &s.corrs, None, &cfg, seed)
                .unwrap()
                .unwrap();
            assert!(support > 100.0, "seed {seed}: RANSAC support {support}");
            let est = refine_pose(&cam, &init, &s.corrs, None, &cfg).unwrap();
            let (r, t) = pose_error(&est.camera_from_world, &s.truth);
            assert!(r < 0.1 && t < 0.005, "seed {seed}: {r} deg / {t} m");
        }
    }

    /// Two points 2 m in front of the camera at the origin; the reference camera sees them from
    /// a centre moved sideways by 2·tan θ, i.e. from θ away for the point on the axis.
    #[test]
    fn view_consistent_support_counts_inliers_within_the_viewing_angle() {
        let cfg = PoseConfig::default();
        let corr = |x: f64, mp: f64| Correspondence {
            point_world: Vector3::new(x, 0.0, 2.0),
            uv: Vector2::zeros(),
            depth: None,
            octave: 0,
            aligned: false,
            motion_prob: mp,
        };
        let corrs = [corr(0.0, 0.2), corr(0.0, 0.0), corr(0.5, 0.0)];
        let est = PoseEstimate {
            camera_from_world: Pose::identity(),
            inliers: vec![true, true, false],
            n_inliers: 2,
            support: 1.8,
            n_rejected_dynamic: 0,
            tau: 0.5,
            mean_verified_error_px: 0.0,
            n_verified: 2,
            inconsistency: 0.0,
            final_rms: 0.0,
        };
        // A reference centred at (2·tan θ, 0, 0), turned (orientation does not matter).
        let reference = |theta_deg: f64| {
            let c = Vector3::new(2.0 * theta_deg.to_radians().tan(), 0.0, 0.0);
            let r = so3::exp(&Vector3::new(0.0, 0.3, 0.0));
            // centre c: camera_from_world = [R | −R c].
            se3::from_rt(r.matrix(), &(-(r * c)))
        };
        let support =
            |theta: f64| view_consistent_support(&est, &corrs, &reference(theta), 60.0, &cfg);
        assert!((support(0.0) - 1.8).abs() < 1e-12);
        assert!((support(59.0) - 1.8).abs() < 1e-12);
        assert_eq!(support(61.0), 0.0);
        // The outlier at x = 0.5 never counts, whatever the reference.
        assert!(
            (view_consistent_support(&est, &corrs, &Pose::identity(), 180.0, &cfg) - 1.8).abs()
                < 1e-12
        );
    }

    #[test]
    fn weighted_index_draws_in_proportion_to_weight() {
        // Weights 1, 3, 0.5 as running sums.
        let cumulative = [1.0, 4.0, 4.5];
        let mut counts = [0usize; 3];
        let n = 9000;
        for k in 0..n {
            counts[weighted_index(&cumulative, (k as f64 + 0.5) / n as f64)] += 1;
        }
        assert_eq!(counts, [2000, 6000, 1000]);
        assert_eq!(weighted_index(&cumulative, 0.0), 0);
        assert_eq!(weighted_index(&cumulative, 1.0 - 1e-12), 2);
        assert_eq!(weighted_index(&[2.0], 0.7), 0);
    }

    /// Movers with MP 0.9 carry 70 % of the correspondences: τ = median MP = 0.9 rejects none,
    /// they stay RANSAC candidates of weight 0.1, and a plain inlier count prefers their motion.
    /// Scored by support, RANSAC returns the camera.
    #[test]
    fn ransac_prefers_the_background_over_a_majority_of_uncertain_movers() {
        for seed in 0..4 {
            let (_, _, support) = ransac_among_movers(500 + seed, 0.9);
            assert!(
                support > 0.8 * 0.95 * 90.0,
                "seed {seed}: support {support}"
            );
        }
    }

    /// `scene(seed, 300, 0.7)` with the 210 movers at MP `mover_mp` and the background at
    /// 0.05 (τ = median MP = `mover_mp`); RANSAC's hypothesis, checked to be the camera's
    /// rather than the movers' (a minimal-set hypothesis is rough), and its support.
    fn ransac_among_movers(seed: u64, mover_mp: f64) -> (Scene, Pose, f64) {
        let cam = camera();
        let mut s = scene(seed, 300, 0.7);
        for (i, c) in s.corrs.iter_mut().enumerate() {
            c.motion_prob = if i < 210 { mover_mp } else { 0.05 };
        }
        let cfg = PoseConfig::default();
        assert_eq!(dynamic_threshold(&s.corrs, cfg.tau_min), mover_mp);
        let (init, support) = ransac_pose(&cam, &s.corrs, None, &cfg, seed)
            .unwrap()
            .unwrap();
        let (r, t) = pose_error(&init, &s.truth);
        let (r_m, t_m) = pose_error(&init, &mover_pose(&s.truth));
        assert!(
            r < 1.5 && t < 0.05 && t < t_m,
            "seed {seed}: RANSAC {r} deg / {t} m"
        );
        assert!(r_m > 2.0, "seed {seed}: {r_m} deg from the movers' motion");
        (s, init, support)
    }

    /// The camera_from_world that maps the movers' map points onto their observations.
    fn mover_pose(truth: &Pose) -> Pose {
        truth * people_motion()
    }

    /// 70 % of the correspondences lie on a coherently moving person with MP 1, so
    /// τ = median MP = 1 rejects none of them. RANSAC must still find the camera (weight-0
    /// correspondences take no part in it), and the movers' weight-0 inliers must add nothing
    /// to the support that accepts a relocalisation.
    #[test]
    fn movers_in_the_majority_neither_steer_nor_support_ransac() {
        let cam = camera();
        let cfg = PoseConfig::default();
        for seed in 0..4 {
            let n_dyn = 210;
            let (s, init, support) = ransac_among_movers(400 + seed, 1.0);
            let n_static = 300 - n_dyn;
            assert!(support <= 0.95 * n_static as f64 + 1e-9 && support > 0.8 * n_static as f64);
            let est = refine_pose(&cam, &init, &s.corrs, None, &cfg).unwrap();
            let (r, t) = pose_error(&est.camera_from_world, &s.truth);
            assert!(r < 0.1 && t < 0.005, "seed {seed}: refined {r} deg / {t} m");
            assert!(est.support <= 0.95 * n_static as f64 + 1e-9);
            assert!(est.n_inliers as f64 > est.support);
            // The movers' rigid motion is a "pose" that a plain inlier count prefers (it fits
            // their 210 correspondences); weighted by 1 − MP it scores next to nothing.
            let score = |pose: &Pose| -> (usize, f64) {
                let inl: Vec<&Correspondence> = s
                    .corrs
                    .iter()
                    .filter(|c| reprojection_error(&cam, pose, c) < cfg.ransac_threshold_px)
                    .collect();
                (inl.len(), inl.iter().map(|c| 1.0 - c.motion_prob).sum())
            };
            let (count_mover, support_mover) = score(&mover_pose(&s.truth));
            let (count_truth, support_truth) = score(&s.truth);
            assert!(count_mover > count_truth, "{count_mover} vs {count_truth}");
            assert!(
                support_mover < 0.25 * support_truth,
                "{support_mover} vs {support_truth}"
            );
        }
    }

    #[test]
    fn inconsistency_counts_verified_errors_before_mp_rejection() {
        let cam = camera();
        // Static points exact; dynamic points off by exactly 3 px in u, all labelled dynamic.
        let truth = Pose::identity();
        let mut corrs = Vec::new();
        for i in 0..40 {
            let z = 2.0 + 0.02 * i as f64;
            let uv = Vector2::new(50.0 + 13.0 * i as f64, 60.0 + 9.0 * i as f64);
            let dynamic = i % 2 == 1;
            let p = cam.unproject(uv.x, uv.y, z);
            corrs.push(Correspondence {
                point_world: p,
                uv: if dynamic {
                    uv + Vector2::new(3.0, 0.0)
                } else {
                    uv
                },
                depth: Some(z),
                octave: 0,
                aligned: false,
                motion_prob: if dynamic { 0.9 } else { 0.1 },
            });
        }
        let est = refine_pose(&cam, &truth, &corrs, Some(0.5), &PoseConfig::default()).unwrap();
        assert_eq!(est.n_rejected_dynamic, 20);
        // ē = (20·0 + 20·3) / 40 = 1.5 px → R_t = 1.5 / 4.
        assert!(
            (est.mean_verified_error_px - 1.5).abs() < 1e-6,
            "{}",
            est.mean_verified_error_px
        );
        assert!((est.inconsistency - 0.375).abs() < 1e-6);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let cam = camera();
        let mut corrs = scene(5, 20, 0.0).corrs;
        corrs[3].uv.x = f64::NAN;
        let err = refine_pose(
            &cam,
            &Pose::identity(),
            &corrs,
            None,
            &PoseConfig::default(),
        );
        assert!(matches!(err, Err(CoreError::NonFinite { index: 3, .. })));
        let few = &scene(5, 2, 0.0).corrs;
        assert!(refine_pose(&cam, &Pose::identity(), few, None, &PoseConfig::default()).is_err());
        assert!(ransac_pose(&cam, few, None, &PoseConfig::default(), 0)
            .unwrap()
            .is_none());
    }
}
