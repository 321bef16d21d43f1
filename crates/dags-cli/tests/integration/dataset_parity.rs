//! The Rust half of the sequence-reader parity check: the hand-made TUM folders of
//! `tests/edge/test_edge_dataset.py`, built the same way here, must give the values that
//! `dags_slam.datasets.open_sequence` gives (the expectations below are the Python reader's;
//! that pytest asserts the same ones against it). Change a value here and there together.
// Fixture helpers outside #[test] functions unwrap too: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use dags_cli::dataset::intrinsics::Intrinsics;
use dags_cli::dataset::trajectory::{format_trajectory, rotation_from_quaternion};
use dags_cli::dataset::{read_depth, read_instance_mask, read_rgb, read_trajectory, Sequence};
use dags_core::geometry::camera::PinholeCamera;
use dags_core::geometry::distortion::{BrownConrady, UndistortMap};
use image::{ImageBuffer, Luma, Rgb};
use nalgebra::Matrix4;

const WIDTH: u32 = 16;
const HEIGHT: u32 = 12;
const RGB_TXT: &str = "# colour images\n# timestamp filename\n10.0 rgb/10.000000.png\n\
    10.0333 rgb/10.033300.png\n10.0625\trgb/10.062500.png\n10.1,rgb/10.100000.png\n\
    10.5 rgb/10.500000.png\n";
const DEPTH_TXT: &str = "# depth images\n9.9921875 depth/a.png\n10.0078125 depth/b.png\n\n\
    10.04 depth/c.png\n10.0546875 depth/d.png\n10.11 depth/e.png\n10.3 depth/f.png\n";
const GT_TXT: &str = "# ground truth\n9.99609375 0.1 0.2 0.3 0.1 -0.2 0.3 0.9\n\
    10.00390625 1 2 3 0 0 0 1\n10.03125 -1 0.5 2 0.5 0.5 -0.5 0.5\n10.0625 0 0 0 0 0 0 1\n\
    10.0625 4 5 6 0.0 0.7071 0.0 0.7071\n10.2 0 0 0 0 0 1 0\n";
const YAML: &str =
    "fx: 12.0\nfy: 11.0\ncx: 7.5\ncy: 5.5\nwidth: 16\nheight: 12\ndepth_scale: 5000\n";
const DISTORTION: &str = "distortion: [0.4, 0.1, 0.01, -0.02, 0.05]\n";
const STEMS: [&str; 5] = [
    "10.000000",
    "10.033300",
    "10.062500",
    "10.100000",
    "10.500000",
];

const TIMESTAMPS: [f64; 4] = [10.0, 10.0333, 10.0625, 10.1];
const DEPTH_NAMES: [&str; 4] = ["a.png", "c.png", "d.png", "e.png"];
const RGB_LINES: [usize; 4] = [3, 4, 5, 6];
const DEPTH_LINES: [usize; 4] = [2, 5, 6, 7];
/// world_from_camera of frames 0-2, row-major f64 bit patterns (frame 3 has none).
const POSE_BITS: [[u64; 16]; 3] = [
    [
        0x3fe73dfa9c4b73e0,
        0xbfe3896e7bf53897,
        0xbfd435e50d79435f,
        0x3fb999999999999a,
        0x3fe0d79435e50d79,
        0x3fe9435e50d79436,
        0xbfd435e50d79435e,
        0x3fc999999999999a,
        0x3fdc4b73dfa9c4b7,
        0x3fb02b1da46102b4,
        0x3feca1af286bca1b,
        0x3fd3333333333333,
        0x0000000000000000,
        0x0000000000000000,
        0x0000000000000000,
        0x3ff0000000000000,
    ],
    [
        0x0000000000000000,
        0x3ff0000000000000,
        0x0000000000000000,
        0xbff0000000000000,
        0x0000000000000000,
        0x0000000000000000,
        0xbff0000000000000,
        0x3fe0000000000000,
        0xbff0000000000000,
        0x0000000000000000,
        0x0000000000000000,
        0x4000000000000000,
        0x0000000000000000,
        0x0000000000000000,
        0x0000000000000000,
        0x3ff0000000000000,
    ],
    [
        0x0000000000000000,
        0x0000000000000000,
        0x3ff0000000000001,
        0x4010000000000000,
        0x0000000000000000,
        0x3ff0000000000001,
        0x0000000000000000,
        0x4014000000000000,
        0xbff0000000000001,
        0x0000000000000000,
        0x0000000000000000,
        0x4018000000000000,
        0x0000000000000000,
        0x0000000000000000,
        0x0000000000000000,
        0x3ff0000000000000,
    ],
];
/// checksum() of rgb, depth, instance mask, dynamic mask of frame 0 with DISTORTION.
const DISTORTED_CHECKSUMS: [u64; 4] = [13116792, 11988544780082, 114605, 6030];
const WRITER_TEXT: &str = "# timestamp tx ty tz qx qy qz qw\n\
    1305031102.175304 1.500000000 -0.000000000 0.000000000 0.000000000 0.000000000 \
    1.000000000 0.000000000\n\
    2.500000 0.100000000 0.200000000 0.300000000 0.102597835 -0.205195670 0.307793506 \
    0.923380517\n\
    3.000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 0.000000000 \
    1.000000000\n";

const GOOD: &str = "fx: 525.0\nfy: 525.0\ncx: 319.5\ncy: 239.5\nwidth: 640\nheight: 480\n";

/// intrinsics.yaml texts and the error after "<path>" (`None`: accepted).
fn yaml_cases() -> Vec<(String, Option<&'static str>)> {
    let g = GOOD;
    vec![
        (
            "fx: 1\n".into(),
            Some(": missing key(s) fy, cx, cy, width, height"),
        ),
        (
            "- 1\n".into(),
            Some(": expected a mapping with keys fx, fy, cx, cy, width, height"),
        ),
        (
            format!("{g}zeta: 1\nalpha: 2\n"),
            Some(": unknown key(s) alpha, zeta"),
        ),
        (
            g.replace("fx: 525.0", "fx: '525'"),
            Some(": fx must be a number, got '525'"),
        ),
        (g.replace("fx: 525.0", "fx: 0525"), None),
        (
            g.replace("width: 640", "width: 640.0"),
            Some(": width must be an integer, got 640.0"),
        ),
        (
            g.replace("width: 640", "width: true"),
            Some(": width must be an integer, got True"),
        ),
        (
            g.replace("width: 640", "width: 0"),
            Some(": width must be a positive integer, got 0"),
        ),
        (
            g.replace("height: 480", "height: 40000"),
            Some(": height must be at most 32768 pixels, got 40000"),
        ),
        (
            g.replace("fx: 525.0", "fx: 0.5"),
            Some(": fx must be a positive finite number in [1, 1e+06] pixels, got 0.5"),
        ),
        (
            g.replace("fy: 525.0", "fy: .inf"),
            Some(": fy must be a positive finite number, got inf"),
        ),
        (
            g.replace("cx: 319.5", "cx: 700"),
            Some(": cx must lie inside the image, in [0, width = 640], got 700.0"),
        ),
        (
            format!("{g}depth_scale: 0.5\n"),
            Some(
                ": depth_scale must be a positive finite number in [1, 1e+06] PNG units per \
                 metre (TUM: 5000, millimetres: 1000), got 0.5",
            ),
        ),
        (
            format!("{g}distortion: [1, 2]\n"),
            Some(
                ": distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], got 2 entries: \
                 [1, 2]",
            ),
        ),
        (
            format!("{g}distortion: abc\n"),
            Some(
                ": distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], got not a list: \
                 'abc'",
            ),
        ),
        (
            format!("{g}distortion: [0, 0, x, 0, 0]\n"),
            Some(": distortion p1 must be a number, got 'x'"),
        ),
        (
            format!("{g}distortion: [0, 0, 0, .nan, 0]\n"),
            Some(": distortion p2 must be finite, got nan"),
        ),
        (format!("{g}distortion: [1, 2, 3, 4, 5]\n"), None),
    ]
}

/// groundtruth.txt texts and the error after "<path>" (`None`: accepted).
const TRAJECTORY_CASES: [(&str, Option<&str>); 7] = [
    (
        "1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n",
        Some(":2: expected 8 fields 'timestamp tx ty tz qx qy qz qw', got 7"),
    ),
    (
        "1 0 0 0 0 0 0 1\n\n2 0 0 0 0 0 0 1e-7\n",
        Some(":3: quaternion has zero length"),
    ),
    ("1 0 0 x 0 0 0 1\n", Some(":1: tz is not a number: 'x'")),
    ("1 0 0 0 0 0 0 inf\n", Some(":1: qw is not finite: 'inf'")),
    ("# nothing\n", Some(": no poses in trajectory file")),
    (
        "1 0 0 0 0 0 0 1\n2.0 \u{e9} 0 0 0 0 0 1\n",
        Some(":2: tx is not a number: '\u{e9}'"),
    ),
    ("1_0 0 0 0 0 0 0 1\n", None),
];

struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!(
            "dags_edge_parity_{name}_{}_{n}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).unwrap();
        Self(path)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn rgb_pixels(k: u32) -> Vec<u8> {
    let mut out = Vec::new();
    for v in 0..HEIGHT {
        for u in 0..WIDTH {
            out.extend([
                ((u * 16 + v + k * 3) % 256) as u8,
                ((u * 7 + v * 13) % 256) as u8,
                ((k * 40 + u * v) % 256) as u8,
            ]);
        }
    }
    out
}

fn depth_pixels(j: u32) -> Vec<u16> {
    let mut out = Vec::new();
    for v in 0..HEIGHT {
        for u in 0..WIDTH {
            let value = 1000 + u * 100 + v * 37 + j * 5;
            out.push(if (u + v + j).is_multiple_of(7) {
                0
            } else {
                value as u16
            });
        }
    }
    out
}

fn build(root: &Path, distorted: bool) -> PathBuf {
    for sub in ["rgb", "depth", "masks", "dynamic"] {
        std::fs::create_dir_all(root.join(sub)).unwrap();
    }
    std::fs::write(root.join("rgb.txt"), RGB_TXT).unwrap();
    std::fs::write(root.join("depth.txt"), DEPTH_TXT).unwrap();
    std::fs::write(root.join("groundtruth.txt"), GT_TXT).unwrap();
    let yaml = format!("{YAML}{}", if distorted { DISTORTION } else { "" });
    std::fs::write(root.join("intrinsics.yaml"), yaml).unwrap();
    for (k, stem) in STEMS.iter().enumerate() {
        let k = k as u32;
        let rgb = rgb_pixels(k);
        ImageBuffer::<Rgb<u8>, _>::from_raw(WIDTH, HEIGHT, rgb)
            .unwrap()
            .save(root.join(format!("rgb/{stem}.png")))
            .unwrap();
        ImageBuffer::from_fn(WIDTH, HEIGHT, |u, v| {
            Luma([(u / 4 + 10 * (v / 6) + k) as u16])
        })
        .save(root.join(format!("masks/{stem}.png")))
        .unwrap();
        ImageBuffer::from_fn(WIDTH, HEIGHT, |u, _| {
            Luma([if u + k > 8 { 255u8 } else { 0 }])
        })
        .save(root.join(format!("dynamic/{stem}.png")))
        .unwrap();
    }
    for (j, name) in ["a", "b", "c", "d", "e", "f"].iter().enumerate() {
        ImageBuffer::<Luma<u16>, _>::from_raw(WIDTH, HEIGHT, depth_pixels(j as u32))
            .unwrap()
            .save(root.join(format!("depth/{name}.png")))
            .unwrap();
    }
    root.to_path_buf()
}

/// sum((i + 1) * x[i]) over the values.
fn checksum<T: Copy>(values: &[T], as_u64: impl Fn(T) -> u64) -> u64 {
    values
        .iter()
        .enumerate()
        .map(|(i, &x)| (i as u64 + 1) * as_u64(x))
        .sum()
}

fn pose_bits(pose: &Matrix4<f64>) -> Vec<u64> {
    let mut bits = Vec::new();
    for r in 0..4 {
        for c in 0..4 {
            bits.push(pose[(r, c)].to_bits());
        }
    }
    bits
}

fn error_of(root: &Path) -> String {
    Sequence::open(root).unwrap_err().to_string()
}

#[test]
fn association_poses_and_lines() {
    let dir = Scratch::new("assoc");
    let seq = Sequence::open(&build(&dir.0.join("seq"), false)).unwrap();
    assert_eq!(seq.len(), 4);
    assert_eq!(seq.timestamps(), TIMESTAMPS);
    let names: Vec<String> = seq.frames.iter().map(|f| f.rgb_name()).collect();
    let expected: Vec<String> = TIMESTAMPS.iter().map(|t| format!("{t:.6}.png")).collect();
    assert_eq!(names, expected);
    let stems: Vec<String> = seq.frames.iter().map(|f| f.stem()).collect();
    let expected: Vec<String> = TIMESTAMPS.iter().map(|t| format!("{t:.6}")).collect();
    assert_eq!(stems, expected);
    let depth: Vec<String> = seq.frames.iter().map(|f| f.depth_name()).collect();
    assert_eq!(depth, DEPTH_NAMES);
    let lines: Vec<usize> = seq.frames.iter().map(|f| f.rgb_line).collect();
    assert_eq!(lines, RGB_LINES);
    let lines: Vec<usize> = seq.frames.iter().map(|f| f.depth_line).collect();
    assert_eq!(lines, DEPTH_LINES);
    for (frame, bits) in seq.frames.iter().zip(POSE_BITS) {
        assert_eq!(pose_bits(&frame.world_from_camera.unwrap()), bits);
    }
    assert!(seq.frames[3].world_from_camera.is_none());
    let gt = seq.groundtruth.as_ref().unwrap();
    assert_eq!(
        gt.timestamps,
        [9.99609375, 10.00390625, 10.03125, 10.0625, 10.2]
    );
    let p = gt.world_from_camera[3];
    assert_eq!([p[(0, 3)], p[(1, 3)], p[(2, 3)]], [4.0, 5.0, 6.0]);
}

#[test]
fn images() {
    let dir = Scratch::new("images");
    let seq = Sequence::open(&build(&dir.0.join("seq"), false)).unwrap();
    let k = Intrinsics::new(12.0, 11.0, 7.5, 5.5, 16, 12, 5000.0, None).unwrap();
    assert_eq!(seq.intrinsics, k);
    assert_eq!(seq.stored_intrinsics, k);
    assert!(seq.undistorter().is_none());
    for (index, (k, j)) in [(0, 0), (1, 2), (2, 3), (3, 4)].into_iter().enumerate() {
        assert_eq!(seq.rgb(index).unwrap(), rgb_pixels(k));
        let expected: Vec<f32> = depth_pixels(j)
            .iter()
            .map(|&v| (f64::from(v) / 5000.0) as f32)
            .collect();
        assert_eq!(seq.depth(index).unwrap(), expected);
    }
    assert_eq!(seq.depth(0).unwrap()[1], (1100.0f64 / 5000.0) as f32);
    assert_eq!(seq.instance_mask(0).unwrap().unwrap()[11 * 16 + 15], 13);
    let dynamic = seq.dynamic_mask(1).unwrap().unwrap();
    let row: Vec<bool> = (0..16).map(|u| u + 1 > 8).collect();
    assert_eq!(&dynamic[..16], row.as_slice());
    assert!(seq.static_rgb(0).unwrap().is_none());
    assert!(seq.depth_clean(0).unwrap().is_none());
    assert!(seq.rgb(4).is_err());
}

#[test]
fn distorted() {
    let dir = Scratch::new("distorted");
    let seq = Sequence::open(&build(&dir.0.join("seq"), true)).unwrap();
    assert_eq!(seq.intrinsics.distortion, None);
    assert_eq!(
        seq.stored_intrinsics.distortion,
        Some([0.4, 0.1, 0.01, -0.02, 0.05])
    );
    assert_eq!(seq.intrinsics, seq.stored_intrinsics.undistorted());
    let rgb = seq.rgb(0).unwrap();
    let depth = seq.depth(0).unwrap();
    let ids = seq.instance_mask(0).unwrap().unwrap();
    let dynamic = seq.dynamic_mask(0).unwrap().unwrap();
    let sums = [
        checksum(&rgb, u64::from),
        checksum(&depth, |d| u64::from(d.to_bits())),
        checksum(&ids, u64::from),
        checksum(&dynamic, u64::from),
    ];
    assert_eq!(sums, DISTORTED_CHECKSUMS);
    // The same as the engine's remap built from the stored camera, applied to the stored files.
    let camera = PinholeCamera::new(12.0, 11.0, 7.5, 5.5, 16, 12).unwrap();
    let model = BrownConrady::new([0.4, 0.1, 0.01, -0.02, 0.05]).unwrap();
    let map = UndistortMap::new(&camera, model).unwrap();
    let frame = &seq.frames[0];
    let raw = read_rgb(&frame.rgb_path, Some((16, 12))).unwrap();
    assert_ne!(raw, rgb);
    assert_eq!(map.remap_colour(&raw, 3).unwrap(), rgb);
    let raw = read_depth(&frame.depth_path, &seq.stored_intrinsics).unwrap();
    assert_eq!(map.remap_depth(&raw).unwrap(), depth);
    let mask_path = seq.path.join(format!("masks/{}.png", frame.stem()));
    let raw = read_instance_mask(&mask_path, Some((16, 12))).unwrap();
    assert_eq!(map.remap_labels(&raw).unwrap(), ids);
    assert_eq!(seq.undistort_labels(raw).unwrap(), ids);
}

#[test]
fn folder_name_calibration() {
    let dir = Scratch::new("fr1");
    let root = build(&dir.0.join("rgbd_dataset_freiburg1_edge"), false);
    std::fs::remove_file(root.join("intrinsics.yaml")).unwrap();
    let seq = Sequence::open(&root).unwrap();
    assert_eq!(
        seq.intrinsics,
        Intrinsics::new(517.3, 516.5, 318.6, 255.3, 640, 480, 5000.0, None).unwrap()
    );
    assert_eq!(
        seq.stored_intrinsics.distortion,
        Some([0.2624, -0.9531, -0.0054, 0.0026, 1.1633])
    );
    let r = root.display();
    assert_eq!(
        seq.rgb(0).unwrap_err().to_string(),
        format!(
            "{r}/rgb/10.000000.png: image is 16x12 but the intrinsics say 640x480 (listed at \
             {r}/rgb.txt:3)"
        )
    );
}

#[test]
fn open_errors() {
    let dir = Scratch::new("open_errors");
    let root = build(&dir.0.join("seq"), false);
    let r = root.display();
    let none = dir.0.join("none");
    assert_eq!(
        error_of(&none),
        format!("{}: sequence folder not found", none.display())
    );
    std::fs::write(root.join("rgb.txt"), "# x\n\n10.0 rgb/missing.png\n").unwrap();
    assert_eq!(
        error_of(&root),
        format!("{r}/rgb.txt:3: listed image {r}/rgb/missing.png not found")
    );
    std::fs::write(root.join("rgb.txt"), "10.0 rgb\n").unwrap();
    assert_eq!(
        error_of(&root),
        format!("{r}/rgb.txt:1: listed image {r}/rgb is not a file")
    );
    std::fs::write(root.join("rgb.txt"), "# only comments\n").unwrap();
    assert_eq!(error_of(&root), format!("{r}/rgb.txt: lists no images"));
    std::fs::write(root.join("rgb.txt"), RGB_TXT).unwrap();
    std::fs::write(
        root.join("depth.txt"),
        "9.9921875 depth/a.png\n\n9.9921875 depth/b.png\n",
    )
    .unwrap();
    assert_eq!(
        error_of(&root),
        format!("{r}/depth.txt:3: timestamp 9.9921875 repeats line 1")
    );
    std::fs::write(root.join("depth.txt"), "20.0 depth/a.png\n").unwrap();
    assert_eq!(
        error_of(&root),
        format!("{r}: no colour image of rgb.txt has a depth image of depth.txt within 0.02 s")
    );
    std::fs::write(root.join("depth.txt"), DEPTH_TXT).unwrap();
    std::fs::remove_file(root.join("intrinsics.yaml")).unwrap();
    assert_eq!(
        error_of(&root),
        format!(
            "{r}: cannot tell the camera: add intrinsics.yaml (fx fy cx cy width height \
             depth_scale) or name the folder rgbd_dataset_freiburg{{1,2,3}}_* / rgbd_bonn_*"
        )
    );
}

#[test]
fn image_errors_name_the_list_line() {
    let dir = Scratch::new("image_errors");
    let root = build(&dir.0.join("seq"), false);
    let r = root.display();
    std::fs::write(root.join("depth/a.png"), b"not a png").unwrap();
    ImageBuffer::from_fn(WIDTH - 1, HEIGHT, |_, _| Rgb([0u8, 0, 0]))
        .save(root.join("rgb/10.033300.png"))
        .unwrap();
    let seq = Sequence::open(&root).unwrap();
    assert_eq!(
        seq.depth(0).unwrap_err().to_string(),
        format!(
            "{r}/depth/a.png: unreadable image (not a valid PNG/JPEG file) (listed at \
             {r}/depth.txt:2)"
        )
    );
    assert_eq!(
        seq.rgb(1).unwrap_err().to_string(),
        format!(
            "{r}/rgb/10.033300.png: image is 15x12 but the intrinsics say 16x12 (listed at \
             {r}/rgb.txt:4)"
        )
    );
}

#[test]
fn yaml_messages() {
    let dir = Scratch::new("yaml");
    let path = dir.0.join("intrinsics.yaml");
    for (text, expected) in yaml_cases() {
        std::fs::write(&path, &text).unwrap();
        let result = Intrinsics::from_yaml(&path);
        match expected {
            None => assert!(result.is_ok(), "{text}: {result:?}"),
            Some(e) => assert_eq!(
                result.unwrap_err().to_string(),
                format!("{}{e}", path.display()),
                "{text}"
            ),
        }
    }
}

#[test]
fn trajectory_messages() {
    let dir = Scratch::new("trajectory");
    let path = dir.0.join("groundtruth.txt");
    for (text, expected) in TRAJECTORY_CASES {
        std::fs::write(&path, text).unwrap();
        let result = read_trajectory(&path);
        match expected {
            None => assert!(result.is_ok(), "{text}: {result:?}"),
            Some(e) => assert_eq!(
                result.unwrap_err().to_string(),
                format!("{}{e}", path.display()),
                "{text}"
            ),
        }
    }
}

#[test]
fn writer_bytes() {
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
    let poses = [p0, p1, Matrix4::identity()];
    assert_eq!(format_trajectory(&stamps, &poses).unwrap(), WRITER_TEXT);
    let dir = Scratch::new("writer");
    let path = dir.0.join("trajectory.txt");
    dags_cli::dataset::write_trajectory(&path, &stamps, &poses).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), WRITER_TEXT.as_bytes());
    let back = read_trajectory(&path).unwrap();
    assert_eq!(back.timestamps, [2.5, 3.0, 1305031102.175304]);
}
