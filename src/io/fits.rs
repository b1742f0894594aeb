//! A material's fits, whatever their format: where the fit called NAME lives,
//! which fits a material has, and reading any of them (a maps folder or an AxF
//! file). Above both readers ([`super::maps_folder`], [`super::axf`]), so
//! neither imports the other.

use super::error::Result;
pub use super::markers::is_axf;
use crate::model::SvbrdfMaps;
use std::path::{Path, PathBuf};

pub use super::markers::GROUND_TRUTH;

/// Reads a fit from a maps folder or an AxF file (by extension).
pub fn read_any_fit(path: &Path) -> Result<SvbrdfMaps> {
    crate::io::ui_thread::disk("read fit", path);
    if is_axf(path) {
        super::axf::read_axf(path)
    } else {
        super::maps_folder::read_fit(path).map(|(m, _)| m)
    }
}

/// Where the fit called `name` of a material lives: `fits/NAME` (a maps folder
/// or an `.axf` file there), or an `.axf` file in the material folder itself
/// (the Bonn release's `matXXXX_svfresnel.axf`).
#[must_use]
pub fn fit_path(material_dir: &Path, name: &str) -> PathBuf {
    let in_fits = material_dir.join("fits").join(name);
    if is_axf(Path::new(name)) && !in_fits.exists() && material_dir.join(name).is_file() {
        material_dir.join(name)
    } else {
        in_fits
    }
}

/// The names of a material's fits: the folders in `<material>/fits/` that hold
/// a `fit.json` and the AxF files there, then AxF files beside the
/// measurements (the Bonn release's vendor fits), sorted.
#[must_use]
pub fn list_fits(material_dir: &Path) -> Vec<String> {
    crate::io::ui_thread::disk("list fits of", material_dir);
    let axf = |p: &Path| p.is_file() && is_axf(p);
    let mut names: Vec<String> = std::fs::read_dir(material_dir.join("fits"))
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().join("fit.json").is_file() || axf(&e.path()))
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let beside: Vec<String> = std::fs::read_dir(material_dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| axf(&e.path()))
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !names.contains(n))
        .collect();
    names.extend(beside);
    names.sort();
    names
}

/// When each fit of [`list_fits`] was last written (its `fit.json`, or the AxF
/// file), nanoseconds since the Unix epoch: a fit another process replaced
/// (a batch job) shows as a change although its name stays.
#[must_use]
pub fn fit_versions(material_dir: &Path) -> Vec<(String, u64)> {
    crate::io::ui_thread::disk("list fit versions of", material_dir);
    list_fits(material_dir)
        .into_iter()
        .map(|name| {
            let p = fit_path(material_dir, &name);
            let file = if p.is_dir() { p.join("fit.json") } else { p };
            let t = std::fs::metadata(&file)
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
            (name, t)
        })
        .collect()
}
