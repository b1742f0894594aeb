//! `open`: the inspector window on folders, at a tab, observation, free light
//! or probed pixel.

#[allow(clippy::wildcard_imports)]
use super::*;

/// The tab the window starts on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum TabArg {
    /// MEAS / REF / OURS side by side.
    Compare,
    /// Error heat maps and numbers.
    Errors,
    /// Every parameter map.
    Maps,
    /// The test-set view (Figures 2 and 3, triage).
    Set,
}

/// Two finite numbers `A,B`.
fn parse_pair(s: &str) -> Result<(f32, f32), String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{s:?}: {e}"))?;
    match v.as_slice() {
        [a, b] if a.is_finite() && b.is_finite() => Ok((*a, *b)),
        _ => Err(format!("expected two numbers A,B, got {s:?}")),
    }
}

/// A pixel `COL,ROW` (whole numbers >= 0).
fn parse_pixel(s: &str) -> Result<(usize, usize), String> {
    let (c, r) = parse_pair(s)?;
    if c < 0.0 || r < 0.0 {
        return Err(format!("pixel {s:?} is negative"));
    }
    Ok((c as usize, r as usize))
}

#[derive(clap::Args)]
#[allow(clippy::struct_excessive_bools)]
pub(crate) struct OpenArgs {
    /// Folders to open.
    pub(crate) paths: Vec<PathBuf>,
    /// Start on this tab: compare, errors or maps; or `set` for the test-set view.
    #[arg(long, value_enum, default_value_t = TabArg::Compare)]
    pub(crate) tab: TabArg,
    /// Start on this observation (index, 0 = the first).
    #[arg(long, default_value_t = 0)]
    pub(crate) observation: usize,
    /// Start under the free light at THETA,PHI degrees (polar, azimuth).
    #[arg(long, value_name = "THETA,PHI", value_parser = parse_pair)]
    pub(crate) free_light: Option<(f32, f32)>,
    /// Probe this pixel once the material is loaded.
    #[arg(long, value_name = "COL,ROW", value_parser = parse_pixel)]
    pub(crate) probe: Option<(usize, usize)>,
    /// Select this material of the set (index, 0 = the first).
    #[arg(long, default_value_t = 0)]
    pub(crate) material: usize,
    /// Draw this region (X,Y,W,H pixels) on the panels, with its panel.
    #[arg(long, value_name = "X,Y,W,H", value_parser = |s: &str| svbrdf_inspector::metrics::region::Rect::parse(s).map_err(|e| e.to_string()))]
    pub(crate) region: Option<svbrdf_inspector::metrics::region::Rect>,
    /// In the errors tab, show this perceptual map (flip or deltae2000) in
    /// place of the heat maps.
    #[arg(long, value_parser = |s: &str| svbrdf_inspector::metrics::perceptual::Perceptual::parse(s).ok_or_else(|| format!("{s:?}: flip or deltae2000")))]
    pub(crate) perceptual: Option<svbrdf_inspector::metrics::perceptual::Perceptual>,
    /// In the maps tab, scroll to this map (its label there, e.g. "sd ln
    /// sigma_y").
    #[arg(long, value_parser = svbrdf_inspector::ui::maps_view::MapKind::by_label)]
    pub(crate) map: Option<svbrdf_inspector::ui::maps_view::MapKind>,
}

pub(crate) fn run(a: OpenArgs) -> Result<()> {
    let tab = match a.tab {
        TabArg::Compare | TabArg::Set => ui::app::Tab::Compare,
        TabArg::Errors => ui::app::Tab::Errors,
        TabArg::Maps => ui::app::Tab::Maps,
    };
    ui::run(
        a.paths,
        ui::app::ViewOptions {
            tab,
            set_view: a.tab == TabArg::Set,
            observation: a.observation,
            free_light_deg: a.free_light,
            probe: a.probe,
            material: a.material,
            region: a.region,
            perceptual: a.perceptual,
            map: a.map,
        },
    )
}
