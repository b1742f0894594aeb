//! The test-set view: the seed's Figure 2 (MAD or RMSE per material, sorted by
//! learned-vs-reference MAD) and Figure 3 (MEAS / REF / OURS crops per
//! material), the failure ranking, and triage (flags, notes, CSV), all computed
//! in the background and shown as they arrive.

use super::InspectorApp;
use crate::eval::{FitRoles, MaterialReport, evaluate_material, figure2_order};
use crate::io::fits::{fit_path, read_any_fit};
use crate::io::ubofab::{LoadOptions, Material};
use crate::ranking::{Ranking, rank_material};
use crate::rerender;
use crate::triage::{Flag, Triage};
use crate::ui::jobs::Job;
use std::path::PathBuf;
use std::sync::mpsc::Receiver;

/// What the user did in the set table: the material to open (and the region
/// to zoom to), the flags changed, whether a note was edited.
type TableActions = (
    Option<(usize, Option<PixelRect>)>,
    Vec<(String, Flag)>,
    bool,
);

/// What the set view has for one material.
pub struct SetResult {
    /// Its SPEC 5 numbers.
    pub report: MaterialReport,
    /// Its ranking (needs both a reference and a learned fit).
    pub ranking: Option<Ranking>,
    /// MEAS, REF, OURS at the overview's observation (missing fits: none).
    pub thumbs: Vec<(String, egui::ColorImage)>,
}

/// A row's textures: the thumbs (title, texture) and the heat map.
type RowTextures = (
    Vec<(String, egui::TextureHandle)>,
    Option<egui::TextureHandle>,
);

/// The set view's state.
#[derive(Default)]
pub struct SetState {
    /// Per material (index of the list), once computed.
    pub results: Vec<Option<SetResult>>,
    /// Textures of the thumbs and heat maps, per material.
    textures: Vec<Option<RowTextures>>,
    job: Option<Job<()>>,
    rx: Option<Receiver<(usize, SetResult)>>,
    /// Which list (generation of the open) the results belong to.
    key: Option<u64>,
    /// RMSE instead of MAD in Figure 2.
    pub rmse: bool,
    /// Figure 2's y axis linear instead of logarithmic.
    pub linear: bool,
    /// Materials whose worst region scores above this are suggested as failures.
    pub threshold: f64,
    /// The observation of the overview crops.
    pub observation: usize,
    thumbs_for: usize,
    /// The fit in the reference role (`reference`, or `ground-truth` on a
    /// simulated set without reference fits).
    pub reference_role: String,
    /// The fit in the learned role (OURS): `learned`, or the network's own
    /// maps ([`crate::learned::NETWORK_FIT`]); empty means `learned`.
    pub learned_role: String,
    /// The roles the results were computed for (reference, learned).
    roles_for: Option<(String, String)>,
    /// Where evaluation reports are cached by their inputs (the real window).
    pub cache_dir: Option<PathBuf>,
    /// The set's triage and the folder it lives in.
    pub triage: Triage,
    /// Where triage.json is (a set folder), if the open folders are one set.
    pub triage_dir: Option<PathBuf>,
    /// The last triage or export problem (or success) message.
    pub message: Option<String>,
}

impl SetState {
    /// The fit in the learned role.
    #[must_use]
    pub fn learned_role(&self) -> &str {
        if self.learned_role.is_empty() {
            "learned"
        } else {
            &self.learned_role
        }
    }
}

/// x0, y0, x1, y1 in pixels.
type PixelRect = (usize, usize, usize, usize);

fn heat_image(r: &Ranking, scale: f64) -> egui::ColorImage {
    let (w, h) = r.size;
    let mut rgb = Vec::with_capacity(w * h * 3);
    for &v in &r.heat {
        if v < 0.0 {
            rgb.extend(rerender::INVALID_SRGB8);
        } else {
            rgb.extend(crate::gpu::inferno8((f64::from(v) / scale) as f32));
        }
    }
    egui::ColorImage::from_rgb([w, h], &rgb)
}

/// Evaluates one material for the set view.
fn evaluate(
    dir: &std::path::Path,
    roles: &FitRoles,
    observation: usize,
    metrics: bool,
    cache: Option<&std::path::Path>,
) -> Result<SetResult, String> {
    let report = if metrics {
        let key = crate::eval_cache::key(dir, roles);
        if let Some(r) = cache.and_then(|c| crate::eval_cache::get(c, &key)) {
            r
        } else {
            let r = evaluate_material(dir, roles, &|_| true).map_err(|e| e.to_string())?;
            if let Some(c) = cache {
                crate::eval_cache::put(c, &key, &r);
            }
            r
        }
    } else {
        MaterialReport {
            name: String::new(),
            observations: 0,
            normaliser: None,
            mad: std::collections::BTreeMap::default(),
            rmse: std::collections::BTreeMap::default(),
            params: std::collections::BTreeMap::default(),
            problems: Vec::new(),
        }
    };
    let m =
        Material::load(dir, LoadOptions::default(), &mut |_| true).map_err(|e| e.to_string())?;
    let fit = |name: &str| read_any_fit(&fit_path(dir, name)).ok();
    let (reference, learned) = (fit(&roles.reference), fit(&roles.learned));
    let ranking = match (&reference, &learned) {
        (Some(r), Some(l))
            if (r.width, r.height) == (m.width, m.height)
                && (l.width, l.height) == (m.width, m.height) =>
        {
            Some(rank_material(&m, r, l, 4, 8))
        }
        _ => None,
    };
    let thumbs = crate::figures::crops(&m, reference.as_ref(), learned.as_ref(), observation);
    Ok(SetResult {
        report,
        ranking,
        thumbs,
    })
}

impl InspectorApp {
    /// The materials in Figure 2's order (indices into the list; those not yet
    /// evaluated last).
    #[must_use]
    pub fn set_order(&self) -> Vec<usize> {
        let mut idx: Vec<usize> = (0..self.materials.len()).collect();
        idx.sort_by(|&a, &b| {
            match (
                self.set.results.get(a).and_then(Option::as_ref),
                self.set.results.get(b).and_then(Option::as_ref),
            ) {
                (Some(x), Some(y)) => figure2_order(&x.report, &y.report),
                (Some(_), None) => std::cmp::Ordering::Less,
                (None, Some(_)) => std::cmp::Ordering::Greater,
                (None, None) => a.cmp(&b),
            }
        });
        idx
    }

    /// The running set evaluation, for the status bar.
    #[must_use]
    pub fn set_job(&self) -> Option<&Job<()>> {
        self.set.job.as_ref()
    }

    /// True once every material of the set is evaluated.
    #[must_use]
    pub fn set_complete(&self) -> bool {
        !self.materials.is_empty()
            && self.set.results.len() == self.materials.len()
            && self.set.results.iter().all(Option::is_some)
    }

    /// Sets a material's flag and saves the triage.
    pub fn set_flag(&mut self, id: &str, flag: Flag) {
        self.set
            .triage
            .materials
            .entry(id.to_string())
            .or_default()
            .flag = flag;
        self.save_triage();
    }

    fn save_triage(&mut self) {
        if let Some(dir) = &self.set.triage_dir
            && let Err(e) = self.set.triage.save(dir)
        {
            self.set.message = Some(format!("Could not save the triage: {e}"));
        }
    }

    /// Called when a new list of materials is open.
    pub(super) fn reset_set_view(&mut self) {
        if let Some(j) = self.set.job.take() {
            j.cancel();
        }
        let keep = (self.set.rmse, self.set.threshold, self.set.cache_dir.take());
        self.set = SetState {
            rmse: keep.0,
            threshold: if keep.1 > 0.0 { keep.1 } else { 0.05 },
            cache_dir: keep.2,
            ..SetState::default()
        };
        let set_dir = (self.sources.len() == 1
            && !crate::io::ubofab::is_material_dir(&self.sources[0]))
        .then(|| self.sources[0].clone());
        if let Some(dir) = &set_dir {
            match Triage::load(dir) {
                Ok(t) => self.set.triage = t,
                Err(e) => {
                    // Never overwrite a triage file we cannot read.
                    self.set.message = Some(format!("{e} (triage is read-only until fixed)"));
                    self.set.triage_dir = None;
                    return;
                }
            }
        }
        self.set.triage_dir = set_dir;
    }

    fn start_set_job(&mut self, ctx: &egui::Context) {
        let n = self.materials.len();
        self.set.results.resize_with(n, || None);
        self.set.textures.resize_with(n, || None);
        let observation = self.set.observation;
        let roles = FitRoles {
            reference: self.set.reference_role.clone(),
            learned: self.set.learned_role().to_string(),
        };
        self.set.roles_for = Some((roles.reference.clone(), roles.learned.clone()));
        let todo: Vec<(usize, PathBuf, bool)> = self
            .materials
            .iter()
            .enumerate()
            .map(|(k, m)| (k, m.dir.clone(), self.set.results[k].is_none()))
            .collect();
        let (tx, rx) = std::sync::mpsc::sync_channel(n.max(1));
        self.set.rx = Some(rx);
        let cache = self.set.cache_dir.clone();
        self.set.thumbs_for = observation;
        self.set.job = Some(Job::spawn(
            ctx,
            "set-metrics",
            format!("Evaluating the test set ({n} materials)"),
            self.generation,
            move |h| {
                let pool = crate::ui::jobs::background_pool("set-metrics")?;
                for (done, (k, dir, metrics)) in todo.into_iter().enumerate() {
                    let name = dir
                        .file_name()
                        .map(|f| f.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    if !h.progress(
                        done as f32 / n as f32,
                        format!("{name} ({} of {n})", done + 1),
                    ) {
                        return Err("cancelled".into());
                    }
                    let r = pool
                        .install(|| evaluate(&dir, &roles, observation, metrics, cache.as_deref()))
                        .map_err(|e| format!("{name}: {e}"))?;
                    // One slot per material: never blocks.
                    let _ = tx.try_send((k, r));
                    h.progress((done + 1) as f32 / n as f32, format!("{name} done"));
                }
                Ok(())
            },
        ));
    }

    fn poll_set(&mut self, ctx: &egui::Context) {
        if let Some(rx) = &self.set.rx {
            while let Ok((k, mut r)) = rx.try_recv() {
                if k >= self.set.results.len() {
                    continue;
                }
                // Thumbs only: keep the numbers computed before.
                if let Some(old) = self.set.results[k].take()
                    && r.report.name.is_empty()
                {
                    r.report = old.report;
                    r.ranking = r.ranking.or(old.ranking);
                }
                let thumbs = r
                    .thumbs
                    .iter()
                    .enumerate()
                    .map(|(j, (t, img))| {
                        (
                            t.clone(),
                            ctx.load_texture(
                                format!("set-thumb-{k}-{j}"),
                                img.clone(),
                                egui::TextureOptions::NEAREST,
                            ),
                        )
                    })
                    .collect();
                let heat = r.ranking.as_ref().map(|rk| {
                    ctx.load_texture(
                        format!("set-heat-{k}"),
                        heat_image(rk, 2.0 * self.set.threshold),
                        egui::TextureOptions::NEAREST,
                    )
                });
                self.set.textures[k] = Some((thumbs, heat));
                self.set.results[k] = Some(r);
            }
        }
        if let Some(j) = &mut self.set.job
            && let Some(r) = j.poll()
        {
            self.set.job = None;
            if let Err(e) = r
                && e != "cancelled"
            {
                self.set.message = Some(format!("Evaluation stopped: {e}"));
            }
        }
    }

    /// Opens material `k` in the compare view, optionally zoomed to a region.
    fn open_from_set(
        &mut self,
        ctx: &egui::Context,
        k: usize,
        region: Option<(usize, usize, usize, usize)>,
    ) {
        self.mode = super::Mode::Material;
        self.tab = super::Tab::Compare;
        self.select(ctx, k);
        self.view = crate::ui::compare::ViewState::default();
        if let (Some((x0, y0, x1, y1)), Some(m)) = (
            region,
            self.materials
                .get(k)
                .and_then(|_| self.set.results[k].as_ref()),
        ) && let Some(rk) = &m.ranking
        {
            let (w, h) = rk.size;
            self.view.centre = (
                (x0 + x1) as f32 * 0.5 / w as f32,
                (y0 + y1) as f32 * 0.5 / h as f32,
            );
            self.view.zoom =
                (w as f32 / (x1 - x0).max(1) as f32).min(h as f32 / (y1 - y0).max(1) as f32);
        }
    }

    /// The test-set view.
    pub(super) fn set_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.sync_set_roles();
        self.poll_set(&ctx);
        let n = self.materials.len();
        if n == 0 {
            ui.label("Open a test-set folder (a folder of materials) to see its figures.");
            return;
        }
        let incomplete =
            self.set.results.len() != n || self.set.results.iter().any(Option::is_none);
        if self.set.job.is_none() && (incomplete || self.set.thumbs_for != self.set.observation) {
            if self.set.thumbs_for != self.set.observation {
                // New overview observation: thumbs again, numbers kept.
                for r in self.set.results.iter_mut().flatten() {
                    r.thumbs.clear();
                }
            }
            self.start_set_job(&ctx);
        }
        let done = self.set.results.iter().filter(|r| r.is_some()).count();
        self.set_toolbar(ui, n, done);
        if let Some(m) = &self.set.message {
            ui.label(m);
        }
        if self.set.triage_dir.is_none() {
            ui.small("Flags and notes are kept only for a single test-set folder (they live in its triage.json).");
        }
        let order = self.set_order();
        self.figure2(ui, &order);
        ui.separator();
        let (open, flag_changes, notes_changed) = self.set_table(ui, &order);
        for (id, f) in flag_changes {
            self.set_flag(&id, f);
        }
        if notes_changed {
            self.save_triage();
        }
        if let Some((k, region)) = open {
            self.open_from_set(&ctx, k, region);
        }
    }

    /// Starts over when the list changed (the REF role: ground truth where the
    /// set has no reference fits), and drops results of other roles.
    fn sync_set_roles(&mut self) {
        if self.set.key != Some(self.generation_of_list) {
            self.set.key = Some(self.generation_of_list);
            self.set.results.clear();
            self.set.textures.clear();
            // Ground truth as the reference where the set has no reference fits
            // (a simulated set before anyone ran the reference fit).
            let all = |name: &str| {
                self.materials
                    .iter()
                    .all(|m| m.fits.iter().any(|f| f == name))
            };
            self.set.reference_role = if !all("reference") && all("ground-truth") {
                "ground-truth".into()
            } else {
                "reference".into()
            };
        }
        let roles = (
            self.set.reference_role.clone(),
            self.set.learned_role().to_string(),
        );
        if self
            .set
            .roles_for
            .as_ref()
            .is_some_and(|done| *done != roles)
            && self.set.job.is_none()
        {
            self.set.results.clear();
            self.set.textures.clear();
        }
    }

    /// The figures' settings: measure, axis, threshold, overview observation,
    /// roles, CSV export.
    fn set_toolbar(&mut self, ui: &mut egui::Ui, n: usize, done: usize) {
        ui.horizontal_wrapped(|ui| {
            ui.strong(format!("Test set: {n} materials, {done} evaluated"));
            ui.separator();
            ui.selectable_value(&mut self.set.rmse, false, "MAD");
            ui.selectable_value(&mut self.set.rmse, true, "RMSE");
            ui.checkbox(&mut self.set.linear, "linear axis");
            ui.separator();
            ui.add(
                egui::Slider::new(&mut self.set.threshold, 0.001..=0.5)
                    .logarithmic(true)
                    .text("likely failure above (worst-region score)"),
            );
            ui.separator();
            let count = self
                .loaded
                .as_ref()
                .map_or(688, |l| l.material.pan.images() + l.material.poly.images());
            ui.add(
                egui::Slider::new(&mut self.set.observation, 0..=count.saturating_sub(1))
                    .text("overview observation"),
            );
            ui.separator();
            ui.label("REF role");
            egui::ComboBox::from_id_salt("reference role")
                .selected_text(self.set.reference_role.clone())
                .show_ui(ui, |ui| {
                    for r in ["reference", "ground-truth"] {
                        ui.selectable_value(&mut self.set.reference_role, r.to_string(), r);
                    }
                })
                .response
                .on_hover_text("Which fit plays REF in the figures: the reference fit, or the simulator's ground truth");
            ui.label("OURS role");
            let mut learned = self.set.learned_role().to_string();
            egui::ComboBox::from_id_salt("learned role")
                .selected_text(learned.clone())
                .show_ui(ui, |ui| {
                    for r in ["learned", crate::learned::NETWORK_FIT] {
                        ui.selectable_value(&mut learned, r.to_string(), r);
                    }
                })
                .response
                .on_hover_text("Which fit plays OURS: the learned fit (network and refinement), or the network's own maps (\"Fit network only\")");
            self.set.learned_role = learned;
            if ui.button("Export CSV").on_hover_text("Writes triage.csv beside triage.json: the numbers, the scores, the flags and the notes").clicked() {
                self.export_csv();
            }
        });
    }

    /// The table of materials in Figure 2's order, with the material to open
    /// (and the region to zoom to), the flags changed and whether a note was.
    fn set_table(&mut self, ui: &mut egui::Ui, order: &[usize]) -> TableActions {
        let mut open: Option<(usize, Option<PixelRect>)> = None;
        let mut flag_changes: Vec<(String, Flag)> = Vec::new();
        let mut notes_changed = false;
        egui::ScrollArea::both().id_salt("set table").show(ui, |ui| {
            egui::Grid::new("set grid").striped(true).spacing([10.0, 6.0]).show(ui, |ui| {
                for h in ["#", "material", "OURS vs REF", "MEAS vs REF", "MEAS vs OURS", "worst region", "MEAS / REF / OURS", "heat", "flag", "note", ""] {
                    ui.strong(h);
                }
                ui.end_row();
                for (pos, &k) in order.iter().enumerate() {
                    let m = &self.materials[k];
                    ui.label(format!("{}", pos + 1));
                    ui.label(format!("{}  {}", m.id, m.name));
                    let Some(r) = self.set.results.get(k).and_then(Option::as_ref) else {
                        ui.spinner();
                        ui.end_row();
                        continue;
                    };
                    let nums = if self.set.rmse { &r.report.rmse } else { &r.report.mad };
                    for key in ["learned_reference", "measured_reference", "measured_learned"] {
                        ui.label(nums.get(key).map_or("-".to_string(), |v| format!("{v:.4}")));
                    }
                    let entry = self.set.triage.get(&m.id);
                    let suggested = r.ranking.as_ref().is_some_and(|rk| rk.score() > self.set.threshold);
                    match r.ranking.as_ref().and_then(|rk| rk.regions.first()) {
                        Some(reg) => {
                            let text = format!(
                                "{:.4} at cell {:?}{}",
                                reg.score,
                                reg.cell,
                                if suggested { "  likely failure" } else { "" }
                            );
                            let label = if suggested {
                                ui.colored_label(egui::Color32::from_rgb(255, 160, 40), text)
                            } else {
                                ui.label(text)
                            };
                            let worst: Vec<String> = r
                                .ranking
                                .iter()
                                .flat_map(|rk| rk.regions.iter().take(3))
                                .map(|g| {
                                    format!(
                                        "cell {:?} (px {}..{} x {}..{}): score {:.4} = departure {:.4} + miss {:.4}; ln sigma {:.3}, normal {:.2}°, a_d {:.4}, alpha {:.1}°",
                                        g.cell, g.rect.0, g.rect.2, g.rect.1, g.rect.3, g.score, g.departure, g.miss, g.log_sigma, g.normal_deg, g.diffuse, g.alpha_deg
                                    )
                                })
                                .collect();
                            label.on_hover_text(format!("The worst regions:\n{}", worst.join("\n")));
                        }
                        None => {
                            ui.label("needs REF and OURS");
                        }
                    }
                    let frame_colour = match entry.flag {
                        Flag::Failure => egui::Color32::from_rgb(230, 60, 60),
                        Flag::NeedsALook => egui::Color32::from_rgb(255, 160, 40),
                        Flag::Ok => egui::Color32::from_rgb(80, 180, 90),
                        Flag::Unchecked => egui::Color32::TRANSPARENT,
                    };
                    let textures = self.set.textures.get(k).and_then(Option::as_ref);
                    let thumbs = egui::Frame::new()
                        .stroke(egui::Stroke::new(2.0, frame_colour))
                        .inner_margin(2.0)
                        .show(ui, |ui| {
                            ui.horizontal(|ui| {
                                if let Some((thumbs, _)) = textures {
                                    for (title, t) in thumbs {
                                        ui.image((t.id(), egui::vec2(44.0, 44.0))).on_hover_text(title);
                                    }
                                }
                            });
                        })
                        .response
                        .interact(egui::Sense::click());
                    if thumbs.clicked() {
                        open = Some((k, None));
                    }
                    match textures.and_then(|t| t.1.as_ref()) {
                        Some(heat) => {
                            ui.image((heat.id(), egui::vec2(44.0, 44.0)))
                                .on_hover_text("departure + miss per pixel (bright = twice the threshold)");
                        }
                        None => {
                            ui.label("");
                        }
                    }
                    let mut flag = entry.flag;
                    egui::ComboBox::from_id_salt(("flag", k))
                        .selected_text(flag.label())
                        .show_ui(ui, |ui| {
                            for f in Flag::ALL {
                                ui.selectable_value(&mut flag, f, f.label());
                            }
                        });
                    if flag != entry.flag {
                        flag_changes.push((m.id.clone(), flag));
                    }
                    let note = &mut self.set.triage.materials.entry(m.id.clone()).or_default().note;
                    let edit = ui.add(egui::TextEdit::singleline(note).hint_text("note").desired_width(160.0));
                    if edit.lost_focus() && edit.changed() || edit.lost_focus() {
                        notes_changed |= edit.lost_focus();
                    }
                    ui.horizontal(|ui| {
                        if ui.button("Open").clicked() {
                            open = Some((k, None));
                        }
                        let region = r.ranking.as_ref().and_then(|rk| rk.regions.first()).map(|reg| reg.rect);
                        if ui
                            .add_enabled(region.is_some(), egui::Button::new("Worst region"))
                            .on_hover_text("Open in the compare view zoomed to the worst region")
                            .clicked()
                        {
                            open = Some((k, region));
                        }
                    });
                    ui.end_row();
                }
            });
        });
        (open, flag_changes, notes_changed)
    }

    fn export_csv(&mut self) {
        let Some(dir) = self.set.triage_dir.clone() else {
            self.set.message = Some("Export needs a single test-set folder.".into());
            return;
        };
        let order = self.set_order();
        let rows: Vec<(&MaterialReport, Option<f64>)> = order
            .iter()
            .filter_map(|&k| self.set.results[k].as_ref())
            .map(|r| (&r.report, r.ranking.as_ref().map(Ranking::score)))
            .collect();
        let csv = self.set.triage.to_csv(&rows);
        let path = dir.join("triage.csv");
        // By the output rules: an earlier export of ours is replaced, a
        // triage.csv of anyone else's never.
        let written = crate::io::output::prepare(
            &path,
            crate::io::output::OutputKind::Report,
            &crate::io::output::OutputOptions::replace_own(),
        )
        .and_then(|p| p.write_files(&[(path.clone(), csv.into_bytes())]));
        self.set.message = Some(match written {
            Ok(()) => format!("Wrote {}", path.display()),
            Err(e) => format!("Could not export: {e}"),
        });
    }

    /// Figure 2: three curves over the materials in `order`
    /// ([`crate::figures::figure2_plot`], as in `eval`'s file).
    fn figure2(&mut self, ui: &mut egui::Ui, order: &[usize]) {
        let rmse = self.set.rmse;
        let columns: Vec<crate::figures::Figure2Column> = order
            .iter()
            .map(|&k| {
                let id = self.materials[k].id.clone();
                let r = self.set.results.get(k).and_then(Option::as_ref);
                crate::figures::Figure2Column {
                    flagged: matches!(
                        self.set.triage.get(&id).flag,
                        Flag::Failure | Flag::NeedsALook
                    ),
                    suspected: r.is_some_and(|r| {
                        r.ranking
                            .as_ref()
                            .is_some_and(|rk| rk.score() > self.set.threshold)
                    }),
                    values: r.map(|r| {
                        if rmse {
                            r.report.rmse.clone()
                        } else {
                            r.report.mad.clone()
                        }
                    }),
                    name: self.materials[k].name.clone(),
                    id,
                }
            })
            .collect();
        let response = crate::figures::figure2_plot(
            ui,
            "figure 2",
            &columns,
            crate::figures::Figure2Style {
                rmse,
                linear: self.set.linear,
                height: 220.0,
            },
        );
        if response.response.clicked()
            && let Some(p) = response.inner
        {
            let pos = p.x.round();
            if pos >= 0.0 && (pos as usize) < order.len() {
                let k = order[pos as usize];
                let ctx = ui.ctx().clone();
                self.open_from_set(&ctx, k, None);
            }
        }
    }
}
