//! Training: patches of simulated (or reference-fitted) materials, a random
//! subset of each pixel's observations per step, the parameter loss against
//! label maps plus the rendering loss against the measurements (the seed's
//! semi-supervised training), Adam with warm-up and cosine decay.
//!
//! Everything a step draws comes from a counter-based generator keyed by
//! (seed, step), so a run stopped and resumed from a checkpoint draws exactly
//! the batches it would have drawn; the checkpoint holds the weights, the Adam
//! state and the loss history.

use super::file::{MODEL_FORMAT_VERSION, ModelHeader, load_model, save_model};
use super::net::{
    EXTRA_INPUTS, Heads, LABELS, Net, NetConfig, RenderInputs, Variant, heads, parameter_loss,
    rendering_loss,
};
use super::tokens::{PixelToken, TOKEN_FEATURES, TokenSource, pixel_inputs};
use crate::io::atomic::write_bytes_atomically;
use crate::io::error::{FormatError, Result};
use crate::io::maps_folder::read_fit;
use crate::io::ubofab::{LoadOptions, Material, list_materials};
use crate::model::FitRole;
use crate::model::SvbrdfMaps;
use crate::sim::rng::{Rng, mix};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod batch;
mod run;

pub use batch::{Batch, BatchTensors, StepLosses, forward_losses, make_batch};
#[cfg(test)]
#[allow(clippy::wildcard_imports)]
use run::*;
pub use run::{TrainProgress, TrainState, train};

/// Training settings (all recorded in the model file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainSettings {
    /// Patch or pixel network.
    pub variant: Variant,
    /// Optimiser steps.
    pub steps: usize,
    /// Seed of initialisation and sampling.
    pub seed: u64,
    /// Patch edge in pixels.
    pub patch: usize,
    /// Observations per pixel drawn per step: log-uniform in this range.
    pub tokens: (usize, usize),
    /// Tokens per step (batch = budget / (tokens x patch^2), at least 2).
    pub token_budget: usize,
    /// Peak learning rate.
    pub learning_rate: f64,
    /// Weight of the rendering loss against the parameter loss.
    pub render_weight: f32,
    /// Steps between checkpoints.
    pub checkpoint_every: usize,
    /// The fit used as labels (`ground-truth` for simulated sets, `reference`
    /// for real scans).
    pub labels: String,
    /// Every this many steps one material of the training pool is replaced by a
    /// freshly simulated one (the simulator's families in turn, labelled by its
    /// ground truth, the size of the material it replaces), so that a long run
    /// sees far more materials than the set holds; 0 (the default) keeps the
    /// set. Deterministic from the seed: a resumed run rebuilds the pool it had.
    #[serde(default)]
    pub fresh_every: usize,
    /// Start from this model's weights instead of a fresh initialisation (a
    /// fine-tune: new optimiser state, the schedule from step 0); `patch` and
    /// `pixel` name the shipped models. Ignored when resuming a checkpoint.
    #[serde(default)]
    pub init_model: Option<PathBuf>,
    /// With `fresh_every`: the fresh materials leave the closed loop in turn:
    /// rendered with the Ward model, then GGX, then sheen on GGX ([`fresh_truth`]),
    /// every other one with clipping at 2.0, LEDs up to 2 mm off and 3 % drift;
    /// labelled by the maps they were built from (the Ward equivalent).
    #[serde(default)]
    pub fresh_truths: bool,
    /// With `fresh_every`: the fresh materials' relief is in turn (every three
    /// fresh materials) the family's, ridges with 80 degree flanks and a dome
    /// ([`fresh_geometry`]), so that the network sees steep normals.
    #[serde(default)]
    pub fresh_geometry: bool,
}

/// The relief of the fresh material of `step` ([`TrainSettings::fresh_geometry`]):
/// the family's for three fresh materials, then ridges for three, then a dome
/// for three (so that each relief meets every truth of [`fresh_truth`]).
#[must_use]
pub fn fresh_geometry(settings: &TrainSettings, step: usize) -> crate::sim::steep::Geometry {
    use crate::sim::steep::Geometry;
    let k = step / settings.fresh_every.max(1);
    if settings.fresh_geometry {
        [Geometry::Family, Geometry::Ridges, Geometry::Dome][(k / 3) % 3]
    } else {
        Geometry::Family
    }
}

/// The true BRDF and capture effects of the fresh material of `step` when the
/// fresh materials leave the loop ([`TrainSettings::fresh_truths`]).
#[must_use]
pub fn fresh_truth(settings: &TrainSettings, step: usize) -> crate::sim::ScanSettings {
    use crate::sim::scanner::ScanTruth;
    let k = step / settings.fresh_every.max(1);
    let mut scan = crate::sim::ScanSettings {
        lls: false,
        ..crate::sim::ScanSettings::default()
    };
    if settings.fresh_truths {
        scan.truth = [ScanTruth::Ward, ScanTruth::Ggx, ScanTruth::Sheen][k % 3];
        if k % 2 == 1 {
            scan.saturation = Some(2.0);
            scan.led_error_mm = 2.0;
            scan.drift = 0.03;
        }
    }
    scan
}

impl Default for TrainSettings {
    fn default() -> Self {
        Self {
            variant: Variant::Patch,
            steps: 1000,
            seed: 7,
            patch: 32,
            tokens: (48, 488),
            token_budget: 600_000,
            learning_rate: 2e-3,
            render_weight: 0.3,
            checkpoint_every: 25,
            labels: FitRole::GroundTruth.name().into(),
            fresh_every: 0,
            init_model: None,
            fresh_truths: false,
            fresh_geometry: false,
        }
    }
}

/// One training material: measurements and label maps.
pub struct TrainMaterial {
    /// The measurements.
    pub material: Material,
    /// The labels.
    pub labels: SvbrdfMaps,
}

/// Loads every material of a set that has the label fit.
pub fn load_set(
    set: &Path,
    labels: &str,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<TrainMaterial>> {
    let dirs = list_materials(set)?;
    let mut out = Vec::new();
    for (i, dir) in dirs.iter().enumerate() {
        progress(i, dirs.len());
        let fit = dir.join("fits").join(labels);
        if !fit.join("fit.json").is_file() {
            continue;
        }
        let material = Material::load(
            dir,
            LoadOptions {
                measurements: true,
                lls: false,
            },
            &mut |_| true,
        )?;
        let (maps, _) = read_fit(&fit)?;
        if (maps.width, maps.height) != (material.width, material.height) {
            return Err(FormatError::SizeMismatch {
                path: fit,
                what: "label fit".into(),
                found_width: maps.width,
                found_height: maps.height,
                expected_width: material.width,
                expected_height: material.height,
            });
        }
        out.push(TrainMaterial {
            material,
            labels: maps,
        });
    }
    progress(dirs.len(), dirs.len());
    if out.is_empty() {
        return Err(FormatError::invalid(
            set,
            format!("no material of this set has a fit named {labels:?} to train against"),
        ));
    }
    Ok(out)
}

/// Warm-up over the first 5 % of the steps, then cosine decay to 1/20.
#[must_use]
pub fn learning_rate(s: &TrainSettings, step: usize) -> f64 {
    let warm = (s.steps / 20).max(1);
    if step < warm {
        return s.learning_rate * (step + 1) as f64 / warm as f64;
    }
    let t = (step - warm) as f64 / (s.steps - warm).max(1) as f64;
    let floor = s.learning_rate / 20.0;
    floor + (s.learning_rate - floor) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
}

/// Draws the loss history of a run (parameter loss dark, rendering loss light,
/// log scale, steps along x) as a PNG, for the model card. Written atomically.
pub fn plot_losses(losses: &[(usize, f32, f32)], path: &Path) -> Result<()> {
    let (w, h) = (640u32, 320u32);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let last = losses.last().map_or(1, |l| l.0.max(1));
    let values = losses
        .iter()
        .flat_map(|l| [l.1, l.2])
        .filter(|v| *v > 0.0 && v.is_finite());
    let (lo, hi) = values.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo < hi {
        (lo.ln(), hi.ln())
    } else {
        (-1.0, 1.0)
    };
    let margin = 20.0;
    let to_px = |step: usize, v: f32| {
        let x = margin + (w as f32 - 2.0 * margin) * step as f32 / last as f32;
        let y = h as f32 - margin - (h as f32 - 2.0 * margin) * (v.max(1e-9).ln() - lo) / (hi - lo);
        (x, y)
    };
    // Axes.
    for x in margin as u32..w - margin as u32 {
        img.put_pixel(x, h - margin as u32, image::Rgb([0, 0, 0]));
    }
    for y in margin as u32..h - margin as u32 {
        img.put_pixel(margin as u32, y, image::Rgb([0, 0, 0]));
    }
    for (series, colour) in [(1usize, [20u8, 60, 160]), (2, [230, 120, 30])] {
        let pts: Vec<(f32, f32)> = losses
            .iter()
            .map(|l| to_px(l.0, if series == 1 { l.1 } else { l.2 }))
            .collect();
        for seg in pts.windows(2) {
            let ((x0, y0), (x1, y1)) = (seg[0], seg[1]);
            let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
            for k in 0..=n {
                let t = k as f32 / n as f32;
                let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
                if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
                    img.put_pixel(x as u32, y as u32, image::Rgb(colour));
                }
            }
        }
    }
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgb8(img)
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|e| FormatError::invalid(path, format!("cannot encode the plot: {e}")))?;
    write_bytes_atomically(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rebuild on resume finds exactly the replacements the loop made.
    #[test]
    fn fresh_truths_cycle_through_the_families_and_effects() {
        use crate::sim::scanner::ScanTruth;
        let mut s = TrainSettings {
            fresh_every: 10,
            ..TrainSettings::default()
        };
        assert_eq!(fresh_truth(&s, 30).truth, ScanTruth::Ward);
        s.fresh_truths = true;
        let t: Vec<_> = (1..=6).map(|k| fresh_truth(&s, 10 * k)).collect();
        assert_eq!(
            t.iter().map(|x| x.truth).collect::<Vec<_>>(),
            [
                ScanTruth::Ggx,
                ScanTruth::Sheen,
                ScanTruth::Ward,
                ScanTruth::Ggx,
                ScanTruth::Sheen,
                ScanTruth::Ward
            ]
        );
        assert!(t[0].saturation.is_some() && t[1].saturation.is_none());
        assert!(t.iter().all(|x| !x.lls));
    }

    #[test]
    fn fresh_geometry_cycles_the_reliefs_across_the_truths() {
        use crate::sim::steep::Geometry;
        let mut s = TrainSettings {
            fresh_every: 10,
            fresh_truths: true,
            ..TrainSettings::default()
        };
        assert_eq!(fresh_geometry(&s, 40), Geometry::Family);
        s.fresh_geometry = true;
        let g: Vec<_> = (0..9).map(|k| fresh_geometry(&s, 10 * k)).collect();
        assert_eq!(
            &g[..4],
            [
                Geometry::Family,
                Geometry::Family,
                Geometry::Family,
                Geometry::Ridges
            ]
        );
        assert_eq!(g[6], Geometry::Dome);
        // Every relief meets every truth.
        let mut pairs: Vec<_> = (0..9)
            .map(|k| {
                (
                    format!("{:?}", fresh_truth(&s, 10 * k).truth),
                    format!("{:?}", g[k]),
                )
            })
            .collect();
        pairs.sort();
        pairs.dedup();
        assert_eq!(pairs.len(), 9);
    }

    #[test]
    fn last_fresh_step_matches_the_loop() {
        for (every, slots) in [(1, 1), (2, 3), (5, 2), (3, 7)] {
            let mut last = vec![None; slots];
            for before in 0..60 {
                for (slot, &want) in last.iter().enumerate() {
                    assert_eq!(
                        last_fresh_step(every, slots, slot, before),
                        want,
                        "every {every}, slots {slots}, slot {slot}, before {before}"
                    );
                }
                // The loop at step `before`.
                if before > 0 && before % every == 0 {
                    last[fresh_slot(every, slots, before)] = Some(before);
                }
            }
        }
    }
}
