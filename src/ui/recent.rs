//! Recently opened sets: a small JSON file in the data directory, newest first,
//! written atomically; a damaged file is ignored (and replaced on the next open).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The format name in the file.
pub const RECENT_FORMAT: &str = "svbrdf-inspector recent sets";
/// How many sets are kept.
pub const MAX_RECENT: usize = 10;

/// The recent sets, newest first; each is the list of folders opened together.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Recent {
    /// Always [`RECENT_FORMAT`].
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// The sets.
    pub sets: Vec<Vec<PathBuf>>,
}

impl Recent {
    /// Reads `file`; missing or unreadable gives an empty list.
    #[must_use]
    pub fn load(file: &Path) -> Self {
        std::fs::read(file)
            .ok()
            .and_then(|b| serde_json::from_slice::<Self>(&b).ok())
            .filter(|r| r.format == RECENT_FORMAT)
            .unwrap_or_default()
    }

    /// Puts `paths` first (once), keeping at most [`MAX_RECENT`].
    pub fn push(&mut self, paths: &[PathBuf]) {
        self.sets.retain(|s| s != paths);
        self.sets.insert(0, paths.to_vec());
        self.sets.truncate(MAX_RECENT);
    }

    /// [`Self::save`] on a named thread of its own, so the UI thread never
    /// writes a file. Saves run one at a time, and each writes the latest list
    /// asked for (a save that runs late never puts an older list back).
    /// Remembering is a convenience: a read-only data folder is no error.
    pub fn save_in_background(&self, file: std::path::PathBuf) {
        static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
        static LATEST: std::sync::Mutex<Option<(Recent, std::path::PathBuf)>> =
            std::sync::Mutex::new(None);
        if let Ok(mut latest) = LATEST.lock() {
            *latest = Some((self.clone(), file));
        }
        let _ = std::thread::Builder::new()
            .name("recent-writer".into())
            .spawn(|| {
                let _turn = ONE_AT_A_TIME.lock();
                let job = LATEST.lock().ok().and_then(|mut l| l.take());
                if let Some((list, file)) = job {
                    let _ = list.save(&file);
                }
            });
    }

    /// Writes the list to `file` atomically.
    pub fn save(&self, file: &Path) -> crate::io::error::Result<()> {
        let out = Self {
            format: RECENT_FORMAT.into(),
            version: 1,
            sets: self.sets.clone(),
        };
        let json = serde_json::to_vec_pretty(&out).unwrap_or_default();
        if let Some(dir) = file.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        crate::io::atomic::write_bytes_atomically(file, &json)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newest_first_without_duplicates_and_survives_damage() {
        let dir = std::env::temp_dir().join(format!("svbrdf-recent-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let file = dir.join("recent.json");
        assert_eq!(Recent::load(&file).sets.len(), 0);
        let mut r = Recent::default();
        for k in 0..12 {
            r.push(&[PathBuf::from(format!("/sets/{k}"))]);
        }
        r.push(&[PathBuf::from("/sets/5")]);
        r.save(&file).unwrap();
        let back = Recent::load(&file);
        assert_eq!(back.sets.len(), MAX_RECENT);
        assert_eq!(back.sets[0], vec![PathBuf::from("/sets/5")]);
        assert_eq!(back.sets[1], vec![PathBuf::from("/sets/11")]);
        assert_eq!(back.sets.iter().filter(|s| s[0].ends_with("5")).count(), 1);
        std::fs::write(&file, b"{ not json").unwrap();
        assert!(Recent::load(&file).sets.is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
