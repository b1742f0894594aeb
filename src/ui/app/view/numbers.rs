//! The errors tab's numbers (computed in the background) and the probe window
//! (one pixel's measurements against the fits under every observation).

#[allow(clippy::wildcard_imports)]
use super::*;

impl InspectorApp {
    /// This material's SPEC 5 numbers (computed in the background).
    pub(in crate::ui::app) fn numbers_ui(
        &mut self,
        ui: &mut egui::Ui,
        slots: &[(String, Arc<SvbrdfMaps>)],
    ) {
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
                ui.weak("computing this material's MAD and RMSE…");
            }
        }
    }

    pub(in crate::ui::app) fn start_numbers(
        &mut self,
        ctx: &egui::Context,
        slots: &[(String, Arc<SvbrdfMaps>)],
    ) {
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
    pub(in crate::ui::app) fn probe_window(&mut self, ctx: &egui::Context) {
        let Some(p) = &self.view.probe else { return };
        let mut open = true;
        let mut by_half = self.view.probe_by_half_angle;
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
        self.view.probe_by_half_angle = by_half;
        if !open {
            self.view.probe = None;
        }
    }
}
