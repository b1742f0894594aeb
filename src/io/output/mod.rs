//! The one owner of outputs (docs/outputs.md). Every command and the window write what
//! they make through here, so that nothing the user gave us is ever lost:
//!
//! - **Rules** ([`check`]): an output path is new, or an output this program wrote
//!   before, recognised by its content (a maps folder's `fit.json` with our format,
//!   our AxF's producer attribute, our report's format field, our marker in a PNG or
//!   EXR, our simulated set's `simulate.json`), never by its name. Anything else is
//!   refused with a message that says what is there. `force` replaces our own
//!   earlier output, never anything else. Nothing is written into a folder that
//!   holds measurement files (except the `fits/` folder docs/formats.md#maps-folder puts there), into
//!   a maps folder, over any input of the same command, or through a symbolic link.
//! - **Locks**: one lock file per output (`.NAME.lock` beside it, `flock`ed, with the
//!   holder's process id), so a second writer gets "output in use by process N"
//!   while the first runs, and a killed writer's lock vanishes with it.
//! - **Atomic replacement** ([`Prepared::replace_dir`], [`Prepared::write_files`]):
//!   the new output is built beside the old (`.NAME.tmp-PID`) and swapped in; on
//!   Linux folders are exchanged by `renameat2(RENAME_EXCHANGE)`, elsewhere the old
//!   one is parked as `.NAME.old-PID` for the instant between two renames. A kill
//!   at any instruction leaves the old or the new output under the name.
//! - **Recovery**: taking the lock first restores a parked old output whose name
//!   is missing and removes temporaries of processes that are gone, and says so
//!   ([`Prepared::notes`]).

use super::error::{FormatError, Result};
use std::fs;
use std::io::{Read, Write};
use std::path::{Component, Path, PathBuf};

mod lock;
mod recovery;
mod replace;
mod rules;

pub use recovery::{recover, recover_fits};
pub use replace::FaultPlan;
pub use rules::{MAX_NAME_BYTES, check, describe, measurement_file_in, ours};
#[allow(clippy::wildcard_imports)]
use {lock::*, recovery::*, replace::*};

/// What kind of output a command writes; decides how an existing one is recognised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputKind {
    /// A maps folder (docs/formats.md#maps-folder).
    MapsFolder,
    /// An AxF file.
    Axf,
    /// An evaluation report (`.json`, with its `.csv` and figure PNGs beside it).
    Report,
    /// A rendered image (`.exr` or `.png`).
    Image,
    /// A learned-fit model file.
    Model,
    /// A simulated test set (a folder of materials).
    SimulatedSet,
    /// A simulated directional-light capture (a folder).
    SimulatedCapture,
    /// An export for renderers (a folder with `export.json`).
    Export,
}

impl OutputKind {
    fn noun(self) -> &'static str {
        match self {
            Self::MapsFolder => "maps folder",
            Self::Axf => "AxF file",
            Self::Report => "report",
            Self::Image => "image",
            Self::Model => "model file",
            Self::SimulatedSet => "simulated set",
            Self::SimulatedCapture => "simulated capture",
            Self::Export => "renderer export",
        }
    }

    fn is_folder(self) -> bool {
        matches!(
            self,
            Self::MapsFolder | Self::SimulatedSet | Self::SimulatedCapture | Self::Export
        )
    }
}

/// How a command may write one output.
#[derive(Clone, Debug, Default)]
pub struct OutputOptions {
    /// Replace an earlier output of this program (never anything else).
    pub force: bool,
    /// The command's inputs: the output may be neither one of them nor a folder
    /// that holds one.
    pub inputs: Vec<PathBuf>,
}

impl OutputOptions {
    /// The window's and the library's default: our own earlier output of the
    /// same kind is replaced (a refit), nothing else.
    #[must_use]
    pub fn replace_own() -> Self {
        Self {
            force: true,
            inputs: Vec::new(),
        }
    }

    /// With these inputs.
    #[must_use]
    pub fn with_inputs<P: AsRef<Path>>(mut self, inputs: &[P]) -> Self {
        self.inputs = inputs.iter().map(|p| p.as_ref().to_path_buf()).collect();
        self
    }
}

pub use super::markers::*;

/// An output that passed the rules and is locked for this process: the place
/// where a command writes what it made. Made by [`prepare`] before the long
/// work, so that a refusal costs nothing and a second writer is refused at once.
#[derive(Debug)]
pub struct Prepared {
    path: PathBuf,
    kind: OutputKind,
    force: bool,
    inputs: Vec<PathBuf>,
    lock: Option<OutputLock>,
    /// What recovery did (restored or removed leftovers of killed runs).
    pub notes: Vec<String>,
    /// What is replaced, if an earlier output of ours is there.
    pub replaces: Option<String>,
}

/// Checks the rules for `path`, locks it and recovers leftovers.
pub fn prepare(path: &Path, kind: OutputKind, opts: &OutputOptions) -> Result<Prepared> {
    crate::io::ui_thread::disk("prepare output", path);
    let (target, _) = check(path, kind, opts)?;
    if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent)
            .map_err(|e| FormatError::io(parent, "cannot create folder", e))?;
    }
    let lock = OutputLock::acquire(&target)?;
    let notes = recover_locked(&target)?;
    // Checked again under the lock: recovery may have restored an output, and
    // another process may have written one since.
    let replaces = match check(path, kind, opts) {
        Ok((_, r)) => r,
        // What recovery did is said even when the output is then refused.
        Err(FormatError::OutputRefused { path, reason }) if !notes.is_empty() => {
            return Err(FormatError::OutputRefused {
                path,
                reason: format!("{}; then: {reason}", notes.join("; ")),
            });
        }
        Err(e) => return Err(e),
    };
    Ok(Prepared {
        path: target,
        kind,
        force: opts.force,
        inputs: opts.inputs.clone(),
        lock: Some(lock),
        notes,
        replaces,
    })
}

impl From<FormatError> for Stop {
    fn from(e: FormatError) -> Self {
        Self::Failed(e)
    }
}

impl Prepared {
    /// The output path.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Builds the output folder: `fill` writes into a fresh temporary folder
    /// beside it, which is then swapped in; an earlier output is removed only
    /// after the new one is in place.
    pub fn replace_dir(self, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
        let mut steps = Steps {
            done: 0,
            plan: None,
        };
        match replace_dir_steps(&self.path, std::process::id(), false, &mut steps, fill) {
            Ok(()) => Ok(()),
            Err(Stop::Failed(e)) => Err(e),
            Err(Stop::Killed) => unreachable!("no fault plan"),
        }
    }

    /// [`Prepared::replace_dir`] stopped after `plan.kill_after` steps as a kill
    /// would stop it (no clean-up, lock file left). True if it was stopped.
    #[doc(hidden)]
    pub fn replace_dir_killed(
        mut self,
        plan: FaultPlan,
        fill: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<bool> {
        let mut steps = Steps {
            done: 0,
            plan: Some(plan),
        };
        match replace_dir_steps(&self.path, plan.pid, plan.fallback, &mut steps, fill) {
            Ok(()) => Ok(false),
            Err(Stop::Failed(e)) => Err(e),
            Err(Stop::Killed) => {
                if let Some(l) = self.lock.take() {
                    l.abandon();
                }
                Ok(true)
            }
        }
    }

    /// Writes this one file: `write` fills a temporary sibling (a path), which is
    /// then renamed over the output.
    pub fn write_file(self, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
        let tmp = sibling(&self.path, "tmp", std::process::id());
        let _ = remove_any(&tmp);
        let result = write(&tmp).and_then(|()| {
            fs::rename(&tmp, &self.path)
                .map_err(|e| FormatError::io(&self.path, "cannot move into place", e))
        });
        if result.is_err() {
            let _ = remove_any(&tmp);
        }
        if let Some(parent) = self.path.parent() {
            sync_dir(parent);
        }
        result
    }

    /// Writes a group of files (the first is this output; the others go beside
    /// it, e.g. a report's CSV and figures, and are checked by the same rules):
    /// every file is written to a temporary sibling first, and only when all are
    /// complete are they renamed into place, so a failure leaves no partial group.
    pub fn write_files(self, files: &[(PathBuf, Vec<u8>)]) -> Result<()> {
        let opts = OutputOptions {
            force: self.force,
            inputs: self.inputs.clone(),
        };
        for (p, _) in files.iter().skip(1) {
            let (_, _) = check(p, self.kind, &opts)?;
            // The primary's lock covers its group: a killed run's temporaries
            // of the other files go too.
            let _ = recover_locked(p)?;
        }
        let mut temps: Vec<PathBuf> = Vec::with_capacity(files.len());
        let result = (|| -> Result<()> {
            for (p, bytes) in files {
                let tmp = sibling(p, "tmp", std::process::id());
                temps.push(tmp.clone());
                let mut f = fs::File::create(&tmp)
                    .map_err(|e| FormatError::io(&tmp, "cannot create", e))?;
                f.write_all(bytes)
                    .and_then(|()| f.flush())
                    .map_err(|e| FormatError::io(p, "cannot write", e))?;
                f.sync_all()
                    .map_err(|e| FormatError::io(p, "cannot write", e))?;
            }
            // The first file (the output that names the group) goes in last.
            for (i, (p, _)) in files
                .iter()
                .enumerate()
                .skip(1)
                .chain(files.iter().enumerate().take(1))
            {
                fs::rename(&temps[i], p)
                    .map_err(|e| FormatError::io(p, "cannot move into place", e))?;
            }
            Ok(())
        })();
        if result.is_err() {
            for t in &temps {
                let _ = fs::remove_file(t);
            }
        }
        if let Some(parent) = self.path.parent() {
            sync_dir(parent);
        }
        result
    }
}

/// Encodes 8-bit RGB as a PNG that carries our marker (so that it can be
/// recognised, and replaced with `--force`, later).
#[must_use]
pub fn png_bytes(width: usize, height: usize, rgb: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let _ = enc.add_text_chunk("Software".into(), MARKER.into());
        if let Ok(mut wr) = enc.write_header() {
            let _ = wr.write_image_data(rgb);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_and_group_temporaries_of_dead_runs_are_removed() {
        let dir = std::env::temp_dir().join(format!("svbrdf-output-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        // A pid no process has: a child that ran and was reaped.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        child.wait().unwrap();
        let out = dir.join("fit.axf");
        fs::write(dir.join(format!("..fit.axf.tmp-{pid}.tmp-{pid}")), b"half").unwrap();
        fs::write(dir.join(format!(".fit.axf.tmp-{pid}")), b"half").unwrap();
        fs::write(dir.join("unrelated.txt"), b"mine").unwrap();
        let notes = recover(&out).unwrap();
        assert_eq!(notes.len(), 2, "{notes:?}");
        let left: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(left, ["unrelated.txt"]);
        // A report's group: the CSV's temporary goes when the report is written.
        let report = dir.join("r.json");
        fs::write(dir.join(format!(".r.csv.tmp-{pid}")), b"half").unwrap();
        prepare(&report, OutputKind::Report, &OutputOptions::default())
            .unwrap()
            .write_files(&[
                (report.clone(), b"{}".to_vec()),
                (dir.join("r.csv"), b"material,observations,mad_x\n".to_vec()),
            ])
            .unwrap();
        assert!(!dir.join(format!(".r.csv.tmp-{pid}")).exists());
        fs::remove_dir_all(&dir).unwrap();
    }
}
