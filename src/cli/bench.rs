//! `bench`: the measurements table.

#[allow(clippy::wildcard_imports)]
use super::*;

#[derive(clap::Args)]
#[allow(clippy::struct_excessive_bools)]
pub(crate) struct BenchArgs {
    /// Also load a simulated 1306 x 1199 material with all 688 point-lit images (slow; needs ~4 GB disk).
    #[arg(long)]
    pub(crate) large: bool,
    /// Also time the reference fit at 128 x 128 and 512 x 512 (minutes).
    #[arg(long)]
    pub(crate) fit: bool,
    /// Only the GPU renderer's rows (frames per second of the compare view).
    #[arg(long)]
    pub(crate) gpu_only: bool,
    /// Only the cost of the reference fit's error bars (a 128 x 128 weave
    /// fitted four times with and four times without them, alternating).
    #[arg(long)]
    pub(crate) error_bars: bool,
    /// Folder for the benchmark's files (default: a temporary folder).
    #[arg(long)]
    pub(crate) dir: Option<PathBuf>,
}

pub(crate) fn run(a: BenchArgs) -> Result<()> {
    let BenchArgs {
        large,
        fit,
        gpu_only,
        error_bars,
        dir,
    } = a;
    if gpu_only {
        svbrdf_inspector::bench::print_table(&svbrdf_inspector::bench::gpu_only());
        return Ok(());
    }
    // A folder the user names is kept (the large material is reused);
    // a temporary one is removed.
    let (dir, temporary) = match dir {
        Some(d) => (d, false),
        None => (
            std::env::temp_dir().join(format!("svbrdf-bench-{}", std::process::id())),
            true,
        ),
    };
    let rows = if error_bars {
        svbrdf_inspector::bench::error_bars_only(&dir)?
    } else {
        svbrdf_inspector::bench::run(&dir, large, fit)?
    };
    svbrdf_inspector::bench::print_table(&rows);
    if temporary {
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}
