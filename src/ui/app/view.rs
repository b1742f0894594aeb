//! The material view's tabs: compare and errors (GPU panels with one zoom and
//! pan, read-outs, free light, wipe, heat maps), the pixel probe and the maps.

use super::{InspectorApp, MaterialNumbers, PanelInfo, Source, Tab, Wipe};
use crate::gpu::{self, PanelSpec, Show, Tone};
use crate::model::SvbrdfMaps;
use crate::model::{FreeLight, Lighting};
use crate::rerender::{MeasuredImage, Stack};
use crate::ui::compare::{self, ViewState};
use crate::ui::jobs::Job;
use crate::ui::maps_view::{MapKind, difference_image, map_image};
use crate::ui::panel_callback::PanelCallback;
use eframe::egui_wgpu;
use std::sync::Arc;

/// The panel title of a fit folder name.
#[must_use]
pub fn fit_title(name: &str) -> String {
    match name {
        "reference" => "REF".into(),
        "reference (fitting)" => "REF (fitting)".into(),
        "learned" => "OURS".into(),
        crate::learned::NETWORK_FIT => "OURS (network)".into(),
        "ground-truth" => "GT".into(),
        other if other.ends_with("_svfresnel.axf") => "REF (AxF)".into(),
        other => other.into(),
    }
}

fn slot_rank(name: &str) -> usize {
    match name {
        "reference" | "reference (fitting)" => 0,
        n if n.ends_with("_svfresnel.axf") => 0,
        "learned" | crate::learned::NETWORK_FIT => 1,
        "ground-truth" => 2,
        _ => 3,
    }
}

/// The observation in `obs` from the camera of `camera_mm` whose LED is nearest
/// to the direction of `light_mm` (both seen from the sample centre): index and
/// angle in degrees. Pan observations only.
#[must_use]
pub fn nearest_observation(
    obs: &[MeasuredImage],
    camera_mm: crate::model::Vec3,
    light_mm: crate::model::Vec3,
) -> Option<(usize, f32)> {
    let dir = light_mm.normalize();
    obs.iter()
        .enumerate()
        .filter(|(_, o)| {
            o.stack == Stack::Pan && (o.geometry.camera_mm - camera_mm).length() < 1e-3
        })
        .map(|(k, MeasuredImage { geometry: o, .. })| {
            (
                k,
                o.led_mm
                    .normalize()
                    .dot(dir)
                    .clamp(-1.0, 1.0)
                    .acos()
                    .to_degrees(),
            )
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

impl InspectorApp {
    /// The fits panels can show, in display order (REF, OURS, GT, others):
    /// (folder name, maps). A running reference fit shows as its partial maps.
    #[must_use]
    pub fn fit_slots(&self) -> Vec<(String, Arc<SvbrdfMaps>)> {
        let Some(loaded) = &self.loaded else {
            return Vec::new();
        };
        let mut out: Vec<(String, Arc<SvbrdfMaps>)> = loaded
            .fits
            .iter()
            .filter_map(|(n, r)| r.as_ref().ok().map(|m| (n.clone(), m.clone())))
            .collect();
        if let Some((generation, partial)) = &self.partial
            && *generation == self.generation
        {
            out.retain(|(n, _)| n != "reference");
            out.push(("reference (fitting)".to_string(), partial.clone()));
        }
        out.sort_by_key(|(n, _)| slot_rank(n));
        out
    }

    /// The observation whose measurement MEAS shows: the chosen one, or under
    /// the free light the nearest LED of the same camera. With its angle to the
    /// free light.
    fn shown_observation(&self, obs: &[MeasuredImage]) -> Option<(usize, Option<f32>)> {
        let chosen = obs.get(self.observation)?;
        if !self.free_light {
            return Some((self.observation, None));
        }
        nearest_observation(obs, chosen.geometry.camera_mm, self.light.light_mm())
            .map(|(k, a)| (k, Some(a)))
    }

    /// The free light of the panels: [`crate::rerender::free_light`] with the
    /// chosen observation on screen.
    #[must_use]
    pub fn free_light_geometry(&self, obs: &[MeasuredImage]) -> FreeLight {
        crate::rerender::free_light(obs, self.observation, self.light.light_mm())
    }

    /// Uploads what changed to the GPU renderer kept in egui's callback
    /// resources: the material, its fits and the measured image shown.
    fn sync_gpu(
        &mut self,
        rs: &egui_wgpu::RenderState,
        slots: &[(String, Arc<SvbrdfMaps>)],
        obs: &[MeasuredImage],
        shown: usize,
    ) -> Result<(), String> {
        let Some(loaded) = &self.loaded else {
            return Ok(());
        };
        let m = &loaded.material;
        let mut guard = rs.renderer.write();
        let resources = &mut guard.callback_resources;
        if resources.get::<gpu::Renderer>().is_none() {
            resources.insert(gpu::Renderer::new(&rs.device, &rs.queue, rs.target_format));
        }
        let r = resources
            .get_mut::<gpu::Renderer>()
            .expect("inserted above");
        if r.key.map(|k| k.0) != Some(self.generation) {
            r.set_material(&rs.device, &rs.queue, m.width, m.height, &m.xyz_mm)
                .map_err(|e| e.to_string())?;
        }
        let key = (self.generation, self.fits_version);
        if r.key != Some(key) {
            let maps: Vec<&SvbrdfMaps> = slots.iter().map(|(_, m)| m.as_ref()).collect();
            r.set_fits(&rs.device, &rs.queue, &maps)
                .map_err(|e| e.to_string())?;
            r.key = Some(key);
        }
        let meas_key = (self.generation, shown);
        if self.meas_cache.as_ref().map(|c| c.0) != Some(meas_key) {
            let mut values = vec![0.0; m.width * m.height];
            if let Some(image) = obs.get(shown) {
                image.values_into(m, &mut values);
            }
            self.meas_cache = Some((meas_key, values));
        }
        if r.measured_key != Some(meas_key)
            && let Some((_, values)) = &self.meas_cache
        {
            r.set_measured(&rs.queue, values)
                .map_err(|e| e.to_string())?;
            r.measured_key = Some(meas_key);
        }
        Ok(())
    }

    /// The compare and errors tabs.
    pub(super) fn panels_ui(&mut self, ui: &mut egui::Ui, rs: Option<&egui_wgpu::RenderState>) {
        let Some(loaded) = &self.loaded else { return };
        let material = loaded.material.clone();
        let obs = loaded.observations.clone();
        let slots = self.fit_slots();
        let count = obs.len();
        self.observation = self.observation.min(count.saturating_sub(1));
        let errors = self.tab == Tab::Errors;
        // Heat maps against the measurement need its geometry.
        let free = self.free_light && !errors;
        self.geometry_ui(ui, &obs, errors);
        self.display_ui(ui, &slots, errors);
        let Some((shown, angle)) = self.shown_observation(&obs) else {
            ui.label("This material has no point-lit observation.");
            return;
        };
        let Some(rs) = rs else {
            ui.colored_label(
                ui.visuals().error_fg_color,
                "The GPU renderer needs the wgpu backend; no re-rendering.",
            );
            return;
        };
        if let Err(e) = self.sync_gpu(rs, &slots, &obs, shown) {
            self.gpu_error = Some(e);
        }
        if let Some(e) = &self.gpu_error {
            ui.colored_label(ui.visuals().error_fg_color, format!("GPU renderer: {e}"));
            return;
        }
        let lighting = if free {
            Lighting::Free(self.free_light_geometry(&obs))
        } else {
            Lighting::Observation(obs[self.observation].geometry)
        };
        let meas_title = match angle {
            Some(a) if free => format!("MEAS (nearest LED, {a:.0}° away)"),
            _ => "MEAS".to_string(),
        };
        let title_of = |s: Source| match s {
            Source::Measured => meas_title.clone(),
            Source::Fit(k) => fit_title(&slots[k].0),
            Source::ErrorMeasured(k) => format!("|{} − MEAS|", fit_title(&slots[k].0)),
            Source::ErrorFits(a, b) => {
                format!("|{} − {}|", fit_title(&slots[a].0), fit_title(&slots[b].0))
            }
        };
        // The panels: (title, left, right, wipe).
        let mut defs: Vec<(String, Source, Source, Option<f32>)> = Vec::new();
        if errors {
            for k in 0..slots.len() {
                let s = Source::ErrorMeasured(k);
                defs.push((title_of(s), s, s, None));
            }
            let find = |n: &str| slots.iter().position(|(s, _)| s == n);
            let reference = find("reference").or_else(|| find("reference (fitting)"));
            if let (Some(l), Some(r)) = (find("learned"), reference) {
                let s = Source::ErrorFits(l, r);
                defs.push((title_of(s), s, s, None));
            }
        } else if let Some(w) = self
            .wipe
            .filter(|w| valid_source(w.left, slots.len()) && valid_source(w.right, slots.len()))
        {
            defs.push((
                format!("{}  |  {}", title_of(w.left), title_of(w.right)),
                w.left,
                w.right,
                Some(w.position),
            ));
        } else {
            defs.push((
                title_of(Source::Measured),
                Source::Measured,
                Source::Measured,
                None,
            ));
            for k in 0..slots.len() {
                defs.push((
                    title_of(Source::Fit(k)),
                    Source::Fit(k),
                    Source::Fit(k),
                    None,
                ));
            }
        }
        let (w, h) = (material.width, material.height);
        let n = defs.len().max(1) as f32;
        let avail = ui.available_size();
        let gap = 8.0;
        let pw = ((avail.x - gap * (n - 1.0)) / n).max(48.0);
        let ph = (avail.y - 46.0)
            .min(pw * h as f32 / w as f32 * 1.0)
            .max(48.0);
        let view = gpu::view_rect((pw, ph), w, h, self.view.centre, self.view.zoom);
        let mut drawn = Vec::with_capacity(defs.len());
        let mut interaction: Option<(egui::Response, egui::Rect)> = None;
        let mut hover = None;
        ui.horizontal_top(|ui| {
            for (index, (title, left, right, wipe)) in defs.iter().enumerate() {
                ui.vertical(|ui| {
                    ui.strong(title);
                    let (rect, response) =
                        ui.allocate_exact_size(egui::vec2(pw, ph), egui::Sense::click_and_drag());
                    let (ls, rs_, fit_a, fit_b) = resolve(*left, *right);
                    let spec = PanelSpec {
                        left: ls,
                        right: rs_,
                        wipe: *wipe,
                        lighting,
                        exposure_stops: self.exposure,
                        tone: self.tone,
                        error: self.error_measure,
                        error_scale: self.error_scale,
                        view,
                    };
                    ui.painter().add(egui_wgpu::Callback::new_paint_callback(
                        rect,
                        PanelCallback {
                            index,
                            spec,
                            fit_a,
                            fit_b,
                        },
                    ));
                    if let Some(p) = response.hover_pos() {
                        let frag = ((p.x - rect.left()) / pw, (p.y - rect.top()) / ph);
                        hover = gpu::pixel_at(view, frag, w, h);
                    }
                    let readout = self.hover.map_or_else(String::new, |(c, r)| {
                        let side = if wipe.is_some() { *right } else { *left };
                        self.readout(side, &slots, &material.xyz_mm, lighting, c, r)
                    });
                    ui.small(readout);
                    if response.hovered() || response.dragged() || response.clicked() {
                        interaction = Some((response, rect));
                    }
                    drawn.push(PanelInfo {
                        title: title.clone(),
                        rect,
                    });
                });
            }
        });
        self.panels = drawn;
        self.hover = hover;
        if let Some((response, rect)) = interaction {
            self.interact(ui, &response, rect, view, &material, &slots);
        }
        if ui.input(|i| i.key_pressed(egui::Key::ArrowRight)) {
            self.observation = (self.observation + 1).min(count.saturating_sub(1));
        }
        if ui.input(|i| i.key_pressed(egui::Key::ArrowLeft)) {
            self.observation = self.observation.saturating_sub(1);
        }
        if errors {
            self.numbers_ui(ui, &slots);
        }
        self.probe_window(ui.ctx());
    }

    /// Zoom, pan, light drag, wipe drag and probe clicks on a panel.
    fn interact(
        &mut self,
        ui: &egui::Ui,
        response: &egui::Response,
        rect: egui::Rect,
        view: [f32; 4],
        material: &crate::io::ubofab::Material,
        slots: &[(String, Arc<SvbrdfMaps>)],
    ) {
        let (w, h) = (material.width, material.height);
        let frag_of = |p: egui::Pos2| {
            (
                (p.x - rect.left()) / rect.width(),
                (p.y - rect.top()) / rect.height(),
            )
        };
        if response.hovered() {
            let (scroll, zoom) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            let factor = zoom * (scroll * 0.004).exp();
            if (factor - 1.0).abs() > 1e-4
                && let Some(p) = response.hover_pos()
            {
                self.view.zoom_about(view, frag_of(p), factor);
            }
        }
        if response.double_clicked() {
            self.view = ViewState::default();
        }
        let primary = response.dragged_by(egui::PointerButton::Primary);
        let other = response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle);
        let free = self.free_light && self.tab == Tab::Compare;
        if primary && let Some(p) = response.interact_pointer_pos() {
            let frag = frag_of(p);
            if let Some(wipe) = &mut self.wipe
                && self.tab == Tab::Compare
            {
                wipe.position = frag.0.clamp(0.0, 1.0);
            } else if free {
                self.light
                    .set_from_disc(2.0 * frag.0 - 1.0, 1.0 - 2.0 * frag.1);
            } else {
                self.view.pan(view, response.drag_delta(), rect.size());
            }
        } else if other {
            self.view.pan(view, response.drag_delta(), rect.size());
        }
        if response.clicked()
            && let Some(p) = response.interact_pointer_pos()
            && let Some((c, r)) = gpu::pixel_at(view, frag_of(p), w, h)
        {
            self.probe = crate::ui::probe::probe(
                material,
                &slots
                    .iter()
                    .map(|(n, m)| (fit_title(n), m.clone()))
                    .collect::<Vec<_>>(),
                c,
                r,
            );
        }
    }

    /// The value a panel side shows at pixel (c, r), as text.
    fn readout(
        &self,
        side: Source,
        slots: &[(String, Arc<SvbrdfMaps>)],
        xyz_mm: &[crate::model::Vec3],
        lighting: Lighting,
        c: usize,
        r: usize,
    ) -> String {
        let Some(loaded) = &self.loaded else {
            return String::new();
        };
        let w = loaded.material.width;
        let i = r * w + c;
        let meas = self
            .meas_cache
            .as_ref()
            .and_then(|(_, v)| v.get(i).copied())
            .filter(|v| *v >= 0.0);
        let predict = |k: usize| -> Option<[f32; 3]> {
            let maps = &slots.get(k)?.1;
            if !maps.is_valid(i) {
                return None;
            }
            let s = maps.surface(i);
            Some(match lighting {
                Lighting::Observation(o) => [o.predict(&s, xyz_mm[i]); 3],
                Lighting::Free(f) => s.point_light_radiance(
                    xyz_mm[i],
                    f.light_mm,
                    (f.camera_mm - xyz_mm[i]).normalize(),
                    f.reference_distance_mm,
                ),
            })
        };
        let value = |v: Option<[f32; 3]>, grey: bool| match v {
            None => "invalid".to_string(),
            Some(v) if grey => format!("{:.4}", v[0]),
            Some(v) => format!("{:.4} {:.4} {:.4}", v[0], v[1], v[2]),
        };
        let grey = matches!(lighting, Lighting::Observation(_));
        let text = match side {
            Source::Measured => meas.map_or("masked".to_string(), |m| format!("{m:.4}")),
            Source::Fit(k) => value(predict(k), grey),
            Source::ErrorMeasured(k) => match (predict(k), meas) {
                (Some(p), Some(m)) => format!("{:.4}", self.error_measure.of(p[0], m)),
                _ => "invalid".into(),
            },
            Source::ErrorFits(a, b) => match (predict(a), predict(b)) {
                (Some(p), Some(q)) => format!("{:.4}", self.error_measure.of(p[0], q[0])),
                _ => "invalid".into(),
            },
        };
        format!("({c}, {r}): {text}")
    }

    /// Observation or free light.
    fn geometry_ui(&mut self, ui: &mut egui::Ui, obs: &[MeasuredImage], errors: bool) {
        let count = obs.len();
        ui.horizontal(|ui| {
            if errors {
                ui.label("Geometry: measured observation (heat maps compare with it)");
            } else {
                ui.selectable_value(&mut self.free_light, false, "Observation");
                ui.selectable_value(&mut self.free_light, true, "Free light");
            }
            ui.separator();
            ui.label(if self.free_light && !errors {
                "Camera of"
            } else {
                "Observation"
            });
            if ui.button("< Prev").clicked() {
                self.observation = self.observation.saturating_sub(1);
            }
            let name = obs
                .get(self.observation)
                .map(|o| o.name.to_string())
                .unwrap_or_default();
            egui::ComboBox::from_id_salt("observation")
                .selected_text(name)
                .height(400.0)
                .show_ui(ui, |ui| {
                    for (k, o) in obs.iter().enumerate() {
                        ui.selectable_value(&mut self.observation, k, o.name.to_string());
                    }
                });
            if ui.button("Next >").clicked() {
                self.observation = (self.observation + 1).min(count.saturating_sub(1));
            }
            ui.label(format!("{} / {count}", self.observation + 1));
        });
        if self.free_light && !errors {
            ui.horizontal(|ui| {
                compare::hemisphere(ui, &mut self.light, 84.0);
                ui.vertical(|ui| {
                    ui.label(format!(
                        "light: theta {:.1}°, phi {:.1}°",
                        self.light.theta.to_degrees(),
                        self.light.phi.to_degrees()
                    ));
                    ui.add(
                        egui::Slider::new(&mut self.light.distance_mm, 100.0..=2000.0)
                            .logarithmic(true)
                            .text("distance (mm)"),
                    );
                    ui.small(format!(
                        "Radiance; irradiance 1 at {:.0} mm. Drag on an image to move the light, right-drag to pan.",
                        FreeLight::REFERENCE_DISTANCE_MM
                    ));
                });
            });
        }
    }

    /// Exposure, tone mapping, view, wipe or heat-map settings.
    fn display_ui(&mut self, ui: &mut egui::Ui, slots: &[(String, Arc<SvbrdfMaps>)], errors: bool) {
        ui.horizontal(|ui| {
            if errors {
                ui.label("Error");
                egui::ComboBox::from_id_salt("error measure")
                    .selected_text(match self.error_measure {
                        gpu::ErrorMeasure::Absolute => "absolute",
                        gpu::ErrorMeasure::Squared => "squared",
                        gpu::ErrorMeasure::Relative => "relative",
                    })
                    .show_ui(ui, |ui| {
                        ui.selectable_value(
                            &mut self.error_measure,
                            gpu::ErrorMeasure::Absolute,
                            "absolute",
                        );
                        ui.selectable_value(
                            &mut self.error_measure,
                            gpu::ErrorMeasure::Squared,
                            "squared",
                        );
                        ui.selectable_value(
                            &mut self.error_measure,
                            gpu::ErrorMeasure::Relative,
                            "relative",
                        );
                    });
                ui.add(
                    egui::Slider::new(&mut self.error_scale, 1e-4..=2.0)
                        .logarithmic(true)
                        .text("scale"),
                );
                compare::colour_bar(ui, self.error_scale, "");
            } else {
                ui.add(egui::Slider::new(&mut self.exposure, -8.0..=8.0).text("exposure (stops)"));
                egui::ComboBox::from_id_salt("tone")
                    .selected_text(match self.tone {
                        Tone::FalseColour => "false colour",
                        _ => "sRGB",
                    })
                    .show_ui(ui, |ui| {
                        ui.selectable_value(&mut self.tone, Tone::Srgb, "sRGB");
                        ui.selectable_value(&mut self.tone, Tone::FalseColour, "false colour");
                    });
                ui.separator();
                let mut on = self.wipe.is_some();
                if ui
                    .checkbox(&mut on, "Wipe")
                    .on_hover_text(
                        "Split one large panel between two sources; drag to move the line",
                    )
                    .changed()
                {
                    self.wipe = on.then_some(Wipe {
                        left: Source::Measured,
                        right: Source::Fit(0),
                        position: 0.5,
                    });
                }
                if let Some(w) = &mut self.wipe {
                    let names: Vec<(Source, String)> =
                        std::iter::once((Source::Measured, "MEAS".to_string()))
                            .chain(
                                slots
                                    .iter()
                                    .enumerate()
                                    .map(|(k, (n, _))| (Source::Fit(k), fit_title(n))),
                            )
                            .collect();
                    for (id, side) in [("wipe left", &mut w.left), ("wipe right", &mut w.right)] {
                        let current = names
                            .iter()
                            .find(|(s, _)| s == side)
                            .map(|(_, n)| n.clone())
                            .unwrap_or_default();
                        egui::ComboBox::from_id_salt(id)
                            .selected_text(current)
                            .show_ui(ui, |ui| {
                                for (s, n) in &names {
                                    ui.selectable_value(side, *s, n);
                                }
                            });
                    }
                }
            }
            ui.separator();
            if ui
                .button("Reset view")
                .on_hover_text("Fit the image (or double-click a panel); scroll to zoom")
                .clicked()
            {
                self.view = ViewState::default();
            }
            ui.label(format!("zoom {:.1}x", self.view.zoom));
        });
    }

    /// This material's SPEC 5 numbers (computed in the background).
    fn numbers_ui(&mut self, ui: &mut egui::Ui, slots: &[(String, Arc<SvbrdfMaps>)]) {
        if self.numbers.is_none() && self.numbers_job.is_none() {
            self.start_numbers(ui.ctx(), slots);
        }
        match &self.numbers {
            Some(n) if n.rows.is_empty() => {
                ui.label(&n.note);
            }
            Some(n) => {
                ui.label(format!(
                    "SPEC 5 over {} valid observations, normalised by the largest diffuse albedo of {}:",
                    n.observations,
                    fit_title(&n.reference)
                ));
                egui::Grid::new("numbers").striped(true).show(ui, |ui| {
                    ui.strong("pair");
                    ui.strong("MAD");
                    ui.strong("RMSE");
                    ui.end_row();
                    for (pair, mad, rmse) in &n.rows {
                        ui.label(pair);
                        ui.label(format!("{mad:.5}"));
                        ui.label(format!("{rmse:.5}"));
                        ui.end_row();
                    }
                });
            }
            None => {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label("computing this material's MAD and RMSE...");
                });
            }
        }
    }

    fn start_numbers(&mut self, ctx: &egui::Context, slots: &[(String, Arc<SvbrdfMaps>)]) {
        let Some(loaded) = &self.loaded else { return };
        let find = |n: &str| {
            slots
                .iter()
                .find(|(s, _)| s == n)
                .map(|(s, m)| (s.clone(), m.clone()))
        };
        let vendor = slots
            .iter()
            .find(|(s, _)| s.ends_with("_svfresnel.axf"))
            .map(|(s, m)| (s.clone(), m.clone()));
        let reference = find("reference")
            .or(vendor)
            .or_else(|| find("ground-truth"));
        let learned = find("learned");
        let Some((reference_name, reference)) = reference else {
            self.numbers = Some(MaterialNumbers {
                reference: "reference".into(),
                rows: Vec::new(),
                observations: 0,
                note: "No numbers: SPEC 5 normalises by the reference fit, and this material has neither a reference nor a ground-truth fit.".into(),
            });
            return;
        };
        let material = loaded.material.clone();
        self.numbers_job = Some(Job::spawn(
            ctx,
            "metrics",
            format!("Metrics of {}", material.info.name),
            self.generation,
            move |h| {
                let learned_maps = learned.as_ref().map(|(_, m)| m.as_ref());
                let cmp = crate::metrics::compare_stacks(
                    &material,
                    Some(&reference),
                    learned_maps,
                    &|f| h.progress(f, "comparing"),
                )
                .ok_or_else(|| "cancelled".to_string())?;
                let n = f64::from(reference.max_diffuse()).max(1e-6);
                let r = fit_title(&reference_name);
                let rows = crate::eval::pair_numbers(&cmp, n)
                    .into_iter()
                    .map(|(pair, mad, rmse)| {
                        let label = match pair {
                            "learned_reference" => format!("OURS vs {r}"),
                            "measured_reference" => format!("MEAS vs {r}"),
                            _ => "MEAS vs OURS".to_string(),
                        };
                        (label, mad, rmse)
                    })
                    .collect();
                Ok(MaterialNumbers {
                    reference: reference_name,
                    rows,
                    observations: cmp.observations,
                    note: String::new(),
                })
            },
        ));
    }

    /// The probe plot in its own window.
    fn probe_window(&mut self, ctx: &egui::Context) {
        let Some(p) = &self.probe else { return };
        let mut open = true;
        let mut by_half = self.probe_by_half_angle;
        egui::Window::new(format!("Pixel probe ({}, {})", p.pixel.0, p.pixel.1))
            .id(egui::Id::unique("pixel probe"))
            .open(&mut open)
            .default_size([620.0, 300.0])
            .default_pos(egui::pos2(270.0, 460.0))
            .show(ctx, |ui| {
                ui.horizontal(|ui| {
                    ui.label("order by");
                    ui.selectable_value(&mut by_half, false, "observation");
                    ui.selectable_value(&mut by_half, true, "half-angle");
                    for (k, (title, _)) in p.predictions.iter().enumerate() {
                        if let Some((mad, n)) = p.mad(k) {
                            ui.label(format!("MAD {title}: {mad:.4} over {n}"));
                        }
                    }
                });
                let order = p.order(by_half);
                let x = |pos: usize, k: usize| {
                    if by_half {
                        f64::from(p.half_angle_deg[k])
                    } else {
                        pos as f64
                    }
                };
                let measured: Vec<[f64; 2]> = order
                    .iter()
                    .enumerate()
                    .filter_map(|(pos, &k)| p.measured[k].map(|v| [x(pos, k), f64::from(v)]))
                    .collect();
                let masked: Vec<[f64; 2]> = order
                    .iter()
                    .enumerate()
                    .filter(|(_, k)| p.measured[**k].is_none())
                    .map(|(pos, &k)| [x(pos, k), 0.0])
                    .collect();
                let colours = [
                    egui::Color32::from_rgb(230, 120, 40),
                    egui::Color32::from_rgb(60, 160, 240),
                    egui::Color32::from_rgb(120, 200, 90),
                    egui::Color32::from_rgb(200, 90, 200),
                ];
                egui_plot::Plot::new("probe plot")
                    .legend(egui_plot::Legend::default())
                    .x_axis_label(if by_half {
                        "half-angle (degrees)"
                    } else {
                        "observation"
                    })
                    .y_axis_label("reflectance factor")
                    .show(ui, |plot| {
                        plot.points(
                            egui_plot::Points::new("MEAS", measured)
                                .radius(2.0)
                                .color(egui::Color32::from_gray(220)),
                        );
                        if !masked.is_empty() {
                            plot.points(
                                egui_plot::Points::new("masked", masked)
                                    .shape(egui_plot::MarkerShape::Cross)
                                    .radius(2.5)
                                    .color(egui::Color32::from_rgb(150, 0, 150)),
                            );
                        }
                        for (k, (title, series)) in p.predictions.iter().enumerate() {
                            let Some(series) = series else { continue };
                            let pts: Vec<[f64; 2]> = order
                                .iter()
                                .enumerate()
                                .map(|(pos, &j)| [x(pos, j), f64::from(series[j])])
                                .collect();
                            let colour = colours[k % colours.len()];
                            if by_half {
                                plot.points(
                                    egui_plot::Points::new(title.clone(), pts)
                                        .radius(1.5)
                                        .color(colour),
                                );
                            } else {
                                plot.line(egui_plot::Line::new(title.clone(), pts).color(colour));
                            }
                        }
                    });
            });
        self.probe_by_half_angle = by_half;
        if !open {
            self.probe = None;
        }
    }

    /// How many map rows the maps tab has ready.
    #[must_use]
    pub fn maps_shown(&self) -> usize {
        self.maps_textures.len()
    }

    /// The maps tab: every map of every fit, and the difference of a pair.
    pub(super) fn maps_ui(&mut self, ui: &mut egui::Ui) {
        let slots = self.fit_slots();
        if slots.is_empty() {
            ui.label("This material has no fit yet: run a fit to see its maps.");
            return;
        }
        let n = slots.len();
        self.maps_pair = (self.maps_pair.0.min(n - 1), self.maps_pair.1.min(n - 1));
        ui.horizontal(|ui| {
            ui.label("Difference of");
            for (id, side) in [
                ("maps a", &mut self.maps_pair.0),
                ("maps b", &mut self.maps_pair.1),
            ] {
                egui::ComboBox::from_id_salt(id)
                    .selected_text(fit_title(&slots[*side].0))
                    .show_ui(ui, |ui| {
                        for (k, (name, _)) in slots.iter().enumerate() {
                            ui.selectable_value(side, k, fit_title(name));
                        }
                    });
            }
        });
        let key = (self.fits_version, self.maps_pair);
        if self.maps_key != Some(key) {
            self.maps_key = Some(key);
            if let Some(j) = self.maps_job.take() {
                j.cancel();
            }
            let pair = self.maps_pair;
            let fits: Vec<Arc<SvbrdfMaps>> = slots.iter().map(|(_, m)| m.clone()).collect();
            self.maps_job = Some(Job::spawn(
                ui.ctx(),
                "maps-images",
                "Drawing the maps",
                self.fits_version,
                move |h| {
                    let mut out = Vec::new();
                    for (k, kind) in MapKind::ALL.into_iter().enumerate() {
                        if !h.progress(k as f32 / 8.0, kind.label()) {
                            return Err("cancelled".into());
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
        if self.maps_textures.is_empty() {
            ui.spinner();
            return;
        }
        let columns = self.maps_textures.first().map_or(0, |t| t.1.len()) + 1;
        let side = ((ui.available_width() - 140.0) / columns as f32 - 8.0).clamp(48.0, 256.0);
        let titles: Vec<String> = slots.iter().map(|(n, _)| fit_title(n)).collect();
        let pair = self.maps_pair;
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
                    for (kind, per_fit, diff) in &self.maps_textures {
                        ui.vertical(|ui| {
                            ui.strong(kind.label());
                            ui.small(kind.legend());
                        });
                        for t in per_fit {
                            let aspect = t.size()[1] as f32 / t.size()[0] as f32;
                            ui.image((t.id(), egui::vec2(side, side * aspect)));
                        }
                        if let Some((t, mean)) = diff {
                            let aspect = t.size()[1] as f32 / t.size()[0] as f32;
                            let (scale, unit) = kind.difference_scale();
                            ui.vertical(|ui| {
                                ui.image((t.id(), egui::vec2(side, side * aspect)));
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

fn valid_source(s: Source, slots: usize) -> bool {
    match s {
        Source::Measured => true,
        Source::Fit(k) | Source::ErrorMeasured(k) => k < slots,
        Source::ErrorFits(a, b) => a < slots && b < slots,
    }
}

/// The shader modes and fit slots of a panel: a fit on the left binds as A, on
/// the right as B.
fn resolve(left: Source, right: Source) -> (Show, Show, Option<usize>, Option<usize>) {
    let (mut a, mut b) = (None, None);
    let mut side = |s: Source, is_left: bool| match s {
        Source::Measured => Show::Measured,
        Source::Fit(k) if is_left => {
            a = Some(k);
            Show::FitA
        }
        Source::Fit(k) => {
            b = Some(k);
            Show::FitB
        }
        Source::ErrorMeasured(k) => {
            a = Some(k);
            Show::ErrorAMeasured
        }
        Source::ErrorFits(x, y) => {
            a = Some(x);
            b = Some(y);
            Show::ErrorAB
        }
    };
    let l = side(left, true);
    let r = if left == right { l } else { side(right, false) };
    (l, r, a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sides_bind_their_fits() {
        assert_eq!(
            resolve(Source::Fit(2), Source::Fit(2)),
            (Show::FitA, Show::FitA, Some(2), None)
        );
        assert_eq!(
            resolve(Source::Fit(0), Source::Fit(1)),
            (Show::FitA, Show::FitB, Some(0), Some(1))
        );
        assert_eq!(
            resolve(Source::Measured, Source::Fit(1)),
            (Show::Measured, Show::FitB, None, Some(1))
        );
        assert_eq!(
            resolve(Source::ErrorFits(1, 0), Source::ErrorFits(1, 0)),
            (Show::ErrorAB, Show::ErrorAB, Some(1), Some(0))
        );
    }
}
