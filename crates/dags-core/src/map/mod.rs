//! The map model shared by tracking, the MP engine and mapping (SPEC, Architecture: Gaussian
//! map + MP state):
//!
//! ```text
//! dataset ──frame──▶ tracking ──KeyframePacket──▶ MP engine ──M──▶ GaussianMap
//!                      ▲  │                          (mp::update)     │
//!                      │  └─ KeyframeStore ◀── pose write-back ─ mapping
//!                      └──── feature MP = links of map points to the Gaussians' M ◀┘
//! ```
//!
//! - [`keyframes`]: [`KeyframeStore`], every keyframe (pose, features, prior, images while
//!   retained) and the sparse map points; fusion, retirement, pose refinement.
//! - [`gaussians`]: [`GaussianMap`], the one owner of the Gaussian parameters, M (the
//!   `MpState`), optimiser moments and densification statistics; `extend` / `retain` / `reorder`.
//! - [`packet`]: [`KeyframePacket`], what tracking hands on at each keyframe, with e(p) against t*.
//! - [`views`]: projected means, visibility and the feature ↔ Gaussian links (feature MP).
//! - [`seeding`]: Gaussians from keyframe depth where the map does not explain the frame.
//! - [`config`]: [`MapConfig`] (`configs/map.yaml`).

pub mod config;
pub mod gaussians;
pub mod keyframes;
pub mod packet;
pub mod points;
pub mod recovery;
pub mod seeding;
pub mod views;

pub use config::{FeatureMpSource, ImageRetention, MapConfig, SeedingConfig};
pub use gaussians::{GaussianMap, GaussianOrigin, Insertion, Permutation};
pub use keyframes::{Keyframe, KeyframeFeature, KeyframeImages, KeyframeStore};
pub use packet::{KeyframePacket, PacketMatch};
pub use points::{GaussianLink, MapPoint, PatchReference};
pub use recovery::RecoveryConfig;

use crate::error::CoreResult;

/// Heap bytes a vector holds (its capacity, which is what the allocator keeps).
pub fn vec_bytes<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}

/// Heap bytes held by a map, by component (capacities; what the allocator keeps, not counting
/// its own overhead). The sum is what a long run must keep flat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MapMemory {
    pub keyframes: usize,
    /// Keyframes still holding images.
    pub keyframes_with_images: usize,
    pub features: usize,
    /// Keyframe records and their features.
    pub keyframe_bytes: usize,
    pub points: usize,
    /// Map points with their Gaussian links and patch references.
    pub point_bytes: usize,
    /// Keyframe images and instance priors.
    pub image_bytes: usize,
    pub gaussians: usize,
    /// Parameters, M state, optimiser moments, densification statistics, origins and the row
    /// log ([`SlamMap::keep_row_log`]).
    pub gaussian_bytes: usize,
}

impl MapMemory {
    pub fn total_bytes(&self) -> usize {
        self.keyframe_bytes + self.point_bytes + self.image_bytes + self.gaussian_bytes
    }
}

/// Keyframes, sparse points and Gaussians of one run.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SlamMap {
    config: MapConfig,
    pub keyframes: KeyframeStore,
    pub gaussians: GaussianMap,
    /// The row remaps of the last Gaussian-set changes, for an index holder outside the map
    /// (the threaded system's mapping thread renders a copy; [`Self::rows_since`]).
    #[serde(skip)]
    row_log: RowLog,
}

/// The last [`ROW_LOG_LEN`] row remaps (old index → new index, None: gone) with the
/// generation each one produced.
#[derive(Debug, Clone, Default)]
struct RowLog {
    generation: u64,
    /// Off (the default) the generation still counts but no remap is kept.
    enabled: bool,
    remaps: std::collections::VecDeque<(u64, Vec<Option<u32>>)>,
}

/// Remaps kept: a holder more changes behind than this gets None and starts over.
const ROW_LOG_LEN: usize = 8;

impl RowLog {
    fn push(&mut self, remap: Vec<Option<u32>>) {
        self.generation += 1;
        if !self.enabled {
            return;
        }
        if self.remaps.len() == ROW_LOG_LEN {
            self.remaps.pop_front();
        }
        self.remaps.push_back((self.generation, remap));
    }
}

impl SlamMap {
    /// An empty map (Gaussians with SH degree 0); validates the config.
    pub fn new(config: MapConfig) -> CoreResult<Self> {
        config.validate()?;
        Ok(Self {
            keyframes: KeyframeStore::new(config.images.clone()),
            gaussians: GaussianMap::new(0)?,
            config,
            row_log: RowLog::default(),
        })
    }

    /// Keeps (or, `false`, drops) the row remaps [`Self::rows_since`] reads: a holder of row
    /// indices outside the map turns it on (the threaded system's mapping thread).
    pub fn keep_row_log(&mut self, on: bool) {
        self.row_log.enabled = on;
        if !on {
            self.row_log.remaps.clear();
        }
    }

    /// Counts the changes of the Gaussian rows that moved or dropped a row (retain, reorder,
    /// relocation at the budget); appending rows is not one.
    pub fn row_generation(&self) -> u64 {
        self.row_log.generation
    }

    /// Where the `rows` Gaussians of generation `since` ([`Self::row_generation`]) are now:
    /// old index → current index, None for a Gaussian that went or whose slot now holds
    /// another. Rows appended since are simply beyond the mapped ones. None when the log no
    /// longer reaches back to `since` or is off ([`Self::keep_row_log`]).
    pub fn rows_since(&self, since: u64, rows: usize) -> Option<Vec<Option<u32>>> {
        let log = &self.row_log;
        let mut map: Vec<Option<u32>> = (0..rows as u32).map(Some).collect();
        if since == log.generation {
            return Some(map);
        }
        let first = log.remaps.front().map(|(g, _)| *g)?;
        if since + 1 < first || since > log.generation {
            return None;
        }
        for (_, remap) in log.remaps.iter().filter(|(g, _)| *g > since) {
            for m in map.iter_mut() {
                *m = m.and_then(|i| remap.get(i as usize).copied().flatten());
            }
        }
        Some(map)
    }

    pub fn config(&self) -> &MapConfig {
        &self.config
    }

    /// Sorts the Gaussians spatially and remaps every index holder (map point links); returns
    /// the permutation for holders outside the map (e.g. Python views taken before).
    pub fn reorder_gaussians(&mut self) -> CoreResult<Permutation> {
        let perm = self.gaussians.reorder()?;
        let remap = perm.as_remap();
        self.keyframes.remap_gaussians(&remap);
        self.row_log.push(remap);
        Ok(perm)
    }

    /// Keeps the Gaussians with `keep[i]` and remaps (or drops) the links to them.
    pub fn retain_gaussians(&mut self, keep: &[bool]) -> CoreResult<Vec<Option<u32>>> {
        let remap = self.gaussians.retain(keep)?;
        self.keyframes.remap_gaussians(&remap);
        self.row_log.push(remap.clone());
        Ok(remap)
    }

    /// Inserts Gaussians within the budget `max_gaussians` ([`GaussianMap::insert`]: past it
    /// they relocate the least-contributing ones) and drops the links to relocated slots.
    pub fn insert_gaussians(
        &mut self,
        new: crate::raster::Gaussians,
        origin: &[GaussianOrigin],
        protected: &[bool],
    ) -> CoreResult<Insertion> {
        let before = self.gaussians.len();
        let insertion = self
            .gaussians
            .insert(new, origin, self.config.max_gaussians, protected)?;
        if !insertion.replaced.is_empty() {
            let mut remap: Vec<Option<u32>> = (0..before as u32).map(Some).collect();
            for &r in &insertion.replaced {
                remap[r as usize] = None;
            }
            self.keyframes.remap_gaussians(&remap);
            self.row_log.push(remap);
        }
        Ok(insertion)
    }

    /// Heap bytes held, by component.
    pub fn memory(&self) -> MapMemory {
        let store = &self.keyframes;
        MapMemory {
            keyframes: store.len(),
            keyframes_with_images: store.keyframes_with_images(),
            features: store.keyframes().iter().map(|k| k.features.len()).sum(),
            keyframe_bytes: store.keyframe_bytes(),
            points: store.points().count(),
            point_bytes: store.point_bytes(),
            image_bytes: store.image_bytes() + store.prior_bytes(),
            gaussians: self.gaussians.len(),
            gaussian_bytes: self.gaussians.heap_bytes()
                + self
                    .row_log
                    .remaps
                    .iter()
                    .map(|(_, r)| vec_bytes(r))
                    .sum::<usize>(),
        }
    }

    /// MP of a map point as tracking uses it under the configured source.
    pub fn point_motion_prob(&self, point: &MapPoint) -> f64 {
        match self.config.feature_mp {
            // A point not linked yet (its keyframe's MP update has not run: the threaded
            // system's tracking is ahead of it) keeps the prior it was created with.
            FeatureMpSource::Map | FeatureMpSource::MapAndPrior
                if point.gaussian_links.is_empty() =>
            {
                point.motion_prob
            }
            FeatureMpSource::Map | FeatureMpSource::MapAndPrior => {
                point.linked_motion_prob(self.gaussians.motion_prob())
            }
            FeatureMpSource::Prior => point.motion_prob,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::points::GaussianLink;
    use nalgebra::Vector3;

    #[test]
    fn map_source_reads_linked_m_and_falls_back_to_the_creation_prior() {
        let map = SlamMap::new(MapConfig {
            feature_mp: FeatureMpSource::Map,
            ..MapConfig::default()
        })
        .unwrap();
        let mut point = MapPoint {
            id: 0,
            position_world: Vector3::zeros(),
            descriptor: [0; 32],
            octave: 0,
            motion_prob: 0.7,
            last_keyframe: 0,
            anchor_keyframe: 0,
            fusion_weight: 1.0,
            reference: None,
            gaussian_links: Vec::new(),
        };
        // Not linked yet: the prior it was created with.
        assert_eq!(map.point_motion_prob(&point), 0.7);
        // Linked to a Gaussian missing from the (empty) map: weightless, so M reads 0.
        point.gaussian_links.push(GaussianLink {
            gaussian: 3,
            weight: 1.0,
        });
        assert_eq!(map.point_motion_prob(&point), 0.0);
    }

    /// `n` Gaussians whose x coordinate is their id.
    fn tagged(n: usize, first: usize) -> (crate::raster::Gaussians, Vec<GaussianOrigin>) {
        let mut g = crate::raster::Gaussians::default();
        for i in first..first + n {
            g.means
                .push([i as f32, (i * 7 % 5) as f32, 2.0 + (i * 3 % 4) as f32]);
            g.log_scales.push([-3.0; 3]);
            g.quats.push([1.0, 0.0, 0.0, 0.0]);
            g.opacity_logits.push(0.0);
            g.sh.push([0.0; 3]);
            g.motion_prob.push(0.1);
        }
        let origin = vec![
            GaussianOrigin {
                keyframe: 0,
                pixel: [0, 0],
            };
            n
        ];
        (g, origin)
    }

    fn ids(map: &SlamMap) -> Vec<usize> {
        map.gaussians
            .params()
            .means
            .iter()
            .map(|m| m[0] as usize)
            .collect()
    }

    #[test]
    fn rows_since_follows_retain_append_reorder_and_relocation() {
        let mut map = SlamMap::new(MapConfig {
            max_gaussians: 12,
            ..MapConfig::default()
        })
        .unwrap();
        let (g, o) = tagged(10, 0);
        map.gaussians.extend(g, &o).unwrap();
        // Off by default: the generation counts, nothing is kept.
        let g_off = map.row_generation();
        map.reorder_gaussians().unwrap();
        assert_eq!(map.rows_since(g_off, 10), None);
        map.keep_row_log(true);
        let (g0, n0) = (map.row_generation(), map.gaussians.len());
        let tags = ids(&map);
        let keep: Vec<bool> = (0..10).map(|i| i % 4 != 2).collect();
        map.retain_gaussians(&keep).unwrap();
        let (g, o) = tagged(3, 100);
        map.gaussians.extend(g, &o).unwrap();
        map.reorder_gaussians().unwrap();
        // Past the budget of 12: new ones take the slots of old ones.
        let (g, o) = tagged(4, 200);
        let protected = vec![false; map.gaussians.len()];
        map.insert_gaussians(g, &o, &protected).unwrap();
        assert_eq!(map.gaussians.len(), 12);
        let now = ids(&map);
        let rows = map.rows_since(g0, n0).unwrap();
        for (old, r) in rows.iter().enumerate() {
            match r {
                Some(j) => assert_eq!(now[*j as usize], tags[old], "row {old} followed"),
                None => assert!(!now.contains(&tags[old]), "row {old}'s Gaussian is gone"),
            }
        }
        assert!(
            rows.iter().filter(|r| r.is_none()).count() >= 4,
            "two dropped, two relocated: {rows:?}"
        );
        // Nothing since now; a mark older than the log is refused.
        let g1 = map.row_generation();
        let same: Vec<Option<u32>> = (0..12).map(Some).collect();
        assert_eq!(map.rows_since(g1, 12), Some(same));
        for _ in 0..ROW_LOG_LEN {
            map.reorder_gaussians().unwrap();
        }
        assert!(
            map.rows_since(g1, 12).is_some(),
            "the log holds the last changes"
        );
        map.reorder_gaussians().unwrap();
        assert_eq!(map.rows_since(g1, 12), None);
        assert!(map.rows_since(g1 + 1, 12).is_some());
    }
}
