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

/// What listing the folders just opened found, all read on the lister's
/// worker: the materials, the set's triage file (where one set folder was
/// opened) and whether the demo set is complete.
pub struct Listing {
    /// The materials, in order.
    pub entries: Vec<MaterialEntry>,
    /// The set folder opened and its triage file as read (or why not).
    pub set_triage: Option<(PathBuf, Result<crate::triage::Triage, String>)>,
    /// The demo set was opened and every material of it is there.
    pub demo_ready: bool,
}

impl Listing {
    /// Lists `paths` (see [`list_entries`]) and reads what the window needs
    /// of the set besides; `demo_dir` is where the demo set lives.
    pub fn read(paths: &[PathBuf], demo_dir: &Path) -> Result<Self, String> {
        let entries = list_entries(paths)?;
        let set_triage =
            (paths.len() == 1 && !crate::io::ubofab::is_material_dir(&paths[0])).then(|| {
                let dir = paths[0].clone();
                let triage = crate::triage::Triage::load(&dir).map_err(|e| e.to_string());
                (dir, triage)
            });
        let demo_ready = paths.len() == 1 && paths[0] == demo_dir && demo::demo_ready(demo_dir);
        Ok(Self {
            entries,
            set_triage,
            demo_ready,
        })
    }
}

impl InspectorApp {
    /// Opens folders: lists their materials on a worker (reading each one's
    /// description, recovering and listing its fits), then selects the first.
    pub fn open(&mut self, ctx: &egui::Context, paths: Vec<PathBuf>) {
        self.path_text = paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" ");
        if let Some((_, j)) = self.list_job.take() {
            j.cancel();
        }
        let p = paths.clone();
        let demo_dir = self.demo.dir.clone();
        let job = Job::spawn(
            ctx,
            "material-lister",
            format!("Listing {}", self.path_text),
            self.generation_of_list,
            move |_| Listing::read(&p, &demo_dir).map_err(crate::ui::jobs::JobError::Failed),
        );
        self.list_job = Some((paths, job));
    }

    /// Takes the listing of the folders last opened when it is done.
    pub(super) fn poll_listing(&mut self, ctx: &egui::Context) {
        let Some((_, j)) = &mut self.list_job else {
            return;
        };
        let Some(result) = j.poll() else {
            return;
        };
        let Some((paths, _)) = self.list_job.take() else {
            return;
        };
        if !matches!(result, Err(crate::ui::jobs::JobError::Cancelled)) {
            self.finish_open(ctx, paths, result.map_err(|e| e.to_string()));
        }
    }

    fn finish_open(
        &mut self,
        ctx: &egui::Context,
        paths: Vec<PathBuf>,
        result: Result<Listing, String>,
    ) {
        match result {
            Ok(listing) => {
                if let Some(file) = &self.recent_file
                    && paths.iter().all(|p| p != &self.demo.dir)
                {
                    self.recent.push(&paths);
                    self.recent.save_in_background(file.clone());
                }
                self.fit_jobs.clear_failures();
                self.materials = listing.entries;
                self.list_error = None;
                self.generation_of_list += 1;
                self.sources = paths;
                self.selected = None;
                self.set.reset(listing.set_triage);
                if !self.materials.is_empty() {
                    self.select(ctx, 0);
                }
                // The demo's reference fits start once the set is complete
                // (a first run shows each material as it lands).
                if listing.demo_ready {
                    self.start_demo_fits(ctx);
                }
            }
            Err(e) => self.list_error = Some(e),
        }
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
