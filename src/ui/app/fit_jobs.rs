//! The window's fit jobs as one component: the shown material's reference and
//! learned fits on worker threads, their progress, the tiles and network maps
//! they show as they come, their outcomes (a cancel keeps the earlier fit and
//! says so) and the watcher of fits other processes write. It owns its state;
//! the app hands it a [`FitTarget`] to start a fit on and applies the
//! [`FitEvent`]s its [`FitJobs::poll`] returns. The workers it starts are in
//! `start`.

mod start;

pub(super) use start::prepare_own_fit;

use super::fit_watch::FitWatch;
use super::{InspectorApp, MaterialEntry};
use crate::io::ubofab::Material;
use crate::model::{FitRole, SvbrdfMaps};
use crate::ui::jobs::{Job, JobError, RunningJob};
use std::sync::Arc;
use std::sync::mpsc::Receiver;

/// What a fit job returns: the material's fits as they are once it wrote its
/// own ([`crate::io::fits::fit_versions`], listed on the worker, so the UI
/// thread never lists folders when a fit lands).
pub(super) type FitVersions = Vec<(String, u64)>;

/// The material a fit is started on.
pub(super) struct FitTarget {
    /// Its index in the list.
    pub(super) index: usize,
    /// Its id, for the status bar.
    pub(super) id: String,
    /// Its measurements, as loaded.
    pub(super) material: Arc<Material>,
    /// The material generation the fit's live maps belong to.
    pub(super) generation: u64,
}

/// What the app does after a [`FitJobs::poll`].
pub(super) enum FitEvent {
    /// The fits on screen changed (live maps came, grew or went): the
    /// renderer, the errors and the maps take the fit slots again.
    ShownChanged,
    /// Maps a worker packed for the GPU, for the renderer's next sync.
    Pack(Arc<SvbrdfMaps>, crate::gpu::FitPack),
    /// A fit of material `index` was written; the material's fits now.
    Landed { index: usize, versions: FitVersions },
}

/// The last outcome of one kind of fit that did not land: its error, or the
/// notice of a cancel.
#[derive(Default)]
struct Outcome {
    error: Option<String>,
    notice: Option<String>,
}

/// A running fit: the material's index and the job.
struct Running {
    index: usize,
    job: Job<FitVersions>,
}

/// The window's fits of the shown material and the watcher of everyone's.
pub struct FitJobs {
    /// Fits that failed, per material index: (fit name, error).
    failures: Vec<(usize, String, String)>,
    /// The running reference fit.
    reference: Option<Running>,
    /// Tiles of the running reference fit as they finish, and the partial
    /// maps they fill (pixels not yet fitted are invalid) with the material
    /// generation they belong to, shown as "REF (fitting)".
    tiles: Option<Receiver<crate::fit::reference::TileResult>>,
    partial: Option<(u64, Arc<SvbrdfMaps>)>,
    partial_shown: std::time::Instant,
    reference_outcome: Outcome,
    /// The running learned fit.
    learned: Option<Running>,
    learned_outcome: Outcome,
    /// The running learned fit's network maps with their GPU pack (sent once,
    /// before its refinement), and the maps taken from it, shown as
    /// "OURS (network; refining)" until the refined fit is read.
    network_rx: Option<Receiver<(SvbrdfMaps, crate::gpu::FitPack)>>,
    learned_partial: Option<(u64, Arc<SvbrdfMaps>)>,
    /// The watcher of fits other processes write.
    watch: Option<FitWatch>,
}

impl Default for FitJobs {
    fn default() -> Self {
        Self {
            failures: Vec::new(),
            reference: None,
            tiles: None,
            partial: None,
            partial_shown: std::time::Instant::now(),
            reference_outcome: Outcome::default(),
            learned: None,
            learned_outcome: Outcome::default(),
            network_rx: None,
            learned_partial: None,
            watch: None,
        }
    }
}

/// Which fit the controls asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum FitRequest {
    Reference,
    Learned { network_only: bool },
}

impl FitJobs {
    /// Why the last reference fit failed, if it did.
    #[must_use]
    pub fn reference_error(&self) -> Option<&str> {
        self.reference_outcome.error.as_deref()
    }

    /// What became of the last reference fit when it was cancelled: with the
    /// earlier fit (if any) back on screen.
    #[must_use]
    pub fn reference_notice(&self) -> Option<&str> {
        self.reference_outcome.notice.as_deref()
    }

    /// Why the last learned fit failed, if it did.
    #[must_use]
    pub fn learned_error(&self) -> Option<&str> {
        self.learned_outcome.error.as_deref()
    }

    /// The last learned fit's cancel notice (as [`Self::reference_notice`]).
    #[must_use]
    pub fn learned_notice(&self) -> Option<&str> {
        self.learned_outcome.notice.as_deref()
    }

    /// True while a reference fit runs.
    #[must_use]
    pub fn reference_running(&self) -> bool {
        self.reference.is_some()
    }

    /// True while a learned fit runs.
    #[must_use]
    pub fn learned_running(&self) -> bool {
        self.learned.is_some()
    }

    /// Whether one of these jobs is writing a fit of material `k` (the watcher
    /// leaves it to the job).
    pub(super) fn writing(&self, k: usize) -> bool {
        [&self.reference, &self.learned]
            .into_iter()
            .flatten()
            .any(|r| r.index == k)
    }

    /// The running jobs, with their status-bar ids (for the app's registry).
    pub(super) fn jobs(&self) -> impl Iterator<Item = (&'static str, &dyn RunningJob)> {
        [("fit", &self.reference), ("learned", &self.learned)]
            .into_iter()
            .filter_map(|(id, r)| Some((id, &r.as_ref()?.job as &dyn RunningJob)))
    }

    /// The fits running on material `k`: (what, progress in [0, 1]).
    pub(super) fn progress_of(&self, k: usize) -> Vec<(&'static str, f32)> {
        [
            ("reference fitting", &self.reference),
            ("learned fitting", &self.learned),
        ]
        .into_iter()
        .filter_map(|(what, r)| {
            r.as_ref()
                .filter(|r| r.index == k)
                .map(|r| (what, r.job.progress))
        })
        .collect()
    }

    /// The fits of material `k` that failed: (fit name, error).
    pub(super) fn failures_of(&self, k: usize) -> impl Iterator<Item = (&str, &str)> {
        self.failures
            .iter()
            .filter(move |(i, _, _)| *i == k)
            .map(|(_, f, e)| (f.as_str(), e.as_str()))
    }

    /// Forgets the failures (another list was opened).
    pub(super) fn clear_failures(&mut self) {
        self.failures.clear();
    }

    /// The running fits' live maps for material generation `generation`:
    /// (the role whose slot they take, the slot's name, the maps).
    pub(super) fn live_maps(
        &self,
        generation: u64,
    ) -> impl Iterator<Item = (FitRole, &'static str, &Arc<SvbrdfMaps>)> {
        [
            (
                FitRole::Reference,
                super::view::REFERENCE_FITTING,
                &self.partial,
            ),
            (
                FitRole::Learned,
                super::view::LEARNED_REFINING,
                &self.learned_partial,
            ),
        ]
        .into_iter()
        .filter_map(move |(role, slot, p)| {
            p.as_ref()
                .filter(|(g, _)| *g == generation)
                .map(|(_, m)| (role, slot, m))
        })
    }

    /// The shown material's fits were read again: the network's maps of a
    /// learned fit that has landed leave the OURS slot.
    pub(super) fn fits_reloaded(&mut self) {
        if self.learned.is_none() {
            self.learned_partial = None;
        }
    }

    /// Asks the watcher to list every material's fits now (a job of ours just
    /// wrote one), on its thread: the UI thread lists no folders.
    pub(super) fn nudge_watch(&self) {
        if let Some(w) = &self.watch {
            w.nudge();
        }
    }

    /// The fits other processes changed: (material index, its fits now). The
    /// watcher starts afresh for each newly opened list (`list`); a material
    /// one of these jobs is writing, or every material while `demo_fitting`,
    /// is left to its job.
    pub(super) fn watched_changes(
        &mut self,
        ctx: &egui::Context,
        list: u64,
        materials: &[MaterialEntry],
        demo_fitting: bool,
    ) -> Vec<(usize, FitVersions)> {
        if self.watch.as_ref().is_none_or(|w| w.list != list) {
            self.watch = (!materials.is_empty()).then(|| FitWatch::start(ctx, list, materials));
        }
        let Some(w) = &self.watch else {
            return Vec::new();
        };
        w.changes()
            .into_iter()
            .filter(|(k, _)| !demo_fitting && !self.writing(*k))
            .collect()
    }

    /// The fit buttons of the loaded material and the last outcomes beside
    /// them; returns the fit the user asked for.
    pub(super) fn controls_ui(
        &self,
        ui: &mut egui::Ui,
        loaded: &super::Loaded,
    ) -> Option<FitRequest> {
        let mut asked = None;
        let has_reference = loaded.has(FitRole::Reference.name());
        ui.horizontal(|ui| {
            let label = if has_reference { "Refit reference" } else { "Fit reference" };
            if ui
                .add_enabled(self.reference.is_none(), egui::Button::new(label))
                .on_hover_text("Run the classical per-pixel optimiser in the background and save it as fits/reference")
                .clicked()
            {
                asked = Some(FitRequest::Reference);
            }
            outcome_ui(ui, &self.reference_outcome, "Reference fit failed");
        });
        let has_learned = loaded.has(FitRole::Learned.name());
        let has_network = loaded.has(FitRole::LearnedNetwork.name());
        ui.horizontal(|ui| {
            let label = if has_learned { "Refit learned" } else { "Fit learned" };
            if ui
                .add_enabled(self.learned.is_none(), egui::Button::new(label))
                .on_hover_text("Run the shipped patch network in the background, refine its prediction for the measurements (lobe search, a few LM iterations, albedo solve; seconds) and save it as fits/learned (OURS)")
                .clicked()
            {
                asked = Some(FitRequest::Learned { network_only: false });
            }
            let label = if has_network { "Refit network only" } else { "Fit network only" };
            if ui
                .add_enabled(self.learned.is_none(), egui::Button::new(label))
                .on_hover_text("The shipped patch network's own maps, without the refinement, saved as fits/learned-network and shown as OURS (network): where the network alone fails")
                .clicked()
            {
                asked = Some(FitRequest::Learned { network_only: true });
            }
            outcome_ui(ui, &self.learned_outcome, "Learned fit failed");
        });
        asked
    }

    /// Takes what the workers sent (tiles, the network's maps) and the
    /// results of the fits that ended, and says what the app must do.
    /// `had_fit(index, name)`: whether material `index` lists the fit `name`
    /// (a cancel then says the earlier fit is kept, or that none was written).
    pub(super) fn poll(&mut self, had_fit: impl Fn(usize, &str) -> bool) -> Vec<FitEvent> {
        let mut events = Vec::new();
        if let (Some(rx), Some((_, maps))) = (&self.tiles, &mut self.partial) {
            let maps = Arc::make_mut(maps);
            let mut any = false;
            while let Ok(t) = rx.try_recv() {
                any = true;
                t.apply_to(maps);
            }
            // Re-render the partial fit at most twice a second.
            if any && self.partial_shown.elapsed().as_secs_f32() > 0.5 {
                events.push(FitEvent::ShownChanged);
                self.partial_shown = std::time::Instant::now();
            }
        }
        if let Some((maps, pack)) = self.network_rx.as_ref().and_then(|rx| rx.try_recv().ok())
            && let Some(r) = &self.learned
        {
            let maps = Arc::new(maps);
            events.push(FitEvent::Pack(maps.clone(), pack));
            self.learned_partial = Some((r.job.generation, maps));
            events.push(FitEvent::ShownChanged);
        }
        if let Some(r) = &mut self.learned
            && let Some(result) = r.job.poll()
        {
            let index = r.index;
            self.learned = None;
            self.network_rx = None;
            // On success the network's maps stay until the refined fit is
            // read ([`Self::fits_reloaded`]), so OURS does not blink out.
            if result.is_err() && self.learned_partial.take().is_some() {
                events.push(FitEvent::ShownChanged);
            }
            self.learned_outcome = self.ended(
                index,
                FitRole::Learned,
                "Learned fit",
                result,
                &had_fit,
                &mut events,
            );
        }
        if let Some(r) = &mut self.reference
            && let Some(result) = r.job.poll()
        {
            let index = r.index;
            self.reference = None;
            self.tiles = None;
            // The partial maps leave the REF slot: the renderer, the errors
            // and the maps take the fit list again (the earlier fit, or none),
            // so a half fit never stays on screen under the plain title.
            if self.partial.take().is_some() {
                events.push(FitEvent::ShownChanged);
            }
            self.reference_outcome = self.ended(
                index,
                FitRole::Reference,
                "Reference fit",
                result,
                &had_fit,
                &mut events,
            );
        }
        events
    }

    /// A fit of material `index` ended: its outcome (a cancel's notice, or
    /// the error, also kept among the material's failures), and on success
    /// the event that lists its fits again.
    fn ended(
        &mut self,
        index: usize,
        role: FitRole,
        what: &str,
        result: Result<FitVersions, JobError>,
        had_fit: &impl Fn(usize, &str) -> bool,
        events: &mut Vec<FitEvent>,
    ) -> Outcome {
        let fit = role.name();
        self.failures.retain(|(k, f, _)| !(*k == index && f == fit));
        match result {
            Ok(versions) => {
                events.push(FitEvent::Landed { index, versions });
                Outcome::default()
            }
            Err(JobError::Cancelled) => Outcome {
                error: None,
                notice: Some(if had_fit(index, fit) {
                    format!("{what} cancelled; earlier fit kept")
                } else {
                    format!("{what} cancelled; nothing was written")
                }),
            },
            Err(JobError::Failed(e)) => {
                self.failures.push((index, fit.to_string(), e.clone()));
                Outcome {
                    error: Some(e),
                    notice: None,
                }
            }
        }
    }
}

/// An outcome beside its fit's button: the error, else the cancel's notice.
fn outcome_ui(ui: &mut egui::Ui, o: &Outcome, failed: &str) {
    if let Some(e) = &o.error {
        ui.colored_label(ui.visuals().error_fg_color, format!("{failed}: {e}"));
    } else if let Some(n) = &o.notice {
        ui.colored_label(ui.visuals().warn_fg_color, n);
    }
}

impl InspectorApp {
    /// The loaded material as the target of a fit.
    fn fit_target(&self) -> Option<FitTarget> {
        let (Some(index), Some(loaded)) = (self.selected, &self.loaded) else {
            return None;
        };
        Some(FitTarget {
            index,
            id: self.materials.get(index)?.id.clone(),
            material: loaded.material.clone(),
            generation: self.generation,
        })
    }

    /// Starts the reference fit of the loaded material on a worker thread; the
    /// result is written to `fits/reference` and the material reloaded.
    pub fn start_reference_fit(&mut self, ctx: &egui::Context) {
        if let Some(t) = self.fit_target()
            && self.fit_jobs.start_reference(ctx, t)
        {
            self.fits_version += 1;
        }
    }

    /// Starts the learned fit of the loaded material on a worker thread
    /// ([`FitJobs::start_learned`]); the material is reloaded when it lands.
    pub fn start_learned_fit(&mut self, ctx: &egui::Context, network_only: bool) {
        if let Some(t) = self.fit_target() {
            self.fit_jobs.start_learned(ctx, t, network_only);
        }
    }

    /// True while a learned fit runs.
    #[must_use]
    pub fn learned_fitting(&self) -> bool {
        self.fit_jobs.learned_running()
    }

    /// True while a reference fit runs.
    #[must_use]
    pub fn fitting(&self) -> bool {
        self.fit_jobs.reference_running()
    }

    /// The fit jobs: their outcomes and whether they run.
    #[must_use]
    pub fn fit_jobs(&self) -> &FitJobs {
        &self.fit_jobs
    }

    /// Lists every material's fits again ([`Self::take_fit_versions`]).
    /// (On the watcher's thread: the UI thread lists no folders.)
    pub(super) fn refresh_fit_lists(&self) {
        self.fit_jobs.nudge_watch();
    }

    /// Applies what the fit jobs did since the last frame.
    pub(super) fn poll_fit_jobs(&mut self, ctx: &egui::Context) {
        let materials = &self.materials;
        let events = self.fit_jobs.poll(|k, fit| {
            materials
                .get(k)
                .is_some_and(|m| m.fits.iter().any(|f| f == fit))
        });
        for e in events {
            match e {
                FitEvent::ShownChanged => self.fits_version += 1,
                FitEvent::Pack(maps, pack) => self.view.pending_packs.push((maps, pack)),
                FitEvent::Landed { index, versions } => {
                    self.take_fit_versions(ctx, [(index, versions)]);
                }
            }
        }
        let changes = self.fit_jobs.watched_changes(
            ctx,
            self.generation_of_list,
            &self.materials,
            self.demo.fits_job.is_some(),
        );
        self.take_fit_versions(ctx, changes);
    }

    /// Takes the fits materials have now (index, [`crate::io::fits::fit_versions`]):
    /// where they changed, the list shows them, the set view evaluates that row
    /// again and the shown material reloads its fits.
    pub(super) fn take_fit_versions(
        &mut self,
        ctx: &egui::Context,
        changes: impl IntoIterator<Item = (usize, FitVersions)>,
    ) {
        let mut reload = None;
        for (k, versions) in changes {
            let Some(m) = self.materials.get_mut(k) else {
                continue;
            };
            if m.fit_versions == versions {
                continue;
            }
            m.fits = versions.iter().map(|(n, _)| n.clone()).collect();
            m.fit_versions = versions;
            if let Some(r) = self.set.results.get_mut(k) {
                *r = None;
            }
            if self.selected == Some(k) {
                reload = Some(k);
            }
        }
        if let Some(k) = reload {
            self.reload(ctx, k);
        }
    }
}
