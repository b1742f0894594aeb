//! The maps tab: each parameter map of a fit as an image, and the difference of
//! two fits' maps as a heat map with its scale.

use crate::gpu::inferno8;
use crate::metrics::angle_diff_mod_pi;
use crate::model::SvbrdfMaps;
use crate::rerender::linear_to_srgb;

/// One parameter map of docs/model.md#parameter-maps as shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapKind {
    /// a_d, sRGB.
    Diffuse,
    /// a_s x F0 (the specular colour at normal incidence), sRGB.
    Specular,
    /// F0, grey.
    F0,
    /// sigma_x, log scale 0.005..1 through the colour map.
    SigmaX,
    /// sigma_y, as sigma_x.
    SigmaY,
    /// The shading normal, (n + 1) / 2 as RGB.
    Normal,
    /// alpha, 0..pi through the colour map.
    Alpha,
    /// The heightmap, its range through the colour map.
    Height,
    /// The standard deviation of a parameter (`ParamSigma::NAMES[k]`), log
    /// scale through the colour map; its difference column is the two fits'
    /// difference in that parameter over their combined standard deviation.
    Uncertainty(usize),
    /// The standard deviation of a colour albedo (`COLOUR_SIGMA_NAMES[k]`:
    /// a_d R, G, B, then a_s x F0 R, G, B), log scale through the colour
    /// map; its difference column as [`Self::Uncertainty`]'s.
    ColourUncertainty(usize),
}

/// Per colour-albedo uncertainty channel: its label.
const COLOUR_UNCERTAINTY: [&str; 6] = [
    "sd a_d R",
    "sd a_d G",
    "sd a_d B",
    "sd a_s x F0 R",
    "sd a_s x F0 G",
    "sd a_s x F0 B",
];

/// The albedo channel of a colour sd: (a_s x F0 instead of a_d, channel).
fn colour_channel(k: usize) -> (bool, usize) {
    let k = k.min(5);
    (k >= 3, k % 3)
}

/// The colour sd of `m` at pixel `i`, channel `k`.
fn colour_sd(m: &SvbrdfMaps, i: usize, k: usize) -> Option<f32> {
    m.colour_uncertainty.as_ref().map(|u| u[i][k.min(5)])
}

/// One colour albedo channel of `m` at pixel `i` (a_s x F0 or a_d).
fn albedo(m: &SvbrdfMaps, i: usize, k: usize) -> f32 {
    match colour_channel(k) {
        (true, c) => m.specular[i][c] * m.f0[i],
        (false, c) => m.diffuse[i][c],
    }
}

/// Per uncertainty channel: the label, and the range shown on the log scale.
const UNCERTAINTY: [(&str, f32, f32); 7] = [
    ("sd normal (deg)", 0.1, 90.0),
    ("sd ln sigma_x", 0.01, 10.0),
    ("sd ln sigma_y", 0.01, 10.0),
    ("sd a_s x F0", 0.001, 1.0),
    ("sd a_d", 0.001, 1.0),
    ("sd F0", 0.001, 1.0),
    ("sd alpha (deg)", 0.1, 90.0),
];

/// The parameter an uncertainty channel is the standard deviation of.
const UNCERTAIN_OF: [MapKind; 7] = [
    MapKind::Normal,
    MapKind::SigmaX,
    MapKind::SigmaY,
    MapKind::Specular,
    MapKind::Diffuse,
    MapKind::F0,
    MapKind::Alpha,
];

impl MapKind {
    /// Every map in display order.
    pub const ALL: [Self; 21] = [
        Self::Diffuse,
        Self::Specular,
        Self::F0,
        Self::SigmaX,
        Self::SigmaY,
        Self::Normal,
        Self::Alpha,
        Self::Height,
        Self::Uncertainty(0),
        Self::Uncertainty(1),
        Self::Uncertainty(2),
        Self::Uncertainty(3),
        Self::Uncertainty(4),
        Self::Uncertainty(5),
        Self::Uncertainty(6),
        Self::ColourUncertainty(0),
        Self::ColourUncertainty(1),
        Self::ColourUncertainty(2),
        Self::ColourUncertainty(3),
        Self::ColourUncertainty(4),
        Self::ColourUncertainty(5),
    ];

    /// The map whose label is `label` (as the maps tab shows it); the error
    /// lists the labels there are.
    ///
    /// # Errors
    /// Where no map has that label.
    pub fn by_label(label: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|k| k.label() == label)
            .ok_or_else(|| {
                let all: Vec<String> = Self::ALL
                    .iter()
                    .map(|k| format!("{:?}", k.label()))
                    .collect();
                format!("{label:?} is no map; the maps are {}", all.join(", "))
            })
    }

    /// The label shown.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::Diffuse => "a_d",
            Self::Specular => "a_s",
            Self::F0 => "F0",
            Self::SigmaX => "sigma_x",
            Self::SigmaY => "sigma_y",
            Self::Normal => "normal",
            Self::Alpha => "alpha",
            Self::Height => "height",
            Self::Uncertainty(k) => UNCERTAINTY[k.min(6)].0,
            Self::ColourUncertainty(k) => COLOUR_UNCERTAINTY[k.min(5)],
        }
    }

    /// What the colours of a map mean.
    #[must_use]
    pub fn legend(self) -> &'static str {
        match self {
            Self::Diffuse => "linear RGB, sRGB-encoded",
            Self::Specular => "shown as a_s x F0, sRGB-encoded",
            Self::F0 => "0 (black) .. 1 (white)",
            Self::SigmaX | Self::SigmaY => "log scale 0.005 (dark) .. 1 (bright)",
            Self::Normal => "RGB = (n + 1) / 2",
            Self::Alpha => "cyclic hue: 0 and pi the same red, pi/2 cyan",
            Self::Height => "lowest (dark) .. highest (bright)",
            Self::Uncertainty(k) => match k {
                0 | 6 => {
                    "log scale 0.1 (dark) .. 90 degrees (bright); blank where the fit has none"
                }
                1 | 2 => "log scale 0.01 (dark) .. 10 (bright); blank where the fit has none",
                _ => "log scale 0.001 (dark) .. 1 (bright); blank where the fit has none",
            },
            Self::ColourUncertainty(_) => {
                "log scale 0.001 (dark) .. 1 (bright); blank where the fit has none"
            }
        }
    }

    /// The difference of two fits at pixel `i` in this map's natural unit.
    #[must_use]
    pub fn difference(self, a: &SvbrdfMaps, b: &SvbrdfMaps, i: usize) -> f32 {
        let max3 = |x: [f32; 3], y: [f32; 3]| {
            (x[0] - y[0])
                .abs()
                .max((x[1] - y[1]).abs())
                .max((x[2] - y[2]).abs())
        };
        match self {
            Self::Diffuse => max3(a.diffuse[i], b.diffuse[i]),
            Self::Specular => max3(
                a.specular[i].map(|c| c * a.f0[i]),
                b.specular[i].map(|c| c * b.f0[i]),
            ),
            Self::F0 => (a.f0[i] - b.f0[i]).abs(),
            Self::SigmaX => (a.sigma[i][0].ln() - b.sigma[i][0].ln()).abs(),
            Self::SigmaY => (a.sigma[i][1].ln() - b.sigma[i][1].ln()).abs(),
            Self::Normal => {
                let (n, m) = (a.normal[i], b.normal[i]);
                let d = (n[0] * m[0] + n[1] * m[1] + n[2] * m[2]).clamp(-1.0, 1.0);
                d.acos().to_degrees()
            }
            Self::Alpha => angle_diff_mod_pi(a.alpha[i], b.alpha[i]).to_degrees(),
            Self::Height => (a.height_map_mm[i] - b.height_map_mm[i]).abs(),
            Self::Uncertainty(k) => {
                // How many combined standard deviations apart the two fits
                // are (a fit without uncertainty counts as exact; NaN where
                // neither has one).
                let k = k.min(6);
                let s = |m: &SvbrdfMaps| m.uncertainty.as_ref().map(|u| u[i].to_array()[k]);
                let (sa, sb) = (s(a), s(b));
                if sa.is_none() && sb.is_none() {
                    return f32::NAN;
                }
                // Never below the scale's floor: a sd of 0 (a value at its
                // bound) would make any difference infinitely significant.
                let combined = (sa.unwrap_or(0.0).powi(2) + sb.unwrap_or(0.0).powi(2)).sqrt();
                UNCERTAIN_OF[k].difference(a, b, i) / combined.max(UNCERTAINTY[k].1)
            }
            Self::ColourUncertainty(k) => {
                let (sa, sb) = (colour_sd(a, i, k), colour_sd(b, i, k));
                if sa.is_none() && sb.is_none() {
                    return f32::NAN;
                }
                let combined = (sa.unwrap_or(0.0).powi(2) + sb.unwrap_or(0.0).powi(2)).sqrt();
                (albedo(a, i, k) - albedo(b, i, k)).abs() / combined.max(0.001)
            }
        }
    }

    /// This map's value at pixel `i` of `m` in words, with its unit (for the
    /// value under the cursor).
    #[must_use]
    pub fn value_text(self, m: &SvbrdfMaps, i: usize) -> String {
        if !m.is_valid(i) {
            return "not fitted".into();
        }
        let rgb = |c: [f32; 3]| format!("{:.3} {:.3} {:.3}", c[0], c[1], c[2]);
        match self {
            Self::Diffuse => rgb(m.diffuse[i]),
            Self::Specular => rgb(m.specular[i].map(|c| c * m.f0[i])),
            Self::F0 => format!("{:.3}", m.f0[i]),
            Self::SigmaX => format!("{:.4}", m.sigma[i][0]),
            Self::SigmaY => format!("{:.4}", m.sigma[i][1]),
            Self::Normal => {
                let n = m.normal[i];
                format!(
                    "({:.3}, {:.3}, {:.3}), zenith {:.1}°",
                    n[0],
                    n[1],
                    n[2],
                    n[2].clamp(-1.0, 1.0).acos().to_degrees()
                )
            }
            Self::Alpha => format!(
                "{:.1}°",
                m.alpha[i].rem_euclid(std::f32::consts::PI).to_degrees()
            ),
            Self::Height => format!("{:.4} mm", m.height_map_mm[i]),
            Self::Uncertainty(k) => m.uncertainty.as_ref().map_or_else(
                || "no uncertainty".into(),
                |u| format!("± {:.4}", u[i].to_array()[k.min(6)]),
            ),
            Self::ColourUncertainty(k) => colour_sd(m, i, k).map_or_else(
                || "no uncertainty".into(),
                |s| format!("{:.4} ± {s:.4}", albedo(m, i, k)),
            ),
        }
    }

    /// The difference shown at the top of the heat map, and its unit.
    #[must_use]
    pub fn difference_scale(self) -> (f32, &'static str) {
        match self {
            Self::Diffuse | Self::Specular | Self::F0 => (0.1, ""),
            Self::SigmaX | Self::SigmaY => (1.0, "in ln sigma"),
            Self::Normal | Self::Alpha => (20.0, "degrees"),
            Self::Height => (0.1, "mm"),
            Self::Uncertainty(_) | Self::ColourUncertainty(_) => (3.0, "combined sd"),
        }
    }
}

/// How the colours of a map (or of a difference) read as values: the strip
/// drawn under its label, with the values at its start, middle and end.
#[derive(Clone, Debug)]
pub struct ColourBar {
    /// The colour at `t` in [0, 1] (the map's own colour function).
    pub colour: fn(f32) -> [u8; 3],
    /// The values at t = 0, 1/2 and 1, as labelled.
    pub ticks: [String; 3],
    /// The values' unit ("" for none).
    pub unit: &'static str,
}

fn grey8(t: f32) -> [u8; 3] {
    [(t.clamp(0.0, 1.0) * 255.0 + 0.5) as u8; 3]
}

/// A log-scale bar from `lo` to `hi` (its middle the geometric mean).
fn log_bar(lo: f32, hi: f32, unit: &'static str) -> ColourBar {
    let tick = |v: f32| format!("{v}");
    ColourBar {
        colour: inferno8,
        ticks: [tick(lo), format!("{:.2}", (lo * hi).sqrt()), tick(hi)],
        unit,
    }
}

impl MapKind {
    /// The colour bar of this map's images (`None` for colour and normal
    /// maps, whose colours are the values themselves).
    #[must_use]
    pub fn colour_bar(self) -> Option<ColourBar> {
        Some(match self {
            Self::Diffuse | Self::Specular | Self::Normal => return None,
            Self::F0 => ColourBar {
                colour: grey8,
                ticks: ["0".into(), "0.5".into(), "1".into()],
                unit: "",
            },
            Self::SigmaX | Self::SigmaY => log_bar(0.005, 1.0, ""),
            Self::Alpha => ColourBar {
                colour: cyclic8,
                ticks: ["0".into(), "π/2".into(), "π".into()],
                unit: "rad",
            },
            Self::Height => ColourBar {
                colour: inferno8,
                ticks: ["lowest".into(), String::new(), "highest".into()],
                unit: "",
            },
            Self::Uncertainty(k) => {
                let (_, lo, hi) = UNCERTAINTY[k.min(6)];
                log_bar(lo, hi, if k == 0 || k == 6 { "deg" } else { "" })
            }
            Self::ColourUncertainty(_) => log_bar(0.001, 1.0, ""),
        })
    }

    /// The colour bar of the difference column (linear, 0 .. the scale).
    #[must_use]
    pub fn difference_bar(self) -> ColourBar {
        let (scale, unit) = self.difference_scale();
        ColourBar {
            colour: inferno8,
            ticks: ["0".into(), format!("{}", scale / 2.0), format!("{scale}")],
            unit,
        }
    }
}

/// Draws `bar` as a strip `width` wide with its ticks below.
pub fn colour_bar_ui(ui: &mut egui::Ui, bar: &ColourBar, width: f32) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(width, 8.0), egui::Sense::hover());
    let steps = 48;
    for s in 0..steps {
        let t0 = s as f32 / steps as f32;
        let [r, g, b] = (bar.colour)((s as f32 + 0.5) / steps as f32);
        let x0 = rect.left() + t0 * rect.width();
        let x1 = rect.left() + (s + 1) as f32 / steps as f32 * rect.width();
        ui.painter().rect_filled(
            egui::Rect::from_x_y_ranges(x0..=x1, rect.y_range()),
            0.0,
            egui::Color32::from_rgb(r, g, b),
        );
    }
    ui.allocate_ui(egui::vec2(width, 14.0), |ui| {
        ui.columns(3, |c| {
            c[0].small(&bar.ticks[0]);
            c[1].vertical_centered(|ui| ui.small(&bar.ticks[1]));
            c[2].with_layout(egui::Layout::right_to_left(egui::Align::Min), |ui| {
                ui.small(if bar.unit.is_empty() {
                    bar.ticks[2].clone()
                } else {
                    format!("{} {}", bar.ticks[2], bar.unit)
                })
            });
        });
    });
}

const INVALID: [u8; 3] = crate::rerender::INVALID_SRGB8;

/// A cyclic colour map for angles modulo pi (`t` in [0, 1) for [0, pi)): a hue
/// wheel at constant lightness, so an angle and its neighbour across 0 = pi
/// look alike, as they are.
#[must_use]
pub fn cyclic8(t: f32) -> [u8; 3] {
    let h = t.rem_euclid(1.0) * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    // Softened towards grey so that no hue shouts.
    [r, g, b].map(|c: f32| ((0.25 + 0.65 * c) * 255.0 + 0.5) as u8)
}

/// `kind` of `maps` as an RGB image (invalid pixels dim magenta).
#[must_use]
pub fn map_image(maps: &SvbrdfMaps, kind: MapKind) -> egui::ColorImage {
    let srgb = |c: [f32; 3]| c.map(|x| (linear_to_srgb(x) * 255.0 + 0.5) as u8);
    let (lo, hi) = maps
        .height_map_mm
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    let span = (hi - lo).max(1e-6);
    let log_sigma = |s: f32| (s.max(1e-6).ln() - 0.005f32.ln()) / (1.0f32.ln() - 0.005f32.ln());
    let mut rgb = Vec::with_capacity(maps.len() * 3);
    for i in 0..maps.len() {
        let c = if maps.is_valid(i) {
            match kind {
                MapKind::Diffuse => srgb(maps.diffuse[i]),
                MapKind::Specular => srgb(maps.specular[i].map(|c| c * maps.f0[i])),
                MapKind::F0 => {
                    let g = (maps.f0[i].clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
                    [g; 3]
                }
                MapKind::SigmaX => inferno8(log_sigma(maps.sigma[i][0])),
                MapKind::SigmaY => inferno8(log_sigma(maps.sigma[i][1])),
                MapKind::Normal => maps.normal[i].map(|x| ((x + 1.0) * 0.5 * 255.0 + 0.5) as u8),
                MapKind::Alpha => {
                    cyclic8(maps.alpha[i].rem_euclid(std::f32::consts::PI) / std::f32::consts::PI)
                }
                MapKind::Height => inferno8((maps.height_map_mm[i] - lo) / span),
                MapKind::Uncertainty(k) => match &maps.uncertainty {
                    Some(u) => {
                        let (_, lo, hi) = UNCERTAINTY[k.min(6)];
                        let v = u[i].to_array()[k.min(6)].max(lo);
                        inferno8((v / lo).ln() / (hi / lo).ln())
                    }
                    None => INVALID,
                },
                MapKind::ColourUncertainty(k) => match colour_sd(maps, i, k) {
                    Some(v) => {
                        let (lo, hi) = (0.001f32, 1.0f32);
                        inferno8((v.max(lo) / lo).ln() / (hi / lo).ln())
                    }
                    None => INVALID,
                },
            }
        } else {
            INVALID
        };
        rgb.extend(c);
    }
    egui::ColorImage::from_rgb([maps.width, maps.height], &rgb)
}

/// The difference of `a` and `b` in `kind` as a heat map (0 black, the scale of
/// [`MapKind::difference_scale`] bright), with the mean difference over pixels
/// valid in both.
#[must_use]
pub fn difference_image(a: &SvbrdfMaps, b: &SvbrdfMaps, kind: MapKind) -> (egui::ColorImage, f32) {
    let (scale, _) = kind.difference_scale();
    let mut rgb = Vec::with_capacity(a.len() * 3);
    let (mut sum, mut n) = (0.0f64, 0usize);
    for i in 0..a.len().min(b.len()) {
        let d = if a.is_valid(i) && b.is_valid(i) {
            kind.difference(a, b, i)
        } else {
            f32::NAN
        };
        if d.is_finite() {
            sum += f64::from(d);
            n += 1;
            rgb.extend(inferno8(d / scale));
        } else {
            rgb.extend(INVALID);
        }
    }
    let mean = if n > 0 { (sum / n as f64) as f32 } else { 0.0 };
    (egui::ColorImage::from_rgb([a.width, a.height], &rgb), mean)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::WardParams;

    #[test]
    fn every_map_is_found_by_its_label_and_an_unknown_one_lists_them() {
        for k in MapKind::ALL {
            assert_eq!(MapKind::by_label(k.label()), Ok(k));
        }
        let e = MapKind::by_label("sd sigma").unwrap_err();
        assert!(
            e.contains("\"sd ln sigma_y\"") && e.contains("\"a_d\""),
            "{e}"
        );
    }

    #[test]
    fn colour_bars_use_each_maps_own_colours_and_ends() {
        let m = maps(0.1);
        // The sigma map's pixel of sigma 1 has the bar's end colour, 0.005 its start.
        let bar = MapKind::SigmaX.colour_bar().unwrap();
        let mut at = m.clone();
        at.sigma[0] = [1.0, 1.0];
        at.sigma[1] = [0.005, 0.005];
        let img = map_image(&at, MapKind::SigmaX);
        let px = |i: usize| [img.pixels[i].r(), img.pixels[i].g(), img.pixels[i].b()];
        assert_eq!(px(0), (bar.colour)(1.0));
        assert_eq!(px(1), (bar.colour)(0.0));
        assert_eq!(bar.ticks, ["0.005", "0.07", "1"]);
        // Every scalar map has a bar; colour and normal maps have none.
        for k in MapKind::ALL {
            let rgb = matches!(k, MapKind::Diffuse | MapKind::Specular | MapKind::Normal);
            assert_eq!(k.colour_bar().is_none(), rgb, "{k:?}");
        }
        let sd = MapKind::Uncertainty(0).colour_bar().unwrap();
        assert_eq!(
            (sd.ticks[0].as_str(), sd.ticks[2].as_str(), sd.unit),
            ("0.1", "90", "deg")
        );
        let d = MapKind::Normal.difference_bar();
        assert_eq!((d.ticks[2].as_str(), d.unit), ("20", "degrees"));
        assert_eq!(
            (MapKind::Alpha.colour_bar().unwrap().colour)(0.0),
            cyclic8(0.0)
        );
    }

    fn maps(sigma: f32) -> SvbrdfMaps {
        SvbrdfMaps::uniform(
            3,
            2,
            3.0,
            2.0,
            &WardParams {
                diffuse: [0.5, 0.2, 0.1],
                specular: [0.8; 3],
                f0: 0.5,
                sigma_x: sigma,
                sigma_y: 0.2,
            },
        )
    }

    #[test]
    fn differences_are_in_natural_units() {
        let (a, mut b) = (maps(0.1), maps(0.1 * std::f32::consts::E));
        assert!((MapKind::SigmaX.difference(&a, &b, 0) - 1.0).abs() < 1e-5);
        assert_eq!(MapKind::SigmaY.difference(&a, &b, 0), 0.0);
        b.alpha[1] = 3.1;
        // alpha is modulo pi: 3.1 rad is 2.4 degrees from 0.
        let d = MapKind::Alpha.difference(&a, &b, 1);
        assert!(
            (d - (std::f32::consts::PI - 3.1).to_degrees()).abs() < 1e-3,
            "{d}"
        );
        b.normal[2] = [0.0, 1.0, 0.0];
        assert!((MapKind::Normal.difference(&a, &b, 2) - 90.0).abs() < 1e-3);
        let (img, mean) = difference_image(&a, &b, MapKind::SigmaX);
        assert_eq!(img.size, [3, 2]);
        assert!((mean - 1.0).abs() < 1e-5);
    }

    #[test]
    fn values_under_the_cursor_say_their_unit() {
        let mut m = maps(0.1);
        assert_eq!(MapKind::Diffuse.value_text(&m, 0), "0.500 0.200 0.100");
        assert_eq!(MapKind::Specular.value_text(&m, 0), "0.400 0.400 0.400");
        assert!(MapKind::Normal.value_text(&m, 0).ends_with("zenith 0.0°"));
        assert_eq!(MapKind::Uncertainty(0).value_text(&m, 0), "no uncertainty");
        m.validity = Some(vec![0.0; 6]);
        assert_eq!(MapKind::F0.value_text(&m, 0), "not fitted");
    }

    #[test]
    fn the_angle_map_is_cyclic() {
        // 0 and pi (t = 0 and t -> 1) look alike; pi/2 is far from both.
        let near = |a: [u8; 3], b: [u8; 3]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| x.abs_diff(y) as u32)
                .sum::<u32>()
        };
        assert!(near(cyclic8(0.0), cyclic8(0.999)) < 10);
        assert!(near(cyclic8(0.0), cyclic8(0.5)) > 200);
        // alpha = 0.01 and alpha = pi - 0.01 get neighbouring colours.
        let mut m = maps(0.1);
        m.alpha[0] = 0.01;
        m.alpha[1] = std::f32::consts::PI - 0.01;
        let img = map_image(&m, MapKind::Alpha);
        let (a, b) = (img.pixels[0], img.pixels[1]);
        assert!(
            near([a.r(), a.g(), a.b()], [b.r(), b.g(), b.b()]) < 20,
            "{a:?} {b:?}"
        );
    }

    #[test]
    fn images_mark_invalid_pixels() {
        let mut m = maps(0.1);
        m.validity = Some(vec![1.0, 0.0, 1.0, 1.0, 1.0, 1.0]);
        m.uncertainty = Some(vec![crate::model::maps::ParamSigma::CAP; 6]);
        m.colour_uncertainty = Some(vec![[0.01; 6]; 6]);
        for kind in MapKind::ALL {
            let img = map_image(&m, kind);
            assert_eq!(
                img.pixels[1],
                egui::Color32::from_rgb(INVALID[0], INVALID[1], INVALID[2]),
                "{kind:?}"
            );
            assert_ne!(img.pixels[0], img.pixels[1]);
        }
        // sRGB of a_d's red channel 0.5.
        assert_eq!(map_image(&m, MapKind::Diffuse).pixels[0].r(), 188);
    }

    #[test]
    fn colour_albedo_error_bars_are_maps_with_values_and_z_scores() {
        let (mut a, mut b) = (maps(0.1), maps(0.1));
        assert_eq!(
            MapKind::ColourUncertainty(0).value_text(&a, 0),
            "no uncertainty"
        );
        assert!(MapKind::ColourUncertainty(0).difference(&a, &b, 0).is_nan());
        // a_d red 0.5 against 0.3, sds 0.06 and 0.08 combine to 0.1: 2 apart.
        b.diffuse = vec![[0.3, 0.2, 0.1]; 6];
        a.colour_uncertainty = Some(vec![[0.06; 6]; 6]);
        b.colour_uncertainty = Some(vec![[0.08; 6]; 6]);
        let z = MapKind::ColourUncertainty(0).difference(&a, &b, 0);
        assert!((z - 2.0).abs() < 1e-4, "{z}");
        assert_eq!(MapKind::ColourUncertainty(1).difference(&a, &b, 0), 0.0);
        assert_eq!(
            MapKind::ColourUncertainty(0).value_text(&a, 0),
            "0.5000 ± 0.0600"
        );
        // a_s x F0 green: 0.8 x 0.5.
        assert_eq!(
            MapKind::ColourUncertainty(4).value_text(&a, 0),
            "0.4000 ± 0.0600"
        );
        // Brighter where less sure.
        a.colour_uncertainty = Some(vec![
            [0.002; 6], [0.5; 6], [0.01; 6], [0.01; 6], [0.01; 6], [0.01; 6],
        ]);
        let img = map_image(&a, MapKind::ColourUncertainty(3));
        assert!(img.pixels[1].r() > img.pixels[0].r());
    }

    #[test]
    fn uncertainty_maps_and_the_difference_over_combined_sigma() {
        use crate::model::maps::ParamSigma;
        let (mut a, mut b) = (maps(0.1), maps(0.1 * std::f32::consts::E));
        // Without uncertainty: blank images, no difference.
        let img = map_image(&a, MapKind::Uncertainty(1));
        assert!(
            img.pixels
                .iter()
                .all(|p| *p == egui::Color32::from_rgb(INVALID[0], INVALID[1], INVALID[2]))
        );
        assert!(MapKind::Uncertainty(1).difference(&a, &b, 0).is_nan());
        let (_, mean) = difference_image(&a, &b, MapKind::Uncertainty(1));
        assert_eq!(mean, 0.0);
        // ln sigma_x differs by 1; sds 0.3 and 0.4 combine to 0.5: 2 apart.
        let sd = |x| ParamSigma {
            ln_sigma_x: x,
            ..ParamSigma::CAP
        };
        a.uncertainty = Some(vec![sd(0.3); 6]);
        b.uncertainty = Some(vec![sd(0.4); 6]);
        let z = MapKind::Uncertainty(1).difference(&a, &b, 0);
        assert!((z - 2.0).abs() < 1e-4, "{z}");
        // One fit without uncertainty counts as exact: 1 / 0.3.
        b.uncertainty = None;
        let z = MapKind::Uncertainty(1).difference(&a, &b, 0);
        assert!((z - 1.0 / 0.3).abs() < 1e-3, "{z}");
        // Brighter where less sure.
        a.uncertainty = Some(vec![
            sd(0.01),
            sd(1.0),
            sd(10.0),
            sd(0.01),
            sd(0.01),
            sd(0.01),
        ]);
        let img = map_image(&a, MapKind::Uncertainty(1));
        assert!(img.pixels[0].r() < img.pixels[1].r() || img.pixels[0].g() < img.pixels[1].g());
        assert_eq!(
            img.pixels[2],
            egui::Color32::from_rgb(inferno8(1.0)[0], inferno8(1.0)[1], inferno8(1.0)[2])
        );
    }
}
