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
use crate::model::SvbrdfMaps;
use crate::sim::rng::{Rng, mix};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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
            labels: "ground-truth".into(),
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

/// A batch on the CPU, laid out as the network wants it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Patches.
    pub b: usize,
    /// Tokens per pixel.
    pub k: usize,
    /// Patch edge.
    pub p: usize,
    /// [B, K, P, P, F].
    pub tokens: Vec<f32>,
    /// [B, K, P, P].
    pub mask: Vec<f32>,
    /// l, v, target, weights: 12 planes [12][B, K, P, P].
    pub geometry: Vec<f32>,
    /// [B, K, P, P].
    pub colour: Vec<f32>,
    /// [B, K, P, P].
    pub confidence: Vec<f32>,
    /// [B, 3, P, P].
    pub tangent: Vec<f32>,
    /// Per-pixel inputs [B, EXTRA_INPUTS, P, P].
    pub extra: Vec<f32>,
    /// [B, 13, P, P].
    pub labels: Vec<f32>,
}

/// Draws the batch of `step`.
#[must_use]
pub fn make_batch(
    sources: &[TokenSource<'_>],
    labels: &[&SvbrdfMaps],
    s: &TrainSettings,
    step: usize,
) -> Batch {
    let mut rng = Rng::new(mix(s.seed ^ mix(step as u64 + 1)));
    let n_images = sources[0].images.len();
    let (lo, hi) = (
        s.tokens.0.min(n_images).max(1),
        s.tokens.1.min(n_images).max(1),
    );
    let k = ((lo as f32).ln() + rng.next_f32() * ((hi as f32).ln() - (lo as f32).ln()))
        .exp()
        .round() as usize;
    let k = k.clamp(lo, hi);
    let p = s.patch;
    let b = (s.token_budget / (k * p * p)).clamp(2, 16);
    let picks: Vec<(usize, usize, usize, u64)> = (0..b)
        .map(|_| {
            let m = ((rng.next_f32() * sources.len() as f32) as usize).min(sources.len() - 1);
            let src = &sources[m];
            let x0 = (rng.next_f32() * (src.width().saturating_sub(p) + 1) as f32) as usize;
            let y0 = (rng.next_f32() * (src.height().saturating_sub(p) + 1) as f32) as usize;
            (
                m,
                x0.min(src.width().saturating_sub(p)),
                y0.min(src.height().saturating_sub(p)),
                mix(rng.seed() ^ rng.next_f32().to_bits() as u64),
            )
        })
        .collect();
    let pp = p * p;
    let parts: Vec<Batch> = picks
        .par_iter()
        .map(|&(m, x0, y0, subset_seed)| {
            let src = &sources[m];
            let lab = labels[m];
            // The images of this patch: a partial Fisher-Yates shuffle.
            let mut order: Vec<usize> = (0..src.images.len()).collect();
            let mut r = Rng::new(subset_seed);
            for i in 0..k {
                let j = i
                    + ((r.next_f32() * (order.len() - i) as f32) as usize).min(order.len() - i - 1);
                order.swap(i, j);
            }
            let mut part = Batch {
                tokens: vec![0.0; k * pp * TOKEN_FEATURES],
                mask: vec![0.0; k * pp],
                geometry: vec![0.0; 12 * k * pp],
                colour: vec![0.0; k * pp],
                confidence: vec![0.0; k * pp],
                tangent: vec![0.0; 3 * pp],
                extra: vec![0.0; EXTRA_INPUTS * pp],
                labels: vec![0.0; LABELS * pp],
                ..Batch::default()
            };
            let mut toks: Vec<PixelToken> = Vec::with_capacity(k);
            for y in 0..p {
                for x in 0..p {
                    let (col, row) = (x0 + x, y0 + y);
                    let q = y * p + x;
                    toks.clear();
                    for (slot, &image) in order[..k].iter().enumerate() {
                        let i = slot * pp + q;
                        let plane = k * pp;
                        if let Some(t) = src.token(image, col, row) {
                            toks.push(t);
                            part.tokens[i * TOKEN_FEATURES..(i + 1) * TOKEN_FEATURES]
                                .copy_from_slice(&t.features);
                            part.mask[i] = 1.0;
                            let g = [
                                t.l.x,
                                t.l.y,
                                t.l.z,
                                t.v.x,
                                t.v.y,
                                t.v.z,
                                t.target[0],
                                t.target[1],
                                t.target[2],
                                t.weights[0],
                                t.weights[1],
                                t.weights[2],
                            ];
                            for (c, &gv) in g.iter().enumerate() {
                                part.geometry[c * plane + i] = gv;
                            }
                            part.colour[i] = f32::from(u8::from(t.colour));
                            part.confidence[i] = src.confidence(col, row, t.l, t.v);
                        } else {
                            // Harmless geometry for masked tokens (weight 0).
                            part.geometry[2 * plane + i] = 1.0;
                            part.geometry[5 * plane + i] = 1.0;
                        }
                    }
                    let tg = src.tangent(col, row);
                    part.tangent[q] = tg.x;
                    part.tangent[pp + q] = tg.y;
                    part.tangent[2 * pp + q] = tg.z;
                    let extra = pixel_inputs(src.slopes(col, row), tg, &mut toks);
                    for (c, &e) in extra.iter().enumerate() {
                        part.extra[c * pp + q] = e;
                    }
                    let j = row * src.width() + col;
                    let f0 = lab.f0[j];
                    let l = [
                        lab.diffuse[j][0],
                        lab.diffuse[j][1],
                        lab.diffuse[j][2],
                        lab.specular[j][0] * f0,
                        lab.specular[j][1] * f0,
                        lab.specular[j][2] * f0,
                        f0,
                        lab.sigma[j][0].ln(),
                        lab.sigma[j][1].ln(),
                        lab.normal[j][0],
                        lab.normal[j][1],
                        lab.normal[j][2],
                        lab.alpha[j],
                    ];
                    for (c, &lv) in l.iter().enumerate() {
                        part.labels[c * pp + q] = lv;
                    }
                }
            }
            part
        })
        .collect();
    // Concatenate; geometry planes are [12][B][K][P][P].
    let mut out = Batch {
        b,
        k,
        p,
        ..Batch::default()
    };
    for part in &parts {
        out.tokens.extend_from_slice(&part.tokens);
        out.mask.extend_from_slice(&part.mask);
        out.colour.extend_from_slice(&part.colour);
        out.confidence.extend_from_slice(&part.confidence);
        out.tangent.extend_from_slice(&part.tangent);
        out.extra.extend_from_slice(&part.extra);
        out.labels.extend_from_slice(&part.labels);
    }
    let plane = k * pp;
    for c in 0..12 {
        for part in &parts {
            out.geometry
                .extend_from_slice(&part.geometry[c * plane..(c + 1) * plane]);
        }
    }
    out
}

/// The tensors of a batch.
pub struct BatchTensors {
    /// [B, K, P, P, F].
    pub tokens: Tensor<5>,
    /// [B, K, P, P].
    pub mask: Tensor<4>,
    /// Per-pixel inputs [B, EXTRA_INPUTS, P, P].
    pub extra: Tensor<4>,
    /// [B, 13, P, P].
    pub labels: Tensor<4>,
    /// For the rendering loss.
    pub render: RenderInputs,
}

impl Batch {
    /// Moves the batch to `device`.
    #[must_use]
    pub fn to_tensors(&self, device: &Device) -> BatchTensors {
        let (b, k, p) = (self.b, self.k, self.p);
        let t4 = |v: &[f32], c: usize| {
            Tensor::<4>::from_data(TensorData::new(v.to_vec(), [b, c, p, p]), device)
        };
        let plane = b * k * p * p;
        let g: Vec<Tensor<4>> = (0..12)
            .map(|c| t4(&self.geometry[c * plane..(c + 1) * plane], k))
            .collect();
        let mask = t4(&self.mask, k);
        BatchTensors {
            tokens: Tensor::<5>::from_data(
                TensorData::new(self.tokens.clone(), [b, k, p, p, TOKEN_FEATURES]),
                device,
            ),
            extra: t4(&self.extra, EXTRA_INPUTS),
            labels: t4(&self.labels, LABELS),
            render: RenderInputs {
                l: [g[0].clone(), g[1].clone(), g[2].clone()],
                v: [g[3].clone(), g[4].clone(), g[5].clone()],
                target: [g[6].clone(), g[7].clone(), g[8].clone()],
                weights: [g[9].clone(), g[10].clone(), g[11].clone()],
                colour: t4(&self.colour, k),
                confidence: t4(&self.confidence, k) * mask.clone(),
                tangent: t4(&self.tangent, 3),
            },
            mask,
        }
    }
}

/// The prediction and losses of one batch.
pub struct StepLosses {
    /// The parameter loss.
    pub parameter: Tensor<1>,
    /// The rendering loss.
    pub render: Tensor<1>,
    /// The prediction.
    pub heads: Heads,
}

/// Forward pass and losses.
#[must_use]
pub fn forward_losses(net: &Net, t: &BatchTensors) -> StepLosses {
    let pooled = net.encode(t.tokens.clone(), t.mask.clone());
    let raw = net.forward_pooled(pooled, t.extra.clone());
    let h = heads(&raw);
    StepLosses {
        parameter: parameter_loss(&h, &t.labels),
        render: rendering_loss(&h, &t.render),
        heads: h,
    }
}

/// What a checkpoint's `state.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Steps done.
    pub step: usize,
    /// The settings of the run.
    pub settings: TrainSettings,
    /// The training set.
    pub set: PathBuf,
    /// (step, parameter loss, rendering loss) every 10 steps.
    pub losses: Vec<(usize, f32, f32)>,
    /// Wall seconds spent so far.
    pub seconds: f64,
}

fn checkpoint_paths(ckpt: &Path) -> (PathBuf, PathBuf, PathBuf) {
    (
        ckpt.join("model.svbrdfnet"),
        ckpt.join("adam.bin"),
        ckpt.join("state.json"),
    )
}

fn header_for(s: &TrainSettings, state: &TrainState) -> ModelHeader {
    ModelHeader {
        format_version: MODEL_FORMAT_VERSION,
        config: NetConfig::standard(s.variant),
        training_tokens: s.tokens,
        training: serde_json::json!({
            "set": state.set,
            "settings": s,
            "steps_done": state.step,
            "seconds": state.seconds,
            "final_losses": state.losses.last(),
            "program": format!("svbrdf-inspector {}", env!("CARGO_PKG_VERSION")),
        }),
    }
}

fn save_checkpoint(
    ckpt: &Path,
    net: &Net,
    optim: &ModuleOptimizer,
    state: &TrainState,
) -> Result<()> {
    std::fs::create_dir_all(ckpt)
        .map_err(|e| FormatError::io(ckpt, "creating the checkpoint folder", e))?;
    let (model, adam, st) = checkpoint_paths(ckpt);
    save_model(&model, net.clone(), &header_for(&state.settings, state))?;
    let bytes = optim.clone().into_bytes().map_err(|e| {
        FormatError::invalid(&adam, format!("cannot serialise the optimiser: {e:?}"))
    })?;
    write_bytes_atomically(&adam, &bytes)?;
    let json =
        serde_json::to_vec_pretty(state).map_err(|e| FormatError::invalid(&st, e.to_string()))?;
    write_bytes_atomically(&st, &json)
}

/// Progress of a run: (step, steps, parameter loss, rendering loss, seconds per step).
pub type TrainProgress<'a> = &'a mut dyn FnMut(usize, usize, f32, f32, f64) -> bool;

/// Trains (or resumes from `resume`, a checkpoint folder) and writes the model
/// to `out` and checkpoints to `ckpt`. Returns the final state.
pub fn train(
    set: &Path,
    data: &[TrainMaterial],
    settings: &TrainSettings,
    out: &Path,
    ckpt: &Path,
    resume: Option<&Path>,
    progress: TrainProgress<'_>,
) -> Result<TrainState> {
    let device = Device::flex().autodiff();
    let config = NetConfig::standard(settings.variant);
    let (mut net, mut optim, mut state) = match resume {
        Some(dir) => {
            let (model, adam, st) = checkpoint_paths(dir);
            let state: TrainState = serde_json::from_slice(
                &std::fs::read(&st)
                    .map_err(|e| FormatError::io(&st, "reading the training state", e))?,
            )
            .map_err(|e| FormatError::invalid(&st, format!("not a training state: {e}")))?;
            if state.settings.variant != settings.variant || state.settings.seed != settings.seed {
                return Err(FormatError::invalid(
                    &st,
                    format!(
                        "checkpoint is of variant {} seed {}, the run asks for {} seed {}",
                        state.settings.variant.name(),
                        state.settings.seed,
                        settings.variant.name(),
                        settings.seed
                    ),
                ));
            }
            let (net, _) = load_model(&model, Some(settings.variant), &device)?;
            let bytes = std::fs::read(&adam)
                .map_err(|e| FormatError::io(&adam, "reading the optimiser state", e))?;
            let optim = AdamConfig::new()
                .init()
                .from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
                .map_err(|e| {
                    FormatError::invalid(&adam, format!("optimiser state does not read: {e:?}"))
                })?;
            (
                net,
                optim,
                TrainState {
                    settings: settings.clone(),
                    ..state
                },
            )
        }
        None => (
            match &settings.init_model {
                None => Net::seeded(&config, &device, settings.seed),
                Some(p) => initial_model(p, settings.variant, &device)?,
            },
            AdamConfig::new().init(),
            TrainState {
                step: 0,
                settings: settings.clone(),
                set: set.to_path_buf(),
                losses: Vec::new(),
                seconds: 0.0,
            },
        ),
    };
    // The pool: the set's materials, some replaced by fresh ones. A resumed
    // run rebuilds the replacements made before its step.
    let mut fresh: Vec<Option<TrainMaterial>> = (0..data.len()).map(|_| None).collect();
    if settings.fresh_every > 0 {
        for (slot, f) in fresh.iter_mut().enumerate() {
            if let Some(r) = last_fresh_step(settings.fresh_every, data.len(), slot, state.step) {
                *f = Some(fresh_material(
                    settings,
                    r,
                    slot,
                    data[slot].material.width,
                    ckpt,
                )?);
            }
        }
    }
    let mut window = (0.0f32, 0.0f32, 0usize);
    while state.step < settings.steps {
        let t0 = std::time::Instant::now();
        let step = state.step;
        if settings.fresh_every > 0 && step > 0 && step.is_multiple_of(settings.fresh_every) {
            let slot = fresh_slot(settings.fresh_every, data.len(), step);
            fresh[slot] = Some(fresh_material(
                settings,
                step,
                slot,
                data[slot].material.width,
                ckpt,
            )?);
        }
        let pool: Vec<&TrainMaterial> = fresh
            .iter()
            .zip(data)
            .map(|(f, d)| f.as_ref().unwrap_or(d))
            .collect();
        let sources: Vec<TokenSource<'_>> =
            pool.iter().map(|d| TokenSource::new(&d.material)).collect();
        let labels: Vec<&SvbrdfMaps> = pool.iter().map(|d| &d.labels).collect();
        let batch = make_batch(&sources, &labels, settings, step);
        let t = batch.to_tensors(&device);
        let losses = forward_losses(&net, &t);
        let lp = losses.parameter.clone().into_scalar::<f32>();
        let lr_ = losses.render.clone().into_scalar::<f32>();
        let loss = losses.parameter + losses.render * settings.render_weight;
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optim.step(learning_rate(settings, step), net, grads);
        state.step += 1;
        let dt = t0.elapsed().as_secs_f64();
        state.seconds += dt;
        window = (window.0 + lp, window.1 + lr_, window.2 + 1);
        if state.step.is_multiple_of(10) || state.step == settings.steps {
            let n = window.2.max(1) as f32;
            state.losses.push((state.step, window.0 / n, window.1 / n));
            window = (0.0, 0.0, 0);
        }
        let keep_going = progress(state.step, settings.steps, lp, lr_, dt);
        if state.step.is_multiple_of(settings.checkpoint_every)
            || state.step == settings.steps
            || !keep_going
        {
            save_checkpoint(ckpt, &net, &optim, &state)?;
        }
        if !keep_going {
            return Err(FormatError::Cancelled { path: ckpt.into() });
        }
    }
    save_model(out, net, &header_for(settings, &state))?;
    plot_losses(&state.losses, &out.with_extension("loss.png"))?;
    Ok(state)
}

/// The weights a fine-tune starts from: a model file, or a shipped model by
/// name (`patch`, `pixel`); of the run's variant, else a typed error naming both.
fn initial_model(path: &Path, variant: Variant, device: &Device) -> Result<Net> {
    use super::file::load_model_bytes;
    use super::infer::{SHIPPED_PATCH, SHIPPED_PIXEL};
    let shipped = match path.to_str() {
        Some("patch") => Some(SHIPPED_PATCH),
        Some("pixel") => Some(SHIPPED_PIXEL),
        _ => None,
    };
    let (net, _) = match shipped {
        Some(bytes) => load_model_bytes(path, bytes, Some(variant), device)?,
        None => load_model(path, Some(variant), device)?,
    };
    Ok(net)
}

/// Which pool slot the fresh material of `step` (a multiple of `every`)
/// replaces: the slots in turn.
fn fresh_slot(every: usize, slots: usize, step: usize) -> usize {
    (step / every - 1) % slots.max(1)
}

/// The last step before `before` whose fresh material went into `slot`, if any.
fn last_fresh_step(every: usize, slots: usize, slot: usize, before: usize) -> Option<usize> {
    // Replacement j (j = 0, 1, ...) happens at step every (j + 1) into slot
    // j mod slots.
    let last_j = before.checked_sub(1)? / every;
    let last_j = last_j.checked_sub(1)?;
    if last_j < slot {
        return None;
    }
    let j = slot + (last_j - slot) / slots * slots;
    Some(every * (j + 1))
}

/// Simulates the fresh material of `step` into `ckpt/fresh/slotNNN/` (our own
/// folder, replaced each time) and loads it, its ground truth as the labels.
fn fresh_material(
    settings: &TrainSettings,
    step: usize,
    slot: usize,
    size: usize,
    ckpt: &Path,
) -> Result<TrainMaterial> {
    use crate::sim::{Family, families, material_seed, scanner};
    const SALT: u64 = 0xF4E5_A11E_D5E7_0001;
    let family = Family::ALL[(step / settings.fresh_every.max(1)) % Family::ALL.len()];
    let seed = material_seed(settings.seed ^ SALT, step);
    let mut maps = families::generate(family, size.max(8), seed);
    crate::sim::steep::apply(&mut maps, fresh_geometry(settings, step));
    let dir = ckpt.join("fresh").join(format!("slot{slot:03}"));
    if dir.exists() {
        std::fs::remove_dir_all(&dir)
            .map_err(|e| FormatError::io(&dir, "cannot clear the fresh material's folder", e))?;
    }
    let scan = fresh_truth(settings, step);
    scanner::scan_material(&dir, "fresh", family, &maps, seed, &scan, &mut |_| true)?;
    let material = Material::load(
        &dir,
        LoadOptions {
            measurements: true,
            lls: false,
        },
        &mut |_| true,
    )?;
    Ok(TrainMaterial {
        material,
        labels: maps,
    })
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
