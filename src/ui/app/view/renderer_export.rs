//! "Export for renderers" in the maps tab (docs/export.md): a fit of the
//! material shown, a format and a folder (typed, or picked in the system's
//! dialog where there is one); the export runs on a worker with progress and
//! cancel, by the output rules (our own earlier export there is replaced,
//! nothing else), and its conversion error is shown when it is done.

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::export::{ExportOptions, ExportReport, Format};

/// The export row's state.
pub(in crate::ui::app) struct RendererExport {
    /// The fit slot exported.
    fit: usize,
    format: Format,
    /// The folder typed or picked; empty: the default beside the material.
    folder: String,
    dialog: crate::ui::folder_dialog::FolderDialog,
    job: Option<Job<ExportReport>>,
    /// The last export's outcome, in words (Ok) or its error.
    outcome: Option<Result<String, String>>,
}

impl Default for RendererExport {
    fn default() -> Self {
        Self {
            fit: 0,
            format: Format::Gltf,
            folder: String::new(),
            dialog: crate::ui::folder_dialog::FolderDialog::default(),
            job: None,
            outcome: None,
        }
    }
}

impl RendererExport {
    /// Its job, for the window's registry.
    pub(in crate::ui::app) fn job(&self) -> Option<&dyn crate::ui::jobs::RunningJob> {
        self.job
            .as_ref()
            .map(|j| j as &dyn crate::ui::jobs::RunningJob)
    }

    /// Takes a finished export's result.
    pub(in crate::ui::app) fn poll(&mut self) {
        if let Some(j) = &mut self.job
            && let Some(r) = j.poll()
        {
            self.job = None;
            self.outcome = match r {
                Ok(report) => Some(Ok(summary(&report))),
                Err(e) => e.shown().map(|s| Err(s.to_string())),
            };
        }
    }
}

/// What a finished export says.
#[must_use]
pub fn summary(r: &ExportReport) -> String {
    let e = &r.error;
    let relative = e.relative.map_or_else(String::new, |x| {
        format!(" ({x:.2} x the fit's own error against the measurement)")
    });
    let invalid = if r.invalid > 0 {
        format!("; {} invalid pixels exported neutral", r.invalid)
    } else {
        String::new()
    };
    let bytes: usize = r.files.iter().map(|(_, b)| b).sum();
    format!(
        "Exported to {}: MAD glTF vs Ward {:.4}{relative}{invalid}; {} files, {:.1} MB",
        r.folder.display(),
        e.mad_gltf_ward,
        r.files.len(),
        bytes as f64 / 1e6
    )
}

impl MaterialView {
    /// The maps tab's "Export for renderers" row.
    pub(in crate::ui::app) fn renderer_export_ui(&mut self, cx: &ViewContext, ui: &mut egui::Ui) {
        let loaded = cx.loaded;
        let slots = cx.slots.clone();
        if slots.is_empty() {
            return;
        }
        let dir = loaded.material.files.dir.clone();
        let x = &mut self.renderer_export;
        x.poll();
        x.fit = x.fit.min(slots.len() - 1);
        x.dialog.poll(&mut x.folder);
        let material_name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let fit_name = slots[x.fit].0.clone();
        let default_folder = dir.parent().unwrap_or(&dir).join(format!(
            "{material_name}-{}-{}",
            fit_name.trim_end_matches(".axf"),
            x.format.name()
        ));
        let mut start = false;
        ui.horizontal_wrapped(|ui| {
            ui.label("Export for renderers:")
                .on_hover_text("The fit converted to glTF's GGX material and written as glTF 2.0, MaterialX or USD with its conversion error and provenance (docs/export.md)");
            egui::ComboBox::from_id_salt("export fit")
                .selected_text(fit_title(&fit_name))
                .show_ui(ui, |ui| {
                    for (k, (name, _)) in slots.iter().enumerate() {
                        ui.selectable_value(&mut x.fit, k, fit_title(name));
                    }
                })
                .response
                .accessible_name("Fit to export");
            egui::ComboBox::from_id_salt("export format")
                .selected_text(x.format.name())
                .show_ui(ui, |ui| {
                    for f in Format::ALL {
                        ui.selectable_value(&mut x.format, f, f.name());
                    }
                })
                .response
                .accessible_name("Export format");
            ui.add(
                egui::TextEdit::singleline(&mut x.folder)
                    .hint_text(default_folder.display().to_string())
                    .desired_width(260.0),
            )
            .on_hover_text("The export folder: new, or an earlier export of this program (replaced)")
            .accessible_name("Renderer export folder");
            x.dialog
                .button(ui, "Pick the folder in the system's dialog (where there is one)");
            start = ui
                .add_enabled(x.job.is_none(), egui::Button::new("Export"))
                .on_hover_text("Convert and write on a worker; Cancel in the status bar stops it")
                .clicked();
        });
        match &x.outcome {
            Some(Ok(s)) => {
                ui.label(s);
            }
            Some(Err(e)) => {
                ui.colored_label(ui.visuals().error_fg_color, format!("Export failed: {e}"));
            }
            None => {}
        }
        if start {
            let out = if x.folder.trim().is_empty() {
                default_folder
            } else {
                std::path::PathBuf::from(x.folder.trim())
            };
            let opts = ExportOptions {
                format: x.format,
                material: Some(dir.clone()),
                refine: true,
                measured: true,
                output: crate::io::output::OutputOptions::replace_own(),
            };
            x.outcome = None;
            x.job = Some(Job::spawn(
                ui.ctx(),
                "renderer-export",
                format!("Exporting {} as {}", fit_title(&fit_name), x.format.name()),
                cx.generation,
                move |h| {
                    let fit = crate::io::fits::fit_path(&dir, &fit_name);
                    crate::export::export_fit(&fit, &out, &opts, &|f| h.progress(f, "converting"))
                        .map_err(|e| match e {
                            crate::io::error::FormatError::Cancelled { .. } => {
                                crate::ui::jobs::JobError::Cancelled
                            }
                            e => crate::ui::jobs::JobError::Failed(e.to_string()),
                        })
                },
            ));
        }
    }
}

impl InspectorApp {
    /// The last export for renderers' outcome: what it wrote, or its error.
    #[must_use]
    pub fn renderer_export_outcome(&self) -> Option<Result<String, String>> {
        self.view.renderer_export.outcome.clone()
    }
}
