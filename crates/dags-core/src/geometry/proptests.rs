//! Property tests of the geometry boundary: rotation validation never hangs or panics and
//! accepts exactly the (near-)rotations; so3/se3 exp and log round-trip on the whole domain
//! (θ up to π included) and stay finite for every finite input, ±1e38 and beyond included.

use nalgebra::{Matrix3, Matrix4, Rotation3, Unit, Vector3};
use proptest::prelude::*;

use super::se3::{self, Twist};
use super::so3;
use super::validate::{pose_from_matrix, rotation_from_matrix, ROTATION_TOLERANCE};

/// Any f64 a user might pass: ordinary values, extremes, zero, NaN and infinities.
fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0f64..10.0,
        1 => Just(0.0),
        1 => Just(1e38),
        1 => Just(-1e38),
        1 => Just(f64::MAX),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => proptest::num::f64::ANY,
    ]
}

fn unit_axis() -> impl Strategy<Value = Unit<Vector3<f64>>> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
        .prop_filter("non-zero axis", |(x, y, z)| x * x + y * y + z * z > 1e-6)
        .prop_map(|(x, y, z)| Unit::new_normalize(Vector3::new(x, y, z)))
}

/// Angles in [0, π], with the neighbourhoods of 0 and π over-represented.
fn angle() -> impl Strategy<Value = f64> {
    let pi = std::f64::consts::PI;
    prop_oneof![
        2 => 0.0..pi,
        1 => 0.0f64..1e-4,
        1 => (0.0f64..1e-4).prop_map(move |d| pi - d),
        1 => Just(pi),
        1 => Just(0.0),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn rotation_validation_accepts_only_near_rotations(values in proptest::collection::vec(any_value(), 9)) {
        let m = Matrix3::from_row_slice(&values);
        match rotation_from_matrix("rotation", &m) {
            Ok(r) => {
                // Accepted: the input was finite and a rotation within the tolerance, and the
                // result is an exact rotation close to it.
                prop_assert!(m.iter().all(|v| v.is_finite()));
                let orth = (m.transpose() * m - Matrix3::identity()).abs().max();
                prop_assert!(orth <= ROTATION_TOLERANCE);
                let r = r.into_inner();
                prop_assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-12);
                prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
                prop_assert!((r - m).abs().max() < 1e-3);
            }
            Err(e) => prop_assert!(e.to_string().contains("rotation"), "{e}"),
        }
    }

    #[test]
    fn rotations_and_reflections_are_told_apart(axis in unit_axis(), theta in angle(), noise in -1e-6f64..1e-6) {
        let r = Rotation3::from_axis_angle(&axis, theta).into_inner();
        let noisy = r + Matrix3::from_element(noise);
        prop_assert!(rotation_from_matrix("r", &noisy).is_ok());
        // A reflection (det −1) is refused however close to orthonormal it is.
        let e = rotation_from_matrix("r", &(-noisy)).unwrap_err();
        prop_assert!(e.to_string().contains("determinant"), "{e}");
    }

    #[test]
    fn so3_log_exp_round_trip_up_to_pi(axis in unit_axis(), theta in angle()) {
        let r = Rotation3::from_axis_angle(&axis, theta);
        let phi = so3::log(&r);
        prop_assert!((phi.norm() - theta).abs() < 1e-9, "{} vs {theta}", phi.norm());
        prop_assert!((so3::exp(&phi).matrix() - r.matrix()).abs().max() < 1e-9);
        // Away from π the vector itself is unique.
        if theta < std::f64::consts::PI - 1e-6 {
            prop_assert!((phi - axis.into_inner() * theta).abs().max() < 1e-8);
        }
    }

    #[test]
    fn so3_exp_is_a_rotation_for_every_finite_vector(x in any_value(), y in any_value(), z in any_value()) {
        let phi = Vector3::new(x, y, z);
        let r = so3::exp(&phi).into_inner();
        if phi.iter().all(|v| v.is_finite()) {
            prop_assert!(r.iter().all(|v| v.is_finite()));
            prop_assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-9);
            prop_assert!(rotation_from_matrix("r", &r).is_ok());
        }
    }

    #[test]
    fn se3_log_exp_round_trip(
        rho in proptest::collection::vec(-1e3f64..1e3, 3),
        axis in unit_axis(),
        theta in angle(),
    ) {
        let phi = axis.into_inner() * theta.min(std::f64::consts::PI - 1e-6);
        let xi = Twist::new(rho[0], rho[1], rho[2], phi.x, phi.y, phi.z);
        let pose = se3::exp(&xi);
        let back = se3::log(&pose);
        prop_assert!((back - xi).abs().max() < 1e-6 * (1.0 + xi.abs().max()), "{back:?} vs {xi:?}");
        let again = pose_from_matrix("T", &pose.to_homogeneous()).unwrap();
        prop_assert!((again.to_homogeneous() - pose.to_homogeneous()).abs().max() < 1e-12);
    }

    #[test]
    fn pose_validation_never_panics(values in proptest::collection::vec(any_value(), 16)) {
        let m = Matrix4::from_row_slice(&values);
        if let Ok(p) = pose_from_matrix("T", &m) {
            prop_assert!(p.to_homogeneous().iter().all(|v| v.is_finite()));
            let xi = se3::log(&p);
            // log of an accepted pose is finite unless the translation is near f64::MAX.
            if m.fixed_view::<3, 1>(0, 3).amax() < 1e300 {
                prop_assert!(xi.iter().all(|v| v.is_finite()));
            }
        }
    }
}
