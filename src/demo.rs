//! The built-in demo set: a small simulated test set created on first run in the
//! user's data directory (never in the source tree, never downloaded). Created in
//! a temporary sibling folder and renamed into place, so an interrupted first run
//! leaves nothing half-made behind.

use crate::io::error::{FormatError, Result};
use crate::sim::{SetSpec, simulate_set};
use std::path::{Path, PathBuf};

/// Environment variable that overrides the data directory (tests, CI, portable use).
pub const DATA_DIR_ENV: &str = "SVBRDF_INSPECTOR_DATA";

/// The folder name of the current demo set (bumped when the simulator changes).
pub const DEMO_NAME: &str = "demo-set-v2";

/// The program's data directory.
#[must_use]
pub fn data_dir() -> PathBuf {
    if let Some(d) = std::env::var_os(DATA_DIR_ENV) {
        return PathBuf::from(d);
    }
    directories::ProjectDirs::from("org", "svbrdf-inspector", "svbrdf-inspector").map_or_else(
        || std::env::temp_dir().join("svbrdf-inspector"),
        |p| p.data_dir().to_path_buf(),
    )
}

/// Where the demo set lives.
#[must_use]
pub fn demo_dir() -> PathBuf {
    data_dir().join(DEMO_NAME)
}

/// The demo set's specification: 8 materials of 128 px (every family but coated
/// plastic), the default noise and seed. Each gets its learned fit (OURS) when
/// the set is created.
#[must_use]
pub fn demo_spec() -> SetSpec {
    SetSpec::default()
}

/// True if the demo set exists completely.
#[must_use]
pub fn demo_ready(dir: &Path) -> bool {
    dir.join(".complete").is_file()
}

/// Creates the demo set at `dir` unless it is already there. `progress(done,
/// total, fraction)` returns false to cancel.
pub fn ensure_demo(
    dir: &Path,
    spec: &SetSpec,
    progress: &mut dyn FnMut(usize, usize, f32) -> bool,
) -> Result<PathBuf> {
    if demo_ready(dir) {
        return Ok(dir.to_path_buf());
    }
    let parent = dir.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)
        .map_err(|e| FormatError::io(parent, "cannot create folder", e))?;
    let tmp = dir.with_file_name(format!(
        ".{}.creating-{}",
        dir.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&tmp);
    let result = simulate_set(&tmp, spec, progress).and_then(|dirs| {
        // The learned fit (OURS) of every material: seconds for the whole set.
        for d in &dirs {
            let material = crate::io::ubofab::Material::load(
                d,
                crate::io::ubofab::LoadOptions {
                    measurements: true,
                    lls: false,
                },
                &mut |_| true,
            )?;
            let out = material.files.fit_dir("learned");
            crate::learned::write_learned_fit(&material, &out, false, &|_, _| true)
                .map_err(|e| FormatError::invalid(d, format!("learned fit of the demo: {e}")))?;
        }
        crate::io::atomic::write_bytes_atomically(
            &tmp.join(".complete"),
            b"svbrdf-inspector demo set\n",
        )?;
        if dir.exists() {
            // An incomplete earlier attempt is ours (its simulate.json says so)
            // and is replaced; a folder of anyone else's under that name never.
            if crate::io::output::ours(dir, crate::io::output::OutputKind::SimulatedSet).is_none()
                && std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some())
            {
                return Err(FormatError::OutputRefused {
                    path: dir.into(),
                    reason: format!(
                        "it holds {}, not a demo set of this program; move it or set SVBRDF_INSPECTOR_DATA",
                        crate::io::output::describe(dir)
                    ),
                });
            }
            std::fs::remove_dir_all(dir)
                .map_err(|e| FormatError::io(dir, "cannot remove incomplete demo set", e))?;
        }
        std::fs::rename(&tmp, dir)
            .map_err(|e| FormatError::io(dir, "cannot move demo set into place", e))
    });
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    result.map(|()| dir.to_path_buf())
}
