//! The material's saved regions (the set's `regions.json`), read on a worker
//! when a material opens and after each save, listed in the view's controls;
//! choosing one draws it (refused, with the sizes, where it was drawn on a
//! material of another size). A damaged file is shown as its error.

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::metrics::regions_file::{Regions, SavedRegion};

/// A material's saved regions and the entries that could not be read, or the
/// file's error.
type Listing = Result<(Vec<SavedRegion>, Vec<String>), String>;

/// What a listing was read for: the material folder and the saves so far.
type ListingKey = (std::path::PathBuf, u64);

/// The saved regions of the material shown.
#[derive(Default)]
pub(in crate::ui::app) struct SavedRegions {
    listing: Option<(ListingKey, Listing)>,
    job: Option<(ListingKey, Job<Listing>)>,
}

impl SavedRegions {
    /// Its job, for the window's registry.
    pub(in crate::ui::app) fn job(&self) -> Option<&dyn crate::ui::jobs::RunningJob> {
        self.job
            .as_ref()
            .map(|(_, j)| j as &dyn crate::ui::jobs::RunningJob)
    }
}

impl MaterialView {
    /// "Saved regions": the material's saved regions to draw again.
    pub(in crate::ui::app) fn saved_regions_ui(&mut self, cx: &ViewContext, ui: &mut egui::Ui) {
        let loaded = cx.loaded;
        let dir = loaded.material.files.dir.clone();
        let size = [loaded.material.width, loaded.material.height];
        let key: ListingKey = (dir.clone(), self.region.saves);
        let s = &mut self.saved_regions;
        if let Some((k, job)) = &mut s.job
            && let Some(done) = job.poll()
        {
            let k = k.clone();
            s.job = None;
            if let Ok(listing) = done {
                s.listing = Some((k, listing));
            }
        }
        let current = s.listing.as_ref().is_some_and(|(k, _)| *k == key);
        if !current && s.job.as_ref().is_none_or(|(k, _)| *k != key) {
            let set = dir.parent().unwrap_or(&dir).to_path_buf();
            let name = dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            s.job = Some((
                key.clone(),
                Job::spawn(
                    ui.ctx(),
                    "regions",
                    "Reading the saved regions".to_string(),
                    cx.generation,
                    move |_| {
                        Ok(Regions::load(&set)
                            .map(|r| r.of(&name))
                            .map_err(|e| e.to_string()))
                    },
                ),
            ));
        }
        if let Some(m) = self.region.refusal() {
            ui.colored_label(ui.visuals().error_fg_color, m);
        }
        let s = &self.saved_regions;
        let Some((k, listing)) = &s.listing else {
            return;
        };
        if k.0 != key.0 {
            return;
        }
        let mut chosen = None;
        match listing {
            Err(e) => {
                ui.colored_label(ui.visuals().error_fg_color, e)
                    .on_hover_text("The file is left as it is; no region is saved over it");
            }
            Ok((regions, problems)) if !regions.is_empty() || !problems.is_empty() => {
                egui::ComboBox::from_id_salt("saved regions")
                    .selected_text(format!("{} saved", regions.len()))
                    .show_ui(ui, |ui| {
                        for r in regions {
                            let text = format!(
                                "{}  ({}, {}, {} x {} px)",
                                r.name, r.rect.x, r.rect.y, r.rect.w, r.rect.h
                            );
                            if ui.selectable_label(false, text).clicked() {
                                chosen = Some(r.clone());
                            }
                        }
                        for p in problems {
                            ui.colored_label(ui.visuals().warn_fg_color, p);
                        }
                    })
                    .response
                    .accessible_name("Saved regions");
            }
            Ok(_) => {}
        }
        if let Some(r) = chosen {
            if r.material_size == size {
                self.region.open(r.rect, &r.name);
            } else {
                self.region.clear();
                self.region.open_refused(format!(
                    "region {:?} was drawn on a {} x {} px material; this one is {} x {} px",
                    r.name, r.material_size[0], r.material_size[1], size[0], size[1]
                ));
            }
        }
    }
}
