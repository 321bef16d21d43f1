//! Gaussian–feature association over the pyramid (paper §A, Eq. N^s(G); SPEC: r_s = r_0·1.2^s,
//! weight exp(−d²/2σ_s²), σ_s = r_s/2), through a spatial hash.
//!
//! The image is cut into square cells; every feature is copied into each cell its association
//! disk (radius r_s of its level) overlaps. A Gaussian then reads only the one cell holding its
//! projected mean, and tests the few candidates there. Copies (not indices) keep a cell's
//! candidates contiguous in memory: with 1500 features the whole table stays in L2 cache, which
//! is what lets one update scale to a million Gaussians.

use super::config::MpConfig;
use super::equations::association_weight;
use super::observation::FeatureMp;
use super::types::FeatureObservation;

/// What the Gaussian side needs of a feature.
#[derive(Debug, Clone, Copy)]
pub struct AssociatedFeature {
    pub u: f32,
    pub v: f32,
    /// r_s².
    pub radius_sq: f32,
    /// σ_s of the weight kernel.
    pub sigma: f32,
    /// Fused M_p.
    pub m: f32,
    /// e(p) or NaN.
    pub e: f32,
}

/// The label ([`FeatureGrid::build_labelled`]) of a feature outside every instance mask.
pub const NO_INSTANCE: u32 = u32::MAX;

/// Spatial hash of features over the image. Its buffers are reused when it is rebuilt
/// ([`Self::rebuild`]), so one grid kept across keyframes allocates nothing in steady state.
#[derive(Debug, Clone, Default)]
pub struct FeatureGrid {
    inv_cell: f32,
    nx: usize,
    ny: usize,
    /// nx, ny as floats (the per-Gaussian bounds test).
    nx_f: f32,
    ny_f: f32,
    /// Cell c's features are `items[starts[c]..starts[c + 1]]`.
    starts: Vec<u32>,
    items: Vec<AssociatedFeature>,
    /// `labels[i]`: the instance mask `items[i]` lies in; empty for a grid built without
    /// labels (every feature outside the masks). Apart from `items`, which the MP update
    /// reads per Gaussian, so that its cells stay as small.
    labels: Vec<u32>,
    /// Scratch: each used feature with its label and cell span [x0, x1, y0, y1].
    entries: Vec<(AssociatedFeature, u32, [usize; 4])>,
    /// Scratch: next free slot of each cell while filling.
    fill: Vec<u32>,
}

/// Per-Gaussian sums over N(G).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Association {
    pub count: u32,
    pub weight_sum: f32,
    pub weighted_m_sum: f32,
    pub m_sum: f32,
    pub m_sq_sum: f32,
    pub e_count: u32,
    pub e_sum: f32,
    pub e_sq_sum: f32,
}

impl Association {
    /// M̂_G = Σ w M_p / Σ w (None when N(G) is empty).
    pub fn observation(&self) -> Option<f32> {
        (self.count > 0 && self.weight_sum > 0.0)
            .then(|| (self.weighted_m_sum / self.weight_sum).clamp(0.0, 1.0))
    }

    /// Population Var({M_p}) over N(G).
    pub fn mp_variance(&self) -> f32 {
        if self.count == 0 {
            return 0.0;
        }
        let n = self.count as f32;
        let mean = self.m_sum / n;
        (self.m_sq_sum / n - mean * mean).max(0.0)
    }

    /// σ_e,G = population Std({e(p)}) over N(G) (0 without errors).
    pub fn error_std(&self) -> f32 {
        if self.e_count == 0 {
            return 0.0;
        }
        let n = self.e_count as f32;
        let mean = self.e_sum / n;
        (self.e_sq_sum / n - mean * mean).max(0.0).sqrt()
    }
}

impl FeatureGrid {
    /// Builds the hash for a `width × height` image from the features that are `used`.
    pub fn build(
        cfg: &MpConfig,
        width: usize,
        height: usize,
        features: &[FeatureObservation],
        mps: &[FeatureMp],
    ) -> Self {
        let mut grid = Self::default();
        grid.rebuild(cfg, width, height, features, mps);
        grid
    }

    /// [`Self::build`] with each feature labelled by the instance mask it lies in
    /// ([`FeatureMp::instance`]; [`NO_INSTANCE`] for none), for [`Self::associate_within`].
    pub fn build_labelled(
        cfg: &MpConfig,
        width: usize,
        height: usize,
        features: &[FeatureObservation],
        mps: &[FeatureMp],
    ) -> Self {
        let mut grid = Self::default();
        grid.fill_cells(cfg, width, height, features, mps, true);
        grid
    }

    /// [`Self::build`] into this grid's buffers.
    pub fn rebuild(
        &mut self,
        cfg: &MpConfig,
        width: usize,
        height: usize,
        features: &[FeatureObservation],
        mps: &[FeatureMp],
    ) {
        self.fill_cells(cfg, width, height, features, mps, false);
    }

    /// [`Self::build`] (or, `labelled`, [`Self::build_labelled`]) into this grid's buffers.
    pub(crate) fn fill_cells(
        &mut self,
        cfg: &MpConfig,
        width: usize,
        height: usize,
        features: &[FeatureObservation],
        mps: &[FeatureMp],
        labelled: bool,
    ) {
        let cell = cfg.association.grid_cell_px;
        let nx = ((width as f32 / cell).ceil() as usize).max(1);
        let ny = ((height as f32 / cell).ceil() as usize).max(1);
        let ncells = nx * ny;
        let radii = cfg.level_radii();
        self.entries.clear();
        for (f, mp) in features.iter().zip(mps) {
            if !mp.used {
                continue;
            }
            let (r, sigma) = radii
                .get(usize::from(f.level))
                .copied()
                .unwrap_or_else(|| cfg.level_radius(f.level));
            let span = |c: f32, n: usize| {
                let lo = ((c - r) / cell).floor().max(0.0) as usize;
                let hi = ((c + r) / cell).floor();
                if hi < 0.0 || lo >= n {
                    None
                } else {
                    Some((lo, (hi as usize).min(n - 1)))
                }
            };
            if let (Some((x0, x1)), Some((y0, y1))) = (span(f.uv[0], nx), span(f.uv[1], ny)) {
                let item = AssociatedFeature {
                    u: f.uv[0],
                    v: f.uv[1],
                    radius_sq: r * r,
                    sigma,
                    m: mp.m,
                    e: f.reprojection_error.unwrap_or(f32::NAN),
                };
                // An instance index is far below u32::MAX (masks hold u16 ids).
                let label = mp.instance.map_or(NO_INSTANCE, |k| k as u32);
                self.entries.push((item, label, [x0, x1, y0, y1]));
            }
        }
        // Counting sort of the copies by cell.
        let counts = &mut self.starts;
        counts.clear();
        counts.resize(ncells + 1, 0);
        for (_, _, [x0, x1, y0, y1]) in &self.entries {
            for y in *y0..=*y1 {
                for x in *x0..=*x1 {
                    counts[y * nx + x + 1] += 1;
                }
            }
        }
        for c in 1..=ncells {
            counts[c] += counts[c - 1];
        }
        self.fill.clear();
        self.fill.extend_from_slice(&self.starts);
        let placeholder = AssociatedFeature {
            u: 0.0,
            v: 0.0,
            radius_sq: -1.0,
            sigma: 1.0,
            m: 0.0,
            e: f32::NAN,
        };
        let copies = self.starts[ncells] as usize;
        self.items.clear();
        self.items.resize(copies, placeholder);
        self.labels.clear();
        if labelled {
            self.labels.resize(copies, NO_INSTANCE);
        }
        for (item, label, [x0, x1, y0, y1]) in &self.entries {
            for y in *y0..=*y1 {
                for x in *x0..=*x1 {
                    let c = y * nx + x;
                    let slot = self.fill[c] as usize;
                    self.items[slot] = *item;
                    if labelled {
                        self.labels[slot] = *label;
                    }
                    self.fill[c] += 1;
                }
            }
        }
        self.inv_cell = 1.0 / cell;
        self.nx = nx;
        self.ny = ny;
        self.nx_f = nx as f32;
        self.ny_f = ny as f32;
    }

    /// Number of feature copies stored (for diagnostics).
    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The sums over N(G) for a Gaussian projecting to `uv`.
    #[inline]
    pub fn associate(&self, uv: [f32; 2]) -> Association {
        let mut acc = Association::default();
        if let Some(range) = self.cell_range(uv) {
            for f in &self.items[range] {
                acc.add(f, uv);
            }
        }
        acc
    }

    /// The sums over the features of N(G) that lie in the same instance mask as `uv`
    /// (`instance`, [`NO_INSTANCE`] outside every mask; a grid built without labels has
    /// every feature outside): with [`Self::build_labelled`], a pixel inside a person does
    /// not average the background's features across the mask's boundary, nor the background
    /// the person's.
    pub fn associate_within(&self, uv: [f32; 2], instance: u32) -> Association {
        let mut acc = Association::default();
        if let Some(range) = self.cell_range(uv) {
            for i in range {
                let label = self.labels.get(i).copied().unwrap_or(NO_INSTANCE);
                if label == instance {
                    acc.add(&self.items[i], uv);
                }
            }
        }
        acc
    }

    /// The copies in the cell holding `uv`, or `None` outside the image.
    #[inline(always)]
    fn cell_range(&self, uv: [f32; 2]) -> Option<std::ops::Range<usize>> {
        let (x, y) = (uv[0] * self.inv_cell, uv[1] * self.inv_cell);
        // trunc(x) < nx ⇔ x < nx for x ≥ 0: bounds in floating point, then plain truncations.
        if !(x >= 0.0 && y >= 0.0 && x < self.nx_f && y < self.ny_f) {
            return None;
        }
        let (cx, cy) = (x as u32 as usize, y as u32 as usize);
        let c = cy * self.nx + cx;
        Some(self.starts[c] as usize..self.starts[c + 1] as usize)
    }
}

impl Association {
    /// Adds `f` when `uv` lies within its radius.
    #[inline(always)]
    fn add(&mut self, f: &AssociatedFeature, uv: [f32; 2]) {
        let du = f.u - uv[0];
        let dv = f.v - uv[1];
        let d2 = du * du + dv * dv;
        if d2 <= f.radius_sq {
            let w = association_weight(d2, f.sigma);
            self.count += 1;
            self.weight_sum += w;
            self.weighted_m_sum += w * f.m;
            self.m_sum += f.m;
            self.m_sq_sum += f.m * f.m;
            if !f.e.is_nan() {
                self.e_count += 1;
                self.e_sum += f.e;
                self.e_sq_sum += f.e * f.e;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mp::observation::feature_motion;
    use approx::assert_abs_diff_eq;

    fn feat(u: f32, v: f32, level: u8, e: Option<f32>) -> FeatureObservation {
        FeatureObservation {
            uv: [u, v],
            level,
            reprojection_error: e,
        }
    }

    #[test]
    fn association_radius_per_level_and_kernel_weights() {
        let cfg = MpConfig::default();
        // Level 0 feature 2 px away (inside r_0 = 3), level 0 feature 3.5 px away (outside),
        // level 2 feature 4 px away (inside r_2 = 4.32, σ_2 = 2.16).
        let f = [
            feat(12.0, 10.0, 0, Some(1.0)),
            feat(10.0, 13.5, 0, Some(1.0)),
            feat(6.0, 10.0, 2, Some(3.0)),
        ];
        let mps = feature_motion(&cfg, &f, None);
        let grid = FeatureGrid::build(&cfg, 64, 48, &f, &mps);
        let a = grid.associate([10.0, 10.0]);
        assert_eq!(a.count, 2);
        let w0 = (-4.0f32 / (2.0 * 1.5 * 1.5)).exp();
        let w2 = (-16.0f32 / (2.0 * 2.16 * 2.16)).exp();
        assert_abs_diff_eq!(a.weight_sum, w0 + w2, epsilon = 1e-5);
        let expected = (w0 * mps[0].m + w2 * mps[2].m) / (w0 + w2);
        assert_abs_diff_eq!(a.observation().unwrap(), expected, epsilon = 1e-6);
        // σ_e,G over {1, 3} = 1.
        assert_abs_diff_eq!(a.error_std(), 1.0, epsilon = 1e-5);
        let mean = (mps[0].m + mps[2].m) / 2.0;
        let var = ((mps[0].m - mean).powi(2) + (mps[2].m - mean).powi(2)) / 2.0;
        assert_abs_diff_eq!(a.mp_variance(), var, epsilon = 1e-5);
    }

    #[test]
    fn grid_matches_brute_force() {
        use rand::{Rng, SeedableRng};
        let cfg = MpConfig::default();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let f: Vec<_> = (0..300)
            .map(|_| {
                feat(
                    rng.random_range(-5.0..165.0),
                    rng.random_range(-5.0..125.0),
                    rng.random_range(0..8),
                    Some(rng.random_range(0.0..5.0)),
                )
            })
            .collect();
        let mps = feature_motion(&cfg, &f, None);
        let grid = FeatureGrid::build(&cfg, 160, 120, &f, &mps);
        for _ in 0..2000 {
            let uv = [rng.random_range(0.0..160.0), rng.random_range(0.0..120.0)];
            let a = grid.associate(uv);
            let (mut n, mut sw) = (0, 0.0f32);
            for (p, mp) in f.iter().zip(&mps) {
                let (r, s) = cfg.level_radius(p.level);
                let d2 = (p.uv[0] - uv[0]).powi(2) + (p.uv[1] - uv[1]).powi(2);
                if d2 <= r * r && mp.used {
                    n += 1;
                    sw += association_weight(d2, s);
                }
            }
            assert_eq!(a.count, n);
            assert_abs_diff_eq!(a.weight_sum, sw, epsilon = 1e-4);
        }
        assert_eq!(grid.associate([-1.0, 5.0]), Association::default());
        assert_eq!(grid.associate([f32::NAN, 5.0]), Association::default());
    }

    #[test]
    fn associate_within_keeps_the_features_of_the_pixel_s_own_instance() {
        use crate::mp::types::{InstanceInfo, InstancePrior};
        let cfg = MpConfig::default();
        // A person's mask covers the columns u < 10 of a 64×48 image; one feature each side
        // of its boundary, 1 px from the query pixel.
        let ids: Vec<u16> = (0..64 * 48).map(|i| u16::from(i % 64 < 10)).collect();
        let info = InstanceInfo {
            class_id: 0,
            confidence: 0.9,
        };
        let prior = InstancePrior::new(64, 48, &ids, &[(1, info)]).unwrap();
        let f = [
            feat(9.0, 10.0, 0, Some(0.5)),
            feat(11.0, 10.0, 0, Some(0.5)),
        ];
        let mps = feature_motion(&cfg, &f, Some(&prior));
        assert_eq!((mps[0].instance, mps[1].instance), (Some(0), None));
        assert!(
            (mps[0].m - mps[1].m).abs() > 0.1,
            "the test needs distinct M_p"
        );
        let grid = FeatureGrid::build_labelled(&cfg, 64, 48, &f, &mps);
        // Both lie within r_0 = 3 px of (10, 10): every feature counts, equally weighted at
        // equal distance.
        let both = grid.associate([10.0, 10.0]);
        assert_eq!(both.count, 2);
        assert_abs_diff_eq!(
            both.observation().unwrap(),
            (mps[0].m + mps[1].m) / 2.0,
            epsilon = 1e-6
        );
        // From inside the mask only the person's feature counts, from outside only the other.
        let person = grid.associate_within([9.5, 10.0], 0);
        assert_eq!(person.count, 1);
        assert_abs_diff_eq!(person.observation().unwrap(), mps[0].m, epsilon = 1e-6);
        let background = grid.associate_within([10.5, 10.0], NO_INSTANCE);
        assert_eq!(background.count, 1);
        assert_abs_diff_eq!(background.observation().unwrap(), mps[1].m, epsilon = 1e-6);
        // Another instance's pixel sees neither.
        assert_eq!(
            grid.associate_within([10.0, 10.0], 3),
            Association::default()
        );
        // A grid built without labels puts every feature outside the masks.
        let plain = FeatureGrid::build(&cfg, 64, 48, &f, &mps);
        assert_eq!(plain.associate_within([10.0, 10.0], NO_INSTANCE), both);
        assert_eq!(plain.associate_within([10.0, 10.0], 0).count, 0);
        assert_eq!(plain.associate([10.0, 10.0]), both);
    }

    #[test]
    fn empty_association_has_no_observation() {
        let a = Association::default();
        assert_eq!(a.observation(), None);
        assert_eq!(a.mp_variance(), 0.0);
        assert_eq!(a.error_std(), 0.0);
    }
}
