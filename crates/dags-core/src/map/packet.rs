//! The keyframe packet: what tracking hands the MP engine (and mapping) at each keyframe — the
//! keyframe's id in the store, its features as [`FeatureObservation`]s with e(p), the
//! co-visible keyframe t*, the correspondences and R_t.
//!
//! e(p) follows SPEC's clarified rule (Motion probability, e(p)): feature p of the current
//! keyframe is matched to map point X; t* observed X at uv* with depth d*; X* = the back-
//! projection of uv* with d* moved into the current camera by camera_now_from_camera_t*, and
//! e(p) = ‖π(X*) − uv_p‖ against p's keypoint. Where t*'s observation has no depth, the map
//! point's fused position stands in (the packet is built before association, so the sparse
//! point plays the associated Gaussian's part). t* = the keyframe sharing most matched map
//! points among those whose centre is at least `covisible_min_baseline_m` away, else the
//! previous keyframe. Candidates are the newest `max_keyframes` (tracking's relocalisation
//! window); "shared" counts every correspondence of the pose, outliers included.
//!
//! Features without a correspondence the pose used (movers, mostly: guided matching searches
//! where static points would be) are matched to t*'s features with depth by descriptor
//! (Hamming, ratio and mutual checks), and take e(p) from that match when it lies within
//! `window_px` of the transferred position; features left unmatched, or whose point t* did not
//! observe, get `None`.

use std::collections::{HashMap, HashSet};

use nalgebra::Point3;

use super::keyframes::KeyframeStore;
use crate::geometry::camera::PinholeCamera;
use crate::geometry::se3::Pose;
use crate::mp::FeatureObservation;
use crate::tracking::features::Descriptor;
use crate::tracking::matching::{match_brute_force, MatchConfig};

/// A correspondence of the keyframe: feature index, map point, whether it was a pose inlier.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PacketMatch {
    pub feature: usize,
    pub point_id: u64,
    pub inlier: bool,
}

/// Everything one keyframe contributes downstream.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyframePacket {
    /// The keyframe's id in the [`KeyframeStore`].
    pub keyframe: usize,
    pub timestamp: f64,
    pub camera_from_world: Pose,
    /// t*, `None` for the first keyframe.
    pub covisible_keyframe: Option<usize>,
    /// One per feature of the keyframe, in the store's feature order.
    pub features: Vec<FeatureObservation>,
    /// The correspondences the pose was estimated from (inliers and outliers).
    pub matches: Vec<PacketMatch>,
    /// R_t = clip(ē / e_ref, 0, 1) and ē (px).
    pub inconsistency: f64,
    pub mean_verified_error_px: f64,
}

/// Chooses t* for a camera at `camera_from_world` with matched map points `matched` among the
/// newest `candidates` keyframes of `store` (SPEC's rule, see the module header).
pub fn covisible_keyframe(
    store: &KeyframeStore,
    camera_from_world: &Pose,
    matched: &HashSet<u64>,
    candidates: usize,
    min_baseline_m: f64,
) -> Option<usize> {
    let centre = camera_from_world.inverse().translation.vector;
    let mut best: Option<(usize, usize)> = None;
    for kf in store.newest(candidates) {
        if (kf.centre_world() - centre).norm() < min_baseline_m {
            continue;
        }
        let shared = kf
            .features
            .iter()
            .filter(|f| f.point_id.is_some_and(|id| matched.contains(&id)))
            .count();
        // Newest first: a later keyframe only wins with strictly more shared matches.
        if shared > 0 && best.is_none_or(|(_, s)| shared > s) {
            best = Some((kf.id, shared));
        }
    }
    best.map(|(id, _)| id)
        .or_else(|| store.last().map(|k| k.id))
}

/// e(p) for each correspondence (`(feature uv, map point id)`) against keyframe `tstar`.
pub fn covisible_errors(
    camera: &PinholeCamera,
    store: &KeyframeStore,
    tstar: usize,
    camera_from_world: &Pose,
    correspondences: &[([f32; 2], u64)],
) -> Vec<Option<f32>> {
    let Some(kf) = store.get(tstar) else {
        return vec![None; correspondences.len()];
    };
    let observed: HashMap<u64, usize> = kf
        .features
        .iter()
        .enumerate()
        .filter_map(|(i, f)| f.point_id.map(|id| (id, i)))
        .collect();
    let now_from_tstar = camera_from_world * kf.camera_from_world.inverse();
    correspondences
        .iter()
        .map(|&(uv, id)| {
            let &fi = observed.get(&id)?;
            let f = &kf.features[fi];
            let in_now = match f.depth {
                Some(z) => {
                    let pc = camera.unproject(f64::from(f.uv[0]), f64::from(f.uv[1]), f64::from(z));
                    now_from_tstar * Point3::from(pc)
                }
                None => camera_from_world * Point3::from(store.point(id)?.position_world),
            };
            let projected = camera.project(&in_now.coords)?;
            let du = projected.x - f64::from(uv[0]);
            let dv = projected.y - f64::from(uv[1]);
            Some((du * du + dv * dv).sqrt() as f32)
        })
        .collect()
}

/// e(p) of features by descriptor match against t*'s features with depth (see the module
/// header): `features` are (uv, descriptor); a match counts when the transferred t* point
/// lands within `window_px` of the feature.
pub fn descriptor_errors(
    camera: &PinholeCamera,
    store: &KeyframeStore,
    tstar: usize,
    camera_from_world: &Pose,
    features: &[([f32; 2], Descriptor)],
    matching: &MatchConfig,
    window_px: f64,
) -> Vec<Option<f32>> {
    let mut out = vec![None; features.len()];
    let Some(kf) = store.get(tstar) else {
        return out;
    };
    let now_from_tstar = camera_from_world * kf.camera_from_world.inverse();
    let mut transferred = Vec::new();
    let mut descriptors = Vec::new();
    for f in &kf.features {
        let Some(z) = f.depth else { continue };
        let pc = camera.unproject(f64::from(f.uv[0]), f64::from(f.uv[1]), f64::from(z));
        if let Some(uv) = camera.project(&(now_from_tstar * Point3::from(pc)).coords) {
            transferred.push(uv);
            descriptors.push(f.descriptor);
        }
    }
    let query: Vec<Descriptor> = features.iter().map(|f| f.1).collect();
    for (qi, ti, _) in match_brute_force(&query, &descriptors, matching) {
        let uv = features[qi].0;
        let t = transferred[ti];
        let e = ((t.x - f64::from(uv[0])).powi(2) + (t.y - f64::from(uv[1])).powi(2)).sqrt();
        if e <= window_px {
            out[qi] = Some(e as f32);
        }
    }
    out
}
