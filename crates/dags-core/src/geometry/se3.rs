//! SE(3) exponential and logarithm maps, adjoint, and left-perturbation Jacobians.
//!
//! A twist ξ = (ρ, φ) (translation first) maps to exp(ξ) = [exp(φ), J_l(φ) ρ; 0, 1]. Pose updates
//! are left perturbations T ← exp(ξ) T (SPEC, Conventions), so the derivative of a transformed
//! point q = T p with respect to ξ at ξ = 0 is [I | −[q]×].

use nalgebra::{
    Isometry3, Matrix3, Matrix3x6, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6,
};

use super::so3;

/// A rigid transform; variables are named by what they map (`world_from_camera`).
pub type Pose = Isometry3<f64>;
/// A twist ξ = (ρ, φ), translation first.
pub type Twist = Vector6<f64>;

/// Builds a pose from a rotation matrix (assumed orthonormal: engine-made rotations only; user
/// matrices go through [`super::validate::pose_from_matrix`]) and a translation.
pub fn from_rt(rotation: &Matrix3<f64>, translation: &Vector3<f64>) -> Pose {
    let r = nalgebra::Rotation3::from_matrix_unchecked(*rotation);
    Isometry3::from_parts(
        Translation3::from(*translation),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// exp: se(3) → SE(3).
pub fn exp(xi: &Twist) -> Pose {
    let rho = xi.fixed_rows::<3>(0).into_owned();
    let phi = xi.fixed_rows::<3>(3).into_owned();
    let rotation = so3::exp(&phi);
    let translation = so3::left_jacobian(&phi) * rho;
    Isometry3::from_parts(
        Translation3::from(translation),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// log: SE(3) → se(3), the inverse of [`exp`] for rotations of angle < π (at θ = π it returns
/// one of the two equivalent twists).
pub fn log(pose: &Pose) -> Twist {
    let phi = so3::log(&pose.rotation.to_rotation_matrix());
    let rho = so3::left_jacobian_inverse(&phi) * pose.translation.vector;
    let mut xi = Twist::zeros();
    xi.fixed_rows_mut::<3>(0).copy_from(&rho);
    xi.fixed_rows_mut::<3>(3).copy_from(&phi);
    xi
}

/// Adjoint Ad_T with exp(Ad_T ξ) = T exp(ξ) T⁻¹, for translation-first twists.
pub fn adjoint(pose: &Pose) -> Matrix6<f64> {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = so3::hat(&pose.translation.vector);
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(0, 3).copy_from(&(t * r));
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad
}

/// Applies a left perturbation: exp(ξ) T.
pub fn left_perturb(pose: &Pose, xi: &Twist) -> Pose {
    exp(xi) * pose
}

/// ∂(exp(ξ) T p)/∂ξ at ξ = 0, given the already transformed point q = T p: [I | −[q]×].
pub fn transformed_point_jacobian(transformed: &Vector3<f64>) -> Matrix3x6<f64> {
    let mut j = Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    j.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-so3::hat(transformed)));
    j
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn twists() -> Vec<Twist> {
        vec![
            Twist::zeros(),
            Twist::new(0.1, -0.2, 0.3, 0.0, 0.0, 0.0),
            Twist::new(1e-8, 2e-8, 0.0, -1e-8, 1e-8, 3e-9),
            Twist::new(0.5, 0.1, -1.0, 0.2, -0.4, 0.3),
            Twist::new(-2.0, 0.3, 0.7, 1.5, 0.5, -1.0),
        ]
    }

    #[test]
    fn exp_log_round_trip() {
        for xi in twists() {
            assert_relative_eq!(log(&exp(&xi)), xi, epsilon = 1e-9);
        }
    }

    #[test]
    fn exp_of_pure_translation_is_translation() {
        let xi = Twist::new(0.1, -0.2, 0.3, 0.0, 0.0, 0.0);
        let t = exp(&xi);
        assert_relative_eq!(t.translation.vector, Vector3::new(0.1, -0.2, 0.3));
        assert_relative_eq!(t.rotation.angle(), 0.0);
    }

    #[test]
    fn exp_matches_matrix_exponential() {
        // exp(ξ) equals the matrix exponential of the 4×4 twist matrix, summed as a series.
        let xi = Twist::new(0.5, 0.1, -1.0, 0.2, -0.4, 0.3);
        let mut m = nalgebra::Matrix4::<f64>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&so3::hat(&Vector3::new(xi[3], xi[4], xi[5])));
        m[(0, 3)] = xi[0];
        m[(1, 3)] = xi[1];
        m[(2, 3)] = xi[2];
        let mut sum = nalgebra::Matrix4::<f64>::identity();
        let mut term = nalgebra::Matrix4::<f64>::identity();
        for k in 1..30 {
            term = term * m / k as f64;
            sum += term;
        }
        assert_relative_eq!(exp(&xi).to_homogeneous(), sum, epsilon = 1e-12);
    }

    #[test]
    fn adjoint_conjugates_twists() {
        let t = exp(&Twist::new(0.3, -0.1, 0.2, 0.4, 0.1, -0.7));
        let xi = Twist::new(0.05, 0.02, -0.01, 0.03, -0.02, 0.01);
        let lhs = t * exp(&xi) * t.inverse();
        let rhs = exp(&(adjoint(&t) * xi));
        assert_relative_eq!(lhs.to_homogeneous(), rhs.to_homogeneous(), epsilon = 1e-12);
    }

    #[test]
    fn point_jacobian_matches_finite_differences() {
        let pose = exp(&Twist::new(0.3, -0.1, 0.2, 0.4, 0.1, -0.7));
        let p = Vector3::new(0.5, -1.0, 2.0);
        let q = pose * nalgebra::Point3::from(p);
        let j = transformed_point_jacobian(&q.coords);
        let h = 1e-6;
        for c in 0..6 {
            let mut d = Twist::zeros();
            d[c] = h;
            let plus = left_perturb(&pose, &d) * nalgebra::Point3::from(p);
            let minus = left_perturb(&pose, &(-d)) * nalgebra::Point3::from(p);
            let numeric = (plus.coords - minus.coords) / (2.0 * h);
            assert_relative_eq!(numeric, j.column(c).into_owned(), epsilon = 1e-8);
        }
    }

    #[test]
    fn from_rt_keeps_parts() {
        let r = so3::exp(&Vector3::new(0.1, 0.2, 0.3)).into_inner();
        let t = Vector3::new(1.0, 2.0, 3.0);
        let pose = from_rt(&r, &t);
        assert_relative_eq!(
            pose.rotation.to_rotation_matrix().into_inner(),
            r,
            epsilon = 1e-12
        );
        assert_relative_eq!(pose.translation.vector, t);
    }
}
