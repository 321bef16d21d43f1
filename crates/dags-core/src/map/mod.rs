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
    /// Parameters, M state, optimiser moments, densification statistics and origins.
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
}

impl SlamMap {
    /// An empty map (Gaussians with SH degree 0); validates the config.
    pub fn new(config: MapConfig) -> CoreResult<Self> {
        config.validate()?;
        Ok(Self {
            keyframes: KeyframeStore::new(config.images.clone()),
            gaussians: GaussianMap::new(0)?,
            config,
        })
    }

    pub fn config(&self) -> &MapConfig {
        &self.config
    }

    /// Sorts the Gaussians spatially and remaps every index holder (map point links); returns
    /// the permutation for holders outside the map (e.g. Python views taken before).
    pub fn reorder_gaussians(&mut self) -> CoreResult<Permutation> {
        let perm = self.gaussians.reorder()?;
        self.keyframes.remap_gaussians(&perm.as_remap());
        Ok(perm)
    }

    /// Keeps the Gaussians with `keep[i]` and remaps (or drops) the links to them.
    pub fn retain_gaussians(&mut self, keep: &[bool]) -> CoreResult<Vec<Option<u32>>> {
        let remap = self.gaussians.retain(keep)?;
        self.keyframes.remap_gaussians(&remap);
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
            gaussian_bytes: self.gaussians.heap_bytes(),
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
}
