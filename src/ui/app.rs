//! The inspector's main window: the materials of the open set on the left, the
//! selected material's measured image beside the fits re-rendered under the same
//! observation, and every running job in the status bar.

mod set_view;
mod view;

pub use set_view::{SetResult, SetState};

pub use view::{fit_title, nearest_observation};

use super::jobs::Job;
use crate::demo;
use crate::io::fits::list_fits;
use crate::io::material_info::MaterialInfo;
use crate::io::ubofab::{LoadOptions, Material, MaterialFiles, is_material_dir, list_materials};
use crate::model::SvbrdfMaps;
use crate::rerender;
use std::path::{Path, PathBuf};
use std::sync::Arc;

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
}

fn entry(dir: &Path) -> MaterialEntry {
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

/// A loaded material with its fits.
pub struct Loaded {
    /// The measurements.
    pub material: Arc<Material>,
    /// Fits by name that could be read, with the errors of those that could not.
    pub fits: Vec<(String, Result<Arc<SvbrdfMaps>, String>)>,
    /// Its point-lit observations (geometry and name), listed once at load.
    pub observations: Arc<Vec<rerender::MeasuredImage>>,
}

/// The two views of the window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// One material: compare, errors, maps.
    Material,
    /// The whole set: Figure 2, Figure 3, ranking, triage.
    Set,
}

/// The tabs of the material view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tab {
    /// MEAS | REF | OURS (| GT) re-rendered.
    Compare,
    /// Error heat maps and this material's SPEC 5 numbers.
    Errors,
    /// Each parameter map of the fits and their difference.
    Maps,
}

/// The state the window starts in (`open --tab --observation --free-light
/// --probe --material`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewOptions {
    /// The tab.
    pub tab: Tab,
    /// Start in the test-set view.
    pub set_view: bool,
    /// The observation index.
    pub observation: usize,
    /// Free light at (theta, phi) in degrees.
    pub free_light_deg: Option<(f32, f32)>,
    /// A pixel to probe once the material is loaded.
    pub probe: Option<(usize, usize)>,
    /// The material of the set to select.
    pub material: usize,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            tab: Tab::Compare,
            set_view: false,
            observation: 0,
            free_light_deg: None,
            probe: None,
            material: 0,
        }
    }
}

/// What a panel (or one side of a wipe) shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The measured image.
    Measured,
    /// Fit slot k re-rendered.
    Fit(usize),
    /// |fit k - MEAS|.
    ErrorMeasured(usize),
    /// |fit a - fit b|.
    ErrorFits(usize, usize),
}

/// A panel drawn this frame: its title and where it is on screen.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelInfo {
    /// Title shown above it.
    pub title: String,
    /// Screen rectangle (points).
    pub rect: egui::Rect,
}

/// The wipe: one large panel split between two sources.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wipe {
    /// Shown left of the line.
    pub left: Source,
    /// Shown right of the line.
    pub right: Source,
    /// The line's position across the panel, 0..1.
    pub position: f32,
}

/// This material's SPEC 5 numbers (MAD and RMSE, normalised).
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialNumbers {
    /// The fit in the reference role.
    pub reference: String,
    /// Pair name, MAD, RMSE.
    pub rows: Vec<(String, f64, f64)>,
    /// Valid observations compared.
    pub observations: u64,
    /// Why there are no rows, if there are none.
    pub note: String,
}

/// The maps tab's textures: per map kind, per fit, and the difference.
type MapTextures = (
    crate::ui::maps_view::MapKind,
    Vec<egui::TextureHandle>,
    Option<(egui::TextureHandle, f32)>,
);

/// The maps tab's images: per map kind, one image per fit slot, then the
/// difference of the chosen pair with its mean.
pub type MapImages = Vec<(
    crate::ui::maps_view::MapKind,
    Vec<egui::ColorImage>,
    Option<(egui::ColorImage, f32)>,
)>;

/// The application state.
pub struct InspectorApp {
    /// Folders the user opened (empty: the demo set).
    pub sources: Vec<PathBuf>,
    /// Materials listed on the left.
    pub materials: Vec<MaterialEntry>,
    /// An error to show instead of the list.
    pub list_error: Option<String>,
    /// Index into `materials`.
    pub selected: Option<usize>,
    /// The selected material, once loaded.
    pub loaded: Option<Loaded>,
    /// Error of the last load.
    pub load_error: Option<String>,
    /// The observation shown (index into the point-lit observations).
    pub observation: usize,
    /// Exposure in stops.
    pub exposure: f32,
    /// The path field's text.
    pub path_text: String,
    /// Material or test-set view.
    pub mode: Mode,
    /// The test-set view.
    pub set: SetState,
    /// Bumped whenever another list of materials is opened.
    generation_of_list: u64,
    /// The tab shown.
    pub tab: Tab,
    /// Free light instead of the measured observation.
    pub free_light: bool,
    /// The free light.
    pub light: super::compare::FreeLightState,
    /// Shared zoom and pan.
    pub view: super::compare::ViewState,
    /// Tone mapping of values.
    pub tone: crate::gpu::Tone,
    /// Error measure of heat maps.
    pub error_measure: crate::gpu::ErrorMeasure,
    /// The error at the top of the colour bar.
    pub error_scale: f32,
    /// The wipe, when on.
    pub wipe: Option<Wipe>,
    /// The probed pixel's series.
    pub probe: Option<super::probe::ProbeData>,
    /// Probe plot ordered by half-angle instead of observation.
    pub probe_by_half_angle: bool,
    /// The pixel under the cursor.
    pub hover: Option<(usize, usize)>,
    /// The panels drawn in the last frame.
    pub panels: Vec<PanelInfo>,
    /// A problem of the GPU renderer (shown instead of the panels).
    pub gpu_error: Option<String>,
    /// Fits that failed, per material index: (fit name, error).
    pub fit_failures: Vec<(usize, String, String)>,
    /// Reference fits of the demo set's materials, one after another.
    demo_fits_job: Option<Job<()>>,
    demo_fits_status: String,
    /// The folder dialog running on its own thread, if one is open.
    dialog: Option<std::sync::mpsc::Receiver<Option<Vec<PathBuf>>>>,
    /// Where recently opened sets are remembered (the real window only).
    recent_file: Option<PathBuf>,
    recent: super::recent::Recent,
    /// A pixel to probe once the material is loaded.
    pending_probe: Option<(usize, usize)>,
    /// The material to select once the set is listed.
    pending_material: usize,
    /// The maps tab's difference pair (fit slots).
    pub maps_pair: (usize, usize),
    /// This material's numbers, once computed.
    pub numbers: Option<MaterialNumbers>,
    generation: u64,
    /// Bumped whenever the fits shown change (reload, partial fit tiles).
    fits_version: u64,
    demo_job: Option<Job<PathBuf>>,
    load_job: Option<Job<Loaded>>,
    numbers_job: Option<Job<MaterialNumbers>>,
    maps_job: Option<Job<MapImages>>,
    maps_key: Option<(u64, (usize, usize))>,
    maps_textures: Vec<MapTextures>,
    /// The measured image on the CPU (for read-outs): (generation, observation).
    meas_cache: Option<((u64, usize), Vec<f32>)>,
    /// The running reference fit: material index, start time, job.
    fit_job: Option<(usize, std::time::Instant, Job<PathBuf>)>,
    /// Tiles of the running fit as they finish, and the partial maps they fill
    /// (pixels not yet fitted are invalid), shown as "REF (fitting)".
    fit_tiles: Option<std::sync::mpsc::Receiver<crate::fit::reference::TileResult>>,
    partial: Option<(u64, Arc<SvbrdfMaps>)>,
    partial_shown: std::time::Instant,
    /// Error of the last fit.
    pub fit_error: Option<String>,
    /// The running learned fit: material index and job.
    learned_job: Option<(usize, Job<PathBuf>)>,
    /// Error of the last learned fit.
    pub learned_error: Option<String>,
}

impl InspectorApp {
    /// Creates the app on `paths`, or on the demo set (created in the background
    /// on first run) when `paths` is empty.
    #[must_use]
    pub fn new(ctx: &egui::Context, paths: Vec<PathBuf>) -> Self {
        let mut app = Self {
            sources: Vec::new(),
            materials: Vec::new(),
            list_error: None,
            selected: None,
            loaded: None,
            load_error: None,
            observation: 0,
            exposure: 0.0,
            path_text: String::new(),
            mode: Mode::Material,
            set: SetState::default(),
            generation_of_list: 0,
            tab: Tab::Compare,
            free_light: false,
            light: super::compare::FreeLightState::default(),
            view: super::compare::ViewState::default(),
            tone: crate::gpu::Tone::Srgb,
            error_measure: crate::gpu::ErrorMeasure::Absolute,
            error_scale: 0.05,
            wipe: None,
            probe: None,
            probe_by_half_angle: false,
            hover: None,
            panels: Vec::new(),
            gpu_error: None,
            maps_pair: (0, 1),
            pending_probe: None,
            pending_material: 0,
            fit_failures: Vec::new(),
            recent_file: None,
            dialog: None,
            demo_fits_job: None,
            demo_fits_status: String::new(),
            recent: super::recent::Recent::default(),
            numbers: None,
            generation: 0,
            fits_version: 0,
            demo_job: None,
            load_job: None,
            numbers_job: None,
            maps_job: None,
            maps_key: None,
            maps_textures: Vec::new(),
            meas_cache: None,
            fit_job: None,
            fit_error: None,
            learned_job: None,
            learned_error: None,
            fit_tiles: None,
            partial: None,
            partial_shown: std::time::Instant::now(),
        };
        if paths.is_empty() {
            app.open_demo(ctx);
        } else {
            app.open(ctx, paths);
        }
        app
    }

    /// Starts in the state `v` names (a material and probe apply once loaded).
    #[must_use]
    pub fn with_view(mut self, v: ViewOptions) -> Self {
        self.tab = v.tab;
        if v.set_view {
            self.mode = Mode::Set;
        }
        self.observation = v.observation;
        if let Some((theta, phi)) = v.free_light_deg {
            self.free_light = true;
            self.light.theta = theta
                .to_radians()
                .clamp(0.0, super::compare::FreeLightState::MAX_THETA);
            self.light.phi = phi.to_radians();
        }
        self.pending_probe = v.probe;
        self.pending_material = v.material;
        self
    }

    /// Applies what `with_view` asked for once the set is listed and loaded.
    fn apply_pending(&mut self, ctx: &egui::Context) {
        if self.pending_material > 0 && self.pending_material < self.materials.len() {
            let k = std::mem::take(&mut self.pending_material);
            self.select(ctx, k);
        }
        if let (Some((c, r)), Some(loaded)) = (self.pending_probe, &self.loaded)
            && self.pending_material == 0
        {
            self.pending_probe = None;
            let slots: Vec<_> = self
                .fit_slots()
                .into_iter()
                .map(|(n, m)| (fit_title(&n), m))
                .collect();
            self.probe = super::probe::probe(&loaded.material, &slots, c, r);
        }
    }

    /// Opens the built-in demo set, creating it in the background on first run.
    pub fn open_demo(&mut self, ctx: &egui::Context) {
        if self.demo_job.is_some() {
            return;
        }
        let dir = demo::demo_dir();
        if demo::demo_ready(&dir) {
            self.open(ctx, vec![dir]);
        } else {
            self.demo_job = Some(Job::spawn(
                ctx,
                "demo-builder",
                "Creating the demo set (first run)",
                0,
                move |h| {
                    let spec = demo::demo_spec();
                    demo::ensure_demo(&dir, &spec, &mut |done, total, f| {
                        h.progress(
                            (done as f32 + f) / total as f32,
                            format!("material {} of {total}", (done + 1).min(total)),
                        )
                    })
                    .map_err(|e| e.to_string())
                },
            ));
        }
    }

    /// Fits the reference of every demo material that has none, in the
    /// background on all cores but one, one material after another, each saved
    /// as `fits/reference` as it finishes (so the next start has them).
    fn start_demo_fits(&mut self, ctx: &egui::Context) {
        if self.demo_fits_job.is_some() {
            return;
        }
        let todo: Vec<(String, PathBuf)> = self
            .materials
            .iter()
            .filter(|m| !m.fits.iter().any(|f| f == "reference"))
            .map(|m| (m.id.clone(), m.dir.clone()))
            .collect();
        if todo.is_empty() {
            return;
        }
        let n = todo.len();
        self.demo_fits_job = Some(Job::spawn(
            ctx,
            "demo-reference-fits",
            format!("Reference fits of the demo set ({n} to do)"),
            0,
            move |h| {
                use crate::fit::observations::ScannerSource;
                use crate::fit::reference::ReferenceSettings;
                let pool = super::jobs::background_pool("demo-fit")?;
                let settings = ReferenceSettings::default();
                for (k, (id, dir)) in todo.iter().enumerate() {
                    let m = Material::load(dir, LoadOptions::default(), &mut |_| !h.cancelled())
                        .map_err(|e| e.to_string())?;
                    let src = ScannerSource::new(&m);
                    let out = prepare_own_fit(&m.files.fit_dir("reference"))?;
                    pool.install(|| {
                        crate::fit::run::fit_and_write(
                            dir,
                            &src,
                            None,
                            &settings,
                            out,
                            &|p| {
                                h.progress(
                                    (k as f32 + p.done as f32 / p.total.max(1) as f32) / n as f32,
                                    format!("{id} ({} of {n})", k + 1),
                                )
                            },
                            &|_| {},
                        )
                    })
                    .map_err(job_error)?;
                }
                Ok(())
            },
        ));
    }

    /// Lists every material's fits again; reloads the shown one if its changed.
    fn refresh_fit_lists(&mut self, ctx: &egui::Context) {
        let mut reload = None;
        for (k, m) in self.materials.iter_mut().enumerate() {
            let fits = list_fits(&m.dir);
            if fits != m.fits {
                m.fits = fits;
                if self.selected == Some(k) {
                    reload = Some(k);
                }
            }
        }
        if let Some(k) = reload {
            self.reload(ctx, k);
        }
    }

    /// Opens folders: lists their materials and selects the first.
    pub fn open(&mut self, ctx: &egui::Context, paths: Vec<PathBuf>) {
        self.path_text = paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" ");
        match list_entries(&paths) {
            Ok(list) => {
                if let Some(file) = &self.recent_file
                    && paths.iter().all(|p| p != &demo::demo_dir())
                {
                    self.recent.push(&paths);
                    // Remembering is a convenience: a read-only data folder is no error.
                    let _ = self.recent.save(file);
                }
                self.fit_failures.clear();
                self.materials = list;
                self.list_error = None;
                self.generation_of_list += 1;
                let demo = paths.len() == 1 && paths[0] == demo::demo_dir();
                self.sources = paths;
                self.selected = None;
                self.reset_set_view();
                if !self.materials.is_empty() {
                    self.select(ctx, 0);
                }
                if demo {
                    self.start_demo_fits(ctx);
                }
            }
            Err(e) => self.list_error = Some(e),
        }
    }

    /// Starts the reference fit of the loaded material on a worker thread; the
    /// result is written to `fits/reference` and the material reloaded.
    pub fn start_reference_fit(&mut self, ctx: &egui::Context) {
        let (Some(index), Some(loaded)) = (self.selected, &self.loaded) else {
            return;
        };
        if self.fit_job.is_some() {
            return;
        }
        self.fit_error = None;
        let material = loaded.material.clone();
        let out = material.files.fit_dir("reference");
        let id = self.materials[index].id.clone();
        // One slot per tile: the channel is bounded and a worker never blocks.
        let tiles = material.width.div_ceil(crate::fit::reference::FIT_TILE)
            * material.height.div_ceil(crate::fit::reference::FIT_TILE);
        let (tile_tx, tile_rx) = std::sync::mpsc::sync_channel(tiles.max(1));
        self.fit_tiles = Some(tile_rx);
        let mut partial = SvbrdfMaps::unfitted(
            material.width,
            material.height,
            material.info.size_mm.0,
            material.info.size_mm.1,
        );
        partial.height_map_mm = material.xyz_mm.iter().map(|p| p.z).collect();
        self.partial = Some((self.generation, Arc::new(partial)));
        let repaint = ctx.clone();
        let job = Job::spawn(
            ctx,
            "reference-fit",
            format!("Reference fit of {id}"),
            self.generation,
            move |h| {
                use crate::fit::observations::ScannerSource;
                use crate::fit::reference::ReferenceSettings;
                let settings = ReferenceSettings::default();
                let source = ScannerSource::new(&material);
                let prepared = prepare_own_fit(&out)?;
                crate::fit::run::fit_and_write(
                    &material.files.dir,
                    &source,
                    None,
                    &settings,
                    prepared,
                    &|p| {
                        h.progress(
                            p.done as f32 / p.total.max(1) as f32,
                            format!("{} / {} pixels", p.done, p.total),
                        )
                    },
                    &|t| {
                        let _ = tile_tx.try_send(t.clone());
                        repaint.request_repaint();
                    },
                )
                .map_err(job_error)?;
                Ok(out)
            },
        );
        self.fit_job = Some((index, std::time::Instant::now(), job));
    }

    /// Starts the learned fit (the shipped patch model) of the loaded material on
    /// a worker thread; the result is written to `fits/learned` (with
    /// `network_only`: the network's own maps, to `fits/learned-network`) and
    /// the material reloaded.
    pub fn start_learned_fit(&mut self, ctx: &egui::Context, network_only: bool) {
        let (Some(index), Some(loaded)) = (self.selected, &self.loaded) else {
            return;
        };
        if self.learned_job.is_some() {
            return;
        }
        self.learned_error = None;
        let material = loaded.material.clone();
        let out = material.files.fit_dir(if network_only {
            crate::learned::NETWORK_FIT
        } else {
            "learned"
        });
        let id = self.materials[index].id.clone();
        let what = if network_only {
            "Network-only fit"
        } else {
            "Learned fit"
        };
        let job = Job::spawn(
            ctx,
            "learned-fit",
            format!("{what} of {id}"),
            self.generation,
            move |h| {
                crate::learned::write_learned_fit(&material, &out, network_only, &|d, n| {
                    h.progress(d as f32 / n.max(1) as f32, format!("{d} / {n}"))
                })
                .map(|()| out)
            },
        );
        self.learned_job = Some((index, job));
    }

    /// True while a learned fit runs.
    #[must_use]
    pub fn learned_fitting(&self) -> bool {
        self.learned_job.is_some()
    }

    /// True while a reference fit runs.
    #[must_use]
    pub fn fitting(&self) -> bool {
        self.fit_job.is_some()
    }

    /// Selects material `index` and loads it in the background.
    pub fn select(&mut self, ctx: &egui::Context, index: usize) {
        if self.selected == Some(index) && (self.loaded.is_some() || self.load_job.is_some()) {
            return;
        }
        self.reload(ctx, index);
    }

    /// Loads material `index` (again) in the background.
    pub fn reload(&mut self, ctx: &egui::Context, index: usize) {
        self.selected = Some(index);
        self.generation += 1;
        self.loaded = None;
        self.load_error = None;
        self.fits_version += 1;
        self.numbers = None;
        self.meas_cache = None;
        if let Some(j) = self.numbers_job.take() {
            j.cancel();
        }
        if let Some(j) = self.load_job.take() {
            j.cancel();
        }
        let e = self.materials[index].clone();
        self.load_job = Some(Job::spawn(
            ctx,
            "material-loader",
            format!("Loading {}", e.id),
            self.generation,
            move |h| {
                let material = Material::load(&e.dir, LoadOptions::default(), &mut |f| {
                    h.progress(f, "reading measurements")
                })
                .map_err(|err| err.to_string())?;
                let fits = e
                    .fits
                    .iter()
                    .map(|name| {
                        let r =
                            crate::io::fits::read_any_fit(&crate::io::fits::fit_path(&e.dir, name))
                                .map_err(|err| err.to_string())
                                .and_then(|m| {
                                    if (m.width, m.height) == (material.width, material.height) {
                                        Ok(Arc::new(m))
                                    } else {
                                        Err(format!(
                                            "fit {name} is {} x {}, the material {} x {}",
                                            m.width, m.height, material.width, material.height
                                        ))
                                    }
                                });
                        (name.clone(), r)
                    })
                    .collect();
                Ok(Loaded {
                    observations: Arc::new(rerender::observations(&material)),
                    material: Arc::new(material),
                    fits,
                })
            },
        ));
    }

    /// The number of point-lit observations of the loaded material.
    #[must_use]
    pub fn observation_count(&self) -> usize {
        self.loaded
            .as_ref()
            .map_or(0, |l| l.material.pan.images() + l.material.poly.images())
    }

    /// True while any job runs.
    #[must_use]
    pub fn busy(&self) -> bool {
        self.demo_job.is_some()
            || self.load_job.is_some()
            || self.numbers_job.is_some()
            || self.demo_fits_job.is_some()
            || self.set_job().is_some()
            || self.maps_job.is_some()
            || self.fit_job.is_some()
            || self.learned_job.is_some()
    }

    /// The titles of the panels drawn in the last frame.
    #[must_use]
    pub fn panel_titles(&self) -> Vec<String> {
        self.panels.iter().map(|p| p.title.clone()).collect()
    }

    fn drain_tiles(&mut self) {
        let Some(rx) = &self.fit_tiles else { return };
        let Some((_, maps)) = &mut self.partial else {
            return;
        };
        let maps = Arc::make_mut(maps);
        let mut any = false;
        while let Ok(t) = rx.try_recv() {
            any = true;
            t.apply_to(maps);
        }
        // Re-render the partial fit at most twice a second.
        if any && self.partial_shown.elapsed().as_secs_f32() > 0.5 {
            self.fits_version += 1;
            self.partial_shown = std::time::Instant::now();
        }
    }

    fn note_failure(&mut self, index: usize, fit: &str, error: Option<String>) {
        self.fit_failures
            .retain(|(k, f, _)| !(*k == index && f == fit));
        if let Some(e) = error {
            self.fit_failures.push((index, fit.to_string(), e));
        }
    }

    /// Caches test-set evaluations in `dir` (the real window; tests leave it
    /// unset).
    #[must_use]
    pub fn with_cache_dir(mut self, dir: PathBuf) -> Self {
        self.set.cache_dir = Some(dir);
        self
    }

    /// Remembers opened sets in `file` (the real window; tests leave it unset)
    /// and reads those remembered before.
    #[must_use]
    pub fn with_recent_file(mut self, file: PathBuf) -> Self {
        self.recent = super::recent::Recent::load(&file);
        if !self.sources.is_empty() && self.sources.iter().all(|p| p != &demo::demo_dir()) {
            self.recent.push(&self.sources);
            let _ = self.recent.save(&file);
        }
        self.recent_file = Some(file);
        self
    }

    /// A fit job of material `index` ended: on success its fits are listed
    /// again and the material reloaded if shown. Returns the error to show
    /// (none for success or cancel).
    fn fit_finished(
        &mut self,
        ctx: &egui::Context,
        index: usize,
        result: Result<PathBuf, String>,
    ) -> Option<String> {
        match result {
            Ok(_) => {
                let dir = self.materials[index].dir.clone();
                self.materials[index].fits = list_fits(&dir);
                if self.selected == Some(index) {
                    self.reload(ctx, index);
                }
                None
            }
            // A cancelled fit is no error.
            Err(e) if e == "cancelled" => None,
            Err(e) => Some(e),
        }
    }

    fn poll_jobs(&mut self, ctx: &egui::Context) {
        self.drain_tiles();
        if let Some(j) = &mut self.demo_fits_job {
            let done = j.poll();
            if j.status != self.demo_fits_status || done.is_some() {
                // A material finished (or the job ended): show its new fit.
                self.demo_fits_status = j.status.clone();
                if let Some(Err(e)) = &done
                    && e != "cancelled"
                {
                    self.list_error = Some(format!("Reference fits of the demo set: {e}"));
                }
                if done.is_some() {
                    self.demo_fits_job = None;
                }
                self.refresh_fit_lists(ctx);
            }
        }
        if let Some((index, j)) = &mut self.learned_job
            && let Some(r) = j.poll()
        {
            let index = *index;
            self.learned_job = None;
            self.learned_error = self.fit_finished(ctx, index, r);
            self.note_failure(index, "learned", self.learned_error.clone());
        }
        if let Some((index, _, j)) = &mut self.fit_job
            && let Some(r) = j.poll()
        {
            let index = *index;
            self.fit_job = None;
            self.fit_tiles = None;
            self.partial = None;
            self.fit_error = self.fit_finished(ctx, index, r);
            self.note_failure(index, "reference", self.fit_error.clone());
        }
        if let Some(j) = &mut self.demo_job
            && let Some(r) = j.poll()
        {
            self.demo_job = None;
            match r {
                Ok(dir) => self.open(ctx, vec![dir]),
                Err(e) => self.list_error = Some(format!("Could not create the demo set: {e}")),
            }
        }
        if let Some(j) = &mut self.load_job
            && let Some(r) = j.poll()
        {
            let current = j.generation == self.generation;
            self.load_job = None;
            if current {
                match r {
                    Ok(l) => {
                        self.observation = self.observation.min(
                            (l.material.pan.images() + l.material.poly.images()).saturating_sub(1),
                        );
                        self.loaded = Some(l);
                    }
                    Err(e) => self.load_error = Some(e),
                }
            }
        }
        if let Some(j) = &mut self.numbers_job
            && let Some(r) = j.poll()
        {
            let current = j.generation == self.generation;
            self.numbers_job = None;
            if current {
                self.numbers = Some(r.unwrap_or_else(|e| MaterialNumbers {
                    reference: String::new(),
                    rows: Vec::new(),
                    observations: 0,
                    note: format!("Not computed ({e}); reopen the material to try again."),
                }));
            }
        }
        if let Some(j) = &mut self.maps_job
            && let Some(r) = j.poll()
        {
            let current = j.generation == self.fits_version;
            self.maps_job = None;
            if current && let Ok(images) = r {
                let tex = |name: String, img: egui::ColorImage| {
                    ctx.load_texture(name, img, egui::TextureOptions::NEAREST)
                };
                self.maps_textures = images
                    .into_iter()
                    .map(|(kind, per_fit, diff)| {
                        let per_fit = per_fit
                            .into_iter()
                            .enumerate()
                            .map(|(k, img)| tex(format!("map-{kind:?}-{k}"), img))
                            .collect();
                        let diff =
                            diff.map(|(img, mean)| (tex(format!("map-{kind:?}-diff"), img), mean));
                        (kind, per_fit, diff)
                    })
                    .collect();
            }
        }
    }

    fn list_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Materials");
        if let Some(e) = &self.list_error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        if self.demo_job.is_some() {
            ui.label("Creating the demo set...");
        }
        let mut clicked = None;
        egui::ScrollArea::vertical().show(ui, |ui| {
            for (k, m) in self.materials.iter().enumerate() {
                let text = format!("{}  {}", m.id, m.name);
                if ui
                    .selectable_label(self.selected == Some(k), text)
                    .clicked()
                {
                    clicked = Some(k);
                }
                let fits = if m.fits.is_empty() {
                    "no fits".to_string()
                } else {
                    format!("fits: {}", m.fits.join(", "))
                };
                ui.small(fits);
                if let Some((_, _, j)) = self.fit_job.as_ref().filter(|(i, _, _)| *i == k) {
                    ui.add(
                        egui::ProgressBar::new(j.progress)
                            .desired_height(8.0)
                            .text(format!("reference fitting {:.0} %", 100.0 * j.progress)),
                    );
                }
                if let Some((_, j)) = self.learned_job.as_ref().filter(|(i, _)| *i == k) {
                    ui.add(
                        egui::ProgressBar::new(j.progress)
                            .desired_height(8.0)
                            .text(format!("learned fitting {:.0} %", 100.0 * j.progress)),
                    );
                }
                for (_, fit, e) in self.fit_failures.iter().filter(|(i, _, _)| *i == k) {
                    ui.colored_label(ui.visuals().error_fg_color, format!("{fit} failed: {e}"))
                        .on_hover_text(e);
                }
            }
        });
        if let Some(k) = clicked {
            self.select(ui.ctx(), k);
        }
    }

    fn material_ui(&mut self, ui: &mut egui::Ui, rs: Option<&eframe::egui_wgpu::RenderState>) {
        if let Some(e) = &self.load_error {
            ui.colored_label(ui.visuals().error_fg_color, format!("Could not load: {e}"));
            return;
        }
        let Some(loaded) = &self.loaded else {
            if self.load_job.is_some() {
                ui.spinner();
            } else if self.materials.is_empty() && self.demo_job.is_none() {
                ui.label("Open a material or test-set folder.");
            }
            return;
        };
        let m = &loaded.material;
        ui.horizontal_wrapped(|ui| {
            ui.strong(&m.info.name);
            ui.label(format!(
                "{} x {} px, {:.1} x {:.1} mm, {} pan + {} poly images",
                m.width,
                m.height,
                m.info.size_mm.0,
                m.info.size_mm.1,
                m.pan.images(),
                m.poly_names.len()
            ));
        });
        for (name, r) in &loaded.fits {
            if let Err(e) = r {
                ui.colored_label(ui.visuals().error_fg_color, format!("fit {name}: {e}"));
            }
        }
        let has_reference = loaded
            .fits
            .iter()
            .any(|(n, r)| n == "reference" && r.is_ok());
        let mut start_fit = false;
        ui.horizontal(|ui| {
            let label = if has_reference { "Refit reference" } else { "Fit reference" };
            start_fit = ui.add_enabled(self.fit_job.is_none(), egui::Button::new(label)).on_hover_text("Run the classical per-pixel optimiser in the background and save it as fits/reference").clicked();
            if let Some(e) = &self.fit_error {
                ui.colored_label(ui.visuals().error_fg_color, format!("Reference fit failed: {e}"));
            }
        });
        let has_learned = loaded.fits.iter().any(|(n, r)| n == "learned" && r.is_ok());
        let has_network = loaded
            .fits
            .iter()
            .any(|(n, r)| n == crate::learned::NETWORK_FIT && r.is_ok());
        let mut start_learned = None;
        ui.horizontal(|ui| {
            let label = if has_learned { "Refit learned" } else { "Fit learned" };
            if ui
                .add_enabled(self.learned_job.is_none(), egui::Button::new(label))
                .on_hover_text("Run the shipped patch network in the background, refine its prediction for the measurements (lobe search, a few LM iterations, albedo solve; seconds) and save it as fits/learned (OURS)")
                .clicked()
            {
                start_learned = Some(false);
            }
            let label = if has_network { "Refit network only" } else { "Fit network only" };
            if ui
                .add_enabled(self.learned_job.is_none(), egui::Button::new(label))
                .on_hover_text("The shipped patch network's own maps, without the refinement, saved as fits/learned-network and shown as OURS (network): where the network alone fails")
                .clicked()
            {
                start_learned = Some(true);
            }
            if let Some(e) = &self.learned_error {
                ui.colored_label(ui.visuals().error_fg_color, format!("Learned fit failed: {e}"));
            }
        });
        if start_fit {
            self.start_reference_fit(ui.ctx());
        }
        if let Some(network_only) = start_learned {
            self.start_learned_fit(ui.ctx(), network_only);
        }
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.tab, Tab::Compare, "Compare");
            ui.selectable_value(&mut self.tab, Tab::Errors, "Errors");
            ui.selectable_value(&mut self.tab, Tab::Maps, "Maps");
        });
        ui.separator();
        match self.tab {
            Tab::Compare | Tab::Errors => self.panels_ui(ui, rs),
            Tab::Maps => {
                self.panels.clear();
                self.maps_ui(ui);
            }
        }
    }

    fn status_ui(&mut self, ui: &mut egui::Ui) {
        /// One job in the status bar: label, progress with status and ETA,
        /// cancel. Returns true when cancel was clicked.
        fn row<T: Send + 'static>(ui: &mut egui::Ui, j: &Job<T>, id: &str) -> bool {
            ui.label(&j.label);
            let eta = j.eta();
            let text = match (j.status.is_empty(), eta.is_empty()) {
                (true, true) => format!("{:.0} %", 100.0 * j.progress),
                (true, false) => format!("{:.0} %, {eta}", 100.0 * j.progress),
                (false, true) => j.status.clone(),
                (false, false) => format!("{}, {eta}", j.status),
            };
            ui.add(
                egui::ProgressBar::new(j.progress)
                    .desired_width(200.0)
                    .text(text),
            );
            let label = if id == "fit" { "Cancel fit" } else { "Cancel" };
            ui.push_id(id, |ui| ui.button(label).clicked()).inner
        }
        ui.horizontal(|ui| {
            if let Some(j) = &self.demo_job
                && row(ui, j, "demo")
            {
                j.cancel();
            }
            if let Some(j) = &self.load_job
                && row(ui, j, "load")
            {
                j.cancel();
            }
            if let Some((_, _, j)) = &self.fit_job
                && row(ui, j, "fit")
            {
                j.cancel();
            }
            if let Some((_, j)) = &self.learned_job
                && row(ui, j, "learned")
            {
                j.cancel();
            }
            if let Some(j) = &self.demo_fits_job
                && row(ui, j, "demo fits")
            {
                j.cancel();
            }
            if let Some(j) = self.set_job()
                && row(ui, j, "set")
            {
                j.cancel();
            }
            if let Some(j) = &self.numbers_job
                && row(ui, j, "numbers")
            {
                j.cancel();
            }
            if let Some(j) = &self.maps_job
                && row(ui, j, "maps")
            {
                j.cancel();
            }
            if !self.busy() {
                ui.label("Ready");
            }
        });
    }

    /// Folders dropped onto the window open as a set.
    fn open_dropped(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .filter(|p| !p.as_os_str().is_empty())
                .collect()
        });
        if !dropped.is_empty() {
            self.open(ctx, dropped);
        }
    }

    fn open_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label("Folder");
            let edit = ui.add(
                egui::TextEdit::singleline(&mut self.path_text)
                    .desired_width(ui.available_width() - 270.0)
                    .hint_text("material or test-set folder"),
            );
            let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            let mut chosen = None;
            ui.add_enabled_ui(!self.recent.sets.is_empty(), |ui| {
                ui.menu_button("Recent", |ui| {
                    for set in &self.recent.sets {
                        let label = set
                            .iter()
                            .map(|p| p.display().to_string())
                            .collect::<Vec<_>>()
                            .join(" ");
                        if ui.button(label).clicked() {
                            chosen = Some(set.clone());
                        }
                    }
                });
            });
            if ui
                .button("Demo")
                .on_hover_text("The built-in simulated demo set")
                .clicked()
            {
                self.open_demo(ui.ctx());
            }
            let browse = ui
                .add_enabled(self.dialog.is_none(), egui::Button::new("Browse…"))
                .on_hover_text("Choose folders with the desktop's dialog (xdg portal); where none is available, type the path instead");
            if browse.clicked() {
                let (tx, rx) = std::sync::mpsc::sync_channel(1);
                let ctx = ui.ctx().clone();
                let spawned = std::thread::Builder::new()
                    .name("file-dialog".into())
                    .spawn(move || {
                        let picked = rfd::FileDialog::new()
                            .set_title("Open material, test-set or maps folders")
                            .pick_folders();
                        let _ = tx.send(picked);
                        ctx.request_repaint();
                    });
                if spawned.is_ok() {
                    self.dialog = Some(rx);
                }
            }
            if let Some(rx) = &self.dialog {
                match rx.try_recv() {
                    Ok(picked) => {
                        self.dialog = None;
                        if let Some(paths) = picked.filter(|p| !p.is_empty()) {
                            chosen = Some(paths);
                        }
                    }
                    Err(std::sync::mpsc::TryRecvError::Disconnected) => self.dialog = None,
                    Err(std::sync::mpsc::TryRecvError::Empty) => {}
                }
            }
            if let Some(paths) = chosen {
                self.open(ui.ctx(), paths);
            }
            if ui.button("Open").clicked() || enter {
                let paths: Vec<PathBuf> = self
                    .path_text
                    .split_whitespace()
                    .map(PathBuf::from)
                    .collect();
                if !paths.is_empty() {
                    self.open(ui.ctx(), paths);
                }
            }
        });
    }
}

impl InspectorApp {
    /// With `SVBRDF_INSPECTOR_FRAME_LOG=FILE`, appends one line per frame:
    /// seconds since start, the time since the previous frame and the CPU time
    /// of the previous frame's UI code (ms), and whether a job runs. For
    /// measuring interactivity while background work runs.
    fn log_frame(&mut self, ctx: &egui::Context, frame: &eframe::Frame) {
        use std::io::Write as _;
        static START: std::sync::OnceLock<(
            std::time::Instant,
            Option<std::sync::Mutex<std::fs::File>>,
        )> = std::sync::OnceLock::new();
        let (start, file) = START.get_or_init(|| {
            let file = std::env::var_os("SVBRDF_INSPECTOR_FRAME_LOG")
                .and_then(|p| std::fs::File::create(p).ok())
                .map(std::sync::Mutex::new);
            (std::time::Instant::now(), file)
        });
        if let Some(f) = file
            && let Ok(mut f) = f.lock()
        {
            let dt = frame.info().cpu_usage.unwrap_or(0.0);
            let _ = writeln!(
                f,
                "{:.3} {:.1} {}",
                start.elapsed().as_secs_f64(),
                1000.0 * dt,
                u8::from(self.busy())
            );
            // Measuring: draw continuously, so the gaps are the frame times.
            ctx.request_repaint();
        }
    }
}

/// A window job's error as it shows it ("cancelled" is not shown).
fn job_error(e: crate::io::error::FormatError) -> String {
    match e {
        crate::io::error::FormatError::Cancelled { .. } => "cancelled".to_string(),
        other => other.to_string(),
    }
}

/// Checks and locks a fit folder the window writes (ours may be replaced).
fn prepare_own_fit(out: &Path) -> Result<crate::io::output::Prepared, String> {
    crate::io::output::prepare(
        out,
        crate::io::output::OutputKind::MapsFolder,
        &crate::io::output::OutputOptions::replace_own(),
    )
    .map_err(|e| e.to_string())
}

#[must_use]
/// The names of the point-lit observations, in panel order.
pub fn observation_names(m: &Material) -> Vec<String> {
    rerender::observations(m)
        .into_iter()
        .map(|o| o.name.to_string())
        .collect()
}

impl eframe::App for InspectorApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.log_frame(&ctx, frame);
        self.poll_jobs(&ctx);
        self.apply_pending(&ctx);
        self.open_dropped(&ctx);
        let rs = frame.wgpu_render_state().cloned();
        egui::Panel::top("open").show(ui, |ui| self.open_ui(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_ui(ui));
        egui::Panel::left("materials")
            .default_size(260.0)
            .show(ui, |ui| self.list_ui(ui));
        egui::CentralPanel::default().show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.selectable_value(&mut self.mode, Mode::Material, "Material");
                ui.selectable_value(&mut self.mode, Mode::Set, "Test set");
            });
            ui.separator();
            match self.mode {
                Mode::Material => self.material_ui(ui, rs.as_ref()),
                Mode::Set => {
                    self.panels.clear();
                    self.set_ui(ui);
                }
            }
        });
    }
}
