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
use std::collections::HashMap;
use std::path::Path;

/// An RGBA8 canvas.
struct Canvas {
    w: usize,
    h: usize,
    px: Vec<[f32; 4]>,
}

fn sample(t: &egui::ColorImage, uv: egui::Pos2) -> [f32; 4] {
    let (w, h) = (t.size[0], t.size[1]);
    let x = ((uv.x * w as f32) as isize).clamp(0, w as isize - 1) as usize;
    let y = ((uv.y * h as f32) as isize).clamp(0, h as isize - 1) as usize;
    let c = t.pixels[y * w + x];
    [
        f32::from(c.r()) / 255.0,
        f32::from(c.g()) / 255.0,
        f32::from(c.b()) / 255.0,
        f32::from(c.a()) / 255.0,
    ]
}

impl Canvas {
    fn new(w: usize, h: usize, background: egui::Color32) -> Self {
        let b = [
            f32::from(background.r()) / 255.0,
            f32::from(background.g()) / 255.0,
            f32::from(background.b()) / 255.0,
            1.0,
        ];
        Self {
            w,
            h,
            px: vec![b; w * h],
        }
    }

    /// Rasterises one mesh (pixel coordinates) within `clip`.
    fn mesh(&mut self, mesh: &egui::Mesh, texture: Option<&egui::ColorImage>, clip: egui::Rect) {
        let x_lo = clip.min.x.max(0.0) as usize;
        let y_lo = clip.min.y.max(0.0) as usize;
        let x_hi = (clip.max.x.ceil() as usize).min(self.w);
        let y_hi = (clip.max.y.ceil() as usize).min(self.h);
        for tri in mesh.indices.chunks_exact(3) {
            let v = [
                &mesh.vertices[tri[0] as usize],
                &mesh.vertices[tri[1] as usize],
                &mesh.vertices[tri[2] as usize],
            ];
            let (p0, p1, p2) = (v[0].pos, v[1].pos, v[2].pos);
            let area = (p1.x - p0.x) * (p2.y - p0.y) - (p2.x - p0.x) * (p1.y - p0.y);
            if area.abs() < 1e-12 {
                continue;
            }
            let minx = (p0.x.min(p1.x).min(p2.x).floor().max(0.0) as usize).max(x_lo);
            let maxx = (p0.x.max(p1.x).max(p2.x).ceil() as usize).min(x_hi);
            let miny = (p0.y.min(p1.y).min(p2.y).floor().max(0.0) as usize).max(y_lo);
            let maxy = (p0.y.max(p1.y).max(p2.y).ceil() as usize).min(y_hi);
            for y in miny..maxy {
                for x in minx..maxx {
                    let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                    let w0 = ((p1.x - px) * (p2.y - py) - (p2.x - px) * (p1.y - py)) / area;
                    let w1 = ((p2.x - px) * (p0.y - py) - (p0.x - px) * (p2.y - py)) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < -1e-4 || w1 < -1e-4 || w2 < -1e-4 {
                        continue;
                    }
                    let mut c = [0.0f32; 4];
                    for (k, vert) in v.iter().enumerate() {
                        let wk = [w0, w1, w2][k];
                        let col = vert.color;
                        c[0] += wk * f32::from(col.r()) / 255.0;
                        c[1] += wk * f32::from(col.g()) / 255.0;
                        c[2] += wk * f32::from(col.b()) / 255.0;
                        c[3] += wk * f32::from(col.a()) / 255.0;
                    }
                    if let Some(t) = texture {
                        let uv = egui::pos2(
                            w0 * v[0].uv.x + w1 * v[1].uv.x + w2 * v[2].uv.x,
                            w0 * v[0].uv.y + w1 * v[1].uv.y + w2 * v[2].uv.y,
                        );
                        let s = sample(t, uv);
                        for j in 0..4 {
                            c[j] *= s[j];
                        }
                    }
                    // Premultiplied alpha over.
                    let d = &mut self.px[y * self.w + x];
                    for j in 0..3 {
                        d[j] = c[j] + d[j] * (1.0 - c[3]);
                    }
                }
            }
        }
    }

    fn png(&self) -> Vec<u8> {
        let mut rgb = Vec::with_capacity(self.w * self.h * 3);
        for p in &self.px {
            rgb.extend(
                p[..3]
                    .iter()
                    .map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8),
            );
        }
        crate::io::output::png_bytes(self.w, self.h, &rgb)
    }
}

/// Lays out `build` in a `width` x `height` point window (dark theme, 1 pixel
/// per point) and rasterises it to PNG bytes.
#[must_use]
pub fn render_ui_png(width: u32, height: u32, mut build: impl FnMut(&mut egui::Ui)) -> Vec<u8> {
    let ctx = egui::Context::default();
    // Figures for papers: the light theme.
    ctx.set_visuals(egui::Visuals::light());
    let input = || egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(width as f32, height as f32),
        )),
        ..Default::default()
    };
    let mut textures: HashMap<egui::TextureId, egui::ColorImage> = HashMap::new();
    let mut last = None;
    // A few passes: layout settles (plots size themselves on the second).
    for _ in 0..3 {
        let mut out = ctx.run_ui(input(), |ui| {
            egui::CentralPanel::default().show(ui, |ui| build(ui));
        });
        for (id, deltas) in &out.textures_delta.set {
            for delta in deltas {
                let egui::ImageData::Color(img) = &delta.image;
                match delta.pos {
                    None => {
                        textures.insert(*id, (**img).clone());
                    }
                    Some([x0, y0]) => {
                        if let Some(t) = textures.get_mut(id) {
                            for y in 0..img.size[1] {
                                for x in 0..img.size[0] {
                                    let (tx, ty) = (x0 + x, y0 + y);
                                    if tx < t.size[0] && ty < t.size[1] {
                                        t.pixels[ty * t.size[0] + tx] =
                                            img.pixels[y * img.size[0] + x];
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        // Applied above (the textures live in `textures`).
        out.textures_delta.clear();
        last = Some(out);
    }
    let out = last.expect("three passes ran");
    let prims = ctx.tessellate(out.shapes, 1.0);
    let mut canvas = Canvas::new(
        width as usize,
        height as usize,
        egui::Visuals::dark().panel_fill,
    );
    for p in prims {
        if let egui::epaint::Primitive::Mesh(mesh) = &p.primitive {
            canvas.mesh(mesh, textures.get(&mesh.texture_id), p.clip_rect);
        }
    }
    canvas.png()
}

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
}

/// A curve's label with the reference role's name (`OURS vs REF` becomes
/// `OURS vs PANT` for a vendor fit).
#[must_use]
pub fn pair_label(label: &str, reference_label: &str) -> String {
    label.replace("REF", reference_label)
}

/// The label of a tick on Figure 2's log10 axis: `10^-2` at whole exponents,
/// nothing between them (plain ASCII: every font has it, and SVG text stays
/// searchable).
#[must_use]
pub fn log_tick_label(exponent: f64) -> String {
    let k = exponent.round();
    if (exponent - k).abs() > 1e-6 || !k.is_finite() {
        return String::new();
    }
    format!("10^{}", k as i64)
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
    let mut series: Vec<Vec<[f64; 2]>> = vec![Vec::new(); PAIRS.len()];
    let (mut flagged, mut suspected) = (Vec::new(), Vec::new());
    for (pos, c) in columns.iter().enumerate() {
        let Some(nums) = &c.values else {
            continue;
        };
        for (j, (key, _, _)) in PAIRS.iter().enumerate() {
            if let Some(v) = nums.get(*key) {
                series[j].push([pos as f64, y(*v)]);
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
    // Both formatters outlive this call: they share one copy of the columns.
    let axis = std::sync::Arc::new(columns.to_vec());
    let hover = std::sync::Arc::clone(&axis);
    let what = if style.rmse { "RMSE" } else { "MAD" };
    let r = style.reference_label;
    // The legend above the plot, outside the data.
    ui.horizontal_wrapped(|ui| {
        for (_, name, colour) in PAIRS {
            ui.colored_label(colour, format!("— {}", pair_label(name, r)));
        }
        if columns.iter().any(|c| c.flagged) {
            ui.colored_label(egui::Color32::from_rgb(230, 60, 60), "red diamond: flagged");
        }
        if columns.iter().any(|c| c.suspected) {
            ui.colored_label(egui::Color32::from_rgb(255, 160, 40), "orange ring: likely failure");
        }
        if style.threshold.is_some() {
            ui.colored_label(egui::Color32::from_rgb(255, 160, 40), "- - failure threshold");
        }
    });
    let hover_r = r;
    egui_plot::Plot::new(id_salt)
        .height(style.height)
        .x_axis_label(format!("material (sorted by OURS vs {r} {what})"))
        .y_axis_label(if linear {
            format!("normalised {what}")
        } else {
            format!("normalised {what} (log scale)")
        })
        .y_axis_formatter(move |mark, _range| {
            if linear {
                format!("{:.3}", mark.value)
            } else {
                log_tick_label(mark.value)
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
            let f = |k: &str| nums.get(k).map_or("-".to_string(), |v| format!("{v:.4}"));
            Some(format!(
                "{} {}\nOURS vs {hover_r} {}\nMEAS vs {hover_r} {}\nMEAS vs OURS {}",
                c.id,
                c.name,
                f("learned_reference"),
                f("measured_reference"),
                f("measured_learned")
            ))
        })
        .show(ui, |plot| {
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
                    egui_plot::Points::new(name, series[j].clone())
                        .color(*colour)
                        .radius(3.0),
                );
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

/// Figure 2 of a report as a PNG: MAD (top) and RMSE (bottom) per material in
/// the report's order, drawn by [`figure2_plot`] as in the window.
#[must_use]
pub fn figure2_png(report: &Report) -> Vec<u8> {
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
            })
            .collect()
    };
    render_ui_png(width, 720, |ui| {
        ui.heading(format!(
            "Figure 2: {} ({} materials, {} = {}, OURS = {})",
            report.set,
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
                },
            );
        }
    })
}

/// Figure 3: MEAS / REF / OURS crops (`crops[k]`, in the report's order) of
/// every material, with its name.
#[must_use]
pub fn figure3_png(report: &Report, crops: &[Vec<egui::ColorImage>]) -> Vec<u8> {
    let n = report.materials.len();
    let cols = 4usize;
    let rows = n.div_ceil(cols).max(1);
    let height = (60 + rows * 110) as u32;
    let mut textures: Vec<Vec<egui::TextureHandle>> = Vec::new();
    render_ui_png(4 * 260, height, |ui| {
        if textures.is_empty() {
            textures = crops
                .iter()
                .enumerate()
                .map(|(k, imgs)| {
                    imgs.iter()
                        .enumerate()
                        .map(|(j, img)| {
                            ui.ctx().load_texture(
                                format!("crop-{k}-{j}"),
                                img.clone(),
                                egui::TextureOptions::NEAREST,
                            )
                        })
                        .collect()
                })
                .collect();
        }
        ui.heading(format!(
            "Figure 3: MEAS / {} / OURS of {} ({n} materials)",
            report.fits.reference_label(),
            report.set
        ));
        egui::Grid::new("figure 3")
            .spacing([12.0, 8.0])
            .show(ui, |ui| {
                for (k, m) in report.materials.iter().enumerate() {
                    ui.vertical(|ui| {
                        ui.label(&m.name);
                        ui.horizontal(|ui| {
                            for t in textures.get(k).into_iter().flatten() {
                                ui.image((t.id(), egui::vec2(76.0, 76.0)));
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
    let obs = rerender::observations(m);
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
) -> Result<Vec<egui::ColorImage>, String> {
    let m =
        Material::load(dir, LoadOptions::default(), &mut |_| true).map_err(|e| e.to_string())?;
    let fit = |name: &str| read_any_fit(&fit_path(dir, name)).ok();
    let (r, l) = (fit(&roles.reference), fit(&roles.learned));
    Ok(crops(
        &m,
        (roles.reference_label(), r.as_ref()),
        l.as_ref(),
        observation,
    )
    .into_iter()
    .map(|(_, img)| img)
    .collect())
}

/// Both figures of a report as files beside it (`REPORT.figure2.png`,
/// `REPORT.figure3.png`); Figure 3's crops at observation `observation`
/// (centre 64 x 64 pixels of each material).
pub fn figure_files(
    report: &Report,
    report_path: &Path,
    observation: usize,
) -> Result<[(std::path::PathBuf, Vec<u8>); 2]> {
    let stem = report_path.with_extension("");
    let p2 = stem.with_extension("figure2.png");
    let p3 = stem.with_extension("figure3.png");
    let f2 = figure2_png(report);
    let set = Path::new(&report.set);
    let mut crops = Vec::with_capacity(report.materials.len());
    for m in &report.materials {
        crops.push(
            material_crops(&set.join(&m.name), &report.fits, observation)
                .map_err(|e| FormatError::invalid(set.join(&m.name), e))?,
        );
    }
    Ok([(p2, f2), (p3, figure3_png(report, &crops))])
}

/// Writes both figures beside a report (see [`figure_files`]) by the output
/// rules, as a replacement of our own earlier figures.
pub fn write_figures(
    report: &Report,
    report_path: &Path,
    observation: usize,
) -> Result<[std::path::PathBuf; 2]> {
    let [f2, f3] = figure_files(report, report_path, observation)?;
    let paths = [f2.0.clone(), f3.0.clone()];
    crate::io::output::prepare(
        &f2.0,
        crate::io::output::OutputKind::Report,
        &crate::io::output::OutputOptions::replace_own(),
    )?
    .write_files(&[f2, f3])?;
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_are_powers_of_ten() {
        assert_eq!(log_tick_label(-2.0), "10^-2");
        assert_eq!(log_tick_label(0.0), "10^0");
        assert_eq!(log_tick_label(1.0), "10^1");
        assert_eq!(log_tick_label(-12.0), "10^-12");
        assert_eq!(log_tick_label(-2.5), "");
        assert_eq!(log_tick_label(f64::NAN), "");
        assert_eq!(pair_label("OURS vs REF", "PANT"), "OURS vs PANT");
    }
}
