//! Atomic writes: outputs appear complete or not at all. Files are written to a
//! temporary sibling and renamed; folders are built as a temporary sibling and
//! swapped in. Nothing is ever written through a path that already holds a user's
//! measurement file.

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

/// Builds a folder atomically: `fill` writes into a fresh temporary sibling folder,
/// which then replaces `dir` (a previous version of it is removed only after the
/// new one is in place).
pub fn write_dir_atomically(dir: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent)
            .map_err(|e| FormatError::io(parent, "cannot create folder", e))?;
    }
    let tmp = temp_sibling(dir, "tmp");
    let _ = fs::remove_dir_all(&tmp);
    fs::create_dir(&tmp).map_err(|e| FormatError::io(&tmp, "cannot create folder", e))?;
    if let Err(e) = fill(&tmp) {
        let _ = fs::remove_dir_all(&tmp);
        return Err(e);
    }
    let old = temp_sibling(dir, "old");
    let had_old = dir.exists();
    if had_old {
        let _ = fs::remove_dir_all(&old);
        fs::rename(dir, &old)
            .map_err(|e| FormatError::io(dir, "cannot move the previous version aside", e))?;
    }
    if let Err(e) = fs::rename(&tmp, dir) {
        if had_old {
            let _ = fs::rename(&old, dir);
        }
        let _ = fs::remove_dir_all(&tmp);
        return Err(FormatError::io(dir, "cannot rename into place", e));
    }
    if had_old {
        let _ = fs::remove_dir_all(&old);
    }
    Ok(())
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
        let d = dir.join("fit");
        write_dir_atomically(&d, |t| write_bytes_atomically(&t.join("x"), b"1")).unwrap();
        let r = write_dir_atomically(&d, |_| Err(FormatError::invalid(&d, "boom")));
        assert!(r.is_err());
        assert_eq!(fs::read(d.join("x")).unwrap(), b"1");
        write_dir_atomically(&d, |t| write_bytes_atomically(&t.join("y"), b"2")).unwrap();
        assert!(!d.join("x").exists() && d.join("y").exists());
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 2);
        fs::remove_dir_all(&dir).unwrap();
    }
}
