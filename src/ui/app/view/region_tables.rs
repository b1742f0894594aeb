//! The region panel's tables, histograms and overlay image.

use crate::metrics::region_sources::{PairRow, RegionObservation};

/// The pairs over every observation, and how many observations.
pub(super) type AllObservations = (Vec<PairRow>, u64);

/// The overlays' colours: clipped (lower bounds), masked, specular peak.
pub(super) const MARK_COLOURS: [[u8; 4]; 3] =
    [[255, 150, 0, 210], [170, 0, 200, 210], [0, 255, 90, 150]];

/// The overlay of a region's flags for the marks switched on.
pub(super) fn overlay_image(n: &RegionObservation, marks: [bool; 3]) -> egui::ColorImage {
    use crate::metrics::region_sources::{CLIPPED, MASKED, PEAK};
    let mut rgba = Vec::with_capacity(n.flags.len() * 4);
    for &f in &n.flags {
        let mut px = [0u8; 4];
        for (k, bit) in [CLIPPED, MASKED, PEAK].into_iter().enumerate() {
            if marks[k] && f & bit != 0 {
                px = MARK_COLOURS[k];
                break;
            }
        }
        rgba.extend(px);
    }
    egui::ColorImage::from_rgba_unmultiplied([n.rect.w, n.rect.h], &rgba)
}

/// The region panel's tables and histograms.
pub(super) fn region_numbers_ui(
    ui: &mut egui::Ui,
    numbers: Option<&RegionObservation>,
    all: Option<&AllObservations>,
    log_counts: bool,
) {
    let Some(n) = numbers else {
        ui.weak("computing the region's statistics…");
        return;
    };
    ui.horizontal(|ui| {
        let meas = &n.sources[0].stats;
        ui.label(format!(
            "MEAS: {} valid, {} masked, {} clipped (lower bounds)",
            meas.valid, meas.masked, meas.clipped
        ));
        if let Some(p) = n.specular_peak {
            ui.label(format!(
                "{p} in the specular peak (half-angle under {:.0}°)",
                crate::metrics::region_sources::SPECULAR_PEAK_DEG
            ));
        }
    });
    ui.columns(2, |cols| {
        // The tables scroll; the histograms keep their place beside them.
        egui::ScrollArea::vertical()
            .id_salt("region tables")
            .show(&mut cols[0], |ui| {
                stats_table(ui, n);
                ui.add_space(6.0);
                pairs_table(ui, n, all);
            });
        histogram_plot(&mut cols[1], n, log_counts);
    });
}

/// Each source's statistics under the observation.
fn stats_table(ui: &mut egui::Ui, n: &RegionObservation) {
    egui::Grid::new("region stats")
        .striped(true)
        .show(ui, |ui| {
            for h in [
                "source", "mean", "sd", "min", "p5", "p50", "p95", "max", "valid",
            ] {
                ui.strong(h);
            }
            ui.end_row();
            for s in &n.sources {
                ui.label(&s.title);
                match s.stats.channels.first().copied().flatten() {
                    Some(c) => {
                        for v in [c.mean, c.sd, c.min, c.p5, c.p50, c.p95, c.max] {
                            ui.label(format!("{v:.4}"));
                        }
                    }
                    None => {
                        for _ in 0..7 {
                            ui.label("-");
                        }
                    }
                }
                ui.label(s.stats.valid.to_string());
                ui.end_row();
            }
        });
}

/// The pairs under the observation and over every observation.
fn pairs_table(ui: &mut egui::Ui, n: &RegionObservation, all: Option<&AllObservations>) {
    egui::Grid::new("region pairs")
        .striped(true)
        .show(ui, |ui| {
            for h in ["pair", "MAD", "RMSE", "over"] {
                ui.strong(h);
            }
            ui.end_row();
            for (title, mad, rmse, count) in &n.pairs {
                ui.label(title);
                ui.label(format!("{mad:.5}"));
                ui.label(format!("{rmse:.5}"));
                ui.label(format!("{count} px, this observation"));
                ui.end_row();
            }
            // FLIP of the images as shown (docs/metrics.md#perceptual-errors).
            for (title, mean) in &n.flip {
                ui.label(format!("FLIP {title}"));
                ui.label(mean.map_or_else(|| "-".to_string(), |m| format!("{m:.4}")));
                ui.label("");
                ui.label("as shown, this observation");
                ui.end_row();
            }
            if let Some((rows, observations)) = all {
                for (key, mad, rmse) in rows {
                    ui.label(pair_label(key));
                    ui.label(format!("{mad:.5}"));
                    ui.label(format!("{rmse:.5}"));
                    ui.label(format!("{observations} observations"));
                    ui.end_row();
                }
            } else {
                ui.weak("every observation: computing…");
                ui.end_row();
            }
        });
}

/// A pair key of the report as the panels label it.
fn pair_label(key: &str) -> String {
    match key {
        "learned_reference" => "OURS vs REF".into(),
        "measured_reference" => "MEAS vs REF".into(),
        "measured_learned" => "MEAS vs OURS".into(),
        other => other.into(),
    }
}

/// The sources' histograms overlaid (values, then errors on their own range).
fn histogram_plot(ui: &mut egui::Ui, n: &RegionObservation, log: bool) {
    let colours = [
        egui::Color32::from_gray(220),
        egui::Color32::from_rgb(240, 140, 60),
        egui::Color32::from_rgb(60, 160, 240),
        egui::Color32::from_rgb(120, 200, 90),
        egui::Color32::from_rgb(200, 90, 200),
    ];
    for (id, errors) in [("region values", false), ("region errors", true)] {
        egui_plot::Plot::new(id)
            .height(85.0)
            .legend(egui_plot::Legend::default())
            .x_axis_label(if errors {
                "|MEAS - fit|"
            } else {
                "reflectance factor"
            })
            .y_axis_label(if log { "log10 count" } else { "count" })
            .show(ui, |plot| {
                for (k, s) in n.sources.iter().filter(|s| s.error == errors).enumerate() {
                    let pts: Vec<[f64; 2]> = s
                        .histogram
                        .counts
                        .iter()
                        .enumerate()
                        .map(|(b, &c)| {
                            let y = if log {
                                (c as f64 + 1.0).log10()
                            } else {
                                c as f64
                            };
                            [s.histogram.centre(b), y]
                        })
                        .collect();
                    plot.line(
                        egui_plot::Line::new(s.title.clone(), pts)
                            .color(colours[k % colours.len()]),
                    );
                }
            });
    }
}
