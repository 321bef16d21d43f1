//! Pinhole intrinsics of an RGB-D sequence (`dags_slam.datasets.intrinsics`): validation with
//! the same messages, `intrinsics.yaml` (keys `fx fy cx cy width height`, optional `depth_scale`
//! (default 5000) and `distortion: [k1, k2, p1, p2, k3]`), and the published calibrations the
//! folder name selects: TUM RGB-D freiburg1/2/3 (`rgbd_dataset_freiburg{1,2,3}_*`, 640×480, depth
//! factor 5000; fr1 and fr2 with distortion, fr3 already undistorted) and BONN RGB-D Dynamic
//! (`rgbd_bonn_*`). [`Intrinsics::undistorted`] is the camera of undistorted images: the same K,
//! no distortion.
//!
//! Accepted values: fx, fy finite in [1, 1e6] px; 0 ≤ cx ≤ width, 0 ≤ cy ≤ height; width and
//! height integers in [1, 32768]; depth_scale (PNG units per metre) finite in [1, 1e6];
//! distortion exactly five finite numbers.

use std::path::Path;

use nalgebra::Matrix3;

use super::pyfmt::{float_repr, strerror};
use super::yaml::{loads, PyValue};
use crate::error::{EdgeError, EdgeResult};

/// Largest accepted width or height (pixels).
pub const MAX_IMAGE_SIDE: i128 = 32768;

const REQUIRED_KEYS: [&str; 6] = ["fx", "fy", "cx", "cy", "width", "height"];
const DISTORTION_NAMES: [&str; 5] = ["k1", "k2", "p1", "p2", "k3"];

type Calibration = (f64, f64, f64, f64, Option<[f64; 5]>);

const TUM: [Calibration; 3] = [
    (
        517.3,
        516.5,
        318.6,
        255.3,
        Some([0.2624, -0.9531, -0.0054, 0.0026, 1.1633]),
    ),
    (
        520.9,
        521.0,
        325.1,
        249.7,
        Some([0.2312, -0.7849, -0.0033, -0.0001, 0.9172]),
    ),
    (535.4, 539.2, 320.1, 247.6, None),
];

const BONN: Calibration = (
    542.822841,
    542.576870,
    315.593520,
    237.756098,
    Some([0.039903, -0.099343, -0.000730, -0.000144, 0.000000]),
);

/// Pinhole intrinsics (pixels), image size, depth PNG factor and optional Brown–Conrady
/// distortion `(k1, k2, p1, p2, k3)` (`None`: undistorted images).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
    /// PNG value of one metre (TUM/BONN: 5000).
    pub depth_scale: f64,
    pub distortion: Option<[f64; 5]>,
}

fn invalid(reason: String) -> EdgeError {
    EdgeError::invalid("intrinsics", reason)
}

/// Python's repr of the distortion tuple.
fn tuple_repr(values: &[f64; 5]) -> String {
    let inner: Vec<String> = values.iter().map(|v| float_repr(*v)).collect();
    format!("({})", inner.join(", "))
}

/// `Intrinsics.__post_init__`: the checks in Python's order, messages without the
/// `intrinsics: ` prefix.
#[allow(clippy::too_many_arguments)]
fn validate(
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    width: i128,
    height: i128,
    depth_scale: f64,
    distortion: Option<[f64; 5]>,
) -> Result<Intrinsics, String> {
    for (name, value) in [
        ("fx", fx),
        ("fy", fy),
        ("depth_scale", depth_scale),
        ("cx", cx),
        ("cy", cy),
    ] {
        if !value.is_finite() {
            let kind = if name == "cx" || name == "cy" {
                "a finite number"
            } else {
                "a positive finite number"
            };
            return Err(format!("{name} must be {kind}, got {}", float_repr(value)));
        }
    }
    for (name, value) in [("width", width), ("height", height)] {
        if value <= 0 {
            return Err(format!("{name} must be a positive integer, got {value}"));
        }
        if value > MAX_IMAGE_SIDE {
            return Err(format!(
                "{name} must be at most {MAX_IMAGE_SIDE} pixels, got {value}"
            ));
        }
    }
    for (name, value) in [("fx", fx), ("fy", fy)] {
        if !(1.0..=1.0e6).contains(&value) {
            return Err(format!(
                "{name} must be a positive finite number in [1, 1e+06] pixels, got {}",
                float_repr(value)
            ));
        }
    }
    if !(1.0..=1.0e6).contains(&depth_scale) {
        return Err(format!(
            "depth_scale must be a positive finite number in [1, 1e+06] PNG units per metre \
             (TUM: 5000, millimetres: 1000), got {}",
            float_repr(depth_scale)
        ));
    }
    for (name, value, side, size) in [("cx", cx, "width", width), ("cy", cy, "height", height)] {
        if !(0.0..=size as f64).contains(&value) {
            return Err(format!(
                "{name} must lie inside the image, in [0, {side} = {size}], got {}",
                float_repr(value)
            ));
        }
    }
    if let Some(d) = distortion {
        if !d.iter().all(|v| v.is_finite()) {
            return Err(format!(
                "distortion must be 5 finite numbers [k1, k2, p1, p2, k3], got {}",
                tuple_repr(&d)
            ));
        }
    }
    Ok(Intrinsics {
        fx,
        fy,
        cx,
        cy,
        // Both are in [1, 32768] here.
        width: width as u32,
        height: height as u32,
        depth_scale,
        distortion,
    })
}

impl Intrinsics {
    /// Validated intrinsics; errors read `intrinsics: <field> must ...` as in Python.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: u32,
        height: u32,
        depth_scale: f64,
        distortion: Option<[f64; 5]>,
    ) -> EdgeResult<Self> {
        validate(
            fx,
            fy,
            cx,
            cy,
            i128::from(width),
            i128::from(height),
            depth_scale,
            distortion,
        )
        .map_err(invalid)
    }

    /// True when `distortion` has a non-zero coefficient (the images need undistorting).
    pub fn is_distorted(&self) -> bool {
        self.distortion.is_some_and(|d| d.iter().any(|&v| v != 0.0))
    }

    /// The camera of the undistorted images: the same K, size and depth scale, no distortion.
    pub fn undistorted(&self) -> Self {
        Self {
            distortion: None,
            ..*self
        }
    }

    /// The camera matrix [fx 0 cx; 0 fy cy; 0 0 1].
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    fn from_calibration(c: Calibration) -> Self {
        let (fx, fy, cx, cy, distortion) = c;
        Self {
            fx,
            fy,
            cx,
            cy,
            width: 640,
            height: 480,
            depth_scale: 5000.0,
            distortion,
        }
    }

    /// The published calibration of TUM RGB-D freiburg1, 2 or 3 (640×480, factor 5000).
    pub fn for_tum(freiburg_id: u32) -> EdgeResult<Self> {
        match freiburg_id {
            1..=3 => Ok(Self::from_calibration(TUM[freiburg_id as usize - 1])),
            _ => Err(EdgeError::invalid(
                "intrinsics",
                format!("unknown TUM camera freiburg{freiburg_id} (expected 1, 2 or 3)"),
            )),
        }
    }

    /// The published calibration of the BONN RGB-D Dynamic Dataset (640×480, factor 5000).
    pub fn for_bonn() -> Self {
        Self::from_calibration(BONN)
    }

    /// The calibration a TUM (`rgbd_dataset_freiburgN_*`) or BONN (`rgbd_bonn_*`) folder name
    /// implies, or `None` (Python's `^...(_|$)`, where `$` also matches before a final newline).
    pub fn from_folder_name(name: &str) -> Option<Self> {
        let ends = |rest: &str| rest.is_empty() || rest == "\n" || rest.starts_with('_');
        if let Some(rest) = name.strip_prefix("rgbd_dataset_freiburg") {
            let mut chars = rest.chars();
            if let Some(digit @ '1'..='3') = chars.next() {
                if ends(chars.as_str()) {
                    return Some(Self::from_calibration(TUM[(digit as u8 - b'1') as usize]));
                }
            }
        }
        match name.strip_prefix("rgbd_bonn") {
            Some(rest) if ends(rest) => Some(Self::for_bonn()),
            _ => None,
        }
    }

    /// Reads `intrinsics.yaml`; errors name the file and the offending key.
    pub fn from_yaml(path: &Path) -> EdgeResult<Self> {
        let fail = |reason: String| EdgeError::file(path, reason);
        let text = std::fs::read_to_string(path).map_err(|err| {
            let reason = if err.kind() == std::io::ErrorKind::InvalidData {
                "not UTF-8 text".to_string()
            } else {
                strerror(&err)
            };
            fail(format!("cannot read intrinsics file ({reason})"))
        })?;
        let data = loads(&text).map_err(|err| {
            let at = err.line.map_or(String::new(), |l| format!(":{l}"));
            EdgeError::file(
                format!("{}{at}", path.display()),
                format!("invalid YAML ({})", err.problem),
            )
        })?;
        let PyValue::Map(pairs) = &data else {
            return Err(fail(format!(
                "expected a mapping with keys {}",
                REQUIRED_KEYS.join(", ")
            )));
        };
        let missing: Vec<&str> = REQUIRED_KEYS
            .iter()
            .copied()
            .filter(|k| data.get(k).is_none())
            .collect();
        if !missing.is_empty() {
            return Err(fail(format!("missing key(s) {}", missing.join(", "))));
        }
        let known = |k: &PyValue| {
            matches!(k, PyValue::Str(s)
                if REQUIRED_KEYS.contains(&s.as_str()) || s == "depth_scale" || s == "distortion")
        };
        let mut unknown: Vec<String> = pairs
            .iter()
            .filter(|(k, _)| !known(k))
            .map(|(k, _)| k.py_str())
            .collect();
        if !unknown.is_empty() {
            unknown.sort();
            return Err(fail(format!("unknown key(s) {}", unknown.join(", "))));
        }
        let value = |key: &str| data.get(key).cloned().unwrap_or(PyValue::None);
        let number = |key: &str| -> EdgeResult<f64> {
            match value(key) {
                PyValue::Int(v) => Ok(v as f64),
                PyValue::Float(v) => Ok(v),
                other => Err(fail(format!(
                    "{key} must be a number, got {}",
                    other.repr()
                ))),
            }
        };
        let integer = |key: &str| -> EdgeResult<i128> {
            match value(key) {
                PyValue::Int(v) => Ok(v),
                other => Err(fail(format!(
                    "{key} must be an integer, got {}",
                    other.repr()
                ))),
            }
        };
        let distortion = match value("distortion") {
            PyValue::None => None,
            PyValue::List(items) if items.len() == 5 => {
                let mut d = [0.0; 5];
                for ((slot, name), item) in d.iter_mut().zip(DISTORTION_NAMES).zip(&items) {
                    let v = match item {
                        PyValue::Int(v) => *v as f64,
                        PyValue::Float(v) => *v,
                        other => {
                            return Err(fail(format!(
                                "distortion {name} must be a number, got {}",
                                other.repr()
                            )))
                        }
                    };
                    if !v.is_finite() {
                        return Err(fail(format!(
                            "distortion {name} must be finite, got {}",
                            item.repr()
                        )));
                    }
                    *slot = v;
                }
                Some(d)
            }
            other => {
                let count = match &other {
                    PyValue::List(items) => format!("{} entries", items.len()),
                    _ => "not a list".to_string(),
                };
                return Err(fail(format!(
                    "distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], got {count}: {}",
                    other.repr()
                )));
            }
        };
        let depth_scale = if data.get("depth_scale").is_some() {
            number("depth_scale")?
        } else {
            5000.0
        };
        let (fx, fy, cx, cy) = (number("fx")?, number("fy")?, number("cx")?, number("cy")?);
        let (width, height) = (integer("width")?, integer("height")?);
        validate(fx, fy, cx, cy, width, height, depth_scale, distortion).map_err(fail)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testdir::TestDir;

    const GOOD: &str = "fx: 525.0\nfy: 525.0\ncx: 319.5\ncy: 239.5\nwidth: 640\nheight: 480\n";

    fn yaml_error(dir: &TestDir, text: &str) -> String {
        let path = dir.write("intrinsics.yaml", text);
        let err = Intrinsics::from_yaml(&path).unwrap_err().to_string();
        let prefix = format!("{}", path.display());
        err.strip_prefix(&prefix).unwrap().to_string()
    }

    #[test]
    fn reads_yaml_with_defaults_and_distortion() {
        let dir = TestDir::new("intr_ok");
        let path = dir.write("intrinsics.yaml", GOOD);
        let k = Intrinsics::from_yaml(&path).unwrap();
        assert_eq!(
            k,
            Intrinsics::new(525.0, 525.0, 319.5, 239.5, 640, 480, 5000.0, None).unwrap()
        );
        assert!(!k.is_distorted());
        let path = dir.write(
            "intrinsics.yaml",
            &format!("{GOOD}depth_scale: 1000\ndistortion: [0.1, -0.2, 0, 0.001, 0.0]\n"),
        );
        let k = Intrinsics::from_yaml(&path).unwrap();
        assert_eq!(k.depth_scale, 1000.0);
        assert_eq!(k.distortion, Some([0.1, -0.2, 0.0, 0.001, 0.0]));
        assert!(k.is_distorted());
        assert_eq!(k.undistorted().distortion, None);
        assert_eq!(k.undistorted().fx, k.fx);
        let path = dir.write(
            "intrinsics.yaml",
            &format!("{GOOD}distortion: [0, 0, 0, 0, 0]\n"),
        );
        assert!(!Intrinsics::from_yaml(&path).unwrap().is_distorted());
    }

    #[test]
    fn yaml_errors_name_file_and_key() {
        // Messages as dags_slam.datasets.Intrinsics.from_yaml words them.
        let dir = TestDir::new("intr_bad");
        assert_eq!(
            yaml_error(&dir, "fx: 1\n"),
            ": missing key(s) fy, cx, cy, width, height"
        );
        assert_eq!(
            yaml_error(&dir, "- 1\n"),
            ": expected a mapping with keys fx, fy, cx, cy, width, height"
        );
        assert_eq!(
            yaml_error(&dir, &format!("{GOOD}zeta: 1\nalpha: 2\n")),
            ": unknown key(s) alpha, zeta"
        );
        assert_eq!(
            yaml_error(&dir, &GOOD.replace("fx: 525.0", "fx: '525'")),
            ": fx must be a number, got '525'"
        );
        assert_eq!(
            yaml_error(&dir, &GOOD.replace("width: 640", "width: 640.0")),
            ": width must be an integer, got 640.0"
        );
        assert_eq!(
            yaml_error(&dir, &GOOD.replace("width: 640", "width: true")),
            ": width must be an integer, got True"
        );
        assert_eq!(
            yaml_error(&dir, &GOOD.replace("width: 640", "width: 0")),
            ": width must be a positive integer, got 0"
        );
        assert_eq!(
            yaml_error(&dir, &GOOD.replace("height: 480", "height: 40000")),
            ": height must be at most 32768 pixels, got 40000"
        );
        assert_eq!(
            yaml_error(&dir, &GOOD.replace("fx: 525.0", "fx: 0.5")),
            ": fx must be a positive finite number in [1, 1e+06] pixels, got 0.5"
        );
        assert_eq!(
            yaml_error(&dir, &GOOD.replace("fy: 525.0", "fy: .inf")),
            ": fy must be a positive finite number, got inf"
        );
        assert_eq!(
            yaml_error(&dir, &GOOD.replace("cx: 319.5", "cx: 700")),
            ": cx must lie inside the image, in [0, width = 640], got 700.0"
        );
        assert_eq!(
            yaml_error(&dir, &format!("{GOOD}depth_scale: 0.5\n")),
            ": depth_scale must be a positive finite number in [1, 1e+06] PNG units per metre \
             (TUM: 5000, millimetres: 1000), got 0.5"
        );
        assert_eq!(
            yaml_error(&dir, &format!("{GOOD}distortion: [1, 2]\n")),
            ": distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], got 2 entries: [1, 2]"
        );
        assert_eq!(
            yaml_error(&dir, &format!("{GOOD}distortion: abc\n")),
            ": distortion must be a list of 5 numbers [k1, k2, p1, p2, k3], got not a list: 'abc'"
        );
        assert_eq!(
            yaml_error(&dir, &format!("{GOOD}distortion: [0, 0, x, 0, 0]\n")),
            ": distortion p1 must be a number, got 'x'"
        );
        assert_eq!(
            yaml_error(&dir, &format!("{GOOD}distortion: [0, 0, 0, .nan, 0]\n")),
            ": distortion p2 must be finite, got nan"
        );
        let err = yaml_error(&dir, "fx: [1, 2\nfy: 3\n");
        assert!(err.starts_with(":"), "{err}");
        assert!(err.contains(": invalid YAML ("), "{err}");
        let missing = dir.path().join("none.yaml");
        assert_eq!(
            Intrinsics::from_yaml(&missing).unwrap_err().to_string(),
            format!(
                "{}: cannot read intrinsics file (No such file or directory)",
                missing.display()
            )
        );
    }

    #[test]
    fn constructor_messages() {
        let err = Intrinsics::new(525.0, 525.0, -1.0, 240.0, 640, 480, 5000.0, None)
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "intrinsics: cx must lie inside the image, in [0, width = 640], got -1.0"
        );
        let err = Intrinsics::new(
            525.0,
            525.0,
            320.0,
            240.0,
            640,
            480,
            5000.0,
            Some([0.0, f64::NAN, 0.0, 0.0, 1e-5]),
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            err,
            "intrinsics: distortion must be 5 finite numbers [k1, k2, p1, p2, k3], got \
             (0.0, nan, 0.0, 0.0, 1e-05)"
        );
    }

    #[test]
    fn folder_names() {
        let fr1 = Intrinsics::from_folder_name("rgbd_dataset_freiburg1_xyz").unwrap();
        assert_eq!(
            (fr1.fx, fr1.fy, fr1.cx, fr1.cy),
            (517.3, 516.5, 318.6, 255.3)
        );
        assert_eq!(
            fr1.distortion,
            Some([0.2624, -0.9531, -0.0054, 0.0026, 1.1633])
        );
        assert_eq!((fr1.width, fr1.height, fr1.depth_scale), (640, 480, 5000.0));
        let fr2 = Intrinsics::from_folder_name("rgbd_dataset_freiburg2").unwrap();
        assert_eq!(
            fr2.distortion,
            Some([0.2312, -0.7849, -0.0033, -0.0001, 0.9172])
        );
        let fr3 = Intrinsics::from_folder_name("rgbd_dataset_freiburg3_walking_xyz").unwrap();
        assert_eq!(
            (fr3.fx, fr3.fy, fr3.cx, fr3.cy),
            (535.4, 539.2, 320.1, 247.6)
        );
        assert!(!fr3.is_distorted());
        let bonn = Intrinsics::from_folder_name("rgbd_bonn_balloon").unwrap();
        assert_eq!(bonn.fx, 542.822841);
        assert!(bonn.is_distorted());
        assert!(Intrinsics::from_folder_name("rgbd_dataset_freiburg4_x").is_none());
        assert!(Intrinsics::from_folder_name("rgbd_dataset_freiburg3x").is_none());
        assert!(Intrinsics::from_folder_name("rgbd_bonnx").is_none());
        assert!(Intrinsics::from_folder_name("my_rgbd_bonn").is_none());
        assert!(Intrinsics::for_tum(4).is_err());
    }
}
