//! Colour images as one entry of the observation chooser: a poly image's
//! three channels chosen together and shown as colour (MEAS uploaded as RGB,
//! the fits re-rendered in RGB), with a channel selector beside the chooser
//! for one channel alone; Prev / Next and the arrow keys step through the
//! entries.

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::rerender::Stack;

/// The indices of the R, G and B channels of the colour image observation
/// `k` belongs to, where all three are listed.
#[must_use]
pub fn colour_group(obs: &[MeasuredImage], k: usize) -> Option<[usize; 3]> {
    let o = obs.get(k)?;
    if o.stack != Stack::Poly {
        return None;
    }
    o.geometry.colour?;
    let name = o.name.without_colour();
    let mut group = [usize::MAX; 3];
    let from = k.saturating_sub(2);
    for (i, x) in obs.iter().enumerate().skip(from).take(k + 3 - from) {
        if x.stack == Stack::Poly
            && x.name.without_colour() == name
            && let Some(c) = x.geometry.colour
            && c < 3
        {
            group[c] = i;
        }
    }
    group.iter().all(|&i| i != usize::MAX).then_some(group)
}

/// The chooser's entries: every image, a colour image once (its red
/// channel's index, `true`) in place of its three channels.
#[must_use]
pub fn chooser_entries(obs: &[MeasuredImage]) -> Vec<(usize, bool)> {
    let mut out = Vec::with_capacity(obs.len());
    for k in 0..obs.len() {
        match colour_group(obs, k) {
            Some(g) if k == g[0].min(g[1]).min(g[2]) => out.push((g[0], true)),
            Some(_) => {}
            None => out.push((k, false)),
        }
    }
    out
}

impl MaterialView {
    /// The three channels MEAS and the fits show as colour, where the chosen
    /// observation is a colour image shown as RGB (never under the free light).
    #[must_use]
    pub(in crate::ui::app) fn shown_rgb(&self, obs: &[MeasuredImage]) -> Option<[usize; 3]> {
        if !self.rgb || self.free_light.is_some() {
            return None;
        }
        colour_group(obs, self.observation)
    }

    /// The chooser's label of an entry.
    pub(in crate::ui::app) fn entry_label(
        cx: &ViewContext,
        obs: &[MeasuredImage],
        (k, rgb): (usize, bool),
    ) -> String {
        let Some(o) = obs.get(k) else {
            return String::new();
        };
        if rgb {
            let mut image = *o;
            image.name = o.name.without_colour();
            format!("{} (RGB)", Self::chooser_label(cx, k, &image))
        } else {
            Self::chooser_label(cx, k, o)
        }
    }

    /// The entry the chosen observation is (a channel shown alone counts as
    /// its colour image's entry).
    pub(in crate::ui::app) fn current_entry(
        &self,
        entries: &[(usize, bool)],
        obs: &[MeasuredImage],
    ) -> usize {
        let k = self.observation;
        let red = colour_group(obs, k).map_or(k, |g| g[0]);
        entries.iter().position(|e| e.0 == red).unwrap_or(0)
    }

    /// Steps `delta` entries through the chooser.
    pub(in crate::ui::app) fn step_observation(&mut self, obs: &[MeasuredImage], delta: isize) {
        let entries = chooser_entries(obs);
        if entries.is_empty() {
            return;
        }
        let at = self.current_entry(&entries, obs) as isize + delta;
        let (k, rgb) = entries[at.clamp(0, entries.len() as isize - 1) as usize];
        self.observation = k;
        if rgb {
            self.rgb = true;
        }
    }

    /// Beside the chooser, for a colour image: RGB, or one channel alone.
    pub(in crate::ui::app) fn channel_ui(&mut self, ui: &mut egui::Ui, obs: &[MeasuredImage]) {
        let Some(group) = colour_group(obs, self.observation) else {
            return;
        };
        let current = if self.rgb {
            "RGB"
        } else {
            ["R", "G", "B"][obs[self.observation].geometry.colour.unwrap_or(0).min(2)]
        };
        egui::ComboBox::from_id_salt("channel")
            .selected_text(current)
            .width(52.0)
            .show_ui(ui, |ui| {
                if ui.selectable_label(self.rgb, "RGB").clicked() {
                    self.rgb = true;
                    self.observation = group[0];
                }
                for (c, name) in ["R", "G", "B"].into_iter().enumerate() {
                    let on = !self.rgb && self.observation == group[c];
                    if ui.selectable_label(on, name).clicked() {
                        self.rgb = false;
                        self.observation = group[c];
                    }
                }
            })
            .response
            .on_hover_text(
                "A colour image: its three channels as colour, or one channel alone (grey)",
            )
            .accessible_name("Channel");
    }
}
