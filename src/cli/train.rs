//! `train`: the learned fit's network on a set with label fits.

#[allow(clippy::wildcard_imports)]
use super::*;
use svbrdf_inspector::model::FitRole;

#[derive(clap::Args)]
#[allow(clippy::struct_excessive_bools)]
pub(crate) struct TrainArgs {
    /// The training set (a folder of materials).
    #[arg(long)]
    pub(crate) set: PathBuf,
    /// The model file to write (e.g. assets/models/patch.svbrdfnet).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// `patch` (CNN over patches) or `pixel` (the pixel-wise ablation).
    #[arg(long, default_value = "patch")]
    pub(crate) variant: String,
    /// Optimiser steps.
    #[arg(long, default_value_t = 1000)]
    pub(crate) steps: usize,
    /// Seed of initialisation and sampling.
    #[arg(long, default_value_t = 7)]
    pub(crate) seed: u64,
    /// Resume from this checkpoint folder (default checkpoint folder: OUT.ckpt).
    #[arg(long)]
    pub(crate) resume: Option<PathBuf>,
    /// The fit used as labels.
    #[arg(long, default_value = FitRole::GroundTruth.name())]
    pub(crate) labels: String,
    /// Patch edge in pixels.
    #[arg(long, default_value_t = 32)]
    pub(crate) patch: usize,
    /// Peak learning rate of Adam.
    #[arg(long, default_value_t = 2e-3)]
    pub(crate) lr: f64,
    /// Weight of the rendering loss against the parameter loss.
    #[arg(long, default_value_t = 0.3)]
    pub(crate) render_weight: f32,
    /// Replace one training material by a freshly simulated one every N
    /// steps (0: train on the set as it is). The fresh materials live in
    /// OUT.ckpt/fresh/.
    #[arg(long, default_value_t = 0)]
    pub(crate) fresh_every: usize,
    /// Fine-tune: start from this model's weights (a model file, or
    /// `patch` / `pixel` for the shipped ones) with a new optimiser and
    /// schedule, e.g. on real scans with --labels reference.
    #[arg(long)]
    pub(crate) init_model: Option<PathBuf>,
    /// With --fresh-every: the fresh materials are rendered in turn with the
    /// Ward model, GGX and sheen on GGX, every other one with clipping, LED
    /// position error and drift (labelled by the maps they came from).
    #[arg(long, requires = "fresh_every")]
    pub(crate) fresh_truths: bool,
    /// With --fresh-every: the fresh materials' relief is in turn the
    /// family's, ridges with 80 degree flanks and a dome (steep normals).
    #[arg(long, requires = "fresh_every")]
    pub(crate) fresh_geometry: bool,
    /// Replace an earlier output of this program at the output path (never anything else).
    #[arg(long)]
    pub(crate) force: bool,
}

pub(crate) fn run(a: TrainArgs) -> Result<()> {
    let TrainArgs {
        set,
        out,
        variant,
        steps,
        seed,
        resume,
        labels,
        patch,
        lr,
        render_weight,
        fresh_every,
        init_model,
        fresh_truths,
        fresh_geometry,
        force,
    } = a;
    train_command(
        &set,
        &out,
        &variant,
        steps,
        seed,
        resume.as_deref(),
        &labels,
        (patch, lr, render_weight, fresh_every),
        (init_model, fresh_truths, fresh_geometry),
        force,
    )
}

#[allow(clippy::too_many_arguments)]
/// The largest `--patch` (pixels on a side).
const MAX_PATCH: usize = 512;

fn train_command(
    set: &Path,
    out: &Path,
    variant: &str,
    steps: usize,
    seed: u64,
    resume: Option<&Path>,
    labels: &str,
    (patch, learning_rate, render_weight, fresh_every): (usize, f64, f32, usize),
    (init_model, fresh_truths, fresh_geometry): (Option<PathBuf>, bool, bool),
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    use svbrdf_inspector::learned::train::{TrainSettings, load_set, train};
    // A resumed run rewrites the model it is resuming.
    let mut inputs = vec![set.to_path_buf()];
    inputs.extend(init_model.clone());
    let prepared = prepare(
        out,
        OutputKind::Model,
        &OutputOptions {
            force: force || resume.is_some(),
            inputs,
        },
    )?;
    print_notes(&prepared.notes);
    let variant = svbrdf_inspector::learned::Variant::parse(variant)
        .with_context(|| format!("unknown --variant {variant:?}: expected patch or pixel"))?;
    if patch < 8 || steps == 0 {
        bail!("--patch must be at least 8 and --steps at least 1");
    }
    if patch > MAX_PATCH {
        bail!(
            "--patch {patch}: at most {MAX_PATCH} pixels (a patch is a square of the training materials)"
        );
    }
    if !(learning_rate.is_finite() && learning_rate > 0.0 && learning_rate <= 1.0) {
        bail!("--lr {learning_rate}: expected a learning rate in (0, 1]");
    }
    if !(render_weight.is_finite() && (0.0..=1000.0).contains(&render_weight)) {
        bail!("--render-weight {render_weight}: expected a weight in [0, 1000]");
    }
    let settings = TrainSettings {
        variant,
        steps,
        seed,
        patch,
        learning_rate,
        render_weight,
        labels: labels.into(),
        fresh_every,
        init_model,
        fresh_truths,
        fresh_geometry,
        ..TrainSettings::default()
    };
    let t = std::time::Instant::now();
    let data = load_set(set, labels, &mut |d, n| {
        eprint!("\rloading training set: {d}/{n}");
    })?;
    eprintln!(
        "\rloaded {} materials with {labels:?} labels in {:.1} s",
        data.len(),
        t.elapsed().as_secs_f64()
    );
    if let Some(small) = data
        .iter()
        .find(|d| d.material.width < patch || d.material.height < patch)
    {
        bail!(
            "--patch {patch}: {} is only {} x {} px; a patch must fit inside every training material (use --patch {} or less)",
            small.material.files.dir.display(),
            small.material.width,
            small.material.height,
            data.iter()
                .map(|d| d.material.width.min(d.material.height))
                .min()
                .unwrap_or(8)
        );
    }
    let ckpt = PathBuf::from(format!("{}.ckpt", out.display()));
    let t = std::time::Instant::now();
    let state = train(
        set,
        &data,
        &settings,
        out,
        &ckpt,
        resume,
        &mut |step, total, lp, lr, dt| {
            if step % 10 == 0 || step == total {
                let eta = dt * (total - step) as f64;
                eprintln!(
                    "step {step:>6}/{total}  parameter loss {lp:.4}  rendering loss {lr:.4}  {dt:.2} s/step  ETA {eta:.0} s"
                );
            }
            true
        },
    )?;
    println!(
        "trained {} steps in {:.0} s (this run {:.0} s); wrote {} (checkpoints in {})",
        state.step,
        state.seconds,
        t.elapsed().as_secs_f64(),
        out.display(),
        ckpt.display()
    );
    drop(prepared);
    Ok(())
}
