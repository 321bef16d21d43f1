//! Sanity checks on model outputs, with the Python side's rules and messages
//! (`onnx_runtime.check_finite`, `check_unit_scores`, `check_probe_detections`,
//! `check_probe_boxes`): no NaN/inf, probabilities in [0, 1] (rounding slack 1e-5), and on
//! the plain grey probe frame (almost) no confident anchor and boxes within one input size of
//! the input.

use std::path::Path;

use crate::error::{EdgeError, EdgeResult};

/// Rounding slack on probability outputs (float sigmoid, int8 dequantisation).
pub const SCORE_TOLERANCE: f64 = 1e-5;
/// At most this share of anchors may score above 0.5 on the grey probe (real models: none).
pub const PROBE_MAX_CONFIDENT_SHARE: f64 = 0.01;

/// Python's `{:.6g}` for the numbers in messages.
pub fn g6(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let exp = v.abs().log10().floor() as i32;
    if !(-4..6).contains(&exp) {
        let s = format!("{v:.5e}");
        // 1.23450e3 -> 1.2345e+03
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = m.trim_end_matches('0').trim_end_matches('.');
        let e: i32 = e.parse().unwrap_or(0);
        return format!("{m}e{}{:02}", if e < 0 { '-' } else { '+' }, e.abs());
    }
    let decimals = (5 - exp).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// ModelError when `values` hold NaN or inf.
pub fn check_finite(
    path: &Path,
    family: &str,
    name: &str,
    values: &[f32],
    when: &str,
) -> EdgeResult<()> {
    let bad = values.iter().filter(|v| !v.is_finite()).count();
    if bad > 0 {
        return Err(EdgeError::model(
            path,
            format!("{family} model gave {bad} non-finite values (NaN/inf) in {name} {when}"),
        ));
    }
    Ok(())
}

/// Scores must be probabilities: ModelError naming the range found otherwise.
pub fn check_unit_scores(
    path: &Path,
    family: &str,
    what: &str,
    scores: impl Iterator<Item = f64>,
    when: &str,
) -> EdgeResult<()> {
    let (mut lo, mut hi, mut any) = (f64::INFINITY, f64::NEG_INFINITY, false);
    for s in scores {
        lo = lo.min(s);
        hi = hi.max(s);
        any = true;
    }
    if any && (lo < -SCORE_TOLERANCE || hi > 1.0 + SCORE_TOLERANCE) {
        return Err(EdgeError::model(
            path,
            format!(
                "{family} model expects {what} in [0, 1], got values in [{}, {}] {when}",
                g6(lo),
                g6(hi)
            ),
        ));
    }
    Ok(())
}

/// On the neutral grey probe a real detector sees (almost) nothing.
pub fn check_probe_detections(path: &Path, family: &str, confidence: &[f64]) -> EdgeResult<()> {
    let confident = confidence.iter().filter(|&&c| c > 0.5).count();
    if confident as f64 > PROBE_MAX_CONFIDENT_SHARE * confidence.len().max(1) as f64 {
        return Err(EdgeError::model(
            path,
            format!(
                "{family} model expects (almost) no detections on a plain grey probe image, got \
                 {confident} of {} anchors scoring above 0.5 (outputs that do not depend on the image?)",
                confidence.len()
            ),
        ));
    }
    Ok(())
}

/// Probe boxes (input pixels, `x1 y1 x2 y2`) must be ordered and lie within one input size of
/// the `width` × `height` input.
pub fn check_probe_boxes(
    path: &Path,
    family: &str,
    xyxy: &[[f64; 4]],
    width: usize,
    height: usize,
) -> EdgeResult<()> {
    let (w, h) = (width as f64, height as f64);
    let (low_x, high_x, low_y, high_y) = (-w, 2.0 * w, -h, 2.0 * h);
    let outside = |b: &[f64; 4]| {
        b[0].min(b[2]) < low_x
            || b[0].max(b[2]) > high_x
            || b[1].min(b[3]) < low_y
            || b[1].max(b[3]) > high_y
            || b[2] - b[0] < 0.0
            || b[3] - b[1] < 0.0
    };
    let bad: Vec<&[f64; 4]> = xyxy.iter().filter(|b| outside(b)).collect();
    if let Some(first) = bad.first() {
        let coords: Vec<String> = first.iter().map(|&v| g6(v)).collect();
        return Err(EdgeError::model(
            path,
            format!(
                "{family} model expects boxes within [{}, {}] x [{}, {}] pixels of its {width}x{height} \
                 input on a plain grey probe image, got {} outside, e.g. x1 y1 x2 y2 = ({})",
                -(width as i64),
                2 * width,
                -(height as i64),
                2 * height,
                bad.len(),
                coords.join(", ")
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn g6_formats_like_python() {
        assert_eq!(g6(1.0), "1");
        assert_eq!(g6(0.5), "0.5");
        assert_eq!(g6(123.456789), "123.457");
        assert_eq!(g6(-2.5), "-2.5");
        assert_eq!(g6(1234567.0), "1.23457e+06");
        assert_eq!(g6(0.00001234), "1.234e-05");
    }

    #[test]
    fn checks_reject_what_python_rejects() {
        let p = Path::new("m.onnx");
        assert!(check_finite(p, "F", "out", &[1.0, f32::NAN], "on a frame").is_err());
        assert!(check_finite(p, "F", "out", &[1.0, 2.0], "on a frame").is_ok());
        assert!(check_unit_scores(p, "F", "s", [0.0, 1.000001].into_iter(), "w").is_ok());
        let e = check_unit_scores(p, "F", "s", [-3.0, 0.5].into_iter(), "w")
            .unwrap_err()
            .to_string();
        assert!(e.contains("[-3, 0.5]"), "{e}");
        assert!(check_probe_detections(p, "F", &[0.9; 2]).is_err());
        assert!(check_probe_detections(p, "F", &[0.1; 200]).is_ok());
        assert!(check_probe_boxes(p, "F", &[[0.0, 0.0, 10.0, 10.0]], 32, 32).is_ok());
        assert!(check_probe_boxes(p, "F", &[[10.0, 0.0, 0.0, 10.0]], 32, 32).is_err());
        assert!(check_probe_boxes(p, "F", &[[0.0, 0.0, 70.0, 10.0]], 32, 32).is_err());
    }
}
