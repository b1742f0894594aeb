//! The test-set view: the seed's Figure 2 (MAD or RMSE per material, sorted by
//! learned-vs-reference MAD) and Figure 3 (MEAS / REF / OURS crops per
//! material), the failure ranking, and triage (flags, notes, CSV), all computed
//! in the background and shown as they arrive.

use super::InspectorApp;
use crate::eval::{FitRoles, MaterialReport, evaluate_material, figure2_order};
use crate::io::fits::{fit_path, read_any_fit};
use crate::io::ubofab::{LoadOptions, Material};
use crate::model::FitRole;
use crate::ranking::Ranking;
use crate::rerender;
use crate::triage::{Flag, Triage};
use crate::ui::jobs::Job;
use std::path::PathBuf;
use std::sync::mpsc::Receiver;

mod jobs;
mod table;

/// What the user did in the set table: the material to open (and the region
/// to zoom to), the flags changed, whether a note was edited.
type TableActions = (
    Option<(usize, Option<PixelRect>)>,
    Vec<(String, Flag)>,
    bool,
);

/// What the set view has for one material.
pub struct SetResult {
    /// Its docs/metrics.md#mad-and-rmse numbers.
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
    /// How Figure 2 and the table show the set (kept when another set opens).
    pub figure: FigureView,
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
    /// Figures 2 and 3 or the CSV being written (the files, once written).
    export_job: Option<Job<Vec<PathBuf>>>,
    /// The folder exports go to, as typed or picked ("" for the set folder).
    pub export_dir: String,
    /// The folder dialog of "Export to", on its own thread.
    export_dialog: crate::ui::folder_dialog::FolderDialog,
}

impl SetState {
    /// The materials (`n` listed) in Figure 2's order (indices into the
    /// list; those not yet evaluated last).
    #[must_use]
    pub fn order(&self, n: usize) -> Vec<usize> {
        let mut idx: Vec<usize> = (0..n).collect();
        let by_held_out = self.figure.order == SetOrder::HeldOut;
        idx.sort_by(|&a, &b| {
            match (
                self.results.get(a).and_then(Option::as_ref),
                self.results.get(b).and_then(Option::as_ref),
            ) {
                (Some(x), Some(y)) if by_held_out => {
                    crate::eval::held_out_order(&x.report, &y.report)
                }
                (Some(x), Some(y)) => figure2_order(&x.report, &y.report),
                (Some(_), None) => std::cmp::Ordering::Less,
                (None, Some(_)) => std::cmp::Ordering::Greater,
                (None, None) => a.cmp(&b),
            }
        });
        idx
    }

    /// True once every one of the `n` listed materials is evaluated.
    #[must_use]
    pub fn complete(&self, n: usize) -> bool {
        n > 0 && self.results.len() == n && self.results.iter().all(Option::is_some)
    }

    /// Its running jobs, with their status-bar ids (for the app's registry).
    pub(super) fn jobs(
        &self,
    ) -> impl Iterator<Item = (&'static str, &dyn crate::ui::jobs::RunningJob)> {
        use crate::ui::jobs::RunningJob;
        [
            ("set", self.job.as_ref().map(|j| j as &dyn RunningJob)),
            (
                "export",
                self.export_job.as_ref().map(|j| j as &dyn RunningJob),
            ),
        ]
        .into_iter()
        .filter_map(|(id, j)| Some((id, j?)))
    }

    /// Starts afresh for a new list of materials, with the set folder's
    /// triage file as the lister read it (where one set folder was opened);
    /// the figure settings, the threshold and the cache stay.
    pub(super) fn reset(&mut self, set_triage: Option<(PathBuf, Result<Triage, String>)>) {
        if let Some(j) = self.job.take() {
            j.cancel();
        }
        let keep = (self.figure, self.threshold, self.cache_dir.take());
        *self = Self {
            figure: keep.0,
            threshold: if keep.1 > 0.0 { keep.1 } else { 0.05 },
            cache_dir: keep.2,
            ..Self::default()
        };
        let Some((dir, triage)) = set_triage else {
            self.triage_dir = None;
            return;
        };
        match triage {
            Ok(t) => {
                self.triage = t;
                self.triage_dir = Some(dir);
            }
            Err(e) => {
                // Never overwrite a triage file we cannot read.
                self.message = Some(format!("{e} (triage is read-only until fixed)"));
                self.triage_dir = None;
            }
        }
    }

    /// The fit in the learned role.
    #[must_use]
    pub fn learned_role(&self) -> &str {
        if self.learned_role.is_empty() {
            FitRole::Learned.name()
        } else {
            &self.learned_role
        }
    }
}

/// How Figure 2 and the table show a set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FigureView {
    /// RMSE instead of MAD in Figure 2.
    pub rmse: bool,
    /// Figure 2's y axis linear instead of logarithmic.
    pub linear: bool,
    /// Figure 2 also draws the held-out series (dashed), where fits held
    /// observations out.
    pub held_out_series: bool,
    /// The order of the materials in Figure 2 and the table.
    pub order: SetOrder,
}

/// The order of a set's materials.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SetOrder {
    /// By OURS vs REF MAD ([`figure2_order`], as `eval`'s report).
    #[default]
    OursVsRef,
    /// By held-out error ([`crate::eval::held_out_order`]): the fits that
    /// predict worst last.
    HeldOut,
}

/// What the set view reads of the app.
pub(super) struct SetContext<'a> {
    /// The materials listed.
    pub(super) materials: &'a [super::MaterialEntry],
    /// Which list they are (bumped whenever another list is opened).
    pub(super) list: u64,
    /// The shown material's point-lit observations (the overview slider's
    /// range), once one is loaded.
    pub(super) observations: Option<usize>,
}

/// x0, y0, x1, y1 in pixels.
type PixelRect = (usize, usize, usize, usize);

impl SetState {
    /// The test-set view; returns the material the user asked to open (and
    /// the region to zoom to).
    pub(super) fn ui(
        &mut self,
        ui: &mut egui::Ui,
        cx: &SetContext,
    ) -> Option<(usize, Option<PixelRect>)> {
        let ctx = ui.ctx().clone();
        self.sync_roles(cx);
        self.poll(&ctx);
        let n = cx.materials.len();
        if n == 0 {
            ui.label("Open a test-set folder (a folder of materials) to see its figures.");
            return None;
        }
        let incomplete = self.results.len() != n || self.results.iter().any(Option::is_none);
        if self.job.is_none() && (incomplete || self.thumbs_for != self.observation) {
            if self.thumbs_for != self.observation {
                // New overview observation: thumbs again, numbers kept.
                for r in self.results.iter_mut().flatten() {
                    r.thumbs.clear();
                }
            }
            self.start_job(&ctx, cx);
        }
        let done = self.results.iter().filter(|r| r.is_some()).count();
        self.toolbar(ui, cx, n, done);
        if let Some(m) = &self.message {
            ui.label(m);
        }
        if self.triage_dir.is_none() {
            ui.small("Flags and notes are kept only for a single test-set folder (they live in its triage.json).");
        }
        let order = self.order(cx.materials.len());
        let clicked = self.figure2(ui, cx, &order);
        ui.separator();
        let (open, flag_changes, notes_changed) = self.table(ui, cx, &order);
        for (id, f) in flag_changes {
            self.set_flag(&id, f);
        }
        if notes_changed {
            self.save_triage();
        }
        open.or(clicked.map(|k| (k, None)))
    }

    /// Starts over when the list changed (the REF role: ground truth where the
    /// set has no reference fits), and drops results of other roles.
    fn sync_roles(&mut self, cx: &SetContext) {
        if self.key != Some(cx.list) {
            self.key = Some(cx.list);
            self.results.clear();
            self.textures.clear();
            // Ground truth as the reference where the set has no reference fits
            // (a simulated set before anyone ran the reference fit).
            let all = |name: &str| {
                cx.materials
                    .iter()
                    .all(|m| m.fits.iter().any(|f| f == name))
            };
            self.reference_role =
                if !all(FitRole::Reference.name()) && all(FitRole::GroundTruth.name()) {
                    FitRole::GroundTruth.name().into()
                } else {
                    FitRole::Reference.name().into()
                };
        }
        let roles = (self.reference_role.clone(), self.learned_role().to_string());
        if self.roles_for.as_ref().is_some_and(|done| *done != roles) && self.job.is_none() {
            self.results.clear();
            self.textures.clear();
        }
    }

    /// The figures' settings: measure, axis, threshold, overview observation,
    /// roles, CSV export.
    fn toolbar(&mut self, ui: &mut egui::Ui, cx: &SetContext, n: usize, done: usize) {
        ui.horizontal_wrapped(|ui| {
            ui.strong(format!("Test set: {n} materials, {done} evaluated"));
            ui.separator();
            ui.selectable_value(&mut self.figure.rmse, false, "MAD");
            ui.selectable_value(&mut self.figure.rmse, true, "RMSE");
            ui.checkbox(&mut self.figure.linear, "linear axis");
            ui.separator();
            // Labels apart from their sliders (a slider and its value do not
            // wrap), in two rows that fit a 1280 px window.
            let label = ui.label("likely failure above (worst-region score)");
            ui.add(egui::Slider::new(&mut self.threshold, 0.001..=0.5).logarithmic(true))
                .labelled_by(label.id);
        });
        // What the fits never saw: its own row (a 1280 px window keeps the
        // one above on one line).
        ui.horizontal_wrapped(|ui| {
            let any_held = self
                .results
                .iter()
                .flatten()
                .any(|r| r.report.held_out.is_some());
            ui.add_enabled(any_held, egui::Checkbox::new(&mut self.figure.held_out_series, "held-out series"))
                .on_hover_text("Draws MEAS vs REF and MEAS vs OURS over the observations the fits never saw (fit --hold-out), dashed")
                .on_disabled_hover_text("No fit of this set held observations out (fit --hold-out)");
            ui.label("order:");
            ui.selectable_value(&mut self.figure.order, SetOrder::OursVsRef, "OURS vs REF");
            ui.add_enabled_ui(any_held, |ui| {
                ui.selectable_value(&mut self.figure.order, SetOrder::HeldOut, "held-out error")
                    .on_hover_text("Orders Figure 2 and the table by the held-out MEAS vs OURS error (MEAS vs REF without OURS): the fits that predict worst last");
            });
        });
        ui.horizontal_wrapped(|ui| {
            let count = cx.observations.unwrap_or(688);
            let label = ui.label("overview observation");
            ui.add(egui::Slider::new(
                &mut self.observation,
                0..=count.saturating_sub(1),
            ))
            .labelled_by(label.id);
            ui.separator();
            ui.label("REF role");
            egui::ComboBox::from_id_salt("reference role")
                .selected_text(self.reference_role.clone())
                .show_ui(ui, |ui| {
                    for r in [FitRole::Reference.name(), FitRole::GroundTruth.name()] {
                        ui.selectable_value(&mut self.reference_role, r.to_string(), r);
                    }
                })
                .response
                .on_hover_text("Which fit plays REF in the figures: the reference fit, or the simulator's ground truth");
            ui.label("OURS role");
            let mut learned = self.learned_role().to_string();
            egui::ComboBox::from_id_salt("learned role")
                .selected_text(learned.clone())
                .show_ui(ui, |ui| {
                    for r in [FitRole::Learned.name(), crate::learned::NETWORK_FIT] {
                        ui.selectable_value(&mut learned, r.to_string(), r);
                    }
                })
                .response
                .on_hover_text("Which fit plays OURS: the learned fit (network and refinement), or the network's own maps (\"Fit network only\")");
            self.learned_role = learned;
            let exporting = self.export_job.is_some();
            if ui
                .add_enabled(!exporting, egui::Button::new("Export CSV"))
                .on_hover_text("Writes triage.csv into the export folder: the numbers, the scores, the flags and the notes")
                .clicked()
            {
                let ctx = ui.ctx().clone();
                self.export_csv(&ctx, cx);
            }
            if ui
                .add_enabled(!exporting, egui::Button::new("Export figures"))
                .on_hover_text("Writes Figures 2 and 3 as SVG (text stays text) and PNG into the export folder, in the light theme of eval's files")
                .clicked()
            {
                let ctx = ui.ctx().clone();
                self.export_figures(&ctx, cx);
            }
            self.export_folder_ui(ui);
        });
    }

    /// Figure 2: three curves over the materials in `order`
    /// ([`crate::figures::figure2_plot`], as in `eval`'s file).
    fn figure2(&mut self, ui: &mut egui::Ui, cx: &SetContext, order: &[usize]) -> Option<usize> {
        let rmse = self.figure.rmse;
        let columns: Vec<crate::figures::Figure2Column> = order
            .iter()
            .map(|&k| {
                let id = cx.materials[k].id.clone();
                let r = self.results.get(k).and_then(Option::as_ref);
                crate::figures::Figure2Column {
                    flagged: matches!(self.triage.get(&id).flag, Flag::Failure | Flag::NeedsALook),
                    suspected: r.is_some_and(|r| {
                        r.ranking
                            .as_ref()
                            .is_some_and(|rk| rk.score() > self.threshold)
                    }),
                    values: r.map(|r| {
                        if rmse {
                            r.report.rmse.clone()
                        } else {
                            r.report.mad.clone()
                        }
                    }),
                    held_out: r.and_then(|r| {
                        r.report.held_out.as_ref().map(|h| {
                            if rmse {
                                h.rmse_held_out.clone()
                            } else {
                                h.mad_held_out.clone()
                            }
                        })
                    }),
                    name: cx.materials[k].name.clone(),
                    id,
                }
            })
            .collect();
        let response = crate::figures::figure2_plot(
            ui,
            "figure 2",
            &columns,
            crate::figures::Figure2Style {
                reference_label: crate::eval::role_label(&self.reference_role),
                threshold: Some(self.threshold),
                rmse,
                linear: self.figure.linear,
                height: 220.0,
                held_out: self.figure.held_out_series,
                order: if self.figure.order == SetOrder::HeldOut {
                    crate::eval::HELD_OUT_ORDER
                } else {
                    crate::figures::FIGURE2_ORDER
                },
            },
        );
        let p = response.inner.filter(|_| response.response.clicked())?;
        let pos = p.x.round();
        (pos >= 0.0 && (pos as usize) < order.len()).then(|| order[pos as usize])
    }
}

impl InspectorApp {
    /// The materials in Figure 2's order (indices into the list; those not yet
    /// evaluated last).
    #[must_use]
    pub fn set_order(&self) -> Vec<usize> {
        self.set.order(self.materials.len())
    }

    /// True once every material of the set is evaluated.
    #[must_use]
    pub fn set_complete(&self) -> bool {
        self.set.complete(self.materials.len())
    }

    /// The test-set view's state.
    #[must_use]
    pub fn set_view(&self) -> &SetState {
        &self.set
    }

    /// Sets a material's flag and saves the triage.
    pub fn set_flag(&mut self, id: &str, flag: Flag) {
        self.set.set_flag(id, flag);
    }

    /// Plays `role` as OURS in the set view (`learned` or the network's own
    /// maps), as its combo box does.
    pub fn set_learned_role(&mut self, role: &str) {
        self.set.learned_role = role.to_string();
    }

    /// The test-set view, and the material it asks to open.
    pub(super) fn set_ui(&mut self, ui: &mut egui::Ui) {
        let cx = SetContext {
            materials: &self.materials,
            list: self.generation_of_list,
            observations: self
                .loaded
                .as_ref()
                .map(|l| l.material.pan.images() + l.material.poly.images()),
        };
        if let Some((k, region)) = self.set.ui(ui, &cx) {
            let ctx = ui.ctx().clone();
            self.open_from_set(&ctx, k, region);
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
        self.view.tab = super::Tab::Compare;
        self.select(ctx, k);
        self.view.zoom_pan = crate::ui::compare::ViewState::default();
        if let (Some((x0, y0, x1, y1)), Some(m)) = (
            region,
            self.materials
                .get(k)
                .and_then(|_| self.set.results.get(k)?.as_ref()),
        ) && let Some(rk) = &m.ranking
        {
            let (w, h) = rk.size;
            self.view.zoom_pan.centre = (
                (x0 + x1) as f32 * 0.5 / w as f32,
                (y0 + y1) as f32 * 0.5 / h as f32,
            );
            self.view.zoom_pan.zoom =
                (w as f32 / (x1 - x0).max(1) as f32).min(h as f32 / (y1 - y0).max(1) as f32);
            // And as a region, with its numbers.
            self.view.region.open(
                crate::metrics::region::Rect {
                    x: x0,
                    y: y0,
                    w: x1.saturating_sub(x0),
                    h: y1.saturating_sub(y0),
                },
                "worst region",
            );
        }
    }
}
