//! The demo set's jobs in the window: creating it on first start (its
//! materials listed as they land) and the reference fits of its materials, one
//! after another, with the demo's hold-out rule.

use super::fit_jobs::prepare_own_fit;
#[allow(clippy::wildcard_imports)]
use super::*;
use crate::model::FitRole;
use crate::ui::jobs::JobError;

/// The built-in demo set: where it is, what it holds, and the jobs that make
/// and list it.
pub(super) struct DemoState {
    /// Where the demo set is (made on first run).
    pub(super) dir: PathBuf,
    /// What it holds.
    pub(super) spec: crate::sim::SetSpec,
    /// Simulating it.
    pub(super) job: Option<Job<PathBuf>>,
    /// Listing the demo materials that landed so far (on a worker: it reads
    /// their folders).
    pub(super) listing: Option<DemoListing>,
    /// The builder's last status (a change may mean a material landed).
    pub(super) status: String,
    /// Reference fits of its materials, one after another, and the job's
    /// last status (a change means a material's fit landed).
    pub(super) fits_job: Option<Job<()>>,
    fits_status: String,
}

impl DemoState {
    /// The demo set at `dir` holding `spec`, with nothing running.
    pub(super) fn new(dir: PathBuf, spec: crate::sim::SetSpec) -> Self {
        Self {
            dir,
            spec,
            job: None,
            listing: None,
            status: String::new(),
            fits_job: None,
            fits_status: String::new(),
        }
    }

    /// Its running jobs, with their status-bar ids (for the app's registry).
    pub(super) fn jobs(
        &self,
    ) -> impl Iterator<Item = (&'static str, &dyn crate::ui::jobs::RunningJob)> {
        use crate::ui::jobs::RunningJob;
        [
            ("demo", self.job.as_ref().map(|j| j as &dyn RunningJob)),
            (
                "demo listing",
                self.listing.as_ref().map(|l| &l.job as &dyn RunningJob),
            ),
            (
                "demo fits",
                self.fits_job.as_ref().map(|j| j as &dyn RunningJob),
            ),
        ]
        .into_iter()
        .filter_map(|(id, j)| Some((id, j?)))
    }
}

/// A listing of the demo materials that landed, on its worker.
pub(super) struct DemoListing {
    pub(super) job: Job<Vec<MaterialEntry>>,
    /// Another listing was asked for meanwhile (more may have landed).
    again: bool,
    /// The demo set is complete: fit the references once it is listed.
    then_fit: bool,
}

impl InspectorApp {
    /// Opens the built-in demo set, creating it in the background on first run.
    pub fn open_demo(&mut self, ctx: &egui::Context) {
        if self.demo.job.is_some() {
            return;
        }
        let dir = self.demo.dir.clone();
        if demo::demo_ready(&dir) {
            self.open(ctx, vec![dir]);
        } else {
            let spec = self.demo.spec.clone();
            self.demo.job = Some(Job::spawn(
                ctx,
                "demo-builder",
                "Creating the demo set (first run)",
                0,
                move |h| {
                    // On its own low-priority pool: rayon's global pool stays
                    // free for the UI thread's work (e.g. stepping images).
                    let pool = crate::ui::jobs::background_pool("demo-builder")?;
                    pool.install(|| {
                        demo::ensure_demo(&dir, &spec, &mut |f, what| h.progress(f, what))
                    })
                    .map_err(|e| JobError::Failed(e.to_string()))
                },
            ));
        }
    }

    /// Lists the demo materials that have landed so far, on a worker (it
    /// reads their folders); [`Self::poll_demo_listing`] takes the result.
    pub(super) fn list_landed_demo_materials(&mut self, ctx: &egui::Context, then_fit: bool) {
        if let Some(l) = &mut self.demo.listing {
            l.again = true;
            l.then_fit |= then_fit;
            return;
        }
        let dir = self.demo.dir.clone();
        let job = Job::spawn(
            ctx,
            "demo-lister",
            "Listing the demo's materials",
            self.generation_of_list,
            move |_| {
                let landed = list_materials(&dir).map_err(|e| e.to_string())?;
                Ok(landed.iter().map(|d| entries::entry(d)).collect())
            },
        );
        self.demo.listing = Some(DemoListing {
            job,
            again: false,
            then_fit,
        });
    }

    /// Takes a finished listing of the landed demo materials: opens the demo
    /// set at the first, appends the next ones to the list as they come (the
    /// shown material stays selected).
    pub(super) fn poll_demo_listing(&mut self, ctx: &egui::Context) {
        let Some(l) = &mut self.demo.listing else {
            return;
        };
        let Some(result) = l.job.poll() else {
            return;
        };
        let Some(DemoListing {
            again, then_fit, ..
        }) = self.demo.listing.take()
        else {
            return;
        };
        let landed = result.unwrap_or_default();
        if !landed.is_empty() {
            let dir = self.demo.dir.clone();
            let showing_demo = self.sources.len() == 1 && self.sources[0] == dir;
            if !showing_demo || self.materials.is_empty() {
                if self.sources.is_empty() || showing_demo {
                    self.open(ctx, vec![dir]);
                }
            } else if landed.len() > self.materials.len() {
                let new: Vec<MaterialEntry> = landed
                    .into_iter()
                    .filter(|e| !self.materials.iter().any(|m| m.dir == e.dir))
                    .collect();
                self.materials.extend(new);
                self.generation_of_list += 1;
            }
        }
        if again {
            self.list_landed_demo_materials(ctx, then_fit);
        } else if then_fit {
            self.start_demo_fits(ctx);
        }
    }

    /// Takes the demo builder's news: a landed material is listed, the end
    /// lists the rest (and fits the references once all are listed).
    pub(super) fn poll_demo_job(&mut self, ctx: &egui::Context) {
        if let Some(j) = &mut self.demo.job {
            let status = j.status.clone();
            match j.poll() {
                Some(Ok(_)) => {
                    self.demo.job = None;
                    // The references are fitted once the whole set is listed.
                    self.list_landed_demo_materials(ctx, true);
                }
                Some(Err(e)) => {
                    self.demo.job = None;
                    self.list_landed_demo_materials(ctx, false);
                    self.list_error = Some(format!("Could not create the demo set: {e}"));
                }
                None if status != self.demo.status => {
                    // A material may have landed: show it while the rest follow.
                    self.demo.status = status;
                    self.list_landed_demo_materials(ctx, false);
                }
                None => {}
            }
        }
        if let Some(j) = &mut self.demo.fits_job {
            let done = j.poll();
            if j.status != self.demo.fits_status || done.is_some() {
                // A material finished (or the job ended): show its new fit.
                self.demo.fits_status = j.status.clone();
                if let Some(Err(JobError::Failed(e))) = &done {
                    self.list_error = Some(format!("Reference fits of the demo set: {e}"));
                }
                if done.is_some() {
                    self.demo.fits_job = None;
                }
                self.refresh_fit_lists();
            }
        }
    }

    /// Fits the reference of every demo material that has none, in the
    /// background on every core at low priority, one material after another, each saved
    /// as `fits/reference` as it finishes (so the next start has them).
    pub(super) fn start_demo_fits(&mut self, ctx: &egui::Context) {
        if self.demo.fits_job.is_some() {
            return;
        }
        let todo: Vec<(String, PathBuf)> = self
            .materials
            .iter()
            .filter(|m| !m.fits.iter().any(|f| f == FitRole::Reference.name()))
            .map(|m| (m.id.clone(), m.dir.clone()))
            .collect();
        if todo.is_empty() {
            return;
        }
        let n = todo.len();
        self.demo.fits_job = Some(Job::spawn(
            ctx,
            "demo-reference-fits",
            format!("Reference fits of the demo set ({n} to do)"),
            0,
            move |h| {
                use crate::fit::observations::ScannerSource;
                use crate::fit::reference::ReferenceSettings;
                let pool = crate::ui::jobs::background_pool("demo-fit")?;
                let settings = ReferenceSettings::default();
                for (k, (id, dir)) in todo.iter().enumerate() {
                    let mut m =
                        Material::load(dir, LoadOptions::default(), &mut |_| !h.cancelled())
                            .map_err(|e| e.to_string())?;
                    // The demo's fits never see the same held-out images.
                    let held = crate::fit::holdout::HeldOut::apply_to_material(
                        &mut m,
                        &crate::demo::demo_hold_out(),
                    )
                    .map_err(|e| e.to_string())?;
                    let src = ScannerSource::new(&m);
                    let out = prepare_own_fit(&m.files.fit_dir(FitRole::Reference.name()))?;
                    pool.install(|| {
                        crate::fit::run::fit_and_write(
                            dir,
                            &src,
                            None,
                            &settings,
                            Some(&held),
                            out,
                            &|p| {
                                h.progress(
                                    (k as f32 + p.done as f32 / p.total.max(1) as f32) / n as f32,
                                    format!("{id} ({} of {n})", k + 1),
                                )
                            },
                            &|_| {},
                        )
                    })
                    .map_err(JobError::from)?;
                }
                Ok(())
            },
        ));
    }
}
