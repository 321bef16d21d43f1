//! The stages as values that either runner drives ([`super::System`]): the front (tracking
//! and the scheduler's decision at each keyframe), the semantic call, the MP stage (the
//! keyframe's prior, free-space carving, the MP update and insertion) and the back (mapping).
//! The serial runner calls them in order on one map; the threaded one runs front and MP stage
//! in the tracking thread, the segmenter and mapping in threads of their own, and locks the
//! map per step.

use std::time::Instant;

use crate::error::CoreResult;
use crate::geometry::camera::PinholeCamera;
use crate::map::{KeyframePacket, SlamMap};
use crate::mapping::MappingConfig;
use crate::mp::{Decision, MpConfig, Scheduler};
use crate::pipeline::{
    carve_keyframe, IterationGradients, IterationInput, KeyframeJob, KeyframeReport, MappingLoop,
    MappingReport, MpLoop,
};
use crate::tracking::{ExtractedFrame, FrameInput, Tracker};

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
    /// Frames tracked since the previous keyframe, this one included (None for the first
    /// keyframe).
    pub frames_since_previous: Option<usize>,
}

/// What the front and the MP stage carry from a run to its continuation (a saved session,
/// [`super::Session`]): the scheduler, the prior in force, the keyframe count it decided for,
/// Ū of the last MP update, and the frames tracked since the last keyframe.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct FrontState {
    pub scheduler: Option<Scheduler>,
    pub prior: Option<PriorInForce>,
    pub decided: u32,
    pub signals: MpSignals,
    pub frames_since_keyframe: Option<usize>,
}

/// What the last MP update tells the scheduler: Ū (None without MP) and the share of the
/// keyframe that stood in front of the map outside every mask in force (None before the first
/// update or without MP).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MpSignals {
    pub u_bar: Option<f32>,
    pub staleness: Option<f32>,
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
    /// Frames that reached tracking since the last keyframe (None before the first): frames
    /// skipped as unreadable never reach it and do not count.
    frames_since_keyframe: Option<usize>,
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
            frames_since_keyframe: None,
        }
    }

    /// Whether the next frame must be segmented before it is tracked (no prior yet).
    /// As [`Self::new`], continuing from `state` (a scheduler without a segmenter is
    /// dropped; one with a segmenter but no saved scheduler starts fresh).
    pub fn resume(
        tracker: Tracker,
        mp_config: MpConfig,
        segmenting: bool,
        state: FrontState,
    ) -> Self {
        let mut front = Self::new(tracker, mp_config, segmenting);
        if segmenting {
            if let Some(scheduler) = state.scheduler {
                front.scheduler = Some(scheduler);
            }
            front.prior = state.prior.map(Arc::new);
        }
        front.decided = state.decided;
        front.frames_since_keyframe = state.frames_since_keyframe;
        front
    }

    /// The state [`Self::resume`] continues from; `signals` are the MP stage's.
    pub fn state(&self, signals: MpSignals) -> FrontState {
        FrontState {
            scheduler: self.scheduler.clone(),
            prior: self.prior.as_deref().cloned(),
            decided: self.decided,
            signals,
            frames_since_keyframe: self.frames_since_keyframe,
        }
    }

    pub fn needs_initial_prior(&self) -> bool {
        self.scheduler.is_some() && self.prior.is_none()
    }

    pub fn decisions(&self) -> &[Decision] {
        self.scheduler.as_ref().map_or(&[], |s| s.decisions())
    }

    /// Tracks `frame` on `map` with the prior in force; at a keyframe the scheduler decides
    /// (on the last MP update's `signals`) and the keyframe's work is returned.
    pub fn track(
        &mut self,
        map: &mut SlamMap,
        frame: &FrameData,
        signals: MpSignals,
    ) -> CoreResult<(TrackedFrame, Option<KeyframeWork>)> {
        let extracted = self.extract(frame)?;
        self.track_extracted(map, frame, signals, extracted)
    }

    /// The part of [`Self::track`] that needs no map (the threaded runner runs it before
    /// taking the map's lock): the frame's grey image and ORB features.
    pub fn extract(&self, frame: &FrameData) -> CoreResult<ExtractedFrame> {
        self.tracker
            .extract(&frame_input(self.prior.as_deref(), frame))
    }

    /// [`Self::track`] on what [`Self::extract`] took from `frame`.
    pub fn track_extracted(
        &mut self,
        map: &mut SlamMap,
        frame: &FrameData,
        signals: MpSignals,
        extracted: ExtractedFrame,
    ) -> CoreResult<(TrackedFrame, Option<KeyframeWork>)> {
        let t = Instant::now();
        let extract_ms = extracted.features_ms();
        let prior = self.prior.clone();
        let refreshed_here = prior.as_ref().is_some_and(|p| p.frame_index == frame.index);
        let input = frame_input(prior.as_deref(), frame);
        if let Some(n) = self.frames_since_keyframe.as_mut() {
            *n += 1;
        }
        let mut result = self.tracker.track_extracted(map, &input, extracted)?;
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
                    signals.u_bar,
                    packet.inconsistency.clamp(0.0, 1.0) as f32,
                    signals.staleness,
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
                frames_since_previous: self.frames_since_keyframe,
            });
            self.frames_since_keyframe = Some(0);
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
            track_ms: ms(t) + extract_ms,
        };
        Ok((tracked, work))
    }
}

/// The tracker's view of `frame` under `prior` (the prior in force).
fn frame_input<'a>(prior: Option<&'a PriorInForce>, frame: &'a FrameData) -> FrameInput<'a> {
    FrameInput {
        timestamp: frame.timestamp,
        rgb: &frame.rgb,
        depth: &frame.depth,
        motion_prior: prior.map(|p| p.motion_prior.as_slice()),
        instance_prior: prior.map(|p| &p.instances),
        prior_refreshed: prior.is_some_and(|p| p.frame_index == frame.index),
        known_camera_from_world: frame.known_camera_from_world,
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

/// What the front's MP stage hands the back: the keyframe to map and its report so far.
pub(crate) struct MapWork {
    pub report: MappedKeyframe,
    pub inconsistency: f64,
    /// τ after the keyframe's MP update.
    pub tau: f32,
    /// Whether the MP update succeeded (mapping runs only then).
    pub map: bool,
}

/// The keyframe half of the MP loop in the front: the keyframe's own prior, free-space
/// carving and the MP update with insertion. It runs where tracking runs, so the next frame
/// already reads the keyframe's M (feature links) whatever mapping is doing.
pub(crate) struct MpStage {
    pub camera: PinholeCamera,
    pub mp_loop: Option<MpLoop>,
    /// The mapping config, for carving (None without mapping: no carving).
    pub carving: Option<MappingConfig>,
    /// τ of the MP engine's last update.
    pub tau: f32,
    /// Ū and staleness of the last update (the scheduler's inputs).
    pub signals: MpSignals,
}

impl MpStage {
    pub fn run(
        &mut self,
        map: &mut SlamMap,
        work: &KeyframeWork,
        prior: Option<CoreResult<(Arc<PriorInForce>, f64)>>,
    ) -> MapWork {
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
            .carving
            .as_ref()
            .map(|c| carve_keyframe(map, &camera, keyframe, self.tau, c));
        let mp: Option<CoreResult<KeyframeReport>> = self
            .mp_loop
            .as_mut()
            .map(|l| l.on_keyframe(map, &camera, &work.packet));
        if let Some(Ok(r)) = &mp {
            self.tau = r.update.tau;
            // Without the MP update (SPEC's w/o backend) there is no Ū: the scheduler runs
            // on R_t (and the staleness share), as it does without an MP stage.
            self.signals = MpSignals {
                u_bar: map
                    .config()
                    .mp_update
                    .then_some(r.update.median_uncertainty),
                staleness: Some(r.uncovered_in_front),
            };
            report.u_bar = self.signals.u_bar;
        }
        report.mp_ms = ms(t);
        let mut map_it = matches!(mp, Some(Ok(_)));
        match carved {
            Some(Ok(n)) => report.carved = n,
            Some(Err(e)) => {
                report.mapping = Some(Err(e));
                map_it = false;
            }
            None => {}
        }
        report.mp = mp;
        MapWork {
            report,
            inconsistency: work.packet.inconsistency,
            tau: self.tau,
            map: map_it,
        }
    }
}

/// The mapping back-end's iterations, pose write-back and densification.
pub(crate) struct Back {
    pub camera: PinholeCamera,
    pub mapping: Option<MappingLoop>,
}

impl Back {
    pub fn begin(&mut self, map: &SlamMap, work: &MapWork) -> Option<CoreResult<KeyframeJob>> {
        let camera = self.camera;
        match self.mapping.as_mut() {
            Some(m) if work.map => {
                Some(m.begin_keyframe(map, &camera, work.report.keyframe, work.inconsistency))
            }
            _ => None,
        }
    }

    /// One mapping iteration; false when the job is done (or there is no mapping).
    pub fn iterate(&mut self, map: &mut SlamMap, job: &mut KeyframeJob) -> CoreResult<bool> {
        match self.mapping.as_mut() {
            Some(m) => m.iterate(map, job),
            None => Ok(false),
        }
    }

    /// [`MappingLoop::snapshot_iteration`]: the next iteration's inputs copied from the map.
    pub fn snapshot(&self, map: &SlamMap, job: &KeyframeJob) -> CoreResult<Option<IterationInput>> {
        match self.mapping.as_ref() {
            Some(m) => m.snapshot_iteration(map, job),
            None => Ok(None),
        }
    }

    /// [`MappingLoop::render_iteration`], without the map.
    pub fn render(
        &mut self,
        input: IterationInput,
        job: &KeyframeJob,
    ) -> Option<CoreResult<IterationGradients>> {
        self.mapping
            .as_mut()
            .map(|m| m.render_iteration(input, job))
    }

    /// [`MappingLoop::apply_iteration`]: whether iterations remain, None when the rendered
    /// rows no longer map onto the map's.
    pub fn apply(
        &mut self,
        map: &mut SlamMap,
        job: &mut KeyframeJob,
        rendered: IterationGradients,
    ) -> CoreResult<Option<bool>> {
        match self.mapping.as_mut() {
            Some(m) => m.apply_iteration(map, job, rendered),
            None => Ok(Some(false)),
        }
    }

    /// Steps 4–5 of mapping (pose write-back, densification).
    pub fn finish(
        &mut self,
        map: &mut SlamMap,
        job: KeyframeJob,
        tau: f32,
    ) -> Option<CoreResult<MappingReport>> {
        self.mapping
            .as_mut()
            .map(|m| m.finish_keyframe(map, job, tau))
    }
}
