//! The window's small vocabulary: modes, tabs, what a panel side shows, the
//! wipe, the start options the command line passes, the numbers of the
//! errors tab.

/// The two views of the window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// One material: compare, errors, maps.
    Material,
    /// The whole set: Figure 2, Figure 3, ranking, triage.
    Set,
}

/// The tabs of the material view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tab {
    /// MEAS | REF | OURS (| GT) re-rendered.
    Compare,
    /// Error heat maps and this material's docs/metrics.md#mad-and-rmse numbers.
    Errors,
    /// Each parameter map of the fits and their difference.
    Maps,
}

/// The state the window starts in (`open --tab --observation --free-light
/// --probe --material`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewOptions {
    /// The tab.
    pub tab: Tab,
    /// Start in the test-set view.
    pub set_view: bool,
    /// The observation index.
    pub observation: usize,
    /// Free light at (theta, phi) in degrees.
    pub free_light_deg: Option<(f32, f32)>,
    /// A pixel to probe once the material is loaded.
    pub probe: Option<(usize, usize)>,
    /// The material of the set to select.
    pub material: usize,
    /// A region to draw (cut to the material once it is loaded).
    pub region: Option<crate::metrics::region::Rect>,
    /// A perceptual map in the errors tab in place of the heat maps.
    pub perceptual: Option<crate::metrics::perceptual::Perceptual>,
    /// The maps tab scrolled to this map's row once it is drawn.
    pub map: Option<crate::ui::maps_view::MapKind>,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            tab: Tab::Compare,
            set_view: false,
            observation: 0,
            free_light_deg: None,
            probe: None,
            region: None,
            perceptual: None,
            material: 0,
            map: None,
        }
    }
}

/// What a panel (or one side of a wipe) shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The measured image.
    Measured,
    /// Fit slot k re-rendered.
    Fit(usize),
    /// |fit k - MEAS|.
    ErrorMeasured(usize),
    /// |fit a - fit b|.
    ErrorFits(usize, usize),
}

/// A panel drawn this frame: its title and where it is on screen.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelInfo {
    /// Title shown above it.
    pub title: String,
    /// Screen rectangle (points).
    pub rect: egui::Rect,
}

/// The wipe: one large panel split between two sources.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wipe {
    /// Shown left of the line.
    pub left: Source,
    /// Shown right of the line.
    pub right: Source,
    /// The line's position across the panel, 0..1.
    pub position: f32,
}

/// This material's docs/metrics.md#mad-and-rmse numbers (MAD and RMSE, normalised).
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialNumbers {
    /// The fit in the reference role.
    pub reference: String,
    /// Pair name, MAD, RMSE.
    pub rows: Vec<(String, f64, f64)>,
    /// Valid observations compared.
    pub observations: u64,
    /// Why there are no rows, if there are none.
    pub note: String,
    /// What the fits held out (empty where nothing): the rows then include
    /// each pair over the fitted and over the held-out observations.
    pub hold_out: String,
}
