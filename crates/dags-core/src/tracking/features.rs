//! ORB features on an 8-level image pyramid (SPEC, Tracking: 8 levels, factor 1.2, ~1200
//! features, spread over the image).
//!
//! The detector is `kornia-imgproc`'s maintained ORB (FAST-9 with Harris scoring, intensity
//! centroid orientation, rotated BRIEF, ORB-SLAM-style quadtree distribution per level), used
//! instead of a hand-written one: it has the rotation-aware descriptor imageproc lacks, the
//! pyramid and grid distribution SPEC asks for, an Apache-2.0 licence, and it compiles in
//! about a minute on two cores (numbers in `docs/tracking.md`). This module only converts our
//! RGB images to grey, validates input and keeps the result in plain arrays.

use kornia_image::{Image, ImageSize};
use kornia_imgproc::features::OrbDetector;

use super::config::{check_count, check_in, check_positive, FieldError};
use crate::error::{CoreError, CoreResult};

/// A 256-bit rBRIEF descriptor.
pub type Descriptor = [u8; 32];

/// ORB extractor settings (defaults: SPEC, Tracking).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrbConfig {
    /// Number of features to keep over all levels (SPEC: ~1200).
    pub n_features: usize,
    /// Number of pyramid levels (SPEC: 8).
    pub n_levels: usize,
    /// Scale factor between levels (SPEC: 1.2).
    pub scale_factor: f32,
    /// FAST threshold tried first, intensity units out of 255 (ORB-SLAM default 20).
    pub ini_fast_threshold: f32,
    /// FAST threshold used where the first finds too little, out of 255 (ORB-SLAM default 7).
    pub min_fast_threshold: f32,
}

impl Default for OrbConfig {
    fn default() -> Self {
        Self {
            n_features: 1200,
            n_levels: 8,
            scale_factor: 1.2,
            ini_fast_threshold: 20.0,
            min_fast_threshold: 7.0,
        }
    }
}

impl OrbConfig {
    /// Checks ranges; names the offending field (`tracking config field `orb.n_levels``).
    pub fn validate(&self) -> CoreResult<()> {
        self.check().map_err(FieldError::into_core)
    }

    pub(crate) fn check(&self) -> Result<(), FieldError> {
        check_count("orb.n_features", self.n_features, 1, 100_000)?;
        check_count("orb.n_levels", self.n_levels, 1, 16)?;
        let scale = f64::from(self.scale_factor);
        check_in("orb.scale_factor", scale, 1.0, 4.0)?;
        if scale <= 1.0 || scale >= 4.0 {
            return Err(FieldError {
                field: "orb.scale_factor".into(),
                reason: format!("{scale} is outside (1, 4)"),
            });
        }
        check_positive(
            "orb.min_fast_threshold",
            f64::from(self.min_fast_threshold),
            255.0,
        )?;
        check_in(
            "orb.ini_fast_threshold",
            f64::from(self.ini_fast_threshold),
            f64::from(self.min_fast_threshold),
            255.0,
        )
    }

    /// Scale of pyramid level `octave` relative to level 0 (`scale_factor^octave`).
    pub fn level_scale(&self, octave: u8) -> f64 {
        (self.scale_factor as f64).powi(octave as i32)
    }
}

/// Features of one image: parallel arrays, keypoints in level-0 pixel coordinates.
#[derive(Debug, Clone, Default)]
pub struct Features {
    /// Keypoint (u, v) in full-resolution pixels.
    pub keypoints: Vec<[f32; 2]>,
    /// Orientation (radians).
    pub angles: Vec<f32>,
    /// Pyramid level the keypoint was detected at.
    pub octaves: Vec<u8>,
    /// rBRIEF descriptors.
    pub descriptors: Vec<Descriptor>,
}

impl Features {
    /// Number of features.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }
    /// True when there are no features.
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }
}

/// Grey value of an RGB pixel (ITU-R BT.601 weights, as OpenCV's RGB2GRAY).
fn luma(r: u8, g: u8, b: u8) -> u8 {
    let y = 0.299 * r as f32 + 0.587 * g as f32 + 0.114 * b as f32;
    y.round().clamp(0.0, 255.0) as u8
}

/// Converts an H×W×3 RGB buffer to grey; checks its length.
pub fn rgb_to_gray(rgb: &[u8], width: usize, height: usize) -> CoreResult<Vec<u8>> {
    if rgb.len() != width * height * 3 {
        return Err(CoreError::Shape {
            what: "rgb image".into(),
            expected: format!("{height}x{width}x3 = {} bytes", width * height * 3),
            got: format!("{} bytes", rgb.len()),
        });
    }
    Ok(rgb
        .chunks_exact(3)
        .map(|p| luma(p[0], p[1], p[2]))
        .collect())
}

/// ORB extractor bound to a configuration.
pub struct OrbExtractor {
    config: OrbConfig,
    detector: OrbDetector,
}

impl OrbExtractor {
    /// Builds the extractor after validating `config`.
    pub fn new(config: OrbConfig) -> CoreResult<Self> {
        config.validate()?;
        let detector = OrbDetector {
            n_keypoints: config.n_features,
            n_scales: config.n_levels,
            downscale: config.scale_factor,
            ini_fast_threshold: config.ini_fast_threshold / 255.0,
            min_fast_threshold: config.min_fast_threshold / 255.0,
            ..OrbDetector::default()
        };
        Ok(Self { config, detector })
    }

    /// The configuration in use.
    pub fn config(&self) -> &OrbConfig {
        &self.config
    }

    /// Detects and describes features in a grey image (row-major, `width*height` bytes).
    pub fn extract(&self, gray: &[u8], width: usize, height: usize) -> CoreResult<Features> {
        if gray.len() != width * height {
            return Err(CoreError::Shape {
                what: "grey image".into(),
                expected: format!("{height}x{width} = {} bytes", width * height),
                got: format!("{} bytes", gray.len()),
            });
        }
        // The detector needs room for its 19-pixel border and a few pyramid levels.
        if width < 64 || height < 64 {
            return Err(CoreError::Shape {
                what: "grey image".into(),
                expected: "at least 64x64 pixels".into(),
                got: format!("{width}x{height}"),
            });
        }
        let image =
            Image::<u8, 1>::new(ImageSize { width, height }, gray.to_vec()).map_err(|e| {
                CoreError::InvalidParameter {
                    what: "grey image".into(),
                    reason: e.to_string(),
                }
            })?;
        let orb =
            self.detector
                .detect_and_extract_u8(&image)
                .map_err(|e| CoreError::Degenerate {
                    what: "ORB extraction".into(),
                    reason: e.to_string(),
                })?;
        let n = orb
            .keypoints_xy
            .len()
            .min(orb.descriptors.len())
            .min(orb.orientations.len())
            .min(orb.octaves.len());
        // ORB-SLAM3's quadtree (reproduced by kornia) overshoots its target on rich texture
        // (up to ~2x); thin uniformly over the detector's spatially ordered output so the
        // spread is kept and the count is the configured one.
        let keep: Vec<usize> = if n > self.config.n_features {
            let step = n as f64 / self.config.n_features as f64;
            (0..self.config.n_features)
                .map(|k| ((k as f64 * step) as usize).min(n - 1))
                .collect()
        } else {
            (0..n).collect()
        };
        // kornia reports level-s pixels as x_s·1.2^s; its pyramid resizes with half-pixel
        // centres (OpenCV convention), so the level-0 position is (x_s + ½)·W₀/W_s − ½. The
        // difference (up to 1.3 px at level 7) is a bias that would differ between octaves.
        let level_scales: Vec<(f32, f32)> = (0..self.config.n_levels)
            .map(|s| {
                let inv = (self.config.scale_factor as f64).powi(-(s as i32));
                let ws = ((width as f64 * inv).round_ties_even()).max(1.0);
                let hs = ((height as f64 * inv).round_ties_even()).max(1.0);
                ((width as f64 / ws) as f32, (height as f64 / hs) as f32)
            })
            .collect();
        let to_level0 = |i: usize| -> [f32; 2] {
            let s = orb.octaves[i] as usize;
            let nominal = self.config.scale_factor.powi(s as i32);
            let (sx, sy) = level_scales.get(s).copied().unwrap_or((nominal, nominal));
            let [x, y] = orb.keypoints_xy[i];
            [
                (x / nominal + 0.5) * sx - 0.5,
                (y / nominal + 0.5) * sy - 0.5,
            ]
        };
        Ok(Features {
            keypoints: keep.iter().map(|&i| to_level0(i)).collect(),
            angles: keep.iter().map(|&i| orb.orientations[i]).collect(),
            octaves: keep.iter().map(|&i| orb.octaves[i]).collect(),
            descriptors: keep.iter().map(|&i| orb.descriptors[i]).collect(),
        })
    }
}

/// Hamming distance of two descriptors.
pub fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    kornia_imgproc::features::hamming_distance(a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracking::matching::{match_brute_force, MatchConfig};
    use crate::tracking::test_scene::texture;

    const W: usize = 400;
    const H: usize = 300;

    /// Grey image of the procedural texture, 2×2 supersampled; pixel → texture coords by `map`.
    fn image(map: impl Fn(f64, f64) -> (f64, f64)) -> Vec<u8> {
        let mut out = vec![0u8; W * H];
        for v in 0..H {
            for u in 0..W {
                let mut g = 0.0;
                for (du, dv) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
                    let (x, y) = map(u as f64 + du, v as f64 + dv);
                    g += 0.25 * texture(x * 0.004, y * 0.004, 5);
                }
                out[v * W + u] = (g * 255.0).round() as u8;
            }
        }
        out
    }

    /// Similarity about the image centre: (u, v) of image A ↦ (u', v') of image B.
    fn similarity(angle: f64, scale: f64) -> impl Fn(f64, f64) -> (f64, f64) {
        let (c, s) = (angle.cos(), angle.sin());
        let (cx, cy) = (W as f64 / 2.0, H as f64 / 2.0);
        move |u, v| {
            let (x, y) = (u - cx, v - cy);
            (cx + scale * (c * x - s * y), cy + scale * (s * x + c * y))
        }
    }

    fn inverse_similarity(angle: f64, scale: f64) -> impl Fn(f64, f64) -> (f64, f64) {
        similarity(-angle, 1.0 / scale)
    }

    #[test]
    fn extracts_grid_spread_features_on_all_levels() {
        let img = image(|u, v| (u, v));
        let orb = OrbExtractor::new(OrbConfig::default()).unwrap();
        let f = orb.extract(&img, W, H).unwrap();
        assert!(f.len() == 1200, "{} features", f.len());
        let max_octave = f.octaves.iter().copied().max().unwrap();
        assert!(max_octave >= 5, "max octave {max_octave}");
        // Every quarter of the image holds at least 15 % of the features.
        for (qu, qv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let n = f
                .keypoints
                .iter()
                .filter(|k| {
                    (k[0] as usize >= qu * W / 2 && (k[0] as usize) < (qu + 1) * W / 2)
                        && (k[1] as usize >= qv * H / 2 && (k[1] as usize) < (qv + 1) * H / 2)
                })
                .count();
            assert!(
                n * 100 >= 15 * f.len(),
                "quarter {qu},{qv}: {n} of {}",
                f.len()
            );
        }
    }

    #[test]
    fn features_repeat_and_match_under_rotation_and_scale() {
        let (angle, scale) = (30f64.to_radians(), 1.2);
        let a = image(|u, v| (u, v));
        // B shows A rotated by 30° and magnified 1.2× about the centre.
        let to_a = inverse_similarity(angle, scale);
        let b = image(to_a);
        let orb = OrbExtractor::new(OrbConfig::default()).unwrap();
        let fa = orb.extract(&a, W, H).unwrap();
        let fb = orb.extract(&b, W, H).unwrap();
        let to_b = similarity(angle, scale);
        // Repeatability: features of A whose mapped position lies well inside B and has a
        // feature of B within 3 px.
        let inside = |p: (f64, f64)| {
            p.0 > 30.0 && p.1 > 30.0 && p.0 < W as f64 - 30.0 && p.1 < H as f64 - 30.0
        };
        let mut considered = 0;
        let mut repeated = 0;
        for k in &fa.keypoints {
            let p = to_b(k[0] as f64, k[1] as f64);
            if !inside(p) {
                continue;
            }
            considered += 1;
            if fb.keypoints.iter().any(|q| {
                let (dx, dy) = (q[0] as f64 - p.0, q[1] as f64 - p.1);
                dx * dx + dy * dy < 9.0
            }) {
                repeated += 1;
            }
        }
        let repeatability = repeated as f64 / considered as f64;
        assert!(
            repeatability > 0.4,
            "repeatability {repeatability} of {considered}"
        );
        // Descriptor invariance: brute-force matches land where the similarity says.
        let matches = match_brute_force(&fa.descriptors, &fb.descriptors, &MatchConfig::default());
        let correct = matches
            .iter()
            .filter(|(i, j, _)| {
                let p = to_b(fa.keypoints[*i][0] as f64, fa.keypoints[*i][1] as f64);
                let q = fb.keypoints[*j];
                (q[0] as f64 - p.0).hypot(q[1] as f64 - p.1)
                    < 3.0 * 1.2f64.powi(fb.octaves[*j] as i32)
            })
            .count();
        assert!(matches.len() > 150, "{} matches", matches.len());
        let precision = correct as f64 / matches.len() as f64;
        assert!(
            precision > 0.85,
            "precision {precision} of {}",
            matches.len()
        );
        // Orientation follows the rotation for correct matches.
        let mut angle_errors: Vec<f64> = matches
            .iter()
            .map(|(i, j, _)| {
                let d = (fb.angles[*j] - fa.angles[*i]) as f64 - angle;
                d.sin().atan2(d.cos()).abs()
            })
            .collect();
        angle_errors.sort_by(f64::total_cmp);
        let median = angle_errors[angle_errors.len() / 2];
        eprintln!(
            "repeatability {repeatability:.3} of {considered}; match precision {precision:.3} of {}; \
             median orientation error {:.2} deg",
            matches.len(),
            median.to_degrees()
        );
        assert!(
            median < 5f64.to_radians(),
            "median orientation error {median} rad"
        );
    }

    #[test]
    fn bad_images_are_errors() {
        let orb = OrbExtractor::new(OrbConfig::default()).unwrap();
        assert!(orb.extract(&[0u8; 100], 20, 10).is_err());
        assert!(orb.extract(&vec![0u8; 32 * 32], 32, 32).is_err());
        let flat = orb.extract(&vec![77u8; W * H], W, H).unwrap();
        assert!(flat.is_empty());
        assert!(rgb_to_gray(&[0u8; 10], 2, 2).is_err());
        assert_eq!(
            rgb_to_gray(&[255, 0, 0, 0, 0, 255], 2, 1).unwrap(),
            vec![76, 29]
        );
        let bad = OrbConfig {
            scale_factor: 1.0,
            ..OrbConfig::default()
        };
        assert!(OrbExtractor::new(bad).is_err());
    }
}
