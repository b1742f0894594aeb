//! The eframe application. Reads what the workers produce and sends them work;
//! never blocks on files or computation.

pub mod app;
pub mod compare;
pub mod folder_dialog;
pub mod jobs;
pub mod maps_view;
pub mod panel_callback;
pub mod probe;
pub mod recent;

use std::path::PathBuf;

/// Opens the inspector window on `paths` (the demo set when empty) in the
/// state `view` names.
pub fn run(paths: Vec<PathBuf>, view: app::ViewOptions) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        renderer: eframe::Renderer::Wgpu,
        viewport: egui::ViewportBuilder::default()
            .with_title("svbrdf-inspector")
            .with_inner_size([1280.0, 800.0]),
        ..Default::default()
    };
    eframe::run_native(
        "svbrdf-inspector",
        options,
        Box::new(move |cc| {
            Ok(Box::new(
                app::InspectorApp::new(&cc.egui_ctx, paths)
                    .with_view(view)
                    .with_recent_file(crate::demo::data_dir().join("recent.json"))
                    .with_cache_dir(crate::demo::data_dir().join("cache/metrics")),
            ))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}
