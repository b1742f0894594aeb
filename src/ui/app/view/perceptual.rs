//! The errors tab's perceptual maps (docs/metrics.md#perceptual-errors): FLIP
//! or Delta E 2000 between MEAS and each fit (and OURS against REF) under the
//! current observation at the current exposure, computed on a worker
//! (restarted when the observation, the exposure or the fits change), drawn
//! in FLIP's magma colours with a colour bar and hover values.

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::metrics::perceptual::{
    Perceptual, Source as Side, magma, mean_finite, observation_map, scale_top,
};
use crate::ui::maps_view::{ColourBar, colour_bar_ui};

/// One map: its title, its values (NaN where none) and its mean.
type Map = (String, Vec<f32>, Option<f64>);

/// What the maps were computed for: material, observation, exposure (bits),
/// fits, kind.
type PerceptualKey = (std::path::PathBuf, usize, u32, u64, Perceptual);

/// The perceptual maps' state.
#[derive(Default)]
pub(in crate::ui::app) struct PerceptualView {
    /// The map shown instead of the GPU heat maps (`None`: those).
    pub(in crate::ui::app) kind: Option<Perceptual>,
    job: Option<(PerceptualKey, Job<Vec<Map>>)>,
    shown: Option<(PerceptualKey, Vec<(Map, egui::TextureHandle)>)>,
}

impl PerceptualView {
    /// Its job, for the window's registry.
    pub(in crate::ui::app) fn job(&self) -> Option<&dyn crate::ui::jobs::RunningJob> {
        self.job
            .as_ref()
            .map(|(_, j)| j as &dyn crate::ui::jobs::RunningJob)
    }
}

impl MaterialView {
    /// The errors tab's choice between the GPU heat maps and a perceptual map.
    pub(in crate::ui::app) fn perceptual_choice_ui(&mut self, ui: &mut egui::Ui) {
        let label = |k: Option<Perceptual>| match k {
            None => "off",
            Some(Perceptual::Flip) => "FLIP",
            Some(Perceptual::DeltaE2000) => "ΔE 2000",
        };
        let kind = &mut self.perceptual.kind;
        egui::ComboBox::from_id_salt("perceptual")
            .selected_text(label(*kind))
            .show_ui(ui, |ui| {
                for k in [None, Some(Perceptual::Flip), Some(Perceptual::DeltaE2000)] {
                    ui.selectable_value(kind, k, label(k));
                }
            })
            .response
            .accessible_name("Perceptual error")
            .on_hover_text(
                "FLIP (NVIDIA) on the images as displayed, or CIEDE2000 of the linear colours (D65 white), at the current exposure",
            );
    }

    /// The perceptual maps in place of the heat maps.
    pub(in crate::ui::app) fn perceptual_panels(
        &mut self,
        cx: &ViewContext,
        ui: &mut egui::Ui,
        slots: &[(String, Arc<SvbrdfMaps>)],
    ) {
        let Some(kind) = self.perceptual.kind else {
            return;
        };
        let loaded = cx.loaded;
        let material = loaded.material.clone();
        let key: PerceptualKey = (
            material.files.dir.clone(),
            self.observation,
            self.exposure.to_bits(),
            cx.fits_version,
            kind,
        );
        let p = &mut self.perceptual;
        if let Some((k, job)) = &mut p.job
            && let Some(done) = job.poll()
        {
            let k = k.clone();
            p.job = None;
            if let Ok(maps) = done {
                let textures = maps
                    .into_iter()
                    .map(|m| {
                        let t = ui.ctx().load_texture(
                            format!("perceptual {}", m.0),
                            coloured(&m.1, material.width, material.height, kind),
                            egui::TextureOptions::NEAREST,
                        );
                        (m, t)
                    })
                    .collect();
                p.shown = Some((k, textures));
            }
        }
        let fresh = p.shown.as_ref().is_some_and(|(k, _)| *k == key);
        if !fresh && p.job.as_ref().is_none_or(|(k, _)| *k != key) {
            if let Some((_, j)) = p.job.take() {
                j.cancel();
            }
            let fits: Vec<(String, Arc<SvbrdfMaps>)> = slots
                .iter()
                .map(|(n, m)| (fit_title(n), m.clone()))
                .collect();
            let find = |role: FitRole| slots.iter().position(|(n, _)| role.is(n));
            let pair = find(FitRole::Learned).zip(find(FitRole::Reference));
            let (k, exposure) = (self.observation, self.exposure);
            p.job = Some((
                key.clone(),
                Job::spawn(
                    ui.ctx(),
                    "perceptual",
                    format!("{} maps", label_of(kind)),
                    cx.generation,
                    move |h| {
                        let mut out = Vec::new();
                        for (t, m) in &fits {
                            if h.cancelled() {
                                return Err(crate::ui::jobs::JobError::Cancelled);
                            }
                            let map = observation_map(
                                &material,
                                k,
                                (Side::Measured, Side::Fit(m)),
                                kind,
                                exposure,
                            )
                            .unwrap_or_default();
                            let mean = mean_finite(&map);
                            out.push((format!("{}(MEAS, {t})", label_of(kind)), map, mean));
                        }
                        if let Some((l, r)) = pair {
                            let map = observation_map(
                                &material,
                                k,
                                (Side::Fit(&fits[r].1), Side::Fit(&fits[l].1)),
                                kind,
                                exposure,
                            )
                            .unwrap_or_default();
                            let mean = mean_finite(&map);
                            out.push((
                                format!("{}({}, {})", label_of(kind), fits[r].0, fits[l].0),
                                map,
                                mean,
                            ));
                        }
                        Ok(out)
                    },
                ),
            ));
        }
        let top = scale_top(kind);
        let bar = ColourBar {
            colour: magma,
            ticks: ["0".into(), format!("{}", top / 2.0), format!("{top}")],
            unit: if kind == Perceptual::Flip { "" } else { "ΔE" },
        };
        ui.horizontal(|ui| {
            ui.label(match kind {
                Perceptual::Flip => "FLIP (0: the same, 1: most different) of the images as displayed at this exposure",
                Perceptual::DeltaE2000 => "ΔE 2000 of the linear colours at this exposure, D65 white (1: just noticeable)",
            });
            colour_bar_ui(ui, &bar, 160.0);
        });
        let Some((k, shown)) = &self.perceptual.shown else {
            ui.weak("computing the perceptual maps…");
            return;
        };
        if *k != key {
            ui.weak("updating…");
        }
        let n = shown.len().max(1) as f32;
        let side = ((ui.available_width() - 8.0 * n) / n).clamp(48.0, 384.0);
        ui.horizontal_top(|ui| {
            for ((title, map, mean), t) in shown {
                ui.vertical(|ui| {
                    ui.strong(title);
                    let aspect = t.size()[1] as f32 / t.size()[0] as f32;
                    let r = ui.image((t.id(), egui::vec2(side, side * aspect)));
                    if let Some(p) = r.hover_pos() {
                        let f = (p - r.rect.min) / r.rect.size();
                        let (w, h) = (t.size()[0], t.size()[1]);
                        let (c, row) = ((f.x * w as f32) as usize, (f.y * h as f32) as usize);
                        if let Some(v) = (c < w && row < h).then(|| map.get(row * w + c)).flatten()
                        {
                            r.on_hover_text(if v.is_finite() {
                                format!("({c}, {row}): {v:.4}")
                            } else {
                                format!("({c}, {row}): no value")
                            });
                        }
                    }
                    ui.small(mean.map_or_else(
                        || "no pixel has both".to_string(),
                        |m| format!("mean {m:.4}"),
                    ));
                });
            }
        });
    }
}

fn label_of(kind: Perceptual) -> &'static str {
    match kind {
        Perceptual::Flip => "FLIP",
        Perceptual::DeltaE2000 => "ΔE",
    }
}

/// A map in magma over [0, top], dark grey where no value.
fn coloured(map: &[f32], w: usize, h: usize, kind: Perceptual) -> egui::ColorImage {
    let top = scale_top(kind);
    let mut rgba = Vec::with_capacity(w * h * 4);
    for i in 0..w * h {
        let v = map.get(i).copied().unwrap_or(f32::NAN);
        let [r, g, b] = if v.is_finite() {
            magma(v / top)
        } else {
            [40, 40, 40]
        };
        rgba.extend([r, g, b, 255]);
    }
    egui::ColorImage::from_rgba_unmultiplied([w, h], &rgba)
}
