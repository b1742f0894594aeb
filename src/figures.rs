//! The seed's Figures 2 and 3 as PNG files, for `eval` on machines without a
//! display or GPU: the figures are laid out with egui and egui_plot exactly as
//! on screen, and egui's triangles are rasterised here on the CPU (vertex
//! colours, the font atlas and image textures, premultiplied alpha, clip
//! rectangles).

use crate::eval::Report;
use crate::io::error::{FormatError, Result};
use crate::io::fits::{fit_path, read_any_fit};
use crate::io::ubofab::{LoadOptions, Material};
use crate::rerender;
use std::path::Path;

mod render;
mod svg;
mod ticks;

pub use render::render_ui_png;
pub use svg::render_ui_svg;
pub use ticks::{log_grid_marks, log_tick_label, log_value_label};

mod figure2;
pub use figure2::{Figure2Column, Figure2Style, PAIRS, figure2_plot, pair_label};

/// How the figures of a report are made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FigureOptions {
    /// The observation (index) of Figure 3's crops.
    pub observation: usize,
    /// Figure 2 also draws the held-out series ([`Figure2Style::held_out`]).
    pub held_out: bool,
}

/// The x axis's label of Figure 2 in the report's order
/// ([`crate::eval::figure2_order`]).
pub const FIGURE2_ORDER: &str = "OURS vs REF MAD";

/// A set's name as figures title it: its folder's name, not the path it
/// has on one machine.
#[must_use]
pub fn set_name(set: &str) -> String {
    Path::new(set)
        .file_name()
        .map_or_else(|| set.to_string(), |n| n.to_string_lossy().into_owned())
}

/// The file formats of the figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FigureFormat {
    /// A raster image.
    Png,
    /// A vector image whose text stays text.
    Svg,
}

impl FigureFormat {
    /// Both, in the order `eval` writes them.
    pub const ALL: [Self; 2] = [Self::Png, Self::Svg];

    /// The file extension.
    #[must_use]
    pub fn extension(self) -> &'static str {
        match self {
            Self::Png => "png",
            Self::Svg => "svg",
        }
    }

    /// Lays out `build` in a `width` x `height` page and writes it.
    #[must_use]
    pub fn render(self, width: u32, height: u32, build: impl FnMut(&mut egui::Ui)) -> Vec<u8> {
        match self {
            Self::Png => render_ui_png(width, height, build),
            Self::Svg => render_ui_svg(width, height, build),
        }
    }
}

/// Figure 2 of a report as a PNG (see [`figure2`]).
#[must_use]
pub fn figure2_png(report: &Report) -> Vec<u8> {
    figure2(report, FigureFormat::Png, false)
}

/// Figure 2 of a report: MAD (top) and RMSE (bottom) per material in the
/// report's order, drawn by [`figure2_plot`] as in the window, in the light
/// theme; with `held_out`, the held-out series where the report has them.
#[must_use]
pub fn figure2(report: &Report, format: FigureFormat, held_out: bool) -> Vec<u8> {
    let n = report.materials.len();
    let width = (220 + 60 * n).clamp(700, 2400) as u32;
    let columns = |rmse: bool| -> Vec<Figure2Column> {
        report
            .materials
            .iter()
            .map(|m| Figure2Column {
                id: m.name.clone(),
                name: String::new(),
                values: Some(if rmse { m.rmse.clone() } else { m.mad.clone() }),
                flagged: false,
                suspected: false,
                held_out: m.held_out.as_ref().map(|h| {
                    if rmse {
                        h.rmse_held_out.clone()
                    } else {
                        h.mad_held_out.clone()
                    }
                }),
            })
            .collect()
    };
    format.render(width, 720, |ui| {
        ui.heading(format!(
            "Figure 2: {} ({} materials, {} = {}, OURS = {})",
            set_name(&report.set),
            n,
            report.fits.reference_label(),
            report.fits.reference,
            report.fits.learned
        ));
        for rmse in [false, true] {
            figure2_plot(
                ui,
                ("figure 2", rmse),
                &columns(rmse),
                Figure2Style {
                    reference_label: report.fits.reference_label(),
                    threshold: None,
                    rmse,
                    linear: false,
                    height: 300.0,
                    held_out,
                    order: FIGURE2_ORDER,
                },
            );
        }
    })
}

/// Figure 3 as a PNG (see [`figure3`]).
#[must_use]
pub fn figure3_png(report: &Report, crops: &[Vec<(String, egui::ColorImage)>]) -> Vec<u8> {
    figure3(report, crops, FigureFormat::Png)
}

/// Figure 3: MEAS / REF / OURS crops (`crops[k]`, in the report's order) of
/// every material, with its name.
#[must_use]
pub fn figure3(
    report: &Report,
    crops: &[Vec<(String, egui::ColorImage)>],
    format: FigureFormat,
) -> Vec<u8> {
    let n = report.materials.len();
    let cols = 4usize;
    let rows = n.div_ceil(cols).max(1);
    let height = (60 + rows * 126) as u32;
    let mut textures: Vec<Vec<(String, egui::TextureHandle)>> = Vec::new();
    format.render(4 * 260, height, |ui| {
        if textures.is_empty() {
            textures = crops
                .iter()
                .enumerate()
                .map(|(k, imgs)| {
                    imgs.iter()
                        .enumerate()
                        .map(|(j, (title, img))| {
                            (
                                title.clone(),
                                ui.ctx().load_texture(
                                    format!("crop-{k}-{j}"),
                                    img.clone(),
                                    egui::TextureOptions::NEAREST,
                                ),
                            )
                        })
                        .collect()
                })
                .collect();
        }
        ui.heading(format!(
            "Figure 3: MEAS / {} / OURS of {} ({n} materials)",
            report.fits.reference_label(),
            set_name(&report.set)
        ));
        egui::Grid::new("figure 3")
            .spacing([12.0, 8.0])
            .show(ui, |ui| {
                for (k, m) in report.materials.iter().enumerate() {
                    ui.vertical(|ui| {
                        ui.label(&m.name);
                        // Each crop under its column's label (MEAS, the
                        // reference role, OURS: a material may lack a fit).
                        ui.horizontal(|ui| {
                            for (title, t) in textures.get(k).into_iter().flatten() {
                                ui.vertical(|ui| {
                                    ui.small(title);
                                    ui.image((t.id(), egui::vec2(76.0, 76.0)));
                                });
                            }
                        });
                    });
                    if k % cols == cols - 1 {
                        ui.end_row();
                    }
                }
            });
    })
}

/// The overview crop size (pixels).
const THUMB: usize = 64;

fn crop(values: &[f32], w: usize, h: usize, exposure: f32) -> egui::ColorImage {
    let (cw, ch) = (w.min(THUMB), h.min(THUMB));
    let (x0, y0) = ((w - cw) / 2, (h - ch) / 2);
    let mut rgb = Vec::with_capacity(cw * ch * 3);
    for y in y0..y0 + ch {
        for x in x0..x0 + cw {
            let v = values[y * w + x];
            if v < 0.0 {
                rgb.extend(rerender::INVALID_SRGB8);
            } else {
                rgb.extend(rerender::tonemap_srgb8([v; 3], exposure));
            }
        }
    }
    egui::ColorImage::from_rgb([cw, ch], &rgb)
}

/// MEAS, REF (or PANT, GT: `reference_label`) and OURS crops (the centre 64 x 64 pixels) of a material under
/// observation `observation`; fits missing or of another size are left out.
#[must_use]
pub fn crops(
    m: &Material,
    (reference_label, reference): (&str, Option<&crate::model::SvbrdfMaps>),
    learned: Option<&crate::model::SvbrdfMaps>,
    observation: usize,
) -> Vec<(String, egui::ColorImage)> {
    let obs = crate::io::images::observations(m);
    let mut thumbs = Vec::new();
    if let Some(image) = obs.get(observation.min(obs.len().saturating_sub(1))) {
        let (w, h) = (m.width, m.height);
        let mut values = vec![0.0; w * h];
        image.values_into(m, &mut values);
        thumbs.push(("MEAS".to_string(), crop(&values, w, h, 0.0)));
        for (title, maps) in [(reference_label, reference), ("OURS", learned)] {
            if let Some(maps) = maps.filter(|f| (f.width, f.height) == (w, h)) {
                rerender::render_observation(maps, &m.xyz_mm, &image.geometry, &mut values);
                thumbs.push((title.to_string(), crop(&values, w, h, 0.0)));
            }
        }
    }
    thumbs
}

/// The MEAS / REF / OURS crops of the material folder `dir` (Figure 3).
pub fn material_crops(
    dir: &std::path::Path,
    roles: &crate::eval::FitRoles,
    observation: usize,
) -> Result<Vec<(String, egui::ColorImage)>, String> {
    let m =
        Material::load(dir, LoadOptions::default(), &mut |_| true).map_err(|e| e.to_string())?;
    let fit = |name: &str| read_any_fit(&fit_path(dir, name)).ok();
    let (r, l) = (fit(&roles.reference), fit(&roles.learned));
    Ok(crops(
        &m,
        (roles.reference_label(), r.as_ref()),
        l.as_ref(),
        observation,
    ))
}

/// Figures 2 and 3 of a report as files beside `report_path` (same stem):
/// `.figure2.png`, `.figure2.svg`, `.figure3.png`, `.figure3.svg`.
pub fn figure_files(
    report: &Report,
    report_path: &Path,
    options: &FigureOptions,
) -> Result<Vec<(std::path::PathBuf, Vec<u8>)>> {
    // Named from the report's whole stem, as its CSV is (`a.report.json` gives
    // `a.report.csv` and `a.report.figure2.png`), so two reports never share
    // a figure.
    let stem_name = report_path
        .file_stem()
        .map_or_else(|| "report".into(), |s| s.to_string_lossy().into_owned());
    let named = |suffix: String| report_path.with_file_name(format!("{stem_name}.{suffix}"));
    let set = Path::new(&report.set);
    let mut crops = Vec::with_capacity(report.materials.len());
    for m in &report.materials {
        crops.push(
            material_crops(&set.join(&m.name), &report.fits, options.observation)
                .map_err(|e| FormatError::invalid(set.join(&m.name), e))?,
        );
    }
    let mut out = Vec::with_capacity(4);
    for f in FigureFormat::ALL {
        let ext = f.extension();
        out.push((
            named(format!("figure2.{ext}")),
            figure2(report, f, options.held_out),
        ));
    }
    for f in FigureFormat::ALL {
        let ext = f.extension();
        out.push((named(format!("figure3.{ext}")), figure3(report, &crops, f)));
    }
    Ok(out)
}

/// Writes the figures beside a report (see [`figure_files`]) by the output
/// rules, as a replacement of our own earlier figures. Returns their paths.
pub fn write_figures(
    report: &Report,
    report_path: &Path,
    options: &FigureOptions,
) -> Result<Vec<std::path::PathBuf>> {
    let files = figure_files(report, report_path, options)?;
    let paths = files.iter().map(|f| f.0.clone()).collect();
    crate::io::output::prepare(
        &files[0].0,
        crate::io::output::OutputKind::Report,
        &crate::io::output::OutputOptions::replace_own(),
    )?
    .write_files(&files)?;
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_are_numbers_at_decades_and_their_2_and_5() {
        assert_eq!(log_tick_label(-2.0), "0.01");
        assert_eq!(log_tick_label(0.0), "1");
        assert_eq!(log_tick_label(1.0), "10");
        assert_eq!(log_tick_label(-12.0), "1e-12");
        assert_eq!(log_tick_label(0.02f64.log10()), "0.02");
        assert_eq!(log_tick_label(-1.3), "0.05");
        assert_eq!(log_tick_label(-1.7), "0.02");
        assert_eq!(log_tick_label(-0.999_999), "0.1");
        assert_eq!(log_tick_label(-2.5), "");
        assert_eq!(log_tick_label(f64::NAN), "");
        assert_eq!(pair_label("OURS vs REF", "PANT"), "OURS vs PANT");
    }

    /// Figure 2's own grid: at least 3 labelled marks (those egui_plot labels:
    /// a decade's step) whatever the range, each label the number it stands
    /// for.
    #[test]
    fn figure_2_has_three_labelled_ticks_whatever_the_range() {
        let labelled = |lo: f64, hi: f64| -> Vec<String> {
            log_grid_marks((lo, hi))
                .into_iter()
                .filter(|m| m.step_size >= 1.0)
                .map(|m| log_value_label(m.value))
                .collect()
        };
        // 3 materials: 0.001 .. 0.05.
        assert_eq!(
            labelled(-3.05, -1.25),
            ["0.001", "0.002", "0.005", "0.01", "0.02", "0.05"]
        );
        // Many decades: the decades alone.
        assert_eq!(labelled(-4.2, 0.1), ["0.0001", "0.001", "0.01", "0.1", "1"]);
        // Under a decade, and under a tenth of one.
        assert_eq!(
            labelled(-2.2, -1.9),
            ["0.007", "0.008", "0.009", "0.01", "0.011", "0.012"]
        );
        let tiny = labelled(-2.2, -2.18);
        assert!(tiny.len() >= 3, "{tiny:?}");
        for (lo, hi) in [
            (-2.31, -2.3),
            (-0.5, 0.4),
            (1.0, 1.2),
            (-7.3, -6.9),
            (-3.0, -2.0),
        ] {
            let l = labelled(lo, hi);
            assert!(l.len() >= 3, "{lo} {hi}: {l:?}");
            assert!(l.iter().all(|t| !t.is_empty()), "{l:?}");
        }
        assert_eq!(log_value_label(0.025f64.log10()), "0.025");
        assert_eq!(log_value_label(-6.0), "1e-6");
        assert_eq!(log_value_label(2.5e-6f64.log10()), "2.5e-6");
        assert_eq!(log_value_label(2.0), "100");
    }
}
