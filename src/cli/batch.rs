//! `batch fit` (a set's fits, in shards, resumable) and `batch slurm` (the
//! Slurm job array that runs them and merges their evaluation).

#[allow(clippy::wildcard_imports)]
use super::*;
use svbrdf_inspector::batch::{BatchMethod, Outcome, SlurmJob, fit_shard, slurm_script};
use svbrdf_inspector::io::shard::Shard;
use svbrdf_inspector::model::FitRole;

#[derive(clap::Args)]
pub(crate) struct BatchArgs {
    #[command(subcommand)]
    command: BatchCommand,
}

#[derive(clap::Subcommand)]
enum BatchCommand {
    /// Fit the materials of a set (or of one shard of it) into
    /// matXXXX/fits/METHOD; a fit whose inputs are unchanged since it was
    /// written is skipped, so a rerun does only what is missing. Exits 2 if
    /// any material failed (the others go on).
    Fit(FitArgs),
    /// Print a bash script that submits the batch to Slurm: a job array of
    /// `batch fit --shard` and `eval --shard` tasks, then a job (afterok) that
    /// merges the evaluation into one report.
    Slurm(SlurmArgs),
}

/// The fit a batch makes.
#[derive(clap::Args)]
struct WhichFit {
    /// Which fit.
    #[arg(long, value_enum, default_value_t = super::fit::Method::Reference)]
    method: super::fit::Method,
    /// With --method learned: a model file (default: the shipped patch model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Hold these images out of every fit (as `fit --hold-out`): every:N,
    /// leds:1,9,17, camera:cv04, rotation:090 or random:FRACTION:SEED. A fit
    /// made with another rule is redone.
    #[arg(long)]
    hold_out: Option<svbrdf_inspector::fit::holdout::HoldOutRule>,
}

impl WhichFit {
    fn check(&self) -> Result<()> {
        if self.model.is_some() && self.method != super::fit::Method::Learned {
            bail!("--model applies to --method learned only");
        }
        Ok(())
    }
}

#[derive(clap::Args)]
struct FitArgs {
    /// The test-set folder (a folder of material folders).
    #[arg(long)]
    set: PathBuf,
    #[command(flatten)]
    fit: WhichFit,
    /// Only shard K of N: every N-th material by name, from the K-th.
    #[arg(long, default_value = "1/1")]
    shard: Shard,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(clap::Args)]
struct SlurmArgs {
    /// The test-set folder, as every node sees it.
    #[arg(long)]
    set: PathBuf,
    #[command(flatten)]
    fit: WhichFit,
    /// Array tasks.
    #[arg(long)]
    shards: usize,
    /// Time limit per task (HH:MM:SS).
    #[arg(long, default_value = "04:00:00")]
    time: String,
    /// CPUs per task.
    #[arg(long, default_value_t = 8)]
    cpus: usize,
    /// Memory per task in GiB.
    #[arg(long, default_value_t = 16)]
    mem: usize,
    /// The merged report (default SET/REPORT.json; parts and logs go to
    /// REPORT.parts/ beside it).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn method_name(m: super::fit::Method) -> &'static str {
    match m {
        super::fit::Method::Reference => FitRole::Reference.name(),
        super::fit::Method::Learned => FitRole::Learned.name(),
    }
}

pub(crate) fn run(a: BatchArgs) -> Result<()> {
    match a.command {
        BatchCommand::Fit(a) => fit(&a),
        BatchCommand::Slurm(a) => slurm(&a),
    }
}

fn fit(a: &FitArgs) -> Result<()> {
    use svbrdf_inspector::learned::{LearnedModel, Variant};
    let method = match a.fit.method {
        super::fit::Method::Reference => {
            BatchMethod::Reference(svbrdf_inspector::fit::reference::ReferenceSettings::default())
        }
        super::fit::Method::Learned => BatchMethod::Learned(Box::new(match &a.fit.model {
            None => LearnedModel::shipped(Variant::Patch)?,
            Some(p) => LearnedModel::load(p)?,
        })),
    };
    a.fit.check()?;
    let pool = worker_pool(a.threads, "batch")?;
    let t = std::time::Instant::now();
    let bar = Progress::new(format!("shard {} {} fits", a.shard, method.name()));
    let summary = pool.install(|| {
        fit_shard(
            &a.set,
            &method,
            a.fit.hold_out.as_ref(),
            a.shard,
            &|k, n, f| {
                bar.update(
                    ((k as f32 + f) * 100.0 / n.max(1) as f32) as i32,
                    &format!(" (material {} of {n})", k + 1),
                );
            },
            &mut |k, n, dir, outcome| {
                let name = dir.file_name().map_or_else(
                    || dir.display().to_string(),
                    |n| n.to_string_lossy().into_owned(),
                );
                bar.line(&match outcome {
                    Outcome::Skipped => format!("[{}/{n}] {name}: current, skipped", k + 1),
                    Outcome::Fitted { reason, seconds } => {
                        format!(
                            "[{}/{n}] {name}: fitted in {seconds:.1} s ({reason})",
                            k + 1
                        )
                    }
                    Outcome::Failed(e) => format!("[{}/{n}] {name}: FAILED: {e}", k + 1),
                });
            },
        )
    })?;
    print_notes(&summary.notes);
    let (fitted, skipped, failed) = summary.counts();
    println!(
        "shard {}: {fitted} fitted, {skipped} current (skipped), {failed} failed in {:.1} s",
        a.shard,
        t.elapsed().as_secs_f64()
    );
    if failed > 0 {
        for (dir, o) in &summary.materials {
            if let Outcome::Failed(e) = o {
                eprintln!("error: {}: {e}", dir.display());
            }
        }
        std::process::exit(2);
    }
    Ok(())
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("{}: cannot make absolute", p.display()))
}

fn slurm(a: &SlurmArgs) -> Result<()> {
    if a.shards == 0 {
        bail!("--shards 0: expected at least one");
    }
    a.fit.check()?;
    let set = absolute(&a.set)?;
    if !set.is_dir() {
        bail!("{}: not a folder", set.display());
    }
    let report = absolute(&a.out.clone().unwrap_or_else(|| set.join("REPORT.json")))?;
    let job = SlurmJob {
        program: std::env::current_exe().context("the program's own path")?,
        set,
        method: method_name(a.fit.method).into(),
        model: a.fit.model.as_deref().map(absolute).transpose()?,
        hold_out: a.fit.hold_out.as_ref().map(ToString::to_string),
        shards: a.shards,
        time: a.time.clone(),
        cpus: a.cpus.max(1),
        mem_gib: a.mem.max(1),
        report,
    };
    print!("{}", slurm_script(&job));
    Ok(())
}
