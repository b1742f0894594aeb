//! The inspector's main window: the materials of the open set on the left, the
//! selected material's measured image beside the fits re-rendered under the same
//! observation, and every running job in the status bar.

mod chrome;
mod demo_jobs;
mod entries;
mod fit_jobs;
mod fit_watch;
mod held_out;
mod material_view;
mod options;
mod polling;
mod set_view;
mod shortcuts;
mod view;

pub use entries::{Listing, MaterialEntry, list_entries};
pub use fit_jobs::FitJobs;
pub use material_view::MaterialView;

pub use set_view::{SetResult, SetState};
pub use shortcuts::SHORTCUTS;

pub use view::{fit_title, nearest_observation};

use super::jobs::Job;
use crate::demo;
use crate::io::fits::list_fits;
use crate::io::material_info::MaterialInfo;
use crate::io::ubofab::{LoadOptions, Material, MaterialFiles, is_material_dir, list_materials};
use crate::model::FitRole;
use crate::model::SvbrdfMaps;
use crate::rerender;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use options::{MaterialNumbers, Mode, PanelInfo, Source, Tab, ViewOptions, Wipe};

/// The measured image MEAS shows, as uploaded: for (material generation,
/// observation, as RGB), each pixel's three channels (a grey image in all
/// three; -1 where masked).
pub(super) type MeasCache = ((u64, usize, bool), Vec<[f32; 3]>);

/// A loaded material with its fits.
pub struct Loaded {
    /// The measurements.
    pub material: Arc<Material>,
    /// Its fits, in the order the entry lists them.
    pub fits: Vec<LoadedFit>,
    /// GPU packs of the fits read from disk, made on the loader's thread.
    pub packs: Vec<(Arc<SvbrdfMaps>, crate::gpu::FitPack)>,
    /// Its point-lit observations (geometry and name), listed once at load.
    pub observations: Arc<Vec<rerender::MeasuredImage>>,
}

/// One fit of the loaded material, as the loader read it.
pub struct LoadedFit {
    /// Its name (folder under `fits/`, or an AxF file's name).
    pub name: String,
    /// Its maps, or why they could not be read.
    pub maps: Result<Arc<SvbrdfMaps>, String>,
    /// When its file was written as it was read
    /// ([`crate::io::fits::fit_versions`]): a fits-only reload keeps the fits
    /// that did not change (the same `Arc`, which the GPU renderer does not
    /// upload again).
    pub version: Option<u64>,
    /// Per observation, whether this fit never saw it (`fit --hold-out`, read
    /// from `fit.json` by the loader); `None` where it held none out.
    pub held_out: Option<Vec<bool>>,
}

impl Loaded {
    /// The fits that could be read, by name.
    pub fn readable(&self) -> impl Iterator<Item = (&str, &Arc<SvbrdfMaps>)> {
        self.fits
            .iter()
            .filter_map(|f| f.maps.as_ref().ok().map(|m| (f.name.as_str(), m)))
    }

    /// Whether the fit called `name` could be read.
    #[must_use]
    pub fn has(&self, name: &str) -> bool {
        self.readable().any(|(n, _)| n == name)
    }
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

/// Reads the fits the entry lists; each must have the material's size.
/// The fits of `e` and the versions they were read at; a fit of `previous`
/// whose version is the same is kept as it is instead of being read again.
fn read_fits(
    e: &MaterialEntry,
    material: &Material,
    previous: &[(String, Arc<SvbrdfMaps>, u64)],
) -> (Vec<LoadedFit>, Vec<(Arc<SvbrdfMaps>, crate::gpu::FitPack)>) {
    let (w, h) = (material.width, material.height);
    let versions = crate::io::fits::fit_versions(&e.dir);
    let mut packs = Vec::new();
    let version = |name: &str| versions.iter().find(|(n, _)| n == name).map(|v| v.1);
    let fits = e
        .fits
        .iter()
        .map(|name| {
            let maps = previous
                .iter()
                .find(|(n, _, v)| n == name && Some(*v) == version(name))
                .map_or_else(
                    || read_fit_packed(e, name, (w, h), &mut packs),
                    |(_, m, _)| Ok(m.clone()),
                );
            LoadedFit {
                name: name.clone(),
                held_out: maps
                    .is_ok()
                    .then(|| held_out::mask(material, name))
                    .flatten(),
                maps,
                version: version(name),
            }
        })
        .collect();
    (fits, packs)
}

/// Reads a fit of `e`'s material of `w` x `h`, packing it for the GPU.
fn read_fit_packed(
    e: &MaterialEntry,
    name: &str,
    (w, h): (usize, usize),
    packs: &mut Vec<(Arc<SvbrdfMaps>, crate::gpu::FitPack)>,
) -> Result<Arc<SvbrdfMaps>, String> {
    crate::io::fits::read_any_fit(&crate::io::fits::fit_path(&e.dir, name))
        .map_err(|err| err.to_string())
        .and_then(|m| {
            if (m.width, m.height) == (w, h) {
                let m = Arc::new(m);
                packs.push((m.clone(), crate::gpu::FitPack::new(&m)));
                Ok(m)
            } else {
                Err(format!(
                    "fit {name} is {} x {}, the material {w} x {h}",
                    m.width, m.height
                ))
            }
        })
}

/// The application state.
pub struct InspectorApp {
    /// Folders the user opened (empty: the demo set).
    sources: Vec<PathBuf>,
    /// Materials listed on the left.
    materials: Vec<MaterialEntry>,
    /// An error to show instead of the list.
    list_error: Option<String>,
    /// Index into `materials`.
    selected: Option<usize>,
    /// The selected material, once loaded.
    loaded: Option<Loaded>,
    /// Error of the last load.
    load_error: Option<String>,
    /// What the material view shows.
    view: MaterialView,
    /// The path field's text.
    path_text: String,
    /// The shortcuts overlay is shown.
    show_shortcuts: bool,
    /// The built-in demo set and its jobs.
    demo: demo_jobs::DemoState,
    /// Material or test-set view.
    mode: Mode,
    /// The test-set view.
    set: SetState,
    /// Bumped whenever another list of materials is opened.
    generation_of_list: u64,
    /// The running fits and their results.
    fit_jobs: FitJobs,
    /// The folder dialog running on its own thread, if one is open.
    dialog: Option<std::sync::mpsc::Receiver<Option<Vec<PathBuf>>>>,
    /// Where recently opened sets are remembered (the real window only).
    recent_file: Option<PathBuf>,
    recent: super::recent::Recent,
    /// A pixel to probe once the material is loaded.
    pending_probe: Option<(usize, usize)>,
    /// The material to select once the set is listed.
    pending_material: usize,
    generation: u64,
    /// Bumped whenever the fits shown change (reload, partial fit tiles).
    fits_version: u64,
    load_job: Option<Job<Loaded>>,
    /// Listing the folders just opened (the paths, and the job).
    list_job: Option<(Vec<PathBuf>, Job<entries::Listing>)>,
}

impl InspectorApp {
    /// Creates the app on `paths`, or on the demo set (created in the background
    /// on first run) when `paths` is empty.
    #[must_use]
    pub fn new(ctx: &egui::Context, paths: Vec<PathBuf>) -> Self {
        Self::build(ctx, paths, None)
    }

    /// Creates the app on a demo set of `spec` at `dir` (made there in the
    /// background unless complete) instead of the user's.
    #[must_use]
    pub fn with_demo_at(ctx: &egui::Context, dir: PathBuf, spec: crate::sim::SetSpec) -> Self {
        Self::build(ctx, Vec::new(), Some((dir, spec)))
    }

    fn build(
        ctx: &egui::Context,
        paths: Vec<PathBuf>,
        demo_at: Option<(PathBuf, crate::sim::SetSpec)>,
    ) -> Self {
        let mut app = Self {
            sources: Vec::new(),
            view: MaterialView::default(),
            fit_jobs: FitJobs::default(),
            materials: Vec::new(),
            list_error: None,
            selected: None,
            loaded: None,
            load_error: None,
            path_text: String::new(),
            show_shortcuts: false,
            demo: demo_jobs::DemoState::new(demo::demo_dir(), demo::demo_spec()),
            mode: Mode::Material,
            set: SetState::default(),
            generation_of_list: 0,
            pending_probe: None,
            pending_material: 0,
            recent_file: None,
            dialog: None,
            recent: super::recent::Recent::default(),
            generation: 0,
            fits_version: 0,
            load_job: None,
            list_job: None,
        };
        if let Some((dir, spec)) = demo_at {
            app.demo.dir = dir;
            app.demo.spec = spec;
        }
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
        self.view.tab = v.tab;
        if v.set_view {
            self.mode = Mode::Set;
        }
        self.view.observation = v.observation;
        if let Some((theta, phi)) = v.free_light_deg {
            let mut light = self.view.last_free_light;
            light.theta = theta
                .to_radians()
                .clamp(0.0, super::compare::FreeLightState::MAX_THETA);
            light.phi = phi.to_radians();
            self.view.free_light = Some(light);
        }
        self.pending_probe = v.probe;
        self.pending_material = v.material;
        if let Some(r) = v.region {
            self.view.region.open(r, "");
        }
        self.view.perceptual.kind = v.perceptual;
        self.view.scroll_to_map = v.map;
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
            self.view.probe = super::probe::probe(&loaded.material, &slots, c, r);
        }
    }

    /// Selects material `index` and loads it in the background.
    pub fn select(&mut self, ctx: &egui::Context, index: usize) {
        if self.selected == Some(index) && (self.loaded.is_some() || self.load_job.is_some()) {
            return;
        }
        self.reload(ctx, index);
    }

    /// Loads material `index` (again) in the background. Where it is the
    /// material shown, only its fits are read again (a fit finished or another
    /// process wrote one): the measurements and the panels stay meanwhile.
    pub fn reload(&mut self, ctx: &egui::Context, index: usize) {
        let e = self.materials[index].clone();
        let shown = self
            .loaded
            .as_ref()
            .filter(|l| self.selected == Some(index) && l.material.files.dir == e.dir)
            .map(|l| {
                // The fits read before, with the versions they were read at.
                let previous: Vec<(String, Arc<SvbrdfMaps>, u64)> = l
                    .fits
                    .iter()
                    .filter_map(|f| {
                        Some((f.name.clone(), f.maps.as_ref().ok()?.clone(), f.version?))
                    })
                    .collect();
                (l.material.clone(), l.observations.clone(), previous)
            });
        self.selected = Some(index);
        self.load_error = None;
        self.view.numbers.clear();
        if let Some(j) = self.load_job.take() {
            j.cancel();
        }
        if let Some((material, observations, previous)) = shown {
            self.load_job = Some(Job::spawn(
                ctx,
                "fit-loader",
                format!("Reading the fits of {}", e.id),
                self.generation,
                move |_| {
                    // Packing the fits runs on a low-priority pool of its own.
                    let pool = super::jobs::background_pool("fit-loader")?;
                    let (fits, packs) = pool.install(|| read_fits(&e, &material, &previous));
                    Ok(Loaded {
                        material,
                        fits,
                        packs,
                        observations,
                    })
                },
            ));
            return;
        }
        self.generation += 1;
        self.loaded = None;
        self.fits_version += 1;
        self.view.meas_cache = None;
        self.view.pending_packs.clear();
        self.load_job = Some(Job::spawn(
            ctx,
            "material-loader",
            format!("Loading {}", e.id),
            self.generation,
            move |h| {
                // Decoding on a low-priority pool of its own, not rayon's
                // global pool, which the UI thread uses.
                let pool = super::jobs::background_pool("material-decode")?;
                let material = pool
                    .install(|| {
                        Material::load(&e.dir, LoadOptions::with_lls(), &mut |f| {
                            h.progress(f, "reading measurements")
                        })
                    })
                    .map_err(|err| err.to_string())?;
                let (fits, packs) = pool.install(|| read_fits(&e, &material, &[]));
                Ok(Loaded {
                    observations: Arc::new(rerender::all_images(&material)),
                    material: Arc::new(material),
                    fits,
                    packs,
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

    /// The materials listed on the left.
    #[must_use]
    pub fn materials(&self) -> &[MaterialEntry] {
        &self.materials
    }

    /// The selected material's index in the list.
    #[must_use]
    pub fn selected(&self) -> Option<usize> {
        self.selected
    }

    /// The selected material with its fits, once loaded.
    #[must_use]
    pub fn loaded(&self) -> Option<&Loaded> {
        self.loaded.as_ref()
    }

    /// Why the last load failed.
    #[must_use]
    pub fn load_error(&self) -> Option<&str> {
        self.load_error.as_deref()
    }

    /// What the material view shows.
    #[must_use]
    pub fn view(&self) -> &MaterialView {
        &self.view
    }

    /// The material or the test-set view.
    #[must_use]
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Whether the shortcuts overlay is shown.
    #[must_use]
    pub fn shortcuts_shown(&self) -> bool {
        self.show_shortcuts
    }

    /// Shows observation `k` of the loaded material, point-lit or LLS (as
    /// the chooser does).
    pub fn show_observation(&mut self, k: usize) {
        let count = self.loaded.as_ref().map_or(0, |l| l.observations.len());
        self.view.observation = k.min(count.saturating_sub(1));
    }

    /// True while any job runs.
    #[must_use]
    pub fn busy(&self) -> bool {
        !self.running_jobs().is_empty()
    }

    /// The errors tab's numbers of the material shown, once computed.
    #[must_use]
    pub fn material_numbers(&self) -> Option<&MaterialNumbers> {
        self.view.numbers.shown.as_ref()
    }

    /// The titles of the panels drawn in the last frame.
    #[must_use]
    pub fn panel_titles(&self) -> Vec<String> {
        self.view.panels.iter().map(|p| p.title.clone()).collect()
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
        if !self.sources.is_empty() && self.sources.iter().all(|p| p != &self.demo.dir) {
            self.recent.push(&self.sources);
            let _ = self.recent.save(&file);
        }
        self.recent_file = Some(file);
        self
    }

    fn material_ui(&mut self, ui: &mut egui::Ui, rs: Option<&eframe::egui_wgpu::RenderState>) {
        if let Some(e) = &self.load_error {
            ui.colored_label(ui.visuals().error_fg_color, format!("Could not load: {e}"));
            return;
        }
        let Some(loaded) = &self.loaded else {
            if self.load_job.is_some() {
                // No spinner: it repaints every frame, which on a CPU
                // rasteriser (lavapipe) takes the cores from the load; the
                // status bar shows its progress.
                ui.weak("Loading…");
            } else if self.materials.is_empty() && self.demo.job.is_none() {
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
        for f in &loaded.fits {
            if let Err(e) = &f.maps {
                ui.colored_label(ui.visuals().error_fg_color, format!("fit {}: {e}", f.name));
            }
        }
        match self.fit_jobs.controls_ui(ui, loaded) {
            Some(fit_jobs::FitRequest::Reference) => self.start_reference_fit(ui.ctx()),
            Some(fit_jobs::FitRequest::Learned { network_only }) => {
                self.start_learned_fit(ui.ctx(), network_only);
            }
            None => {}
        }
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.view.tab, Tab::Compare, "Compare");
            ui.selectable_value(&mut self.view.tab, Tab::Errors, "Errors");
            ui.selectable_value(&mut self.view.tab, Tab::Maps, "Maps");
        });
        ui.separator();
        match self.view.tab {
            Tab::Compare | Tab::Errors => {
                if let Some((view, cx)) = self.material_view() {
                    view.panels_ui(&cx, ui, rs);
                }
            }
            Tab::Maps => {
                self.view.panels.clear();
                if let Some((view, cx)) = self.material_view() {
                    view.maps_ui(&cx, ui);
                }
            }
        }
    }
}

impl eframe::App for InspectorApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        // Every file-system call of ours inside the frame is counted (none
        // may happen: the window never waits on the disk).
        let _frame = crate::io::ui_thread::frame();
        let ctx = ui.ctx().clone();
        self.log_frame(&ctx, frame);
        self.poll_jobs(&ctx);
        self.apply_pending(&ctx);
        self.open_dropped(&ctx);
        let rs = frame.wgpu_render_state().cloned();
        egui::Panel::top("open").show(ui, |ui| self.open_ui(ui));
        self.shortcuts_ui(&ctx);
        egui::Panel::bottom("status").show(ui, |ui| self.status_ui(ui));
        // Sized to the list it shows: a new list (listed on a worker, so the
        // first frames show none) lays the panel out afresh.
        egui::Panel::left(egui::Id::unique(("materials", self.generation_of_list)))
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
                    self.view.panels.clear();
                    self.set_ui(ui);
                }
            }
        });
    }
}
