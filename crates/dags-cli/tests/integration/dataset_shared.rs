//! The sequence reader on real TUM material from the shared folder (`$DAGS_SHARED`, else
//! `<repo>/../shared`): a real fr3 colour/depth frame and real ground-truth files. Expected
//! checksums and pose bits are what `dags_slam.datasets` (cv2, scipy) gives for the same files;
//! the first pose is also recomputed here from the file's text with nalgebra's quaternion.
// Fixture helpers outside #[test] functions unwrap too: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use dags_cli::dataset::intrinsics::Intrinsics;
use dags_cli::dataset::{read_depth, read_rgb, read_trajectory};
use nalgebra::{Quaternion, UnitQuaternion};

fn shared() -> PathBuf {
    let path = match std::env::var_os("DAGS_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
    };
    assert!(
        path.is_dir(),
        "shared test material not found at {} (set DAGS_SHARED)",
        path.display()
    );
    path
}

/// sum((i + 1) * x[i]).
fn checksum(values: impl Iterator<Item = u64>) -> u64 {
    values
        .enumerate()
        .map(|(i, x)| (i as u64 + 1).wrapping_mul(x))
        .fold(0u64, u64::wrapping_add)
}

#[test]
fn real_tum_frame_decodes_like_opencv() {
    let dir = shared().join("data/tum_frame");
    let k = Intrinsics::for_tum(3).unwrap();
    let rgb = read_rgb(&dir.join("TUM_color.png"), Some((640, 480))).unwrap();
    assert_eq!(rgb.len(), 640 * 480 * 3);
    // Python: load_rgb(...) → checksum, pixels (0, 0), (240, 320), (479, 639).
    assert_eq!(checksum(rgb.iter().map(|&v| u64::from(v))), 43709926170659);
    assert_eq!(&rgb[..3], &[158, 161, 157]);
    let at = |v: usize, u: usize| &rgb[(v * 640 + u) * 3..(v * 640 + u) * 3 + 3];
    assert_eq!(at(240, 320), &[252, 252, 250]);
    assert_eq!(at(479, 639), &[117, 121, 130]);
    let depth = read_depth(&dir.join("TUM_depth.png"), &k).unwrap();
    assert_eq!(depth.len(), 640 * 480);
    // Python: load_depth(...) → checksum of the float32 bits (mod 2^64), zero count, centre.
    assert_eq!(
        checksum(depth.iter().map(|d| u64::from(d.to_bits()))),
        5007219568975014405
    );
    assert_eq!(depth.iter().filter(|&&d| d == 0.0).count(), 58950);
    assert_eq!(depth[240 * 640 + 320].to_bits(), 0x400bc6a8);
}

#[test]
fn real_groundtruth() {
    let dir = shared().join("data/tum_gt");
    let path = dir.join("rgbd_dataset_freiburg3_walking_static-groundtruth.txt");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    let t = read_trajectory(&path).unwrap();
    // One stamp (1341846251.4587) is listed twice: one pose fewer than data lines.
    assert_eq!(lines.len(), 2484);
    assert_eq!(t.len(), 2483);
    assert!(t.timestamps.windows(2).all(|w| w[0] < w[1]));
    // The first pose, from the text: `t tx ty tz qx qy qz qw`.
    let v: Vec<f64> = lines[0]
        .split_whitespace()
        .map(|f| f.parse().unwrap())
        .collect();
    assert_eq!(t.timestamps[0], v[0]);
    let q = UnitQuaternion::from_quaternion(Quaternion::new(v[7], v[4], v[5], v[6]));
    let r = q.to_rotation_matrix();
    let pose = t.world_from_camera[0];
    for i in 0..3 {
        for j in 0..3 {
            approx::assert_abs_diff_eq!(pose[(i, j)], r[(i, j)], epsilon = 1e-15);
        }
        assert_eq!(pose[(i, 3)], v[1 + i]);
        assert_eq!(pose[(3, i)], 0.0);
    }
    assert_eq!(pose[(3, 3)], 1.0);
    // Bit for bit what scipy gives (Python's read_trajectory), first row.
    let first_row = [
        0x3fefff4b681a722a_u64,
        0x3f874f19216b74af,
        0xbf7ac2bdb716529e,
        0xbfe9be76c8b43958,
    ];
    for (j, bits) in first_row.iter().enumerate() {
        assert_eq!(pose[(0, j)].to_bits(), *bits, "(0, {j})");
    }
    // The repeated stamp keeps its later line (ty −3.1999, not −3.1994).
    let k = t
        .timestamps
        .iter()
        .position(|&s| s == 1341846251.4587)
        .unwrap();
    assert_eq!(k, 2453);
    assert_eq!(t.world_from_camera[k][(1, 3)], -3.1999);
    assert_eq!(t.world_from_camera[k][(0, 0)].to_bits(), 0x3feff79b12c3b340);

    let xyz =
        read_trajectory(&dir.join("rgbd_dataset_freiburg3_walking_xyz-groundtruth.txt")).unwrap();
    assert_eq!(xyz.len(), 2884);
    assert_eq!(xyz.timestamps[0], 1341846313.6378);
    assert_eq!(
        xyz.world_from_camera[0][(0, 0)].to_bits(),
        0x3fefe3a844060e0c
    );
    assert_eq!(
        xyz.world_from_camera[0][(2, 3)].to_bits(),
        0x3ff6cbfb15b573eb
    );
}
