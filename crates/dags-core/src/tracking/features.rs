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

use crate::error::{CoreError, CoreResult};

/// A 256-bit rBRIEF descriptor.
pub type Descriptor = [u8; 32];

/// ORB extractor settings (defaults: SPEC, Tracking).
#[derive(Debug, Clone, PartialEq)]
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
    /// Checks ranges; names the offending field.
    pub fn validate(&self) -> CoreResult<()> {
        let bad = |what: &str, reason: &str| {
            Err(CoreError::InvalidParameter {
                what: format!("orb.{what}"),
                reason: reason.to_string(),
            })
        };
        if self.n_features == 0 {
            return bad("n_features", "must be > 0");
        }
        if self.n_levels == 0 || self.n_levels > 16 {
            return bad("n_levels", "must be in 1..=16");
        }
        if !(self.scale_factor > 1.0 && self.scale_factor < 4.0) {
            return bad("scale_factor", "must be in (1, 4)");
        }
        if !(self.min_fast_threshold > 0.0 && self.ini_fast_threshold >= self.min_fast_threshold) {
            return bad(
                "fast thresholds",
                "need 0 < min_fast_threshold <= ini_fast_threshold",
            );
        }
        Ok(())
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
        Ok(Features {
            keypoints: orb.keypoints_xy[..n].to_vec(),
            angles: orb.orientations[..n].to_vec(),
            octaves: orb.octaves[..n].to_vec(),
            descriptors: orb.descriptors[..n].to_vec(),
        })
    }
}

/// Hamming distance of two descriptors.
pub fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    kornia_imgproc::features::hamming_distance(a, b)
}
