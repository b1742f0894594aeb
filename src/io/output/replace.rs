//! Atomic replacement of a folder (exchange, or rename aside and in) in steps
//! that the fault-injection tests can stop after any one.

#[allow(clippy::wildcard_imports)]
use super::*;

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

pub(super) enum Stop {
    Killed,
    Failed(FormatError),
}

pub(super) struct Steps {
    pub(super) done: usize,
    pub(super) plan: Option<FaultPlan>,
}

impl Steps {
    pub(super) fn step(&mut self) -> std::result::Result<(), Stop> {
        if self.plan.is_some_and(|p| self.done >= p.kill_after) {
            return Err(Stop::Killed);
        }
        self.done += 1;
        Ok(())
    }
}

pub(super) fn sync_dir(dir: &Path) {
    // Durability of the rename itself; best effort where folders cannot be opened.
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

#[cfg(target_os = "linux")]
pub(super) fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use rustix::fs::{CWD, RenameFlags, renameat_with};
    renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE).map_err(std::io::Error::from)
}

#[cfg(not(target_os = "linux"))]
pub(super) fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        "no atomic exchange here",
    ))
}

/// The replacement of a folder, step by step (each `steps.step()` is a point
/// where a kill is simulated in the tests).
pub(super) fn replace_dir_steps(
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
