//! Recovery: restores a parked old output whose name is missing and removes
//! the temporaries of processes that are gone.

#[allow(clippy::wildcard_imports)]
use super::*;

/// Leftovers of earlier runs beside `path`: (file, tag, pid).
pub(super) fn leftovers(path: &Path) -> Vec<(PathBuf, String, u32)> {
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

pub(super) fn remove_any(path: &Path) -> std::io::Result<()> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => fs::remove_dir_all(path),
        Ok(_) => fs::remove_file(path),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

/// Restores or removes what killed runs left beside `path` (call with its lock
/// held). Returns what was done, in words.
pub(super) fn recover_locked(path: &Path) -> Result<Vec<String>> {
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
    crate::io::ui_thread::disk("recover", path);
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
    crate::io::ui_thread::disk("recover fits of", material_dir);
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
    // Lock files nobody holds (a run killed between unlocking and removing
    // it, or on a full disk): taking and dropping the lock removes them.
    for e in fs::read_dir(&fits).into_iter().flatten().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if let Some(name) = n.strip_prefix('.').and_then(|r| r.strip_suffix(".lock"))
            && !name.is_empty()
            && let Ok(lock) = OutputLock::acquire(&fits.join(name))
        {
            drop(lock);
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
