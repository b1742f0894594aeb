//! Batch work over a test set, split into shards for a cluster (Slurm job
//! arrays): shard K of N holds every N-th material by name, starting with the
//! K-th. `batch fit` fits the materials of a shard, skipping those whose fit is
//! current (same method, same inputs: `producer.settings.inputs` of its
//! `fit.json`), so a rerun after a crash or a preempted job does only what is
//! missing; [`slurm_script`] writes the job array that runs the shards and
//! merges their evaluations.

use crate::fit::holdout::{HeldOut, HoldOutRule};
use crate::fit::observations::ScannerSource;
use crate::fit::reference::ReferenceSettings;
use crate::io::error::Result;
use crate::io::maps_folder::read_fit_json;
use crate::io::output::{OutputKind, OutputOptions, prepare, recover_fits};
pub use crate::io::shard::{Shard, shard_materials};
use crate::io::stamp::{FileStamp, material_inputs};
use crate::io::ubofab::{LoadOptions, Material};
use crate::learned::LearnedModel;
use crate::model::FitRole;
use std::path::{Path, PathBuf};

/// Which fit a batch makes.
pub enum BatchMethod {
    /// The reference fit with these settings.
    Reference(ReferenceSettings),
    /// The learned fit with this model.
    Learned(Box<LearnedModel>),
}

impl BatchMethod {
    /// The fit's name under `fits/` and its `producer.method`.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Reference(_) => FitRole::Reference.name(),
            Self::Learned(_) => FitRole::Learned.name(),
        }
    }

    /// What the fit of `material` is made from.
    pub fn inputs(&self, material: &Path) -> Result<Vec<FileStamp>> {
        match self {
            Self::Reference(_) => material_inputs(material),
            Self::Learned(m) => crate::learned::run::learned_inputs(material, m),
        }
    }
}

/// Why a material's fit is redone, or `None` where it is current: written by
/// this method from exactly these inputs.
#[must_use]
pub fn stale_because(fit_dir: &Path, method: &str, inputs: &[FileStamp]) -> Option<String> {
    let json = match read_fit_json(fit_dir) {
        Ok(j) => j,
        Err(_) if !fit_dir.exists() => return Some("no fit yet".into()),
        Err(e) => return Some(format!("the fit there cannot be read ({e})")),
    };
    if json.producer.method != method {
        return Some(format!("the fit there is a {} fit", json.producer.method));
    }
    match json.producer.inputs() {
        None => Some("the fit there does not record its inputs".into()),
        Some(recorded) if recorded != inputs => {
            let changed: Vec<&str> = inputs
                .iter()
                .filter(|i| !recorded.contains(i))
                .map(|i| i.file.as_str())
                .chain(
                    recorded
                        .iter()
                        .filter(|r| !inputs.iter().any(|i| i.file == r.file))
                        .map(|r| r.file.as_str()),
                )
                .collect();
            Some(format!("inputs changed since: {}", changed.join(", ")))
        }
        Some(_) => None,
    }
}

/// What happened to one material.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Its fit was current.
    Skipped,
    /// Fitted (why, and the seconds the fit took).
    Fitted {
        /// Why it was (re)fitted.
        reason: String,
        /// Seconds of load, fit and write.
        seconds: f64,
    },
    /// The fit failed; the other materials went on.
    Failed(String),
}

/// What a shard did, per material folder.
#[derive(Clone, Debug, Default)]
pub struct BatchSummary {
    /// Each material of the shard with its outcome, in order.
    pub materials: Vec<(PathBuf, Outcome)>,
    /// What recovery of killed runs restored or removed.
    pub notes: Vec<String>,
}

impl BatchSummary {
    /// The materials that failed.
    #[must_use]
    pub fn failed(&self) -> usize {
        self.materials
            .iter()
            .filter(|(_, o)| matches!(o, Outcome::Failed(_)))
            .count()
    }

    /// How many were of each outcome: (fitted, skipped, failed).
    #[must_use]
    pub fn counts(&self) -> (usize, usize, usize) {
        let skipped = self
            .materials
            .iter()
            .filter(|(_, o)| *o == Outcome::Skipped)
            .count();
        let failed = self.failed();
        (self.materials.len() - skipped - failed, skipped, failed)
    }
}

/// Fits one material into `fits/<method>` unless its fit is current (same
/// method, same inputs, same hold-out rule), holding out what `hold_out`
/// chooses.
pub fn fit_material(
    dir: &Path,
    method: &BatchMethod,
    hold_out: Option<&HoldOutRule>,
    progress: &(dyn Fn(f32) + Sync),
) -> Result<Outcome> {
    let out = dir.join("fits").join(method.name());
    let inputs = method.inputs(dir)?;
    let recorded_rule = crate::fit::holdout::recorded(&out).map(|h| h.rule);
    let wanted_rule = hold_out.map(ToString::to_string);
    let reason = match stale_because(&out, method.name(), &inputs) {
        Some(r) => r,
        None if recorded_rule != wanted_rule => format!(
            "the fit there holds out {}, this batch {}",
            recorded_rule.as_deref().unwrap_or("nothing"),
            wanted_rule.as_deref().unwrap_or("nothing")
        ),
        None => return Ok(Outcome::Skipped),
    };
    let t = std::time::Instant::now();
    // A batch replaces its own fits (never anything else, docs/outputs.md).
    let prepared = prepare(
        &out,
        OutputKind::MapsFolder,
        &OutputOptions {
            force: true,
            inputs: vec![dir.to_path_buf()],
        },
    )?;
    match method {
        BatchMethod::Reference(settings) => {
            let mut material = Material::load(dir, LoadOptions::default(), &mut |_| true)?;
            let held = hold_out
                .map(|rule| HeldOut::apply_to_material(&mut material, rule))
                .transpose()?;
            let source = ScannerSource::new(&material);
            crate::fit::run::fit_and_write(
                dir,
                &source,
                None,
                settings,
                held.as_ref(),
                prepared,
                &|p| {
                    progress(p.done as f32 / p.total.max(1) as f32);
                    true
                },
                &|_| {},
            )?;
        }
        BatchMethod::Learned(model) => {
            crate::learned::run::fit_and_write(dir, model, hold_out, prepared, &mut |d, n| {
                progress(d as f32 / n.max(1) as f32);
                true
            })?;
        }
    }
    Ok(Outcome::Fitted {
        reason,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// Fits the materials of `shard` of `set` one after another (each with all
/// the pool's threads); one material's failure is recorded and the rest go
/// on. `report(k, total, dir, outcome)` is called after each material,
/// `progress(k, total, fraction)` during.
pub fn fit_shard(
    set: &Path,
    method: &BatchMethod,
    hold_out: Option<&HoldOutRule>,
    shard: Shard,
    progress: &(dyn Fn(usize, usize, f32) + Sync),
    report: &mut dyn FnMut(usize, usize, &Path, &Outcome),
) -> Result<BatchSummary> {
    let dirs = shard_materials(set, shard)?;
    let mut summary = BatchSummary::default();
    for (k, dir) in dirs.iter().enumerate() {
        summary.notes.extend(recover_fits(dir));
        // A failure, even a panic in a fit, is this material's: reported, and
        // the batch goes on.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            fit_material(dir, method, hold_out, &|f| progress(k, dirs.len(), f))
        }))
        .unwrap_or_else(|payload| {
            let msg = payload
                .downcast_ref::<&str>()
                .map(ToString::to_string)
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            Err(crate::io::error::FormatError::invalid(
                dir,
                format!("the fit failed unexpectedly (a bug; please report it): {msg}"),
            ))
        })
        .unwrap_or_else(|e| Outcome::Failed(e.to_string()));
        report(k, dirs.len(), dir, &outcome);
        summary.materials.push((dir.clone(), outcome));
    }
    Ok(summary)
}

/// What a Slurm job array needs to know.
#[derive(Clone, Debug)]
pub struct SlurmJob {
    /// The program to run on the nodes (an absolute path).
    pub program: PathBuf,
    /// The set (an absolute path, seen the same from every node).
    pub set: PathBuf,
    /// `reference` or `learned`.
    pub method: String,
    /// `--model` of a learned fit, if not the shipped one.
    pub model: Option<PathBuf>,
    /// `--hold-out` of every fit, if any (a rule's canonical form).
    pub hold_out: Option<String>,
    /// Array tasks.
    pub shards: usize,
    /// Time limit per task, `HH:MM:SS`.
    pub time: String,
    /// CPUs per task.
    pub cpus: usize,
    /// Memory per task, GiB.
    pub mem_gib: usize,
    /// The merged report (its parts and the logs go to `<stem>.parts/`).
    pub report: PathBuf,
}

/// Quotes `s` for a POSIX shell.
fn sh(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-:=+,@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The folder of a report's shard parts and job logs.
#[must_use]
pub fn parts_dir(report: &Path) -> PathBuf {
    let stem = report
        .file_stem()
        .map_or_else(|| "report".into(), |s| s.to_string_lossy().into_owned());
    report.with_file_name(format!("{stem}.parts"))
}

/// A path for a comment line of the script: Rust's escaped form, so a newline
/// or a control character in it can never end the comment and start a command.
fn comment(x: &Path) -> String {
    format!("{:?}", x.display().to_string())
}

/// A bash script that submits the batch to Slurm: a job array of `shards`
/// tasks, each running `batch fit --shard $SLURM_ARRAY_TASK_ID/N` and then
/// `eval --shard` of the same shard into `<report>.parts/`, and a job that
/// depends on the whole array (`afterok`) and merges the parts into the
/// report. Run it with `bash`; it prints both job ids.
///
/// No path is ever parsed as shell code: each is single-quoted once, in an
/// assignment of the submitting script; the two job scripts are written from
/// quoted heredocs (nothing in them is expanded when they are written) and
/// receive the paths as positional arguments of `sbatch SCRIPT ARGS...`, which
/// Slurm passes to the job as they are. Whatever a folder's name holds (`$()`,
/// backticks, quotes, spaces, newlines), it is only ever a word.
#[must_use]
pub fn slurm_script(job: &SlurmJob) -> String {
    let n = job.shards;
    let parts = parts_dir(&job.report);
    let p = |x: &Path| sh(&x.display().to_string());
    let (model_arg, model_opt) = match &job.model {
        Some(m) => (format!(" {}", p(m)), r#" --model "$4""#),
        None => (String::new(), ""),
    };
    format!(
        r#"#!/usr/bin/env bash
# Written by `svbrdf-inspector batch slurm` {version}: {method_q} fits of
# {set}
# in {n} shards as a Slurm job array, then their evaluation merged into
# {report}.
# Submit with: bash THIS_FILE
set -euo pipefail
prog={prog}
set_dir={set_q}
parts={parts_q}
report={report_q}
mkdir -p -- "$parts"
# The job scripts, written verbatim (quoted heredocs: nothing expands here);
# the paths reach them as arguments, never as script text.
cat > "$parts/fit-job.sh" <<'JOB'
#!/usr/bin/env bash
# Arguments: PROGRAM SET PARTS [MODEL]
set -eu
"$1" batch fit --set "$2" --method {method_q}{model_opt}{hold_opt} --threads {cpus} --shard "$SLURM_ARRAY_TASK_ID/{n}"
"$1" eval --set "$2" --shard "$SLURM_ARRAY_TASK_ID/{n}" --force --out "$3/part-$SLURM_ARRAY_TASK_ID.json"
JOB
cat > "$parts/merge-job.sh" <<'JOB'
#!/usr/bin/env bash
# Arguments: PROGRAM PARTS REPORT
set -eu
"$1" eval --merge "$2"/part-*.json --force --out "$3"
JOB
array=$(sbatch --parsable --job-name=svbrdf-fit --array=1-{n}     --time={time} --cpus-per-task={cpus} --mem={mem}G     --output="$parts/fit-%A_%a.log"     "$parts/fit-job.sh" "$prog" "$set_dir" "$parts"{model_arg})
array=${{array%%;*}}
merge=$(sbatch --parsable --job-name=svbrdf-merge --dependency=afterok:"$array"     --time={time} --cpus-per-task=1 --mem={mem}G --output="$parts/merge-%j.log"     "$parts/merge-job.sh" "$prog" "$parts" "$report")
merge=${{merge%%;*}}
echo "submitted: fits $array (array 1-{n}), merge $merge (after $array)"
echo "logs in $parts; watch with: squeue -j $array,$merge"
"#,
        version = env!("CARGO_PKG_VERSION"),
        method_q = sh(&job.method),
        hold_opt = job
            .hold_out
            .as_ref()
            .map_or_else(String::new, |r| format!(" --hold-out {}", sh(r))),
        set = comment(&job.set),
        report = comment(&job.report),
        prog = p(&job.program),
        set_q = p(&job.set),
        parts_q = p(&parts),
        report_q = p(&job.report),
        time = sh(&job.time),
        cpus = job.cpus,
        mem = job.mem_gib,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_script_runs_an_array_then_a_dependent_merge() {
        let s = slurm_script(&SlurmJob {
            program: "/opt/svbrdf inspector/bin".into(),
            set: "/data/set".into(),
            method: FitRole::Reference.name().into(),
            model: None,
            hold_out: Some("every:8".into()),
            shards: 4,
            time: "01:00:00".into(),
            cpus: 8,
            mem_gib: 16,
            report: "/data/REPORT.json".into(),
        });
        assert!(s.contains("--array=1-4"), "{s}");
        assert!(s.contains(r#"--shard "$SLURM_ARRAY_TASK_ID/4""#), "{s}");
        assert!(s.contains(r#"--dependency=afterok:"$array""#), "{s}");
        assert!(s.contains("prog='/opt/svbrdf inspector/bin'"), "{s}");
        assert!(s.contains("parts=/data/REPORT.parts"), "{s}");
        assert!(s.contains("report=/data/REPORT.json"), "{s}");
        assert!(
            s.contains("--method reference --hold-out every:8 --threads 8"),
            "{s}"
        );
        assert!(s.contains(r#"eval --merge "$2"/part-*.json --force --out "$3""#));
    }
}
