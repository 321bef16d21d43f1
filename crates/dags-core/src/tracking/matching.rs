//! Descriptor matching (SPEC, Tracking): brute-force Hamming matching with Lowe's ratio test and
//! a mutual-nearest check, and guided matching of projected map points inside a scale-aware
//! search window around a constant-velocity prediction.
//!
//! The brute-force matcher is `kornia-imgproc`'s (`match_descriptors`, ratio + cross check).
//! The guided matcher is ours: kornia's `match_orb_by_projection` scans every feature per
//! prediction and has no one-to-one resolution; here a cell grid bounds the scan and each
//! current feature keeps only its best map point (the mutual check of guided matching).

use super::features::{hamming, Descriptor, Features};

/// Matcher thresholds (ORB-SLAM's tuning; SPEC leaves them open).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchConfig {
    /// Maximum Hamming distance of an accepted match (ORB-SLAM TH_HIGH = 100, TH_LOW = 50).
    pub max_distance: u32,
    /// Lowe ratio: best / second best must be below this.
    pub ratio: f32,
    /// Guided search radius at level 0, pixels (scaled by 1.2^octave).
    pub guided_radius: f32,
    /// Largest octave difference between a map point and a candidate feature.
    pub max_octave_diff: u8,
}

impl Default for MatchConfig {
    fn default() -> Self {
        Self {
            max_distance: 64,
            ratio: 0.8,
            guided_radius: 15.0,
            max_octave_diff: 1,
        }
    }
}

/// A match `(query index, train index, Hamming distance)`.
pub type Match = (usize, usize, u32);

/// Brute-force matching of `query` against `train` with ratio and mutual checks.
pub fn match_brute_force(
    query: &[Descriptor],
    train: &[Descriptor],
    config: &MatchConfig,
) -> Vec<Match> {
    kornia_imgproc::features::match_descriptors(
        query,
        train,
        Some(config.max_distance),
        true,
        Some(config.ratio),
    )
    .into_iter()
    .filter(|&(i, j)| i < query.len() && j < train.len())
    .map(|(i, j)| (i, j, hamming(&query[i], &train[j])))
    .collect()
}

/// A map point projected into the current frame, for guided matching.
#[derive(Debug, Clone)]
pub struct Projection {
    /// Predicted pixel (u, v).
    pub uv: [f32; 2],
    /// Octave at which the point was observed (sets the search radius and octave gate).
    pub octave: u8,
    /// The map point's descriptor.
    pub descriptor: Descriptor,
}

/// Spatial hash of the current features on square cells.
struct FeatureGrid {
    cell: f32,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<usize>>,
}

impl FeatureGrid {
    fn new(features: &Features, width: usize, height: usize, cell: f32) -> Self {
        let cols = ((width as f32 / cell).ceil() as usize).max(1);
        let rows = ((height as f32 / cell).ceil() as usize).max(1);
        let mut cells = vec![Vec::new(); cols * rows];
        for (i, kp) in features.keypoints.iter().enumerate() {
            let c = ((kp[0] / cell).floor().max(0.0) as usize).min(cols - 1);
            let r = ((kp[1] / cell).floor().max(0.0) as usize).min(rows - 1);
            cells[r * cols + c].push(i);
        }
        Self {
            cell,
            cols,
            rows,
            cells,
        }
    }

    fn for_each_near(&self, uv: [f32; 2], radius: f32, mut f: impl FnMut(usize)) {
        let to_cell = |x: f32, n: usize| ((x / self.cell).floor().max(0.0) as usize).min(n - 1);
        if !(uv[0].is_finite() && uv[1].is_finite()) {
            return;
        }
        let c0 = to_cell(uv[0] - radius, self.cols);
        let c1 = to_cell(uv[0] + radius, self.cols);
        let r0 = to_cell(uv[1] - radius, self.rows);
        let r1 = to_cell(uv[1] + radius, self.rows);
        for r in r0..=r1 {
            for c in c0..=c1 {
                for &i in &self.cells[r * self.cols + c] {
                    f(i);
                }
            }
        }
    }
}

/// Guided matching: each projection searches the current features within
/// `guided_radius · 1.2^octave · radius_scale` pixels and compatible octave; ratio test inside
/// the window; a feature claimed by several projections keeps the closest descriptor.
/// Returns `(projection index, feature index, distance)`.
pub fn match_guided(
    projections: &[Projection],
    features: &Features,
    width: usize,
    height: usize,
    config: &MatchConfig,
    radius_scale: f32,
) -> Vec<Match> {
    if projections.is_empty() || features.is_empty() {
        return Vec::new();
    }
    let grid = FeatureGrid::new(features, width, height, 32.0);
    let mut best_for_feature: Vec<Option<(usize, u32)>> = vec![None; features.len()];
    for (pi, proj) in projections.iter().enumerate() {
        let radius = config.guided_radius * 1.2f32.powi(proj.octave as i32) * radius_scale;
        let r2 = radius * radius;
        let mut best = (usize::MAX, u32::MAX);
        let mut second = u32::MAX;
        grid.for_each_near(proj.uv, radius, |fi| {
            let kp = features.keypoints[fi];
            let (dx, dy) = (kp[0] - proj.uv[0], kp[1] - proj.uv[1]);
            if dx * dx + dy * dy > r2 {
                return;
            }
            if features.octaves[fi].abs_diff(proj.octave) > config.max_octave_diff {
                return;
            }
            let d = hamming(&proj.descriptor, &features.descriptors[fi]);
            if d < best.1 {
                second = best.1;
                best = (fi, d);
            } else if d < second {
                second = d;
            }
        });
        if best.0 == usize::MAX || best.1 > config.max_distance {
            continue;
        }
        if second != u32::MAX && best.1 as f32 > config.ratio * second as f32 {
            continue;
        }
        let slot = &mut best_for_feature[best.0];
        if slot.is_none_or(|(_, d)| best.1 < d) {
            *slot = Some((pi, best.1));
        }
    }
    best_for_feature
        .iter()
        .enumerate()
        .filter_map(|(fi, s)| s.map(|(pi, d)| (pi, fi, d)))
        .collect()
}
