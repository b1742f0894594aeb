//! What the material view shows: the observation or free light, zoom, tone,
//! wipe and probe, with the caches and jobs of its parts. Its drawing and
//! behaviour are `impl MaterialView` in `view` and `view/`, given a
//! `view::ViewContext` (what it reads of the app) each frame.

use super::options::{PanelInfo, Tab, Wipe};
use crate::ui::compare::{FreeLightState, ViewState};

/// The material view's state.
#[allow(clippy::struct_excessive_bools)] // independent view toggles
pub struct MaterialView {
    /// The observation shown (index into the point-lit observations).
    pub observation: usize,
    /// The observation chooser's filter (a camera `cv02`, an LED `il009`, a
    /// rotation `rot090`, `poly`, ...; empty: all).
    pub observation_filter: String,
    /// Exposure in stops.
    pub exposure: f32,
    /// The exposure chosen per material (by hand or by Auto), so that each
    /// opens as it was left, and a new one auto-exposed.
    pub exposures: std::collections::HashMap<std::path::PathBuf, f32>,
    /// The tab shown.
    pub tab: Tab,
    /// The free light, when it replaces the measured observation's light.
    pub free_light: Option<FreeLightState>,
    /// The free light last used, restored when the user switches it on again.
    pub last_free_light: FreeLightState,
    /// Under the free light, every panel in one quantity: MEAS as the
    /// radiance under its own LED and the fits' radiance as that image sees
    /// it (grey weights or channel), instead of MEAS as its reflectance
    /// factor beside RGB fits.
    pub like_for_like: bool,
    /// Shared zoom and pan.
    pub zoom_pan: ViewState,
    /// Tone mapping of values.
    pub tone: crate::gpu::Tone,
    /// Error measure of heat maps.
    pub error_measure: crate::gpu::ErrorMeasure,
    /// The error at the top of the colour bar.
    pub error_scale: f32,
    /// The wipe, when on.
    pub wipe: Option<Wipe>,
    /// The probed pixel's series.
    pub probe: Option<crate::ui::probe::ProbeData>,
    /// Probe plot ordered by half-angle instead of observation.
    pub probe_by_half_angle: bool,
    /// The probe's values on a log scale.
    pub probe_log_y: bool,
    /// The pixel under the cursor.
    pub hover: Option<(usize, usize)>,
    /// The panels drawn in the last frame.
    pub panels: Vec<PanelInfo>,
    /// A colour image's three channels shown as colour (else the chosen
    /// channel alone).
    pub rgb: bool,
    /// The maps tab's difference pair (fit slots).
    pub maps_pair: (usize, usize),
    /// The maps tab scrolls to this map's row once it is drawn (`open --map`).
    pub scroll_to_map: Option<crate::ui::maps_view::MapKind>,
    /// The region drawn on the panels (Shift + drag) and its numbers.
    pub(in crate::ui::app) region: super::view::RegionView,
    /// The material's saved regions.
    pub(in crate::ui::app) saved_regions: super::view::SavedRegions,
    /// The errors tab's perceptual maps.
    pub(in crate::ui::app) perceptual: super::view::PerceptualView,
    /// The maps tab's export for renderers.
    pub(in crate::ui::app) renderer_export: super::view::RendererExport,
    /// The errors tab's numbers of the material and their job.
    pub(in crate::ui::app) numbers: super::view::ErrorNumbers,
    /// The maps tab's images and their job.
    pub(in crate::ui::app) maps: super::view::MapsTab,
    /// The measured image on the CPU (for read-outs).
    pub(in crate::ui::app) meas_cache: Option<super::MeasCache>,
    /// GPU packs of fits that worker threads made, for the renderer to take
    /// on its next sync (so the UI thread does not pack a large fit).
    pub(in crate::ui::app) pending_packs: Vec<(
        std::sync::Arc<crate::model::SvbrdfMaps>,
        crate::gpu::FitPack,
    )>,
    /// A problem of the GPU renderer (shown instead of the panels).
    pub(in crate::ui::app) gpu_error: Option<String>,
}

impl Default for MaterialView {
    fn default() -> Self {
        Self {
            observation: 0,
            exposure: 0.0,
            exposures: std::collections::HashMap::new(),
            tab: Tab::Compare,
            free_light: None,
            last_free_light: FreeLightState::default(),
            like_for_like: true,
            zoom_pan: ViewState::default(),
            tone: crate::gpu::Tone::Srgb,
            error_measure: crate::gpu::ErrorMeasure::Absolute,
            error_scale: 0.05,
            observation_filter: String::new(),
            wipe: None,
            probe: None,
            probe_by_half_angle: false,
            probe_log_y: false,
            hover: None,
            panels: Vec::new(),
            rgb: true,
            maps_pair: (0, 1),
            scroll_to_map: None,
            region: super::view::RegionView::default(),
            perceptual: super::view::PerceptualView::default(),
            saved_regions: super::view::SavedRegions::default(),
            renderer_export: super::view::RendererExport::default(),
            numbers: super::view::ErrorNumbers::default(),
            maps: super::view::MapsTab::default(),
            meas_cache: None,
            pending_packs: Vec::new(),
            gpu_error: None,
        }
    }
}

impl MaterialView {
    /// Switches the free light on (where it was last) or off (remembering it).
    pub fn set_free_light(&mut self, on: bool) {
        match (on, self.free_light) {
            (true, None) => self.free_light = Some(self.last_free_light),
            (false, Some(light)) => {
                self.last_free_light = light;
                self.free_light = None;
            }
            _ => {}
        }
    }

    /// The running jobs of its components (regions, perceptual maps, the
    /// renderer export), with their status-bar ids (for the app's registry).
    pub(super) fn jobs(
        &self,
    ) -> impl Iterator<Item = (&'static str, &dyn crate::ui::jobs::RunningJob)> {
        ["region save", "region", "region over every observation"]
            .into_iter()
            .zip(self.region.jobs())
            .filter_map(|(id, j)| Some((id, j?)))
            .chain(self.perceptual.job().map(|j| ("perceptual", j)))
            .chain(self.saved_regions.job().map(|j| ("saved regions", j)))
            .chain(self.renderer_export.job().map(|j| ("renderer export", j)))
            .chain(
                self.numbers
                    .job
                    .as_ref()
                    .map(|j| ("numbers", j as &dyn crate::ui::jobs::RunningJob)),
            )
            .chain(
                self.maps
                    .job
                    .as_ref()
                    .map(|j| ("maps", j as &dyn crate::ui::jobs::RunningJob)),
            )
    }

    /// The free light in use, or the one last used.
    #[must_use]
    pub fn free_light_or_last(&self) -> FreeLightState {
        self.free_light.unwrap_or(self.last_free_light)
    }
}
