//! One run of the system over a sequence folder, as `dags_slam.System.run` drives it: frames
//! read in order and pushed to [`dags_core::system::System`] (concurrent or deterministic,
//! `system.mode`), every event absorbed into per-frame records, the closing refinement
//! (`mapping.final_iterations`), then each tracked frame's final pose: a keyframe at its
//! refined pose, another frame as camera_from_reference times its reference keyframe's
//! refined pose.
//!
//! Bad frames: `--on-bad-frame stop` stops at a frame that cannot be read or tracked, or at
//! a keyframe whose segmentation failed, and keeps what was computed ([`RunStopped`]);
//! `skip` records the frame as skipped (or keeps the prior in force) and goes on.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The note of frames never reached after an interrupt.
const INTERRUPTED: &str = "run interrupted";

use dags_core::geometry::PinholeCamera;
use dags_core::pipeline::{MappingReport, SlamPipeline};
use dags_core::system::{FrameData, MappedKeyframe, Segmenter, System, SystemEvent, SystemStats};
use nalgebra::Matrix4;

use crate::config::SlamConfig;
use crate::dataset::Sequence;
use crate::error::{EdgeError, EdgeResult};

/// `frames.tsv`'s status column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Tracked,
    Recovered,
    Relocalised,
    Lost,
    Skipped,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Self::Tracked => "tracked",
            Self::Recovered => "recovered",
            Self::Relocalised => "relocalised",
            Self::Lost => "lost",
            Self::Skipped => "skipped",
        }
    }

    pub fn is_tracked(self) -> bool {
        matches!(self, Self::Tracked | Self::Recovered | Self::Relocalised)
    }

    fn of_state(state: &str) -> Self {
        match state {
            "initialised" | "tracking" => Self::Tracked,
            "recovered" => Self::Recovered,
            "relocalised" => Self::Relocalised,
            _ => Self::Lost,
        }
    }
}

/// One input frame of a run.
#[derive(Debug, Clone)]
pub struct FrameRecord {
    pub index: usize,
    pub timestamp: f64,
    /// Colour file name.
    pub rgb: String,
    pub status: Status,
    /// Why a frame was skipped (empty otherwise).
    pub note: String,
    /// The final pose of a tracked frame.
    pub world_from_camera: Option<Matrix4<f64>>,
}

/// What a tracked event leaves for the outputs.
#[derive(Debug, Clone)]
pub struct TrackedSummary {
    pub world_from_camera: Matrix4<f64>,
    pub reference: Option<(usize, Matrix4<f64>)>,
    pub track_ms: f64,
    pub segmentation_requested: bool,
}

/// What to do with a frame that cannot be read or tracked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnBadFrame {
    Stop,
    Skip,
}

/// Per-frame progress (for the progress line).
#[derive(Debug, Clone, Copy, Default)]
pub struct Progress {
    pub done: usize,
    pub total: usize,
    pub keyframes: usize,
    pub segmentation_calls: usize,
    pub gaussians: usize,
    pub mapping_queue: usize,
    pub elapsed_s: f64,
}

/// A finished (or stopped) run.
pub struct RunReport {
    pub frames: Vec<FrameRecord>,
    pub tracked: BTreeMap<usize, TrackedSummary>,
    /// Every mapped keyframe, in keyframe order.
    pub keyframes: Vec<MappedKeyframe>,
    pub stats: SystemStats,
    /// `(frame or -1, message)` of each keyframe whose segmentation, MP update or mapping
    /// failed (and of a failed closing refinement).
    pub errors: Vec<(i64, String)>,
    pub refinement: Option<MappingReport>,
    /// The map after the run (None when the run stopped before the system finished).
    pub pipeline: Option<SlamPipeline>,
    pub wall_s: f64,
}

impl RunReport {
    pub fn tracked_frames(&self) -> impl Iterator<Item = &FrameRecord> {
        self.frames.iter().filter(|f| f.status.is_tracked())
    }
}

/// A run that stopped: the error and what was computed up to it (`report.frames` is empty
/// when the system could not start).
pub struct RunStopped {
    pub error: EdgeError,
    pub report: Box<RunReport>,
    /// Stopped by the caller's interrupt flag (Ctrl-C), not by an error.
    pub interrupted: bool,
    /// Warnings raised before the stop and not yet given to `warn`.
    pub warnings: Vec<String>,
}

struct Driver {
    records: BTreeMap<usize, FrameRecord>,
    report: RunReport,
    on_bad_frame: OnBadFrame,
    warnings: Vec<String>,
    seen_errors: usize,
    progress: Progress,
}

impl Driver {
    /// Records every event of the batch, then reports the first that stops the run.
    fn absorb(&mut self, events: Vec<SystemEvent>) -> EdgeResult<()> {
        let mut stop: Option<EdgeError> = None;
        for event in events {
            match event {
                SystemEvent::Tracked(t) => {
                    if let Some(r) = self.records.get_mut(&t.index) {
                        r.status = Status::of_state(t.result.state.name());
                        r.note.clear();
                    }
                    self.progress.segmentation_calls += usize::from(t.segmentation_requested);
                    self.report.tracked.insert(
                        t.index,
                        TrackedSummary {
                            world_from_camera: t
                                .result
                                .camera_from_world
                                .inverse()
                                .to_homogeneous(),
                            reference: t.reference.map(|(id, p)| (id, p.to_homogeneous())),
                            track_ms: t.track_ms,
                            segmentation_requested: t.segmentation_requested,
                        },
                    );
                }
                SystemEvent::FrameFailed { index, error } => {
                    let message = error.to_string();
                    if let Some(r) = self.records.get_mut(&index) {
                        r.status = Status::Skipped;
                        r.note = message.clone();
                    }
                    match self.on_bad_frame {
                        OnBadFrame::Stop => {
                            stop.get_or_insert_with(|| {
                                EdgeError::invalid(
                                    format!("frame {index}"),
                                    format!(
                                        "{message} (run stopped; --on-bad-frame skip would skip \
                                         it)"
                                    ),
                                )
                            });
                        }
                        OnBadFrame::Skip => self
                            .warnings
                            .push(format!("frame {index} skipped: {message}")),
                    }
                }
                SystemEvent::Mapped(m) => {
                    self.progress.keyframes += 1;
                    self.progress.mapping_queue = m.mapping_queue;
                    if let Some(Ok(r)) = &m.mapping {
                        self.progress.gaussians = r.gaussians;
                    }
                    let index = m.frame_index as i64;
                    if let Some(e) = &m.segmentation_error {
                        self.report
                            .errors
                            .push((index, format!("segmentation: {e}")));
                    }
                    if let Some(Err(e)) = &m.mp {
                        self.report.errors.push((index, format!("mp: {e}")));
                    }
                    if let Some(Err(e)) = &m.mapping {
                        self.report.errors.push((index, format!("mapping: {e}")));
                    }
                    self.report.keyframes.push(*m);
                }
            }
        }
        match stop {
            Some(e) => Err(e),
            None => self.check_errors(),
        }
    }

    fn check_errors(&mut self) -> EdgeResult<()> {
        let new: Vec<(i64, String)> = self.report.errors[self.seen_errors..].to_vec();
        self.seen_errors = self.report.errors.len();
        for (index, message) in new {
            let place = if index >= 0 {
                format!("keyframe at frame {index}")
            } else {
                "mapping".to_string()
            };
            if self.on_bad_frame == OnBadFrame::Stop && message.starts_with("segmentation") {
                return Err(EdgeError::invalid(
                    place,
                    format!(
                        "{message} (run stopped; --on-bad-frame skip keeps the prior in force)"
                    ),
                ));
            }
            self.warnings.push(format!("{place}: {message}"));
        }
        Ok(())
    }
}

/// How a run is driven besides its inputs.
pub struct RunControl<'a> {
    pub limit: Option<usize>,
    pub on_bad_frame: OnBadFrame,
    /// Called after each input frame.
    pub progress: &'a mut dyn FnMut(&Progress),
    /// Receives warnings as they arise.
    pub warn: &'a mut dyn FnMut(&str),
    /// Checked before each frame: when set, the run ends as interrupted (frames not reached
    /// are recorded as skipped, "not processed: run interrupted").
    pub interrupted: &'a AtomicBool,
}

/// Runs `sequence` as `control` says.
pub fn run_sequence(
    sequence: Arc<Sequence>,
    config: &SlamConfig,
    segmenter: Option<Box<dyn Segmenter>>,
    control: RunControl<'_>,
) -> Result<RunReport, RunStopped> {
    let RunControl {
        limit,
        on_bad_frame,
        progress,
        warn,
        interrupted,
    } = control;
    let count = limit.map_or(sequence.len(), |l| l.min(sequence.len()));
    let start = Instant::now();
    let mut driver = Driver {
        records: BTreeMap::new(),
        report: RunReport {
            frames: Vec::new(),
            tracked: BTreeMap::new(),
            keyframes: Vec::new(),
            stats: SystemStats::default(),
            errors: Vec::new(),
            refinement: None,
            pipeline: None,
            wall_s: 0.0,
        },
        on_bad_frame,
        warnings: Vec::new(),
        seen_errors: 0,
        progress: Progress {
            total: count,
            ..Progress::default()
        },
    };
    let stopped = |mut driver: Driver, error: EdgeError, system: Option<System>, note: &str| {
        let warnings = std::mem::take(&mut driver.warnings);
        RunStopped {
            error,
            report: Box::new(driver.abort(&sequence, count, system, note, start)),
            interrupted: note == INTERRUPTED,
            warnings,
        }
    };
    // The system did not start: nothing was computed, no frame record is written.
    let not_started = |driver: Driver, error: EdgeError| RunStopped {
        error,
        report: Box::new(driver.report),
        interrupted: false,
        warnings: Vec::new(),
    };
    let k = &sequence.intrinsics;
    let camera = match PinholeCamera::new(k.fx, k.fy, k.cx, k.cy, k.width, k.height) {
        Ok(c) => c,
        Err(e) => return Err(not_started(driver, e.into())),
    };
    let pipeline = SlamPipeline::new(
        camera,
        config.tracking.clone(),
        config.map.clone(),
        config.mp.clone(),
        config.mapping.clone(),
    );
    let system = pipeline.and_then(|p| System::start(p, segmenter, config.system.clone(), None));
    let mut system = match system {
        Ok(s) => s,
        Err(e) => return Err(not_started(driver, e.into())),
    };
    for index in 0..count {
        if interrupted.load(Ordering::SeqCst) {
            let error = EdgeError::invalid("run", "interrupted");
            return Err(stopped(driver, error, Some(system), INTERRUPTED));
        }
        let entry = &sequence.frames[index];
        driver.records.insert(
            index,
            FrameRecord {
                index,
                timestamp: entry.timestamp,
                rgb: entry.rgb_name(),
                status: Status::Skipped,
                note: "not processed: run ended first".into(),
                world_from_camera: None,
            },
        );
        let frame = sequence.rgb(index).and_then(|rgb| {
            Ok(FrameData {
                index,
                timestamp: entry.timestamp,
                rgb,
                depth: sequence.depth(index)?,
                known_camera_from_world: None,
            })
        });
        let frame = match frame {
            Ok(f) => f,
            Err(e) => {
                let record = driver.records.get_mut(&index);
                match on_bad_frame {
                    OnBadFrame::Stop => {
                        if let Some(r) = record {
                            r.note = format!("bad frame, run stopped: {e}");
                        }
                        let error = EdgeError::invalid(
                            format!("frame {index}"),
                            format!("{e} (run stopped; --on-bad-frame skip would skip it)"),
                        );
                        return Err(stopped(driver, error, Some(system), "run stopped"));
                    }
                    OnBadFrame::Skip => {
                        if let Some(r) = record {
                            r.note = e.to_string();
                        }
                        warn(&format!("frame {index} skipped: {e}"));
                        driver.progress.done = index + 1;
                        driver.progress.elapsed_s = start.elapsed().as_secs_f64();
                        progress(&driver.progress);
                        continue;
                    }
                }
            }
        };
        if let Err(e) = system.push(frame) {
            return Err(stopped(driver, e.into(), Some(system), "run stopped"));
        }
        let events = system.poll();
        if let Err(e) = driver.absorb(events) {
            return Err(stopped(driver, e, Some(system), "run stopped"));
        }
        for w in driver.warnings.drain(..) {
            warn(&w);
        }
        driver.progress.done = index + 1;
        driver.progress.elapsed_s = start.elapsed().as_secs_f64();
        progress(&driver.progress);
    }
    let finished = match system.finish() {
        Ok(f) => f,
        Err(e) => return Err(stopped(driver, e.into(), None, "run stopped")),
    };
    let mut pipeline = finished.pipeline;
    driver.report.stats = finished.stats;
    // Ends of keyframes reported at finish; a segmentation failure there is only a warning.
    driver.on_bad_frame = OnBadFrame::Skip;
    if let Err(e) = driver.absorb(finished.events) {
        warn(&e.to_string());
    }
    let final_iterations = config.mapping.as_ref().map_or(0, |m| m.final_iterations);
    if final_iterations > 0 && !driver.report.keyframes.is_empty() {
        match pipeline.refine_map(final_iterations) {
            Some(Ok(r)) => driver.report.refinement = Some(r),
            Some(Err(e)) => driver
                .report
                .errors
                .push((-1, format!("closing refinement: {e}"))),
            None => {}
        }
    }
    for w in driver.warnings.drain(..) {
        warn(&w);
    }
    let _ = driver.check_errors().map_err(|e| warn(&e.to_string()));
    for w in driver.warnings.drain(..) {
        warn(&w);
    }
    driver.report.pipeline = Some(pipeline);
    driver.finalise();
    driver.report.wall_s = start.elapsed().as_secs_f64();
    if !driver.report.frames.iter().any(|f| f.status.is_tracked()) {
        let error = EdgeError::invalid(sequence.path.display().to_string(), "no frame was tracked");
        return Err(RunStopped {
            error,
            report: Box::new(driver.report),
            interrupted: false,
            warnings: Vec::new(),
        });
    }
    Ok(driver.report)
}

impl Driver {
    /// Frame records in input order with their final poses.
    fn finalise(&mut self) {
        let keyframes: BTreeMap<usize, Matrix4<f64>> = self
            .report
            .pipeline
            .as_ref()
            .map(|p| {
                p.map()
                    .keyframes
                    .keyframes()
                    .iter()
                    .map(|k| (k.id, k.camera_from_world.to_homogeneous()))
                    .collect()
            })
            .unwrap_or_default();
        let mut frames: Vec<FrameRecord> =
            std::mem::take(&mut self.records).into_values().collect();
        for record in &mut frames {
            let summary = self.report.tracked.get(&record.index);
            record.world_from_camera = match summary {
                Some(s) if record.status.is_tracked() => Some(
                    match s
                        .reference
                        .and_then(|(id, c)| keyframes.get(&id).map(|k| c * k))
                    {
                        Some(camera_from_world) => camera_from_world
                            .try_inverse()
                            .unwrap_or(s.world_from_camera),
                        None => s.world_from_camera,
                    },
                ),
                _ => None,
            };
        }
        self.report.frames = frames;
    }

    /// Ends the system after an error and keeps what was computed; frames never reached are
    /// recorded as skipped.
    fn abort(
        mut self,
        sequence: &Sequence,
        count: usize,
        system: Option<System>,
        note: &str,
        start: Instant,
    ) -> RunReport {
        for index in 0..count {
            self.records.entry(index).or_insert_with(|| FrameRecord {
                index,
                timestamp: sequence.frames[index].timestamp,
                rgb: sequence.frames[index].rgb_name(),
                status: Status::Skipped,
                note: String::new(),
                world_from_camera: None,
            });
        }
        for r in self.records.values_mut() {
            if r.status == Status::Skipped
                && (r.note.is_empty() || r.note.starts_with("not processed"))
            {
                r.note = format!("not processed: {note}");
            }
        }
        if let Some(system) = system {
            if let Ok(finished) = system.finish() {
                self.report.stats = finished.stats;
                self.on_bad_frame = OnBadFrame::Skip;
                let _ = self.absorb(finished.events);
                self.report.pipeline = Some(finished.pipeline);
            }
        }
        self.finalise();
        self.report.wall_s = start.elapsed().as_secs_f64();
        self.report
    }
}
