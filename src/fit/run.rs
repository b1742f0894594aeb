//! The reference fit as a use case: fit a material (or capture) and write its
//! maps folder with the one producer record. The CLI's `fit`, the window's
//! "Fit reference" and the demo set's fits each call [`fit_and_write`] once.

use super::observations::ObservationSource;
use super::reference::{
    CONSTRAINED_MIN_OBSERVATIONS, FitProgress, FitStats, ReferenceSettings, TileResult, fit_source,
};
use crate::io::error::{FormatError, Result};
use crate::io::maps_folder::{Producer, write_fit_prepared};
use crate::io::output::Prepared;
use crate::model::FitRole;
use crate::model::SvbrdfMaps;
use std::path::Path;

/// The `producer` record of a reference fit's `fit.json`: the fitter, its
/// settings, the warm start (if any), the threads and the fit's statistics.
#[must_use]
pub fn reference_producer(
    settings: &ReferenceSettings,
    stats: &FitStats,
    init: Option<&Path>,
    seconds: f64,
) -> Producer {
    Producer {
        method: FitRole::Reference.name().into(),
        settings: serde_json::json!({
            "fitter": "svbrdf-inspector reference (Levenberg-Marquardt)",
            "settings": settings,
            "init": init.map(|p| p.display().to_string()),
            "threads": rayon::current_num_threads(),
            "stats": stats,
        }),
        seconds,
    }
}

/// What a finished reference fit reports.
#[derive(Clone, Debug)]
pub struct FitRun {
    /// The fitted maps (as written).
    pub maps: SvbrdfMaps,
    /// The fit's statistics.
    pub stats: FitStats,
    /// Seconds the fit took (not counting the write).
    pub seconds: f64,
}

/// Fits `source` (the measurements of `material`, which errors name) with the
/// reference fit, warm-started from `init` (its path and maps) if given, and
/// writes the maps folder into `out` (recording the inputs' sizes and times),
/// an output prepared (checked and locked)
/// before the fit ran. `progress` returns false to cancel: the error is
/// [`FormatError::Cancelled`] and nothing is written; a fit in which no pixel
/// has enough observations is an error naming the counts, and nothing is
/// written either. `hold_out` is what the caller held out of `source`'s
/// measurements ([`crate::fit::holdout`]), recorded in `fit.json`.
pub fn fit_and_write(
    material: &Path,
    source: &dyn ObservationSource,
    init: Option<(&Path, &SvbrdfMaps)>,
    settings: &ReferenceSettings,
    hold_out: Option<&crate::fit::holdout::HeldOut>,
    out: Prepared,
    progress: &(dyn Fn(FitProgress) -> bool + Sync),
    on_tile: &(dyn Fn(&TileResult) + Sync),
) -> Result<FitRun> {
    let t = std::time::Instant::now();
    let (maps, stats) = fit_source(source, init.map(|i| i.1), settings, progress, on_tile)
        .ok_or_else(|| FormatError::Cancelled {
            path: material.to_path_buf(),
        })?;
    let seconds = t.elapsed().as_secs_f64();
    if stats.invalid == stats.pixels {
        return Err(FormatError::invalid(
            material,
            format!(
                "no pixel can be fitted: the most usable observations any pixel has is {}; the full fit needs {} (--min-observations) and the constrained fit {}; nothing written",
                stats.most_observations, settings.min_observations, CONSTRAINED_MIN_OBSERVATIONS
            ),
        ));
    }
    let producer = reference_producer(settings, &stats, init.map(|i| i.0), seconds)
        .with_inputs(&crate::io::stamp::material_inputs(material)?)
        .with_hold_out(hold_out);
    write_fit_prepared(out, &maps, &producer)?;
    Ok(FitRun {
        maps,
        stats,
        seconds,
    })
}
