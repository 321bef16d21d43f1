//! Validation of user-supplied geometry at the engine's boundary: finite vectors, rotation
//! matrices and 4×4 rigid transforms.
//!
//! A 3×3 matrix R is accepted as a rotation when it is finite, max |(RᵀR − I)ᵢⱼ| ≤
//! [`ROTATION_TOLERANCE`] and |det R − 1| ≤ [`ROTATION_TOLERANCE`]. The accepted matrix is then
//! projected onto SO(3) in closed form (Shepperd's quaternion extraction followed by
//! normalisation), so no iterative fit runs on user data: nalgebra's `Rotation3::from_matrix`
//! iterates without a cap and never returns for inputs such as −I, NaN or a reflection.

use nalgebra::{Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::se3::Pose;
use crate::error::{CoreError, CoreResult};

/// Largest accepted deviation of a rotation matrix from orthonormality (max |(RᵀR − I)ᵢⱼ|) and
/// of its determinant from +1; also the tolerance on the last row [0, 0, 0, 1] of a 4×4 pose.
/// Loose enough for poses that went through `f32` (errors ~1e-7), tight enough that anything
/// accepted is a rotation to four digits.
pub const ROTATION_TOLERANCE: f64 = 1e-4;

/// Errors naming `what` and the first non-finite entry of `values` (row-major index).
pub fn check_finite(what: &str, values: &[f64]) -> CoreResult<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(CoreError::NonFinite {
            what: what.into(),
            index,
        }),
    }
}

/// Validates a user 3×3 matrix as a rotation (see the module header) and returns the nearest
/// proper rotation. Errors name `what` and say which property failed.
pub fn rotation_from_matrix(what: &str, m: &Matrix3<f64>) -> CoreResult<Rotation3<f64>> {
    // Row-major order, as the user wrote the matrix.
    let row_major: Vec<f64> = m.transpose().iter().copied().collect();
    check_finite(what, &row_major)?;
    let orthonormality = (m.transpose() * m - Matrix3::identity()).abs().max();
    if orthonormality.is_nan() || orthonormality > ROTATION_TOLERANCE {
        return Err(CoreError::InvalidParameter {
            what: what.into(),
            reason: format!(
                "not a rotation matrix: max |RᵀR − I| = {orthonormality:.3e} exceeds \
                 {ROTATION_TOLERANCE:e}"
            ),
        });
    }
    let det = m.determinant();
    if det.is_nan() || (det - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(CoreError::InvalidParameter {
            what: what.into(),
            reason: format!(
                "not a rotation matrix: determinant {det:.6} (a reflection has −1; a rotation \
                 has +1)"
            ),
        });
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*m));
    // from_rotation_matrix normalises already; a second normalisation guards the rounding.
    Ok(UnitQuaternion::new_normalize(q.into_inner()).to_rotation_matrix())
}

/// Validates a user 4×4 matrix as a rigid transform [R t; 0 0 0 1]: finite, R a rotation
/// ([`rotation_from_matrix`]) and the last row [0, 0, 0, 1] within [`ROTATION_TOLERANCE`].
pub fn pose_from_matrix(what: &str, m: &Matrix4<f64>) -> CoreResult<Pose> {
    let row_major: Vec<f64> = m.transpose().iter().copied().collect();
    check_finite(what, &row_major)?;
    let bottom = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
    let expected = [0.0, 0.0, 0.0, 1.0];
    if bottom
        .iter()
        .zip(expected)
        .any(|(v, e)| (v - e).abs() > ROTATION_TOLERANCE)
    {
        return Err(CoreError::InvalidParameter {
            what: what.into(),
            reason: format!("not a rigid transform: last row is {bottom:?}, expected [0, 0, 0, 1]"),
        });
    }
    let rotation = rotation_from_matrix(
        &format!("{what} rotation block"),
        &m.fixed_view::<3, 3>(0, 0).into_owned(),
    )?;
    let translation = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    Ok(Pose::from_parts(
        Translation3::from(translation),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{se3, so3};
    use approx::assert_relative_eq;

    #[test]
    fn accepts_rotations_and_returns_them() {
        for phi in [
            Vector3::zeros(),
            Vector3::new(0.3, -0.2, 0.1),
            Vector3::new(0.0, std::f64::consts::PI, 0.0),
        ] {
            let r = so3::exp(&phi);
            let got = rotation_from_matrix("r", r.matrix()).unwrap();
            assert_relative_eq!(got.matrix(), r.matrix(), epsilon = 1e-12);
        }
        // −I is not a rotation (det −1); diag(−1, −1, 1) is (θ = π about z).
        let half_turn = Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0));
        let got = rotation_from_matrix("r", &half_turn).unwrap();
        assert_relative_eq!(*got.matrix(), half_turn, epsilon = 1e-15);
    }

    #[test]
    fn nearly_orthonormal_input_is_projected_onto_so3() {
        let r = so3::exp(&Vector3::new(0.4, 0.1, -0.9)).into_inner();
        let noisy = r + Matrix3::from_element(2e-5);
        let got = rotation_from_matrix("r", &noisy).unwrap().into_inner();
        assert_relative_eq!(got.transpose() * got, Matrix3::identity(), epsilon = 1e-14);
        assert_relative_eq!(got.determinant(), 1.0, epsilon = 1e-14);
        assert!((got - r).abs().max() < 1e-4);
    }

    #[test]
    fn rejects_non_rotations_naming_the_argument() {
        let cases: [(Matrix3<f64>, &str); 5] = [
            (-Matrix3::identity(), "determinant"),
            (
                Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0)),
                "determinant",
            ),
            (Matrix3::from_element(1.0), "RᵀR"),
            (Matrix3::zeros(), "RᵀR"),
            (Matrix3::identity() * 1.001, "RᵀR"),
        ];
        for (m, needle) in cases {
            let err = rotation_from_matrix("rotation", &m).unwrap_err();
            let text = err.to_string();
            assert!(text.contains("rotation") && text.contains(needle), "{text}");
        }
        let mut m = Matrix3::identity();
        m[(1, 2)] = f64::NAN;
        assert_eq!(
            rotation_from_matrix("rotation", &m).unwrap_err(),
            CoreError::NonFinite {
                what: "rotation".into(),
                index: 5
            }
        );
    }

    #[test]
    fn pose_checks_last_row_and_rotation() {
        let pose = se3::exp(&se3::Twist::new(0.1, 0.2, 0.3, -0.4, 0.5, 0.6));
        let got = pose_from_matrix("T", &pose.to_homogeneous()).unwrap();
        assert_relative_eq!(got.to_homogeneous(), pose.to_homogeneous(), epsilon = 1e-12);
        let mut m = pose.to_homogeneous();
        m[(3, 0)] = 0.5;
        assert!(pose_from_matrix("T", &m)
            .unwrap_err()
            .to_string()
            .contains("last row"));
        let mut m = Matrix4::identity();
        m[(0, 0)] = -1.0;
        assert!(pose_from_matrix("T", &m)
            .unwrap_err()
            .to_string()
            .contains("T rotation block"));
        let mut m = Matrix4::identity();
        m[(2, 3)] = f64::INFINITY;
        assert_eq!(
            pose_from_matrix("T", &m).unwrap_err(),
            CoreError::NonFinite {
                what: "T".into(),
                index: 11
            }
        );
    }
}
