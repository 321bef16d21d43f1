//! PLY round trips (bit-identical), the INRIA layout as written, foreign files (ascii,
//! double, big endian, extra properties and elements) and the errors for bad files.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};

use super::*;

/// A fresh path under the system temp dir (no tempfile crate in the workspace); its
/// directory goes when the value is dropped.
struct TempPath {
    dir: PathBuf,
    path: PathBuf,
}

impl Drop for TempPath {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

impl std::ops::Deref for TempPath {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.path
    }
}

impl AsRef<std::path::Path> for TempPath {
    fn as_ref(&self) -> &std::path::Path {
        &self.path
    }
}

fn temp_path(name: &str) -> TempPath {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "dags-core-ply-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    TempPath { dir, path }
}

/// `n` Gaussians at SH degree `degree` with awkward values (negative zero, subnormals, large
/// magnitudes, unnormalised quaternions) so that a lossy path would show.
fn sample(n: usize, degree: u32) -> Gaussians {
    let k = sh_coeff_count(degree);
    let v = |i: usize, j: usize| -> f32 {
        let x = ((i * 31 + j * 17) % 97) as f32 / 7.3 - 6.1;
        match (i + j) % 11 {
            0 => -0.0,
            1 => f32::from_bits(1), // smallest subnormal
            2 => x * 1e30,
            3 => 1.0 / 3.0,
            _ => x,
        }
    };
    Gaussians {
        means: (0..n).map(|i| [v(i, 0), v(i, 1), v(i, 2)]).collect(),
        log_scales: (0..n).map(|i| [v(i, 3), v(i, 4), v(i, 5)]).collect(),
        quats: (0..n)
            .map(|i| [v(i, 6), v(i, 7), v(i, 8), 0.25 + i as f32])
            .collect(),
        opacity_logits: (0..n).map(|i| v(i, 9)).collect(),
        sh: (0..n * k).map(|j| [v(j, 10), v(j, 11), v(j, 12)]).collect(),
        motion_prob: (0..n).map(|i| (i % 5) as f32 / 4.0).collect(),
    }
}

fn bits<const C: usize>(v: &[[f32; C]]) -> Vec<u32> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

fn assert_bit_identical(a: &Gaussians, b: &Gaussians) {
    assert_eq!(bits(&a.means), bits(&b.means));
    assert_eq!(bits(&a.log_scales), bits(&b.log_scales));
    assert_eq!(bits(&a.quats), bits(&b.quats));
    assert_eq!(bits(&a.sh), bits(&b.sh));
    let flat = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(flat(&a.opacity_logits), flat(&b.opacity_logits));
    assert_eq!(flat(&a.motion_prob), flat(&b.motion_prob));
}

fn format_reason(err: CoreError) -> (String, String) {
    match err {
        CoreError::FileFormat { path, reason } => (path, reason),
        other => panic!("expected a FileFormat error, got {other:?}"),
    }
}

#[test]
fn round_trip_is_bit_identical_at_degree_0_and_2_in_every_encoding() {
    for degree in [0, 2] {
        let g = sample(23, degree);
        for encoding in [
            PlyEncoding::BinaryLittleEndian,
            PlyEncoding::BinaryBigEndian,
            PlyEncoding::Ascii,
        ] {
            let path = temp_path("map.ply");
            write_gaussians_ply_as(&path, &g, encoding).unwrap();
            let back = read_gaussians_ply(&path).unwrap();
            assert_eq!(back.sh_degree().unwrap(), degree);
            assert_bit_identical(&g, &back);
        }
    }
}

#[test]
fn header_is_the_inria_layout_with_motion_prob() {
    let g = sample(2, 1);
    let path = temp_path("map.ply");
    write_gaussians_ply(&path, &g).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut expected = String::from("ply\nformat binary_little_endian 1.0\nelement vertex 2\n");
    let mut names = vec![
        "x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2",
    ]
    .into_iter()
    .map(String::from)
    .collect::<Vec<_>>();
    names.extend((0..9).map(|j| format!("f_rest_{j}")));
    names.extend(
        [
            "opacity",
            "scale_0",
            "scale_1",
            "scale_2",
            "rot_0",
            "rot_1",
            "rot_2",
            "rot_3",
            "motion_prob",
        ]
        .map(String::from),
    );
    for n in &names {
        expected.push_str(&format!("property float {n}\n"));
    }
    expected.push_str("end_header\n");
    assert_eq!(&bytes[..expected.len()], expected.as_bytes());
    assert_eq!(bytes.len(), expected.len() + 2 * names.len() * 4);
}

#[test]
fn f_rest_is_channel_major_and_fields_land_where_inria_puts_them() {
    let mut g = sample(3, 2); // K = 9, 24 f_rest
    let k = 9;
    for (j, c) in g.sh.iter_mut().enumerate() {
        let (i, kk) = (j / k, j % k);
        *c = [0, 1, 2].map(|ch| (i * 1000 + kk * 10 + ch) as f32);
    }
    g.motion_prob = Vec::new(); // written as zeros
    let path = temp_path("map.ply");
    write_gaussians_ply(&path, &g).unwrap();
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut File::open(&path).unwrap())
        .unwrap();
    let vertex = &ply.payload["vertex"];
    let f = |i: usize, name: &str| match vertex[i][name] {
        Property::Float(v) => v,
        ref other => panic!("{name}: {other:?}"),
    };
    for i in 0..3 {
        assert_eq!(f(i, "x"), g.means[i][0]);
        assert_eq!(f(i, "nz"), 0.0);
        assert_eq!(f(i, "opacity"), g.opacity_logits[i]);
        assert_eq!(f(i, "scale_2"), g.log_scales[i][2]);
        assert_eq!(f(i, "rot_0"), g.quats[i][0]);
        assert_eq!(f(i, "rot_3"), g.quats[i][3]);
        assert_eq!(f(i, "motion_prob"), 0.0);
        for c in 0..3 {
            assert_eq!(f(i, &format!("f_dc_{c}")), (i * 1000 + c) as f32);
            for kk in 1..k {
                let j = c * (k - 1) + (kk - 1);
                assert_eq!(
                    f(i, &format!("f_rest_{j}")),
                    (i * 1000 + kk * 10 + c) as f32
                );
            }
        }
    }
    let back = read_gaussians_ply(&path).unwrap();
    assert_eq!(back.motion_prob, vec![0.0; 3]);
    assert_eq!(bits(&back.sh), bits(&g.sh));
}

const ASCII_HEADER: &str = "ply\nformat ascii 1.0\ncomment written by hand\nelement vertex 2\n\
property double x\nproperty double y\nproperty double z\n\
property float nx\nproperty float ny\nproperty float nz\n\
property float f_dc_0\nproperty float f_dc_1\nproperty float f_dc_2\n\
property float opacity\nproperty float scale_0\nproperty float scale_1\nproperty float scale_2\n\
property float rot_0\nproperty float rot_1\nproperty float rot_2\nproperty float rot_3\n\
property uchar red\nend_header\n";

#[test]
fn reads_a_hand_written_ascii_inria_file_without_motion_prob() {
    let path = temp_path("ascii.ply");
    let body = "1.5 -2 3e-3 0 0 0 0.1 0.2 0.3 -1.25 -4 -4.5 -5 1 0 0 0 255\n\
                0 0 1 0 0 0 -0.1 -0.2 -0.3 2 0.5 0.25 0.125 0.5 0.5 0.5 0.5 7\n";
    std::fs::write(&path, format!("{ASCII_HEADER}{body}")).unwrap();
    let g = read_gaussians_ply(&path).unwrap();
    assert_eq!(g.len(), 2);
    assert_eq!(g.sh_degree().unwrap(), 0);
    assert_eq!(g.means[0], [1.5, -2.0, 3e-3]);
    assert_eq!(g.sh, vec![[0.1, 0.2, 0.3], [-0.1, -0.2, -0.3]]);
    assert_eq!(g.opacity_logits, vec![-1.25, 2.0]);
    assert_eq!(g.log_scales[1], [0.5, 0.25, 0.125]);
    assert_eq!(g.quats[0], [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(g.motion_prob, vec![0.0, 0.0]);
    g.validate().unwrap();
}

#[test]
fn truncated_file_names_the_file() {
    let g = sample(10, 1);
    let path = temp_path("map.ply");
    write_gaussians_ply(&path, &g).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 7]).unwrap();
    let (p, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert_eq!(p, path.display().to_string());
    assert!(reason.contains("truncated"), "{reason}");

    // ascii: a vertex line missing
    std::fs::write(
        &path,
        format!("{ASCII_HEADER}0 0 1 0 0 0 0 0 0 0 0 0 0 1 0 0 0 1\n"),
    )
    .unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(reason.contains("truncated"), "{reason}");

    // header without end_header
    std::fs::write(
        &path,
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n",
    )
    .unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(reason.contains("header"), "{reason}");
}

#[test]
fn missing_or_non_float_property_is_named() {
    let path = temp_path("bad.ply");
    std::fs::write(&path, ASCII_HEADER.replace("property float opacity\n", "")).unwrap();
    let err = read_gaussians_ply(&path).unwrap_err();
    let msg = err.to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    assert!(msg.contains("missing vertex property 'opacity'"), "{msg}");

    std::fs::write(
        &path,
        ASCII_HEADER.replace("property float rot_2\n", "property int rot_2\n"),
    )
    .unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(reason.contains("'rot_2' is int"), "{reason}");

    std::fs::write(
        &path,
        ASCII_HEADER.replace("element vertex", "element point"),
    )
    .unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(reason.contains("no 'vertex' element"), "{reason}");
    assert!(reason.contains("point"), "{reason}");
}

#[test]
fn unknown_f_rest_count_is_refused_with_the_count() {
    let path = temp_path("bad.ply");
    let extra = "property float f_rest_0\nproperty float f_rest_1\nproperty float f_rest_2\n";
    let header = ASCII_HEADER.replace(
        "property float opacity\n",
        &format!("{extra}property float opacity\n"),
    );
    std::fs::write(&path, header).unwrap();
    let (p, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert_eq!(p, path.display().to_string());
    assert!(
        reason.starts_with("3 f_rest_* vertex properties"),
        "{reason}"
    );

    // nine, but not numbered 0..8
    let extra: String = (1..10)
        .map(|j| format!("property float f_rest_{j}\n"))
        .collect();
    let header = ASCII_HEADER.replace(
        "property float opacity\n",
        &format!("{extra}property float opacity\n"),
    );
    std::fs::write(&path, header).unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(reason.contains("'f_rest_0' is missing"), "{reason}");
}

#[test]
fn non_finite_values_and_bad_motion_prob_are_refused_on_read_and_write() {
    let path = temp_path("bad.ply");
    // A NaN in binary data (vertex 1, f_dc_2: slot 8 of 18 properties at degree 0).
    write_gaussians_ply(&path, &sample(3, 0)).unwrap();
    let mut bytes = std::fs::read(&path).unwrap();
    let at = bytes.len() - 3 * 18 * 4 + (18 + 8) * 4;
    bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(
        reason.contains("vertex 1: property 'f_dc_2' is NaN"),
        "{reason}"
    );

    // The ascii grammar has no "nan" token: a malformed line, named as such.
    let body = "1 2 3 0 0 0 0 0 0 0 0 0 0 1 0 0 0 1\n0 0 1 0 0 0 0 0 nan 0 0 0 0 1 0 0 0 1\n";
    std::fs::write(&path, format!("{ASCII_HEADER}{body}")).unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(reason.starts_with("malformed 'vertex' data"), "{reason}");

    // A double beyond float32 range.
    let body = "1e300 2 3 0 0 0 0 0 0 0 0 0 0 1 0 0 0 1\n0 0 1 0 0 0 0 0 0 0 0 0 0 1 0 0 0 1\n";
    std::fs::write(&path, format!("{ASCII_HEADER}{body}")).unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(reason.contains("vertex 0: property 'x' is inf"), "{reason}");

    let mut g = sample(4, 0);
    g.motion_prob[2] = 1.5;
    let out = temp_path("never.ply");
    let err = write_gaussians_ply(&out, &g).unwrap_err();
    assert!(
        matches!(err, CoreError::OutOfRange { index: 2, .. }),
        "{err}"
    );
    g.motion_prob[2] = 0.5;
    g.quats[3][1] = f32::INFINITY;
    let err = write_gaussians_ply(&out, &g).unwrap_err();
    assert!(
        matches!(err, CoreError::NonFinite { index: 3, .. }),
        "{err}"
    );
    g.quats.pop();
    let err = write_gaussians_ply(&out, &g).unwrap_err();
    assert!(err.to_string().contains("gaussians.quats"), "{err}");
    assert!(!out.exists(), "bad input must start no file");

    // motion_prob out of range in a file
    let mut g = sample(2, 0);
    g.motion_prob = vec![0.0, 0.0];
    write_gaussians_ply_as(&path, &g, PlyEncoding::Ascii).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let (head, body) = text.split_once("end_header\n").unwrap();
    let body = body.replacen(" 0\n", " 2\n", 1);
    std::fs::write(&path, format!("{head}end_header\n{body}")).unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(reason.contains("'motion_prob' is 2"), "{reason}");
}

#[test]
fn not_a_ply_file_and_missing_file() {
    let path = temp_path("junk.ply");
    std::fs::write(&path, b"hello").unwrap();
    let (_, reason) = format_reason(read_gaussians_ply(&path).unwrap_err());
    assert!(reason.starts_with("not a PLY file"), "{reason}");
    std::fs::write(&path, [0xffu8, 0xfe, 0x00, 0x10, b'\n', 0x80]).unwrap();
    let (_, reason) = format_reason(read_points_ply(&path).unwrap_err());
    assert!(reason.starts_with("not a PLY file"), "{reason}");
    std::fs::write(&path, b"").unwrap();
    let (_, reason) = format_reason(read_points_ply(&path).unwrap_err());
    assert!(reason.starts_with("not a PLY file"), "{reason}");

    let missing = temp_path("none.ply");
    match read_gaussians_ply(&missing).unwrap_err() {
        CoreError::Io { kind, reason, path } => {
            assert_eq!(kind, ErrorKind::NotFound);
            assert_eq!(reason, "file not found");
            assert_eq!(path, missing.display().to_string());
        }
        other => panic!("{other:?}"),
    }
    let err = write_points_ply(&missing.join("sub/x.ply"), &[[0.0; 3]]).unwrap_err();
    assert!(matches!(err, CoreError::Io { .. }), "{err}");
}

#[test]
fn points_round_trip_and_foreign_clouds() {
    let points: Vec<[f32; 3]> = (0..257)
        .map(|i| [i as f32 * 0.37 - 40.0, (i as f32).sin(), -0.0])
        .collect();
    for encoding in [
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
        PlyEncoding::Ascii,
    ] {
        let path = temp_path("cloud.ply");
        write_points_ply_as(&path, &points, encoding).unwrap();
        assert_eq!(bits(&read_points_ply(&path).unwrap()), bits(&points));
    }
    let path = temp_path("cloud.ply");
    write_points_ply(&path, &points).unwrap();
    let head = b"ply\nformat binary_little_endian 1.0\nelement vertex 257\nproperty float x\n\
                 property float y\nproperty float z\nend_header\n";
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..head.len()], head);
    assert_eq!(bytes.len(), head.len() + 257 * 12);

    // Extra scalar and list properties, an element before and one after the vertices, double
    // coordinates, big endian.
    let mut data = b"ply\nformat binary_big_endian 1.0\nelement camera 1\nproperty uchar id\n\
        property list uchar int refs\nelement vertex 2\nproperty uchar red\nproperty double z\n\
        property list uchar float normal\nproperty double x\nproperty float y\n\
        element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        .to_vec();
    data.extend([7u8, 2]);
    data.extend(1i32.to_be_bytes());
    data.extend(2i32.to_be_bytes());
    for (x, y, z) in [(1.0f64, 2.0f32, 3.0f64), (-1.0, -2.0, -3.0)] {
        data.push(200);
        data.extend(z.to_be_bytes());
        data.push(1);
        data.extend(0.5f32.to_be_bytes());
        data.extend(x.to_be_bytes());
        data.extend(y.to_be_bytes());
    }
    data.extend([3u8, 0, 0, 0, 0]); // face, then nothing more: later elements are not read
    std::fs::write(&path, &data).unwrap();
    assert_eq!(
        read_points_ply(&path).unwrap(),
        vec![[1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]]
    );

    // truncated inside the vertices
    std::fs::write(&path, &data[..data.len() - 20]).unwrap();
    let (_, reason) = format_reason(read_points_ply(&path).unwrap_err());
    assert!(reason.contains("truncated"), "{reason}");

    let err = write_points_ply(&path, &[[0.0, f32::NAN, 0.0]]).unwrap_err();
    assert!(
        matches!(err, CoreError::NonFinite { index: 0, .. }),
        "{err}"
    );
}

#[test]
fn empty_map_round_trips() {
    let path = temp_path("empty.ply");
    write_gaussians_ply(&path, &Gaussians::default()).unwrap();
    let back = read_gaussians_ply(&path).unwrap();
    assert!(back.is_empty());
    assert!(back.sh.is_empty() && back.motion_prob.is_empty());
}
