//! The window's fit jobs: the demo set and its fits, the reference and learned
//! fits of the shown material on worker threads, their progress, tiles as they
//! land and results (stale ones dropped).

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::ui::jobs::JobError;

/// The window's fits: the demo set's reference fits, and the shown
/// material's reference and learned fits with their progress and errors.
pub struct FitJobs {
    /// Fits that failed, per material index: (fit name, error).
    pub fit_failures: Vec<(usize, String, String)>,
    /// Reference fits of the demo set's materials, one after another.
    pub(super) demo_fits_job: Option<Job<()>>,
    pub(super) demo_fits_status: String,
    /// The demo builder's last status (a change may mean a material landed).
    pub(super) demo_status: String,
    /// The running reference fit: material index, start time, job.
    pub(super) fit_job: Option<(usize, std::time::Instant, Job<FitVersions>)>,
    /// Tiles of the running fit as they finish, and the partial maps they fill
    /// (pixels not yet fitted are invalid), shown as "REF (fitting)".
    pub(super) fit_tiles: Option<std::sync::mpsc::Receiver<crate::fit::reference::TileResult>>,
    pub(super) partial: Option<(u64, Arc<SvbrdfMaps>)>,
    pub(super) partial_shown: std::time::Instant,
    /// Error of the last fit.
    pub fit_error: Option<String>,
    /// What became of the last reference fit when it did not land: cancelled,
    /// with the earlier fit (if any) back on screen.
    pub fit_notice: Option<String>,
    /// The running learned fit: material index and job.
    pub(super) learned_job: Option<(usize, Job<FitVersions>)>,
    /// Error of the last learned fit.
    pub learned_error: Option<String>,
    /// The last learned fit's cancel notice (as `fit_notice`).
    pub learned_notice: Option<String>,
    /// The running learned fit's network maps with their GPU pack (sent once,
    /// before its refinement), and the maps taken from it with the material
    /// generation they belong to, shown as "OURS (network; refining)" until
    /// the refined fit is read.
    pub(super) learned_network_rx:
        Option<std::sync::mpsc::Receiver<(SvbrdfMaps, crate::gpu::FitPack)>>,
    pub(super) learned_partial: Option<(u64, Arc<SvbrdfMaps>)>,
    /// The watcher of fits other processes write.
    pub(super) watch: Option<super::fit_watch::FitWatch>,
}

/// What a fit job returns: the material's fits as they are once it wrote its
/// own ([`crate::io::fits::fit_versions`], listed on the worker, so the UI
/// thread never lists folders when a fit lands).
pub(super) type FitVersions = Vec<(String, u64)>;

impl Default for FitJobs {
    fn default() -> Self {
        Self {
            fit_failures: Vec::new(),
            demo_fits_job: None,
            demo_fits_status: String::new(),
            demo_status: String::new(),
            fit_job: None,
            fit_tiles: None,
            partial: None,
            partial_shown: std::time::Instant::now(),
            fit_error: None,
            fit_notice: None,
            learned_job: None,
            learned_error: None,
            learned_notice: None,
            learned_network_rx: None,
            learned_partial: None,
            watch: None,
        }
    }
}

impl InspectorApp {
    /// Lists every material's fits again ([`Self::take_fit_versions`]).
    /// (On the watcher's thread: the UI thread lists no folders.)
    pub(super) fn refresh_fit_lists(&mut self) {
        if let Some(w) = &self.fit_jobs.watch {
            w.nudge();
        }
    }

    /// Takes the fits materials have now (index, [`crate::io::fits::fit_versions`]):
    /// where they changed, the list shows them, the set view evaluates that row
    /// again and the shown material reloads its fits.
    pub(super) fn take_fit_versions(
        &mut self,
        ctx: &egui::Context,
        changes: impl IntoIterator<Item = (usize, Vec<(String, u64)>)>,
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

    /// Starts the reference fit of the loaded material on a worker thread; the
    /// result is written to `fits/reference` and the material reloaded.
    pub fn start_reference_fit(&mut self, ctx: &egui::Context) {
        let (Some(index), Some(loaded)) = (self.selected, &self.loaded) else {
            return;
        };
        if self.fit_jobs.fit_job.is_some() {
            return;
        }
        self.fit_jobs.fit_error = None;
        self.fit_jobs.fit_notice = None;
        let material = loaded.material.clone();
        let out = material.files.fit_dir(FitRole::Reference.name());
        let id = self.materials[index].id.clone();
        // One slot per tile: the channel is bounded and a worker never blocks.
        let tiles = material.width.div_ceil(crate::fit::reference::FIT_TILE)
            * material.height.div_ceil(crate::fit::reference::FIT_TILE);
        let (tile_tx, tile_rx) = std::sync::mpsc::sync_channel(tiles.max(1));
        self.fit_jobs.fit_tiles = Some(tile_rx);
        let mut partial = SvbrdfMaps::unfitted(
            material.width,
            material.height,
            material.info.size_mm.0,
            material.info.size_mm.1,
        );
        partial.height_map_mm = material.xyz_mm.iter().map(|p| p.z).collect();
        self.fit_jobs.partial = Some((self.generation, Arc::new(partial)));
        // The renderer takes the partial maps now (not at the first tile), so
        // the panel titled "REF (fitting)" never shows the earlier fit.
        self.fits_version += 1;
        let repaint = ctx.clone();
        let job = Job::spawn(
            ctx,
            "reference-fit",
            format!("Reference fit of {id}"),
            self.generation,
            move |h| {
                use crate::fit::observations::ScannerSource;
                use crate::fit::reference::ReferenceSettings;
                let settings = ReferenceSettings::default();
                // A refit keeps the hold-out of the fit it replaces (on the
                // fit's own copy of the measurements).
                let (material, held) = held_out_like(material, &out)?;
                let source = ScannerSource::new(&material);
                let prepared = prepare_own_fit(&out)?;
                let pool = crate::ui::jobs::background_pool("reference-fit")?;
                pool.install(|| {
                    crate::fit::run::fit_and_write(
                        &material.files.dir,
                        &source,
                        None,
                        &settings,
                        held.as_ref(),
                        prepared,
                        &|p| {
                            h.progress(
                                p.done as f32 / p.total.max(1) as f32,
                                format!("{} / {} pixels", p.done, p.total),
                            )
                        },
                        &|t| {
                            let _ = tile_tx.try_send(t.clone());
                            repaint.request_repaint();
                        },
                    )
                })
                .map_err(JobError::from)?;
                Ok(crate::io::fits::fit_versions(&material.files.dir))
            },
        );
        self.fit_jobs.fit_job = Some((index, std::time::Instant::now(), job));
    }

    /// Starts the learned fit (the shipped patch model) of the loaded material on
    /// a worker thread; the result is written to `fits/learned` (with
    /// `network_only`: the network's own maps, to `fits/learned-network`) and
    /// the material reloaded.
    pub fn start_learned_fit(&mut self, ctx: &egui::Context, network_only: bool) {
        let (Some(index), Some(loaded)) = (self.selected, &self.loaded) else {
            return;
        };
        if self.fit_jobs.learned_job.is_some() {
            return;
        }
        self.fit_jobs.learned_error = None;
        self.fit_jobs.learned_notice = None;
        let material = loaded.material.clone();
        let out = material.files.fit_dir(if network_only {
            crate::learned::NETWORK_FIT
        } else {
            FitRole::Learned.name()
        });
        let id = self.materials[index].id.clone();
        let what = if network_only {
            "Network-only fit"
        } else {
            "Learned fit"
        };
        // One slot: the network's maps are sent once, and a worker never blocks.
        let (network_tx, network_rx) = std::sync::mpsc::sync_channel(1);
        self.fit_jobs.learned_network_rx = Some(network_rx);
        self.fit_jobs.learned_partial = None;
        let repaint = ctx.clone();
        let job = Job::spawn(
            ctx,
            "learned-fit",
            format!("{what} of {id}"),
            self.generation,
            move |h| {
                // Checked and locked first, as every writer of a fit.
                let prepared = prepare_own_fit(&out)?;
                let (material, held) = held_out_like(material, &out)?;
                let mut model =
                    crate::learned::LearnedModel::shipped(crate::learned::Variant::Patch)
                        .map_err(JobError::from)?;
                model.solve_albedos = !network_only;
                let source = crate::learned::tokens::TokenSource::new(&material);
                let pool = crate::ui::jobs::background_pool("learned-fit")?;
                pool.install(|| {
                    crate::learned::run::fit_source_and_write(
                        &material.files.dir,
                        &source,
                        &model,
                        held.as_ref(),
                        prepared,
                        // The work's units mean nothing to a user: the bar
                        // shows the percentage.
                        &mut |d, n| h.progress(d as f32 / n.max(1) as f32, String::new()),
                        &|maps| {
                            // Packed for the GPU here, not on the UI thread.
                            let pack = crate::gpu::FitPack::new(maps);
                            let _ = network_tx.try_send((maps.clone(), pack));
                            repaint.request_repaint();
                        },
                    )
                })
                .map_err(JobError::from)?;
                Ok(crate::io::fits::fit_versions(&material.files.dir))
            },
        );
        self.fit_jobs.learned_job = Some((index, job));
    }

    /// True while a learned fit runs.
    #[must_use]
    pub fn learned_fitting(&self) -> bool {
        self.fit_jobs.learned_job.is_some()
    }

    /// True while a reference fit runs.
    #[must_use]
    pub fn fitting(&self) -> bool {
        self.fit_jobs.fit_job.is_some()
    }

    /// Takes the running learned fit's network maps when they arrive.
    pub(super) fn take_learned_network_maps(&mut self) {
        if let Some((maps, pack)) = self
            .fit_jobs
            .learned_network_rx
            .as_ref()
            .and_then(|rx| rx.try_recv().ok())
        {
            let maps = Arc::new(maps);
            self.pending_packs.push((maps.clone(), pack));
            let generation = self
                .fit_jobs
                .learned_job
                .as_ref()
                .map_or(self.generation, |(_, j)| j.generation);
            self.fit_jobs.learned_partial = Some((generation, maps));
            self.fits_version += 1;
        }
    }

    pub(super) fn drain_tiles(&mut self) {
        let Some(rx) = &self.fit_jobs.fit_tiles else {
            return;
        };
        let Some((_, maps)) = &mut self.fit_jobs.partial else {
            return;
        };
        let maps = Arc::make_mut(maps);
        let mut any = false;
        while let Ok(t) = rx.try_recv() {
            any = true;
            t.apply_to(maps);
        }
        // Re-render the partial fit at most twice a second.
        if any && self.fit_jobs.partial_shown.elapsed().as_secs_f32() > 0.5 {
            self.fits_version += 1;
            self.fit_jobs.partial_shown = std::time::Instant::now();
        }
    }

    pub(super) fn note_failure(&mut self, index: usize, fit: &str, error: Option<String>) {
        self.fit_jobs
            .fit_failures
            .retain(|(k, f, _)| !(*k == index && f == fit));
        if let Some(e) = error {
            self.fit_jobs.fit_failures.push((index, fit.to_string(), e));
        }
    }

    /// A fit job of material `index` ended: on success its fits are listed
    /// again and the material reloaded if shown. Returns the error to show
    /// (none for success or cancel).
    pub(super) fn fit_finished(
        &mut self,
        ctx: &egui::Context,
        index: usize,
        result: Result<FitVersions, JobError>,
    ) -> Option<String> {
        match result {
            Ok(versions) => {
                self.materials[index].fits = versions.iter().map(|(n, _)| n.clone()).collect();
                self.materials[index].fit_versions = versions;
                if self.selected == Some(index) {
                    self.reload(ctx, index);
                }
                None
            }
            // A cancelled fit is no error.
            Err(JobError::Cancelled) => None,
            Err(JobError::Failed(e)) => Some(e),
        }
    }

    /// The notice of a cancelled fit of material `index`: whether the earlier
    /// `fit` (the one on disk, untouched) is back on screen or there is none.
    fn cancel_notice(
        &self,
        index: usize,
        result: &Result<FitVersions, JobError>,
        fit: &str,
        what: &str,
    ) -> Option<String> {
        if !matches!(result, Err(JobError::Cancelled)) {
            return None;
        }
        let had = self
            .materials
            .get(index)
            .is_some_and(|m| m.fits.iter().any(|f| f == fit));
        Some(if had {
            format!("{what} cancelled; earlier fit kept")
        } else {
            format!("{what} cancelled; nothing was written")
        })
    }

    pub(super) fn poll_jobs(&mut self, ctx: &egui::Context) {
        self.poll_listing(ctx);
        self.poll_demo_listing(ctx);
        self.drain_tiles();
        self.take_learned_network_maps();
        self.poll_fit_watch(ctx);
        self.view.renderer_export.poll();
        if let Some(j) = &mut self.fit_jobs.demo_fits_job {
            let done = j.poll();
            if j.status != self.fit_jobs.demo_fits_status || done.is_some() {
                // A material finished (or the job ended): show its new fit.
                self.fit_jobs.demo_fits_status = j.status.clone();
                if let Some(Err(JobError::Failed(e))) = &done {
                    self.list_error = Some(format!("Reference fits of the demo set: {e}"));
                }
                if done.is_some() {
                    self.fit_jobs.demo_fits_job = None;
                }
                self.refresh_fit_lists();
            }
        }
        if let Some((index, j)) = &mut self.fit_jobs.learned_job
            && let Some(r) = j.poll()
        {
            let index = *index;
            self.fit_jobs.learned_job = None;
            self.fit_jobs.learned_network_rx = None;
            // On success the network's maps stay until the refined fit is
            // read (the reload below), so OURS does not blink out meanwhile.
            if r.is_err() && self.fit_jobs.learned_partial.take().is_some() {
                self.fits_version += 1;
            }
            self.fit_jobs.learned_notice =
                self.cancel_notice(index, &r, FitRole::Learned.name(), "Learned fit");
            self.fit_jobs.learned_error = self.fit_finished(ctx, index, r);
            self.note_failure(
                index,
                FitRole::Learned.name(),
                self.fit_jobs.learned_error.clone(),
            );
        }
        if let Some((index, _, j)) = &mut self.fit_jobs.fit_job
            && let Some(r) = j.poll()
        {
            let index = *index;
            self.fit_jobs.fit_job = None;
            self.fit_jobs.fit_tiles = None;
            // The partial maps leave the REF slot: the renderer, the errors
            // and the maps take the fit list again (the earlier fit, or none),
            // so a half fit never stays on screen under the plain title.
            if self.fit_jobs.partial.take().is_some() {
                self.fits_version += 1;
            }
            self.fit_jobs.fit_notice =
                self.cancel_notice(index, &r, FitRole::Reference.name(), "Reference fit");
            self.fit_jobs.fit_error = self.fit_finished(ctx, index, r);
            self.note_failure(
                index,
                FitRole::Reference.name(),
                self.fit_jobs.fit_error.clone(),
            );
        }
        self.poll_demo_job(ctx);
        if let Some(j) = &mut self.load_job
            && let Some(r) = j.poll()
        {
            let current = j.generation == self.generation;
            self.load_job = None;
            if current {
                match r {
                    Ok(mut l) => {
                        self.view.observation = self.view.observation.min(
                            (l.material.pan.images() + l.material.poly.images()).saturating_sub(1),
                        );
                        // New fits (a full load or the fits alone): the
                        // renderer and the maps tab take them.
                        self.fits_version += 1;
                        self.pending_packs = std::mem::take(&mut l.packs);
                        if self.fit_jobs.learned_job.is_none() {
                            self.fit_jobs.learned_partial = None;
                        }
                        let dir = l.material.files.dir.clone();
                        let new_material = self
                            .loaded
                            .as_ref()
                            .is_none_or(|old| old.material.files.dir != dir);
                        self.loaded = Some(l);
                        // Each material opens as it was left, a new one
                        // auto-exposed (brushed metal no longer opens white).
                        if new_material {
                            match self.view.exposures.get(&dir) {
                                Some(&e) => self.view.exposure = e,
                                None => self.auto_expose(),
                            }
                        }
                    }
                    Err(JobError::Cancelled) => {}
                    Err(JobError::Failed(e)) => self.load_error = Some(e),
                }
            }
        }
        self.numbers.poll(self.generation);
        if let Some(j) = &mut self.maps.job
            && let Some(r) = j.poll()
        {
            let current = j.generation == self.fits_version;
            self.maps.job = None;
            if current && let Ok(images) = r {
                let tex = |name: String, img: egui::ColorImage| {
                    ctx.load_texture(name, img, egui::TextureOptions::NEAREST)
                };
                self.maps.textures = images
                    .into_iter()
                    .map(|(kind, per_fit, diff)| {
                        let per_fit = per_fit
                            .into_iter()
                            .enumerate()
                            .map(|(k, img)| tex(format!("map-{kind:?}-{k}"), img))
                            .collect();
                        let diff =
                            diff.map(|(img, mean)| (tex(format!("map-{kind:?}-diff"), img), mean));
                        (kind, per_fit, diff)
                    })
                    .collect();
            }
        }
    }
}

/// The material a refit of `out` sees: the hold-out rule recorded by the fit
/// it replaces applied to a copy of the measurements (which costs a copy of
/// them for as long as the fit runs), or the shared material as it is.
fn held_out_like(
    material: Arc<Material>,
    out: &Path,
) -> Result<(Arc<Material>, Option<crate::fit::holdout::HeldOut>), String> {
    let Some(rule) = crate::fit::holdout::recorded(out)
        .and_then(|h| h.rule.parse::<crate::fit::holdout::HoldOutRule>().ok())
    else {
        return Ok((material, None));
    };
    let mut own = Arc::unwrap_or_clone(material);
    let held = crate::fit::holdout::HeldOut::apply_to_material(&mut own, &rule)
        .map_err(|e| e.to_string())?;
    Ok((Arc::new(own), Some(held)))
}

/// Checks and locks a fit folder the window writes (ours may be replaced).
pub(super) fn prepare_own_fit(out: &Path) -> Result<crate::io::output::Prepared, String> {
    crate::io::output::prepare(
        out,
        crate::io::output::OutputKind::MapsFolder,
        &crate::io::output::OutputOptions::replace_own(),
    )
    .map_err(|e| e.to_string())
}
