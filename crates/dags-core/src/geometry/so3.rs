//! SO(3) exponential and logarithm maps and the left Jacobian of SO(3).
//!
//! exp(φ) = I + sin θ/θ [φ]× + (1 − cos θ)/θ² [φ]×², θ = ‖φ‖ (Rodrigues), with Taylor series near
//! θ = 0; log is its inverse on (−π, π], robust near θ = π. The left Jacobian
//! J_l(φ) = I + (1 − cos θ)/θ² [φ]× + (θ − sin θ)/θ³ [φ]×² links a twist to the translation
//! part of the SE(3) exponential.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// Below this angle (radians) closed forms are replaced by their Taylor series.
const SMALL_ANGLE: f64 = 1e-5;

/// The skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
pub fn hat(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The vector of a skew-symmetric matrix (inverse of [`hat`]); symmetric parts are ignored.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// ‖v‖ without intermediate overflow or underflow (scaled by the largest component). For a
/// finite v whose norm exceeds f64::MAX (components near f64::MAX) it returns f64::MAX, so that
/// angles stay finite.
pub fn stable_norm(v: &Vector3<f64>) -> f64 {
    let m = v.amax();
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    (m * (v / m).norm()).min(f64::MAX)
}

/// φ / ‖φ‖ for a non-zero finite φ, computed without overflow.
fn unit_axis(phi: &Vector3<f64>) -> Vector3<f64> {
    (phi / phi.amax()).normalize()
}

/// exp: so(3) → SO(3), defined for every finite φ (the unit axis form keeps ‖φ‖ up to
/// f64::MAX finite). A non-finite φ gives a non-finite matrix: callers validate user input
/// ([`super::validate::check_finite`]).
pub fn exp(phi: &Vector3<f64>) -> Rotation3<f64> {
    let theta = stable_norm(phi);
    if theta < SMALL_ANGLE {
        let theta2 = theta * theta;
        let k = hat(phi);
        let (a, b) = (1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0);
        return Rotation3::from_matrix_unchecked(Matrix3::identity() + k * a + k * k * b);
    }
    // R = I + sin θ [a]× + (1 − cos θ) [a]×², a = φ / θ.
    let k = hat(&unit_axis(phi));
    Rotation3::from_matrix_unchecked(
        Matrix3::identity() + k * theta.sin() + k * k * (1.0 - theta.cos()),
    )
}

/// log: SO(3) → so(3), returning φ with ‖φ‖ ∈ [0, π], accurate on the whole group.
///
/// θ = atan2(‖w‖, (tr R − 1)/2) with w = vee(R) = sin θ · a (well conditioned for every θ,
/// unlike acos near 0 and π). For θ ≥ π/2 the axis comes from the symmetric part,
/// a aᵀ = (sym(R) − cos θ I) / (1 − cos θ), its sign from w (either sign at θ = π exactly).
/// The input is assumed to be a rotation ([`super::validate::rotation_from_matrix`] checks user
/// matrices).
pub fn log(rotation: &Rotation3<f64>) -> Vector3<f64> {
    let r = rotation.matrix();
    let w = vee(r);
    let sin_theta = w.norm();
    let cos_theta = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let theta = sin_theta.atan2(cos_theta);
    if theta < SMALL_ANGLE {
        // R ≈ I + [φ]×: w = sin θ a, so φ = w θ / sin θ ≈ w (1 + θ²/6).
        return w * (1.0 + theta * theta / 6.0);
    }
    if cos_theta >= 0.0 {
        return w * (theta / sin_theta);
    }
    let sym = (r + r.transpose()) * 0.5;
    let aat = (sym - Matrix3::identity() * cos_theta) / (1.0 - cos_theta);
    let i = (0..3)
        .max_by(|&x, &y| aat[(x, x)].total_cmp(&aat[(y, y)]))
        .unwrap_or(0);
    // aat[(i, i)] ≥ 1/3 for a unit axis, so the division is safe.
    let mut axis = aat.column(i) / aat[(i, i)].max(f64::MIN_POSITIVE).sqrt();
    axis = axis.normalize();
    if w.dot(&axis) < 0.0 {
        axis = -axis;
    }
    axis * theta
}

/// Left Jacobian J_l(φ) of SO(3).
pub fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = stable_norm(phi);
    if theta < SMALL_ANGLE {
        let theta2 = theta * theta;
        let k = hat(phi);
        let (a, b) = (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0);
        return Matrix3::identity() + k * a + k * k * b;
    }
    // Unit axis form: I + (1 − cos θ)/θ [a]× + (θ − sin θ)/θ [a]×².
    let k = hat(&unit_axis(phi));
    Matrix3::identity() + k * ((1.0 - theta.cos()) / theta) + k * k * (1.0 - theta.sin() / theta)
}

/// Inverse of the left Jacobian of SO(3) (defined for ‖φ‖ < 2π; log returns ‖φ‖ ≤ π).
pub fn left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = stable_norm(phi);
    if theta < SMALL_ANGLE {
        let theta2 = theta * theta;
        let k = hat(phi);
        return Matrix3::identity() - k * 0.5 + k * k * (1.0 / 12.0 + theta2 / 720.0);
    }
    let half = 0.5 * theta;
    let k = hat(&unit_axis(phi));
    Matrix3::identity() - k * half + k * k * (1.0 - half * half.cos() / half.sin())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn samples() -> Vec<Vector3<f64>> {
        vec![
            Vector3::zeros(),
            Vector3::new(1e-9, -2e-9, 3e-9),
            Vector3::new(1e-6, 2e-6, -1e-6),
            Vector3::new(0.3, -0.2, 0.1),
            Vector3::new(-1.0, 0.5, 2.0).normalize() * 2.5,
            Vector3::new(0.0, 0.0, 1.0) * (std::f64::consts::PI - 1e-7),
            Vector3::new(1.0, 1.0, 0.0).normalize() * (std::f64::consts::PI - 1e-3),
        ]
    }

    #[test]
    fn exp_matches_axis_angle() {
        for phi in samples() {
            let expected = Rotation3::new(phi);
            assert_relative_eq!(exp(&phi).matrix(), expected.matrix(), epsilon = 1e-12);
        }
    }

    #[test]
    fn exp_log_round_trip() {
        for phi in samples() {
            let back = log(&exp(&phi));
            assert_relative_eq!(back, phi, epsilon = 1e-8);
        }
    }

    #[test]
    fn log_exp_round_trip_at_pi() {
        let r = Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI);
        let phi = log(&r);
        assert_relative_eq!(phi.norm(), std::f64::consts::PI, epsilon = 1e-9);
        assert_relative_eq!(exp(&phi).matrix(), r.matrix(), epsilon = 1e-9);
    }

    #[test]
    fn left_jacobian_matches_finite_differences() {
        // J_l(φ) δ ≈ log(exp(φ + δ) exp(φ)⁻¹) for small δ (definition of the left Jacobian).
        for phi in samples().into_iter().take(5) {
            let j = left_jacobian(&phi);
            let h = 1e-6;
            for c in 0..3 {
                let mut d = Vector3::zeros();
                d[c] = h;
                let plus = log(&(exp(&(phi + d)) * exp(&phi).inverse()));
                let minus = log(&(exp(&(phi - d)) * exp(&phi).inverse()));
                let numeric = (plus - minus) / (2.0 * h);
                assert_relative_eq!(numeric, j.column(c).into_owned(), epsilon = 1e-6);
            }
        }
    }

    #[test]
    fn left_jacobian_inverse_is_inverse() {
        for phi in samples().into_iter().take(5) {
            let prod = left_jacobian(&phi) * left_jacobian_inverse(&phi);
            assert_relative_eq!(prod, Matrix3::identity(), epsilon = 1e-9);
        }
    }

    #[test]
    fn log_near_pi_matches_analytic_axis_angle() {
        // Rotations built from axis and angle in closed form (Rodrigues, independent of exp):
        // log must return θ a for θ up to π, for axes in every octant.
        let axes = [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(1.0, 2.0, -3.0).normalize(),
            Vector3::new(-0.3, 0.9, 0.1).normalize(),
            Vector3::new(-1.0, -1.0, -1.0).normalize(),
        ];
        let pi = std::f64::consts::PI;
        for a in axes {
            for delta in [0.5, 1e-2, 1e-4, 1e-6, 1e-9, 1e-12] {
                let theta = pi - delta;
                let r = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(a), theta);
                let phi = log(&r);
                assert_relative_eq!(phi, a * theta, epsilon = 1e-9);
            }
            // Exactly π: either sign of the axis is the same rotation.
            let r = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(a), pi);
            let phi = log(&r);
            assert_relative_eq!(phi.norm(), pi, epsilon = 1e-12);
            assert!((phi - a * pi).norm() < 1e-9 || (phi + a * pi).norm() < 1e-9);
            assert_relative_eq!(exp(&phi).matrix(), r.matrix(), epsilon = 1e-12);
        }
    }

    #[test]
    fn half_turn_about_z_is_exact() {
        // diag(−1, −1, 1) is the rotation by π about z.
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(&Vector3::new(
            -1.0, -1.0, 1.0,
        )));
        let phi = log(&r);
        assert_relative_eq!(phi.z.abs(), std::f64::consts::PI, epsilon = 1e-15);
        assert_relative_eq!(phi.x, 0.0);
        assert_relative_eq!(phi.y, 0.0);
    }

    #[test]
    fn exp_is_a_rotation_for_any_finite_vector() {
        for phi in [
            Vector3::new(1e38, -1e38, 3.0),
            Vector3::new(f64::MAX, 0.0, 0.0),
            Vector3::new(-f64::MAX, f64::MAX, f64::MAX),
            Vector3::new(1e-300, 0.0, -1e-300),
        ] {
            let r = exp(&phi).into_inner();
            assert!(r.iter().all(|v| v.is_finite()), "{phi:?}");
            assert_relative_eq!(r.transpose() * r, Matrix3::identity(), epsilon = 1e-12);
            assert_relative_eq!(r.determinant(), 1.0, epsilon = 1e-12);
            let j = left_jacobian(&phi);
            assert!(j.iter().all(|v| v.is_finite()), "{phi:?}");
        }
        // 2π about an axis is the identity.
        let r = exp(&(Vector3::new(0.0, 0.6, 0.8) * (2.0 * std::f64::consts::PI)));
        assert_relative_eq!(*r.matrix(), Matrix3::identity(), epsilon = 1e-14);
    }

    #[test]
    fn stable_norm_does_not_overflow() {
        assert_relative_eq!(
            stable_norm(&Vector3::new(3e300, 4e300, 0.0)),
            5e300,
            max_relative = 1e-15
        );
        assert_relative_eq!(
            stable_norm(&Vector3::new(3e-310, 4e-310, 0.0)),
            5e-310,
            max_relative = 1e-6
        );
        assert_eq!(stable_norm(&Vector3::zeros()), 0.0);
        assert_eq!(
            stable_norm(&Vector3::new(f64::MAX, f64::MAX, 0.0)),
            f64::MAX
        );
    }

    #[test]
    fn hat_vee_round_trip() {
        let v = Vector3::new(0.1, -2.0, 3.5);
        assert_relative_eq!(vee(&hat(&v)), v);
        let w = Vector3::new(-1.0, 0.25, 0.5);
        assert_relative_eq!(hat(&v) * w, v.cross(&w));
    }
}
