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

fn main() -> anyhow::Result<()> {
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
