//! Once a frame, every background job of the window is asked what it did:
//! each component polls its own jobs, and the app applies what they report.
//! (What runs is listed in one registry, [`InspectorApp::running_jobs`].)

use super::{InspectorApp, Loaded};
use crate::ui::jobs::JobError;

impl InspectorApp {
    pub(super) fn poll_jobs(&mut self, ctx: &egui::Context) {
        self.poll_listing(ctx);
        self.poll_demo_listing(ctx);
        self.poll_fit_jobs(ctx);
        self.view.renderer_export.poll();
        self.poll_demo_job(ctx);
        self.poll_load();
        self.view.numbers.poll(self.generation);
        self.view.maps.poll(ctx, self.fits_version);
    }

    /// Takes the loaded material (or its fits, read again) when the loader
    /// ends, unless another material was asked for meanwhile.
    fn poll_load(&mut self) {
        let Some(j) = &mut self.load_job else {
            return;
        };
        let Some(r) = j.poll() else {
            return;
        };
        let current = j.generation == self.generation;
        self.load_job = None;
        if !current {
            return;
        }
        match r {
            Ok(l) => self.take_loaded(l),
            Err(JobError::Cancelled) => {}
            Err(JobError::Failed(e)) => self.load_error = Some(e),
        }
    }

    fn take_loaded(&mut self, mut l: Loaded) {
        self.view.observation = self
            .view
            .observation
            .min((l.material.pan.images() + l.material.poly.images()).saturating_sub(1));
        // New fits (a full load or the fits alone): the renderer and the
        // maps tab take them.
        self.fits_version += 1;
        self.view.pending_packs = std::mem::take(&mut l.packs);
        self.fit_jobs.fits_reloaded();
        let dir = l.material.files.dir.clone();
        let new_material = self
            .loaded
            .as_ref()
            .is_none_or(|old| old.material.files.dir != dir);
        self.loaded = Some(l);
        // Each material opens as it was left, a new one auto-exposed (brushed
        // metal no longer opens white).
        if new_material {
            match self.view.exposures.get(&dir) {
                Some(&e) => self.view.exposure = e,
                None => {
                    if let Some((view, cx)) = self.material_view() {
                        view.auto_expose(&cx);
                    }
                }
            }
        }
    }
}
