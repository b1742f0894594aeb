//! The rules (docs/outputs.md): what may be written where, and what an existing
//! output is, recognised by its content.

#[allow(clippy::wildcard_imports)]
use super::*;

pub(super) fn refused(path: &Path, reason: impl Into<String>) -> FormatError {
    FormatError::OutputRefused {
        path: path.into(),
        reason: reason.into(),
    }
}

/// The longest output name, in bytes: 255 less room for `.` + `.tmp-` and a
/// process id of up to 10 digits.
pub const MAX_NAME_BYTES: usize = 255 - 16;

/// Files that make a folder a measurement folder (docs/formats.md#scanner-layout): the scanner layout's
/// files, a directional-light capture's lists, the vendor's AxF beside them.
#[must_use]
pub fn measurement_file_in(dir: &Path) -> Option<String> {
    if let Some(found) = crate::io::ubofab::find_measurement_file(dir) {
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
pub(super) fn resolve(path: &Path) -> Result<PathBuf> {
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

pub(super) fn canonical_input(p: &Path) -> Option<PathBuf> {
    fs::canonicalize(p).ok()
}

/// Reads at most `limit` bytes of the start of a file.
pub(super) fn head(path: &Path, limit: u64) -> Vec<u8> {
    let mut buf = Vec::new();
    if let Ok(f) = fs::File::open(path) {
        let _ = f.take(limit).read_to_end(&mut buf);
    }
    buf
}

/// What an existing maps folder is, if it is ours.
pub(super) fn our_maps_folder(dir: &Path) -> Option<String> {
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

/// Whether `dir` is a material's ground truth: a folder named `ground-truth`
/// (what `simulate` writes as `fits/ground-truth`, or a truth you put there),
/// the user's data, never replaced.
#[must_use]
pub fn is_ground_truth(dir: &Path) -> bool {
    dir.file_name()
        .is_some_and(|n| n == crate::io::markers::GROUND_TRUTH)
        && fs::symlink_metadata(dir).is_ok_and(|m| m.is_dir())
}

pub(super) fn our_report(path: &Path) -> Option<String> {
    let text = String::from_utf8(head(path, 64 << 20)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let format = v.get("format")?.as_str()?;
    if format == NORMALS_FORMAT {
        return Some("a normal-error report written by this program".into());
    }
    if format == REPORT_PART_FORMAT {
        return Some("a shard of a report written by this program".into());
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

/// An SVG figure of ours: the root element carries our producer mark.
pub(super) fn our_svg(path: &Path) -> bool {
    let head = String::from_utf8_lossy(&head(path, 4096)).into_owned();
    head.trim_start().starts_with("<svg") && head.contains(&format!("data-producer=\"{MARKER}\""))
}

pub(super) fn our_png(path: &Path) -> bool {
    // Our encoder writes the tEXt chunk right after IHDR.
    let bytes = head(path, 4096);
    bytes.starts_with(b"\x89PNG\r\n\x1a\n")
        && bytes
            .windows(MARKER.len() + 9)
            .any(|w| w.starts_with(b"Software\0") && &w[9..] == MARKER.as_bytes())
}

pub(super) fn our_exr(path: &Path) -> bool {
    crate::io::exr_io::read_info(path)
        .ok()
        .and_then(|i| i.parts.into_iter().next())
        .is_some_and(|p| p.marker.as_deref() == Some(MARKER))
}

pub(super) fn our_csv(path: &Path) -> bool {
    let bytes = head(path, 4096);
    bytes.starts_with(REPORT_CSV_START.as_bytes())
        || bytes.starts_with(TRIAGE_CSV_HEADER.as_bytes())
        || bytes.starts_with(crate::io::markers::REGIONS_CSV_HEADER.as_bytes())
}

pub(super) fn our_model(path: &Path) -> bool {
    head(path, 64).starts_with(MODEL_MAGIC)
}

pub(super) fn our_axf(path: &Path) -> Option<String> {
    crate::io::axf::producer(path)
        .filter(|p| p.starts_with(MARKER))
        .map(|p| format!("an AxF file written by this program ({p})"))
}

pub(super) fn marker_format(dir: &Path) -> Option<String> {
    let text = fs::read_to_string(dir.join(SET_MARKER)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(v.get("format")?.as_str()?.to_string())
}

pub(super) fn our_set(dir: &Path) -> Option<String> {
    (marker_format(dir)? == "svbrdf-inspector-simulated-set")
        .then(|| "a simulated set written by this program".to_string())
}

pub(super) fn our_export(dir: &Path) -> Option<String> {
    let text = crate::io::bounded::read_text(&dir.join("export.json"), 4 << 20).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    (v.get("format")?.as_str()? == EXPORT_FORMAT).then(|| {
        let target = v.get("target").and_then(|t| t.as_str()).unwrap_or("?");
        format!("an export for renderers ({target}) written by this program")
    })
}

pub(super) fn our_capture(dir: &Path) -> Option<String> {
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
        OutputKind::Export if meta.is_dir() => our_export(path),
        OutputKind::Axf if meta.is_file() => our_axf(path),
        OutputKind::Report if meta.is_file() => match ext.as_deref() {
            Some("json") => our_report(path),
            Some("csv") => our_csv(path).then(|| "a report table written by this program".into()),
            Some("png") => our_png(path).then(|| "a figure written by this program".into()),
            Some("svg") => our_svg(path).then(|| "a figure written by this program".into()),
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
        if crate::io::ubofab::MEASUREMENT_SUFFIXES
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
    if let Some(d) = our_export(path) {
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
        if p.is_dir() && p.join("fit.json").is_file() || crate::io::markers::is_axf(&p) {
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

/// Empty, or holding nothing but leftovers of our own killed runs (hidden
/// `.NAME.tmp-PID` and `.NAME.old-PID` of processes that are gone, stale
/// `.NAME.lock` files): what a run killed before its first rename leaves.
pub(super) fn is_empty_dir(path: &Path) -> bool {
    fs::read_dir(path).is_ok_and(|d| {
        d.flatten().all(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            our_dead_leftover(&name)
        })
    })
}

/// Whether a folder entry's name is a leftover of a dead run of ours.
fn our_dead_leftover(name: &str) -> bool {
    let Some(rest) = name.strip_prefix('.') else {
        return false;
    };
    if rest.strip_suffix(".lock").is_some() {
        return true;
    }
    ["tmp-", "old-"].iter().any(|tag| {
        rest.rsplit_once(&format!(".{tag}"))
            .and_then(|(_, pid)| pid.parse::<u32>().ok())
            .is_some_and(|pid| !super::lock::process_alive(pid))
    })
}

/// Checks the rules for writing `kind` at `path`. Returns the resolved path and,
/// when an earlier output of ours is there (and `force` allows replacing it),
/// what it is.
pub fn check(
    path: &Path,
    kind: OutputKind,
    opts: &OutputOptions,
) -> Result<(PathBuf, Option<String>)> {
    // Outputs are written through `.NAME.tmp-PID` beside them (and locked with
    // `.NAME.lock`): a name that leaves no room for that is refused now,
    // naming the user's path, not our temporary after the work.
    if let Some(name) = path.file_name() {
        let len = name.len();
        if len > MAX_NAME_BYTES {
            return Err(refused(
                path,
                format!(
                    "its name is {len} bytes; outputs may have at most {MAX_NAME_BYTES} (the file system allows 255, and the program writes through a temporary .NAME.tmp-PID beside it)"
                ),
            ));
        }
    }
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
        Ok(meta) if meta.is_dir() && is_ground_truth(&target) => {
            return Err(refused(
                path,
                "it holds a ground truth (the simulator's, or one you put there), which is your data: it is never replaced, with or without --force; choose a new name",
            ));
        }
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
        // docs/formats.md#maps-folder puts fits in the material's own `fits/` folder.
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
