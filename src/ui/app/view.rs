//! The material view's tabs: compare and errors (GPU panels with one zoom and
//! pan, read-outs, free light, wipe, heat maps), the pixel probe and the maps.

use super::{InspectorApp, MaterialNumbers, MaterialView, PanelInfo, Source, Tab, Wipe};
use crate::gpu::{self, PanelSpec, Show, Tone};
use crate::model::{FitRole, SvbrdfMaps};
use crate::model::{FreeLight, Lighting};
use crate::rerender::{MeasuredImage, Stack};
use crate::ui::compare::{self, ViewState};
use crate::ui::jobs::Job;
use crate::ui::maps_view::{MapKind, difference_image, map_image};
use crate::ui::panel_callback::PanelCallback;
use eframe::egui_wgpu;
use std::sync::Arc;

mod colour_images;
mod controls;
mod maps;
mod marks;
mod numbers;
mod perceptual;
mod readout;
mod region;
mod region_tables;
mod renderer_export;
mod saved_regions;

pub(super) use maps::MapsTab;
pub(super) use numbers::ErrorNumbers;
pub(super) use perceptual::PerceptualView;
pub(super) use region::RegionView;
pub(super) use renderer_export::RendererExport;
pub(super) use saved_regions::SavedRegions;

/// The slot of a running learned fit's network maps, shown until its refined
/// fit lands.
pub const LEARNED_REFINING: &str = "learned (refining)";

/// The slot of a running reference fit's partial maps, shown until it lands.
pub const REFERENCE_FITTING: &str = "reference (fitting)";

/// The panel title of a fit folder name.
#[must_use]
pub fn fit_title(name: &str) -> String {
    match name {
        REFERENCE_FITTING => "REF (fitting)".into(),
        LEARNED_REFINING => "OURS (network; refining)".into(),
        other => crate::model::fit_label(other),
    }
}

fn slot_rank(name: &str) -> usize {
    match name {
        REFERENCE_FITTING => 0,
        LEARNED_REFINING => 1,
        n => match FitRole::of(n) {
            FitRole::Reference | FitRole::VendorAxf => 0,
            FitRole::Learned | FitRole::LearnedNetwork => 1,
            FitRole::GroundTruth => 2,
            FitRole::Other => 3,
        },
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

/// What the material view reads of the app each frame: the loaded material,
/// the fits its panels show (`InspectorApp::fit_slots`, a running fit's live
/// maps included) and the versions its caches are keyed by.
pub(in crate::ui::app) struct ViewContext<'a> {
    pub(in crate::ui::app) loaded: &'a super::Loaded,
    pub(in crate::ui::app) slots: Vec<(String, Arc<SvbrdfMaps>)>,
    /// The material's generation (bumped per material loaded).
    pub(in crate::ui::app) generation: u64,
    /// Bumped whenever the fits shown change.
    pub(in crate::ui::app) fits_version: u64,
}

/// A panel: its title, left and right source, and the wipe's position.
type PanelDef = (String, Source, Source, Option<f32>);

impl MaterialView {
    /// The observation whose measurement MEAS shows: the chosen one, or under
    /// the free light the nearest LED of the same camera. With its angle to the
    /// free light.
    fn shown_observation(&self, obs: &[MeasuredImage]) -> Option<(usize, Option<f32>)> {
        let chosen = obs.get(self.observation)?;
        let Some(light) = &self.free_light else {
            return Some((self.observation, None));
        };
        nearest_observation(obs, chosen.geometry.camera_mm, light.light_mm())
            .map(|(k, a)| (k, Some(a)))
    }

    /// The free light of the panels (the one in use, or the one last used):
    /// [`crate::rerender::free_light`] with the chosen observation on screen.
    #[must_use]
    pub fn free_light_geometry(&self, obs: &[MeasuredImage]) -> FreeLight {
        let light = self.free_light_or_last();
        crate::rerender::free_light(obs, self.observation, light.light_mm())
    }

    /// Uploads what changed to the GPU renderer kept in egui's callback
    /// resources: the material, its fits and the measured image shown.
    fn sync_gpu(
        &mut self,
        cx: &ViewContext,
        rs: &egui_wgpu::RenderState,
        slots: &[(String, Arc<SvbrdfMaps>)],
        obs: &[MeasuredImage],
        shown: usize,
    ) -> Result<(), String> {
        let loaded = cx.loaded;
        let m = &loaded.material;
        let mut guard = rs.renderer.write();
        let resources = &mut guard.callback_resources;
        if resources.get::<gpu::Renderer>().is_none() {
            resources.insert(gpu::Renderer::new(&rs.device, &rs.queue, rs.target_format));
        }
        let r = resources
            .get_mut::<gpu::Renderer>()
            .expect("inserted above");
        r.sync_material(
            &rs.device,
            &rs.queue,
            cx.generation,
            (m.width, m.height),
            &m.xyz_mm,
        )
        .map_err(|e| e.to_string())?;
        let maps: Vec<Arc<SvbrdfMaps>> = slots.iter().map(|(_, m)| m.clone()).collect();
        for (m, pack) in self.pending_packs.drain(..) {
            r.offer_pack(m, pack);
        }
        r.sync_fits(&rs.device, &rs.queue, cx.fits_version, &maps)
            .map_err(|e| e.to_string())?;
        let group = self.shown_rgb(obs);
        let meas_key = (cx.generation, shown, group.is_some());
        if self.meas_cache.as_ref().map(|c| c.0) != Some(meas_key) {
            let n = m.width * m.height;
            let mut rgb = vec![[-1.0f32; 3]; n];
            let mut values = vec![0.0; n];
            let channels: Vec<(usize, Option<usize>)> = match group {
                Some(g) => (0..3).map(|c| (g[c], Some(c))).collect(),
                None => vec![(shown, None)],
            };
            for (k, c) in channels {
                if let Some(image) = obs.get(k) {
                    image.values_into(m, &mut values);
                    for (p, &v) in rgb.iter_mut().zip(&values) {
                        match c {
                            Some(c) => p[c] = v,
                            None => *p = [v; 3],
                        }
                    }
                }
            }
            self.meas_cache = Some((meas_key, rgb));
        }
        if let Some((_, rgb)) = &self.meas_cache {
            r.sync_measured(&rs.queue, (shown, group.is_some()), rgb)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// The region panel, docked below the panels (`region::RegionView`).
    fn region_window(
        &mut self,
        cx: &ViewContext,
        ui: &mut egui::Ui,
        slots: &[(String, Arc<SvbrdfMaps>)],
    ) {
        let loaded = cx.loaded;
        let titles: Vec<String> = self.panels.iter().map(|p| p.title.clone()).collect();
        let shown = region::Shown {
            loaded,
            slots,
            observation: self.observation,
            exposure: self.exposure,
            fits_version: cx.fits_version,
            generation: cx.generation,
        };
        self.region.window_ui(ui, &shown, &titles);
    }

    /// The compare and errors tabs.
    pub(super) fn panels_ui(
        &mut self,
        cx: &ViewContext,
        ui: &mut egui::Ui,
        rs: Option<&egui_wgpu::RenderState>,
    ) {
        let loaded = cx.loaded;
        let material = loaded.material.clone();
        let obs = loaded.observations.clone();
        let slots = cx.slots.clone();
        let count = obs.len();
        self.observation = self.observation.min(count.saturating_sub(1));
        let errors = self.tab == Tab::Errors;
        // Heat maps against the measurement need its geometry.
        let free = self.free_light.is_some() && !errors;
        self.geometry_ui(cx, ui, &obs, errors);
        self.display_ui(cx, ui, &slots, errors);
        // Docked below, before the panels take the rest of the height.
        self.probe_window(cx, ui);
        self.region_window(cx, ui, &slots);
        // A perceptual map (computed on the CPU) in place of the heat maps.
        if errors && self.perceptual.kind.is_some() {
            self.perceptual_panels(cx, ui, &slots);
            self.numbers_ui(cx, ui, &slots);
            return;
        }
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
        if let Err(e) = self.sync_gpu(cx, rs, &slots, &obs, shown) {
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
        // Like for like: MEAS as radiance under its own LED, the fits as that
        // image sees their radiance under the free light.
        let like_for_like = (free && self.like_for_like).then(|| obs[shown].geometry);
        let meas_title = match angle {
            Some(a) if free && like_for_like.is_some() => {
                format!("MEAS (nearest LED, {a:.0}° away: radiance under its own LED)")
            }
            Some(a) if free => {
                format!("MEAS (nearest LED, {a:.0}° away: reflectance factor)")
            }
            _ => "MEAS".to_string(),
        };
        let shown_rgb = self.shown_rgb(&obs).is_some();
        let defs = self.panel_defs(cx, &slots, errors, &meas_title);
        let (w, h) = (material.width, material.height);
        let (columns, pw, ph) = compare::panel_grid(defs.len(), ui.available_size(), (w, h));
        let view = gpu::view_rect((pw, ph), w, h, self.zoom_pan.centre, self.zoom_pan.zoom);
        let mut drawn = Vec::with_capacity(defs.len());
        let mut interaction: Option<(egui::Response, egui::Rect)> = None;
        let mut hover = None;
        for (row, row_defs) in defs.chunks(columns).enumerate() {
            ui.horizontal_top(|ui| {
                for (k, (title, left, right, wipe)) in row_defs.iter().enumerate() {
                    let index = row * columns + k;
                    ui.vertical(|ui| {
                        // A long title (MEAS under the free light) is cut to the
                        // panel's width, whole on hover, so the panels keep theirs.
                        ui.set_max_width(pw);
                        ui.add(egui::Label::new(egui::RichText::new(title).strong()).truncate())
                            .on_hover_text(format!("{title}: {}", marks::panel_tooltip(title)));
                        // A stable id: a drag goes on when a docked panel
                        // (probe, region) opens and moves the panels.
                        let (rect, _) =
                            ui.allocate_exact_size(egui::vec2(pw, ph), egui::Sense::hover());
                        let response = ui.interact(
                            rect,
                            egui::Id::unique(("compare panel", index)),
                            egui::Sense::click_and_drag(),
                        );
                        let (ls, rs_, fit_a, fit_b) = resolve(*left, *right);
                        let spec = PanelSpec {
                            left: ls,
                            right: rs_,
                            wipe: *wipe,
                            lighting,
                            like_for_like,
                            rgb: shown_rgb,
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
                        self.ring_probed_pixel(ui, rect, view, (w, h));
                        self.region.outline(ui, (index, rect), view, (w, h));
                        if let Some(p) = response.hover_pos() {
                            let frag = ((p.x - rect.left()) / pw, (p.y - rect.top()) / ph);
                            hover = gpu::pixel_at(view, frag, w, h);
                        }
                        let readout = self.hover.map_or_else(String::new, |(c, r)| {
                            let side = if wipe.is_some() { *right } else { *left };
                            let light = (lighting, like_for_like);
                            self.readout(cx, side, &slots, &material.xyz_mm, light, c, r)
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
        }
        self.panels = drawn;
        self.hover = hover;
        if let Some((response, rect)) = interaction {
            self.interact(ui, &response, rect, view, &material, &slots);
        }
        if ui.input(|i| i.key_pressed(egui::Key::ArrowRight)) {
            self.step_observation(&obs, 1);
        }
        if ui.input(|i| i.key_pressed(egui::Key::ArrowLeft)) {
            self.step_observation(&obs, -1);
        }
        if errors {
            self.numbers_ui(cx, ui, &slots);
        }
    }

    /// The panels of the tab: the errors tab's heat maps, the wipe's one
    /// panel, or MEAS beside every fit.
    fn panel_defs(
        &self,
        cx: &ViewContext,
        slots: &[(String, Arc<SvbrdfMaps>)],
        errors: bool,
        meas_title: &str,
    ) -> Vec<PanelDef> {
        // Under a measured observation, a fit that never saw it says so: its
        // panel is a prediction, not a fit.
        let held = if self.free_light.is_none() {
            Self::held_out_by(cx, self.observation)
        } else {
            Vec::new()
        };
        let fit_name = |k: usize| {
            let t = fit_title(&slots[k].0);
            if held.contains(&t) {
                format!("{t} (held out: predicted)")
            } else {
                t
            }
        };
        let title_of = |s: Source| match s {
            Source::Measured => meas_title.to_string(),
            Source::Fit(k) => fit_name(k),
            Source::ErrorMeasured(k) => self.error_measure.title(&fit_name(k), "MEAS"),
            Source::ErrorFits(a, b) => self
                .error_measure
                .title(&fit_title(&slots[a].0), &fit_title(&slots[b].0)),
        };
        // The panels: (title, left, right, wipe).
        let mut defs: Vec<PanelDef> = Vec::new();
        if errors {
            for k in 0..slots.len() {
                let s = Source::ErrorMeasured(k);
                defs.push((title_of(s), s, s, None));
            }
            let find = |n: &str| slots.iter().position(|(s, _)| s == n);
            let reference = find(FitRole::Reference.name()).or_else(|| find(REFERENCE_FITTING));
            let learned = find(FitRole::Learned.name()).or_else(|| find(LEARNED_REFINING));
            if let (Some(l), Some(r)) = (learned, reference) {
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
        defs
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
        if self.region.drag(ui, response, rect, view, (w, h)) {
            return;
        }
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
                self.zoom_pan.zoom_about(view, frag_of(p), factor);
            }
        }
        if response.double_clicked() {
            self.zoom_pan = ViewState::default();
        }
        let primary = response.dragged_by(egui::PointerButton::Primary);
        let other = response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle);
        let compare = self.tab == Tab::Compare;
        if primary && let Some(p) = response.interact_pointer_pos() {
            let frag = frag_of(p);
            if let Some(wipe) = &mut self.wipe
                && self.tab == Tab::Compare
            {
                wipe.position = frag.0.clamp(0.0, 1.0);
            } else if compare && let Some(light) = &mut self.free_light {
                light.set_from_disc(2.0 * frag.0 - 1.0, 1.0 - 2.0 * frag.1);
            } else {
                self.zoom_pan.pan(view, response.drag_delta(), rect.size());
            }
        } else if other {
            self.zoom_pan.pan(view, response.drag_delta(), rect.size());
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
}

impl InspectorApp {
    /// The material view and what it reads of the app, borrowed apart (the
    /// view mutably, the rest shared); `None` until a material is loaded.
    pub(in crate::ui::app) fn material_view(
        &mut self,
    ) -> Option<(&mut MaterialView, ViewContext<'_>)> {
        let slots = self.fit_slots();
        let loaded = self.loaded.as_ref()?;
        Some((
            &mut self.view,
            ViewContext {
                loaded,
                slots,
                generation: self.generation,
                fits_version: self.fits_version,
            },
        ))
    }

    /// The free light of the panels ([`MaterialView::free_light_geometry`]).
    #[must_use]
    pub fn free_light_geometry(&self, obs: &[MeasuredImage]) -> FreeLight {
        self.view.free_light_geometry(obs)
    }

    /// The fits panels can show, in display order (REF, OURS, GT, others):
    /// (folder name, maps). A running reference fit shows as its partial maps.
    #[must_use]
    pub fn fit_slots(&self) -> Vec<(String, Arc<SvbrdfMaps>)> {
        let Some(loaded) = &self.loaded else {
            return Vec::new();
        };
        let mut out: Vec<(String, Arc<SvbrdfMaps>)> = loaded
            .readable()
            .map(|(n, m)| (n.to_string(), m.clone()))
            .collect();
        for (role, slot, maps) in self.fit_jobs.live_maps(self.generation) {
            out.retain(|(n, _)| !role.is(n));
            out.push((slot.to_string(), maps.clone()));
        }
        out.sort_by_key(|(n, _)| slot_rank(n));
        out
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
    #[test]
    fn every_panel_title_says_what_it_is() {
        use super::marks::panel_tooltip;
        assert!(panel_tooltip("MEAS").starts_with("the measurement"));
        assert!(panel_tooltip("REF (held out: predicted)").starts_with("the reference fit"));
        assert!(panel_tooltip("|OURS − MEAS|").starts_with("the learned fit"));
        assert!(panel_tooltip("(GT − MEAS)²").starts_with("the ground truth"));
        assert!(panel_tooltip("PANT").starts_with("the vendor"));
    }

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
