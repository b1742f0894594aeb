//! What the panels mark beside the images: the probed pixel's ring, and how
//! the observation chooser names an image.

use super::{MaterialView, ViewContext};
use crate::gpu;
use crate::rerender::MeasuredImage;

/// How the observation chooser names an image: its channel name, then its
/// light's and its camera's zenith and azimuth (degrees, seen from the sample's
/// centre), so an image can be picked by where it was lit and seen from.
#[must_use]
pub fn observation_label(o: &MeasuredImage) -> String {
    let angles = |p: crate::model::Vec3| {
        let d = p.normalize();
        (
            d.z.clamp(-1.0, 1.0).acos().to_degrees(),
            d.y.atan2(d.x).to_degrees().rem_euclid(360.0),
        )
    };
    let (lt, lp) = angles(o.geometry.led_mm);
    let (vt, vp) = angles(o.geometry.camera_mm);
    format!(
        "{}   light θ {lt:.0}° φ {lp:.0}°, view θ {vt:.0}° φ {vp:.0}°",
        o.name
    )
}

/// What a panel shows, in words, by its title's first word (for the title's
/// tooltip).
#[must_use]
pub fn panel_tooltip(title: &str) -> &'static str {
    let first = title
        .trim_start_matches(['|', '('])
        .split([' ', '|'])
        .next()
        .unwrap_or("");
    match first {
        "MEAS" => {
            "the measurement: the calibrated image of this observation (reflectance factor, or radiance like for like)"
        }
        "REF" => {
            "the reference fit: the classical per-pixel optimiser (fits/reference), re-rendered"
        }
        "OURS" => "the learned fit: the network with its refinement (fits/learned), re-rendered",
        "GT" => "the ground truth the simulator rendered the measurements from, re-rendered",
        "PANT" => "the vendor's fit (matXXXX_svfresnel.axf), re-rendered",
        _ => "a fit of this material, re-rendered",
    }
}

impl MaterialView {
    /// The chooser's entry for observation `k`: [`observation_label`], and
    /// which fits never saw it.
    pub(in crate::ui::app) fn chooser_label(
        cx: &ViewContext,
        k: usize,
        o: &MeasuredImage,
    ) -> String {
        let by = Self::held_out_by(cx, k);
        let name = observation_label(o);
        if Self::is_lls(cx, k) {
            format!("{name} (LLS: no fit saw it)")
        } else if by.is_empty() {
            name
        } else {
            format!("{name} (held out: {})", by.join(", "))
        }
    }

    /// The probed pixel, ringed on a panel at `rect` showing `view` of a
    /// `w` x `h` material.
    pub(in crate::ui::app) fn ring_probed_pixel(
        &self,
        ui: &egui::Ui,
        rect: egui::Rect,
        view: [f32; 4],
        (w, h): (usize, usize),
    ) {
        let Some(probe) = &self.probe else {
            return;
        };
        let Some(at) = gpu::screen_of_pixel(view, probe.pixel, w, h) else {
            return;
        };
        let pos = rect.min + egui::vec2(at.0 * rect.width(), at.1 * rect.height());
        if rect.contains(pos) {
            let painter = ui.painter_at(rect);
            painter.circle_stroke(pos, 6.0, egui::Stroke::new(3.0, egui::Color32::BLACK));
            painter.circle_stroke(
                pos,
                6.0,
                egui::Stroke::new(1.5, egui::Color32::from_rgb(255, 220, 60)),
            );
        }
    }
}
