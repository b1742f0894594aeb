//! Background jobs for the UI: named worker threads that report over bounded
//! channels, can be cancelled, and carry a generation number so that a result for
//! a request the user has since replaced is dropped.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

/// Why a job gave no result: the user cancelled it (never shown as an
/// error), or it failed with the text shown to the user.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum JobError {
    /// The user cancelled the job (or replaced its request).
    Cancelled,
    /// The job failed; the error as shown to the user.
    Failed(String),
}

impl JobError {
    /// The text shown for the error (`None` for a cancelled job).
    #[must_use]
    pub fn shown(&self) -> Option<&str> {
        match self {
            Self::Cancelled => None,
            Self::Failed(e) => Some(e),
        }
    }
}

impl std::fmt::Display for JobError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Cancelled => f.write_str("cancelled"),
            Self::Failed(e) => f.write_str(e),
        }
    }
}

impl From<String> for JobError {
    fn from(e: String) -> Self {
        Self::Failed(e)
    }
}

impl From<&str> for JobError {
    fn from(e: &str) -> Self {
        Self::Failed(e.to_string())
    }
}

impl From<crate::io::error::FormatError> for JobError {
    /// A file error as the window shows it; the loader's cancellation is a
    /// cancelled job.
    fn from(e: crate::io::error::FormatError) -> Self {
        match e {
            crate::io::error::FormatError::Cancelled { .. } => Self::Cancelled,
            other => Self::Failed(other.to_string()),
        }
    }
}

/// A message from a worker.
#[derive(Debug)]
pub enum JobEvent<T> {
    /// Progress in [0, 1] and a short status text.
    Progress(f32, String),
    /// The result.
    Done(T),
    /// Why there is no result.
    Failed(JobError),
}

/// The UI side of a running job.
pub struct Job<T> {
    /// What the job does, for the status bar.
    pub label: String,
    /// The generation this job was started for.
    pub generation: u64,
    /// The latest progress.
    pub progress: f32,
    /// The latest status text.
    pub status: String,
    /// When it started.
    pub started: std::time::Instant,
    cancel: Arc<AtomicBool>,
    rx: Receiver<JobEvent<T>>,
}

/// How soon the window shows a job's progress: at most about 5 redraws a
/// second come from progress (results and errors repaint at once).
pub const PROGRESS_REPAINT: std::time::Duration = std::time::Duration::from_millis(200);

/// The worker side: report progress and check for cancellation.
#[derive(Clone)]
pub struct JobHandle<T> {
    tx: SyncSender<JobEvent<T>>,
    cancel: Arc<AtomicBool>,
    ctx: egui::Context,
}

impl<T> JobHandle<T> {
    /// Reports progress (dropped if the UI is behind: progress is not precious)
    /// and asks for a repaint within [`PROGRESS_REPAINT`], so that frequent
    /// progress does not redraw the panels at full rate while the job needs
    /// the cores (on a CPU renderer the drawing competes with the job).
    /// Returns false once cancelled.
    pub fn progress(&self, fraction: f32, status: impl Into<String>) -> bool {
        match self
            .tx
            .try_send(JobEvent::Progress(fraction, status.into()))
        {
            Ok(()) => self.ctx.request_repaint_after(PROGRESS_REPAINT),
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {}
        }
        !self.cancelled()
    }

    /// True once the user cancelled.
    #[must_use]
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    fn finish(&self, event: JobEvent<T>) {
        // The final message must arrive: block until the UI has room.
        let _ = self.tx.send(event);
        self.ctx.request_repaint();
    }
}

/// How much lower than the UI thread background workers run (Linux `nice`).
pub const BACKGROUND_NICE: i32 = 10;

/// A rayon pool on every core for long background work, its threads at a
/// lower priority ([`BACKGROUND_NICE`]) so the UI thread preempts them and the
/// window stays interactive while no core idles. Threads are named `NAME-i`.
pub fn background_pool(name: &'static str) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(rayon::current_num_threads().max(1))
        .thread_name(move |i| format!("{name}-{i}"))
        .start_handler(|_| lower_this_threads_priority())
        .build()
        .map_err(|e| format!("cannot start the {name} threads: {e}"))
}

/// Lowers the calling thread's priority by [`BACKGROUND_NICE`] (Linux sets
/// niceness per thread); elsewhere, or where refused, it keeps its priority.
pub fn lower_this_threads_priority() {
    #[cfg(target_os = "linux")]
    {
        let tid = rustix::thread::gettid();
        let now = rustix::process::getpriority_process(Some(tid)).unwrap_or(0);
        let _ = rustix::process::setpriority_process(Some(tid), now + BACKGROUND_NICE);
    }
}

/// "N s left" after `elapsed` seconds at `progress` in [0, 1] ("" before 2 %).
#[must_use]
pub fn eta_text(elapsed: f32, progress: f32) -> String {
    if !(0.02..1.0).contains(&progress) {
        return String::new();
    }
    let left = elapsed * (1.0 - progress) / progress;
    if left >= 120.0 {
        format!("{:.0} min left", left / 60.0)
    } else {
        format!("{left:.0} s left")
    }
}

impl<T: Send + 'static> Job<T> {
    /// Starts `work` on a named thread.
    pub fn spawn(
        ctx: &egui::Context,
        thread_name: &str,
        label: impl Into<String>,
        generation: u64,
        work: impl FnOnce(&JobHandle<T>) -> Result<T, JobError> + Send + 'static,
    ) -> Self {
        let (tx, rx) = sync_channel(16);
        let cancel = Arc::new(AtomicBool::new(false));
        let handle = JobHandle {
            tx,
            cancel: cancel.clone(),
            ctx: ctx.clone(),
        };
        let spawned = std::thread::Builder::new()
            .name(thread_name.into())
            .spawn(move || {
                // Background work gives way to the UI thread.
                lower_this_threads_priority();
                let event = match work(&handle) {
                    Ok(v) => JobEvent::Done(v),
                    Err(e) => JobEvent::Failed(e),
                };
                handle.finish(event);
            });
        let label = label.into();
        let (tx2, rx2) = sync_channel(1);
        let rx = match spawned {
            Ok(_) => rx,
            Err(e) => {
                let _ = tx2.send(JobEvent::Failed(JobError::Failed(format!(
                    "cannot start a worker thread: {e}"
                ))));
                rx2
            }
        };
        Self {
            label,
            generation,
            progress: 0.0,
            status: String::new(),
            started: std::time::Instant::now(),
            cancel,
            rx,
        }
    }

    /// The time left, extrapolated from the progress so far ("" until there
    /// is enough progress to say).
    #[must_use]
    pub fn eta(&self) -> String {
        eta_text(self.started.elapsed().as_secs_f32(), self.progress)
    }

    /// Asks the worker to stop.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Drains the channel: the final result if it arrived.
    pub fn poll(&mut self) -> Option<Result<T, JobError>> {
        while let Ok(ev) = self.rx.try_recv() {
            match ev {
                JobEvent::Progress(p, s) => {
                    self.progress = p;
                    self.status = s;
                }
                JobEvent::Done(v) => return Some(Ok(v)),
                JobEvent::Failed(e) => return Some(Err(e)),
            }
        }
        None
    }
}

/// What the window's job registry sees of a running job, whatever its
/// result type: the status bar's row, `busy()` and cancellation.
pub trait RunningJob {
    /// What the job does.
    fn label(&self) -> &str;
    /// The latest progress in [0, 1].
    fn fraction(&self) -> f32;
    /// The latest status text.
    fn status_text(&self) -> &str;
    /// The time left ("" until it can be told).
    fn time_left(&self) -> String;
    /// Asks the worker to stop.
    fn stop(&self);
}

impl<T: Send + 'static> RunningJob for Job<T> {
    fn label(&self) -> &str {
        &self.label
    }
    fn fraction(&self) -> f32 {
        self.progress
    }
    fn status_text(&self) -> &str {
        &self.status
    }
    fn time_left(&self) -> String {
        self.eta()
    }
    fn stop(&self) {
        self.cancel();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_os = "linux")]
    #[test]
    fn background_threads_run_below_the_callers_priority() {
        let tid = rustix::thread::gettid();
        let mine = rustix::process::getpriority_process(Some(tid)).unwrap();
        let pool = background_pool("test-bg").unwrap();
        assert_eq!(pool.current_num_threads(), rayon::current_num_threads());
        let theirs = pool.install(|| {
            rustix::process::getpriority_process(Some(rustix::thread::gettid())).unwrap()
        });
        assert_eq!(theirs, (mine + BACKGROUND_NICE).min(19));
    }

    #[test]
    fn eta_extrapolates_the_progress() {
        assert_eq!(eta_text(10.0, 0.25), "30 s left");
        assert_eq!(eta_text(60.0, 0.2), "4 min left");
        assert_eq!(eta_text(1.0, 0.01), "");
        assert_eq!(eta_text(1.0, 1.0), "");
    }
}
