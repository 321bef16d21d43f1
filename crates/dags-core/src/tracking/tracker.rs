//! Frame-to-map RGB-D tracker (paper §System Overview, tracking thread; SPEC, Tracking).
//!
//! Per frame: ORB features → constant-velocity prediction → guided matching of the local map
//! (map points of the recent keyframes) → LM pose with MP weighting → keyframe decision. When
//! guided matching finds too little, the frame is matched by descriptor against the last
//! keyframe and the pose comes from RANSAC + LM; when that fails too, the frame is lost and
//! every later frame first tries to relocalise against the stored keyframes. Nothing here
//! panics on bad input: errors come back as [`CoreError`].
//!
//! The tracker keeps only front-end state (camera, ORB extractor, motion model, keyframe
//! decision). Keyframes and map points live in the [`SlamMap`] passed to [`Tracker::track`]:
//! its [`crate::map::KeyframeStore`] fuses, creates and retires points; at each keyframe the
//! result carries a [`KeyframePacket`] (features with e(p) against t*) for the MP engine.
//!
//! Guided correspondences are refined below the pyramid grid by aligning each map point's
//! reference patch ([`super::subpixel`]).
//!
//! Motion probability of a correspondence, by the map's `feature_mp` source:
//! - `map`: the map point's links to the Gaussian map, Σ w·M / Σ w (SPEC's Feature-MP rule,
//!   the links set at the point's latest keyframe by the MP loop), read live from M;
//! - `prior`: the per-pixel prior image: the point's MP starts from the prior of the keyframe
//!   that created it, takes the prior at each later verified keyframe observation, and the
//!   correspondence takes the larger of it and the current frame's prior at the keypoint;
//! - `map_and_prior`: the larger of the `map` value and the current frame's prior at the
//!   keypoint.

use std::collections::{HashMap, HashSet};
use std::time::Instant;

use nalgebra::{Point3, Vector2};

use super::config::TrackingConfig;
use super::features::{rgb_to_gray, Features, OrbExtractor};
use super::matching::{match_brute_force, match_guided, Projection};
use super::pose::{
    ransac_pose, refine_pose, renormalised, reprojection_error, view_consistent_support,
    Correspondence, PoseEstimate, CHI2_2DOF,
};
use super::subpixel::{align_patch, extract_patch, predicted_warp, GrayView};
use crate::error::{CoreError, CoreResult};
use crate::geometry::camera::PinholeCamera;
use crate::geometry::se3::Pose;
use crate::map::keyframes::{FeatureInsert, KeyframeImages, PointRetention};
use crate::map::packet::{covisible_errors, covisible_keyframe, descriptor_errors};
use crate::map::{FeatureMpSource, KeyframePacket, MapPoint, PacketMatch, PatchReference, SlamMap};
use crate::mp::{FeatureObservation, InstancePrior};

/// Tracking state reported with every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackingState {
    /// First frame: the map was initialised from it.
    Initialised,
    /// Tracked against the local map.
    Tracking,
    /// Tracked only after falling back to descriptor matching + RANSAC.
    Recovered,
    /// Relocalised against a stored keyframe after being lost.
    Relocalised,
    /// Not tracked: the pose is the constant-velocity guess.
    Lost,
}

impl TrackingState {
    /// Lower-case name (as Python sees it).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Initialised => "initialised",
            Self::Tracking => "tracking",
            Self::Recovered => "recovered",
            Self::Relocalised => "relocalised",
            Self::Lost => "lost",
        }
    }
}

/// How far (level-0 px) a descriptor match of an unused feature may lie from where t*'s point
/// transfers to and still give e(p): a person at 1 m/s, 2 m away, across a 0.3 s keyframe gap.
const DESCRIPTOR_MATCH_WINDOW_PX: f64 = 100.0;

/// Input of one frame (row-major buffers).
pub struct FrameInput<'a> {
    pub timestamp: f64,
    /// H×W×3 RGB.
    pub rgb: &'a [u8],
    /// H×W depth, metres, 0 = missing.
    pub depth: &'a [f32],
    /// H×W per-pixel MP prior in [0, 1], if any (the `prior` feature-MP source).
    pub motion_prior: Option<&'a [f32]>,
    /// The instance prior in force (refreshed at this frame or reused), stored with the
    /// keyframe for the MP engine.
    pub instance_prior: Option<&'a InstancePrior>,
    /// Whether segmentation ran for this frame.
    pub prior_refreshed: bool,
    /// A pose given from outside (mocap, another tracker: mapping with known poses). The
    /// front-end runs as usual — matching predicted at this pose, correspondences, keyframes,
    /// packets — but the pose it reports and stores is this one.
    pub known_camera_from_world: Option<Pose>,
}

impl<'a> FrameInput<'a> {
    /// A frame without any prior.
    pub fn new(timestamp: f64, rgb: &'a [u8], depth: &'a [f32]) -> Self {
        Self {
            timestamp,
            rgb,
            depth,
            motion_prior: None,
            instance_prior: None,
            prior_refreshed: false,
            known_camera_from_world: None,
        }
    }
}

/// Per-frame output.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    pub timestamp: f64,
    pub camera_from_world: Pose,
    pub state: TrackingState,
    pub is_keyframe: bool,
    pub n_features: usize,
    pub n_projected: usize,
    pub n_matches: usize,
    pub n_inliers: usize,
    /// Σ (1 − MP) over the pose inliers (what `min_inliers` is compared with).
    pub inlier_support: f64,
    pub n_rejected_dynamic: usize,
    /// τ used for MP rejection.
    pub tau: f64,
    /// ē (px) and R_t = clip(ē / e_ref, 0, 1).
    pub mean_verified_error_px: f64,
    pub inconsistency: f64,
    pub features_ms: f64,
    pub matching_ms: f64,
    pub pose_ms: f64,
    pub total_ms: f64,
    /// Level-0 pixel positions of this frame's ORB keypoints.
    pub keypoints: Vec<[f32; 2]>,
    /// Image positions of the correspondences the pose was estimated from (keypoints after
    /// sub-pixel alignment), and whether each ended as a pose inlier (empty when lost).
    pub correspondence_uv: Vec<[f32; 2]>,
    pub correspondence_inlier: Vec<bool>,
    /// Set when the frame became a keyframe: what the MP engine and mapping consume.
    pub keyframe: Option<KeyframePacket>,
}

fn correspondence_uvs(corrs: &[Correspondence]) -> Vec<[f32; 2]> {
    corrs
        .iter()
        .map(|c| [c.uv.x as f32, c.uv.y as f32])
        .collect()
}

/// A frame's grey image and ORB features ([`Tracker::extract`]).
pub struct ExtractedFrame {
    gray: Vec<u8>,
    features: Features,
    features_ms: f64,
    /// The pixel buffers the features came from, whose checks passed.
    source: FrameIdentity,
}

/// Which pixel buffers a [`FrameInput`] lends (addresses and lengths) and its timestamp. Equal
/// identities stand for the same frame, so its pixel checks need not run twice: the caller of
/// [`Tracker::extract`] and [`Tracker::track_extracted`] must neither change nor reuse those
/// buffers in between (the system's stages hand one `FrameData` to both).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FrameIdentity {
    rgb: (usize, usize),
    depth: (usize, usize),
    timestamp_bits: u64,
}

impl FrameIdentity {
    fn of(frame: &FrameInput<'_>) -> Self {
        Self {
            rgb: (frame.rgb.as_ptr() as usize, frame.rgb.len()),
            depth: (frame.depth.as_ptr() as usize, frame.depth.len()),
            timestamp_bits: frame.timestamp.to_bits(),
        }
    }
}

impl ExtractedFrame {
    /// Time the extraction took (ms).
    pub fn features_ms(&self) -> f64 {
        self.features_ms
    }
}

/// The tracker's front-end state: camera, configuration, extractor and motion model. The map
/// it tracks against is the [`SlamMap`] passed to [`Tracker::track`].
pub struct Tracker {
    camera: PinholeCamera,
    config: TrackingConfig,
    extractor: OrbExtractor,
    motion: MotionState,
}

/// What the tracker carries from frame to frame: the motion model and its counters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct MotionState {
    last_keyframe_pose: Pose,
    /// Map points the last keyframe observed (covisibility reference).
    last_keyframe_points: usize,
    frames_since_keyframe: usize,
    last_pose: Option<Pose>,
    velocity: Pose,
    lost: bool,
    frame_index: usize,
}

impl Default for MotionState {
    fn default() -> Self {
        Self {
            last_keyframe_pose: Pose::identity(),
            last_keyframe_points: 0,
            frames_since_keyframe: 0,
            last_pose: None,
            velocity: Pose::identity(),
            lost: false,
            frame_index: 0,
        }
    }
}

/// Everything a [`Tracker`] carries from frame to frame (a saved session,
/// [`crate::system::Session`]); the ORB extractor is rebuilt from the config.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrackerState {
    camera: PinholeCamera,
    config: TrackingConfig,
    motion: MotionState,
}

/// The map point id and feature index behind a correspondence.
type MatchOwner = (u64, usize);

/// A pose inlier as the frame saw it: its map point, image position (sub-pixel aligned where
/// the alignment succeeded) and the sensor depth there.
#[derive(Debug, Clone, Copy)]
struct MatchedObservation {
    point_id: u64,
    uv: Vector2<f64>,
    depth: Option<f64>,
}

/// Pose inliers by feature index.
type Matched = HashMap<usize, MatchedObservation>;

/// (cos, sin) of the 16 directions of the FAST circle (the keypoint prior's samples).
static FAST_CIRCLE: std::sync::LazyLock<[(f64, f64); 16]> = std::sync::LazyLock::new(|| {
    std::array::from_fn(|k| {
        let a = k as f64 * std::f64::consts::PI / 8.0;
        (a.cos(), a.sin())
    })
});

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// A tracked image has its principal point inside it: a point far outside (e.g. `cx = 1e12`)
/// is a unit or typing mistake, and would "track" with every ray nearly parallel.
fn check_principal_point(camera: &PinholeCamera) -> CoreResult<()> {
    let inside = |c: f64, size: u32| (0.0..=f64::from(size)).contains(&c);
    for (name, value, size) in [
        ("cx", camera.cx, camera.width),
        ("cy", camera.cy, camera.height),
    ] {
        if !inside(value, size) {
            return Err(CoreError::InvalidParameter {
                what: format!("camera {name}"),
                reason: format!(
                    "the principal point must lie inside the image, in [0, {size}], got {value}"
                ),
            });
        }
    }
    Ok(())
}

impl Tracker {
    /// Builds a tracker; validates the configuration.
    pub fn new(camera: PinholeCamera, config: TrackingConfig) -> CoreResult<Self> {
        config.validate()?;
        check_principal_point(&camera)?;
        let extractor = OrbExtractor::new(config.orb.clone())?;
        Ok(Self {
            camera,
            config,
            extractor,
            motion: MotionState::default(),
        })
    }

    /// The tracker's state, for a saved session.
    pub fn state(&self) -> TrackerState {
        TrackerState {
            camera: self.camera,
            config: self.config.clone(),
            motion: self.motion.clone(),
        }
    }

    /// A tracker continuing from `state` (validated as [`Self::new`] validates).
    pub fn from_state(state: TrackerState) -> CoreResult<Self> {
        let mut tracker = Self::new(state.camera, state.config)?;
        tracker.motion = state.motion;
        Ok(tracker)
    }

    /// The configuration in use.
    pub fn config(&self) -> &TrackingConfig {
        &self.config
    }

    /// The camera tracked with.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// Relocalisation and point-retention parameters the store applies.
    fn point_retention(&self) -> PointRetention {
        PointRetention {
            local_window: self.config.keyframe.local_window,
            relocalisation_keyframes: self.config.keyframe.max_keyframes,
        }
    }

    fn check_input(&self, frame: &FrameInput<'_>) -> CoreResult<()> {
        self.check_pixels(frame)?;
        self.check_priors(frame)
    }

    /// That `len` values are the image's pixels times `per` channels.
    fn check_len(&self, what: &str, len: usize, per: usize) -> CoreResult<()> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        if len != w * h * per {
            return Err(CoreError::Shape {
                what: what.into(),
                expected: format!("{h}x{w}{}", if per == 3 { "x3" } else { "" }),
                got: format!("{len} values"),
            });
        }
        Ok(())
    }

    /// The frame's own data: image sizes, depth values, timestamp.
    fn check_pixels(&self, frame: &FrameInput<'_>) -> CoreResult<()> {
        self.check_len("rgb", frame.rgb.len(), 3)?;
        self.check_len("depth", frame.depth.len(), 1)?;
        // One vectorised pass over the frame; the scans that name the bad pixel run only
        // when it fails.
        if !all_within(frame.depth, 0.0, f32::MAX) {
            if let Some(i) = frame.depth.iter().position(|d| !d.is_finite()) {
                return Err(CoreError::NonFinite {
                    what: "depth".into(),
                    index: i,
                });
            }
            if let Some(i) = frame.depth.iter().position(|d| *d < 0.0) {
                return Err(CoreError::OutOfRange {
                    what: "depth".into(),
                    index: i,
                    value: f64::from(frame.depth[i]),
                    expected: "depth must be >= 0 metres (0 = missing)".into(),
                });
            }
        }
        if !frame.timestamp.is_finite() {
            return Err(CoreError::NonFinite {
                what: "timestamp".into(),
                index: 0,
            });
        }
        Ok(())
    }

    /// The priors the frame is tracked with, which the caller may refresh between
    /// [`Self::extract`] and [`Self::track_extracted`].
    fn check_priors(&self, frame: &FrameInput<'_>) -> CoreResult<()> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        if let Some(prior) = frame.instance_prior {
            if (prior.width(), prior.height()) != (w, h) {
                return Err(CoreError::Shape {
                    what: "instance prior".into(),
                    expected: format!("{h}x{w}"),
                    got: format!("{}x{}", prior.height(), prior.width()),
                });
            }
        }
        if let Some(prior) = frame.motion_prior {
            self.check_len("motion prior", prior.len(), 1)?;
            if !all_within(prior, 0.0, 1.0) {
                // NaN is outside the range too, so this finds the value the pass failed on.
                let i = prior
                    .iter()
                    .position(|m| !(0.0..=1.0).contains(m))
                    .unwrap_or(0);
                return Err(CoreError::OutOfRange {
                    what: "motion prior".into(),
                    index: i,
                    value: f64::from(prior[i]),
                    expected: "a probability must lie in [0, 1]".into(),
                });
            }
        }
        Ok(())
    }

    fn pixel_index(&self, uv: [f32; 2]) -> Option<usize> {
        let (u, v) = (uv[0].round(), uv[1].round());
        let (w, h) = (self.camera.width as f32, self.camera.height as f32);
        if u >= 0.0 && v >= 0.0 && u < w && v < h {
            Some(v as usize * self.camera.width as usize + u as usize)
        } else {
            None
        }
    }

    fn depth_at(&self, depth: &[f32], uv: [f32; 2]) -> Option<f64> {
        let d = depth[self.pixel_index(uv)?] as f64;
        (d >= self.config.depth_min_m && d <= self.config.depth_max_m).then_some(d)
    }

    /// MP prior of a keypoint: the maximum of the prior image at its centre and on its FAST
    /// circle (radius `prior_support_radius_px`·scale^octave, 16 samples), 0 without a prior.
    fn prior_at(&self, prior: Option<&[f32]>, uv: [f32; 2], octave: u8) -> f64 {
        let Some(p) = prior else {
            return 0.0;
        };
        let sample = |u: f32, v: f32| self.pixel_index([u, v]).map_or(0.0, |i| p[i] as f64);
        let mut m = sample(uv[0], uv[1]);
        let radius = self.config.prior_support_radius_px * self.config.orb.level_scale(octave);
        if radius > 0.0 {
            for &(c, s) in FAST_CIRCLE.iter() {
                let (du, dv) = ((radius * c) as f32, (radius * s) as f32);
                m = m.max(sample(uv[0] + du, uv[1] + dv));
            }
        }
        m
    }

    /// Tracks one frame against `map` (which it extends at keyframes).
    pub fn track(&mut self, map: &mut SlamMap, frame: &FrameInput<'_>) -> CoreResult<FrameResult> {
        let extracted = self.extract(frame)?;
        self.track_checked(map, frame, extracted)
    }

    /// The half of [`Self::track`] that needs no map: the input checks, the grey image and
    /// its ORB features (the threaded system runs it before taking the map's lock).
    pub fn extract(&self, frame: &FrameInput<'_>) -> CoreResult<ExtractedFrame> {
        let t_start = Instant::now();
        self.check_input(frame)?;
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let gray = rgb_to_gray(frame.rgb, w, h)?;
        let features = self.extractor.extract(&gray, w, h)?;
        Ok(ExtractedFrame {
            gray,
            features,
            features_ms: ms(t_start),
            source: FrameIdentity::of(frame),
        })
    }

    /// [`Self::track`] on features [`Self::extract`] took from the same `frame`. Its priors
    /// are checked again (the caller may have refreshed them in between); its pixels only
    /// when `frame` lends other buffers than the extraction read.
    pub fn track_extracted(
        &mut self,
        map: &mut SlamMap,
        frame: &FrameInput<'_>,
        extracted: ExtractedFrame,
    ) -> CoreResult<FrameResult> {
        if extracted.source != FrameIdentity::of(frame) {
            self.check_pixels(frame)?;
        }
        self.check_priors(frame)?;
        self.track_checked(map, frame, extracted)
    }

    fn track_checked(
        &mut self,
        map: &mut SlamMap,
        frame: &FrameInput<'_>,
        extracted: ExtractedFrame,
    ) -> CoreResult<FrameResult> {
        let t_start = Instant::now();
        let ExtractedFrame {
            gray: gray_buf,
            features,
            features_ms,
            source: _,
        } = extracted;
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        // `rgb_to_gray` returned exactly w·h bytes.
        let gray = GrayView::new(&gray_buf, w, h).ok_or_else(|| CoreError::Shape {
            what: "grey image".into(),
            expected: format!("{h}x{w}"),
            got: format!("{} bytes", gray_buf.len()),
        })?;
        // Total time includes the extraction, wherever it ran.
        let t_start = t_start
            .checked_sub(std::time::Duration::from_secs_f64(features_ms / 1e3))
            .unwrap_or(t_start);
        self.motion.frame_index += 1;

        let mut result = FrameResult {
            timestamp: frame.timestamp,
            camera_from_world: Pose::identity(),
            state: TrackingState::Initialised,
            is_keyframe: false,
            n_features: features.len(),
            n_projected: 0,
            n_matches: 0,
            n_inliers: 0,
            inlier_support: 0.0,
            n_rejected_dynamic: 0,
            tau: self.config.pose.tau_min,
            mean_verified_error_px: 0.0,
            inconsistency: 0.0,
            features_ms,
            matching_ms: 0.0,
            pose_ms: 0.0,
            total_ms: 0.0,
            keypoints: features.keypoints.clone(),
            correspondence_uv: Vec::new(),
            correspondence_inlier: Vec::new(),
            keyframe: None,
        };

        let Some(last_pose) = self.motion.last_pose else {
            // First frame: it defines the world frame (unless a pose is given).
            let pose = frame.known_camera_from_world.unwrap_or_else(Pose::identity);
            result.camera_from_world = pose;
            let keyframe = KeyframeContext {
                features: &features,
                gray: &gray,
                gray_buf: &gray_buf,
                matched: &Matched::new(),
                correspondences: None,
                inconsistency: 0.0,
                mean_verified_error_px: 0.0,
            };
            result.keyframe = Some(self.insert_keyframe(map, &pose, frame, &keyframe));
            self.motion.last_pose = Some(pose);
            result.is_keyframe = true;
            result.total_ms = ms(t_start);
            return Ok(result);
        };

        let predicted = frame
            .known_camera_from_world
            .unwrap_or_else(|| renormalised(&(self.motion.velocity * last_pose)));
        let mut matched = Matched::new();
        // The correspondences the pose came from (keyframe MP update and packet).
        let mut used: Option<(Vec<Correspondence>, Vec<MatchOwner>)> = None;
        let mut guided = false;
        let mut estimate: Option<PoseEstimate> = None;
        let mut state = TrackingState::Tracking;

        if !self.motion.lost {
            // Guided matching at the normal window, then at a 3× wider one (fast turns).
            for radius_scale in [1.0, 3.0] {
                let t_match = Instant::now();
                let (corrs, owners, n_projected) = self.guided_correspondences(
                    map,
                    &predicted,
                    &features,
                    frame,
                    &gray,
                    radius_scale,
                );
                result.n_projected = n_projected;
                result.matching_ms += ms(t_match);
                let t_pose = Instant::now();
                if corrs.len() >= self.config.min_inliers {
                    if let Ok(est) =
                        refine_pose(&self.camera, &predicted, &corrs, None, &self.config.pose)
                    {
                        if est.support >= self.config.min_inliers as f64 {
                            result.n_matches = corrs.len();
                            result.correspondence_uv = correspondence_uvs(&corrs);
                            result.correspondence_inlier = est.inliers.clone();
                            matched = inlier_map(&owners, &corrs, &est);
                            estimate = Some(est);
                            used = Some((corrs, owners));
                            guided = true;
                        }
                    }
                }
                result.pose_ms += ms(t_pose);
                if estimate.is_some() {
                    break;
                }
            }
            if estimate.is_none() {
                // Fall back: descriptor matching against the last keyframe, RANSAC + LM.
                if let Some((est, corrs, owners)) =
                    self.relocalise(map, &features, frame, 1, &mut result)?
                {
                    result.n_matches = corrs.len();
                    matched = inlier_map(&owners, &corrs, &est);
                    estimate = Some(est);
                    used = Some((corrs, owners));
                    state = TrackingState::Recovered;
                }
            }
        } else if let Some((est, corrs, owners)) = self.relocalise(
            map,
            &features,
            frame,
            self.config.keyframe.max_keyframes,
            &mut result,
        )? {
            result.n_matches = corrs.len();
            matched = inlier_map(&owners, &corrs, &est);
            estimate = Some(est);
            used = Some((corrs, owners));
            state = TrackingState::Relocalised;
        }

        if let (None, Some(known)) = (&estimate, frame.known_camera_from_world) {
            // The given pose stands; no correspondences back it.
            result.camera_from_world = known;
            result.state = TrackingState::Tracking;
            result.inconsistency = 1.0;
            result.mean_verified_error_px = f64::NAN;
            self.motion.last_pose = Some(known);
            self.motion.lost = false;
            self.motion.frames_since_keyframe += 1;
            if self.needs_keyframe(&known, None) {
                let keyframe = KeyframeContext {
                    features: &features,
                    gray: &gray,
                    gray_buf: &gray_buf,
                    matched: &Matched::new(),
                    correspondences: None,
                    inconsistency: 1.0,
                    mean_verified_error_px: f64::NAN,
                };
                result.keyframe = Some(self.insert_keyframe(map, &known, frame, &keyframe));
                result.is_keyframe = true;
            }
            result.total_ms = ms(t_start);
            return Ok(result);
        }
        match estimate {
            Some(est) => {
                let pose = frame
                    .known_camera_from_world
                    .unwrap_or(est.camera_from_world);
                result.camera_from_world = pose;
                result.state = state;
                result.n_inliers = est.n_inliers;
                result.inlier_support = est.support;
                result.n_rejected_dynamic = est.n_rejected_dynamic;
                result.tau = est.tau;
                result.mean_verified_error_px = est.mean_verified_error_px;
                result.inconsistency = est.inconsistency;
                self.motion.velocity = if state == TrackingState::Tracking {
                    renormalised(&(pose * last_pose.inverse()))
                } else {
                    Pose::identity()
                };
                self.motion.last_pose = Some(pose);
                self.motion.lost = false;
                self.motion.frames_since_keyframe += 1;
                if self.needs_keyframe(&pose, Some(matched.len())) {
                    // MP updates are counted in keyframes (SPEC): under the prior source a
                    // point takes the prior of its latest geometrically verified observation.
                    if let (true, Some((corrs, owners)), FeatureMpSource::Prior) =
                        (guided, &used, map.config().feature_mp)
                    {
                        let observed = self.observed_priors(corrs, owners, &est, &features, frame);
                        for (id, mp) in observed {
                            if let Some(p) = map.keyframes.point_mut(id) {
                                p.motion_prob = mp;
                            }
                        }
                    }
                    let keyframe = KeyframeContext {
                        features: &features,
                        gray: &gray,
                        gray_buf: &gray_buf,
                        matched: &matched,
                        correspondences: used
                            .as_ref()
                            .map(|(c, o)| (c.as_slice(), o.as_slice(), &est.inliers[..])),
                        inconsistency: est.inconsistency,
                        mean_verified_error_px: est.mean_verified_error_px,
                    };
                    result.keyframe = Some(self.insert_keyframe(map, &pose, frame, &keyframe));
                    result.is_keyframe = true;
                }
            }
            None => {
                result.state = TrackingState::Lost;
                result.camera_from_world = predicted;
                result.inconsistency = 1.0;
                result.mean_verified_error_px = f64::NAN;
                self.motion.last_pose = Some(predicted);
                self.motion.velocity = Pose::identity();
                self.motion.lost = true;
            }
        }
        result.total_ms = ms(t_start);
        Ok(result)
    }

    /// Guided matches of the local map projected at `pose`; returns correspondences, the map
    /// point id and feature index behind each, and how many points projected into the image.
    fn guided_correspondences(
        &self,
        map: &SlamMap,
        pose: &Pose,
        features: &Features,
        frame: &FrameInput<'_>,
        gray: &GrayView<'_>,
        radius_scale: f32,
    ) -> (Vec<Correspondence>, Vec<(u64, usize)>, usize) {
        let oldest = map
            .keyframes
            .len()
            .saturating_sub(self.config.keyframe.local_window);
        let mut ids = Vec::new();
        let mut projections = Vec::new();
        for p in map.keyframes.points() {
            if p.last_keyframe < oldest {
                continue;
            }
            let pc = (pose * Point3::from(p.position_world)).coords;
            let Some(uv) = self.camera.project(&pc) else {
                continue;
            };
            if !self.camera.contains(&uv) {
                continue;
            }
            ids.push(p.id);
            projections.push(Projection {
                uv: [uv.x as f32, uv.y as f32],
                octave: p.octave,
                descriptor: p.descriptor,
            });
        }
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let matches = match_guided(
            &projections,
            features,
            w,
            h,
            &self.config.matching,
            radius_scale,
        );
        let mut corrs = Vec::with_capacity(matches.len());
        let mut owners = Vec::with_capacity(matches.len());
        for (pi, fi, _) in matches {
            let id = ids[pi];
            let Some(point) = map.keyframes.point(id) else {
                continue;
            };
            let mut corr = self.correspondence(map, point, features, fi, frame);
            if let Some(uv) = self.aligned_keypoint(point, &corr, pose, gray) {
                corr.uv = uv;
                corr.aligned = true;
                corr.depth = self.depth_at(frame.depth, [uv.x as f32, uv.y as f32]);
            }
            corrs.push(corr);
            owners.push((id, fi));
        }
        (corrs, owners, projections.len())
    }

    /// The keypoint of `corr` aligned to `point`'s reference patch (module `subpixel`), with
    /// the patch warp the pose `camera_from_world` predicts; `None` keeps the keypoint.
    fn aligned_keypoint(
        &self,
        point: &MapPoint,
        corr: &Correspondence,
        camera_from_world: &Pose,
        gray: &GrayView<'_>,
    ) -> Option<Vector2<f64>> {
        let cfg = &self.config.subpixel;
        let reference = point.reference.as_ref().filter(|_| cfg.enabled)?;
        let (_, warp) = predicted_warp(
            &self.camera,
            &reference.camera_from_world,
            reference.uv,
            reference.depth,
            camera_from_world,
        )?;
        let max_shift = cfg.max_shift_px * self.config.orb.level_scale(corr.octave);
        let (uv, score) = align_patch(gray, &reference.patch, &warp, corr.uv, max_shift, cfg)?;
        (score >= cfg.min_zncc).then_some(uv)
    }

    fn correspondence(
        &self,
        map: &SlamMap,
        point: &MapPoint,
        features: &Features,
        fi: usize,
        frame: &FrameInput<'_>,
    ) -> Correspondence {
        let kp = features.keypoints[fi];
        let point_mp = map.point_motion_prob(point);
        let motion_prob = match map.config().feature_mp {
            FeatureMpSource::Prior | FeatureMpSource::MapAndPrior => {
                point_mp.max(self.prior_at(frame.motion_prior, kp, features.octaves[fi]))
            }
            FeatureMpSource::Map => point_mp,
        };
        Correspondence {
            point_world: point.position_world,
            uv: Vector2::new(kp[0] as f64, kp[1] as f64),
            depth: self.depth_at(frame.depth, kp),
            octave: features.octaves[fi],
            aligned: false,
            motion_prob,
        }
    }

    /// The frame's MP prior at the keypoints of the correspondences that agree with the final
    /// pose (reprojection χ² inlier), MP-rejected ones included: the latest
    /// evidence about their map points. Empty without a prior.
    fn observed_priors(
        &self,
        corrs: &[Correspondence],
        owners: &[(u64, usize)],
        est: &PoseEstimate,
        features: &Features,
        frame: &FrameInput<'_>,
    ) -> Vec<(u64, f64)> {
        if frame.motion_prior.is_none() {
            return Vec::new();
        }
        corrs
            .iter()
            .zip(owners)
            .filter(|(c, _)| {
                // The pose's own inlier test on the reprojection: χ²(2 dof, 95 %) = 5.991 with
                // σ of the correspondence's keypoint (aligned or on its pyramid grid).
                let sigma = self.config.pose.pixel_sigma(c);
                let e = reprojection_error(&self.camera, &est.camera_from_world, c);
                e * e < CHI2_2DOF * sigma * sigma
            })
            .map(|(_, &(id, fi))| {
                let kp = features.keypoints[fi];
                (
                    id,
                    self.prior_at(frame.motion_prior, kp, features.octaves[fi]),
                )
            })
            .collect()
    }

    /// Descriptor matching against up to `max_keyframes` stored keyframes (newest first),
    /// RANSAC + LM; the first keyframe giving enough inliers wins.
    #[allow(clippy::type_complexity)]
    fn relocalise(
        &self,
        map: &SlamMap,
        features: &Features,
        frame: &FrameInput<'_>,
        max_keyframes: usize,
        result: &mut FrameResult,
    ) -> CoreResult<Option<(PoseEstimate, Vec<Correspondence>, Vec<MatchOwner>)>> {
        for kf in map.keyframes.newest(max_keyframes) {
            let t_match = Instant::now();
            let (descriptors, point_ids): (Vec<_>, Vec<_>) = kf
                .features
                .iter()
                .filter_map(|f| f.point_id.map(|id| (f.descriptor, id)))
                .unzip();
            let matches =
                match_brute_force(&features.descriptors, &descriptors, &self.config.matching);
            let mut corrs = Vec::new();
            let mut owners = Vec::new();
            for (fi, ki, _) in matches {
                let id = point_ids[ki];
                let Some(p) = map.keyframes.point(id) else {
                    continue;
                };
                corrs.push(self.correspondence(map, p, features, fi, frame));
                owners.push((id, fi));
            }
            result.matching_ms += ms(t_match);
            let t_pose = Instant::now();
            let attempt = (|| -> CoreResult<Option<PoseEstimate>> {
                if corrs.len() < self.config.min_relocalisation_inliers {
                    return Ok(None);
                }
                let seed = self.motion.frame_index as u64;
                let Some((init, support)) =
                    ransac_pose(&self.camera, &corrs, None, &self.config.pose, seed)?
                else {
                    return Ok(None);
                };
                if support < self.config.min_relocalisation_inliers as f64 {
                    return Ok(None);
                }
                let est = refine_pose(&self.camera, &init, &corrs, None, &self.config.pose)?;
                let support = view_consistent_support(
                    &est,
                    &corrs,
                    &kf.camera_from_world,
                    self.config.max_view_angle_deg,
                    &self.config.pose,
                );
                Ok((support >= self.config.min_relocalisation_inliers as f64).then_some(est))
            })();
            result.pose_ms += ms(t_pose);
            match attempt {
                Ok(Some(est)) => {
                    result.correspondence_uv = correspondence_uvs(&corrs);
                    result.correspondence_inlier = est.inliers.clone();
                    return Ok(Some((est, corrs, owners)));
                }
                Ok(None) | Err(CoreError::TooFewSamples { .. }) => continue,
                Err(e) => return Err(e),
            }
        }
        Ok(None)
    }

    /// Inverse variance of a depth observation at `z` (the pose's depth σ model).
    fn observation_weight(&self, z: f64) -> f64 {
        let sigma = self.config.pose.depth_sigma(z);
        1.0 / (sigma * sigma)
    }

    /// `n_tracked` is `None` for a known pose, which no matches back: only motion and the
    /// frame count decide then.
    fn needs_keyframe(&self, pose: &Pose, n_tracked: Option<usize>) -> bool {
        let kc = &self.config.keyframe;
        let rel = pose * self.motion.last_keyframe_pose.inverse();
        let moved = rel.inverse().translation.vector.norm() > kc.max_translation_m;
        let turned = rel.rotation.angle().to_degrees() > kc.max_rotation_deg;
        // Covisibility: the frame shares too few points with the last keyframe's.
        let thin = n_tracked.is_some_and(|n| {
            (n as f64) < kc.min_tracked_ratio * self.motion.last_keyframe_points as f64
        });
        moved || turned || thin || self.motion.frames_since_keyframe >= kc.max_frames
    }

    /// Makes the frame a keyframe: hands the store what each feature observed (fusion of
    /// matched points, new points for unmatched features with depth, retirement happen there),
    /// and returns the keyframe packet with e(p) against t* (chosen before this keyframe joins
    /// the store).
    fn insert_keyframe(
        &mut self,
        map: &mut SlamMap,
        pose: &Pose,
        frame: &FrameInput<'_>,
        kf: &KeyframeContext<'_>,
    ) -> KeyframePacket {
        let features = kf.features;
        let world_from_camera = pose.inverse();
        // e(p) against t* for every correspondence the pose came from.
        let mut errors: HashMap<usize, Option<f32>> = HashMap::new();
        let mut matches = Vec::new();
        let mut covisible = None;
        if let Some((corrs, owners, inliers)) = kf.correspondences {
            let ids: HashSet<u64> = owners.iter().map(|(id, _)| *id).collect();
            covisible = covisible_keyframe(
                &map.keyframes,
                pose,
                &ids,
                self.config.keyframe.max_keyframes,
                map.config().covisible_min_baseline_m,
            );
            let pairs: Vec<([f32; 2], u64)> = owners
                .iter()
                .map(|&(id, fi)| (features.keypoints[fi], id))
                .collect();
            let e = covisible.map_or_else(
                || vec![None; pairs.len()],
                |t| covisible_errors(&self.camera, &map.keyframes, t, pose, &pairs),
            );
            for (k, (&(id, fi), _)) in owners.iter().zip(corrs).enumerate() {
                errors.insert(fi, e[k]);
                matches.push(PacketMatch {
                    feature: fi,
                    point_id: id,
                    inlier: inliers.get(k).copied().unwrap_or(false),
                });
            }
        }
        // Features the pose did not use: e(p) by descriptor match against t*.
        if let Some(t) = covisible {
            let unmatched: Vec<usize> = (0..features.len())
                .filter(|fi| !errors.contains_key(fi))
                .collect();
            let query: Vec<([f32; 2], _)> = unmatched
                .iter()
                .map(|&fi| (features.keypoints[fi], features.descriptors[fi]))
                .collect();
            let e = descriptor_errors(
                &self.camera,
                &map.keyframes,
                t,
                pose,
                &query,
                &self.config.matching,
                DESCRIPTOR_MATCH_WINDOW_PX,
            );
            for (fi, e) in unmatched.into_iter().zip(e) {
                if e.is_some() {
                    errors.insert(fi, e);
                }
            }
        }
        let mut inserts = Vec::with_capacity(features.len());
        let mut observations = Vec::with_capacity(features.len());
        for fi in 0..features.len() {
            let kp = features.keypoints[fi];
            let octave = features.octaves[fi];
            let depth = self.depth_at(frame.depth, kp);
            let prior_mp = self.prior_at(frame.motion_prior, kp, octave);
            let mut insert = FeatureInsert {
                uv: kp,
                octave,
                descriptor: features.descriptors[fi],
                depth,
                prior_mp,
                matched: None,
                created: None,
            };
            if let Some(m) = kf.matched.get(&fi) {
                // The observation at the correspondence's (sub-pixel aligned) position.
                let observed = m.depth.map(|z| {
                    let pc = self.camera.unproject(m.uv.x, m.uv.y, z);
                    (
                        (world_from_camera * Point3::from(pc)).coords,
                        self.observation_weight(z),
                    )
                });
                insert.matched = Some((m.point_id, observed));
            } else if let Some(z) = depth {
                let pc = self.camera.unproject(kp[0] as f64, kp[1] as f64, z);
                let reference = extract_patch(kf.gray, [kp[0] as f64, kp[1] as f64]).map(|patch| {
                    PatchReference {
                        camera_from_world: *pose,
                        uv: [kp[0] as f64, kp[1] as f64],
                        depth: z,
                        patch,
                    }
                });
                insert.created = Some((
                    (world_from_camera * Point3::from(pc)).coords,
                    self.observation_weight(z),
                    reference,
                ));
            }
            inserts.push(insert);
            observations.push(FeatureObservation {
                uv: kp,
                level: octave,
                reprojection_error: errors.get(&fi).copied().flatten(),
            });
        }
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let images = KeyframeImages {
            width: w,
            height: h,
            rgb: frame.rgb.to_vec(),
            gray: kf.gray_buf.to_vec(),
            depth: frame.depth.to_vec(),
        };
        let id = map.keyframes.insert(
            frame.timestamp,
            *pose,
            &inserts,
            frame.instance_prior.cloned(),
            frame.prior_refreshed,
            Some(images),
            self.point_retention(),
        );
        self.motion.last_keyframe_pose = *pose;
        self.motion.last_keyframe_points = map.keyframes.last().map_or(0, |k| {
            k.features.iter().filter(|f| f.point_id.is_some()).count()
        });
        self.motion.frames_since_keyframe = 0;
        KeyframePacket {
            keyframe: id,
            timestamp: frame.timestamp,
            camera_from_world: *pose,
            covisible_keyframe: covisible,
            features: observations,
            matches,
            inconsistency: kf.inconsistency,
            mean_verified_error_px: kf.mean_verified_error_px,
        }
    }
}

/// What a new keyframe's insertion reads besides the frame.
struct KeyframeContext<'a> {
    features: &'a Features,
    gray: &'a GrayView<'a>,
    gray_buf: &'a [u8],
    matched: &'a Matched,
    /// The correspondences, their owners and pose-inlier flags (`None` for the first frame).
    correspondences: Option<(&'a [Correspondence], &'a [MatchOwner], &'a [bool])>,
    inconsistency: f64,
    mean_verified_error_px: f64,
}

fn inlier_map(owners: &[(u64, usize)], corrs: &[Correspondence], est: &PoseEstimate) -> Matched {
    owners
        .iter()
        .zip(corrs)
        .zip(&est.inliers)
        .filter(|(_, inl)| **inl)
        .map(|((&(point_id, fi), c), _)| {
            (
                fi,
                MatchedObservation {
                    point_id,
                    uv: c.uv,
                    depth: c.depth,
                },
            )
        })
        .collect()
}

/// Whether every value lies in `[lo, hi]` (NaN fails): branch-free over fixed chunks, so it
/// vectorises, unlike a short-circuiting `position` scan.
fn all_within(values: &[f32], lo: f32, hi: f32) -> bool {
    values
        .chunks(256)
        .all(|chunk| chunk.iter().fold(true, |ok, &v| ok & (v >= lo) & (v <= hi)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::se3;
    use crate::geometry::so3;
    use crate::tracking::test_scene::{render, Actor};
    use nalgebra::Vector3;

    /// A map under the prior feature-MP source (what these tests were written against).
    fn prior_map() -> SlamMap {
        SlamMap::new(crate::map::MapConfig {
            feature_mp: FeatureMpSource::Prior,
            ..crate::map::MapConfig::default()
        })
        .unwrap()
    }

    fn camera() -> PinholeCamera {
        PinholeCamera::new(320.0, 320.0, 159.5, 119.5, 320, 240).unwrap()
    }

    fn vga_camera() -> PinholeCamera {
        PinholeCamera::new(525.0, 525.0, 319.5, 239.5, 640, 480).unwrap()
    }

    /// camera_from_world of frame i of a smooth hand-held-like path.
    fn path(i: usize) -> Pose {
        let t = i as f64;
        let world_from_camera = se3::from_rt(
            so3::exp(&Vector3::new(0.004 * t, 0.006 * t, -0.002 * t)).matrix(),
            &Vector3::new(0.012 * t, -0.005 * t, 0.01 * t),
        );
        world_from_camera.inverse()
    }

    fn small_config() -> TrackingConfig {
        let mut c = TrackingConfig::default();
        c.orb.n_features = 600;
        c
    }

    #[test]
    fn principal_point_outside_the_image_is_refused_naming_it() {
        for (cx, cy, name) in [
            (1.0e12, 239.5, "cx"),
            (319.5, -3.0, "cy"),
            (640.5, 239.5, "cx"),
        ] {
            let camera = PinholeCamera::new(525.0, 525.0, cx, cy, 640, 480).unwrap();
            let err = Tracker::new(camera, TrackingConfig::default())
                .err()
                .unwrap();
            assert!(err.to_string().contains(&format!("camera {name}")), "{err}");
        }
        // The image border itself is inside (a cropped image may put it there).
        let edge = PinholeCamera::new(525.0, 525.0, 640.0, 0.0, 640, 480).unwrap();
        assert!(Tracker::new(edge, TrackingConfig::default()).is_ok());
    }

    #[test]
    fn keypoint_prior_is_the_maximum_over_its_fast_circle() {
        // A mover occupies columns ≥ 100 (prior 1), the rest is background (0.05).
        let (w, h) = (320usize, 240usize);
        let prior: Vec<f32> = (0..w * h)
            .map(|i| if i % w >= 100 { 1.0 } else { 0.05 })
            .collect();
        let bg = f64::from(0.05f32);
        let tracker = Tracker::new(camera(), small_config()).unwrap();
        let at = |u: f32, octave: u8| tracker.prior_at(Some(&prior), [u, 120.0], octave);
        // Centre 2 px off the silhouette: the FAST circle (radius 3) reaches onto the mover.
        assert_eq!(at(98.0, 0), 1.0);
        assert_eq!(at(96.0, 0), bg);
        // At octave 3 the circle is 3·1.2³ = 5.2 px wide.
        assert_eq!(at(95.0, 3), 1.0);
        assert_eq!(at(94.0, 3), bg);
        assert_eq!(tracker.prior_at(None, [98.0, 120.0], 0), 0.0);
        // Radius 0: the centre pixel only (the behaviour before the support circle).
        let mut centre_only = small_config();
        centre_only.prior_support_radius_px = 0.0;
        let tracker = Tracker::new(camera(), centre_only).unwrap();
        assert_eq!(tracker.prior_at(Some(&prior), [98.0, 120.0], 0), bg);
        assert_eq!(tracker.prior_at(Some(&prior), [100.0, 120.0], 0), 1.0);
        // Circle samples outside the image are ignored, not a panic.
        assert_eq!(tracker.prior_at(Some(&prior), [1.0, 1.0], 7), bg);
        let mut bad = small_config();
        bad.prior_support_radius_px = -1.0;
        assert!(Tracker::new(camera(), bad).is_err());
    }

    fn errors(est: &Pose, truth: &Pose) -> (f64, f64) {
        let d = est.inverse() * truth;
        (d.rotation.angle().to_degrees(), d.translation.vector.norm())
    }

    fn input<'a>(
        r: &'a crate::tracking::test_scene::Rendered,
        prior: Option<&'a [f32]>,
        t: f64,
    ) -> FrameInput<'a> {
        FrameInput {
            timestamp: t,
            rgb: &r.rgb,
            depth: &r.depth,
            motion_prior: prior,
            instance_prior: None,
            prior_refreshed: false,
            known_camera_from_world: None,
        }
    }

    #[test]
    fn tracks_a_textured_room_sequence() {
        let cam = vga_camera();
        let mut tracker = Tracker::new(cam, TrackingConfig::default()).unwrap();
        let mut map = prior_map();
        let world_from_first = path(0).inverse();
        let mut worst = (0.0f64, 0.0f64);
        for i in 0..25 {
            let r = render(&cam, &path(i), None);
            let res = tracker.track(&mut map, &input(&r, None, i as f64)).unwrap();
            if i == 0 {
                assert_eq!(res.state, TrackingState::Initialised);
                continue;
            }
            assert_eq!(res.state, TrackingState::Tracking, "frame {i}");
            // The tracker's world is the first camera.
            let truth = path(i) * world_from_first;
            let (r_err, t_err) = errors(&res.camera_from_world, &truth);
            worst = (worst.0.max(r_err), worst.1.max(t_err));
            assert!(res.n_inliers >= 50, "frame {i}: {} inliers", res.n_inliers);
            assert!(
                res.inconsistency < 0.5,
                "frame {i}: R_t {}",
                res.inconsistency
            );
        }
        assert!(worst.0 < 0.3 && worst.1 < 0.01, "worst {worst:?} (deg, m)");
        assert!(map.keyframes.len() >= 2);
    }

    /// At frame `i`: a box 1.5–1.9 m in front of the camera, `width` m wide, from y = −0.3 m
    /// to `bottom`, sliding 4 cm per frame to the right.
    fn sliding_box(i: usize, width: f64, bottom: f64) -> Actor {
        let x = -0.4 + 0.04 * i as f64;
        Actor {
            min: Vector3::new(x, -0.3, 1.5),
            max: Vector3::new(x + width, bottom, 1.9),
        }
    }

    /// Worst pose error (deg, m) over a still camera watching a box slide 4 cm per frame.
    fn moving_box_run(with_prior: bool) -> (f64, f64, usize) {
        let cam = camera();
        let still = path(0);
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = prior_map();
        let mut worst = (0.0f64, 0.0f64, usize::MAX);
        for i in 0..12 {
            // A box a third of the view.
            let r = render(&cam, &still, Some(&sliding_box(i, 0.6, 0.6)));
            let prior: Vec<f32> = r
                .actor_mask
                .iter()
                .map(|&m| if m { 1.0 } else { 0.05 })
                .collect();
            let prior = with_prior.then_some(prior.as_slice());
            let res = tracker
                .track(&mut map, &input(&r, prior, i as f64))
                .unwrap();
            if i > 0 {
                assert_ne!(res.state, TrackingState::Lost, "frame {i}");
                let (r_err, t_err) = errors(&res.camera_from_world, &Pose::identity());
                worst = (
                    worst.0.max(r_err),
                    worst.1.max(t_err),
                    worst.2.min(res.n_rejected_dynamic),
                );
            }
        }
        worst
    }

    #[test]
    fn motion_prior_keeps_moving_box_out_of_the_pose() {
        let (r_with, t_with, min_rejected) = moving_box_run(true);
        assert!(
            r_with < 0.1 && t_with < 0.005,
            "with prior: {r_with} deg {t_with} m"
        );
        assert!(min_rejected > 0);
        let (r_without, t_without, _) = moving_box_run(false);
        eprintln!(
            "moving box: with prior {r_with} deg {t_with} m, without {r_without} deg {t_without} m"
        );
    }

    #[test]
    fn rotation_stays_a_rotation_over_long_runs() {
        // Regression: without renormalisation the quaternion norm error triples per frame.
        let cam = camera();
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = prior_map();
        let frames: Vec<_> = (0..3).map(|i| render(&cam, &path(i), None)).collect();
        for i in 0..80 {
            let k = [0, 1, 2, 1][i % 4];
            let res = tracker
                .track(&mut map, &input(&frames[k], None, i as f64))
                .unwrap();
            let norm = res.camera_from_world.rotation.into_inner().norm();
            assert!((norm - 1.0).abs() < 1e-12, "frame {i}: |q| = {norm}");
            if i > 0 {
                assert_ne!(res.state, TrackingState::Lost, "frame {i}");
            }
        }
    }

    #[test]
    fn loses_track_on_a_blank_frame_and_relocalises() {
        let cam = camera();
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = prior_map();
        let world_from_first = path(0).inverse();
        for i in 0..4 {
            let r = render(&cam, &path(i), None);
            tracker.track(&mut map, &input(&r, None, i as f64)).unwrap();
        }
        let (w, h) = (cam.width as usize, cam.height as usize);
        let blank_rgb = vec![128u8; w * h * 3];
        let blank_depth = vec![0f32; w * h];
        let lost = tracker
            .track(
                &mut map,
                &FrameInput {
                    timestamp: 4.0,
                    rgb: &blank_rgb,
                    depth: &blank_depth,
                    motion_prior: None,
                    instance_prior: None,
                    prior_refreshed: false,
                    known_camera_from_world: None,
                },
            )
            .unwrap();
        assert_eq!(lost.state, TrackingState::Lost);
        assert!(lost.inconsistency == 1.0);
        let r = render(&cam, &path(3), None);
        let back = tracker.track(&mut map, &input(&r, None, 5.0)).unwrap();
        assert_eq!(back.state, TrackingState::Relocalised);
        let (r_err, t_err) = errors(&back.camera_from_world, &(path(3) * world_from_first));
        // 320×240 with walls 4 m away: one pixel is 1.25 cm there.
        assert!(r_err < 0.3 && t_err < 0.02, "{r_err} deg {t_err} m");
    }

    #[test]
    fn bad_frames_are_errors() {
        let cam = camera();
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = prior_map();
        let r = render(&cam, &path(0), None);
        let short = &r.rgb[..100];
        let e = tracker
            .track(
                &mut map,
                &FrameInput {
                    timestamp: 0.0,
                    rgb: short,
                    depth: &r.depth,
                    motion_prior: None,
                    instance_prior: None,
                    prior_refreshed: false,
                    known_camera_from_world: None,
                },
            )
            .unwrap_err();
        assert!(e.to_string().contains("rgb"), "{e}");
        let mut nan_depth = r.depth.clone();
        nan_depth[7] = f32::NAN;
        assert!(tracker.track(&mut map, &input(&r, None, f64::NAN)).is_err());
        let e = tracker
            .track(
                &mut map,
                &FrameInput {
                    timestamp: 0.0,
                    rgb: &r.rgb,
                    depth: &nan_depth,
                    motion_prior: None,
                    instance_prior: None,
                    prior_refreshed: false,
                    known_camera_from_world: None,
                },
            )
            .unwrap_err();
        assert!(matches!(e, CoreError::NonFinite { index: 7, .. }), "{e}");
        let prior = vec![2.0f32; r.depth.len()];
        assert!(tracker
            .track(&mut map, &input(&r, Some(&prior), 0.0))
            .is_err());
        // Each bad value is named at its own index, wherever it falls in the fast check's
        // chunks (the last pixel included).
        let last = r.depth.len() - 1;
        for (index, value) in [
            (300, -0.5f32),
            (last, f32::INFINITY),
            (257, f32::NEG_INFINITY),
        ] {
            let mut bad_depth = r.depth.clone();
            bad_depth[index] = value;
            let frame = FrameInput {
                depth: &bad_depth,
                ..input(&r, None, 0.0)
            };
            let e = tracker.track(&mut map, &frame).unwrap_err();
            let named = match e {
                CoreError::NonFinite { index: i, .. } => value.is_infinite() && i == index,
                CoreError::OutOfRange { index: i, .. } => value < 0.0 && i == index,
                _ => false,
            };
            assert!(named, "{value} at {index}: {e}");
        }
        let mut nan_prior = vec![0.5f32; r.depth.len()];
        nan_prior[last] = f32::NAN;
        let e = tracker
            .track(&mut map, &input(&r, Some(&nan_prior), 0.0))
            .unwrap_err();
        assert!(
            matches!(e, CoreError::OutOfRange { index, .. } if index == last),
            "{e}"
        );
        assert!(map
            .keyframes
            .set_point_motion_probabilities(&[(0, 1.5)])
            .is_err());
    }

    #[test]
    fn tracking_extracted_features_checks_what_the_extraction_did_not_see() {
        let cam = camera();
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = prior_map();
        let r = render(&cam, &path(0), None);
        // A prior that arrives between the extraction and the tracking is checked.
        let extracted = tracker.extract(&input(&r, None, 0.0)).unwrap();
        let bad_prior = vec![2.0f32; r.depth.len()];
        let e = tracker
            .track_extracted(&mut map, &input(&r, Some(&bad_prior), 0.0), extracted)
            .unwrap_err();
        assert!(e.to_string().contains("motion prior"), "{e}");
        // Features handed over with other pixel buffers: those pixels are checked.
        let extracted = tracker.extract(&input(&r, None, 0.0)).unwrap();
        let mut nan_depth = r.depth.clone();
        nan_depth[11] = f32::NAN;
        let other = FrameInput {
            depth: &nan_depth,
            ..input(&r, None, 0.0)
        };
        let e = tracker
            .track_extracted(&mut map, &other, extracted)
            .unwrap_err();
        assert!(matches!(e, CoreError::NonFinite { index: 11, .. }), "{e}");
        // The frame the features came from tracks as `track` does.
        let extracted = tracker.extract(&input(&r, None, 0.0)).unwrap();
        let res = tracker
            .track_extracted(&mut map, &input(&r, None, 0.0), extracted)
            .unwrap();
        let mut fresh = Tracker::new(cam, small_config()).unwrap();
        let direct = fresh
            .track(&mut prior_map(), &input(&r, None, 0.0))
            .unwrap();
        assert_eq!(res.camera_from_world, direct.camera_from_world);
        assert_eq!(res.state, direct.state);
    }

    #[test]
    fn motion_probabilities_from_the_mp_engine_reach_map_points() {
        let cam = camera();
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = prior_map();
        let r = render(&cam, &path(0), None);
        tracker.track(&mut map, &input(&r, None, 0.0)).unwrap();
        let ids: Vec<u64> = map.keyframes.points().map(|p| p.id).take(10).collect();
        assert_eq!(ids.len(), 10);
        let updates: Vec<(u64, f64)> = ids.iter().map(|&id| (id, 0.9)).collect();
        assert_eq!(
            map.keyframes
                .set_point_motion_probabilities(&updates)
                .unwrap(),
            10
        );
        let n_high = map
            .keyframes
            .points()
            .filter(|p| p.motion_prob == 0.9)
            .count();
        assert_eq!(n_high, 10);
        assert_eq!(
            map.keyframes
                .set_point_motion_probabilities(&[(u64::MAX, 0.5)])
                .unwrap(),
            0
        );
    }
    /// Points created at frame 0 under a prior of 1 on the left half of the image, tracked
    /// `frames` more frames along the moving path with a background-only prior (or the same
    /// left-half prior): (share of them now at the background prior 0.05, their number,
    /// keyframes).
    fn stale_prior_run(frames: usize, later_prior_left: bool) -> (f64, usize, usize) {
        let cam = camera();
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = prior_map();
        let (w, h) = (cam.width as usize, cam.height as usize);
        let left_half: Vec<f32> = (0..w * h)
            .map(|i| if i % w < w / 2 { 1.0 } else { 0.05 })
            .collect();
        let background = vec![0.05f32; w * h];
        let r = render(&cam, &path(0), None);
        tracker
            .track(&mut map, &input(&r, Some(&left_half), 0.0))
            .unwrap();
        let first: Vec<u64> = map
            .keyframes
            .points()
            .filter(|p| p.motion_prob == 1.0)
            .map(|p| p.id)
            .collect();
        assert!(first.len() > 50, "{} points under the prior", first.len());
        for i in 1..=frames {
            let r = render(&cam, &path(i), None);
            let later = if later_prior_left {
                &left_half
            } else {
                &background
            };
            let res = tracker
                .track(&mut map, &input(&r, Some(later), i as f64))
                .unwrap();
            assert_eq!(res.state, TrackingState::Tracking, "frame {i}");
        }
        let relabelled = first
            .iter()
            .filter(|id| {
                map.keyframes
                    .point(**id)
                    .is_some_and(|p| (p.motion_prob - 0.05).abs() < 1e-6)
            })
            .count();
        (
            relabelled as f64 / first.len() as f64,
            first.len(),
            map.keyframes.len(),
        )
    }

    #[test]
    fn map_point_mp_follows_its_latest_verified_observation() {
        // The static points under the frame-0 prior are re-observed, agree with the pose and
        // see the background prior: their MP drops to it at the next keyframes.
        let (share, n, keyframes) = stale_prior_run(20, false);
        assert!(keyframes >= 3, "{keyframes} keyframes");
        assert!(share > 0.5, "{share} of {n} points relabelled");
        // Control: while the prior still covers the left half, only points the camera motion
        // carried across the border are relabelled.
        let (control, _, _) = stale_prior_run(20, true);
        eprintln!("relabelled: {share} with a background prior, {control} with the same prior");
        assert!(control < 0.5 * share, "control {control}");
    }

    #[test]
    fn a_moving_object_keeps_its_mp_when_the_prior_misses_it() {
        // Segmentation sees the box (a sixth of the view) only at frame 0; its points never
        // agree with the static pose afterwards, so no later (missing) prior relabels them.
        let cam = camera();
        let still = path(0);
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = prior_map();
        let mut box_ids = Vec::new();
        for i in 0..12 {
            let r = render(&cam, &still, Some(&sliding_box(i, 0.3, 0.3)));
            let prior: Vec<f32> = r
                .actor_mask
                .iter()
                .map(|&m| if m && i == 0 { 1.0 } else { 0.05 })
                .collect();
            let res = tracker
                .track(&mut map, &input(&r, Some(&prior), i as f64))
                .unwrap();
            if i == 0 {
                box_ids = map
                    .keyframes
                    .points()
                    .filter(|p| p.motion_prob == 1.0)
                    .map(|p| p.id)
                    .collect();
            } else {
                assert_ne!(res.state, TrackingState::Lost, "frame {i}");
            }
        }
        assert!(map.keyframes.len() >= 2);
        assert!(box_ids.len() > 20, "{} box points", box_ids.len());
        let kept = box_ids
            .iter()
            .filter(|id| {
                map.keyframes
                    .point(**id)
                    .is_some_and(|p| p.motion_prob == 1.0)
            })
            .count();
        eprintln!("{kept} of {} box points kept MP 1", box_ids.len());
        assert!(
            kept as f64 >= 0.9 * box_ids.len() as f64,
            "{kept} of {} box points kept MP 1",
            box_ids.len()
        );
    }

    #[test]
    fn keyframes_fuse_a_point_by_inverse_depth_variance() {
        let cam = camera();
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = prior_map();
        let (w, h) = (cam.width as usize, cam.height as usize);
        let grey = vec![128u8; w * h];
        let gray = GrayView::new(&grey, w, h).unwrap();
        let rgb = vec![128u8; w * h * 3];
        let features = Features {
            keypoints: vec![[100.0, 80.0]],
            angles: vec![0.0],
            octaves: vec![0],
            descriptors: vec![[0u8; 32]],
        };
        // First keyframe (the world frame): the point at 1.0 m on the ray through (100, 80).
        let d1 = vec![1.0f32; w * h];
        let f1 = FrameInput {
            timestamp: 0.0,
            rgb: &rgb,
            depth: &d1,
            motion_prior: None,
            instance_prior: None,
            prior_refreshed: false,
            known_camera_from_world: None,
        };
        let context = |matched| KeyframeContext {
            features: &features,
            gray: &gray,
            gray_buf: &grey,
            matched,
            correspondences: None,
            inconsistency: 0.0,
            mean_verified_error_px: 0.0,
        };
        let nothing = Matched::new();
        tracker.insert_keyframe(&mut map, &Pose::identity(), &f1, &context(&nothing));
        let id = map.keyframes.points().next().unwrap().id;
        let first = cam.unproject(100.0, 80.0, 1.0);
        // Second keyframe: moved and turned, sees the point at its true (sub-pixel) projection
        // but 0.8 m too deep.
        let pose2 = se3::from_rt(
            so3::exp(&Vector3::new(0.02, -0.03, 0.01)).matrix(),
            &Vector3::new(-0.1, 0.02, 0.05),
        );
        let in_second = (pose2 * Point3::from(first)).coords;
        let uv2 = cam.project(&in_second).unwrap();
        let z2 = in_second.z + 0.8;
        let d2 = vec![z2 as f32; w * h];
        let f2 = FrameInput {
            timestamp: 1.0,
            rgb: &rgb,
            depth: &d2,
            motion_prior: None,
            instance_prior: None,
            prior_refreshed: false,
            known_camera_from_world: None,
        };
        // As the correspondence carries it: the sensor depth at uv2 (stored as f32).
        let observation = MatchedObservation {
            point_id: id,
            uv: uv2,
            depth: tracker.depth_at(&d2, [uv2.x as f32, uv2.y as f32]),
        };
        let matched: Matched = [(0usize, observation)].into_iter().collect();
        tracker.insert_keyframe(&mut map, &pose2, &f2, &context(&matched));
        let p = map.keyframes.point(id).unwrap();
        // σ_z = max(0.0025 z², 5 mm): inverse-variance mean of the two world positions.
        let weight = |z: f64| 1.0 / (0.0025 * z * z).max(0.005).powi(2);
        let z2_stored = z2 as f32 as f64;
        let second =
            (pose2.inverse() * Point3::from(cam.unproject(uv2.x, uv2.y, z2_stored))).coords;
        let (w1, w2) = (weight(1.0), weight(z2_stored));
        let expected = (first * w1 + second * w2) / (w1 + w2);
        assert!(
            (p.position_world - expected).norm() < 1e-9,
            "{:?} vs {expected:?}",
            p.position_world
        );
        assert!((p.fusion_weight - (w1 + w2)).abs() < 1e-6 * (w1 + w2));
        // The fused point lies between the two observations, nearer the more certain first one.
        let (d_first, d_second) = (
            (p.position_world - first).norm(),
            (p.position_world - second).norm(),
        );
        assert!(d_first < d_second && d_first > 0.0);
        // The reference patch stays the first view's.
        assert_eq!(p.reference.as_ref().map(|r| r.depth), Some(1.0));
    }

    /// e(p) and t* of every keyframe packet against an independent computation: t* from the
    /// store's poses and shared points, e(p) by back-projecting t*'s keypoint with the
    /// rendered depth of t*'s frame, moving it with the two keyframe poses and projecting.
    #[test]
    fn keyframe_packets_carry_e_against_the_covisible_keyframe() {
        let cam = vga_camera();
        let mut tracker = Tracker::new(cam, TrackingConfig::default()).unwrap();
        let mut map = prior_map();
        let mut depth_of_frame = Vec::new();
        let (mut checked, mut packets_with_t) = (0usize, 0usize);
        let mut all_e = Vec::new();
        for i in 0..24 {
            let r = render(&cam, &path(i), None);
            let res = tracker.track(&mut map, &input(&r, None, i as f64)).unwrap();
            depth_of_frame.push(r.depth.clone());
            let Some(packet) = res.keyframe else { continue };
            assert_eq!(packet.features.len(), res.keypoints.len());
            let Some(t) = packet.covisible_keyframe else {
                assert_eq!(packet.keyframe, 0);
                continue;
            };
            packets_with_t += 1;
            // t*: most shared matched points among keyframes ≥ 5 cm away (newest wins ties),
            // else the previous keyframe.
            let matched: HashSet<u64> = packet.matches.iter().map(|m| m.point_id).collect();
            let centre = |p: &Pose| p.inverse().translation.vector;
            let now = centre(&packet.camera_from_world);
            let mut best: Option<(usize, usize)> = None;
            for k in map.keyframes.keyframes()[..packet.keyframe].iter().rev() {
                let shared = k
                    .features
                    .iter()
                    .filter(|f| f.point_id.is_some_and(|id| matched.contains(&id)))
                    .count();
                if (centre(&k.camera_from_world) - now).norm() >= 0.05
                    && shared > 0
                    && best.is_none_or(|b| shared > b.1)
                {
                    best = Some((k.id, shared));
                }
            }
            assert_eq!(
                t,
                best.map_or(packet.keyframe - 1, |b| b.0),
                "keyframe {}",
                packet.keyframe
            );
            let tstar = map.keyframes.get(t).unwrap();
            let frame_t = tstar.timestamp as usize;
            let relative = packet.camera_from_world.to_homogeneous()
                * tstar
                    .camera_from_world
                    .to_homogeneous()
                    .try_inverse()
                    .unwrap();
            for m in &packet.matches {
                let e = packet.features[m.feature].reprojection_error;
                let seen = tstar
                    .features
                    .iter()
                    .find(|f| f.point_id == Some(m.point_id));
                let Some(f) = seen else {
                    assert_eq!(e, None, "a point t* did not observe has no e");
                    continue;
                };
                let (u, v) = (f64::from(f.uv[0]), f64::from(f.uv[1]));
                let pixel = v.round() as usize * cam.width as usize + u.round() as usize;
                let d = f64::from(depth_of_frame[frame_t][pixel]);
                if d <= 0.0 {
                    continue;
                }
                let x = nalgebra::Vector4::new(
                    (u - cam.cx) / cam.fx * d,
                    (v - cam.cy) / cam.fy * d,
                    d,
                    1.0,
                );
                let y = relative * x;
                let (pu, pv) = (cam.fx * y.x / y.z + cam.cx, cam.fy * y.y / y.z + cam.cy);
                let kp = res.keypoints[m.feature];
                let expected =
                    ((pu - f64::from(kp[0])).powi(2) + (pv - f64::from(kp[1])).powi(2)).sqrt();
                let got = f64::from(e.expect("t* observed the point with depth"));
                assert!((got - expected).abs() < 1e-3, "e {got} vs {expected}");
                all_e.push(got);
                checked += 1;
            }
        }
        assert!(
            packets_with_t >= 3 && checked > 500,
            "{packets_with_t} packets, {checked} e(p)"
        );
        // A static scene: keypoints land where t* saw them (the ORB grid's spread).
        all_e.sort_by(f64::total_cmp);
        let median = all_e[all_e.len() / 2];
        assert!(median < 1.0, "median e(p) {median} px");
    }

    /// One M: an MP update through the engine is seen by rendering (static weight) and by the
    /// tracker's correspondences (their MP), with nothing copied between them.
    #[test]
    fn one_m_reaches_rendering_and_correspondences() {
        use crate::map::views::project_views;
        use crate::mp::{self, GaussianViews, InstanceInfo, KeyframeInput, MpConfig};
        use crate::pipeline::MpLoop;
        use crate::raster::{CpuRasterizer, RenderCamera, RenderOptions};

        let cam = camera();
        let (w, h) = (cam.width as usize, cam.height as usize);
        let mut tracker = Tracker::new(cam, small_config()).unwrap();
        let mut map = SlamMap::new(crate::map::MapConfig {
            feature_mp: FeatureMpSource::Map,
            ..crate::map::MapConfig::default()
        })
        .unwrap();
        let mut mp_loop = MpLoop::new(MpConfig::default(), Box::new(CpuRasterizer::new())).unwrap();
        let r = render(&cam, &path(0), None);
        let res = tracker.track(&mut map, &input(&r, None, 0.0)).unwrap();
        let packet = res.keyframe.unwrap();
        let report = mp_loop
            .on_keyframe(&mut map, tracker.camera(), &packet)
            .unwrap();
        assert!(
            report.seeded > 100 && report.linked_points > 50,
            "{report:?}"
        );
        let initial = MpConfig::default().semantic.background;
        assert!(map
            .gaussians
            .motion_prob()
            .iter()
            .all(|&m| (m - initial).abs() < 1e-6));

        // Through the engine: a person over the left half of the image.
        let ids: Vec<u16> = (0..w * h).map(|i| u16::from(i % w < w / 2)).collect();
        let info = InstanceInfo {
            class_id: 0,
            confidence: 1.0,
        };
        let prior = InstancePrior::new(w, h, &ids, &[(1, info)]).unwrap();
        let views = project_views(
            &cam,
            &packet.camera_from_world,
            &map.gaussians.params().means,
            None,
            0.01,
        );
        let input = KeyframeInput {
            image_width: w,
            image_height: h,
            features: &packet.features,
            prior: Some(&prior),
            prior_refreshed: true,
            gaussians: GaussianViews {
                uv: &views.uv,
                visible: &views.visible,
            },
        };
        mp::update(&MpConfig::default(), map.gaussians.mp_mut(), &input).unwrap();
        let m = map.gaussians.motion_prob().to_vec();
        let left = |uv: [f32; 2]| uv[0] < (w / 2) as f32 - 3.0;
        let risen = views
            .uv
            .iter()
            .zip(&m)
            .filter(|(uv, m)| left(**uv) && **m > 0.3)
            .count();
        assert!(risen > 50, "{risen} left Gaussians with M > 0.3");

        // Rendering: w(u) = Σ ω (1 − M) at a left pixel, over every blended Gaussian.
        let pixel = [(w / 4) as u32, (h / 2) as u32];
        let options = RenderOptions {
            contributor_pixels: vec![pixel],
            top_k: 4096,
            ..RenderOptions::default()
        };
        let out = map
            .gaussians
            .render(
                &mut CpuRasterizer::new(),
                &RenderCamera::new(cam, packet.camera_from_world),
                &options,
            )
            .unwrap();
        let c = &out.contributors[0];
        let total: f32 = c.weights.iter().sum();
        let expected: f32 = c
            .ids
            .iter()
            .zip(&c.weights)
            .map(|(&g, &wt)| wt * (1.0 - m[g as usize]))
            .sum::<f32>()
            / total;
        let at = pixel[1] as usize * w + pixel[0] as usize;
        assert!(
            (out.static_weight[at] - expected).abs() < 1e-4,
            "{} vs {expected}",
            out.static_weight[at]
        );
        assert!(out.static_weight[at] < 0.8);

        // Correspondences: a linked point's MP is Σ w M / Σ w over its links, read from M.
        let mut seen = 0;
        for point in map
            .keyframes
            .points()
            .filter(|p| !p.gaussian_links.is_empty())
        {
            let (num, den) = point
                .gaussian_links
                .iter()
                .fold((0.0f64, 0.0f64), |(n, d), l| {
                    (
                        n + f64::from(l.weight) * f64::from(m[l.gaussian as usize]),
                        d + f64::from(l.weight),
                    )
                });
            let features = Features {
                keypoints: vec![[10.0, 10.0]],
                angles: vec![0.0],
                octaves: vec![0],
                descriptors: vec![point.descriptor],
            };
            let corr = tracker.correspondence(&map, point, &features, 0, &input_of(&r));
            assert!((corr.motion_prob - num / den).abs() < 1e-9);
            seen += usize::from(corr.motion_prob > 0.3);
        }
        assert!(
            seen > 10,
            "{seen} correspondences with MP > 0.3 after the update"
        );
    }

    /// `map_and_prior`: a correspondence takes the larger of its point's linked M (as `map`)
    /// and the frame's prior at the keypoint (as `prior`); `map` ignores the frame's prior.
    #[test]
    fn map_and_prior_takes_the_larger_of_linked_m_and_the_frames_prior() {
        use crate::mp::MpConfig;
        use crate::pipeline::MpLoop;
        use crate::raster::CpuRasterizer;

        let cam = camera();
        let (w, h) = (cam.width as usize, cam.height as usize);
        let r = render(&cam, &path(0), None);
        // The frame's prior: 0.8 on the left half, 0 on the right.
        let prior: Vec<f32> = (0..w * h)
            .map(|i| if i % w < w / 2 { 0.8 } else { 0.0 })
            .collect();
        let mut frame = input_of(&r);
        frame.motion_prior = Some(&prior);
        for (source, expect_prior) in [
            (FeatureMpSource::MapAndPrior, true),
            (FeatureMpSource::Map, false),
        ] {
            let mut tracker = Tracker::new(cam, small_config()).unwrap();
            let mut map = SlamMap::new(crate::map::MapConfig {
                feature_mp: source,
                ..crate::map::MapConfig::default()
            })
            .unwrap();
            let mut mp_loop =
                MpLoop::new(MpConfig::default(), Box::new(CpuRasterizer::new())).unwrap();
            let res = tracker.track(&mut map, &input(&r, None, 0.0)).unwrap();
            mp_loop
                .on_keyframe(&mut map, tracker.camera(), &res.keyframe.unwrap())
                .unwrap();
            // M = 0.6 on every other Gaussian.
            for (i, m) in map.gaussians.mp_mut().motion_prob.iter_mut().enumerate() {
                *m = if i % 2 == 0 { 0.6 } else { 0.0 };
            }
            let m = map.gaussians.motion_prob().to_vec();
            let (mut left, mut right) = (0, 0);
            for point in map
                .keyframes
                .points()
                .filter(|p| !p.gaussian_links.is_empty())
            {
                let (num, den) = point.gaussian_links.iter().fold((0.0, 0.0), |(n, d), l| {
                    let wt = f64::from(l.weight);
                    (n + wt * f64::from(m[l.gaussian as usize]), d + wt)
                });
                let linked = num / den;
                for (kp, frame_prior) in [([10.0f32, 10.0f32], 0.8), ([(w - 10) as f32, 10.0], 0.0)]
                {
                    let features = Features {
                        keypoints: vec![kp],
                        angles: vec![0.0],
                        octaves: vec![0],
                        descriptors: vec![point.descriptor],
                    };
                    let corr = tracker.correspondence(&map, point, &features, 0, &frame);
                    let expected = if expect_prior {
                        linked.max(f64::from(frame_prior as f32))
                    } else {
                        linked
                    };
                    assert!(
                        (corr.motion_prob - expected).abs() < 1e-6,
                        "{source:?}: {} vs {expected}",
                        corr.motion_prob
                    );
                    if frame_prior > 0.0 {
                        left += 1;
                    } else {
                        right += usize::from(linked > 0.0);
                    }
                }
            }
            assert!(left > 10 && right > 10, "{left} / {right}");
        }
    }

    fn input_of(r: &crate::tracking::test_scene::Rendered) -> FrameInput<'_> {
        FrameInput::new(0.0, &r.rgb, &r.depth)
    }

    /// A box sliding 4 cm per frame in front of a moving camera: its features, which guided
    /// matching does not pair, get e(p) from the descriptor match against t*, and e(p) separates
    /// them from the room's.
    #[test]
    fn movers_get_large_e_from_the_descriptor_match() {
        let cam = vga_camera();
        let mut tracker = Tracker::new(cam, TrackingConfig::default()).unwrap();
        let mut map = prior_map();
        let (mut on_box, mut on_room) = (Vec::new(), Vec::new());
        for i in 0..24 {
            let r = render(&cam, &path(i), Some(&sliding_box(i, 0.5, 0.4)));
            let res = tracker.track(&mut map, &input(&r, None, i as f64)).unwrap();
            let Some(packet) = res.keyframe else { continue };
            let used: HashSet<usize> = packet.matches.iter().map(|m| m.feature).collect();
            for (fi, f) in packet.features.iter().enumerate() {
                let Some(e) = f.reprojection_error else {
                    continue;
                };
                let px = f.uv[1].round() as usize * cam.width as usize + f.uv[0].round() as usize;
                if r.actor_mask[px] {
                    on_box.push((e, used.contains(&fi)));
                } else {
                    on_room.push(e);
                }
            }
        }
        assert!(
            on_box.len() > 20 && on_room.len() > 100,
            "{} / {}",
            on_box.len(),
            on_room.len()
        );
        let by_descriptor = on_box.iter().filter(|(_, used)| !used).count();
        assert!(
            by_descriptor >= 10,
            "{by_descriptor} box features with e(p) by descriptor"
        );
        let median = |v: &mut Vec<f32>| {
            v.sort_by(f32::total_cmp);
            v[v.len() / 2]
        };
        let mut box_e: Vec<f32> = on_box.iter().map(|(e, _)| *e).collect();
        let (b, r) = (median(&mut box_e), median(&mut on_room));
        assert!(
            b > 5.0 && r < 1.5 && b > 5.0 * r,
            "median e(p): box {b} px, room {r} px"
        );
    }
}
