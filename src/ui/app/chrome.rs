//! The window around the views: the material list, the status line, opening
//! folders (dialog, typed path, drag and drop) and the frame log.

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::ui::jobs::RunningJob;

impl InspectorApp {
    /// Every background job now running, each with its status-bar id: the
    /// one registry that `busy()`, the status bar and its Cancel buttons go
    /// through (a new job is one line here).
    #[must_use]
    pub fn running_jobs(&self) -> Vec<(&'static str, &dyn crate::ui::jobs::RunningJob)> {
        use crate::ui::jobs::RunningJob;
        fn one<'a, T: Send + 'static>(
            id: &'static str,
            j: Option<&'a Job<T>>,
        ) -> Option<(&'static str, &'a dyn RunningJob)> {
            j.map(|j| (id, j as &dyn RunningJob))
        }
        [
            one("list", self.list_job.as_ref().map(|(_, j)| j)),
            one("load", self.load_job.as_ref()),
        ]
        .into_iter()
        .flatten()
        .chain(self.demo.jobs())
        .chain(self.fit_jobs.jobs())
        .chain(self.set.jobs())
        .chain(self.view.jobs())
        .collect()
    }

    pub(super) fn list_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Materials");
        if let Some(e) = &self.list_error {
            ui.colored_label(ui.visuals().error_fg_color, e);
        }
        if self.demo.job.is_some() {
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
                for (what, progress) in self.fit_jobs.progress_of(k) {
                    ui.add(
                        egui::ProgressBar::new(progress)
                            .desired_height(8.0)
                            .text(format!("{what} {:.0} %", 100.0 * progress)),
                    );
                }
                for (fit, e) in self.fit_jobs.failures_of(k) {
                    ui.colored_label(ui.visuals().error_fg_color, format!("{fit} failed: {e}"))
                        .on_hover_text(e);
                }
            }
        });
        if let Some(k) = clicked {
            self.select(ui.ctx(), k);
        }
    }

    pub(super) fn status_ui(&mut self, ui: &mut egui::Ui) {
        /// One job in the status bar: label, progress with status and ETA,
        /// cancel. Returns true when cancel was clicked.
        fn row(ui: &mut egui::Ui, j: &dyn RunningJob, id: &str) -> bool {
            ui.label(j.label());
            let eta = j.time_left();
            let (status, progress) = (j.status_text(), j.fraction());
            let text = match (status.is_empty(), eta.is_empty()) {
                (true, true) => format!("{:.0} %", 100.0 * progress),
                (true, false) => format!("{:.0} %, {eta}", 100.0 * progress),
                (false, true) => status.to_string(),
                (false, false) => format!("{status}, {eta}"),
            };
            // The text stays inside its bar: cut to what fits, whole on hover.
            let width = 240.0;
            let fits = (width / 7.0) as usize;
            let shown = if text.chars().count() > fits {
                let cut: String = text.chars().take(fits.saturating_sub(1)).collect();
                format!("{cut}…")
            } else {
                text.clone()
            };
            ui.add(
                egui::ProgressBar::new(progress)
                    .desired_width(width)
                    .text(shown),
            )
            .on_hover_text(text);
            let label = if id == "fit" { "Cancel fit" } else { "Cancel" };
            ui.push_id(id, |ui| ui.button(label).clicked()).inner
        }
        ui.horizontal(|ui| {
            let jobs = self.running_jobs();
            for (id, j) in &jobs {
                if row(ui, *j, id) {
                    j.stop();
                }
            }
            if jobs.is_empty() {
                ui.label("Ready");
            }
        });
    }

    /// Folders dropped onto the window open as a set.
    pub(super) fn open_dropped(&mut self, ctx: &egui::Context) {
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

    pub(super) fn open_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label("Folder");
            let edit = ui.add(
                egui::TextEdit::singleline(&mut self.path_text)
                    .desired_width(ui.available_width() - 300.0)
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
            if ui
                .button("?")
                .on_hover_text("Every key and mouse gesture (key ?)")
                .clicked()
            {
                self.show_shortcuts = !self.show_shortcuts;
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
    /// seconds since start, the CPU time of the previous frame's UI code (ms),
    /// whether a job runs, the panels drawn in the previous frame, the
    /// observation shown and OURS (0 none, 1 the network's maps while the
    /// learned fit refines, 2 the learned fit). For measuring interactivity
    /// while background work runs, and the time to the first panels and to
    /// OURS.
    pub(super) fn log_frame(&mut self, ctx: &egui::Context, frame: &eframe::Frame) {
        use std::io::Write as _;
        static START_ON_DEMAND: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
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
            let titles = self.panel_titles();
            let ours = if titles.iter().any(|t| t == "OURS") {
                2
            } else {
                u8::from(titles.iter().any(|t| t.contains("refining")))
            };
            let _ = writeln!(
                f,
                "{:.3} {:.1} {} {} {} {ours}",
                start.elapsed().as_secs_f64(),
                1000.0 * dt,
                u8::from(self.busy()),
                self.view.panels.len(),
                self.view.observation
            );
            // Measuring: draw continuously, so the gaps are the frame times;
            // with SVBRDF_INSPECTOR_FRAME_LOG_ON_DEMAND=1 only when the window
            // would anyway (continuous drawing competes with background jobs
            // for the CPU where the GPU is a CPU rasteriser, lavapipe).
            if !*START_ON_DEMAND.get_or_init(|| {
                std::env::var_os("SVBRDF_INSPECTOR_FRAME_LOG_ON_DEMAND").is_some_and(|v| v == "1")
            }) {
                ctx.request_repaint();
            }
        }
    }
}
