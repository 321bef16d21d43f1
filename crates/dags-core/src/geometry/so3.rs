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

/// exp: so(3) → SO(3).
pub fn exp(phi: &Vector3<f64>) -> Rotation3<f64> {
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    let k = hat(phi);
    let (a, b) = if theta < SMALL_ANGLE {
        (1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0)
    } else {
        (theta.sin() / theta, (1.0 - theta.cos()) / theta2)
    };
    Rotation3::from_matrix_unchecked(Matrix3::identity() + k * a + k * k * b)
}

/// log: SO(3) → so(3), returning φ with ‖φ‖ ∈ [0, π].
pub fn log(rotation: &Rotation3<f64>) -> Vector3<f64> {
    let r = rotation.matrix();
    let cos_theta = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let theta = cos_theta.acos();
    if theta < SMALL_ANGLE {
        // R ≈ I + [φ]×: first-order inverse, exact to O(θ³).
        return vee(r) * (1.0 + theta * theta / 6.0);
    }
    if std::f64::consts::PI - theta < 1e-4 {
        // Near π the antisymmetric part vanishes: recover the axis from R + I = 2 a aᵀ (θ = π).
        let b = (r + Matrix3::identity()) * 0.5;
        let (i, _) = (0..3)
            .map(|i| (i, b[(i, i)]))
            .fold((0, f64::MIN), |acc, x| if x.1 > acc.1 { x } else { acc });
        let mut axis = Vector3::new(b[(0, i)], b[(1, i)], b[(2, i)]);
        axis /= b[(i, i)].max(0.0).sqrt().max(f64::MIN_POSITIVE);
        axis = axis.normalize();
        // Fix the sign with the (small) antisymmetric part when it is informative.
        let w = vee(r);
        if w.dot(&axis) < 0.0 {
            axis = -axis;
        }
        return axis * theta;
    }
    vee(r) * (theta / theta.sin())
}

/// Left Jacobian J_l(φ) of SO(3).
pub fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    let k = hat(phi);
    let (a, b) = if theta < SMALL_ANGLE {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        (
            (1.0 - theta.cos()) / theta2,
            (theta - theta.sin()) / (theta2 * theta),
        )
    };
    Matrix3::identity() + k * a + k * k * b
}

/// Inverse of the left Jacobian of SO(3).
pub fn left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    let k = hat(phi);
    let c = if theta < SMALL_ANGLE {
        1.0 / 12.0 + theta2 / 720.0
    } else {
        let half = 0.5 * theta;
        (1.0 - half * half.cos() / half.sin()) / theta2
    };
    Matrix3::identity() - k * 0.5 + k * k * c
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
    fn hat_vee_round_trip() {
        let v = Vector3::new(0.1, -2.0, 3.5);
        assert_relative_eq!(vee(&hat(&v)), v);
        let w = Vector3::new(-1.0, 0.25, 0.5);
        assert_relative_eq!(hat(&v) * w, v.cross(&w));
    }
}
