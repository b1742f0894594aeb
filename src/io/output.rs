//! The one owner of outputs (SPEC 10). Every command and the window write what
//! they make through here, so that nothing the user gave us is ever lost:
//!
//! - **Rules** ([`check`]): an output path is new, or an output this program wrote
//!   before, recognised by its content (a maps folder's `fit.json` with our format,
//!   our AxF's producer attribute, our report's format field, our marker in a PNG or
//!   EXR, our simulated set's `simulate.json`), never by its name. Anything else is
//!   refused with a message that says what is there. `force` replaces our own
//!   earlier output, never anything else. Nothing is written into a folder that
//!   holds measurement files (except the `fits/` folder SPEC 4.2 puts there), into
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

/// What kind of output a command writes; decides how an existing one is recognised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputKind {
    /// A maps folder (SPEC 4.2).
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
        }
    }

    fn is_folder(self) -> bool {
        matches!(
            self,
            Self::MapsFolder | Self::SimulatedSet | Self::SimulatedCapture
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

fn refused(path: &Path, reason: impl Into<String>) -> FormatError {
    FormatError::OutputRefused {
        path: path.into(),
        reason: reason.into(),
    }
}

/// Files that make a folder a measurement folder (SPEC 2): the scanner layout's
/// files, a directional-light capture's lists, the vendor's AxF beside them.
#[must_use]
pub fn measurement_file_in(dir: &Path) -> Option<String> {
    if let Some(found) = super::ubofab::find_measurement_file(dir) {
        return Some(found);
    }
    let entries = fs::read_dir(dir).ok()?;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if matches!(
            name.as_str(),
            "filenames.txt" | "light_directions.txt" | "light_intensities.txt"
        ) || name.ends_with("_svfresnel.axf")
        {
            return Some(name);
        }
    }
    None
}

/// The output path made absolute with its existing folders resolved (`..` and
/// links in the folders the user named are theirs to use), the last component
/// kept as it is so a link there is seen, not followed.
fn resolve(path: &Path) -> Result<PathBuf> {
    let Some(name) = path.file_name() else {
        return Err(refused(
            path,
            "names no file or folder (it ends in `..` or is a root); name the output itself",
        ));
    };
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    // The longest existing ancestor is canonicalised; what follows must be plain
    // names (a `..` below a folder that does not exist yet would leave it).
    let mut existing = parent.to_path_buf();
    let mut rest: Vec<std::ffi::OsString> = Vec::new();
    while !existing.exists() {
        match existing.components().next_back() {
            Some(Component::Normal(n)) => {
                rest.push(n.to_owned());
                existing.pop();
                if existing.as_os_str().is_empty() {
                    existing = PathBuf::from(".");
                }
            }
            _ => {
                return Err(refused(
                    path,
                    "leaves a folder that does not exist through `..`",
                ));
            }
        }
    }
    let mut out = fs::canonicalize(&existing)
        .map_err(|e| FormatError::io(&existing, "cannot resolve the output's folder", e))?;
    for r in rest.iter().rev() {
        out.push(r);
    }
    out.push(name);
    Ok(out)
}

fn canonical_input(p: &Path) -> Option<PathBuf> {
    fs::canonicalize(p).ok()
}

/// Reads at most `limit` bytes of the start of a file.
fn head(path: &Path, limit: u64) -> Vec<u8> {
    let mut buf = Vec::new();
    if let Ok(f) = fs::File::open(path) {
        let _ = f.take(limit).read_to_end(&mut buf);
    }
    buf
}

/// What an existing maps folder is, if it is ours.
fn our_maps_folder(dir: &Path) -> Option<String> {
    let fit = dir.join("fit.json");
    if fs::symlink_metadata(&fit).ok()?.file_type().is_symlink() {
        return None;
    }
    let text = String::from_utf8(head(&fit, 1 << 20)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    if v.get("format")?.as_str()? != FIT_FORMAT {
        return None;
    }
    let method = v
        .pointer("/producer/method")
        .and_then(|m| m.as_str())
        .unwrap_or("?");
    let size = |k: &str| v.get(k).and_then(serde_json::Value::as_u64).unwrap_or(0);
    Some(format!(
        "a maps folder written by this program ({method} fit, {} x {} px)",
        size("width"),
        size("height")
    ))
}

fn our_report(path: &Path) -> Option<String> {
    let text = String::from_utf8(head(path, 64 << 20)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let format = v.get("format")?.as_str()?;
    if format == NORMALS_FORMAT {
        return Some("a normal-error report written by this program".into());
    }
    (format == REPORT_FORMAT).then(|| {
        format!(
            "a report written by this program ({} materials)",
            v.get("materials")
                .and_then(serde_json::Value::as_array)
                .map_or(0, Vec::len)
        )
    })
}

fn our_png(path: &Path) -> bool {
    // Our encoder writes the tEXt chunk right after IHDR.
    let bytes = head(path, 4096);
    bytes.starts_with(b"\x89PNG\r\n\x1a\n")
        && bytes
            .windows(MARKER.len() + 9)
            .any(|w| w.starts_with(b"Software\0") && &w[9..] == MARKER.as_bytes())
}

fn our_exr(path: &Path) -> bool {
    super::exr_io::read_info(path)
        .ok()
        .and_then(|i| i.parts.into_iter().next())
        .is_some_and(|p| p.marker.as_deref() == Some(MARKER))
}

fn our_csv(path: &Path) -> bool {
    let bytes = head(path, 4096);
    bytes.starts_with(REPORT_CSV_START.as_bytes())
        || bytes.starts_with(TRIAGE_CSV_HEADER.as_bytes())
}

fn our_model(path: &Path) -> bool {
    head(path, 64).starts_with(MODEL_MAGIC)
}

fn our_axf(path: &Path) -> Option<String> {
    super::axf::producer(path)
        .filter(|p| p.starts_with(MARKER))
        .map(|p| format!("an AxF file written by this program ({p})"))
}

fn marker_format(dir: &Path) -> Option<String> {
    let text = fs::read_to_string(dir.join(SET_MARKER)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(v.get("format")?.as_str()?.to_string())
}

fn our_set(dir: &Path) -> Option<String> {
    (marker_format(dir)? == "svbrdf-inspector-simulated-set")
        .then(|| "a simulated set written by this program".to_string())
}

fn our_capture(dir: &Path) -> Option<String> {
    (marker_format(dir)? == CAPTURE_FORMAT)
        .then(|| "a directional capture simulated by this program".to_string())
}

/// If `path` holds an output of this program of `kind`, says what it is.
#[must_use]
pub fn ours(path: &Path, kind: OutputKind) -> Option<String> {
    let meta = fs::symlink_metadata(path).ok()?;
    if meta.file_type().is_symlink() {
        return None;
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match kind {
        OutputKind::MapsFolder if meta.is_dir() => our_maps_folder(path),
        OutputKind::SimulatedSet if meta.is_dir() => our_set(path),
        OutputKind::SimulatedCapture if meta.is_dir() => our_capture(path),
        OutputKind::Axf if meta.is_file() => our_axf(path),
        OutputKind::Report if meta.is_file() => match ext.as_deref() {
            Some("json") => our_report(path),
            Some("csv") => our_csv(path).then(|| "a report table written by this program".into()),
            Some("png") => our_png(path).then(|| "a figure written by this program".into()),
            _ => None,
        },
        OutputKind::Image if meta.is_file() => match ext.as_deref() {
            Some("png") => our_png(path).then(|| "an image written by this program".into()),
            Some("exr") => our_exr(path).then(|| "an image written by this program".into()),
            _ => None,
        },
        OutputKind::Model if meta.is_file() => {
            our_model(path).then(|| "a model file written by this program".into())
        }
        _ => None,
    }
}

/// Says in words what is at `path` (for refusals).
#[must_use]
pub fn describe(path: &Path) -> String {
    let Ok(meta) = fs::symlink_metadata(path) else {
        return "nothing".into();
    };
    if meta.file_type().is_symlink() {
        let to = fs::read_link(path).map_or_else(|_| "?".into(), |t| t.display().to_string());
        return format!("a symbolic link (to {to})");
    }
    if meta.is_file() {
        if let Some(parent) = path.parent()
            && let Some(d) = our_maps_folder(parent)
        {
            return format!("a file of {} ({d})", parent.display());
        }
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if super::ubofab::MEASUREMENT_SUFFIXES
            .iter()
            .any(|s| name.ends_with(s))
        {
            return format!("a measurement file ({} bytes)", meta.len());
        }
        for kind in [
            OutputKind::Axf,
            OutputKind::Report,
            OutputKind::Image,
            OutputKind::Model,
        ] {
            if let Some(d) = ours(path, kind) {
                return d;
            }
        }
        return format!("a file of {} bytes not written by this program", meta.len());
    }
    if !meta.is_dir() {
        return "something that is neither a file nor a folder".into();
    }
    if let Some(d) = our_capture(path) {
        return d;
    }
    if let Some(found) = measurement_file_in(path) {
        return format!("a material folder with measurement files ({found})");
    }
    if let Some(d) = our_maps_folder(path) {
        return d;
    }
    let mut materials = 0;
    let mut fits = 0;
    let mut entries = 0;
    for e in fs::read_dir(path).into_iter().flatten().flatten() {
        entries += 1;
        let p = e.path();
        if p.is_dir() && measurement_file_in(&p).is_some() {
            materials += 1;
        }
        if p.is_dir() && p.join("fit.json").is_file() || super::markers::is_axf(&p) {
            fits += 1;
        }
    }
    let simulated = if our_set(path).is_some() {
        "simulated "
    } else {
        ""
    };
    if materials > 0 {
        format!("a {simulated}test set with {materials} material folders")
    } else if !simulated.is_empty() {
        "an empty simulated test set".into()
    } else if fits > 0 {
        format!("a folder of fits ({fits})")
    } else if entries == 0 {
        "an empty folder".into()
    } else {
        format!("a folder with {entries} entries that is not an output of this program")
    }
}

fn is_empty_dir(path: &Path) -> bool {
    fs::read_dir(path).is_ok_and(|mut d| d.next().is_none())
}

/// Checks the rules for writing `kind` at `path`. Returns the resolved path and,
/// when an earlier output of ours is there (and `force` allows replacing it),
/// what it is.
pub fn check(
    path: &Path,
    kind: OutputKind,
    opts: &OutputOptions,
) -> Result<(PathBuf, Option<String>)> {
    let target = resolve(path)?;
    // Inputs: never the output, never inside it.
    for input in &opts.inputs {
        let Some(inp) = canonical_input(input) else {
            continue;
        };
        if inp == target {
            return Err(refused(
                path,
                format!(
                    "it is an input of this command ({}: {}); outputs never overwrite inputs",
                    input.display(),
                    describe(&target)
                ),
            ));
        }
        if inp.starts_with(&target) {
            return Err(refused(
                path,
                format!(
                    "it holds an input of this command ({}; it is {}); outputs never overwrite inputs",
                    input.display(),
                    describe(&target)
                ),
            ));
        }
    }
    let replaces = match fs::symlink_metadata(&target) {
        Err(_) => None,
        Ok(meta) if meta.file_type().is_symlink() => {
            return Err(refused(
                path,
                format!("it is {}; outputs never follow links", describe(&target)),
            ));
        }
        Ok(meta) if kind.is_folder() && meta.is_dir() && is_empty_dir(&target) => None,
        Ok(_) => match ours(&target, kind) {
            Some(what) if opts.force || kind == OutputKind::SimulatedSet => Some(what),
            Some(what) => {
                return Err(refused(
                    path,
                    format!("it holds {what}; pass --force to replace it"),
                ));
            }
            None => {
                return Err(refused(
                    path,
                    format!(
                        "it holds {}, not a {} of this program; choose a new name",
                        describe(&target),
                        kind.noun()
                    ),
                ));
            }
        },
    };
    // The folder it goes into: the nearest existing ancestor, and the first
    // folder we would create in it.
    let parent = target.parent().unwrap_or(Path::new("/"));
    let mut existing = parent.to_path_buf();
    let mut first_new: Option<PathBuf> = None;
    while !existing.exists() {
        first_new = Some(existing.clone());
        if !existing.pop() {
            break;
        }
    }
    if let Some(found) = measurement_file_in(&existing) {
        // SPEC 4.2 puts fits in the material's own `fits/` folder.
        let into_fits = first_new
            .as_ref()
            .and_then(|f| f.file_name())
            .is_some_and(|n| n == "fits")
            && matches!(kind, OutputKind::MapsFolder | OutputKind::Axf);
        if !into_fits {
            return Err(refused(
                path,
                format!(
                    "{} holds measurement files ({found}); nothing is ever written into a folder of measurements",
                    existing.display()
                ),
            ));
        }
    }
    if our_maps_folder(&existing).is_some() {
        return Err(refused(
            path,
            format!(
                "{} is a maps folder; outputs go beside it, not into it",
                existing.display()
            ),
        ));
    }
    Ok((target, replaces))
}

fn name_of(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// `.NAME.TAG-PID` beside `path`.
fn sibling(path: &Path, tag: &str, pid: u32) -> PathBuf {
    path.with_file_name(format!(".{}.{tag}-{pid}", name_of(path)))
}

fn lock_path(path: &Path) -> PathBuf {
    path.with_file_name(format!(".{}.lock", name_of(path)))
}

/// True while process `pid` exists (on Linux by `/proc`; elsewhere every
/// other process is assumed alive, so nothing of a running writer is touched).
fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        // We hold the output's lock: nothing of ours is in flight for it.
        return false;
    }
    if cfg!(target_os = "linux") {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        true
    }
}

/// The lock of one output: held while the value lives (and released by the
/// kernel if the process dies).
#[derive(Debug)]
struct OutputLock {
    file: Option<fs::File>,
    path: PathBuf,
}

impl OutputLock {
    fn acquire(output: &Path) -> Result<Self> {
        let path = lock_path(output);
        for _ in 0..8 {
            let mut file = fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| FormatError::io(&path, "cannot create the output's lock file", e))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => {
                    let mut text = String::new();
                    let _ = file.read_to_string(&mut text);
                    let pid = text.trim().parse::<u32>().unwrap_or(0);
                    return Err(FormatError::OutputInUse {
                        path: output.into(),
                        pid,
                    });
                }
                Err(fs::TryLockError::Error(e)) => {
                    return Err(FormatError::io(&path, "cannot lock", e));
                }
            }
            // The previous holder may have removed the file between our open and
            // our lock: then we hold a lock nobody else can see; try again.
            if same_file(&file, &path) {
                file.set_len(0)
                    .and_then(|()| file.write_all(std::process::id().to_string().as_bytes()))
                    .and_then(|()| file.flush())
                    .map_err(|e| FormatError::io(&path, "cannot write", e))?;
                return Ok(Self {
                    file: Some(file),
                    path,
                });
            }
        }
        Err(FormatError::OutputInUse {
            path: output.into(),
            pid: 0,
        })
    }

    /// Lets go without removing the lock file, as a killed process would.
    fn abandon(mut self) {
        self.file = None;
    }
}

#[cfg(unix)]
fn same_file(file: &fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_file: &fs::File, path: &Path) -> bool {
    path.exists()
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        if self.file.is_some() {
            // Removed while still held, so a waiting writer re-checks the inode.
            let _ = fs::remove_file(&self.path);
            self.file = None;
        }
    }
}

/// Leftovers of earlier runs beside `path`: (file, tag, pid).
fn leftovers(path: &Path) -> Vec<(PathBuf, String, u32)> {
    let prefix = format!(".{}.", name_of(path));
    // A writer that itself writes atomically into our temporary leaves
    // `..NAME.tmp-PID.tmp-PID`: a temporary too.
    let nested = format!("..{}.tmp-", name_of(path));
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    for e in fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(&prefix).or_else(|| {
            name.strip_prefix(&nested)
                .and_then(|r| r.split_once('.'))
                .map(|(_, inner)| inner)
        }) else {
            continue;
        };
        let Some((tag, pid)) = rest.rsplit_once('-') else {
            continue;
        };
        if !matches!(tag, "tmp" | "old") {
            continue;
        }
        if let Ok(pid) = pid.parse::<u32>() {
            out.push((e.path(), tag.to_string(), pid));
        }
    }
    out
}

fn remove_any(path: &Path) -> std::io::Result<()> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => fs::remove_dir_all(path),
        Ok(_) => fs::remove_file(path),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

/// Restores or removes what killed runs left beside `path` (call with its lock
/// held). Returns what was done, in words.
fn recover_locked(path: &Path) -> Result<Vec<String>> {
    let mut notes = Vec::new();
    let mut stale: Vec<_> = leftovers(path)
        .into_iter()
        .filter(|(_, _, pid)| !process_alive(*pid))
        .collect();
    if fs::symlink_metadata(path).is_err() {
        // The name is missing: a run was killed between parking the old output
        // and moving the new one in. Put the old one back (the newest, if several).
        stale.sort_by_key(|(p, _, _)| fs::symlink_metadata(p).and_then(|m| m.modified()).ok());
        if let Some(i) = stale.iter().rposition(|(_, tag, _)| tag == "old") {
            let (old, _, pid) = stale.remove(i);
            fs::rename(&old, path)
                .map_err(|e| FormatError::io(&old, "cannot restore the previous output", e))?;
            notes.push(format!(
                "restored {} from {}, parked by a run that was killed (process {pid})",
                path.display(),
                name_of(&old)
            ));
        }
    }
    for (p, tag, pid) in stale {
        remove_any(&p)
            .map_err(|e| FormatError::io(&p, "cannot remove a killed run's leftover", e))?;
        let what = if tag == "tmp" {
            "an unfinished or replaced output"
        } else {
            "a parked old output"
        };
        notes.push(format!(
            "removed {} ({what} of a run that was killed, process {pid})",
            p.display()
        ));
    }
    Ok(notes)
}

/// Takes the lock of `path` and recovers what killed runs left there, without
/// writing anything; for the window and for tests.
pub fn recover(path: &Path) -> Result<Vec<String>> {
    if !path.parent().is_some_and(Path::is_dir) {
        return Ok(Vec::new());
    }
    let lock = OutputLock::acquire(path)?;
    let notes = recover_locked(path);
    drop(lock);
    notes
}

/// Recovers every fit of a material that a killed run left parked or half
/// written in `<material>/fits/` (a missing fit whose old version was parked is
/// restored); for the window and the commands that read fits. Returns what was
/// done, in words.
#[must_use]
pub fn recover_fits(material_dir: &Path) -> Vec<String> {
    let fits = material_dir.join("fits");
    let mut names: Vec<String> = Vec::new();
    for e in fs::read_dir(&fits).into_iter().flatten().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = n.strip_prefix('.') else {
            continue;
        };
        for tag in [".tmp-", ".old-"] {
            if let Some((name, pid)) = rest.rsplit_once(tag)
                && pid.parse::<u32>().is_ok_and(|p| !process_alive(p))
                && !names.iter().any(|x| x == name)
            {
                names.push(name.to_string());
            }
        }
    }
    let mut notes = Vec::new();
    for name in names {
        match recover(&fits.join(&name)) {
            Ok(n) => notes.extend(n),
            // Being written right now (by a thread of this process): not a leftover.
            Err(FormatError::OutputInUse { .. }) => {}
            Err(e) => notes.push(format!("could not recover {name}: {e}")),
        }
    }
    notes
}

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

/// Where to stop a replacement, to test what a kill leaves (never used in the
/// program itself): the number of filesystem steps allowed to complete.
#[doc(hidden)]
#[derive(Clone, Copy, Debug)]
pub struct FaultPlan {
    /// Steps allowed before the simulated kill.
    pub kill_after: usize,
    /// Use the rename-aside fallback instead of `RENAME_EXCHANGE`.
    pub fallback: bool,
    /// The process id written into temporary names (a dead one in tests).
    pub pid: u32,
}

enum Stop {
    Killed,
    Failed(FormatError),
}

impl From<FormatError> for Stop {
    fn from(e: FormatError) -> Self {
        Self::Failed(e)
    }
}

struct Steps {
    done: usize,
    plan: Option<FaultPlan>,
}

impl Steps {
    fn step(&mut self) -> std::result::Result<(), Stop> {
        if self.plan.is_some_and(|p| self.done >= p.kill_after) {
            return Err(Stop::Killed);
        }
        self.done += 1;
        Ok(())
    }
}

fn sync_dir(dir: &Path) {
    // Durability of the rename itself; best effort where folders cannot be opened.
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use rustix::fs::{CWD, RenameFlags, renameat_with};
    renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE).map_err(std::io::Error::from)
}

#[cfg(not(target_os = "linux"))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        "no atomic exchange here",
    ))
}

/// The replacement of a folder, step by step (each `steps.step()` is a point
/// where a kill is simulated in the tests).
fn replace_dir_steps(
    path: &Path,
    pid: u32,
    fallback: bool,
    steps: &mut Steps,
    fill: impl FnOnce(&Path) -> Result<()>,
) -> std::result::Result<(), Stop> {
    let parent = path.parent().unwrap_or(Path::new("."));
    let tmp = sibling(path, "tmp", pid);
    steps.step()?;
    remove_any(&tmp).map_err(|e| FormatError::io(&tmp, "cannot remove", e))?;
    fs::create_dir(&tmp).map_err(|e| FormatError::io(&tmp, "cannot create folder", e))?;
    if let Err(e) = fill(&tmp) {
        let _ = fs::remove_dir_all(&tmp);
        return Err(Stop::Failed(e));
    }
    steps.step()?;
    sync_dir(&tmp);
    let had_old = fs::symlink_metadata(path).is_ok();
    steps.step()?;
    if !had_old {
        if let Err(e) = fs::rename(&tmp, path) {
            let _ = fs::remove_dir_all(&tmp);
            return Err(Stop::Failed(FormatError::io(
                path,
                "cannot move into place",
                e,
            )));
        }
        steps.step()?;
        sync_dir(parent);
        return Ok(());
    }
    let exchanged = !fallback && exchange(&tmp, path).is_ok();
    let garbage = if exchanged {
        // `tmp` now holds the old output.
        tmp
    } else {
        let old = sibling(path, "old", pid);
        remove_any(&old).map_err(|e| FormatError::io(&old, "cannot remove", e))?;
        fs::rename(path, &old)
            .map_err(|e| FormatError::io(path, "cannot move the previous version aside", e))?;
        steps.step()?;
        if let Err(e) = fs::rename(&tmp, path) {
            let _ = fs::rename(&old, path);
            let _ = fs::remove_dir_all(&tmp);
            return Err(Stop::Failed(FormatError::io(
                path,
                "cannot move into place",
                e,
            )));
        }
        old
    };
    steps.step()?;
    sync_dir(parent);
    steps.step()?;
    // Removed in two steps so the tests also see a half-removed old output.
    let _ = fs::remove_file(garbage.join("fit.json"));
    steps.step()?;
    let _ = fs::remove_dir_all(&garbage);
    Ok(())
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
