//! TUM trajectory files, `timestamp tx ty tz qx qy qz qw` per line (`world_from_camera`), read
//! and written as `dags_slam.datasets.trajectory` does, bit for bit.
//!
//! Reading: the quaternion is scalar-last (Hamilton); it is normalised and turned into a
//! rotation with scipy's own arithmetic (`Rotation.from_quat(q).as_matrix()`: `q / ‖q‖` with
//! `‖q‖ = √(((x² + y²) + z²) + w²)`, then the usual products in scipy's order), so the matrices
//! equal Python's to the last bit. Poses are returned sorted by timestamp; for a repeated stamp
//! the later line wins (TUM's tools key a dictionary by stamp; fr2/desk and fr3/walking_static
//! repeat one).
//!
//! Writing: `# timestamp tx ty tz qx qy qz qw`, then the stamp with 6 decimals and the seven
//! values with 9 (Python's `f"{v:.9f}"`; Rust's fixed-precision formatting rounds the exact
//! binary value half-to-even just like it). The quaternion is scipy's
//! `Rotation.from_matrix(R).as_quat()` (Markley's method on the largest of the diagonal and the
//! trace, then normalised), negated when qw < 0. Like scipy, a rotation block that is not
//! orthonormal within `np.isclose(R Rᵀ, I, atol=1e-12)` is first replaced by the nearest rotation
//! `U Vᵀ` of its SVD; that SVD is nalgebra's rather than LAPACK's, so only for such matrices can a
//! 9th decimal differ.

use std::path::Path;

use nalgebra::{Matrix3, Matrix4};

use super::pyfmt::strerror;
use super::text::{line_error, parse_float, read_lines};
use crate::error::{EdgeError, EdgeResult};

const FIELDS: [&str; 8] = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];

/// A trajectory: strictly increasing timestamps and one `world_from_camera` pose per stamp.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub timestamps: Vec<f64>,
    pub world_from_camera: Vec<Matrix4<f64>>,
}

impl Trajectory {
    pub fn len(&self) -> usize {
        self.timestamps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.timestamps.is_empty()
    }
}

/// scipy's `_normalize4`: divides `q` by √(((q0² + q1²) + q2²) + q3²).
fn normalize4(q: [f64; 4]) -> [f64; 4] {
    let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm]
}

/// The rotation of a scalar-last quaternion `[x, y, z, w]` (normalised first), as
/// `scipy.spatial.transform.Rotation.from_quat(q).as_matrix()` computes it.
pub fn rotation_from_quaternion(q: [f64; 4]) -> Matrix3<f64> {
    let [x, y, z, w] = normalize4(q);
    let (x2, y2, z2, w2) = (x * x, y * y, z * z, w * w);
    let (xy, zw, xz, yw, yz, xw) = (x * y, z * w, x * z, y * w, y * z, x * w);
    Matrix3::new(
        x2 - y2 - z2 + w2,
        2.0 * (xy - zw),
        2.0 * (xz + yw),
        2.0 * (xy + zw),
        -x2 + y2 - z2 + w2,
        2.0 * (yz - xw),
        2.0 * (xz - yw),
        2.0 * (yz + xw),
        -x2 - y2 + z2 + w2,
    )
}

/// `[tx, ty, tz, qx, qy, qz, qw]` → the 4×4 transform (`poses_from_tum` for one row).
pub fn pose_from_tum(row: &[f64; 7]) -> Matrix4<f64> {
    let r = rotation_from_quaternion([row[3], row[4], row[5], row[6]]);
    let mut pose = Matrix4::identity();
    pose.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    pose[(0, 3)] = row[0];
    pose[(1, 3)] = row[1];
    pose[(2, 3)] = row[2];
    pose
}

/// `np.isclose(a, b, atol=1e-12)` (rtol 1e-5).
fn is_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 + 1e-5 * b.abs()
}

/// The scalar-last quaternion `[x, y, z, w]` of a rotation matrix, as
/// `Rotation.from_matrix(m).as_quat()` gives it (not sign-normalised); an error when the
/// determinant is not positive.
pub fn quaternion_from_rotation(m: &Matrix3<f64>) -> EdgeResult<[f64; 4]> {
    if m.determinant() <= 0.0 {
        return Err(EdgeError::invalid(
            "rotation matrix",
            "non-positive determinant (left-handed or null coordinate frame)",
        ));
    }
    let mut orthogonal = true;
    for i in 0..3 {
        for j in 0..3 {
            let g = m[(i, 0)] * m[(j, 0)] + m[(i, 1)] * m[(j, 1)] + m[(i, 2)] * m[(j, 2)];
            orthogonal &= is_close(g, if i == j { 1.0 } else { 0.0 });
        }
    }
    let m = if orthogonal {
        *m
    } else {
        let svd = m.svd(true, true);
        match (svd.u, svd.v_t) {
            (Some(u), Some(v_t)) => u * v_t,
            _ => return Err(EdgeError::invalid("rotation matrix", "SVD failed")),
        }
    };
    let decision = [
        m[(0, 0)],
        m[(1, 1)],
        m[(2, 2)],
        m[(0, 0)] + m[(1, 1)] + m[(2, 2)],
    ];
    let mut choice = 0;
    for (k, &d) in decision.iter().enumerate().skip(1) {
        if d > decision[choice] {
            choice = k;
        }
    }
    let mut q = [0.0; 4];
    if choice != 3 {
        let i = choice;
        let j = (i + 1) % 3;
        let k = (j + 1) % 3;
        q[i] = 1.0 - decision[3] + 2.0 * m[(i, i)];
        q[j] = m[(j, i)] + m[(i, j)];
        q[k] = m[(k, i)] + m[(i, k)];
        q[3] = m[(k, j)] - m[(j, k)];
    } else {
        q[0] = m[(2, 1)] - m[(1, 2)];
        q[1] = m[(0, 2)] - m[(2, 0)];
        q[2] = m[(1, 0)] - m[(0, 1)];
        q[3] = 1.0 + decision[3];
    }
    Ok(normalize4(q))
}

/// 4×4 transform → `[tx, ty, tz, qx, qy, qz, qw]` with qw ≥ 0 (`tum_from_poses` for one pose).
pub fn tum_from_pose(pose: &Matrix4<f64>) -> EdgeResult<[f64; 7]> {
    let r: Matrix3<f64> = pose.fixed_view::<3, 3>(0, 0).into_owned();
    let mut q = quaternion_from_rotation(&r)?;
    if q[3] < 0.0 {
        for v in &mut q {
            *v *= -1.0;
        }
    }
    Ok([
        pose[(0, 3)],
        pose[(1, 3)],
        pose[(2, 3)],
        q[0],
        q[1],
        q[2],
        q[3],
    ])
}

/// `math.hypot(*q)`: the length without overflow or underflow.
fn hypot4(q: &[f64]) -> f64 {
    let scale = q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return scale;
    }
    q.iter()
        .map(|v| (v / scale) * (v / scale))
        .sum::<f64>()
        .sqrt()
        * scale
}

/// Reads a TUM trajectory file: poses sorted by stamp, a repeated stamp's later line winning.
/// Errors name the file and line: a missing file, a line without exactly 8 numbers, a
/// quaternion of zero length, a file without poses.
pub fn read_trajectory(path: &Path) -> EdgeResult<Trajectory> {
    let mut stamps = Vec::new();
    let mut values: Vec<[f64; 7]> = Vec::new();
    for (line, fields) in read_lines(path)? {
        if fields.len() != 8 {
            return Err(line_error(
                path,
                line,
                format!(
                    "expected 8 fields 'timestamp tx ty tz qx qy qz qw', got {}",
                    fields.len()
                ),
            ));
        }
        let mut row = [0.0; 8];
        for (k, (field, name)) in fields.iter().zip(FIELDS).enumerate() {
            row[k] = parse_float(path, line, field, name)?;
        }
        if hypot4(&row[4..]) < 1e-6 {
            return Err(line_error(path, line, "quaternion has zero length"));
        }
        stamps.push(row[0]);
        values.push([row[1], row[2], row[3], row[4], row[5], row[6], row[7]]);
    }
    if stamps.is_empty() {
        return Err(EdgeError::file(path, "no poses in trajectory file"));
    }
    // By stamp; among equal stamps the last line first, and only it is kept.
    let mut order: Vec<usize> = (0..stamps.len()).collect();
    order.sort_by(|&a, &b| {
        stamps[a]
            .partial_cmp(&stamps[b])
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(b.cmp(&a))
    });
    let mut kept: Vec<usize> = Vec::with_capacity(order.len());
    for &k in &order {
        if kept.last().is_none_or(|&last| stamps[last] != stamps[k]) {
            kept.push(k);
        }
    }
    Ok(Trajectory {
        timestamps: kept.iter().map(|&k| stamps[k]).collect(),
        world_from_camera: kept.iter().map(|&k| pose_from_tum(&values[k])).collect(),
    })
}

/// The text [`write_trajectory`] writes.
pub fn format_trajectory(
    timestamps: &[f64],
    world_from_camera: &[Matrix4<f64>],
) -> EdgeResult<String> {
    if timestamps.len() != world_from_camera.len() {
        return Err(EdgeError::invalid(
            "trajectory",
            format!(
                "{} timestamps but {} poses",
                timestamps.len(),
                world_from_camera.len()
            ),
        ));
    }
    let finite = timestamps.iter().all(|t| t.is_finite())
        && world_from_camera
            .iter()
            .all(|p| p.iter().all(|v| v.is_finite()));
    if !finite {
        return Err(EdgeError::invalid(
            "trajectory",
            "timestamps and poses must be finite",
        ));
    }
    let mut text = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (index, (stamp, pose)) in timestamps.iter().zip(world_from_camera).enumerate() {
        let row = tum_from_pose(pose)
            .map_err(|err| EdgeError::invalid("trajectory", format!("pose {index}: {err}")))?;
        text.push_str(&format!("{stamp:.6}"));
        for v in row {
            text.push_str(&format!(" {v:.9}"));
        }
        text.push('\n');
    }
    Ok(text)
}

/// Writes a TUM trajectory file (stamp with 6 decimals, pose values with 9), byte for byte what
/// `dags_slam.datasets.write_trajectory` writes for the same poses.
pub fn write_trajectory(
    path: &Path,
    timestamps: &[f64],
    world_from_camera: &[Matrix4<f64>],
) -> EdgeResult<()> {
    let text = format_trajectory(timestamps, world_from_camera)?;
    std::fs::write(path, text).map_err(|err| {
        EdgeError::file(
            path,
            format!("cannot write trajectory file ({})", strerror(&err)),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testdir::TestDir;
    use nalgebra::{Rotation3, Vector3};

    fn axis_angle(axis: [f64; 3], angle: f64) -> Matrix3<f64> {
        Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::from(axis)), angle)
            .into_inner()
    }

    #[test]
    fn quaternions_give_the_analytic_rotations() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        // 90° about z: x → y.
        let r = rotation_from_quaternion([0.0, 0.0, h, h]);
        approx::assert_abs_diff_eq!(
            r,
            axis_angle([0.0, 0.0, 1.0], 0.5 * std::f64::consts::PI),
            epsilon = 1e-15
        );
        assert_eq!(
            r * Vector3::x(),
            Vector3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)])
        );
        approx::assert_abs_diff_eq!(r * Vector3::x(), Vector3::y(), epsilon = 1e-15);
        // 180° about x, given unnormalised: only the direction matters.
        let r = rotation_from_quaternion([2.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            r,
            Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
        );
        // An arbitrary axis and angle: q = (sin(θ/2) n, cos(θ/2)).
        let n = Vector3::new(1.0, -2.0, 0.5).normalize();
        let theta: f64 = 1.234;
        let s = (theta / 2.0).sin();
        let r = rotation_from_quaternion([s * n.x, s * n.y, s * n.z, (theta / 2.0).cos()]);
        approx::assert_abs_diff_eq!(r, axis_angle([1.0, -2.0, 0.5], theta), epsilon = 1e-14);
        approx::assert_abs_diff_eq!(r.determinant(), 1.0, epsilon = 1e-14);
        approx::assert_abs_diff_eq!(r * r.transpose(), Matrix3::identity(), epsilon = 1e-14);
    }

    #[test]
    fn quaternion_round_trip_and_sign() {
        for (axis, angle) in [
            ([0.0, 0.0, 1.0], 0.3),
            ([1.0, 1.0, 0.0], 2.9),
            ([0.2, -1.0, 0.4], 3.1),
            ([1.0, 0.0, 0.0], 0.0),
        ] {
            let r = axis_angle(axis, angle);
            let mut pose = Matrix4::identity();
            pose.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
            let row = tum_from_pose(&pose).unwrap();
            assert!(row[6] >= 0.0);
            let back = pose_from_tum(&row);
            approx::assert_abs_diff_eq!(back, pose, epsilon = 1e-14);
        }
        let mirror = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0);
        assert!(quaternion_from_rotation(&mirror).is_err());
    }

    #[test]
    fn scipy_bits() {
        // Expected bits: scipy 1.17.1, `Rotation.from_quat([0.1, -0.2, 0.3, 0.9]).as_matrix()`
        // and `Rotation.from_matrix(that).as_quat()`.
        let r = rotation_from_quaternion([0.1, -0.2, 0.3, 0.9]);
        for (i, row) in SCIPY_MATRIX.iter().enumerate() {
            for (j, bits) in row.iter().enumerate() {
                assert_eq!(r[(i, j)].to_bits(), *bits, "({i}, {j})");
            }
        }
        let q = quaternion_from_rotation(&r).unwrap();
        for (k, bits) in SCIPY_QUAT.iter().enumerate() {
            assert_eq!(q[k].to_bits(), *bits, "q[{k}]");
        }
    }

    const SCIPY_MATRIX: [[u64; 3]; 3] = [
        [0x3fe73dfa9c4b73e0, 0xbfe3896e7bf53897, 0xbfd435e50d79435f],
        [0x3fe0d79435e50d79, 0x3fe9435e50d79436, 0xbfd435e50d79435e],
        [0x3fdc4b73dfa9c4b7, 0x3fb02b1da46102b4, 0x3feca1af286bca1b],
    ];
    const SCIPY_QUAT: [u64; 4] = [
        0x3fba43da0adc6899,
        0xbfca43da0adc6899,
        0x3fd3b2e388254e73,
        0x3fed8c554c37f5ac,
    ];

    #[test]
    fn repeated_stamps_keep_the_last_line_and_sort() {
        let dir = TestDir::new("traj_dup");
        let path = dir.write(
            "groundtruth.txt",
            "# ground truth\n2.0 1 0 0 0 0 0 1\n1.0 2 0 0 0 0 0 1\n2.0 3 0 0 0 0 0 1\n",
        );
        let t = read_trajectory(&path).unwrap();
        assert_eq!(t.timestamps, vec![1.0, 2.0]);
        assert_eq!(t.world_from_camera[0][(0, 3)], 2.0);
        assert_eq!(t.world_from_camera[1][(0, 3)], 3.0);
    }

    #[test]
    fn bad_trajectory_lines() {
        let dir = TestDir::new("traj_bad");
        let path = dir.write("t.txt", "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n");
        assert_eq!(
            read_trajectory(&path).unwrap_err().to_string(),
            format!(
                "{}:2: expected 8 fields 'timestamp tx ty tz qx qy qz qw', got 7",
                path.display()
            )
        );
        let path = dir.write("q.txt", "1 0 0 0 0 0 0 1\n\n2 0 0 0 0 0 0 1e-7\n");
        assert_eq!(
            read_trajectory(&path).unwrap_err().to_string(),
            format!("{}:3: quaternion has zero length", path.display())
        );
        let path = dir.write("f.txt", "1 0 0 x 0 0 0 1\n");
        assert_eq!(
            read_trajectory(&path).unwrap_err().to_string(),
            format!("{}:1: tz is not a number: 'x'", path.display())
        );
        let path = dir.write("e.txt", "# nothing\n");
        assert_eq!(
            read_trajectory(&path).unwrap_err().to_string(),
            format!("{}: no poses in trajectory file", path.display())
        );
    }

    #[test]
    fn writer_format() {
        let mut p0 = Matrix4::identity();
        p0[(0, 0)] = -1.0;
        p0[(1, 1)] = -1.0;
        p0[(0, 3)] = 1.5;
        p0[(1, 3)] = -0.0;
        p0[(2, 3)] = 1e-10;
        let mut p1 = Matrix4::identity();
        p1.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&rotation_from_quaternion([0.1, -0.2, 0.3, 0.9]));
        p1[(0, 3)] = 0.1;
        p1[(1, 3)] = 0.2;
        p1[(2, 3)] = 0.3;
        let stamps = [1305031102.1753042, 2.5, 3.0];
        let text = format_trajectory(&stamps, &[p0, p1, Matrix4::identity()]).unwrap();
        // What `dags_slam.datasets.write_trajectory` writes for the same poses (the second
        // rotation is scipy's `Rotation.from_quat([0.1, -0.2, 0.3, 0.9]).as_matrix()`).
        assert_eq!(text, WRITER_TEXT);
        assert!(format_trajectory(&[1.0], &[]).is_err());
        assert!(format_trajectory(&[f64::NAN], &[Matrix4::identity()]).is_err());
    }

    const WRITER_TEXT: &str = "# timestamp tx ty tz qx qy qz qw
1305031102.175304 1.500000000 -0.000000000 0.000000000 0.000000000 0.000000000 1.000000000 0.000000000
2.500000 0.100000000 0.200000000 0.300000000 0.102597835 -0.205195670 0.307793506 0.923380517
3.000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 1.000000000
";
}
