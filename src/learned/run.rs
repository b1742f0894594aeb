//! The learned fit as a use case: load a material (or capture), run the
//! network with its refinement, and write the maps folder with its producer
//! record and inputs. The CLI's `fit --method learned`, `batch fit` and the
//! window's learned-fit job call these.

use super::infer::{LearnedModel, LearnedStats, TILE, fit_learned_showing};
use super::tokens::TokenSource;
use crate::io::error::{FormatError, Result};
use crate::io::maps_folder::write_fit_prepared;
use crate::io::output::Prepared;
use crate::io::stamp::{FileStamp, material_inputs};
use crate::io::ubofab::{LoadOptions, Material};
use crate::model::SvbrdfMaps;
use std::path::Path;

/// What a finished learned fit reports.
#[derive(Clone, Debug)]
pub struct LearnedRun {
    /// The fitted maps (as written).
    pub maps: SvbrdfMaps,
    /// The network's and the refinement's statistics.
    pub stats: LearnedStats,
    /// Seconds the load took.
    pub load_seconds: f64,
    /// Seconds the fit took (not counting load and write).
    pub seconds: f64,
    /// What reading a directional capture skipped (warnings) and dropped
    /// (notes).
    pub warnings: Vec<String>,
    /// See `warnings`.
    pub notes: Vec<String>,
}

/// The inputs of a learned fit of `material`: its files and the model.
pub fn learned_inputs(material: &Path, model: &LearnedModel) -> Result<Vec<FileStamp>> {
    let mut inputs = material_inputs(material)?;
    inputs.push(model.stamp.clone());
    Ok(inputs)
}

/// Loads `material` (a scanner material, or a directional capture with
/// `filenames.txt`), fits it with `model` and writes the maps folder into
/// `out`, prepared (checked and locked) before. `progress(done, total)`
/// returns false to cancel ([`FormatError::Cancelled`], nothing written). A
/// fit in which no pixel is valid is an error, and nothing is written.
/// With `hold_out`, the images it chooses are held out of the fit's own copy
/// of the measurements ([`crate::fit::holdout`]) and recorded in `fit.json`.
pub fn fit_and_write(
    material: &Path,
    model: &LearnedModel,
    hold_out: Option<&crate::fit::holdout::HoldOutRule>,
    out: Prepared,
    progress: &mut (dyn FnMut(usize, usize) -> bool + Send),
) -> Result<LearnedRun> {
    let t_load = std::time::Instant::now();
    let (mut mat, mut capture);
    let (mut warnings, mut notes) = (Vec::new(), Vec::new());
    let mut held = None;
    let source = if material.join("filenames.txt").is_file() {
        capture = crate::io::directional::DirectionalCapture::read(material, &mut |_| true)?;
        warnings.extend(capture.warnings.iter().cloned());
        notes.extend(capture.clipped_note());
        if let Some(rule) = hold_out {
            held = Some(crate::fit::holdout::HeldOut::apply_to_capture(
                &mut capture,
                rule,
            )?);
        }
        TokenSource::directional(&capture)
    } else {
        mat = Material::load(
            material,
            LoadOptions {
                measurements: true,
                lls: false,
            },
            &mut |_| true,
        )?;
        if let Some(rule) = hold_out {
            held = Some(crate::fit::holdout::HeldOut::apply_to_material(
                &mut mat, rule,
            )?);
        }
        TokenSource::new(&mat)
    };
    let load_seconds = t_load.elapsed().as_secs_f64();
    let (maps, stats, seconds) = fit_source_and_write(
        material,
        &source,
        model,
        held.as_ref(),
        out,
        progress,
        &|_| {},
    )?;
    Ok(LearnedRun {
        maps,
        stats,
        load_seconds,
        seconds,
        warnings,
        notes,
    })
}

/// The one learned-fit use case under every caller: runs the network on
/// `source` (the measurements of the folder `material`, which errors name)
/// with its refinement, and writes the maps folder into `out`, prepared
/// (checked and locked) before the fit ran. `held` records what the caller
/// held out of the measurements; `on_network` sees the network's maps before
/// the refinement starts (the window shows them). A fit in which no pixel is
/// valid is an error, and nothing is written. Returns the maps, the
/// statistics and the fit's seconds.
pub fn fit_source_and_write(
    material: &Path,
    source: &TokenSource<'_>,
    model: &LearnedModel,
    held: Option<&crate::fit::holdout::HeldOut>,
    out: Prepared,
    progress: &mut (dyn FnMut(usize, usize) -> bool + Send),
    on_network: &dyn Fn(&SvbrdfMaps),
) -> Result<(SvbrdfMaps, LearnedStats, f64)> {
    let t = std::time::Instant::now();
    let (maps, stats) = fit_learned_showing(source, model, TILE, progress, on_network)?;
    let seconds = t.elapsed().as_secs_f64();
    if let Some(v) = &maps.validity
        && !v.iter().any(|&x| x > 0.5)
    {
        return Err(FormatError::invalid(
            material,
            "no pixel has enough valid observations to fit; nothing written",
        ));
    }
    let producer = super::producer(model, &stats, seconds)
        .with_inputs(&learned_inputs(material, model)?)
        .with_hold_out(held);
    write_fit_prepared(out, &maps, &producer)?;
    Ok((maps, stats, seconds))
}
