//! The fit jobs' workers: the reference and the learned fit of one material,
//! each checked and locked before it runs and written as the CLI writes it.

use super::{FitJobs, FitTarget, Outcome, Running};
use crate::io::ubofab::Material;
use crate::model::{FitRole, SvbrdfMaps};
use crate::ui::jobs::{Job, JobError};
use std::path::Path;
use std::sync::Arc;

impl FitJobs {
    /// Starts the reference fit of `t` on a worker thread, unless one runs;
    /// it is written to `fits/reference` (with the hold-out of the fit it
    /// replaces), and its tiles fill "REF (fitting)" as they finish. Returns
    /// whether it started (the fits shown change at once: the partial maps
    /// take the REF slot, so it never shows the earlier fit meanwhile).
    pub(super) fn start_reference(&mut self, ctx: &egui::Context, t: FitTarget) -> bool {
        if self.reference.is_some() {
            return false;
        }
        self.reference_outcome = Outcome::default();
        let FitTarget {
            index,
            id,
            material,
            generation,
        } = t;
        let out = material.files.fit_dir(FitRole::Reference.name());
        // One slot per tile: the channel is bounded and a worker never blocks.
        let tiles = material.width.div_ceil(crate::fit::reference::FIT_TILE)
            * material.height.div_ceil(crate::fit::reference::FIT_TILE);
        let (tile_tx, tile_rx) = std::sync::mpsc::sync_channel(tiles.max(1));
        self.tiles = Some(tile_rx);
        let mut partial = SvbrdfMaps::unfitted(
            material.width,
            material.height,
            material.info.size_mm.0,
            material.info.size_mm.1,
        );
        partial.height_map_mm = material.xyz_mm.iter().map(|p| p.z).collect();
        self.partial = Some((generation, Arc::new(partial)));
        let repaint = ctx.clone();
        let job = Job::spawn(
            ctx,
            "reference-fit",
            format!("Reference fit of {id}"),
            generation,
            move |h| {
                use crate::fit::observations::ScannerSource;
                use crate::fit::reference::ReferenceSettings;
                let settings = ReferenceSettings::default();
                // A refit keeps the hold-out of the fit it replaces (on the
                // fit's own copy of the measurements).
                let (material, held) = held_out_like(material, &out)?;
                let source = ScannerSource::new(&material);
                let prepared = prepare_own_fit(&out)?;
                let pool = crate::ui::jobs::background_pool("reference-fit")?;
                pool.install(|| {
                    crate::fit::run::fit_and_write(
                        &material.files.dir,
                        &source,
                        None,
                        &settings,
                        held.as_ref(),
                        prepared,
                        &|p| {
                            h.progress(
                                p.done as f32 / p.total.max(1) as f32,
                                format!("{} / {} pixels", p.done, p.total),
                            )
                        },
                        &|t| {
                            let _ = tile_tx.try_send(t.clone());
                            repaint.request_repaint();
                        },
                    )
                })
                .map_err(JobError::from)?;
                Ok(crate::io::fits::fit_versions(&material.files.dir))
            },
        );
        self.reference = Some(Running { index, job });
        true
    }

    /// Starts the learned fit (the shipped patch model) of `t` on a worker
    /// thread, unless one runs; it is written to `fits/learned` (with
    /// `network_only`: the network's own maps, to `fits/learned-network`).
    /// The network's maps show as "OURS (network; refining)" once they come.
    pub(super) fn start_learned(&mut self, ctx: &egui::Context, t: FitTarget, network_only: bool) {
        if self.learned.is_some() {
            return;
        }
        self.learned_outcome = Outcome::default();
        let FitTarget {
            index,
            id,
            material,
            generation,
        } = t;
        let out = material.files.fit_dir(if network_only {
            FitRole::LearnedNetwork.name()
        } else {
            FitRole::Learned.name()
        });
        let what = if network_only {
            "Network-only fit"
        } else {
            "Learned fit"
        };
        // One slot: the network's maps are sent once, and a worker never blocks.
        let (network_tx, network_rx) = std::sync::mpsc::sync_channel(1);
        self.network_rx = Some(network_rx);
        self.learned_partial = None;
        let repaint = ctx.clone();
        let job = Job::spawn(
            ctx,
            "learned-fit",
            format!("{what} of {id}"),
            generation,
            move |h| {
                // Checked and locked first, as every writer of a fit.
                let prepared = prepare_own_fit(&out)?;
                let (material, held) = held_out_like(material, &out)?;
                let mut model =
                    crate::learned::LearnedModel::shipped(crate::learned::Variant::Patch)
                        .map_err(JobError::from)?;
                model.solve_albedos = !network_only;
                let source = crate::learned::tokens::TokenSource::new(&material);
                let pool = crate::ui::jobs::background_pool("learned-fit")?;
                pool.install(|| {
                    crate::learned::run::fit_source_and_write(
                        &material.files.dir,
                        &source,
                        &model,
                        held.as_ref(),
                        prepared,
                        // The work's units mean nothing to a user: the bar
                        // shows the percentage.
                        &mut |d, n| h.progress(d as f32 / n.max(1) as f32, String::new()),
                        &|maps| {
                            // Packed for the GPU here, not on the UI thread.
                            let pack = crate::gpu::FitPack::new(maps);
                            let _ = network_tx.try_send((maps.clone(), pack));
                            repaint.request_repaint();
                        },
                    )
                })
                .map_err(JobError::from)?;
                Ok(crate::io::fits::fit_versions(&material.files.dir))
            },
        );
        self.learned = Some(Running { index, job });
    }
}

/// The material a refit of `out` sees: the hold-out rule recorded by the fit
/// it replaces applied to a copy of the measurements (which costs a copy of
/// them for as long as the fit runs), or the shared material as it is.
fn held_out_like(
    material: Arc<Material>,
    out: &Path,
) -> Result<(Arc<Material>, Option<crate::fit::holdout::HeldOut>), String> {
    let Some(rule) = crate::fit::holdout::recorded(out)
        .and_then(|h| h.rule.parse::<crate::fit::holdout::HoldOutRule>().ok())
    else {
        return Ok((material, None));
    };
    let mut own = Arc::unwrap_or_clone(material);
    let held = crate::fit::holdout::HeldOut::apply_to_material(&mut own, &rule)
        .map_err(|e| e.to_string())?;
    Ok((Arc::new(own), Some(held)))
}

/// Checks and locks a fit folder the window writes (ours may be replaced).
pub(in crate::ui::app) fn prepare_own_fit(
    out: &Path,
) -> Result<crate::io::output::Prepared, String> {
    crate::io::output::prepare(
        out,
        crate::io::output::OutputKind::MapsFolder,
        &crate::io::output::OutputOptions::replace_own(),
    )
    .map_err(|e| e.to_string())
}
