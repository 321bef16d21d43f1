//! The concurrent runner: tracking, semantic and mapping threads joined by channels
//! (module header of [`super`]). The map is shared under a mutex that tracking takes per
//! frame and mapping per MP update and per optimisation iteration.

use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};
use std::sync::mpsc::{channel, sync_channel, Receiver, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::Instant;

use super::stages::{ms, segment, Back, Front, KeyframeWork};
use super::{
    Finished, FrameData, MappedHook, PriorInForce, Segmenter, SharedPrior, SystemConfig,
    SystemEvent, SystemStats,
};
use crate::error::{CoreError, CoreResult};
use crate::map::SlamMap;
use crate::pipeline::SlamPipeline;

type PriorReply = CoreResult<(Arc<PriorInForce>, f64)>;

struct SegJob {
    frame: Arc<FrameData>,
    reply: SyncSender<PriorReply>,
}

struct MapJob {
    work: KeyframeWork,
    prior: Option<Receiver<PriorReply>>,
    queued: Instant,
}

/// State every thread reads.
struct Shared {
    map: Mutex<SlamMap>,
    prior: Mutex<SharedPrior>,
    tau_bits: AtomicU32,
    /// Keyframes queued for mapping and not yet taken.
    waiting: AtomicUsize,
    max_waiting: AtomicUsize,
    calls: AtomicUsize,
    /// Σ segmentation ms ×1000 (µs).
    seg_us: AtomicUsize,
    cut: AtomicUsize,
    mapped: AtomicUsize,
}

impl Shared {
    fn new(map: SlamMap, tau: f32) -> Self {
        Self {
            map: Mutex::new(map),
            prior: Mutex::new(SharedPrior::default()),
            tau_bits: AtomicU32::new(tau.to_bits()),
            waiting: AtomicUsize::new(0),
            max_waiting: AtomicUsize::new(0),
            calls: AtomicUsize::new(0),
            seg_us: AtomicUsize::new(0),
            cut: AtomicUsize::new(0),
            mapped: AtomicUsize::new(0),
        }
    }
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
    tracking: Option<JoinHandle<Front>>,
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

impl Threaded {
    pub fn spawn(
        front: Front,
        map: SlamMap,
        back: Back,
        segmenter: Option<Box<dyn Segmenter>>,
        config: SystemConfig,
        after_mapping: Option<MappedHook>,
    ) -> CoreResult<Self> {
        let shared = Arc::new(Shared::new(map, back.tau));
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
                        if let Ok((p, t)) = &r {
                            shared.calls.fetch_add(1, Ordering::Relaxed);
                            shared
                                .seg_us
                                .fetch_add((t * 1e3) as usize, Ordering::Relaxed);
                            let mut slot = lock(&shared.prior);
                            if slot
                                .latest
                                .as_ref()
                                .is_none_or(|l| l.frame_index < p.frame_index)
                            {
                                slot.latest = Some(Arc::clone(p));
                            }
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
            let mut back = back;
            spawn("dags-mapping", move || {
                while let Ok(job) = map_rx.recv() {
                    shared.waiting.fetch_sub(1, Ordering::SeqCst);
                    let prior = job
                        .prior
                        .map(|rx| rx.recv().unwrap_or_else(|_| Err(stopped("semantic stage"))));
                    let prepared = {
                        let mut map = lock(&shared.map);
                        back.prepare(&mut map, &job.work, prior)
                    };
                    shared.tau_bits.store(back.tau.to_bits(), Ordering::Relaxed);
                    let mut report = prepared.report;
                    if report.u_bar.is_some() {
                        lock(&shared.prior).u_bar = report.u_bar;
                    }
                    if let Some(mut j) = prepared.job {
                        let mut failed = None;
                        loop {
                            let step = {
                                let mut map = lock(&shared.map);
                                back.iterate(&mut map, &mut j)
                            };
                            match step {
                                Ok(true) => {}
                                Ok(false) => break,
                                Err(e) => {
                                    failed = Some(e);
                                    break;
                                }
                            }
                            if backlog > 0
                                && j.done() >= backlog
                                && shared.waiting.load(Ordering::SeqCst) > 0
                            {
                                j.stop();
                                report.stopped_early = true;
                                shared.cut.fetch_add(1, Ordering::Relaxed);
                                break;
                            }
                        }
                        report.mapping = match failed {
                            Some(e) => Some(Err(e)),
                            None => {
                                let mut map = lock(&shared.map);
                                back.finish(&mut map, j)
                            }
                        };
                        if let Some(hook) = after_mapping {
                            hook();
                        }
                    }
                    report.latency_ms = ms(job.queued);
                    shared.mapped.fetch_add(1, Ordering::Relaxed);
                    if events.send(SystemEvent::Mapped(Box::new(report))).is_err() {
                        break;
                    }
                }
                back
            })?
        };

        let tracking = {
            let shared = Arc::clone(&shared);
            let events = event_tx;
            let mut front = front;
            spawn("dags-tracking", move || {
                let mut seg_tx = seg_tx;
                let mut map_tx = Some(map_tx);
                while let Ok(frame) = input_rx.recv() {
                    let index = frame.index;
                    let frame = Arc::new(frame);
                    let u_bar = {
                        let slot = lock(&shared.prior);
                        if let Some(p) = &slot.latest {
                            if front
                                .prior
                                .as_ref()
                                .is_none_or(|q| q.frame_index < p.frame_index)
                            {
                                front.prior = Some(Arc::clone(p));
                            }
                        }
                        slot.u_bar
                    };
                    if front.needs_initial_prior() {
                        if let Some(tx) = &seg_tx {
                            let (reply, rx) = sync_channel(1);
                            let r = tx
                                .send(SegJob {
                                    frame: Arc::clone(&frame),
                                    reply,
                                })
                                .map_err(|_| stopped("semantic stage"))
                                .and_then(|_| {
                                    rx.recv().unwrap_or_else(|_| Err(stopped("semantic stage")))
                                });
                            match r {
                                Ok((p, _)) => front.prior = Some(p),
                                Err(error) => {
                                    let _ = events.send(SystemEvent::FrameFailed { index, error });
                                    continue;
                                }
                            }
                        }
                    }
                    let tracked = {
                        let mut map = lock(&shared.map);
                        front.track(&mut map, &frame, u_bar)
                    };
                    let (mut tracked, work) = match tracked {
                        Ok(x) => x,
                        Err(error) => {
                            let _ = events.send(SystemEvent::FrameFailed { index, error });
                            continue;
                        }
                    };
                    let Some(work) = work else {
                        let _ = events.send(SystemEvent::Tracked(Box::new(tracked)));
                        continue;
                    };
                    let prior = if work.segment {
                        seg_tx.as_ref().and_then(|tx| {
                            let (reply, rx) = sync_channel(1);
                            tx.send(SegJob {
                                frame: Arc::clone(&frame),
                                reply,
                            })
                            .ok()
                            .map(|_| rx)
                        })
                    } else {
                        None
                    };
                    let waiting = shared.waiting.fetch_add(1, Ordering::SeqCst) + 1;
                    shared.max_waiting.fetch_max(waiting, Ordering::SeqCst);
                    tracked.mapping_queue = waiting;
                    let _ = events.send(SystemEvent::Tracked(Box::new(tracked)));
                    let sent = map_tx.as_ref().is_some_and(|tx| {
                        tx.send(MapJob {
                            work,
                            prior,
                            queued: Instant::now(),
                        })
                        .is_ok()
                    });
                    if !sent {
                        // The mapping thread stopped: tracking goes on alone.
                        shared.waiting.fetch_sub(1, Ordering::SeqCst);
                        map_tx = None;
                    }
                }
                seg_tx.take();
                front
            })?
        };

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
        loop {
            match self.events.try_recv() {
                Ok(e) => out.push(e),
                Err(TryRecvError::Empty | TryRecvError::Disconnected) => return out,
            }
        }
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
        let (Some(front), Some(back)) = (front, back) else {
            return Err(stopped("system"));
        };
        let events = self.poll();
        let shared = Arc::try_unwrap(self.shared).map_err(|_| stopped("system"))?;
        let map = shared
            .map
            .into_inner()
            .unwrap_or_else(PoisonError::into_inner);
        let keyframes = shared.mapped.load(Ordering::Relaxed);
        let stats = SystemStats {
            frames: self.frames,
            keyframes,
            segmentation_calls: shared.calls.load(Ordering::Relaxed),
            segmentation_ms: shared.seg_us.load(Ordering::Relaxed) as f64 / 1e3,
            max_mapping_queue: shared.max_waiting.load(Ordering::Relaxed),
            cut_keyframes: shared.cut.load(Ordering::Relaxed),
        };
        let decisions = front.decisions().to_vec();
        let pipeline = SlamPipeline::from_parts(
            front.tracker,
            map,
            back.mp_loop,
            back.mapping,
            back.tau,
            front.mp_config,
        );
        Ok(Finished {
            pipeline,
            events,
            decisions,
            stats,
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
