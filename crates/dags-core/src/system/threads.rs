//! The concurrent runner (module header of [`super`]): the tracking thread runs tracking, the
//! scheduler and the MP stage (carving, MP update, insertion), the semantic thread the
//! segmenter, the mapping thread the optimisation. The map is shared under a mutex that
//! tracking takes per frame (after its feature extraction) and per MP update, and mapping
//! once per optimisation iteration, to apply its update and copy what the next one renders.
//! The render and backward pass, most of mapping's time, run outside it ([`run_job`]).
//!
//! A keyframe that requested segmentation waits for it before its MP update. With
//! `wait_for_segmentation` (the default) tracking waits too, so the next frame reads the
//! keyframe's M as in deterministic mode; without it tracking goes on and runs that update as
//! soon as the prior arrives (checked before each frame), or before the next keyframe's at
//! the latest. When carving or insertion change the Gaussian
//! set under a mapping job, the job takes the new means as its L_MP reference
//! ([`crate::pipeline::KeyframeJob::rebase`]).

use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::Instant;

use super::stages::{ms, segment, Back, Front, KeyframeWork, MapWork, MpStage};
use super::{
    Finished, FrameData, MappedHook, PriorInForce, Segmenter, SystemConfig, SystemEvent,
    SystemStats,
};
use crate::error::{CoreError, CoreResult};
use crate::map::SlamMap;
use crate::pipeline::{KeyframeJob, SlamPipeline};

type PriorReply = CoreResult<(Arc<PriorInForce>, f64)>;

struct SegJob {
    frame: Arc<FrameData>,
    reply: SyncSender<PriorReply>,
}

struct MapJob {
    work: MapWork,
    queued: Instant,
}

/// State every thread reads.
struct Shared {
    map: Mutex<SlamMap>,
    /// τ of the last MP update (f32 bits).
    tau_bits: AtomicU32,
    /// Keyframes queued for mapping and not yet taken.
    waiting: AtomicUsize,
    max_waiting: AtomicUsize,
    calls: AtomicUsize,
    /// Σ segmentation time (µs).
    seg_us: AtomicUsize,
    cut: AtomicUsize,
    mapped: AtomicUsize,
    /// Mapping iterations rendered again because the Gaussian set changed under them.
    rerendered: AtomicUsize,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A stage that panicked while holding the lock is reported by `finish`; the data is
    // still read for the report.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

pub(crate) struct Threaded {
    threads: Threads,
    events: Receiver<SystemEvent>,
    shared: Arc<Shared>,
    frames: usize,
}

/// The input channel and the threads; dropped without `finish` (an error, Ctrl-C) it closes
/// the input and lets the threads drain and end, discarding their results.
struct Threads {
    input: Option<SyncSender<FrameData>>,
    tracking: Option<JoinHandle<(Front, MpStage)>>,
    semantic: Option<JoinHandle<()>>,
    mapping: Option<JoinHandle<Back>>,
}

impl Drop for Threads {
    fn drop(&mut self) {
        self.input.take();
        let _ = joined(self.tracking.take(), "tracking stage");
        let _ = joined(self.mapping.take(), "mapping stage");
        let _ = joined(self.semantic.take(), "semantic stage");
    }
}

fn stopped(stage: &str) -> CoreError {
    CoreError::Stage {
        stage: stage.into(),
        reason: "the thread stopped (see the error reported before)".into(),
    }
}

fn joined<T>(handle: Option<JoinHandle<T>>, stage: &str) -> CoreResult<Option<T>> {
    match handle.map(JoinHandle::join) {
        None => Ok(None),
        Some(Ok(v)) => Ok(Some(v)),
        Some(Err(panic)) => {
            let reason = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "panicked".into());
            Err(CoreError::Stage {
                stage: stage.into(),
                reason: format!("thread panicked: {reason}"),
            })
        }
    }
}

/// The tracking thread's state.
struct TrackingThread {
    front: Front,
    stage: MpStage,
    shared: Arc<Shared>,
    events: Sender<SystemEvent>,
    seg_tx: Option<Sender<SegJob>>,
    map_tx: Option<SyncSender<MapJob>>,
    /// A keyframe waiting for its segmentation.
    pending: Option<(KeyframeWork, Receiver<PriorReply>, Instant)>,
    /// `SystemConfig::wait_for_segmentation`.
    wait_for_segmentation: bool,
}

impl TrackingThread {
    fn request(&self, frame: &Arc<FrameData>) -> Option<Receiver<PriorReply>> {
        let tx = self.seg_tx.as_ref()?;
        let (reply, rx) = sync_channel(1);
        tx.send(SegJob {
            frame: Arc::clone(frame),
            reply,
        })
        .ok()?;
        Some(rx)
    }

    fn run(mut self, input: Receiver<FrameData>) -> (Front, MpStage) {
        while let Ok(frame) = input.recv() {
            let index = frame.index;
            let frame = Arc::new(frame);
            self.settle_pending(false);
            if self.front.needs_initial_prior() {
                let r = self
                    .request(&frame)
                    .ok_or_else(|| stopped("semantic stage"))
                    .and_then(|rx| rx.recv().unwrap_or_else(|_| Err(stopped("semantic stage"))));
                match r {
                    Ok((p, _)) => self.front.prior = Some(p),
                    Err(error) => {
                        let _ = self.events.send(SystemEvent::FrameFailed { index, error });
                        continue;
                    }
                }
            }
            // Feature extraction needs no map: it runs beside the mapping thread's render.
            let tracked = self.front.extract(&frame).and_then(|extracted| {
                let mut map = lock(&self.shared.map);
                self.front
                    .track_extracted(&mut map, &frame, self.stage.signals, extracted)
            });
            let (tracked, work) = match tracked {
                Ok(x) => x,
                Err(error) => {
                    let _ = self.events.send(SystemEvent::FrameFailed { index, error });
                    continue;
                }
            };
            let _ = self.events.send(SystemEvent::Tracked(Box::new(tracked)));
            let Some(work) = work else { continue };
            // One keyframe waits for segmentation at a time: the previous one goes first.
            self.settle_pending(true);
            let reply = if work.segment {
                self.request(&frame)
            } else {
                None
            };
            match reply {
                Some(rx) => {
                    self.pending = Some((work, rx, Instant::now()));
                    if self.wait_for_segmentation {
                        self.settle_pending(true);
                    }
                }
                None => self.mp_update(work, None, Instant::now()),
            }
        }
        self.settle_pending(true);
        (self.front, self.stage)
    }

    /// Runs the pending keyframe's MP update once its prior arrived (`wait`: block for it).
    fn settle_pending(&mut self, wait: bool) {
        let Some((work, rx, queued)) = self.pending.take() else {
            return;
        };
        let reply = if wait {
            rx.recv().unwrap_or_else(|_| Err(stopped("semantic stage")))
        } else {
            match rx.try_recv() {
                Ok(r) => r,
                Err(TryRecvError::Empty) => {
                    self.pending = Some((work, rx, queued));
                    return;
                }
                Err(TryRecvError::Disconnected) => Err(stopped("semantic stage")),
            }
        };
        if let Ok((p, _)) = &reply {
            if self
                .front
                .prior
                .as_ref()
                .is_none_or(|q| q.frame_index < p.frame_index)
            {
                self.front.prior = Some(Arc::clone(p));
            }
        }
        self.mp_update(work, Some(reply), queued);
    }

    fn mp_update(&mut self, work: KeyframeWork, prior: Option<PriorReply>, queued: Instant) {
        let done = {
            let mut map = lock(&self.shared.map);
            // The mapping thread sees a changed Gaussian set through the map's row
            // generation and count (`KeyframeJob::is_stale`, `SlamMap::rows_since`).
            self.stage.run(&mut map, &work, prior)
        };
        self.shared
            .tau_bits
            .store(self.stage.tau.to_bits(), Ordering::Relaxed);
        let waiting = self.shared.waiting.fetch_add(1, Ordering::SeqCst) + 1;
        self.shared.max_waiting.fetch_max(waiting, Ordering::SeqCst);
        let mut done = done;
        done.report.mapping_queue = waiting;
        let sent = self
            .map_tx
            .as_ref()
            .is_some_and(|tx| tx.send(MapJob { work: done, queued }).is_ok());
        if !sent {
            // The mapping thread stopped: tracking goes on alone.
            self.shared.waiting.fetch_sub(1, Ordering::SeqCst);
            self.map_tx = None;
        }
    }
}

/// Runs `job`'s iterations; returns whether the back-log rule cut them (another keyframe
/// waits and `backlog` iterations are done). The map's lock is held only to apply an
/// iteration's update and to copy what the next one renders, both under one lock: the
/// render and the backward pass run without it, beside tracking. When the tracking thread
/// changed the Gaussian set during a render, the update follows the rows to where they went
/// ([`crate::map::SlamMap::rows_since`]); if the map no longer knows, the iteration is
/// rendered again (counted), and after two such losses it runs whole under the lock.
fn run_job(
    back: &mut Back,
    shared: &Shared,
    job: &mut KeyframeJob,
    backlog: usize,
) -> CoreResult<bool> {
    // After an iteration: Some(false) once the job's iterations are done, Some(true) when the
    // back-log rule cuts it, None to go on.
    let end = |job: &mut KeyframeJob, more: bool| {
        if !more {
            return Some(false);
        }
        let cut = backlog > 0 && job.done() >= backlog && shared.waiting.load(Ordering::SeqCst) > 0;
        if cut {
            job.stop();
        }
        cut.then_some(true)
    };
    let mut lost = 0;
    let mut next = None;
    loop {
        let input = match next.take() {
            Some(input) => input,
            None => {
                let mut map = lock(&shared.map);
                if job.is_stale(&map) {
                    job.rebase(&map);
                }
                if lost >= 2 {
                    lost = 0;
                    let more = back.iterate(&mut map, job)?;
                    match end(job, more) {
                        Some(cut) => return Ok(cut),
                        None => continue,
                    }
                }
                match back.snapshot(&map, job)? {
                    Some(input) => input,
                    None => return Ok(false),
                }
            }
        };
        let Some(rendered) = back.render(input, job) else {
            return Ok(false);
        };
        let rendered = rendered?;
        let map = &mut *lock(&shared.map);
        match back.apply(map, job, rendered)? {
            Some(more) => {
                // The update rebased the job itself if the rows moved.
                lost = 0;
                if let Some(cut) = end(job, more) {
                    return Ok(cut);
                }
                next = back.snapshot(map, job)?;
                if next.is_none() {
                    return Ok(false);
                }
            }
            None => {
                shared.rerendered.fetch_add(1, Ordering::Relaxed);
                lost += 1;
            }
        }
    }
}

fn mapping_thread(
    mut back: Back,
    shared: Arc<Shared>,
    jobs: Receiver<MapJob>,
    events: Sender<SystemEvent>,
    backlog: usize,
    after_mapping: Option<MappedHook>,
) -> Back {
    while let Ok(job) = jobs.recv() {
        shared.waiting.fetch_sub(1, Ordering::SeqCst);
        let work = job.work;
        let begun = {
            let map = lock(&shared.map);
            back.begin(&map, &work)
        };
        let tau = work.tau;
        let mut report = work.report;
        match begun {
            None => {}
            Some(Err(e)) => report.mapping = Some(Err(e)),
            Some(Ok(mut j)) => {
                let mut failed = None;
                match run_job(&mut back, &shared, &mut j, backlog) {
                    Ok(cut) => {
                        if cut {
                            report.stopped_early = true;
                            shared.cut.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    Err(e) => failed = Some(e),
                }
                report.mapping = match failed {
                    Some(e) => Some(Err(e)),
                    None => {
                        let mut map = lock(&shared.map);
                        if j.is_stale(&map) {
                            j.rebase(&map);
                        }
                        back.finish(&mut map, j, tau)
                    }
                };
                if let Some(hook) = after_mapping {
                    hook();
                }
            }
        }
        report.latency_ms = ms(job.queued);
        shared.mapped.fetch_add(1, Ordering::Relaxed);
        if events.send(SystemEvent::Mapped(Box::new(report))).is_err() {
            break;
        }
    }
    back
}

impl Threaded {
    pub fn spawn(
        front: Front,
        stage: MpStage,
        map: SlamMap,
        back: Back,
        segmenter: Option<Box<dyn Segmenter>>,
        config: SystemConfig,
        after_mapping: Option<MappedHook>,
    ) -> CoreResult<Self> {
        // The mapping thread renders copies and lands them through the row log.
        let mut map = map;
        map.keep_row_log(true);
        let shared = Arc::new(Shared {
            map: Mutex::new(map),
            tau_bits: AtomicU32::new(stage.tau.to_bits()),
            waiting: AtomicUsize::new(0),
            max_waiting: AtomicUsize::new(0),
            calls: AtomicUsize::new(0),
            seg_us: AtomicUsize::new(0),
            cut: AtomicUsize::new(0),
            mapped: AtomicUsize::new(0),
            rerendered: AtomicUsize::new(0),
        });
        let (input_tx, input_rx) = sync_channel::<FrameData>(config.input_queue);
        let (event_tx, event_rx) = channel::<SystemEvent>();
        // A job blocked in `send` counts as waiting too: `max_mapping_queue - 1` buffered plus
        // that one.
        let (map_tx, map_rx) = sync_channel::<MapJob>(config.max_mapping_queue - 1);
        let (width, height) = (back.camera.width as usize, back.camera.height as usize);

        let (seg_tx, semantic) = match segmenter {
            Some(mut seg) => {
                let (tx, rx) = channel::<SegJob>();
                let shared = Arc::clone(&shared);
                let mp = front.mp_config.clone();
                let handle = spawn("dags-semantic", move || {
                    while let Ok(job) = rx.recv() {
                        let r = segment(seg.as_mut(), &job.frame, width, height, &mp);
                        if let Ok((_, t)) = &r {
                            shared.calls.fetch_add(1, Ordering::Relaxed);
                            shared
                                .seg_us
                                .fetch_add((t * 1e3) as usize, Ordering::Relaxed);
                        }
                        // The requester may have stopped; nothing else to do then.
                        let _ = job.reply.send(r);
                    }
                })?;
                (Some(tx), Some(handle))
            }
            None => (None, None),
        };

        let mapping = {
            let shared = Arc::clone(&shared);
            let events = event_tx.clone();
            let backlog = config.backlog_iterations;
            spawn("dags-mapping", move || {
                mapping_thread(back, shared, map_rx, events, backlog, after_mapping)
            })?
        };

        let state = TrackingThread {
            front,
            stage,
            shared: Arc::clone(&shared),
            events: event_tx,
            seg_tx,
            map_tx: Some(map_tx),
            pending: None,
            wait_for_segmentation: config.wait_for_segmentation,
        };
        let tracking = spawn("dags-tracking", move || state.run(input_rx))?;

        Ok(Self {
            threads: Threads {
                input: Some(input_tx),
                tracking: Some(tracking),
                semantic,
                mapping: Some(mapping),
            },
            events: event_rx,
            shared,
            frames: 0,
        })
    }

    pub fn push(&mut self, frame: FrameData) -> CoreResult<()> {
        let tx = self
            .threads
            .input
            .as_ref()
            .ok_or_else(|| stopped("tracking stage"))?;
        tx.send(frame).map_err(|_| stopped("tracking stage"))?;
        self.frames += 1;
        Ok(())
    }

    pub fn poll(&mut self) -> Vec<SystemEvent> {
        let mut out = Vec::new();
        while let Ok(e) = self.events.try_recv() {
            out.push(e);
        }
        out
    }

    pub fn with_map<R>(&self, f: impl FnOnce(&SlamMap, f32) -> R) -> R {
        let map = lock(&self.shared.map);
        f(
            &map,
            f32::from_bits(self.shared.tau_bits.load(Ordering::Relaxed)),
        )
    }

    pub fn finish(mut self) -> CoreResult<Finished> {
        self.threads.input.take();
        let front = joined(self.threads.tracking.take(), "tracking stage");
        let back = joined(self.threads.mapping.take(), "mapping stage");
        let semantic = joined(self.threads.semantic.take(), "semantic stage");
        let (front, back) = (front?, back?);
        semantic?;
        let (Some((front, stage)), Some(back)) = (front, back) else {
            return Err(stopped("system"));
        };
        let events = self.poll();
        let shared = Arc::try_unwrap(self.shared).map_err(|_| stopped("system"))?;
        let mut map = shared
            .map
            .into_inner()
            .unwrap_or_else(PoisonError::into_inner);
        map.keep_row_log(false);
        let stats = SystemStats {
            frames: self.frames,
            keyframes: shared.mapped.load(Ordering::Relaxed),
            segmentation_calls: shared.calls.load(Ordering::Relaxed),
            segmentation_ms: shared.seg_us.load(Ordering::Relaxed) as f64 / 1e3,
            max_mapping_queue: shared.max_waiting.load(Ordering::Relaxed),
            cut_keyframes: shared.cut.load(Ordering::Relaxed),
            rerendered_iterations: shared.rerendered.load(Ordering::Relaxed),
        };
        let decisions = front.decisions().to_vec();
        let front_state = front.state(stage.signals);
        let pipeline = SlamPipeline::from_parts(
            front.tracker,
            map,
            stage.mp_loop,
            back.mapping,
            stage.tau,
            front.mp_config,
        );
        Ok(Finished {
            pipeline,
            events,
            decisions,
            stats,
            front: front_state,
        })
    }
}

fn spawn<T: Send + 'static>(
    name: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> CoreResult<JoinHandle<T>> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(f)
        .map_err(|e| CoreError::Stage {
            stage: name.into(),
            reason: format!("cannot start the thread: {e}"),
        })
}
