//! The set table and triage: numbers, worst regions, crops, heat maps, flags
//! and notes per material (kept in the set's triage.json), the CSV export.

#[allow(clippy::wildcard_imports)]
use super::*;

impl SetState {
    /// Sets a material's flag and saves the triage.
    pub fn set_flag(&mut self, id: &str, flag: Flag) {
        self.triage
            .materials
            .entry(id.to_string())
            .or_default()
            .flag = flag;
        self.save_triage();
    }

    pub(in crate::ui::app) fn save_triage(&mut self) {
        if let Some(dir) = &self.triage_dir
            && let Err(e) = self.triage.save(dir)
        {
            self.message = Some(format!("Could not save the triage: {e}"));
        }
    }

    /// The table of materials in Figure 2's order, with the material to open
    /// (and the region to zoom to), the flags changed and whether a note was.
    pub(in crate::ui::app) fn table(
        &mut self,
        ui: &mut egui::Ui,
        cx: &SetContext,
        order: &[usize],
    ) -> TableActions {
        let mut open: Option<(usize, Option<PixelRect>)> = None;
        let mut flag_changes: Vec<(String, Flag)> = Vec::new();
        let mut notes_changed = false;
        let r_label = crate::eval::role_label(&self.reference_role);
        let headers = [
            "#".to_string(),
            "material".into(),
            format!("OURS vs {r_label}"),
            format!("MEAS vs {r_label}"),
            "MEAS vs OURS".into(),
            "worst region".into(),
            format!("MEAS / {r_label} / OURS"),
            "heat".into(),
            "flag".into(),
            "note".into(),
            String::new(),
        ];
        // Widths that fit the central panel of a 1280 x 800 window; every
        // column resizes (drag its edge), text columns clip with the whole
        // text on hover.
        egui_extras::TableBuilder::new(ui)
            .id_salt("set table")
            .striped(true)
            .resizable(true)
            .cell_layout(egui::Layout::left_to_right(egui::Align::Center))
            .column(egui_extras::Column::exact(26.0))
            .column(egui_extras::Column::initial(96.0).at_least(60.0).clip(true))
            .columns(egui_extras::Column::initial(60.0).at_least(44.0).clip(true), 3)
            .column(egui_extras::Column::initial(96.0).at_least(60.0).clip(true))
            .column(egui_extras::Column::initial(150.0).at_least(60.0).clip(true))
            .column(egui_extras::Column::initial(48.0).at_least(30.0).clip(true))
            .column(egui_extras::Column::initial(90.0).at_least(60.0).clip(true))
            .column(egui_extras::Column::remainder().at_least(80.0).clip(true))
            .column(egui_extras::Column::exact(96.0).clip(true))
            .header(20.0, |mut header| {
                for h in &headers {
                    header.col(|ui| {
                        ui.strong(h).on_hover_text(h);
                    });
                }
            })
            .body(|mut body| {
                for (pos, &k) in order.iter().enumerate() {
                    body.row(54.0, |mut row| {
                        let m = &cx.materials[k];
                        row.col(|ui| {
                            ui.label(format!("{}", pos + 1));
                        });
                        row.col(|ui| {
                            ui.label(format!("{}  {}", m.id, m.name))
                                .on_hover_text(format!("{}  {}", m.id, m.name));
                        });
                        let Some(r) = self.results.get(k).and_then(Option::as_ref) else {
                            row.col(|ui| {
                                ui.weak("evaluating…");
                            });
                            return;
                        };
                        let nums = if self.figure.rmse { &r.report.rmse } else { &r.report.mad };
                        for key in ["learned_reference", "measured_reference", "measured_learned"] {
                            row.col(|ui| {
                                ui.label(nums.get(key).map_or("-".to_string(), |v| format!("{v:.4}")));
                            });
                        }
                        let entry = self.triage.get(&m.id);
                        let suggested = r.ranking.as_ref().is_some_and(|rk| rk.score() > self.threshold);
                        row.col(|ui| match r.ranking.as_ref().and_then(|rk| rk.regions.first()) {
                            Some(reg) => {
                                let text = format!(
                                    "{:.4} at cell {:?}{}{}",
                                    reg.score,
                                    reg.cell,
                                    if suggested { "  likely failure" } else { "" },
                                    if reg.ref_unsure() {
                                        "  REF unsure"
                                    } else if reg.explained_by_error() {
                                        "  within error bars"
                                    } else {
                                        ""
                                    }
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
                                ui.label(format!("needs {r_label} and OURS"));
                            }
                        });
                        let frame_colour = match entry.flag {
                            Flag::Failure => egui::Color32::from_rgb(230, 60, 60),
                            Flag::NeedsALook => egui::Color32::from_rgb(255, 160, 40),
                            Flag::Ok => egui::Color32::from_rgb(80, 180, 90),
                            Flag::Unchecked => egui::Color32::TRANSPARENT,
                        };
                        let textures = self.textures.get(k).and_then(Option::as_ref);
                        row.col(|ui| {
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
                        });
                        row.col(|ui| {
                            if let Some(heat) = textures.and_then(|t| t.1.as_ref()) {
                                ui.image((heat.id(), egui::vec2(44.0, 44.0)))
                                    .on_hover_text("departure + miss per pixel (bright = twice the threshold)");
                            }
                        });
                        let mut flag = entry.flag;
                        row.col(|ui| {
                            egui::ComboBox::from_id_salt(("flag", k))
                                .selected_text(flag.label())
                                .width(84.0)
                                .show_ui(ui, |ui| {
                                    for f in Flag::ALL {
                                        ui.selectable_value(&mut flag, f, f.label());
                                    }
                                })
                                .response
                                .accessible_name(format!("flag of {}", m.id));
                        });
                        if flag != entry.flag {
                            flag_changes.push((m.id.clone(), flag));
                        }
                        let id = m.id.clone();
                        row.col(|ui| {
                            let note = &mut self.triage.materials.entry(id).or_default().note;
                            let edit = ui.add(
                                egui::TextEdit::singleline(note)
                                    .hint_text("note")
                                    .desired_width(ui.available_width()),
                            );
                            notes_changed |= edit.lost_focus();
                        });
                        row.col(|ui| {
                            ui.vertical(|ui| {
                            if ui.small_button("Open").clicked() {
                                open = Some((k, None));
                            }
                            let region = r.ranking.as_ref().and_then(|rk| rk.regions.first()).map(|reg| reg.rect);
                            if ui
                                .add_enabled(region.is_some(), egui::Button::new("Worst region").small())
                                .on_hover_text("Open in the compare view zoomed to the worst region")
                                .clicked()
                            {
                                open = Some((k, region));
                            }
                            });
                        });
                    });
                }
            });
        (open, flag_changes, notes_changed)
    }

    pub(in crate::ui::app) fn export_csv(&mut self, ctx: &egui::Context, cx: &SetContext) {
        let Some(dir) = self.export_folder() else {
            return;
        };
        let order = self.order(cx.materials.len());
        let rows: Vec<(&MaterialReport, Option<f64>)> = order
            .iter()
            .filter_map(|&k| self.results[k].as_ref())
            .map(|r| (&r.report, r.ranking.as_ref().map(Ranking::score)))
            .collect();
        let csv = self.triage.to_csv(&rows);
        let path = dir.join("triage.csv");
        self.message = None;
        self.export_job = Some(Job::spawn(
            ctx,
            "csv-export",
            "Exporting triage.csv",
            cx.list,
            move |_| {
                write_export(&[(path.clone(), csv.into_bytes())])?;
                Ok(vec![path])
            },
        ));
    }

    /// The folder exports go to: the one typed or picked, else the set
    /// folder; `None` (with a message) where there is neither.
    fn export_folder(&mut self) -> Option<PathBuf> {
        let typed = self.export_dir.trim();
        if !typed.is_empty() {
            return Some(PathBuf::from(typed));
        }
        let dir = self.triage_dir.clone();
        if dir.is_none() {
            self.message =
                Some("Export needs a single test-set folder, or a folder in \"Export to\".".into());
        }
        dir
    }

    /// "Export to": the folder field (empty: the set folder) and its dialog.
    pub(in crate::ui::app) fn export_folder_ui(&mut self, ui: &mut egui::Ui) {
        ui.label("Export to");
        ui.add(
            egui::TextEdit::singleline(&mut self.export_dir)
                .hint_text("the set folder")
                .desired_width(180.0),
        )
        .on_hover_text(
            "The folder the CSV and figures go to (empty: the set folder); it must exist",
        )
        .accessible_name("Export folder");
        self.export_dialog.poll(&mut self.export_dir);
        self.export_dialog.button(
            ui,
            "Pick the export folder in the system's dialog (where there is one)",
        );
    }

    /// The set's report as the table orders it (the evaluated materials).
    fn report(
        &self,
        cx: &SetContext,
        dir: &std::path::Path,
    ) -> (crate::eval::Report, Vec<Vec<(String, egui::ColorImage)>>) {
        let order = self.order(cx.materials.len());
        let done: Vec<&super::SetResult> = order
            .iter()
            .filter_map(|&k| self.results.get(k).and_then(Option::as_ref))
            .collect();
        let report = crate::eval::Report {
            format: crate::eval::REPORT_FORMAT.into(),
            version: crate::eval::REPORT_VERSION,
            set: dir.display().to_string(),
            fits: crate::eval::FitRoles {
                reference: self.reference_role.clone(),
                learned: self.learned_role().to_string(),
            },
            materials: done.iter().map(|r| r.report.clone()).collect(),
        };
        let crops = done.iter().map(|r| r.thumbs.clone()).collect();
        (report, crops)
    }

    /// Writes Figures 2 and 3 (SVG and PNG) into the set folder on a worker
    /// thread, by the output rules (an earlier export of ours is replaced,
    /// anyone else's file never).
    pub(in crate::ui::app) fn export_figures(&mut self, ctx: &egui::Context, cx: &SetContext) {
        use crate::figures::{FigureFormat, figure2, figure3};
        let Some(dir) = self.export_folder() else {
            return;
        };
        let set_dir = self.triage_dir.clone().unwrap_or_else(|| dir.clone());
        let (report, crops) = self.report(cx, &set_dir);
        if report.materials.is_empty() {
            self.message = Some("Nothing to export yet: no material is evaluated.".into());
            return;
        }
        self.message = None;
        let held_out = self.figure.held_out_series;
        self.export_job = Some(Job::spawn(
            ctx,
            "figure-export",
            "Exporting Figures 2 and 3",
            cx.list,
            move |h| {
                let mut files = Vec::new();
                for f in FigureFormat::ALL {
                    let ext = f.extension();
                    h.progress(files.len() as f32 / 4.0, format!("Figure 2 ({ext})"));
                    files.push((
                        dir.join(format!("figure2.{ext}")),
                        figure2(&report, f, held_out),
                    ));
                    h.progress(files.len() as f32 / 4.0, format!("Figure 3 ({ext})"));
                    files.push((
                        dir.join(format!("figure3.{ext}")),
                        figure3(&report, &crops, f),
                    ));
                }
                let paths: Vec<PathBuf> = files.iter().map(|f| f.0.clone()).collect();
                write_export(&files)?;
                Ok(paths)
            },
        ));
    }

    /// Takes the export's result once it is done.
    pub(in crate::ui::app) fn poll_export(&mut self) {
        if let Some(j) = &mut self.export_job
            && let Some(r) = j.poll()
        {
            self.export_job = None;
            self.message = Some(match r {
                Ok(paths) => format!(
                    "Wrote {}",
                    paths
                        .iter()
                        .map(|p| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                Err(e) => format!("Could not export the figures: {e}"),
            });
        }
    }
}

/// Writes exported files (on the export's worker) by the output rules: an
/// earlier export of ours is replaced, anyone else's file never; the folder
/// must exist.
fn write_export(files: &[(PathBuf, Vec<u8>)]) -> Result<(), String> {
    let Some((first, _)) = files.first() else {
        return Ok(());
    };
    if let Some(dir) = first.parent().filter(|d| !d.is_dir()) {
        return Err(format!("{}: no such folder to export into", dir.display()));
    }
    crate::io::output::prepare(
        first,
        crate::io::output::OutputKind::Report,
        &crate::io::output::OutputOptions::replace_own(),
    )
    .and_then(|p| p.write_files(files))
    .map_err(|e| e.to_string())
}
