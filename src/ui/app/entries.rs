//! The materials the window lists: what a folder given to it holds.

#[allow(clippy::wildcard_imports)]
use super::*;

/// One material of the open set, as listed.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialEntry {
    /// Its folder.
    pub dir: PathBuf,
    /// Folder name (`mat0001`).
    pub id: String,
    /// The `name` from `matXXXX.txt`.
    pub name: String,
    /// Fits found under `fits/`.
    pub fits: Vec<String>,
    /// When each of them was written ([`crate::io::fits::fit_versions`]).
    pub fit_versions: Vec<(String, u64)>,
}

pub(super) fn entry(dir: &Path) -> MaterialEntry {
    let id = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = MaterialFiles::find(dir)
        .ok()
        .and_then(|f| MaterialInfo::read(&f.info).ok())
        .map(|i| i.name)
        .unwrap_or_default();
    // A fit a killed run left parked comes back before the fits are listed.
    for note in crate::io::output::recover_fits(dir) {
        eprintln!("note: {note}");
    }
    MaterialEntry {
        dir: dir.into(),
        id,
        name,
        fits: list_fits(dir),
        fit_versions: crate::io::fits::fit_versions(dir),
    }
}

/// Lists the materials of the given folders (material folders or set folders).
pub fn list_entries(paths: &[PathBuf]) -> Result<Vec<MaterialEntry>, String> {
    let mut out = Vec::new();
    for p in paths {
        if is_material_dir(p) {
            out.push(entry(p));
        } else if crate::io::fits::is_axf(p) && p.is_file() {
            // An AxF fit: open the material it sits in (beside or in fits/).
            let parent = p.parent().unwrap_or(Path::new("."));
            let material = if is_material_dir(parent) {
                Some(parent)
            } else {
                parent
                    .parent()
                    .filter(|m| parent.ends_with("fits") && is_material_dir(m))
            };
            match material {
                Some(m) => out.push(entry(m)),
                None => {
                    return Err(format!(
                        "{}: an AxF file on its own; the inspector compares fits with measurements, so put it in (or in fits/ of) its material folder and open that",
                        p.display()
                    ));
                }
            }
        } else if p.join("fit.json").is_file() {
            // A maps folder: open the material whose fits/ it is in.
            match p.parent().and_then(Path::parent) {
                Some(m)
                    if p.parent().is_some_and(|f| f.ends_with("fits")) && is_material_dir(m) =>
                {
                    out.push(entry(m));
                }
                _ => {
                    return Err(format!(
                        "{}: a maps folder on its own; the inspector compares fits with measurements, so open the material folder (matXXXX with fits/{}) instead",
                        p.display(),
                        p.file_name()
                            .map(|n| n.to_string_lossy().into_owned())
                            .unwrap_or_default()
                    ));
                }
            }
        } else {
            let dirs = list_materials(p).map_err(|e| e.to_string())?;
            if dirs.is_empty() {
                return Err(format!(
                    "{}: no material folders (matXXXX with a _pan.exr) here",
                    p.display()
                ));
            }
            out.extend(dirs.iter().map(|d| entry(d)));
        }
    }
    Ok(out)
}
