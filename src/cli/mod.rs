//! The command line: one module per subcommand, each with its arguments (clap
//! `Args`) and a `run`; the shared helpers (progress, notes, argument
//! parsers) here. Part of the binary, not the library: it calls the library's
//! use cases and prints.

pub(crate) mod batch;
pub(crate) mod bench;
pub(crate) mod eval;
pub(crate) mod export;
pub(crate) mod fit;
pub(crate) mod open;
pub(crate) mod render;
pub(crate) mod simulate;
pub(crate) mod train;

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use svbrdf_inspector::io::exr_io::{self, ChannelSpec};
use svbrdf_inspector::io::fits::read_any_fit;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::model::Vec3;
use svbrdf_inspector::rerender::{self, MeasuredImage};
use svbrdf_inspector::sim::{ScanSettings, SetSpec, simulate_set};
use svbrdf_inspector::ui;

/// Says what reading a directional capture dropped or skipped.
fn report_capture(c: &svbrdf_inspector::io::directional::DirectionalCapture) {
    for w in &c.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(n) = c.clipped_note() {
        eprintln!("note: {n}");
    }
}

/// Prints what recovery of killed runs did (restored or removed leftovers).
/// The most worker threads `--threads` may ask for.
const MAX_THREADS: usize = 1024;

/// A worker pool of `threads` (all cores by default), `--threads` checked
/// against [`MAX_THREADS`] before any thread is made.
fn worker_pool(threads: Option<usize>, name: &'static str) -> Result<rayon::ThreadPool> {
    if let Some(n) = threads
        && !(1..=MAX_THREADS).contains(&n)
    {
        bail!("--threads {n}: expected 1 to {MAX_THREADS} (default: all cores)");
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .thread_name(move |i| format!("{name}-{i}"))
        .build()
        .with_context(|| format!("cannot start {} worker threads", threads.unwrap_or(0)))
}

fn print_notes(notes: &[String]) {
    for n in notes {
        eprintln!("note: {n}");
    }
}

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vec3::new(*x, *y, *z)),
        _ => Err(format!("expected X,Y,Z in mm, got {s:?}")),
    }
}

/// Progress on stderr, in order whatever thread reports it: on a terminal one
/// indicatif bar (with ETA) updated in place, in a log a plain line per 10 %.
/// Percentages only rise.
struct Progress {
    label: String,
    last: std::sync::atomic::AtomicI32,
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    fn new(label: impl Into<String>) -> Self {
        use std::io::IsTerminal;
        let label = label.into();
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::with_draw_target(
                Some(100),
                indicatif::ProgressDrawTarget::stderr(),
            );
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{prefix}: [{bar:24}] {pos:>3}% ETA {eta:>3} {wide_msg}",
            ) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar.set_prefix(label.clone());
            bar
        });
        Self {
            label,
            last: std::sync::atomic::AtomicI32::new(-1),
            bar,
        }
    }

    /// Prints a line of its own (above the bar on a terminal).
    fn line(&self, text: &str) {
        match &self.bar {
            Some(bar) => bar.suspend(|| eprintln!("{text}")),
            None => eprintln!("{text}"),
        }
    }

    /// Reports `pct` percent (and `detail`); a value at or below one already
    /// shown is dropped.
    fn update(&self, pct: i32, detail: &str) {
        let pct = pct.clamp(0, 100);
        let step = if self.bar.is_some() { 1 } else { 10 };
        let shown = pct / step * step;
        let before = self
            .last
            .fetch_max(shown, std::sync::atomic::Ordering::Relaxed);
        if shown <= before {
            return;
        }
        match &self.bar {
            Some(bar) => {
                bar.set_message(detail.trim().to_string());
                bar.set_position(u64::try_from(pct).unwrap_or(0));
                if pct == 100 {
                    bar.finish();
                }
            }
            None => eprintln!("{}: {shown:3}%{detail}", self.label),
        }
    }
}

fn progress_bar(label: &str) -> impl FnMut(usize, usize, f32) -> bool + '_ {
    let p = Progress::new(label);
    move |done, total, f| {
        let pct = if done >= total {
            100
        } else {
            (((done as f32 + f.clamp(0.0, 1.0)) / total.max(1) as f32) * 100.0) as i32
        };
        p.update(pct, &format!(" ({done}/{total})"));
        true
    }
}
