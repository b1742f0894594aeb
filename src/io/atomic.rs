//! Atomic file writes: a file appears complete or not at all (written to a
//! temporary sibling `.NAME.tmp-PID`, synced and renamed). The program's own
//! state files (triage, caches, checkpoints) use this directly; outputs a user
//! names go through [`super::output`], which adds the rules, the lock and the
//! folder swap.

use super::error::{FormatError, Result};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

pub(crate) fn temp_sibling(path: &Path, tag: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{tag}-{}", std::process::id()))
}

/// Writes a file atomically: `write` fills a temporary sibling, which is flushed,
/// synced and renamed over `path`.
pub fn write_file_atomically(
    path: &Path,
    write: impl FnOnce(&mut fs::File) -> Result<()>,
) -> Result<()> {
    crate::io::ui_thread::disk("write", path);
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent)
            .map_err(|e| FormatError::io(parent, "cannot create folder", e))?;
    }
    let tmp = temp_sibling(path, "tmp");
    let result = (|| {
        let mut file =
            fs::File::create(&tmp).map_err(|e| FormatError::io(&tmp, "cannot create", e))?;
        write(&mut file)?;
        file.flush()
            .map_err(|e| FormatError::io(&tmp, "cannot write", e))?;
        file.sync_all()
            .map_err(|e| FormatError::io(&tmp, "cannot sync", e))?;
        fs::rename(&tmp, path).map_err(|e| FormatError::io(path, "cannot rename into place", e))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Writes bytes atomically.
pub fn write_bytes_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    write_file_atomically(path, |f| {
        f.write_all(bytes)
            .map_err(|e| FormatError::io(path, "cannot write", e))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_old_file_and_no_temp() {
        let dir = std::env::temp_dir().join(format!("svbrdf-atomic-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.txt");
        write_bytes_atomically(&p, b"one").unwrap();
        let r = write_file_atomically(&p, |_| Err(FormatError::invalid(&p, "boom")));
        assert!(r.is_err());
        assert_eq!(fs::read(&p).unwrap(), b"one");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1);
        fs::remove_dir_all(&dir).unwrap();
    }
}
