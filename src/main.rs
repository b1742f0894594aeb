//! The `svbrdf-inspector` binary: the inspector window (default) and the
//! command-line tools (simulate, render, convert, export, fit, train, eval, batch, bench).

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "svbrdf-inspector",
    version,
    about = "Inspect measured and fitted SVBRDFs of material scans"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Open the inspector on material folders, test-set folders or maps folders.
    Open(cli::open::OpenArgs),
    /// Write a simulated test set in the scanner layout, with ground-truth fits.
    Simulate(cli::simulate::SimulateArgs),
    /// Re-render a fit under a measured observation or a free point light.
    Render(cli::render::RenderArgs),
    /// Convert a fit between a maps folder and an AxF file (either direction).
    Convert(cli::render::ConvertArgs),
    /// Export a fit for renderers: glTF 2.0, MaterialX or USD, with its conversion error and provenance.
    Export(cli::export::ExportArgs),
    /// Fit SVBRDF parameter maps to a material's measurements (or a directional-light capture).
    Fit(cli::fit::FitArgs),
    /// Train the learned fit's network on a set with label fits (simulated ground truth or reference fits).
    Train(cli::train::TrainArgs),
    /// Evaluate a test set: docs/metrics.md#mad-and-rmse's MAD, RMSE and parameter errors per material.
    Eval(cli::eval::EvalArgs),
    /// Fit a whole set, or one shard of it, resumably; or print the Slurm job array that does.
    Batch(cli::batch::BatchArgs),
    /// Measure simulation, loading and model speed; prints a table.
    Bench(cli::bench::BenchArgs),
}

/// Mesa's Vulkan drivers come with an implicit layer (device-select) that, at
/// every Vulkan instance's creation, asks a Wayland compositor which GPU shows
/// the desktop, and where there is no Wayland session (a server, a batch job,
/// ssh) prints "error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment." twice: an error line from a run that succeeds, on every
/// `fit --method learned`, `batch` and `train`, which probe for a GPU. Without
/// a session the layer has nothing to choose by (the compute jobs rank the
/// adapters themselves, `gpu::adapter_rank`), so it is switched off the way
/// Mesa documents, `NODEVICE_SELECT=1`, unless the user set it either way.
fn quiet_mesa_device_select() {
    let no_wayland_session = std::env::var_os("XDG_RUNTIME_DIR").is_none()
        && std::env::var_os("WAYLAND_DISPLAY").is_none();
    if no_wayland_session && std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: the first statement of `main`, before any thread exists;
        // setting a variable is unsound only while another thread reads the
        // environment.
        #[allow(unsafe_code)]
        unsafe {
            std::env::set_var("NODEVICE_SELECT", "1");
        }
    }
}

fn main() -> anyhow::Result<()> {
    quiet_mesa_device_select();
    match Cli::parse().command {
        None => svbrdf_inspector::ui::run(
            Vec::new(),
            svbrdf_inspector::ui::app::ViewOptions::default(),
        ),
        Some(Command::Open(a)) => cli::open::run(a),
        Some(Command::Simulate(a)) => cli::simulate::run(a),
        Some(Command::Render(a)) => cli::render::run_render(&a),
        Some(Command::Convert(a)) => cli::render::run_convert(a),
        Some(Command::Export(a)) => cli::export::run(a),
        Some(Command::Fit(a)) => cli::fit::run(a),
        Some(Command::Train(a)) => cli::train::run(a),
        Some(Command::Eval(a)) => cli::eval::run(a),
        Some(Command::Batch(a)) => cli::batch::run(a),
        Some(Command::Bench(a)) => cli::bench::run(a),
    }
}
