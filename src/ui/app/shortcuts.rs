//! The shortcuts overlay (`?`, or the ? button): every key and mouse gesture
//! of the window, in one list kept beside the code that handles them.

#[allow(clippy::wildcard_imports)]
use super::*;

/// Every key and gesture: (what to press or do, what it does).
pub const SHORTCUTS: &[(&str, &str)] = &[
    ("?", "show or hide this list"),
    ("Right / Left arrow", "next / previous observation"),
    ("Down / Up arrow", "next / previous material of the list"),
    ("1 / 2 / 3", "the Compare / Errors / Maps tab"),
    ("T", "tone: sRGB or false colour"),
    (
        "N",
        "under the free light: snap to the nearest LED of the camera",
    ),
    (
        "E",
        "auto exposure: the measured image's brightest 1 % at 80 % of white",
    ),
    ("Scroll on an image", "zoom about the cursor (every panel)"),
    (
        "Drag on an image",
        "pan; under the free light: move the light; with a wipe: move the wipe",
    ),
    ("Right- or middle-drag", "pan (also under the free light)"),
    (
        "Shift + drag on an image",
        "draw a region: outlined on every panel, its statistics and histograms below",
    ),
    ("Double-click an image", "reset zoom and pan"),
    (
        "Click an image",
        "probe the pixel: its series over every observation",
    ),
    ("Drag on the hemisphere", "move the free light"),
    ("Click in Figure 2", "open the material under the pointer"),
    ("Enter in the folder field", "open the typed folders"),
    ("Drop folders on the window", "open them"),
];

impl InspectorApp {
    /// Toggles the overlay on `?` (not while a text field has the keyboard)
    /// and draws it when shown.
    pub(super) fn shortcuts_ui(&mut self, ctx: &egui::Context) {
        let typing = ctx.memory(|m| m.focused().is_some());
        if !typing && ctx.input(|i| i.key_pressed(egui::Key::Questionmark)) {
            self.show_shortcuts = !self.show_shortcuts;
        }
        if !typing {
            self.view_keys(ctx);
        }
        let mut open = self.show_shortcuts;
        egui::Window::new("Shortcuts")
            .open(&mut open)
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
            .show(ctx, |ui| {
                egui::Grid::new("shortcuts").striped(true).show(ui, |ui| {
                    for (key, what) in SHORTCUTS {
                        ui.strong(*key);
                        ui.label(*what);
                        ui.end_row();
                    }
                });
            });
        self.show_shortcuts = open;
    }

    /// The keys of [`SHORTCUTS`] that change the view: tabs, tone, material.
    fn view_keys(&mut self, ctx: &egui::Context) {
        let pressed = |k: egui::Key| ctx.input(|i| i.key_pressed(k));
        for (key, tab) in [
            (egui::Key::Num1, Tab::Compare),
            (egui::Key::Num2, Tab::Errors),
            (egui::Key::Num3, Tab::Maps),
        ] {
            if pressed(key) {
                self.view.tab = tab;
            }
        }
        if pressed(egui::Key::T) {
            self.view.tone = match self.view.tone {
                crate::gpu::Tone::Srgb => crate::gpu::Tone::FalseColour,
                _ => crate::gpu::Tone::Srgb,
            };
        }
        let n = self.materials.len();
        if n > 0 {
            let at = self.selected.unwrap_or(0);
            let next = if pressed(egui::Key::ArrowDown) {
                Some((at + 1).min(n - 1))
            } else if pressed(egui::Key::ArrowUp) {
                Some(at.saturating_sub(1))
            } else {
                None
            };
            if let Some(k) = next.filter(|&k| Some(k) != self.selected) {
                self.select(ctx, k);
            }
        }
    }
}
