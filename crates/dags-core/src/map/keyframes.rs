//! The keyframe store: every keyframe tracking creates (pose, features, the instance prior it
//! was given, images while retained) and the sparse map points they observe. Tracking reads it
//! (local map, relocalisation, t*), mapping refines its poses through [`KeyframeStore::set_pose`].
//!
//! Owned here rather than in the tracker: fusion of re-observed points by inverse depth
//! variance, creation of new points, retirement of points no relocalisation keyframe refers to,
//! and the release of patch references outside the local window.
//!
//! Memory: features (~72 B each) only for the newest `relocalisation_keyframes` keyframes (older
//! ones keep pose and metadata), and with them the points they refer to; images only for the
//! newest `images.window` keyframes plus `images.sampled_older` drawn uniformly from the older
//! ones (reservoir sampling). Everything but the per-keyframe metadata (~100 B) is bounded.

use std::collections::{BTreeMap, HashSet};

use nalgebra::{Point3, Vector3};

use super::config::ImageRetention;
use super::points::{MapPoint, PatchReference};
use crate::error::{CoreError, CoreResult};
use crate::geometry::se3::Pose;
use crate::mp::InstancePrior;
use crate::tracking::features::Descriptor;

/// One ORB feature of a keyframe.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KeyframeFeature {
    /// Keypoint in level-0 pixels.
    pub uv: [f32; 2],
    pub octave: u8,
    pub descriptor: Descriptor,
    /// Sensor depth at the keypoint (m) when inside the tracker's depth range.
    pub depth: Option<f32>,
    /// The map point it observes (matched or created here); `None` for a feature without
    /// depth that matched nothing.
    pub point_id: Option<u64>,
}

/// The images of a keyframe (row-major).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KeyframeImages {
    pub width: usize,
    pub height: usize,
    /// H×W×3 RGB.
    pub rgb: Vec<u8>,
    /// H×W grey (the tracker's conversion).
    pub gray: Vec<u8>,
    /// H×W metres, 0 = missing.
    pub depth: Vec<f32>,
}

impl KeyframeImages {
    /// Bytes held by the three images.
    pub fn bytes(&self) -> usize {
        self.rgb.len() + self.gray.len() + self.depth.len() * std::mem::size_of::<f32>()
    }
}

/// A keyframe.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Keyframe {
    /// Creation index (0 = the first frame).
    pub id: usize,
    pub timestamp: f64,
    pub camera_from_world: Pose,
    /// Emptied once the keyframe leaves the relocalisation set ([`PointRetention`]).
    pub features: Vec<KeyframeFeature>,
    /// The instance prior in force at this keyframe, when one was used (dropped with the
    /// images by the retention rule; `had_prior` remembers it).
    pub prior: Option<InstancePrior>,
    pub had_prior: bool,
    /// Whether segmentation ran for this keyframe (else the prior was reused).
    pub prior_refreshed: bool,
    /// `None` once the retention rule dropped them.
    pub images: Option<KeyframeImages>,
}

impl Keyframe {
    /// Camera centre in the world frame.
    pub fn centre_world(&self) -> Vector3<f64> {
        self.camera_from_world.inverse().translation.vector
    }
}

/// A world position observed at a keyframe and its inverse-variance weight.
pub type FusedObservation = (Vector3<f64>, f64);

/// What tracking observed at a new keyframe, per feature (in feature order).
#[derive(Debug, Clone)]
pub struct FeatureInsert {
    pub uv: [f32; 2],
    pub octave: u8,
    pub descriptor: Descriptor,
    /// Sensor depth at the keypoint inside the tracking range.
    pub depth: Option<f64>,
    /// The per-pixel prior at the keypoint (0 without a prior).
    pub prior_mp: f64,
    /// A pose inlier: its map point and the observation to fuse, `None` when the aligned
    /// position had no depth.
    pub matched: Option<(u64, Option<FusedObservation>)>,
    /// For an unmatched feature with depth: the new point's world position, inverse-variance
    /// weight and patch reference.
    pub created: Option<(Vector3<f64>, f64, Option<PatchReference>)>,
}

/// Tracking's retention parameters for the sparse map.
#[derive(Debug, Clone, Copy)]
pub struct PointRetention {
    /// Points last seen within this many keyframes form the local map (keep their patches).
    pub local_window: usize,
    /// Keyframes used for relocalisation; points none of them refers to are retired.
    pub relocalisation_keyframes: usize,
}

/// Keyframes and map points.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct KeyframeStore {
    retention: ImageRetention,
    keyframes: Vec<Keyframe>,
    /// Ordered by id so that runs are reproducible (projection order breaks matching ties).
    points: BTreeMap<u64, MapPoint>,
    next_point_id: u64,
    /// Older keyframes (ids) whose images the reservoir keeps.
    reservoir: Vec<usize>,
    /// How many keyframes have left the window (reservoir candidates seen).
    candidates_seen: u64,
    rng_state: u64,
}

/// splitmix64: a tiny seeded generator for the reservoir (no statistical demands beyond
/// uniform indices).
pub(crate) fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl KeyframeStore {
    pub fn new(retention: ImageRetention) -> Self {
        let rng_state = retention.seed;
        Self {
            retention,
            keyframes: Vec::new(),
            points: BTreeMap::new(),
            next_point_id: 0,
            reservoir: Vec::new(),
            candidates_seen: 0,
            rng_state,
        }
    }

    pub fn len(&self) -> usize {
        self.keyframes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.keyframes.is_empty()
    }

    /// Every keyframe, in creation order (`keyframes()[id]`).
    pub fn keyframes(&self) -> &[Keyframe] {
        &self.keyframes
    }

    pub fn get(&self, id: usize) -> Option<&Keyframe> {
        self.keyframes.get(id)
    }

    pub fn last(&self) -> Option<&Keyframe> {
        self.keyframes.last()
    }

    /// The newest `n` keyframes, newest first (relocalisation's search order).
    pub fn newest(&self, n: usize) -> impl Iterator<Item = &Keyframe> {
        self.keyframes.iter().rev().take(n)
    }

    pub fn points(&self) -> impl Iterator<Item = &MapPoint> {
        self.points.values()
    }

    pub fn point(&self, id: u64) -> Option<&MapPoint> {
        self.points.get(&id)
    }

    pub fn point_mut(&mut self, id: u64) -> Option<&mut MapPoint> {
        self.points.get_mut(&id)
    }

    pub fn points_mut(&mut self) -> impl Iterator<Item = &mut MapPoint> {
        self.points.values_mut()
    }

    /// Overwrites the prior-source MP of map points by id (an external MP source); returns
    /// how many ids were found. Values outside [0, 1] or non-finite are an error (nothing is
    /// changed then).
    pub fn set_point_motion_probabilities(&mut self, updates: &[(u64, f64)]) -> CoreResult<usize> {
        if let Some(i) = updates
            .iter()
            .position(|(_, m)| !(m.is_finite() && (0.0..=1.0).contains(m)))
        {
            return Err(CoreError::InvalidParameter {
                what: format!("motion probability #{i}"),
                reason: format!("{} is not in [0, 1]", updates[i].1),
            });
        }
        let mut found = 0;
        for (id, m) in updates {
            if let Some(p) = self.points.get_mut(id) {
                p.motion_prob = *m;
                found += 1;
            }
        }
        Ok(found)
    }

    /// Bytes held by keyframe images (what the retention rule bounds).
    pub fn image_bytes(&self) -> usize {
        self.keyframes
            .iter()
            .filter_map(|k| k.images.as_ref())
            .map(KeyframeImages::bytes)
            .sum()
    }

    /// Heap bytes of the instance priors still held (they go with the images).
    pub fn prior_bytes(&self) -> usize {
        self.keyframes
            .iter()
            .filter_map(|k| k.prior.as_ref())
            .map(InstancePrior::heap_bytes)
            .sum()
    }

    /// Heap bytes of the keyframe records and their features.
    pub fn keyframe_bytes(&self) -> usize {
        super::vec_bytes(&self.keyframes)
            + self
                .keyframes
                .iter()
                .map(|k| super::vec_bytes(&k.features))
                .sum::<usize>()
            + super::vec_bytes(&self.reservoir)
    }

    /// Heap bytes of the map points, their Gaussian links and patch references (a B-tree
    /// node's overhead is not counted).
    pub fn point_bytes(&self) -> usize {
        self.points
            .values()
            .map(|p| {
                std::mem::size_of::<MapPoint>()
                    + super::vec_bytes(&p.gaussian_links)
                    + p.reference.as_ref().map_or(0, |r| {
                        std::mem::size_of::<PatchReference>()
                            + std::mem::size_of_val(r.patch.as_ref())
                    })
            })
            .sum()
    }

    /// Keyframes currently holding images.
    pub fn keyframes_with_images(&self) -> usize {
        self.keyframes.iter().filter(|k| k.images.is_some()).count()
    }

    /// Adds a keyframe: fuses re-observed points, creates points for new features, retires
    /// what left the sparse map and applies the image retention rule. Returns the new id.
    #[allow(clippy::too_many_arguments)]
    pub fn insert(
        &mut self,
        timestamp: f64,
        camera_from_world: Pose,
        features: &[FeatureInsert],
        prior: Option<InstancePrior>,
        prior_refreshed: bool,
        images: Option<KeyframeImages>,
        retention: PointRetention,
    ) -> usize {
        let kf_index = self.keyframes.len();
        let mut stored = Vec::with_capacity(features.len());
        for f in features {
            let mut point_id = None;
            if let Some((id, observed)) = f.matched {
                if let Some(p) = self.points.get_mut(&id) {
                    if let Some((position, weight)) = observed {
                        let total = p.fusion_weight + weight;
                        if total > 0.0 && total.is_finite() {
                            p.position_world =
                                (p.position_world * p.fusion_weight + position * weight) / total;
                            p.fusion_weight = total;
                        }
                    }
                    p.last_keyframe = kf_index;
                    point_id = Some(id);
                }
            } else if let Some((position, weight, reference)) = &f.created {
                let id = self.next_point_id;
                self.next_point_id += 1;
                self.points.insert(
                    id,
                    MapPoint {
                        id,
                        position_world: *position,
                        descriptor: f.descriptor,
                        octave: f.octave,
                        motion_prob: f.prior_mp,
                        last_keyframe: kf_index,
                        anchor_keyframe: kf_index,
                        fusion_weight: *weight,
                        reference: reference.clone().map(Box::new),
                        gaussian_links: Vec::new(),
                    },
                );
                point_id = Some(id);
            }
            stored.push(KeyframeFeature {
                uv: f.uv,
                octave: f.octave,
                descriptor: f.descriptor,
                depth: f.depth.map(|d| d as f32),
                point_id,
            });
        }
        self.keyframes.push(Keyframe {
            id: kf_index,
            timestamp,
            camera_from_world,
            features: stored,
            had_prior: prior.is_some(),
            prior,
            prior_refreshed,
            images,
        });
        let count = self.keyframes.len();
        // Only the local map is aligned; older points give their patches back.
        let oldest = count.saturating_sub(retention.local_window);
        for p in self.points.values_mut() {
            if p.last_keyframe < oldest {
                p.reference = None;
            }
        }
        // A keyframe leaving the relocalisation set gives its features back: relocalisation
        // no longer matches against it and the points only it referred to retire below, so
        // keeping them would grow memory with every keyframe of a long run. (Mapping's
        // co-visibility then scores such a keyframe 0; it can still join a window at random.)
        if retention.relocalisation_keyframes > 0 && count > retention.relocalisation_keyframes {
            let leaving = &mut self.keyframes[count - 1 - retention.relocalisation_keyframes];
            leaving.features = Vec::new();
        }
        // Points no relocalisation keyframe refers to are gone for good.
        if count.is_multiple_of(10) {
            let alive: HashSet<u64> = self
                .newest(retention.relocalisation_keyframes)
                .flat_map(|k| k.features.iter().filter_map(|f| f.point_id))
                .collect();
            self.points.retain(|id, _| alive.contains(id));
        }
        self.retain_images();
        kf_index
    }

    /// Drops the images of the keyframe leaving the window unless the reservoir takes it.
    fn retain_images(&mut self) {
        let count = self.keyframes.len();
        if count <= self.retention.window {
            return;
        }
        let leaving = count - 1 - self.retention.window;
        if self.keyframes[leaving].images.is_none() {
            return;
        }
        self.candidates_seen += 1;
        let k = self.retention.sampled_older;
        let keep = if self.reservoir.len() < k {
            self.reservoir.push(leaving);
            None
        } else if k > 0 {
            // Algorithm R: the n-th candidate replaces a random member with probability k/n.
            let j = splitmix64(&mut self.rng_state) % self.candidates_seen;
            if (j as usize) < k {
                let evicted = self.reservoir[j as usize];
                self.reservoir[j as usize] = leaving;
                Some(evicted)
            } else {
                Some(leaving)
            }
        } else {
            Some(leaving)
        };
        if let Some(drop) = keep {
            // The instance prior is image-sized too: it goes with the images.
            self.keyframes[drop].images = None;
            self.keyframes[drop].prior = None;
        }
    }

    /// Keyframe `id`, or an error naming it.
    fn keyframe_mut(&mut self, id: usize) -> CoreResult<&mut Keyframe> {
        let count = self.keyframes.len();
        self.keyframes
            .get_mut(id)
            .ok_or_else(|| CoreError::InvalidParameter {
                what: "keyframe id".into(),
                reason: format!("{id} is not a keyframe (the store has {count})"),
            })
    }

    /// Replaces the instance prior of keyframe `id` with one segmented for it after it was
    /// created (the threaded system's semantic thread), marking it refreshed. The features'
    /// per-pixel prior MP stays what tracking saw. A keyframe whose images were released keeps
    /// no prior (an error).
    pub fn set_prior(&mut self, id: usize, prior: InstancePrior) -> CoreResult<()> {
        let kf = self.keyframe_mut(id)?;
        let Some(images) = kf.images.as_ref() else {
            return Err(CoreError::InvalidParameter {
                what: format!("prior of keyframe {id}"),
                reason: "its images were already released by the retention rule".into(),
            });
        };
        if (prior.width(), prior.height()) != (images.width, images.height) {
            return Err(CoreError::Shape {
                what: format!("prior of keyframe {id}"),
                expected: format!("{}x{}", images.height, images.width),
                got: format!("{}x{}", prior.height(), prior.width()),
            });
        }
        kf.prior = Some(prior);
        kf.had_prior = true;
        kf.prior_refreshed = true;
        Ok(())
    }

    /// Mapping's write-back of a refined keyframe pose. The points this keyframe created move
    /// rigidly with it (re-expressed: p ← T_wc,new · T_cw,old · p) and so do the patch
    /// references taken in it; returns how many points moved.
    pub fn set_pose(&mut self, id: usize, camera_from_world: Pose) -> CoreResult<usize> {
        let kf = self.keyframe_mut(id)?;
        let values = camera_from_world.to_homogeneous();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(CoreError::NonFinite {
                what: format!("pose of keyframe {id}"),
                index: i,
            });
        }
        let old = kf.camera_from_world;
        kf.camera_from_world = camera_from_world;
        let motion = camera_from_world.inverse() * old;
        let mut moved = 0;
        for p in self.points.values_mut() {
            if p.anchor_keyframe != id {
                continue;
            }
            p.position_world = (motion * Point3::from(p.position_world)).coords;
            if let Some(r) = p.reference.as_mut() {
                if r.camera_from_world == old {
                    r.camera_from_world = camera_from_world;
                }
            }
            moved += 1;
        }
        Ok(moved)
    }

    /// Remaps every Gaussian index held by a map point link (`old_to_new[i]` = new index of
    /// Gaussian i, `None` when it was removed; links to removed Gaussians are dropped).
    pub fn remap_gaussians(&mut self, old_to_new: &[Option<u32>]) {
        for p in self.points.values_mut() {
            p.gaussian_links.retain_mut(|l| {
                match old_to_new.get(l.gaussian as usize).copied().flatten() {
                    Some(n) => {
                        l.gaussian = n;
                        true
                    }
                    None => false,
                }
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{se3, Twist};

    fn feature(created: Option<Vector3<f64>>, matched: Option<u64>) -> FeatureInsert {
        FeatureInsert {
            uv: [10.0, 20.0],
            octave: 0,
            descriptor: [1; 32],
            depth: Some(2.0),
            prior_mp: 0.0,
            matched: matched.map(|id| (id, None)),
            created: created.map(|p| (p, 1.0, None)),
        }
    }

    fn images(n: usize) -> KeyframeImages {
        KeyframeImages {
            width: n,
            height: n,
            rgb: vec![0; 3 * n * n],
            gray: vec![0; n * n],
            depth: vec![0.0; n * n],
        }
    }

    /// A keyframe without features holding `n`×`n` images.
    fn insert_empty(store: &mut KeyframeStore, i: usize, n: usize) {
        store.insert(
            i as f64,
            Pose::identity(),
            &[],
            None,
            false,
            Some(images(n)),
            RETAIN,
        );
    }

    const RETAIN: PointRetention = PointRetention {
        local_window: 6,
        relocalisation_keyframes: 200,
    };

    #[test]
    fn image_memory_is_bounded_by_window_plus_reservoir() {
        let retention = ImageRetention {
            window: 4,
            sampled_older: 3,
            seed: 7,
        };
        let mut store = KeyframeStore::new(retention);
        let one = images(8).bytes();
        for i in 0..500 {
            insert_empty(&mut store, i, 8);
            assert!(store.keyframes_with_images() <= 7, "frame {i}");
            assert!(store.image_bytes() <= 7 * one);
        }
        assert_eq!(store.keyframes_with_images(), 7);
        // The newest four always keep theirs.
        assert!(store.keyframes()[496..].iter().all(|k| k.images.is_some()));
        let older = store.keyframes()[..496]
            .iter()
            .filter(|k| k.images.is_some())
            .count();
        assert_eq!(
            older, 3,
            "exactly `sampled_older` older keyframes keep images"
        );
    }

    #[test]
    fn features_and_points_are_bounded_by_the_relocalisation_set() {
        // Every keyframe creates 5 points and re-observes none: past the relocalisation set,
        // the oldest keyframe's features and (at the next retirement) its points go.
        let retention = PointRetention {
            local_window: 2,
            relocalisation_keyframes: 20,
        };
        let mut store = KeyframeStore::new(ImageRetention::default());
        let mut largest = (0usize, 0usize);
        for i in 0..300 {
            let created: Vec<FeatureInsert> = (0..5)
                .map(|j| feature(Some(Vector3::new(j as f64, i as f64, 2.0)), None))
                .collect();
            store.insert(
                i as f64,
                Pose::identity(),
                &created,
                None,
                false,
                None,
                retention,
            );
            let features: usize = store.keyframes().iter().map(|k| k.features.len()).sum();
            assert!(features <= 20 * 5, "keyframe {i}: {features} features kept");
            // Flat once the set is full; only the keyframe records themselves still grow.
            let records = super::super::vec_bytes(&store.keyframes);
            let bytes = (store.keyframe_bytes() - records, store.point_bytes());
            if i >= 40 {
                assert!(bytes.0 <= largest.0, "keyframe {i}: feature bytes grew");
                assert!(bytes.1 <= largest.1, "keyframe {i}: point bytes grew");
            }
            largest = (largest.0.max(bytes.0), largest.1.max(bytes.1));
        }
        assert_eq!(store.len(), 300);
        assert!(store.keyframes()[..280]
            .iter()
            .all(|k| k.features.is_empty()));
        assert!(store.keyframes()[280..]
            .iter()
            .all(|k| k.features.len() == 5));
        // Points of the relocalisation set survive (retired every 10 keyframes: ≤ 29 sets).
        let points = store.points().count();
        assert!((100..=29 * 5).contains(&points), "{points} points");
    }

    #[test]
    fn reservoir_sample_is_uniform_over_older_keyframes() {
        // Over many seeds each older keyframe is kept with probability k / n.
        let (n, k, seeds) = (40usize, 4usize, 3000u64);
        let mut hits = vec![0u32; n];
        for seed in 0..seeds {
            let mut store = KeyframeStore::new(ImageRetention {
                window: 1,
                sampled_older: k,
                seed,
            });
            for i in 0..=n {
                insert_empty(&mut store, i, 1);
            }
            for kf in &store.keyframes()[..n] {
                hits[kf.id] += u32::from(kf.images.is_some());
            }
        }
        let expected = seeds as f64 * k as f64 / n as f64; // 300
        for (i, h) in hits.iter().enumerate() {
            // 5 binomial standard deviations (σ ≈ 16.4).
            assert!(
                (f64::from(*h) - expected).abs() < 82.0,
                "keyframe {i}: {h} vs {expected}"
            );
        }
    }

    #[test]
    fn refined_pose_moves_the_points_it_anchors() {
        let mut store = KeyframeStore::new(ImageRetention::default());
        let p0 = Vector3::new(0.3, -0.2, 2.0);
        store.insert(
            0.0,
            Pose::identity(),
            &[feature(Some(p0), None)],
            None,
            false,
            None,
            RETAIN,
        );
        let cam1 = se3::exp(&Twist::new(0.1, 0.0, 0.0, 0.0, 0.05, 0.0));
        let p1 = Vector3::new(-0.4, 0.1, 3.0);
        store.insert(
            1.0,
            cam1,
            &[feature(Some(p1), None), feature(None, Some(0))],
            None,
            false,
            None,
            RETAIN,
        );
        let seen_in_1 = (cam1 * Point3::from(p1)).coords;
        // Refine keyframe 1: its point keeps its camera-frame coordinates, keyframe 0's stays.
        let refined = se3::exp(&Twist::new(0.02, -0.01, 0.03, 0.01, 0.0, -0.02)) * cam1;
        assert_eq!(store.set_pose(1, refined).unwrap(), 1);
        let moved = store.point(1).unwrap().position_world;
        let again = (refined * Point3::from(moved)).coords;
        assert!((again - seen_in_1).norm() < 1e-12);
        assert_eq!(store.point(0).unwrap().position_world, p0);
        assert_eq!(store.get(1).unwrap().camera_from_world, refined);
        assert!(store.set_pose(5, refined).is_err());
    }

    #[test]
    fn remap_follows_the_permutation_and_drops_removed() {
        use super::super::points::GaussianLink;
        let mut store = KeyframeStore::new(ImageRetention::default());
        store.insert(
            0.0,
            Pose::identity(),
            &[feature(Some(Vector3::z()), None)],
            None,
            false,
            None,
            RETAIN,
        );
        store.point_mut(0).unwrap().gaussian_links = vec![
            GaussianLink {
                gaussian: 0,
                weight: 1.0,
            },
            GaussianLink {
                gaussian: 2,
                weight: 2.0,
            },
        ];
        store.remap_gaussians(&[None, Some(0), Some(5)]);
        assert_eq!(
            store.point(0).unwrap().gaussian_links,
            vec![GaussianLink {
                gaussian: 5,
                weight: 2.0
            }]
        );
    }
}
