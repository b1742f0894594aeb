//! What a fit was made from: the size and modification time of every input
//! file, recorded in `fit.json` (`producer.settings.inputs`) so that a batch
//! rerun can tell a fit that is still current from one whose measurements
//! changed since.

use super::error::{FormatError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One input file as it was when the fit read it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileStamp {
    /// The file's name (inputs of a material) or path (other inputs).
    pub file: String,
    /// Its size in bytes.
    pub bytes: u64,
    /// Its modification time, nanoseconds since the Unix epoch.
    pub modified_ns: u64,
}

impl FileStamp {
    /// The stamp of `path`, named `file`.
    pub fn of(path: &Path, file: impl Into<String>) -> Result<Self> {
        let meta = std::fs::metadata(path).map_err(|e| FormatError::io(path, "cannot read", e))?;
        let modified_ns = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
        Ok(Self {
            file: file.into(),
            bytes: meta.len(),
            modified_ns,
        })
    }
}

/// The inputs of the material or capture in `dir`: a scanner material's
/// measurement files (those of its layout that exist), or every file directly
/// in a capture folder; sorted by name.
pub fn material_inputs(dir: &Path) -> Result<Vec<FileStamp>> {
    crate::io::ui_thread::disk("stamp inputs of", dir);
    let paths: Vec<std::path::PathBuf> = match super::ubofab::MaterialFiles::find(dir) {
        Ok(f) => [
            f.info,
            f.calibration,
            f.pan,
            f.poly,
            f.lls,
            f.xyz,
            f.xyz_others,
        ]
        .into_iter()
        .filter(|p| p.is_file())
        .collect(),
        Err(_) => std::fs::read_dir(dir)
            .map_err(|e| FormatError::io(dir, "cannot list", e))?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.is_file())
            .collect(),
    };
    let mut out = paths
        .iter()
        .map(|p| {
            let name = p
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
            FileStamp::of(p, name)
        })
        .collect::<Result<Vec<_>>>()?;
    out.sort_by(|a, b| a.file.cmp(&b.file));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_file_changes_the_stamp() {
        let dir = std::env::temp_dir().join(format!("stamp-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("a.txt"), b"one").unwrap();
        std::fs::write(dir.join("b.png"), b"two").unwrap();
        let before = material_inputs(&dir).unwrap();
        assert_eq!(before.len(), 2);
        assert_eq!(before[0].file, "a.txt");
        assert_eq!(before, material_inputs(&dir).unwrap());
        std::fs::write(dir.join("a.txt"), b"one more").unwrap();
        let after = material_inputs(&dir).unwrap();
        assert_ne!(before, after);
        assert_eq!(after[0].bytes, 8);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
