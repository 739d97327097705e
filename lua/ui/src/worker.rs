//! The window's render thread: frames (`gr.frame`) render here, so the UI thread only
//! paints, and a long ray trace leaves the window responsive.
//!
//! One request waits at a time: a newer one replaces it (a drag makes frames faster than
//! they render, and only the latest matters). A running preview is left to finish — its
//! image is a fine stand-in while the next renders, and cancelling previews would starve
//! the display during a drag — but a running hair-lighting or ray-traced frame is
//! cancelled by any newer request, since the user has moved on. Results come back to the
//! UI thread as an event through the event loop's proxy, which also wakes it.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use grsh_engine::{EngineError, Image, Progress};
use grsh_gr::{Frame, FrameMode};
use winit::event_loop::EventLoopProxy;

/// The least time between two progress wake-ups of the UI thread.
const WAKE_EVERY_MS: u64 = 100;

/// What the render thread tells the UI thread.
#[derive(Debug)]
pub enum UiEvent {
    /// A request finished: its image, how to show it (the frame's own output settings:
    /// a composited frame whose hair is shaded as radiance is sRGB-encoded even where the
    /// plan left the transfer to `auto`) and the seconds it took, or why it did not.
    Done { id: u64, result: Result<(Image, grsh_engine::OutputSettings, f64), JobError> },
    /// A running job made progress worth showing.
    Progress,
    /// A progressive renderer finished a pass: the image so far, after `samples` per pixel.
    Refined { id: u64, image: Image, samples: u32 },
}

#[derive(Debug)]
pub enum JobError {
    Cancelled,
    Failed(String),
}

/// A job's progress, written by the render thread and read by the status line.
pub struct JobProgress {
    /// The job this reports on, so the UI thread can drop refinements of stale jobs.
    id: u64,
    phase: Mutex<String>,
    total: AtomicU64,
    done: AtomicU64,
    cancel: AtomicBool,
    proxy: Mutex<EventLoopProxy<UiEvent>>,
    /// Milliseconds after `started` of the last wake-up; atomic, because renderers report
    /// progress from every thread of their parallel loops.
    last_wake_ms: AtomicU64,
    started: Instant,
}

impl JobProgress {
    pub fn new(id: u64, proxy: EventLoopProxy<UiEvent>) -> JobProgress {
        JobProgress {
            id,
            phase: Mutex::new(String::new()),
            total: AtomicU64::new(0),
            done: AtomicU64::new(0),
            cancel: AtomicBool::new(false),
            proxy: Mutex::new(proxy),
            last_wake_ms: AtomicU64::new(0),
            started: Instant::now(),
        }
    }

    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// The current phase and the fraction of it done.
    pub fn snapshot(&self) -> (String, f32) {
        let phase = self.phase.lock().map(|p| p.clone()).unwrap_or_default();
        let total = self.total.load(Ordering::Relaxed);
        let done = self.done.load(Ordering::Relaxed);
        let fraction = if total == 0 { 0.0 } else { (done as f64 / total as f64).min(1.0) as f32 };
        (phase, fraction)
    }

    /// Wakes the UI thread at most ten times a second, so the bar moves without a flood.
    fn wake(&self) {
        let now = self.started.elapsed().as_millis() as u64;
        let last = self.last_wake_ms.load(Ordering::Relaxed);
        // Only the thread that wins the exchange sends, so the proxy's lock is taken at most
        // ten times a second, never per unit of work.
        if now >= last + WAKE_EVERY_MS
            && self.last_wake_ms.compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed).is_ok()
        {
            if let Ok(p) = self.proxy.lock() {
                let _ = p.send_event(UiEvent::Progress);
            }
        }
    }
}

impl Progress for JobProgress {
    fn start(&self, label: &str, total: u64) {
        if let Ok(mut p) = self.phase.lock() {
            *p = label.to_string();
        }
        self.total.store(total, Ordering::Relaxed);
        self.done.store(0, Ordering::Relaxed);
        self.wake();
    }
    fn advance(&self, units: u64) {
        self.done.fetch_add(units, Ordering::Relaxed);
        self.wake();
    }
    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
    /// Every pass goes to the window (passes double in length, so there are few), unless
    /// the job was cancelled meanwhile.
    fn partial(&self, image: &Image, samples: u32) {
        if self.cancelled() {
            return;
        }
        if let Ok(p) = self.proxy.lock() {
            let _ = p.send_event(UiEvent::Refined { id: self.id, image: image.clone(), samples });
        }
    }
}

pub struct Request {
    pub id: u64,
    pub frame: Arc<Frame>,
    pub width: u32,
    pub height: u32,
    pub progress: Arc<JobProgress>,
}

/// The job on the render thread now.
#[derive(Clone)]
pub struct Running {
    pub id: u64,
    pub mode: FrameMode,
    pub progress: Arc<JobProgress>,
    pub since: Instant,
}

#[derive(Default)]
struct Slot {
    pending: Option<Request>,
    running: Option<Running>,
    shutdown: bool,
}

type Shared = Arc<(Mutex<Slot>, Condvar)>;

pub struct Worker {
    shared: Shared,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    pub fn start(proxy: EventLoopProxy<UiEvent>) -> std::io::Result<Worker> {
        let shared: Shared = Arc::new((Mutex::new(Slot::default()), Condvar::new()));
        let s = shared.clone();
        let thread = std::thread::Builder::new().name("grsh-ui render".into()).spawn(move || run(s, proxy))?;
        Ok(Worker { shared, thread: Some(thread) })
    }

    /// Queues `req` in place of any waiting request; cancels a running non-preview job.
    pub fn submit(&self, req: Request) {
        let (lock, cv) = &*self.shared;
        let Ok(mut slot) = lock.lock() else { return };
        if let Some(r) = &slot.running {
            if r.mode != FrameMode::Preview {
                r.progress.cancel();
            }
        }
        slot.pending = Some(req);
        cv.notify_one();
    }

    pub fn running(&self) -> Option<Running> {
        self.shared.0.lock().ok().and_then(|s| s.running.clone())
    }

    /// Cancels what runs and drops what waits (the window closed, or it shows something else).
    pub fn cancel_all(&self) {
        if let Ok(mut slot) = self.shared.0.lock() {
            slot.pending = None;
            if let Some(r) = &slot.running {
                r.progress.cancel();
            }
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let (lock, cv) = &*self.shared;
        if let Ok(mut slot) = lock.lock() {
            slot.shutdown = true;
            slot.pending = None;
            if let Some(r) = &slot.running {
                r.progress.cancel();
            }
        }
        cv.notify_one();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run(shared: Shared, proxy: EventLoopProxy<UiEvent>) {
    let (lock, cv) = &*shared;
    loop {
        let req = {
            let Ok(mut slot) = lock.lock() else { return };
            loop {
                if slot.shutdown {
                    return;
                }
                if let Some(req) = slot.pending.take() {
                    slot.running = Some(Running {
                        id: req.id,
                        mode: req.frame.mode,
                        progress: req.progress.clone(),
                        since: Instant::now(),
                    });
                    break req;
                }
                slot = match cv.wait(slot) {
                    Ok(s) => s,
                    Err(_) => return,
                };
            }
        };
        let started = Instant::now();
        // A panic in a renderer must not take the window's render thread with it.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            req.frame.render(req.width, req.height, req.progress.as_ref())
        }));
        let result = match outcome {
            Ok(Ok(out)) => Ok((out.image, out.output, started.elapsed().as_secs_f64())),
            Ok(Err(EngineError::Cancelled)) => Err(JobError::Cancelled),
            Ok(Err(e)) => Err(JobError::Failed(e.to_string())),
            Err(p) => {
                let what = p
                    .downcast_ref::<String>()
                    .map(String::as_str)
                    .or_else(|| p.downcast_ref::<&str>().copied())
                    .unwrap_or("a panic");
                Err(JobError::Failed(format!("the renderer failed: {what}")))
            }
        };
        if let Ok(mut slot) = lock.lock() {
            slot.running = None;
        }
        if proxy.send_event(UiEvent::Done { id: req.id, result }).is_err() {
            // The event loop is gone; nothing will read results any more.
            return;
        }
    }
}
