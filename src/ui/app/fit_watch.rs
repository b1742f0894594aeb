//! Fits that other processes write (a batch job, a second window, the CLI):
//! a named thread looks at every listed material's fits every
//! [`FitWatch::INTERVAL`] and sends those whose names or `fit.json` times
//! changed; the window lists them and reloads the shown material. Nothing on
//! the UI thread touches the disk for it, and nothing repaints unless a fit
//! changed.

#[allow(clippy::wildcard_imports)]
use super::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};

/// A material's fits as the watcher last saw them: (index, versions).
type Change = (usize, Vec<(String, u64)>);

/// The watcher of one list of materials; stops when dropped.
pub struct FitWatch {
    /// The list (generation of the open) it watches.
    pub(super) list: u64,
    rx: Receiver<Change>,
    stop: Arc<AtomicBool>,
    /// Set to look again now rather than at the next interval.
    nudge: Arc<AtomicBool>,
}

impl FitWatch {
    /// How often the fits are looked at.
    pub const INTERVAL: std::time::Duration = std::time::Duration::from_secs(2);

    /// Starts watching `materials` (as listed: their current versions).
    pub(super) fn start(ctx: &egui::Context, list: u64, materials: &[MaterialEntry]) -> Self {
        let dirs: Vec<(PathBuf, Vec<(String, u64)>)> = materials
            .iter()
            .map(|m| (m.dir.clone(), m.fit_versions.clone()))
            .collect();
        // One slot per material: a change waits until the UI takes it.
        let (tx, rx) = std::sync::mpsc::sync_channel(dirs.len().max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let nudge = Arc::new(AtomicBool::new(false));
        let (ctx, stop_w, nudge_w) = (ctx.clone(), stop.clone(), nudge.clone());
        let spawned = std::thread::Builder::new()
            .name("fit-watcher".into())
            .spawn(move || watch(&ctx, dirs, &tx, &stop_w, &nudge_w));
        if let Err(e) = spawned {
            eprintln!("note: fits written by other processes will not show until reopened: {e}");
        }
        Self {
            list,
            rx,
            stop,
            nudge,
        }
    }

    /// Looks at the fits again now (a job of ours just wrote one).
    pub(super) fn nudge(&self) {
        self.nudge.store(true, Ordering::Relaxed);
    }

    /// The changes seen since the last call.
    pub(super) fn changes(&self) -> Vec<Change> {
        self.rx.try_iter().collect()
    }
}

impl Drop for FitWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn watch(
    ctx: &egui::Context,
    mut dirs: Vec<(PathBuf, Vec<(String, u64)>)>,
    tx: &SyncSender<Change>,
    stop: &AtomicBool,
    nudge: &AtomicBool,
) {
    let step = std::time::Duration::from_millis(100);
    loop {
        let mut waited = std::time::Duration::ZERO;
        while waited < FitWatch::INTERVAL && !nudge.swap(false, Ordering::Relaxed) {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            std::thread::sleep(step);
            waited += step;
        }
        let mut changed = false;
        for (k, (dir, seen)) in dirs.iter_mut().enumerate() {
            let now = crate::io::fits::fit_versions(dir);
            if now != *seen {
                match tx.try_send((k, now.clone())) {
                    Ok(()) => {
                        *seen = now;
                        changed = true;
                    }
                    // The UI has not taken the last change yet: look again later.
                    Err(TrySendError::Full(_)) => {}
                    Err(TrySendError::Disconnected(_)) => return,
                }
            }
        }
        if changed {
            ctx.request_repaint();
        }
    }
}
