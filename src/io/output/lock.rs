//! One lock per output (`.NAME.lock` beside it, `flock`ed, with the holder's
//! process id), and the names of an output's temporaries.

#[allow(clippy::wildcard_imports)]
use super::*;

pub(super) fn name_of(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// `.NAME.TAG-PID` beside `path`.
pub(super) fn sibling(path: &Path, tag: &str, pid: u32) -> PathBuf {
    path.with_file_name(format!(".{}.{tag}-{pid}", name_of(path)))
}

pub(super) fn lock_path(path: &Path) -> PathBuf {
    path.with_file_name(format!(".{}.lock", name_of(path)))
}

/// True while process `pid` exists (on Linux by `/proc`; elsewhere every
/// other process is assumed alive, so nothing of a running writer is touched).
pub(super) fn process_alive(pid: u32) -> bool {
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
pub(super) struct OutputLock {
    pub(super) file: Option<fs::File>,
    pub(super) path: PathBuf,
}

impl OutputLock {
    pub(super) fn acquire(output: &Path) -> Result<Self> {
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
    pub(super) fn abandon(mut self) {
        self.file = None;
    }
}

#[cfg(unix)]
pub(super) fn same_file(file: &fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
        _ => false,
    }
}

#[cfg(not(unix))]
pub(super) fn same_file(_file: &fs::File, path: &Path) -> bool {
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
