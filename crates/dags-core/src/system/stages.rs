//! The three stages as values that either runner drives ([`super::System`]): the front
//! (tracking and the scheduler's decision at each keyframe), the semantic call, and the back
//! (prior write-back, free-space carving, the MP loop, mapping). The serial runner calls them
//! in order on one map; the threaded one gives each its thread and locks the map per step.

use std::time::Instant;

use crate::error::CoreResult;
use crate::geometry::camera::PinholeCamera;
use crate::geometry::Pose;
use crate::map::{KeyframePacket, SlamMap};
use crate::mp::{Decision, MpConfig, Scheduler};
use crate::pipeline::{KeyframeJob, KeyframeReport, MappingLoop, MappingReport, MpLoop};
use crate::tracking::{FrameInput, Tracker};

use super::prior::{PriorInForce, SegmentationRequest, Segmenter};
use super::{FrameData, MappedKeyframe, TrackedFrame};
use std::sync::Arc;

pub(crate) fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// A keyframe on its way from the front to the back.
pub(crate) struct KeyframeWork {
    pub frame_index: usize,
    pub packet: KeyframePacket,
    /// Whether its own segmentation was requested (the MP update waits for it).
    pub segment: bool,
    /// Already segmented (the first frame's prior is its own).
    pub prior: Option<Arc<PriorInForce>>,
}

/// Tracking and the scheduler.
pub(crate) struct Front {
    pub tracker: Tracker,
    scheduler: Option<Scheduler>,
    pub mp_config: MpConfig,
    /// The newest prior that arrived.
    pub prior: Option<Arc<PriorInForce>>,
    /// Keyframes decided for (the scheduler's keyframe index).
    decided: u32,
}

impl Front {
    /// `segmenting`: whether a segmenter serves requests (no scheduler without one).
    pub fn new(tracker: Tracker, mp_config: MpConfig, segmenting: bool) -> Self {
        let scheduler = segmenting.then(|| Scheduler::new(mp_config.scheduler.clone()));
        Self {
            tracker,
            scheduler,
            mp_config,
            prior: None,
            decided: 0,
        }
    }

    /// Whether the next frame must be segmented before it is tracked (no prior yet).
    pub fn needs_initial_prior(&self) -> bool {
        self.scheduler.is_some() && self.prior.is_none()
    }

    pub fn decisions(&self) -> &[Decision] {
        self.scheduler.as_ref().map_or(&[], |s| s.decisions())
    }

    /// Tracks `frame` on `map` with the prior in force; at a keyframe the scheduler decides
    /// (`u_bar` of the last MP update, None without MP) and the keyframe's work is returned.
    pub fn track(
        &mut self,
        map: &mut SlamMap,
        frame: &FrameData,
        u_bar: Option<f32>,
    ) -> CoreResult<(TrackedFrame, Option<KeyframeWork>)> {
        let t = Instant::now();
        let prior = self.prior.clone();
        let refreshed_here = prior.as_ref().is_some_and(|p| p.frame_index == frame.index);
        let input = FrameInput {
            timestamp: frame.timestamp,
            rgb: &frame.rgb,
            depth: &frame.depth,
            motion_prior: prior.as_ref().map(|p| p.motion_prior.as_slice()),
            instance_prior: prior.as_ref().map(|p| &p.instances),
            prior_refreshed: refreshed_here,
            known_camera_from_world: frame.known_camera_from_world,
        };
        let mut result = self.tracker.track(map, &input)?;
        let packet = result.keyframe.take();
        // The frame's reference: its own keyframe, else the newest.
        let reference = map.keyframes.last().map(|k| {
            (
                k.id,
                result.camera_from_world * k.camera_from_world.inverse(),
            )
        });
        let mut decision = None;
        let mut work = None;
        if let Some(packet) = packet {
            let mut segment = false;
            if let Some(s) = self.scheduler.as_mut() {
                let d = s.decide(
                    self.decided,
                    u_bar,
                    packet.inconsistency.clamp(0.0, 1.0) as f32,
                )?;
                self.decided += 1;
                segment = d.segment && !refreshed_here;
                decision = Some(d);
            }
            work = Some(KeyframeWork {
                frame_index: frame.index,
                packet,
                segment,
                prior: if refreshed_here { prior.clone() } else { None },
            });
        }
        let tracked = TrackedFrame {
            index: frame.index,
            timestamp: frame.timestamp,
            keyframe: work.as_ref().map(|w| w.packet.keyframe),
            result,
            reference,
            decision,
            segmentation_requested: work.as_ref().is_some_and(|w| w.segment),
            prior_frame: prior.as_ref().map(|p| p.frame_index),
            track_ms: ms(t),
            mapping_queue: 0,
        };
        Ok((tracked, work))
    }
}

/// One segmentation call: the prior with its MP image, and the call's time.
pub(crate) fn segment(
    segmenter: &mut dyn Segmenter,
    frame: &FrameData,
    width: usize,
    height: usize,
    mp: &MpConfig,
) -> CoreResult<(Arc<PriorInForce>, f64)> {
    let t = Instant::now();
    let request = SegmentationRequest {
        frame_index: frame.index,
        timestamp: frame.timestamp,
        rgb: &frame.rgb,
        width,
        height,
    };
    let instances = segmenter.segment(&request)?;
    if (instances.width(), instances.height()) != (width, height) {
        return Err(crate::error::CoreError::Shape {
            what: format!("segmentation of frame {}", frame.index),
            expected: format!("{height}x{width}"),
            got: format!("{}x{}", instances.height(), instances.width()),
        });
    }
    let prior = PriorInForce::new(frame.index, instances, mp);
    Ok((Arc::new(prior), ms(t)))
}

/// Prior write-back, carving, the MP loop and mapping.
pub(crate) struct Back {
    pub camera: PinholeCamera,
    pub mp_loop: Option<MpLoop>,
    pub mapping: Option<MappingLoop>,
    /// τ of the MP engine's last update.
    pub tau: f32,
}

/// What [`Back::prepare`] leaves for the mapping iterations.
pub(crate) struct Prepared {
    pub report: MappedKeyframe,
    pub job: Option<KeyframeJob>,
}

impl Back {
    /// The keyframe's prior (when it has one of its own), carving, the MP update, and the
    /// mapping job's start (when the MP update succeeded).
    pub fn prepare(
        &mut self,
        map: &mut SlamMap,
        work: &KeyframeWork,
        prior: Option<CoreResult<(Arc<PriorInForce>, f64)>>,
    ) -> Prepared {
        let keyframe = work.packet.keyframe;
        let mut report = MappedKeyframe {
            frame_index: work.frame_index,
            keyframe,
            ..MappedKeyframe::default()
        };
        let own = match prior {
            Some(Ok((p, seg_ms))) => {
                report.segmentation_ms = Some(seg_ms);
                Some(p)
            }
            Some(Err(e)) => {
                report.segmentation_error = Some(e);
                None
            }
            None => work.prior.clone(),
        };
        if let Some(p) = own.filter(|_| work.segment) {
            if let Err(e) = map.keyframes.set_prior(keyframe, p.instances.clone()) {
                report.segmentation_error = Some(e);
            }
        }
        let t = Instant::now();
        let camera = self.camera;
        let carved = self
            .mapping
            .as_mut()
            .map(|m| m.carve(map, &camera, keyframe, self.tau));
        let mp: Option<CoreResult<KeyframeReport>> = self
            .mp_loop
            .as_mut()
            .map(|l| l.on_keyframe(map, &camera, &work.packet));
        if let Some(Ok(r)) = &mp {
            self.tau = r.update.tau;
            report.u_bar = Some(r.update.median_uncertainty);
        }
        report.mp_ms = ms(t);
        let mut job = None;
        match (self.mapping.as_mut(), &mp, carved) {
            (_, _, Some(Err(e))) => report.mapping = Some(Err(e)),
            (Some(m), Some(Ok(_)), _) => {
                match m.begin_keyframe(map, &camera, keyframe, work.packet.inconsistency) {
                    Ok(j) => job = Some(j),
                    Err(e) => report.mapping = Some(Err(e)),
                }
            }
            _ => {}
        }
        report.mp = mp;
        Prepared { report, job }
    }

    /// One mapping iteration; false when the job is done (or there is no mapping).
    pub fn iterate(&mut self, map: &mut SlamMap, job: &mut KeyframeJob) -> CoreResult<bool> {
        match self.mapping.as_mut() {
            Some(m) => m.iterate(map, job),
            None => Ok(false),
        }
    }

    /// Steps 4–5 of mapping (pose write-back, densification).
    pub fn finish(
        &mut self,
        map: &mut SlamMap,
        job: KeyframeJob,
    ) -> Option<CoreResult<MappingReport>> {
        let tau = self.tau;
        self.mapping
            .as_mut()
            .map(|m| m.finish_keyframe(map, job, tau))
    }
}

/// `camera_from_reference` of a frame and its reference keyframe's pose → the frame's pose.
pub fn pose_from_reference(camera_from_reference: &Pose, reference_from_world: &Pose) -> Pose {
    camera_from_reference * reference_from_world
}
