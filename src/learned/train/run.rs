//! The training loop: checkpoints (exactly resumable), the fresh materials
//! that replace pool materials, the schedule's steps.

#[allow(clippy::wildcard_imports)]
use super::*;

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

pub(super) fn checkpoint_paths(ckpt: &Path) -> (PathBuf, PathBuf, PathBuf) {
    (
        ckpt.join("model.svbrdfnet"),
        ckpt.join("adam.bin"),
        ckpt.join("state.json"),
    )
}

pub(super) fn header_for(s: &TrainSettings, state: &TrainState) -> ModelHeader {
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

pub(super) fn save_checkpoint(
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
        // A diverged run never becomes a model: its weights would be NaN.
        if !(lp.is_finite() && lr_.is_finite()) {
            return Err(FormatError::invalid(
                set,
                format!(
                    "training diverged at step {}: parameter loss {lp}, rendering loss {lr_} (lower --lr or --render-weight); no model written, the last checkpoint in {} is kept",
                    state.step + 1,
                    ckpt.display()
                ),
            ));
        }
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
pub(super) fn initial_model(path: &Path, variant: Variant, device: &Device) -> Result<Net> {
    use crate::learned::file::load_model_bytes;
    use crate::learned::infer::{SHIPPED_PATCH, SHIPPED_PIXEL};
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
pub(super) fn fresh_slot(every: usize, slots: usize, step: usize) -> usize {
    (step / every - 1) % slots.max(1)
}

/// The last step before `before` whose fresh material went into `slot`, if any.
pub(super) fn last_fresh_step(
    every: usize,
    slots: usize,
    slot: usize,
    before: usize,
) -> Option<usize> {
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
pub(super) fn fresh_material(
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
