//! The maps tab: every parameter map of the fits, side by side.

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::ui::maps_view::colour_bar_ui;

/// The maps tab: its images' job, what they were drawn for, and the
/// textures on screen.
#[derive(Default)]
pub(in crate::ui::app) struct MapsTab {
    pub(in crate::ui::app) job: Option<Job<crate::ui::app::MapImages>>,
    /// (fits version, the difference's pair) the textures show.
    pub(in crate::ui::app) key: Option<(u64, (usize, usize))>,
    pub(in crate::ui::app) textures: Vec<crate::ui::app::MapTextures>,
}

impl MaterialView {
    /// The maps tab: every map of every fit, and the difference of a pair.
    pub(in crate::ui::app) fn maps_ui(&mut self, cx: &ViewContext, ui: &mut egui::Ui) {
        let slots = cx.slots.clone();
        if slots.is_empty() {
            ui.label("This material has no fit yet: run a fit to see its maps.");
            return;
        }
        self.renderer_export_ui(cx, ui);
        ui.separator();
        let n = slots.len();
        self.maps_pair = (self.maps_pair.0.min(n - 1), self.maps_pair.1.min(n - 1));
        ui.horizontal(|ui| {
            ui.label("Difference of");
            for (id, side) in [
                ("first fit of the difference", &mut self.maps_pair.0),
                ("second fit of the difference", &mut self.maps_pair.1),
            ] {
                egui::ComboBox::from_id_salt(id)
                    .selected_text(fit_title(&slots[*side].0))
                    .show_ui(ui, |ui| {
                        for (k, (name, _)) in slots.iter().enumerate() {
                            ui.selectable_value(side, k, fit_title(name));
                        }
                    })
                    .response
                    .accessible_name(id);
            }
        });
        let key = (cx.fits_version, self.maps_pair);
        if self.maps.key != Some(key) {
            self.maps.key = Some(key);
            if let Some(j) = self.maps.job.take() {
                j.cancel();
            }
            let pair = self.maps_pair;
            let fits: Vec<Arc<SvbrdfMaps>> = slots.iter().map(|(_, m)| m.clone()).collect();
            self.maps.job = Some(Job::spawn(
                ui.ctx(),
                "maps-images",
                "Drawing the maps",
                cx.fits_version,
                move |h| {
                    let mut out = Vec::new();
                    for (k, kind) in MapKind::ALL.into_iter().enumerate() {
                        if !h.progress(k as f32 / MapKind::ALL.len() as f32, kind.label()) {
                            return Err(crate::ui::jobs::JobError::Cancelled);
                        }
                        let per_fit = fits.iter().map(|m| map_image(m, kind)).collect();
                        let diff = (pair.0 != pair.1)
                            .then(|| difference_image(&fits[pair.0], &fits[pair.1], kind));
                        out.push((kind, per_fit, diff));
                    }
                    Ok(out)
                },
            ));
        }
        if self.maps.textures.is_empty() {
            ui.weak("Drawing the maps…");
            return;
        }
        let columns = self.maps.textures.first().map_or(0, |t| t.1.len()) + 1;
        let side = ((ui.available_width() - 140.0) / columns as f32 - 8.0).clamp(48.0, 256.0);
        let titles: Vec<String> = slots.iter().map(|(n, _)| fit_title(n)).collect();
        let pair = self.maps_pair;
        // Once, on the first frame the rows are drawn.
        let scroll_to = self.scroll_to_map.take();
        egui::ScrollArea::vertical().show(ui, |ui| {
            egui::Grid::new("maps grid")
                .spacing([8.0, 8.0])
                .show(ui, |ui| {
                    ui.label("");
                    for t in &titles {
                        ui.strong(t);
                    }
                    ui.strong(format!(
                        "|{} − {}|",
                        titles[pair.0.min(titles.len() - 1)],
                        titles[pair.1.min(titles.len() - 1)]
                    ));
                    ui.end_row();
                    for (kind, per_fit, diff) in &self.maps.textures {
                        ui.vertical(|ui| {
                            ui.set_max_width(132.0);
                            let label = ui.strong(kind.label());
                            if scroll_to == Some(*kind) {
                                label.scroll_to_me(Some(egui::Align::TOP));
                            }
                            ui.small(kind.legend());
                            if let Some(bar) = kind.colour_bar() {
                                colour_bar_ui(ui, &bar, 128.0);
                            }
                        });
                        // The pixel under the cursor of an image of size `t`.
                        let pixel_under = |r: &egui::Response, t: &egui::TextureHandle| {
                            let p = r.hover_pos()?;
                            let f = (p - r.rect.min) / r.rect.size();
                            let (w, h) = (t.size()[0], t.size()[1]);
                            let (c, row) = ((f.x * w as f32) as usize, (f.y * h as f32) as usize);
                            (c < w && row < h).then_some(row * w + c)
                        };
                        for (k, t) in per_fit.iter().enumerate() {
                            let aspect = t.size()[1] as f32 / t.size()[0] as f32;
                            let r = ui.image((t.id(), egui::vec2(side, side * aspect)));
                            if let (Some(i), Some((_, m))) = (pixel_under(&r, t), slots.get(k)) {
                                r.on_hover_text(kind.value_text(m, i));
                            }
                        }
                        if let Some((t, mean)) = diff {
                            let aspect = t.size()[1] as f32 / t.size()[0] as f32;
                            let (scale, unit) = kind.difference_scale();
                            ui.vertical(|ui| {
                                let r = ui.image((t.id(), egui::vec2(side, side * aspect)));
                                if let (Some(i), Some((_, a)), Some((_, b))) =
                                    (pixel_under(&r, t), slots.get(pair.0), slots.get(pair.1))
                                {
                                    let d = if a.is_valid(i) && b.is_valid(i) {
                                        kind.difference(a, b, i)
                                    } else {
                                        f32::NAN
                                    };
                                    r.on_hover_text(if d.is_finite() {
                                        format!("{d:.4} {unit}")
                                    } else {
                                        "no difference here".to_string()
                                    });
                                }
                                colour_bar_ui(ui, &kind.difference_bar(), side);
                                ui.small(format!("mean {mean:.4} {unit}; bright = {scale} {unit}"));
                            });
                        } else {
                            ui.small("choose two different fits");
                        }
                        ui.end_row();
                    }
                });
        });
    }
}

impl InspectorApp {
    /// How many map rows the maps tab has ready.
    #[must_use]
    pub fn maps_shown(&self) -> usize {
        self.view.maps.textures.len()
    }
}

impl MapsTab {
    /// Takes the maps job's images as textures when it ends, if they are of
    /// the fits shown now (`fits_version`); a stale result is dropped.
    pub(in crate::ui::app) fn poll(&mut self, ctx: &egui::Context, fits_version: u64) {
        let Some(j) = &mut self.job else {
            return;
        };
        let Some(r) = j.poll() else {
            return;
        };
        let current = j.generation == fits_version;
        self.job = None;
        if current && let Ok(images) = r {
            let tex = |name: String, img: egui::ColorImage| {
                ctx.load_texture(name, img, egui::TextureOptions::NEAREST)
            };
            self.textures = images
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
