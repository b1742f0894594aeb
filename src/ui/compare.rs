//! Pieces of the compare view: the shared zoom and pan, the free light and its
//! hemisphere widget, and the heat maps' colour bar.

use crate::gpu::inferno8;
use crate::model::Vec3;

/// One zoom and pan for all panels: the image uv at the panels' centre and the
/// magnification over "fit the panel".
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewState {
    /// uv at the centre of every panel.
    pub centre: (f32, f32),
    /// 1 = the whole image fits.
    pub zoom: f32,
}

impl Default for ViewState {
    fn default() -> Self {
        Self {
            centre: (0.5, 0.5),
            zoom: 1.0,
        }
    }
}

impl ViewState {
    /// The most magnification (a pixel as large as a panel at 512^2 px).
    pub const MAX_ZOOM: f32 = 512.0;

    /// Zooms by `factor` keeping the image point under `frag` (in [0, 1] over
    /// a panel whose view is `view`) where it is.
    pub fn zoom_about(&mut self, view: [f32; 4], frag: (f32, f32), factor: f32) {
        let new_zoom = (self.zoom * factor).clamp(0.25, Self::MAX_ZOOM);
        let k = self.zoom / new_zoom;
        let u = view[0] + frag.0 * view[2];
        let v = view[1] + frag.1 * view[3];
        // The new extent is k times the old; keep (u, v) under frag.
        self.centre = (
            u - (frag.0 - 0.5) * view[2] * k,
            v - (frag.1 - 0.5) * view[3] * k,
        );
        self.zoom = new_zoom;
    }

    /// Pans by a drag of `delta` points over a panel of `size` points.
    pub fn pan(&mut self, view: [f32; 4], delta: egui::Vec2, size: egui::Vec2) {
        self.centre.0 = (self.centre.0 - delta.x / size.x * view[2]).clamp(-0.5, 1.5);
        self.centre.1 = (self.centre.1 - delta.y / size.y * view[3]).clamp(-0.5, 1.5);
    }
}

/// The free light: direction over the sample centre and distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeLightState {
    /// Polar angle from the sample normal, radians.
    pub theta: f32,
    /// Azimuth from the sample's x axis, radians.
    pub phi: f32,
    /// Distance from the sample centre, mm.
    pub distance_mm: f32,
}

impl Default for FreeLightState {
    fn default() -> Self {
        Self {
            theta: 30f32.to_radians(),
            phi: 45f32.to_radians(),
            distance_mm: crate::model::FreeLight::REFERENCE_DISTANCE_MM,
        }
    }
}

impl FreeLightState {
    /// The largest polar angle a drag can reach.
    pub const MAX_THETA: f32 = 85.0 * std::f32::consts::PI / 180.0;

    /// The light position in the sample frame, mm.
    #[must_use]
    pub fn light_mm(&self) -> Vec3 {
        let (st, ct) = self.theta.sin_cos();
        let (sp, cp) = self.phi.sin_cos();
        Vec3::new(st * cp, st * sp, ct) * self.distance_mm
    }

    /// The direction's projection onto the unit disc (x right, y up).
    #[must_use]
    pub fn disc(&self) -> (f32, f32) {
        let s = self.theta.sin();
        (s * self.phi.cos(), s * self.phi.sin())
    }

    /// Sets the direction from a point of the unit disc (outside: the rim).
    pub fn set_from_disc(&mut self, x: f32, y: f32) {
        let r = x.hypot(y);
        self.theta = r.min(1.0).asin().min(Self::MAX_THETA);
        if r > 1e-6 {
            self.phi = y.atan2(x);
        }
    }
}

/// The hemisphere widget: the light as a dot over the disc seen from above
/// (x right, y up, rings every 30 degrees); click or drag to move it.
pub fn hemisphere(ui: &mut egui::Ui, light: &mut FreeLightState, size: f32) -> egui::Response {
    let (rect, mut response) =
        ui.allocate_exact_size(egui::vec2(size, size), egui::Sense::click_and_drag());
    let c = rect.center();
    let r = 0.5 * size - 4.0;
    if let Some(p) = response.interact_pointer_pos()
        && (response.dragged() || response.clicked())
    {
        light.set_from_disc((p.x - c.x) / r, -(p.y - c.y) / r);
        response.mark_changed();
    }
    let painter = ui.painter_at(rect);
    let visuals = ui.visuals();
    painter.circle_filled(c, r, visuals.extreme_bg_color);
    let stroke = egui::Stroke::new(1.0, visuals.weak_text_color());
    for deg in [30.0f32, 60.0, 90.0] {
        painter.circle_stroke(c, r * deg.to_radians().sin(), stroke);
    }
    painter.line_segment([c - egui::vec2(r, 0.0), c + egui::vec2(r, 0.0)], stroke);
    painter.line_segment([c - egui::vec2(0.0, r), c + egui::vec2(0.0, r)], stroke);
    let (x, y) = light.disc();
    let dot = c + egui::vec2(x * r, -y * r);
    painter.circle_filled(dot, 5.0, egui::Color32::from_rgb(255, 210, 60));
    painter.circle_stroke(dot, 5.0, egui::Stroke::new(1.0, egui::Color32::BLACK));
    response
        .on_hover_text("Light direction seen from above (rings: 30, 60, 90 degrees); drag to move")
}

/// The exposure (stops) at which the 99th percentile of an image's valid
/// values (non-negative, finite) shows at 80 % of white; `None` for an image
/// with none above 0. Takes `values` to reorder them.
#[must_use]
pub fn auto_exposure(values: &mut Vec<f32>) -> Option<f32> {
    values.retain(|v| v.is_finite() && *v > 0.0);
    if values.is_empty() {
        return None;
    }
    let k = ((values.len() - 1) as f32 * 0.99) as usize;
    let (_, p99, _) = values.select_nth_unstable_by(k, f32::total_cmp);
    Some((0.8 / *p99).log2().clamp(-8.0, 8.0))
}

/// A horizontal colour bar from 0 to `max` (the heat maps' scale).
pub fn colour_bar(ui: &mut egui::Ui, max: f32, label: &str) {
    ui.horizontal(|ui| {
        ui.label("0");
        let (rect, _) = ui.allocate_exact_size(egui::vec2(220.0, 14.0), egui::Sense::hover());
        let mut mesh = egui::Mesh::default();
        let steps = 32;
        for k in 0..=steps {
            let t = k as f32 / steps as f32;
            let [r, g, b] = inferno8(t);
            let colour = egui::Color32::from_rgb(r, g, b);
            let x = rect.left() + t * rect.width();
            mesh.colored_vertex(egui::pos2(x, rect.top()), colour);
            mesh.colored_vertex(egui::pos2(x, rect.bottom()), colour);
            if k > 0 {
                let i = 2 * k as u32;
                mesh.add_triangle(i - 2, i - 1, i);
                mesh.add_triangle(i - 1, i, i + 1);
            }
        }
        ui.painter().add(egui::Shape::mesh(mesh));
        // Three significant digits whatever the range (a squared error's
        // 0.0025 is not 0.003).
        let digits = (2 - max.abs().max(1e-12).log10().floor() as i32).max(0) as usize;
        ui.label(format!("{max:.digits$} {label}"));
    });
}

/// The values false colour shows at its colour map's start, middle and end
/// at `exposure_stops`: brightness (luminance times 2^exposure) is
/// sRGB-encoded and then coloured, so the bar's middle is sRGB's 0.5
/// (0.214 linear) over the exposure.
#[must_use]
pub fn false_colour_ticks(exposure_stops: f32) -> [f32; 3] {
    let k = exposure_stops.exp2().max(1e-12);
    let half = crate::sim::texture_sets::srgb_to_linear(0.5);
    [0.0, half / k, 1.0 / k]
}

/// The false-colour bar: the colour map with the luminance at its middle
/// and end, in the panels' unit.
pub fn false_colour_bar(ui: &mut egui::Ui, exposure_stops: f32) {
    let [_, mid, top] = false_colour_ticks(exposure_stops);
    let bar = crate::ui::maps_view::ColourBar {
        colour: inferno8,
        ticks: ["0".into(), format!("{mid:.3}"), format!("{top:.3}")],
        unit: "(luminance)",
    };
    ui.vertical(|ui| crate::ui::maps_view::colour_bar_ui(ui, &bar, 220.0));
}

/// The room a panel's title and read-out line take beside its image.
pub const PANEL_TEXT_HEIGHT: f32 = 46.0;

/// The grid of `n` panels showing a `w` x `h` image in `avail` points: the
/// number of columns whose panels are largest (one row, a 2 x 2 grid, ...),
/// and each panel's width and height. Panels are never smaller than 48
/// points.
#[must_use]
pub fn panel_grid(n: usize, avail: egui::Vec2, (w, h): (usize, usize)) -> (usize, f32, f32) {
    let gap = 8.0;
    let n = n.max(1);
    let aspect = h.max(1) as f32 / w.max(1) as f32;
    let size = |columns: usize| {
        let rows = n.div_ceil(columns) as f32;
        let c = columns as f32;
        let width = (avail.x - gap * (c - 1.0)) / c;
        let height = (avail.y - rows * PANEL_TEXT_HEIGHT - gap * (rows - 1.0)) / rows;
        // The image's width within both limits.
        width.min(height / aspect).max(48.0)
    };
    // Ties keep fewer rows (the layout users know).
    // (max_by keeps the last of equal ones: the most columns.)
    let columns = (1..=n)
        .max_by(|&a, &b| size(a).total_cmp(&size(b)))
        .unwrap_or(n);
    let pw = size(columns);
    (columns, pw, (pw * aspect).max(48.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panels_take_a_grid_where_it_makes_them_larger() {
        // Four square panels in a wide, short area: one row.
        let (c, pw, _) = panel_grid(4, egui::vec2(1200.0, 400.0), (64, 64));
        assert_eq!(c, 4);
        assert!((pw - (1200.0 - 24.0) / 4.0).abs() < 1e-3, "{pw}");
        // In a squarer area a 2 x 2 grid: 2 columns, larger panels.
        let (c, pw, ph) = panel_grid(4, egui::vec2(1000.0, 800.0), (64, 64));
        let one_row = (1000.0 - 24.0) / 4.0;
        assert_eq!(c, 2);
        assert!(pw > one_row && (pw - ph).abs() < 1e-3, "{pw} vs {one_row}");
        // Each panel fits: two rows of titles, images and gaps inside 800.
        assert!(2.0 * (ph + PANEL_TEXT_HEIGHT) + 8.0 <= 800.0 + 1e-3);
        // Three panels in the window the snapshot test uses stay in a row.
        assert_eq!(panel_grid(3, egui::vec2(870.0, 430.0), (32, 32)).0, 3);
        // A wide image: fewer columns.
        assert_eq!(panel_grid(2, egui::vec2(800.0, 800.0), (200, 50)).0, 1);
        assert_eq!(
            panel_grid(0, egui::vec2(10.0, 10.0), (1, 1)),
            (1, 48.0, 48.0)
        );
    }

    #[test]
    fn false_colour_ticks_follow_the_shader() {
        // At 0 stops white is 1 and the middle colour is sRGB 0.5.
        let [lo, mid, top] = false_colour_ticks(0.0);
        assert_eq!(lo, 0.0);
        assert!(
            (mid - 0.214).abs() < 1e-3 && (top - 1.0).abs() < 1e-6,
            "{mid} {top}"
        );
        // One stop up halves what reaches the top.
        assert!((false_colour_ticks(1.0)[2] - 0.5).abs() < 1e-6);
        // The shader's mapping: luminance L at exposure e is coloured at
        // srgb_encode(L 2^e); the tick values land on t = 0.5 and 1.
        let e = -2.0f32;
        let t = |l: f32| crate::rerender::linear_to_srgb(l * e.exp2());
        let [_, mid, top] = false_colour_ticks(e);
        assert!((t(mid) - 0.5).abs() < 1e-3 && (t(top) - 1.0).abs() < 1e-4);
    }

    #[test]
    fn auto_exposure_puts_the_brightest_percent_at_80_percent() {
        // 1000 values 0.001..1.0 and masked -1s: the 99th percentile is 0.99.
        let mut v: Vec<f32> = (1..=1000).map(|k| k as f32 / 1000.0).collect();
        v.extend([-1.0; 50]);
        let e = auto_exposure(&mut v).unwrap();
        assert!((0.99 * 2f32.powf(e) - 0.8).abs() < 0.01, "{e}");
        // A dark image is brightened, within the slider's range.
        let mut dark = vec![1e-6f32; 10];
        assert_eq!(auto_exposure(&mut dark), Some(8.0));
        assert_eq!(auto_exposure(&mut vec![-1.0; 5]), None);
    }

    #[test]
    fn zoom_keeps_the_point_under_the_cursor() {
        let mut s = ViewState::default();
        let view = crate::gpu::view_rect((300.0, 200.0), 64, 64, s.centre, s.zoom);
        let frag = (0.8, 0.3);
        let before = (view[0] + frag.0 * view[2], view[1] + frag.1 * view[3]);
        s.zoom_about(view, frag, 3.0);
        let v2 = crate::gpu::view_rect((300.0, 200.0), 64, 64, s.centre, s.zoom);
        let after = (v2[0] + frag.0 * v2[2], v2[1] + frag.1 * v2[3]);
        assert!((before.0 - after.0).abs() < 1e-5 && (before.1 - after.1).abs() < 1e-5);
        assert!((v2[2] - view[2] / 3.0).abs() < 1e-6);
    }

    #[test]
    fn the_disc_round_trips_the_light_direction() {
        let mut l = FreeLightState::default();
        l.set_from_disc(0.3, -0.4);
        let (x, y) = l.disc();
        assert!((x - 0.3).abs() < 1e-5 && (y + 0.4).abs() < 1e-5);
        let p = l.light_mm();
        assert!((p.length() - l.distance_mm).abs() < 1e-2);
        assert!(p.x > 0.0 && p.y < 0.0 && p.z > 0.0);
        // Beyond the rim: clamped to the largest polar angle.
        l.set_from_disc(3.0, 0.0);
        assert!((l.theta - FreeLightState::MAX_THETA).abs() < 1e-6);
    }
}
