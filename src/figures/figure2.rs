//! Figure 2 as the window and the files draw it: the curves over the
//! materials, the held-out and noise-floor series, the marks and the legend.

/// Figure 2's curves: report key, label, colour (the window's figure uses them
/// too).
pub const PAIRS: [(&str, &str, egui::Color32); 3] = [
    (
        "learned_reference",
        "OURS vs REF",
        egui::Color32::from_rgb(60, 160, 240),
    ),
    (
        "measured_reference",
        "MEAS vs REF",
        egui::Color32::from_rgb(230, 120, 40),
    ),
    (
        "measured_learned",
        "MEAS vs OURS",
        egui::Color32::from_rgb(120, 200, 90),
    ),
];

/// One material's column of Figure 2.
#[derive(Clone, Debug, Default)]
pub struct Figure2Column {
    /// Its id (`matXXXX`), on the x axis.
    pub id: String,
    /// Its name, shown on hover.
    pub name: String,
    /// Its numbers by report key ([`PAIRS`]), or `None` while not evaluated.
    pub values: Option<std::collections::BTreeMap<String, f64>>,
    /// Flagged in triage (a red diamond).
    pub flagged: bool,
    /// Ranked above the failure threshold (an orange ring).
    pub suspected: bool,
    /// Its numbers over the observations the fits never saw (`fit
    /// --hold-out`) by report key, where it has them: drawn dashed with
    /// [`Figure2Style::held_out`].
    pub held_out: Option<std::collections::BTreeMap<String, f64>>,
}

/// How Figure 2 is drawn.
#[derive(Clone, Copy, Debug)]
pub struct Figure2Style {
    /// RMSE instead of MAD (the y label).
    pub rmse: bool,
    /// A linear y axis instead of log10 (errors span decades: a failed lobe is
    /// 100 x a good one).
    pub linear: bool,
    /// Plot height in points.
    pub height: f32,
    /// What the reference role is called: REF (our reference fit), PANT (the
    /// vendor's AxF fit) or GT ([`crate::eval::FitRoles::reference_label`]).
    pub reference_label: &'static str,
    /// The failure threshold, drawn as a dashed line (the set view's worst-
    /// region threshold, in the same normalised units).
    pub threshold: Option<f64>,
    /// Draw each column's held-out numbers (MEAS vs REF and MEAS vs OURS over
    /// the observations the fits never saw) as dashed series beside them.
    pub held_out: bool,
    /// What the columns are sorted by, for the x axis's label.
    pub order: &'static str,
}

/// The noise floor's grey (MEAS vs GT, where the truth is known).
const NOISE_FLOOR_COLOUR: egui::Color32 = egui::Color32::from_rgb(150, 150, 150);

/// The measured pairs a held-out series is drawn for (OURS vs REF over the
/// observations both never saw is in the numbers, not drawn).
const HELD_OUT_PAIRS: [usize; 2] = [1, 2];

/// A curve's label with the reference role's name (`OURS vs REF` becomes
/// `OURS vs PANT` for a vendor fit).
#[must_use]
pub fn pair_label(label: &str, reference_label: &str) -> String {
    label.replace("REF", reference_label)
}

/// Figure 2's legend: the curves, the marks and the threshold there are.
fn legend(
    ui: &mut egui::Ui,
    columns: &[Figure2Column],
    style: &Figure2Style,
    any_held: bool,
    any_floor: bool,
) {
    let r = style.reference_label;
    ui.horizontal_wrapped(|ui| {
        for (_, name, colour) in PAIRS {
            ui.colored_label(colour, format!("— {}", pair_label(name, r)));
        }
        if columns.iter().any(|c| c.flagged) {
            ui.colored_label(egui::Color32::from_rgb(230, 60, 60), "red diamond: flagged");
        }
        if columns.iter().any(|c| c.suspected) {
            ui.colored_label(
                egui::Color32::from_rgb(255, 160, 40),
                "orange ring: likely failure",
            );
        }
        if style.threshold.is_some() {
            ui.colored_label(
                egui::Color32::from_rgb(255, 160, 40),
                "- - failure threshold",
            );
        }
        if any_floor {
            ui.colored_label(
                NOISE_FLOOR_COLOUR,
                ". . . dotted: MEAS vs GT, the noise floor",
            );
        }
        if any_held {
            ui.label("- - dashed: over the held-out observations (never fitted)");
        }
    });
}

/// Figure 2's points: per pair, its held-out twin, the noise floor, the
/// flagged and the suspected marks.
struct Points {
    pairs: Vec<Vec<[f64; 2]>>,
    held: Vec<Vec<[f64; 2]>>,
    floor: Vec<[f64; 2]>,
    flagged: Vec<[f64; 2]>,
    suspected: Vec<[f64; 2]>,
}

fn series_of(columns: &[Figure2Column], style: &Figure2Style, y: &dyn Fn(f64) -> f64) -> Points {
    let mut series: Vec<Vec<[f64; 2]>> = vec![Vec::new(); PAIRS.len()];
    let mut held: Vec<Vec<[f64; 2]>> = vec![Vec::new(); PAIRS.len()];
    let mut floor: Vec<[f64; 2]> = Vec::new();
    let (mut flagged, mut suspected) = (Vec::new(), Vec::new());
    for (pos, c) in columns.iter().enumerate() {
        let Some(nums) = &c.values else {
            continue;
        };
        if let Some(v) = nums.get(crate::eval::NOISE_FLOOR) {
            floor.push([pos as f64, y(*v)]);
        }
        for (j, (key, _, _)) in PAIRS.iter().enumerate() {
            if let Some(v) = nums.get(*key) {
                series[j].push([pos as f64, y(*v)]);
            }
            if style.held_out
                && let Some(v) = c.held_out.as_ref().and_then(|h| h.get(*key))
            {
                held[j].push([pos as f64, y(*v)]);
            }
        }
        let top = y(nums.values().copied().fold(0.0f64, f64::max));
        if c.flagged {
            flagged.push([pos as f64, top]);
        }
        if c.suspected {
            suspected.push([pos as f64, top]);
        }
    }
    Points {
        pairs: series,
        held,
        floor,
        flagged,
        suspected,
    }
}

/// Figure 2, as the window shows it and the file holds it: the three curves of
/// [`PAIRS`] over `columns` in their order, material ids along the x axis,
/// flagged and suspected materials marked. Returns the pointer's plot
/// coordinate (the window opens the material under a click).
pub fn figure2_plot(
    ui: &mut egui::Ui,
    id_salt: impl std::hash::Hash + std::fmt::Debug,
    columns: &[Figure2Column],
    style: Figure2Style,
) -> egui_plot::PlotResponse<Option<egui_plot::PlotPoint>> {
    let linear = style.linear;
    let y = move |v: f64| if linear { v } else { v.max(1e-6).log10() };
    let Points {
        pairs: series,
        held,
        floor,
        flagged,
        suspected,
    } = series_of(columns, &style, &y);
    // Both formatters outlive this call: they share one copy of the columns.
    let axis = std::sync::Arc::new(columns.to_vec());
    let hover = std::sync::Arc::clone(&axis);
    let what = if style.rmse { "RMSE" } else { "MAD" };
    let r = style.reference_label;
    // The legend above the plot, outside the data.
    legend(
        ui,
        columns,
        &style,
        held.iter().any(|h| !h.is_empty()),
        !floor.is_empty(),
    );
    let hover_r = r;
    egui_plot::Plot::new(id_salt)
        .height(style.height)
        // Both panels keep the MAD order (a material has the same column in
        // both), and say so.
        .x_axis_label(format!(
            "material (sorted by {})",
            style.order.replace("REF", r)
        ))
        .y_axis_label(if linear {
            format!("normalised {what}")
        } else {
            format!("normalised {what} (log scale)")
        })
        .y_grid_spacer(move |input| {
            if linear {
                egui_plot::log_grid_spacer(10)(input)
            } else {
                super::log_grid_marks(input.bounds)
            }
        })
        .y_axis_formatter(move |mark, _range| {
            if linear {
                format!("{:.3}", mark.value)
            } else {
                super::log_value_label(mark.value)
            }
        })
        .x_axis_formatter(move |mark, _range| {
            let k = mark.value.round();
            if (mark.value - k).abs() < 1e-6 && k >= 0.0 {
                axis.get(k as usize)
                    .map(|c| c.id.clone())
                    .unwrap_or_default()
            } else {
                String::new()
            }
        })
        .label_formatter(move |hovered| {
            let p = match hovered {
                egui_plot::HoverPosition::NearDataPoint { position, .. }
                | egui_plot::HoverPosition::Elsewhere { position } => *position,
            };
            let c = hover.get(p.x.round().max(0.0) as usize)?;
            let nums = c.values.as_ref()?;
            let f = |k: &str| {
                let held = c
                    .held_out
                    .as_ref()
                    .and_then(|h| h.get(k))
                    .map_or(String::new(), |v| format!(" (held out {v:.4})"));
                nums.get(k)
                    .map_or("-".to_string(), |v| format!("{v:.4}{held}"))
            };
            let floor = nums
                .get(crate::eval::NOISE_FLOOR)
                .map_or(String::new(), |v| {
                    format!("\nMEAS vs GT (noise floor) {v:.4}")
                });
            Some(format!(
                "{} {}\nOURS vs {hover_r} {}\nMEAS vs {hover_r} {}\nMEAS vs OURS {}{floor}",
                c.id,
                c.name,
                f("learned_reference"),
                f("measured_reference"),
                f("measured_learned")
            ))
        })
        .show(ui, |plot| {
            if !floor.is_empty() {
                plot.line(
                    egui_plot::Line::new("MEAS vs GT (noise floor)", floor.clone())
                        .color(NOISE_FLOOR_COLOUR)
                        .style(egui_plot::LineStyle::dotted_dense()),
                );
            }
            if let Some(t) = style.threshold {
                plot.hline(
                    egui_plot::HLine::new("failure threshold", y(t))
                        .color(egui::Color32::from_rgb(255, 160, 40))
                        .style(egui_plot::LineStyle::dashed_loose()),
                );
            }
            for (j, (_, name, colour)) in PAIRS.iter().enumerate() {
                let name = pair_label(name, r);
                plot.line(egui_plot::Line::new(name.clone(), series[j].clone()).color(*colour));
                plot.points(
                    egui_plot::Points::new(name.clone(), series[j].clone())
                        .color(*colour)
                        .radius(3.0),
                );
                if HELD_OUT_PAIRS.contains(&j) && !held[j].is_empty() {
                    plot.line(
                        egui_plot::Line::new(format!("{name} (held out)"), held[j].clone())
                            .color(*colour)
                            .style(egui_plot::LineStyle::dashed_dense()),
                    );
                }
            }
            if !flagged.is_empty() {
                plot.points(
                    egui_plot::Points::new("flagged", flagged)
                        .shape(egui_plot::MarkerShape::Diamond)
                        .radius(6.0)
                        .color(egui::Color32::from_rgb(230, 60, 60)),
                );
            }
            if !suspected.is_empty() {
                plot.points(
                    egui_plot::Points::new("likely failure", suspected)
                        .shape(egui_plot::MarkerShape::Circle)
                        .filled(false)
                        .radius(8.0)
                        .color(egui::Color32::from_rgb(255, 160, 40)),
                );
            }
            plot.pointer_coordinate()
        })
}
