//! The errors tab's numbers (computed in the background) and the probe window
//! (one pixel's measurements against the fits under every observation).

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::model::FitRole;

/// The errors tab's numbers: the result shown and the job computing it.
#[derive(Default)]
pub(in crate::ui::app) struct ErrorNumbers {
    pub(in crate::ui::app) shown: Option<MaterialNumbers>,
    pub(in crate::ui::app) job: Option<Job<MaterialNumbers>>,
}

impl ErrorNumbers {
    /// Forgets them (another material) and cancels their job.
    pub(in crate::ui::app) fn clear(&mut self) {
        self.shown = None;
        if let Some(j) = self.job.take() {
            j.cancel();
        }
    }

    /// Takes the job's result where it is for the material shown
    /// (`generation`); a failure is shown as a note.
    pub(in crate::ui::app) fn poll(&mut self, generation: u64) {
        let Some(j) = &mut self.job else { return };
        let Some(r) = j.poll() else { return };
        let current = j.generation == generation;
        self.job = None;
        if current {
            self.shown = Some(r.unwrap_or_else(|e| MaterialNumbers {
                reference: String::new(),
                rows: Vec::new(),
                observations: 0,
                note: format!("Not computed ({e}); reopen the material to try again."),
                hold_out: String::new(),
            }));
        }
    }
}

impl MaterialView {
    /// This material's docs/metrics.md#mad-and-rmse numbers (computed in the background).
    pub(in crate::ui::app) fn numbers_ui(
        &mut self,
        cx: &ViewContext,
        ui: &mut egui::Ui,
        slots: &[(String, Arc<SvbrdfMaps>)],
    ) {
        if self.numbers.shown.is_none() && self.numbers.job.is_none() {
            self.start_numbers(cx, ui.ctx(), slots);
        }
        match &self.numbers.shown {
            Some(n) if n.rows.is_empty() => {
                ui.label(&n.note);
            }
            Some(n) => {
                ui.label(format!(
                    "MAD and RMSE over {} valid observations, normalised by the largest diffuse albedo of {}:",
                    n.observations,
                    fit_title(&n.reference)
                ));
                if !n.hold_out.is_empty() {
                    ui.label(format!(
                        "{}: each pair also over the observations fitted and those held out (a fit that predicts has held-out errors near its fitted ones).",
                        n.hold_out
                    ));
                }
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
        cx: &ViewContext,
        ctx: &egui::Context,
        slots: &[(String, Arc<SvbrdfMaps>)],
    ) {
        let loaded = cx.loaded;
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
        let reference = find(FitRole::Reference.name())
            .or(vendor)
            .or_else(|| find(FitRole::GroundTruth.name()));
        let learned = find(FitRole::Learned.name());
        let Some((reference_name, reference)) = reference else {
            self.numbers.shown = Some(MaterialNumbers {
                reference: FitRole::Reference.name().into(),
                rows: Vec::new(),
                observations: 0,
                note: "No numbers: MAD and RMSE are normalised by the reference fit, and this material has neither a reference nor a ground-truth fit.".into(),
                hold_out: String::new(),
            });
            return;
        };
        let material = loaded.material.clone();
        self.numbers.job = Some(Job::spawn(
            ctx,
            "metrics",
            format!("Metrics of {}", material.info.name),
            cx.generation,
            move |h| {
                let learned_maps = learned.as_ref().map(|(_, m)| m.as_ref());
                // What each fit never saw, from its fit.json (read here, on
                // the worker).
                let dir = &material.files.dir;
                let held = |name: &str| {
                    crate::fit::holdout::recorded(&crate::io::fits::fit_path(dir, name))
                };
                let ref_held = held(&reference_name);
                let learned_held = learned.as_ref().and_then(|(name, _)| held(name));
                let masks = [&ref_held, &learned_held]
                    .map(|h| h.as_ref().map(|h| h.observation_mask(&material)));
                let split = crate::metrics::compare_stacks_split(
                    &material,
                    (Some(&reference), learned_maps),
                    [masks[0].as_deref(), masks[1].as_deref()],
                    None,
                    &|f| h.progress(f, "comparing"),
                )
                .ok_or(crate::ui::jobs::JobError::Cancelled)?;
                let n = f64::from(reference.max_diffuse()).max(1e-6);
                let r = fit_title(&reference_name);
                let label = |pair: &str| match pair {
                    "learned_reference" => format!("OURS vs {r}"),
                    "measured_reference" => format!("MEAS vs {r}"),
                    _ => "MEAS vs OURS".to_string(),
                };
                let mut rows: Vec<(String, f64, f64)> = crate::eval::pair_numbers(&split.all, n)
                    .into_iter()
                    .map(|(pair, mad, rmse)| (label(pair), mad, rmse))
                    .collect();
                let mut hold_out = String::new();
                if ref_held.is_some() || learned_held.is_some() {
                    let parts: Vec<String> = [(r.as_str(), &ref_held), ("OURS", &learned_held)]
                        .into_iter()
                        .filter_map(|(who, h)| {
                            h.as_ref().map(|h| {
                                format!(
                                    "{who} never saw {} of {} images ({})",
                                    h.images.len(),
                                    h.of,
                                    h.rule
                                )
                            })
                        })
                        .collect();
                    hold_out = parts.join("; ");
                    for (bucket, cmp) in [("fitted", &split.fitted), ("held out", &split.held_out)]
                    {
                        for (pair, mad, rmse) in crate::eval::observed_pair_numbers(cmp, n) {
                            rows.push((format!("{}, {bucket}", label(pair)), mad, rmse));
                        }
                    }
                }
                Ok(MaterialNumbers {
                    reference: reference_name,
                    rows,
                    observations: split.all.observations,
                    note: String::new(),
                    hold_out,
                })
            },
        ));
    }

    /// The probe plot in its own window.
    /// The probe, docked below the panels (resizable; it never covers them).
    pub(in crate::ui::app) fn probe_window(&mut self, cx: &ViewContext, ui: &mut egui::Ui) {
        let Some(p) = &self.probe else { return };
        let mut open = true;
        let mut by_half = self.probe_by_half_angle;
        let mut log_y = self.probe_log_y;
        let mut jump = None;
        egui::Panel::bottom("pixel probe")
            .resizable(true)
            .default_size(300.0)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.strong(format!("Pixel probe ({}, {})", p.pixel.0, p.pixel.1));
                    if ui.button("Close probe").clicked() {
                        open = false;
                    }
                });
                ui.horizontal(|ui| {
                    ui.label("order by");
                    ui.selectable_value(&mut by_half, false, "observation");
                    ui.selectable_value(&mut by_half, true, "half-angle");
                    ui.checkbox(&mut log_y, "log y");
                    for (k, (title, _)) in p.predictions.iter().enumerate() {
                        if let Some((mad, n)) = p.mad(k) {
                            ui.label(format!("MAD {title}: {mad:.4} over {n}"));
                        }
                    }
                });
                // Each fit's parameters here, with their error bars.
                for (title, line) in &p.parameters {
                    ui.label(format!("{title}: {line}"));
                }
                let order = p.order(by_half);
                let x = |pos: usize, k: usize| {
                    if by_half {
                        f64::from(p.half_angle_deg[k])
                    } else {
                        pos as f64
                    }
                };
                // Observations some fit never saw are drawn apart: there the
                // fits predict rather than explain.
                let yv = |v: f32| {
                    if log_y {
                        f64::from(v.max(1e-4)).log10()
                    } else {
                        f64::from(v)
                    }
                };
                let held: Vec<bool> = (0..p.measured.len())
                    .map(|k| !Self::held_out_by(cx, k).is_empty())
                    .collect();
                let measured_where = |want_held: bool| -> Vec<[f64; 2]> {
                    order
                        .iter()
                        .enumerate()
                        .filter(|(_, k)| held.get(**k).copied().unwrap_or(false) == want_held)
                        .filter_map(|(pos, &k)| p.measured[k].map(|v| [x(pos, k), yv(v)]))
                        .collect()
                };
                let measured = measured_where(false);
                let measured_held = measured_where(true);
                let masked: Vec<[f64; 2]> = order
                    .iter()
                    .enumerate()
                    .filter(|(_, k)| p.measured[**k].is_none())
                    .map(|(pos, &k)| [x(pos, k), yv(0.0)])
                    .collect();
                let colours = [
                    egui::Color32::from_rgb(230, 120, 40),
                    egui::Color32::from_rgb(60, 160, 240),
                    egui::Color32::from_rgb(120, 200, 90),
                    egui::Color32::from_rgb(200, 90, 200),
                ];
                let shown = egui_plot::Plot::new("probe plot")
                    .legend(egui_plot::Legend::default())
                    .x_axis_label(if by_half {
                        "half-angle (degrees)"
                    } else {
                        "observation"
                    })
                    .y_axis_label(if log_y {
                        "reflectance factor (log scale)"
                    } else {
                        "reflectance factor"
                    })
                    .y_axis_formatter(move |mark, _| {
                        if log_y {
                            crate::figures::log_tick_label(mark.value)
                        } else {
                            format!("{:.3}", mark.value)
                        }
                    })
                    // Hovering says which observation and what value.
                    .label_formatter({
                        let order = order.clone();
                        let names = p.names.clone();
                        let half = p.half_angle_deg.clone();
                        move |hovered| {
                            let pt = match hovered {
                                egui_plot::HoverPosition::NearDataPoint { position, .. }
                                | egui_plot::HoverPosition::Elsewhere { position } => *position,
                            };
                            let k = nearest_observation_at(&order, &half, by_half, pt.x)?;
                            let v = if log_y { 10f64.powf(pt.y) } else { pt.y };
                            Some(format!("{} (click to show it)\nvalue {v:.4}", names[k]))
                        }
                    })
                    .show(ui, |plot| {
                        plot.points(
                            egui_plot::Points::new("MEAS", measured)
                                .radius(2.0)
                                .color(egui::Color32::from_gray(220)),
                        );
                        if !measured_held.is_empty() {
                            plot.points(
                                egui_plot::Points::new("MEAS (held out)", measured_held)
                                    .shape(egui_plot::MarkerShape::Square)
                                    .filled(false)
                                    .radius(3.0)
                                    .color(egui::Color32::from_rgb(255, 220, 60)),
                            );
                        }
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
                                .map(|(pos, &j)| [x(pos, j), yv(series[j])])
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
                        plot.pointer_coordinate()
                    });
                // A click on the plot shows that observation in the panels.
                if shown.response.clicked()
                    && let Some(c) = shown.inner
                {
                    jump = nearest_observation_at(&order, &p.half_angle_deg, by_half, c.x);
                }
            });
        self.probe_by_half_angle = by_half;
        self.probe_log_y = log_y;
        if let Some(k) = jump {
            self.observation = k;
            self.set_free_light(false);
        }
        if !open {
            self.probe = None;
        }
    }
}

/// The observation at plot abscissa `x`: the `x`-th in `order` (observation
/// order), or the one whose half-angle is nearest (half-angle order).
fn nearest_observation_at(order: &[usize], half: &[f32], by_half: bool, x: f64) -> Option<usize> {
    if by_half {
        order.iter().copied().min_by(|&a, &b| {
            (f64::from(half[a]) - x)
                .abs()
                .total_cmp(&(f64::from(half[b]) - x).abs())
        })
    } else {
        let pos = x.round();
        (pos >= 0.0)
            .then(|| order.get(pos as usize).copied())
            .flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::nearest_observation_at;

    #[test]
    fn a_plot_position_names_its_observation() {
        // Observation order: the x-th plotted; half-angle order: the nearest.
        let order = [2, 0, 1];
        let half = [30.0, 5.0, 60.0];
        assert_eq!(nearest_observation_at(&order, &half, false, 1.2), Some(0));
        assert_eq!(nearest_observation_at(&order, &half, false, 2.6), None);
        assert_eq!(nearest_observation_at(&order, &half, false, -0.7), None);
        assert_eq!(nearest_observation_at(&order, &half, true, 50.0), Some(2));
        assert_eq!(nearest_observation_at(&order, &half, true, 0.0), Some(1));
    }
}
