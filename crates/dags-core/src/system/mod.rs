//! What users run (paper: System Overview, Efficiency): tracking, the semantic stage and the
//! mapping back-end over one [`SlamMap`], either concurrently in three threads joined by
//! channels or serialised in the caller's thread ([`ExecutionMode`]).
//!
//! Per frame: tracking with the prior in force ([`prior`], module header: last masks reused
//! as they are) → at a keyframe the scheduler's decision (paper §B: Ū of the last MP update,
//! R_t of this keyframe) → when it segments, the keyframe's own prior (its MP update waits for
//! it; later frames track with it once it has arrived) → free-space carving, the MP update and
//! insertion, mapping ([`crate::pipeline`]). M reaches tracking through the shared map (feature
//! links, `map.feature_mp: map_and_prior` in the run profile), refined keyframe poses through
//! the keyframe store.
//!
//! Concurrent mode: the tracking thread locks the map per frame, the mapping thread per MP
//! update and per optimisation iteration, so tracking interleaves with mapping. At most
//! `max_mapping_queue` keyframes wait for mapping (tracking waits past it); with one waiting,
//! the keyframe being mapped stops after `backlog_iterations` iterations. Deterministic mode
//! runs the same stages in order, each frame finished before the next, so two runs agree bit
//! for bit and equal [`crate::pipeline::SlamPipeline`] driven with the same priors. With
//! `deterministic_iterations_per_frame` it maps each keyframe the budget the concurrent
//! back-log rule would leave it at that mapping throughput
//! ([`SystemConfig::deterministic_iterations`]).
//!
//! Errors: a frame that cannot be tracked gives [`SystemEvent::FrameFailed`] (the system goes
//! on); a segmentation error is reported with the keyframe ([`MappedKeyframe`]) and the prior
//! in force is kept; a stage that panics or stops makes `push` / `finish` fail with
//! [`CoreError::Stage`].

pub mod config;
pub mod prior;
pub mod session;
mod stages;
mod threads;

use std::collections::VecDeque;

pub use config::{ExecutionMode, SystemConfig};
pub use prior::{motion_prior_image, PriorInForce, SegmentationRequest, Segmenter};
pub use session::Session;
pub use stages::FrontState;

use crate::error::{CoreError, CoreResult};
use crate::geometry::Pose;
use crate::map::SlamMap;
use crate::mp::Decision;
use crate::pipeline::{KeyframeReport, MappingReport, SlamPipeline};
use crate::tracking::FrameResult;

use stages::{segment, Back, Front, MpStage};

/// One input frame, owned (it travels between threads).
#[derive(Debug, Clone)]
pub struct FrameData {
    /// Position in the input (the caller's numbering; requests and events carry it).
    pub index: usize,
    pub timestamp: f64,
    /// H×W×3 RGB.
    pub rgb: Vec<u8>,
    /// H×W depth (m, 0 = missing).
    pub depth: Vec<f32>,
    /// A pose given from outside (mapping with known poses).
    pub known_camera_from_world: Option<Pose>,
}

/// A tracked frame.
#[derive(Debug, Clone)]
pub struct TrackedFrame {
    pub index: usize,
    pub timestamp: f64,
    /// The tracker's result (its keyframe packet went to the back).
    pub result: FrameResult,
    /// The keyframe this frame became, if it did.
    pub keyframe: Option<usize>,
    /// Reference keyframe (its own at a keyframe, else the newest) and camera_from_reference
    /// at tracking time: the trajectory re-expresses the frame on the refined keyframe.
    pub reference: Option<(usize, Pose)>,
    /// The scheduler's decision at a keyframe (with a segmenter).
    pub decision: Option<Decision>,
    /// Whether this keyframe's own segmentation was requested.
    pub segmentation_requested: bool,
    /// The frame whose segmentation the tracking used.
    pub prior_frame: Option<usize>,
    pub track_ms: f64,
}

/// A keyframe through the back: segmentation, MP update, mapping.
#[derive(Debug, Clone, Default)]
pub struct MappedKeyframe {
    pub frame_index: usize,
    pub keyframe: usize,
    /// The keyframe's own segmentation call (ms), when one ran.
    pub segmentation_ms: Option<f64>,
    pub segmentation_error: Option<CoreError>,
    pub mp: Option<CoreResult<KeyframeReport>>,
    /// Ū of the MP update (the scheduler's next input).
    pub u_bar: Option<f32>,
    /// Carving and the MP update (ms).
    pub mp_ms: f64,
    /// Gaussians free-space carving removed before the MP update.
    pub carved: usize,
    pub mapping: Option<CoreResult<MappingReport>>,
    /// Whether the back-log rule cut the iterations.
    pub stopped_early: bool,
    /// Keyframes waiting for mapping when this one was queued (0 in deterministic mode).
    pub mapping_queue: usize,
    /// From queueing to the end of mapping (ms).
    pub latency_ms: f64,
}

/// What the system reports, in order per stage (tracked frames in input order, keyframes
/// in keyframe order; the two interleave in concurrent mode).
#[derive(Debug, Clone)]
pub enum SystemEvent {
    Tracked(Box<TrackedFrame>),
    Mapped(Box<MappedKeyframe>),
    /// The frame could not be tracked (or its initial segmentation failed); nothing of it
    /// entered the map.
    FrameFailed {
        index: usize,
        error: CoreError,
    },
}

/// Counters of a run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SystemStats {
    pub frames: usize,
    pub keyframes: usize,
    pub segmentation_calls: usize,
    pub segmentation_ms: f64,
    /// Most keyframes that waited for mapping at once.
    pub max_mapping_queue: usize,
    /// Keyframes whose iterations the back-log rule (deterministic mode: the paced budget) cut.
    pub cut_keyframes: usize,
    /// Mapping iterations rendered a second time because the tracking thread changed the
    /// Gaussian set while they rendered (concurrent mode).
    pub rerendered_iterations: usize,
}

/// A finished run: the pipeline (tracker, map, MP loop, mapping) for queries, the events not
/// yet polled, the scheduler's decisions and the counters.
pub struct Finished {
    pub pipeline: SlamPipeline,
    pub events: Vec<SystemEvent>,
    pub decisions: Vec<Decision>,
    pub stats: SystemStats,
    /// The scheduler and prior state a continuation resumes from ([`System::resume`]).
    pub front: FrontState,
}

/// Called after each mapped keyframe (the Python binding returns freed pages to the OS).
pub type MappedHook = fn();

/// The running system (module header).
pub struct System {
    runner: Runner,
}

enum Runner {
    Serial(Box<Serial>),
    Threaded(threads::Threaded),
}

impl System {
    /// Starts the system on `pipeline` (fresh or loaded). `segmenter`: the instance-prior
    /// source (None: no prior, no scheduler).
    pub fn start(
        pipeline: SlamPipeline,
        segmenter: Option<Box<dyn Segmenter>>,
        config: SystemConfig,
        after_mapping: Option<MappedHook>,
    ) -> CoreResult<Self> {
        Self::resume(
            pipeline,
            FrontState::default(),
            segmenter,
            config,
            after_mapping,
        )
    }

    /// As [`Self::start`], continuing a finished run ([`Finished::front`], or a loaded
    /// [`Session`]): the scheduler, the prior in force and Ū carry over, so a deterministic
    /// run continued this way equals the uninterrupted one.
    pub fn resume(
        pipeline: SlamPipeline,
        front: FrontState,
        segmenter: Option<Box<dyn Segmenter>>,
        config: SystemConfig,
        after_mapping: Option<MappedHook>,
    ) -> CoreResult<Self> {
        config.validate()?;
        let (tracker, map, mp_loop, mapping, tau, mp_config) = pipeline.into_parts();
        let camera = *tracker.camera();
        let signals = front.signals;
        let front = Front::resume(tracker, mp_config, segmenter.is_some(), front);
        let stage = MpStage {
            camera,
            mp_loop,
            carving: mapping.as_ref().map(|m| m.config().clone()),
            tau,
            signals,
        };
        let back = Back { camera, mapping };
        let runner = match config.mode {
            ExecutionMode::Deterministic => Runner::Serial(Box::new(Serial {
                front,
                stage,
                map,
                back,
                segmenter,
                events: VecDeque::new(),
                stats: SystemStats::default(),
                after_mapping,
                config: config.clone(),
            })),
            ExecutionMode::Concurrent => Runner::Threaded(threads::Threaded::spawn(
                front,
                stage,
                map,
                back,
                segmenter,
                config,
                after_mapping,
            )?),
        };
        Ok(Self { runner })
    }

    /// Feeds one frame. Deterministic mode: processes it completely before returning;
    /// concurrent mode: queues it (waits while `input_queue` frames are waiting). Fails only
    /// when a stage has stopped.
    pub fn push(&mut self, frame: FrameData) -> CoreResult<()> {
        match &mut self.runner {
            Runner::Serial(s) => {
                s.process(frame);
                Ok(())
            }
            Runner::Threaded(t) => t.push(frame),
        }
    }

    /// The events so far (not waiting for more).
    pub fn poll(&mut self) -> Vec<SystemEvent> {
        match &mut self.runner {
            Runner::Serial(s) => s.events.drain(..).collect(),
            Runner::Threaded(t) => t.poll(),
        }
    }

    /// Reads the map (and τ) while the system runs.
    pub fn with_map<R>(&self, f: impl FnOnce(&SlamMap, f32) -> R) -> R {
        match &self.runner {
            Runner::Serial(s) => f(&s.map, s.stage.tau),
            Runner::Threaded(t) => t.with_map(f),
        }
    }

    /// Ends input, waits for every queued frame and keyframe, stops the threads and returns
    /// the run.
    pub fn finish(self) -> CoreResult<Finished> {
        match self.runner {
            Runner::Serial(s) => Ok(s.finish()),
            Runner::Threaded(t) => t.finish(),
        }
    }
}

/// The deterministic runner: every stage in order in the caller's thread.
struct Serial {
    front: Front,
    stage: MpStage,
    map: SlamMap,
    back: Back,
    segmenter: Option<Box<dyn Segmenter>>,
    events: VecDeque<SystemEvent>,
    stats: SystemStats,
    after_mapping: Option<MappedHook>,
    config: SystemConfig,
}

impl Serial {
    fn size(&self) -> (usize, usize) {
        let c = self.back.camera;
        (c.width as usize, c.height as usize)
    }

    fn process(&mut self, frame: FrameData) {
        let (w, h) = self.size();
        let index = frame.index;
        self.stats.frames += 1;
        if self.front.needs_initial_prior() {
            if let Some(seg) = self.segmenter.as_deref_mut() {
                match segment(seg, &frame, w, h, &self.front.mp_config) {
                    Ok((p, t)) => {
                        self.stats.segmentation_calls += 1;
                        self.stats.segmentation_ms += t;
                        self.front.prior = Some(p);
                    }
                    Err(error) => {
                        self.events
                            .push_back(SystemEvent::FrameFailed { index, error });
                        return;
                    }
                }
            }
        }
        let tracked = self.front.track(&mut self.map, &frame, self.stage.signals);
        let (tracked, work) = match tracked {
            Ok(x) => x,
            Err(error) => {
                self.events
                    .push_back(SystemEvent::FrameFailed { index, error });
                return;
            }
        };
        self.events
            .push_back(SystemEvent::Tracked(Box::new(tracked)));
        let Some(work) = work else { return };
        self.stats.keyframes += 1;
        let start = std::time::Instant::now();
        let prior = match (work.segment, self.segmenter.as_deref_mut()) {
            (true, Some(seg)) => {
                let r = segment(seg, &frame, w, h, &self.front.mp_config);
                if let Ok((p, t)) = &r {
                    self.stats.segmentation_calls += 1;
                    self.stats.segmentation_ms += t;
                    self.front.prior = Some(p.clone());
                }
                Some(r)
            }
            _ => None,
        };
        let gap = work.frames_since_previous;
        let work = self.stage.run(&mut self.map, &work, prior);
        let mut report = map_serially(&mut self.back, &mut self.map, work, |iterations| {
            self.config.deterministic_iterations(iterations, gap)
        });
        if report.mapping.is_some() {
            if let Some(hook) = self.after_mapping {
                hook();
            }
        }
        report.latency_ms = stages::ms(start);
        self.stats.cut_keyframes += usize::from(report.stopped_early);
        self.events.push_back(SystemEvent::Mapped(Box::new(report)));
    }

    fn finish(mut self) -> Finished {
        let decisions = self.front.decisions().to_vec();
        let front = self.front.state(self.stage.signals);
        let events = self.events.drain(..).collect();
        let pipeline = SlamPipeline::from_parts(
            self.front.tracker,
            self.map,
            self.stage.mp_loop,
            self.back.mapping,
            self.stage.tau,
            self.front.mp_config,
        );
        Finished {
            pipeline,
            events,
            decisions,
            stats: self.stats,
            front,
        }
    }
}

/// Maps one keyframe start to end on `map` (the serial runner's back), with `budget` turning
/// the job's configured iterations into the ones it runs
/// ([`SystemConfig::deterministic_iterations`]).
fn map_serially(
    back: &mut Back,
    map: &mut SlamMap,
    work: stages::MapWork,
    budget: impl FnOnce(usize) -> usize,
) -> MappedKeyframe {
    let begun = back.begin(map, &work);
    let mut report = work.report;
    match begun {
        None => {}
        Some(Err(e)) => report.mapping = Some(Err(e)),
        Some(Ok(mut job)) => {
            let configured = job.iterations();
            job.limit_iterations(budget(configured));
            report.stopped_early = job.iterations() < configured;
            let mut failed = None;
            loop {
                match back.iterate(map, &mut job) {
                    Ok(true) => {}
                    Ok(false) => break,
                    Err(e) => {
                        failed = Some(e);
                        break;
                    }
                }
            }
            report.mapping = match failed {
                Some(e) => Some(Err(e)),
                None => back.finish(map, job, work.tau),
            };
        }
    }
    report
}

#[cfg(test)]
mod tests;
