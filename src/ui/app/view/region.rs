//! Regions on the panels (docs/metrics.md#regions): Shift + drag on any panel
//! draws a rectangle that every panel outlines; the region panel, docked
//! below, shows each source's statistics under the current observation and
//! their histograms overlaid, the pairs there and over every observation
//! (each computed on a worker, dropped and restarted when the region, the
//! observation or the fits change), and saves the region by name with the set.

use super::region_tables::{AllObservations, MARK_COLOURS, overlay_image, region_numbers_ui};
#[allow(clippy::wildcard_imports)]
use super::*;
use crate::metrics::region::Rect;
use crate::metrics::region_sources::{
    RegionObservation, region_all_observations, region_observation,
};
use crate::metrics::regions_file::{Regions, SavedRegion};
use crate::ui::app::Loaded;

/// What a region's numbers were computed for: the material folder, the
/// rectangle, the observation (for the one-observation numbers) and the fits.
/// (The exposure's bits too: the region's FLIP is of the images as shown.)
type RegionKey = (std::path::PathBuf, Rect, usize, u64, u32);

/// The region drawn on the panels and its numbers.
#[derive(Default)]
pub(in crate::ui::app) struct RegionView {
    /// The region, in image pixels.
    pub(in crate::ui::app) rect: Option<Rect>,
    /// Where a Shift-drag started (image pixel).
    drag_from: Option<(usize, usize)>,
    /// The name it is saved under.
    name: String,
    /// Histogram counts on a log scale.
    log_counts: bool,
    /// Under the current observation.
    numbers: Option<(RegionKey, RegionObservation)>,
    job: Option<(RegionKey, Job<RegionObservation>)>,
    /// Over every observation.
    all: Option<(RegionKey, AllObservations)>,
    all_job: Option<(RegionKey, Job<AllObservations>)>,
    /// Saving it (on a worker: the UI thread never touches the disk).
    save_job: Option<Job<String>>,
    /// The last save's or load's outcome.
    message: Option<(bool, String)>,
    /// Overlays on every panel: clipped, masked, specular-peak pixels.
    marks: [bool; 3],
    /// Regions saved so far this session (the saved list reloads on each).
    pub(in crate::ui::app) saves: u64,
    /// The panels (by index in the layout) the marks are switched off on.
    unmarked: std::collections::BTreeSet<usize>,
    /// The overlay drawn for (the numbers' key, `marks`).
    overlay: Option<(RegionKey, [bool; 3], egui::TextureHandle)>,
}

impl RegionView {
    /// The region's jobs, for the window's job registry.
    pub(in crate::ui::app) fn jobs(&self) -> [Option<&dyn crate::ui::jobs::RunningJob>; 3] {
        [
            self.save_job
                .as_ref()
                .map(|j| j as &dyn crate::ui::jobs::RunningJob),
            self.job
                .as_ref()
                .map(|(_, j)| j as &dyn crate::ui::jobs::RunningJob),
            self.all_job
                .as_ref()
                .map(|(_, j)| j as &dyn crate::ui::jobs::RunningJob),
        ]
    }

    /// Shows `rect` as the region, named `name` (the ranking's worst region
    /// opens so).
    pub(in crate::ui::app) fn open(&mut self, rect: Rect, name: &str) {
        self.clear();
        self.rect = Some(rect);
        self.name = name.into();
    }

    /// Says why a region could not be drawn (shown in the status bar's place
    /// for messages: the view's controls).
    pub(in crate::ui::app) fn open_refused(&mut self, why: String) {
        self.message = Some((false, why));
    }

    /// The message to show where no region is drawn (a refused one).
    pub(in crate::ui::app) fn refusal(&self) -> Option<&str> {
        match (&self.rect, &self.message) {
            (None, Some((false, m))) => Some(m),
            _ => None,
        }
    }

    /// Forgets the region and cancels its jobs.
    pub(in crate::ui::app) fn clear(&mut self) {
        if let Some((_, j)) = self.job.take() {
            j.cancel();
        }
        if let Some((_, j)) = self.all_job.take() {
            j.cancel();
        }
        *self = Self {
            log_counts: self.log_counts,
            marks: self.marks,
            saves: self.saves,
            unmarked: std::mem::take(&mut self.unmarked),
            ..Self::default()
        };
    }
}

/// What the region reads of the shown material.
pub(in crate::ui::app) struct Shown<'a> {
    /// The material and its fits.
    pub(in crate::ui::app) loaded: &'a Loaded,
    /// The fits the panels show (`InspectorApp::fit_slots`).
    pub(in crate::ui::app) slots: &'a [(String, Arc<SvbrdfMaps>)],
    /// The observation, exposure and fits version shown, and the material's
    /// generation.
    pub(in crate::ui::app) observation: usize,
    pub(in crate::ui::app) exposure: f32,
    pub(in crate::ui::app) fits_version: u64,
    pub(in crate::ui::app) generation: u64,
}

impl RegionView {
    /// Shift + drag draws the region; true where this frame's drag was one
    /// (so it neither pans nor moves the light).
    pub(in crate::ui::app) fn drag(
        &mut self,
        ui: &egui::Ui,
        response: &egui::Response,
        rect: egui::Rect,
        view: [f32; 4],
        (w, h): (usize, usize),
    ) -> bool {
        let shift = ui.input(|i| i.modifiers.shift);
        let pixel = |p: egui::Pos2| {
            let frag = (
                (p.x - rect.left()) / rect.width(),
                (p.y - rect.top()) / rect.height(),
            );
            // Clamped to the image, so a drag past its edge ends there.
            let u = (view[0] + frag.0 * view[2]).clamp(0.0, 0.999_999);
            let v = (view[1] + frag.1 * view[3]).clamp(0.0, 0.999_999);
            ((u * w as f32) as usize, (v * h as f32) as usize)
        };
        let r = self;
        if response.drag_started_by(egui::PointerButton::Primary) && shift {
            // From where the button went down, not where the drag was seen.
            let origin = ui.input(|i| i.pointer.press_origin());
            r.drag_from = origin.or(response.interact_pointer_pos()).map(pixel);
        }
        let Some(from) = r.drag_from else {
            return false;
        };
        if let Some(p) = response.interact_pointer_pos() {
            r.rect = Some(Rect::spanning(from, pixel(p)));
        }
        if response.drag_stopped() || !response.dragged() {
            r.drag_from = None;
        }
        true
    }

    /// Outlines the region on panel `index`, with the marks where they are on
    /// for it.
    pub(in crate::ui::app) fn outline(
        &self,
        ui: &egui::Ui,
        (index, rect): (usize, egui::Rect),
        view: [f32; 4],
        (w, h): (usize, usize),
    ) {
        let Some(r) = self.rect else {
            return;
        };
        if view[2] == 0.0 || view[3] == 0.0 {
            return;
        }
        let at = |col: usize, row: usize| {
            let u = col as f32 / w as f32;
            let v = row as f32 / h as f32;
            rect.min
                + egui::vec2(
                    (u - view[0]) / view[2] * rect.width(),
                    (v - view[1]) / view[3] * rect.height(),
                )
        };
        let shown = egui::Rect::from_min_max(at(r.x, r.y), at(r.x + r.w, r.y + r.h));
        let painter = ui.painter_at(rect);
        if let Some((key, _, texture)) = &self.overlay
            && key.1 == r
            && !self.unmarked.contains(&index)
        {
            painter.image(
                texture.id(),
                shown,
                egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                egui::Color32::WHITE,
            );
        }
        painter.rect_stroke(
            shown,
            0.0,
            egui::Stroke::new(3.0, egui::Color32::BLACK),
            egui::StrokeKind::Middle,
        );
        painter.rect_stroke(
            shown,
            0.0,
            egui::Stroke::new(1.5, egui::Color32::from_rgb(80, 220, 255)),
            egui::StrokeKind::Middle,
        );
    }

    /// Starts the region's jobs where what they were computed for changed.
    fn start_jobs(&mut self, ctx: &egui::Context, cx: &Shown) {
        let (loaded, slots) = (cx.loaded, cx.slots);
        let Some(asked) = self.rect else {
            return;
        };
        // Another material: the region is cut to it, or dropped where none of
        // it is on the image.
        let rect = match asked.clamped(loaded.material.width, loaded.material.height) {
            Ok((rect, cut)) => {
                if cut {
                    self.rect = Some(rect);
                    self.message =
                        Some((true, format!("region {asked} cut to this material: {rect}")));
                }
                rect
            }
            Err(e) => {
                self.clear();
                self.message = Some((false, e.to_string()));
                return;
            }
        };
        let Some(image) = loaded.observations.get(cx.observation).copied() else {
            return;
        };
        let material = loaded.material.clone();
        let key: RegionKey = (
            material.files.dir.clone(),
            rect,
            cx.observation,
            cx.fits_version,
            cx.exposure.to_bits(),
        );
        let all_key: RegionKey = (key.0.clone(), rect, 0, cx.fits_version, 0);
        let (observation, exposure) = (cx.observation, cx.exposure);
        let fits: Vec<(String, Arc<SvbrdfMaps>)> = slots
            .iter()
            .map(|(n, m)| (fit_title(n), m.clone()))
            .collect();
        let normaliser = fits
            .first()
            .map_or(1.0, |(_, m)| f64::from(m.max_diffuse()).max(1e-6));
        let generation = cx.generation;
        let r = self;
        if r.numbers.as_ref().is_none_or(|(k, _)| *k != key)
            && r.job.as_ref().is_none_or(|(k, _)| *k != key)
        {
            if let Some((_, j)) = r.job.take() {
                j.cancel();
            }
            let (m, f) = (material.clone(), fits.clone());
            r.job = Some((
                key,
                Job::spawn(
                    ctx,
                    "region",
                    "Region statistics".to_string(),
                    generation,
                    move |h| {
                        let refs: Vec<(String, &SvbrdfMaps)> =
                            f.iter().map(|(t, m)| (t.clone(), m.as_ref())).collect();
                        let mut n = region_observation(&m, &refs, &image, rect, normaliser);
                        // Then each fit's FLIP over the region, of the whole
                        // images as shown (FLIP sees a pixel's surroundings).
                        for (title, maps) in &refs {
                            if h.cancelled() {
                                return Err(crate::ui::jobs::JobError::Cancelled);
                            }
                            let map = crate::metrics::perceptual::observation_map(
                                &m,
                                observation,
                                (
                                    crate::metrics::perceptual::Source::Measured,
                                    crate::metrics::perceptual::Source::Fit(maps),
                                ),
                                crate::metrics::perceptual::Perceptual::Flip,
                                exposure,
                            );
                            let inside: Vec<f32> = map
                                .map(|map| rect.pixels(m.width).map(|i| map[i]).collect())
                                .unwrap_or_default();
                            n.flip.push((
                                format!("MEAS vs {title}"),
                                crate::metrics::perceptual::mean_finite(&inside),
                            ));
                        }
                        Ok(n)
                    },
                ),
            ));
        }
        if r.all.as_ref().is_none_or(|(k, _)| *k != all_key)
            && r.all_job.as_ref().is_none_or(|(k, _)| *k != all_key)
        {
            if let Some((_, j)) = r.all_job.take() {
                j.cancel();
            }
            let find = |role: FitRole| {
                slots
                    .iter()
                    .find(|(n, _)| role.is(n))
                    .map(|(_, m)| m.clone())
            };
            let (reference, learned) = (find(FitRole::Reference), find(FitRole::Learned));
            r.all_job = Some((
                all_key,
                Job::spawn(
                    ctx,
                    "region-all",
                    "Region over every observation".to_string(),
                    generation,
                    move |h| {
                        region_all_observations(
                            &material,
                            (reference.as_deref(), learned.as_deref()),
                            rect,
                            normaliser,
                            &|f| h.progress(f, "comparing the region"),
                        )
                        .ok_or(crate::ui::jobs::JobError::Cancelled)
                    },
                ),
            ));
        }
    }

    /// Collects the region's finished jobs.
    fn poll(&mut self) {
        let r = self;
        if let Some((key, job)) = &mut r.job
            && let Some(done) = job.poll()
        {
            let key = key.clone();
            r.job = None;
            if let Ok(n) = done {
                r.numbers = Some((key, n));
            }
        }
        if let Some(job) = &mut r.save_job
            && let Some(done) = job.poll()
        {
            r.save_job = None;
            r.message = Some(match done {
                Ok(m) => {
                    r.saves += 1;
                    (true, m)
                }
                Err(e) => (
                    false,
                    format!("not saved: {}", e.shown().unwrap_or("cancelled")),
                ),
            });
        }
        if let Some((key, job)) = &mut r.all_job
            && let Some(done) = job.poll()
        {
            let key = key.clone();
            r.all_job = None;
            if let Ok(n) = done {
                r.all = Some((key, n));
            }
        }
    }

    /// The region panel, docked below the panels.
    /// `titles`: the panels' titles (the marks go on those chosen).
    pub(in crate::ui::app) fn window_ui(
        &mut self,
        ui: &mut egui::Ui,
        cx: &Shown,
        titles: &[String],
    ) {
        // Opened once the drag ends (the panels keep their place meanwhile).
        if self.rect.is_none() || self.drag_from.is_some() {
            return;
        }
        self.poll();
        self.start_jobs(ui.ctx(), cx);
        let mut close = false;
        let mut save = false;
        let mut export = false;
        egui::Panel::bottom("region panel")
            .resizable(true)
            .default_size(230.0)
            .show(ui, |ui| {
                let r = &mut *self;
                let Some(rect) = r.rect else { return };
                ui.horizontal(|ui| {
                    ui.strong(format!(
                        "Region x {} y {}, {} x {} px ({} pixels)",
                        rect.x,
                        rect.y,
                        rect.w,
                        rect.h,
                        rect.area()
                    ));
                    ui.label("name");
                    ui.add(egui::TextEdit::singleline(&mut r.name).desired_width(120.0))
                        .accessible_name("Region name");
                    save = ui
                        .add_enabled(!r.name.trim().is_empty(), egui::Button::new("Save region"))
                        .on_hover_text("Saved with the set in regions.json, beside triage.json")
                        .clicked();
                    export = ui
                        .button("Export regions CSV")
                        .on_hover_text(
                            "Every saved region of the set as regions.csv in the set folder",
                        )
                        .clicked();
                    if ui.button("Clear region").clicked() {
                        close = true;
                    }
                });
                // The marks laid over every panel, on a row of their own.
                ui.horizontal(|ui| {
                    ui.checkbox(&mut r.log_counts, "log counts");
                    for (k, what) in ["mark clipped", "mark masked", "mark specular peak"]
                        .into_iter()
                        .enumerate()
                    {
                        let [cr, cg, cb, _] = MARK_COLOURS[k];
                        ui.checkbox(
                            &mut r.marks[k],
                            egui::RichText::new(what).color(egui::Color32::from_rgb(cr, cg, cb)),
                        );
                    }
                    // Which panels carry the marks.
                    for (k, title) in titles.iter().enumerate() {
                        let on = !r.unmarked.contains(&k);
                        if ui
                            .selectable_label(on, format!("on {title}"))
                            .on_hover_text("Marks on this panel (click to switch)")
                            .clicked()
                            && !r.unmarked.remove(&k)
                        {
                            r.unmarked.insert(k);
                        }
                    }
                });
                if let Some((ok, m)) = &r.message {
                    let colour = if *ok {
                        ui.visuals().text_color()
                    } else {
                        ui.visuals().error_fg_color
                    };
                    ui.colored_label(colour, m);
                }
                region_numbers_ui(
                    ui,
                    r.numbers.as_ref().map(|(_, n)| n),
                    r.all.as_ref().map(|(_, a)| a),
                    r.log_counts,
                );
            });
        // The overlay follows the numbers and the marks.
        let r = &mut *self;
        match &r.numbers {
            Some((key, n)) if r.marks.iter().any(|&m| m) => {
                if r.overlay
                    .as_ref()
                    .is_none_or(|(k, m, _)| k != key || *m != r.marks)
                {
                    let t = ui.ctx().load_texture(
                        "region overlay",
                        overlay_image(n, r.marks),
                        egui::TextureOptions::NEAREST,
                    );
                    r.overlay = Some((key.clone(), r.marks, t));
                }
            }
            _ => r.overlay = None,
        }
        if save {
            self.save(ui.ctx(), cx, false);
        }
        if export {
            self.save(ui.ctx(), cx, true);
        }
        if close {
            self.clear();
        }
    }

    /// Saves the region under its name in the set's `regions.json`, or
    /// (`export`) writes every saved region as `regions.csv` into the set
    /// folder, on a worker.
    fn save(&mut self, ctx: &egui::Context, cx: &Shown, export: bool) {
        let Some(rect) = self.rect else {
            return;
        };
        let m = &cx.loaded.material;
        let dir = m.files.dir.clone();
        let set = dir.parent().unwrap_or(&dir).to_path_buf();
        let material = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let region = SavedRegion {
            name: self.name.trim().to_string(),
            rect,
            material_size: [m.width, m.height],
        };
        self.save_job = Some(Job::spawn(
            ctx,
            "region-save",
            "Saving the region".to_string(),
            cx.generation,
            move |_| {
                // A damaged file is refused, never replaced (the other
                // regions in it are not lost).
                let mut all = Regions::load(&set).map_err(|e| e.to_string())?;
                if export {
                    let csv = set.join("regions.csv");
                    crate::io::output::prepare(
                        &csv,
                        crate::io::output::OutputKind::Report,
                        &crate::io::output::OutputOptions::replace_own(),
                    )
                    .and_then(|p| p.write_files(&[(csv.clone(), all.to_csv().into_bytes())]))
                    .map_err(|e| e.to_string())?;
                    return Ok(format!("wrote {}", csv.display()));
                }
                all.put(&material, &region);
                all.save(&set).map_err(|e| e.to_string())?;
                Ok(format!(
                    "saved as {:?} in {}",
                    region.name,
                    Regions::path(&set).display()
                ))
            },
        ));
    }
}
