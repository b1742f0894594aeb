//! The compare view's controls: the geometry (observation or free light) and
//! the display (exposure, tone mapping, view, wipe, heat-map settings).

#[allow(clippy::wildcard_imports)]
use super::*;

impl MaterialView {
    /// Observation or free light.
    pub(in crate::ui::app) fn geometry_ui(
        &mut self,
        cx: &ViewContext,
        ui: &mut egui::Ui,
        obs: &[MeasuredImage],
        errors: bool,
    ) {
        let count = obs.len();
        ui.horizontal(|ui| {
            if errors {
                ui.label("Geometry: measured observation (heat maps compare with it)");
            } else {
                let free = self.free_light.is_some();
                if ui.selectable_label(!free, "Observation").clicked() {
                    self.set_free_light(false);
                }
                if ui.selectable_label(free, "Free light").clicked() {
                    self.set_free_light(true);
                }
            }
            ui.separator();
            ui.label(if self.free_light.is_some() && !errors {
                "Camera of"
            } else {
                "Observation"
            });
            if ui.button("< Prev").clicked() {
                self.step_observation(obs, -1);
            }
            let entries = colour_images::chooser_entries(obs);
            let current = self.current_entry(&entries, obs);
            let name = if colour_images::colour_group(obs, self.observation).is_some() && !self.rgb
            {
                obs.get(self.observation)
                    .map(|o| Self::chooser_label(cx, self.observation, o))
                    .unwrap_or_default()
            } else {
                entries
                    .get(current)
                    .map(|&e| Self::entry_label(cx, obs, e))
                    .unwrap_or_default()
            };
            egui::ComboBox::from_id_salt("observation")
                .selected_text(name)
                .height(400.0)
                // Typing into the filter must not close the list.
                .close_behavior(egui::PopupCloseBehavior::CloseOnClickOutside)
                .show_ui(ui, |ui| {
                    // Narrowed by a filter: a camera, an LED, a rotation.
                    ui.add(
                        egui::TextEdit::singleline(&mut self.observation_filter)
                            .hint_text("filter: cv02, il009, rot090, poly …"),
                    )
                    .accessible_name("Observation filter");
                    let filter = self.observation_filter.to_lowercase();
                    // Labelled only while the list is open.
                    let labels: Vec<String> = entries
                        .iter()
                        .map(|&e| Self::entry_label(cx, obs, e))
                        .collect();
                    for (j, l) in labels.into_iter().enumerate() {
                        if (filter.is_empty() || l.to_lowercase().contains(&filter))
                            && ui.selectable_label(j == current, l).clicked()
                        {
                            let (k, rgb) = entries[j];
                            self.observation = k;
                            if rgb {
                                self.rgb = true;
                            }
                            // Chosen: the list closes (a click in the filter
                            // does not).
                            ui.close();
                        }
                    }
                })
                .response
                .accessible_name("Observation");
            self.channel_ui(ui, obs);
            if ui.button("Next >").clicked() {
                self.step_observation(obs, 1);
            }
            ui.label(format!("{} / {count}", self.observation + 1));
        });
        let nearest = self.shown_observation(obs);
        let mut snap = false;
        if let Some(light) = &mut self.free_light
            && !errors
        {
            ui.horizontal(|ui| {
                compare::hemisphere(ui, light, 84.0);
                ui.vertical(|ui| {
                    ui.label(format!(
                        "light: theta {:.1}°, phi {:.1}°",
                        light.theta.to_degrees(),
                        light.phi.to_degrees()
                    ));
                    ui.add(
                        egui::Slider::new(&mut light.distance_mm, 100.0..=2000.0)
                            .logarithmic(true)
                            .text("distance (mm)"),
                    );
                    ui.small(format!(
                        "Radiance; irradiance 1 at {:.0} mm. Drag on an image to move the light, right-drag to pan.",
                        FreeLight::REFERENCE_DISTANCE_MM
                    ));
                    let seen = nearest
                        .and_then(|(k, _)| obs.get(k))
                        .map(|o| match o.geometry.colour {
                            Some(c) => format!("its {} channel", ["red", "green", "blue"][c.min(2)]),
                            None => "its grey weights".to_string(),
                        })
                        .unwrap_or_default();
                    ui.checkbox(&mut self.like_for_like, "Like for like")
                        .on_hover_text(format!(
                            "On: every panel is radiance in one quantity. MEAS shows the nearest LED's image as the radiance under that LED, the fits their radiance under the free light as that image sees it ({seen}). Off: MEAS as its reflectance factor, the fits in RGB."
                        ));
                    if let Some((k, Some(angle))) = nearest {
                        let name = obs.get(k).map(|o| o.name.to_string()).unwrap_or_default();
                        snap = ui
                            .button(format!("Snap to nearest LED ({angle:.0}° away)"))
                            .on_hover_text(format!(
                                "Shows {name} in every panel, the measurement and the fits under the same LED (measurement model): MEAS is then exact and the panels compare like for like (key N)"
                            ))
                            .clicked();
                    }
                });
            });
        }
        // N snaps too, unless a text field has the keyboard.
        let typing = ui.memory(|m| m.focused().is_some());
        if !errors && (snap || !typing && ui.input(|i| i.key_pressed(egui::Key::N))) {
            self.snap_to_nearest_led(obs);
        }
    }

    /// Under the free light: jumps to the measured observation of the shown
    /// camera whose LED is nearest the light, and shows it in every panel.
    pub(in crate::ui::app) fn snap_to_nearest_led(&mut self, obs: &[MeasuredImage]) {
        if self.free_light.is_none() {
            return;
        }
        if let Some((k, _)) = self.shown_observation(obs) {
            self.observation = k;
            self.set_free_light(false);
        }
    }

    /// Exposure, tone mapping, view, wipe or heat-map settings.
    pub(in crate::ui::app) fn display_ui(
        &mut self,
        cx: &ViewContext,
        ui: &mut egui::Ui,
        slots: &[(String, Arc<SvbrdfMaps>)],
        errors: bool,
    ) {
        ui.horizontal(|ui| {
            if errors {
                ui.label("Perceptual");
                self.perceptual_choice_ui(ui);
            }
            // The heat maps' own settings, while they are shown.
            if errors && self.perceptual.kind.is_none() {
                ui.label("Error");
                let before = self.error_measure;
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
                    })
                    .response
                    .accessible_name("Error measure");
                // Another measure, another range: its own default scale.
                if self.error_measure != before {
                    self.error_scale = self.error_measure.default_scale();
                }
                ui.add(
                    egui::Slider::new(&mut self.error_scale, 1e-4..=2.0)
                        .logarithmic(true)
                        .text("scale"),
                );
                compare::colour_bar(
                    ui,
                    self.error_scale,
                    match self.error_measure {
                        gpu::ErrorMeasure::Absolute => "",
                        gpu::ErrorMeasure::Squared => "squared",
                        gpu::ErrorMeasure::Relative => "relative",
                    },
                );
            } else {
                let moved = ui
                    .add(
                        egui::Slider::new(&mut self.exposure, -8.0..=8.0)
                            .text("exposure (stops)"),
                    )
                    .changed();
                let typing = ui.ctx().memory(|m| m.focused().is_some());
                if ui
                    .button("Auto")
                    .on_hover_text("Expose the measured image so its brightest 1 % reach 80 % of white (key E)")
                    .clicked()
                    || (!typing && ui.input(|i| i.key_pressed(egui::Key::E)))
                {
                    self.auto_expose(cx);
                } else if moved {
                    self.remember_exposure(cx);
                }
                egui::ComboBox::from_id_salt("tone")
                    .selected_text(match self.tone {
                        Tone::FalseColour => "false colour",
                        _ => "sRGB",
                    })
                    .show_ui(ui, |ui| {
                        ui.selectable_value(&mut self.tone, Tone::Srgb, "sRGB");
                        ui.selectable_value(&mut self.tone, Tone::FalseColour, "false colour");
                    })
                    .response
                    .accessible_name("Tone mapping");
                if self.tone == Tone::FalseColour {
                    compare::false_colour_bar(ui, self.exposure);
                }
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
                            })
                            .response
                            .accessible_name(id);
                    }
                }
            }
            ui.separator();
            if ui
                .button("Reset view")
                .on_hover_text("Fit the image (or double-click a panel); scroll to zoom")
                .clicked()
            {
                self.zoom_pan = ViewState::default();
            }
            ui.label(format!("zoom {:.1}x", self.zoom_pan.zoom));
            self.saved_regions_ui(cx, ui);
        });
    }

    /// Exposes the shown measured image so that its brightest 1 % reach 80 %
    /// of white, and remembers that for this material.
    pub(in crate::ui::app) fn auto_expose(&mut self, cx: &ViewContext) {
        let loaded = cx.loaded;
        let Some(o) = loaded.observations.get(self.observation) else {
            return;
        };
        let m = &loaded.material;
        let mut values = vec![0.0f32; m.width * m.height];
        o.values_into(m, &mut values);
        if let Some(e) = compare::auto_exposure(&mut values) {
            self.exposure = e;
            self.remember_exposure(cx);
        }
    }

    /// Keeps the exposure chosen for the loaded material.
    pub(in crate::ui::app) fn remember_exposure(&mut self, cx: &ViewContext) {
        self.exposures
            .insert(cx.loaded.material.files.dir.clone(), self.exposure);
    }
}
