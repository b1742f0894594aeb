//! The `bench` command: speed and memory of simulation, loading and the model,
//! printed as a table. Ratios are measured in one run, since a shared machine is
//! noisy; nothing here is asserted in tests.

use crate::io::exr_io;
use crate::io::ubofab::{LoadOptions, Material, MaterialFiles};
use crate::model::measurement::Surface;
use crate::model::{LocalFrame, Vec3, WardParams};
use crate::sim::{Family, ScanSettings, SetSpec, families, scanner, simulate_set};
use std::path::Path;
use std::time::Instant;

mod fit;
use fit::{fit_rows, learned_rows, uncertainty_rows};

/// One row of the table.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// What was measured.
    pub what: String,
    /// The number.
    pub value: f64,
    /// Its unit.
    pub unit: &'static str,
}

fn row(what: impl Into<String>, value: f64, unit: &'static str) -> Row {
    Row {
        what: what.into(),
        value,
        unit,
    }
}

/// Peak resident set size of this process in bytes (Linux), if known.
#[must_use]
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Current resident set size in bytes (Linux), if known.
#[must_use]
pub fn rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Resets the peak RSS counter (Linux: writing 5 to clear_refs), so the next
/// reading covers only what follows.
pub fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Model evaluations per second on one thread.
#[must_use]
pub fn model_evals_per_second() -> f64 {
    let s = Surface {
        brdf: WardParams {
            diffuse: [0.3, 0.2, 0.1],
            specular: [1.0; 3],
            f0: 0.05,
            sigma_x: 0.1,
            sigma_y: 0.3,
        },
        frame: LocalFrame::flat(Vec3::new(0.1, 0.05, 0.99).normalize(), 0.3),
    };
    let n = 4_000_000u32;
    let t = Instant::now();
    let mut acc = 0.0f32;
    for k in 0..n {
        let a = k as f32 * 1e-6;
        let l = Vec3::new(a.sin() * 0.6, 0.3, 0.74).normalize();
        let v = Vec3::new(-0.2, a.cos() * 0.5, 0.84).normalize();
        acc += s.grey_reflectance_factor(l, v, crate::model::measurement::LUMINANCE_WEIGHTS);
    }
    std::hint::black_box(acc);
    f64::from(n) / t.elapsed().as_secs_f64()
}

fn load_rows(dir: &Path, label: &str, rows: &mut Vec<Row>) -> crate::io::error::Result<()> {
    let files = MaterialFiles::find(dir)?;
    // Bare decode: every line of pan and poly, discarded.
    let t = Instant::now();
    for p in [&files.pan, &files.poly] {
        exr_io::read_part(p, 0, |_, line| {
            std::hint::black_box(line.samples.len());
            Ok(())
        })?;
    }
    let bare = t.elapsed().as_secs_f64();
    let before = rss_bytes().unwrap_or(0);
    reset_peak_rss();
    let t = Instant::now();
    let m = Material::load(dir, LoadOptions::default(), &mut |_| true)?;
    let load = t.elapsed().as_secs_f64();
    let peak = peak_rss_bytes().unwrap_or(0);
    rows.push(row(
        format!("{label}: bare EXR decode (pan + poly)"),
        bare,
        "s",
    ));
    rows.push(row(format!("{label}: load into f16 store"), load, "s"));
    rows.push(row(
        format!("{label}: load / bare decode"),
        load / bare,
        "x",
    ));
    rows.push(row(
        format!("{label}: images held"),
        (m.pan.images() + m.poly.images()) as f64,
        "images",
    ));
    rows.push(row(
        format!("{label}: measurement bytes held"),
        m.measurement_bytes() as f64 / 1e6,
        "MB",
    ));
    rows.push(row(
        format!("{label}: peak RSS during load"),
        peak as f64 / 1e6,
        "MB",
    ));
    rows.push(row(
        format!("{label}: RSS before load"),
        before as f64 / 1e6,
        "MB",
    ));
    Ok(())
}

/// The compare view's GPU cost: frames per second of three panels (MEAS, a fit
/// under a measured observation, a second fit) each `size` x `size` pixels at
/// one texel per pixel, off screen, waiting for the GPU after every frame.
fn gpu_rows(rows: &mut Vec<Row>) {
    use crate::gpu::{self, ErrorMeasure, PanelSpec, Renderer, Show, Target, Tone};
    use crate::model::Lighting;
    let state = match gpu::headless() {
        Ok(s) => s,
        Err(e) => {
            rows.push(row(format!("GPU renderer: skipped ({e})"), 0.0, ""));
            return;
        }
    };
    let info = state.adapter.get_info();
    rows.push(row(
        format!(
            "GPU adapter: {} ({:?}, {:?})",
            info.name, info.device_type, info.backend
        ),
        0.0,
        "",
    ));
    let (device, queue) = (&state.device, &state.queue);
    let format = gpu::wgpu::TextureFormat::Rgba8Unorm;
    let mut renderer = Renderer::new(device, queue, format);
    for size in [512usize, 2048] {
        let maps = families::generate(Family::PlainWeave, size, 3);
        let mut other = maps.clone();
        for s in &mut other.sigma {
            s[0] *= 1.5;
        }
        let positions = crate::rerender::nominal_positions(&maps);
        if let Err(e) = renderer
            .set_material(device, queue, size, size, &positions)
            .and_then(|()| renderer.set_fits(device, queue, &[&maps, &other]))
        {
            rows.push(row(format!("GPU {size}^2: skipped ({e})"), 0.0, ""));
            continue;
        }
        let meas: Vec<f32> = (0..size * size).map(|i| (i % 7) as f32 * 0.05).collect();
        let _ = renderer.set_measured(queue, &meas);
        let targets: Vec<Target> = (0..3)
            .map(|_| Target::new(device, size as u32, size as u32, format))
            .collect();
        let o = crate::model::Observation {
            led_mm: crate::model::Vec3::new(250.0, 120.0, 500.0),
            camera_mm: crate::model::Vec3::new(0.0, -150.0, 600.0),
            weights: crate::model::measurement::LUMINANCE_WEIGHTS,
            colour: None,
            bar: None,
        };
        let shows = [Show::Measured, Show::FitA, Show::FitB];
        let frame = |renderer: &mut Renderer, k: usize| {
            let mut enc =
                device.create_command_encoder(&gpu::wgpu::CommandEncoderDescriptor::default());
            for (p, show) in shows.iter().enumerate() {
                let spec = PanelSpec {
                    left: *show,
                    right: *show,
                    wipe: None,
                    lighting: Lighting::Observation(o),
                    like_for_like: None,
                    rgb: false,
                    // A different exposure every frame: nothing can be cached.
                    exposure_stops: (k % 5) as f32 * 0.1,
                    tone: Tone::Srgb,
                    error: ErrorMeasure::Absolute,
                    error_scale: 0.05,
                    view: [0.0, 0.0, 1.0, 1.0],
                };
                renderer.prepare_panel(device, queue, p, &spec);
                targets[p].draw(&mut enc, renderer, p, Some(0), Some(1));
            }
            queue.submit([enc.finish()]);
            gpu::wait(device);
        };
        for k in 0..2 {
            frame(&mut renderer, k);
        }
        let t = Instant::now();
        let mut frames = 0u32;
        while frames < 3 || (t.elapsed().as_secs_f64() < 3.0 && frames < 500) {
            frame(&mut renderer, frames as usize);
            frames += 1;
        }
        let fps = f64::from(frames) / t.elapsed().as_secs_f64();
        rows.push(row(
            format!("GPU: 3 panels at {size}^2 (MEAS, REF, OURS), frames"),
            fps,
            "fps",
        ));
    }
}

/// Only the GPU renderer's rows.
#[must_use]
pub fn gpu_only() -> Vec<Row> {
    let mut rows = Vec::new();
    gpu_rows(&mut rows);
    rows
}

/// Simulates a plain-weave material (pan and poly, no LLS) into `dir`.
fn scan_plain_weave(
    dir: &Path,
    maps: &crate::model::SvbrdfMaps,
    seed: u64,
) -> crate::io::error::Result<()> {
    let settings = ScanSettings {
        lls: false,
        ..ScanSettings::default()
    };
    scanner::scan_material(
        dir,
        "mat0001",
        Family::PlainWeave,
        maps,
        seed,
        &settings,
        &mut |_| true,
    )
}

/// Only the error bars' cost (`bench --error-bars`): the reference fit of a
/// simulated 128 x 128 plain weave four times with and four times without
/// its uncertainty, alternating, with files under `dir`.
pub fn error_bars_only(dir: &Path) -> anyhow::Result<Vec<Row>> {
    let mut rows = vec![row("threads", rayon::current_num_threads() as f64, "")];
    let mdir = dir.join("weave128/mat0001");
    if !mdir.join("fits/ground-truth/fit.json").exists() {
        scan_plain_weave(&mdir, &families::generate(Family::PlainWeave, 128, 3), 3)?;
    }
    let m = Material::load(&mdir, LoadOptions::default(), &mut |_| true)?;
    uncertainty_rows(&m, "128 x 128 plain weave", &mut rows)?;
    Ok(rows)
}

/// Runs the benchmarks with files under `dir`. `large` adds the 1306 x 1199
/// material, which is kept in `dir/large` and reused by a later run.
pub fn run(dir: &Path, large: bool, fit: bool) -> anyhow::Result<Vec<Row>> {
    let mut rows = Vec::new();
    // The simulation is timed from scratch: an earlier run's set goes, but only
    // a set this program simulated (a folder of the user's is never removed).
    let set = dir.join("set");
    if set.exists() {
        if crate::io::output::ours(&set, crate::io::output::OutputKind::SimulatedSet).is_none() {
            anyhow::bail!(
                "{}: holds {}, not a benchmark set of this program; choose another --dir",
                set.display(),
                crate::io::output::describe(&set)
            );
        }
        std::fs::remove_dir_all(&set)?;
    }
    std::fs::create_dir_all(dir)?;
    rows.push(row("threads", rayon::current_num_threads() as f64, ""));
    let evals = model_evals_per_second();
    rows.push(row(
        "model: grey m(l, v) evaluations, 1 thread",
        evals / 1e6,
        "M/s",
    ));

    let spec = SetSpec::default();
    let t = Instant::now();
    simulate_set(&dir.join("set"), &spec, &mut |_, _, _| true)?;
    let sim = t.elapsed().as_secs_f64();
    rows.push(row("simulate 8 materials x 128 px (with LLS)", sim, "s"));
    load_rows(&dir.join("set/mat0001"), "128 px material", &mut rows)?;
    gpu_rows(&mut rows);
    if !fit {
        let m = Material::load(
            &dir.join("set/mat0001"),
            LoadOptions::default(),
            &mut |_| true,
        )?;
        learned_rows(
            &m,
            "128 x 128: learned fit",
            crate::learned::infer::Refinement::default(),
            &mut rows,
        )?;
    }
    if fit {
        fit_rows(
            &dir.join("set/mat0001"),
            "128 x 128 plain weave",
            &mut rows,
            evals,
            true,
        )?;
        let mdir = dir.join("fit512/mat0001");
        if !mdir.join("fits/ground-truth/fit.json").exists() {
            scan_plain_weave(&mdir, &families::generate(Family::PlainWeave, 512, 3), 3)?;
        }
        fit_rows(&mdir, "512 x 512 plain weave", &mut rows, evals, false)?;
    }

    if large {
        let mdir = dir.join("large/mat0001");
        if mdir.join("fits/ground-truth/fit.json").exists() {
            rows.push(row(
                "simulate 1306 x 1199: reused from an earlier run",
                0.0,
                "",
            ));
        } else {
            let (w, h) = (1306usize, 1199usize);
            let mut maps = families::generate(Family::PlainWeave, w.max(h), 7);
            crop(&mut maps, w, h);
            let t = Instant::now();
            scan_plain_weave(&mdir, &maps, 7)?;
            rows.push(row(
                "simulate 1306 x 1199 (pan + poly, no LLS)",
                t.elapsed().as_secs_f64(),
                "s",
            ));
        }
        load_rows(&mdir, "1306 x 1199 material", &mut rows)?;
        let m = Material::load(
            &mdir,
            LoadOptions {
                measurements: true,
                lls: false,
            },
            &mut |_| true,
        )?;
        learned_rows(
            &m,
            "1306 x 1199: learned fit",
            crate::learned::infer::Refinement::default(),
            &mut rows,
        )?;
    }
    Ok(rows)
}

/// Crops square maps to `w` x `h` (top-left), keeping the pitch.
fn crop(m: &mut crate::model::SvbrdfMaps, w: usize, h: usize) {
    let src_w = m.width;
    let pitch_x = m.pitch_x_mm();
    let pitch_y = m.pitch_y_mm();
    let pick = |i: usize| (i / w) * src_w + i % w;
    let n = w * h;
    m.diffuse = (0..n).map(|i| m.diffuse[pick(i)]).collect();
    m.specular = (0..n).map(|i| m.specular[pick(i)]).collect();
    m.f0 = (0..n).map(|i| m.f0[pick(i)]).collect();
    m.sigma = (0..n).map(|i| m.sigma[pick(i)]).collect();
    m.normal = (0..n).map(|i| m.normal[pick(i)]).collect();
    m.alpha = (0..n).map(|i| m.alpha[pick(i)]).collect();
    m.height_map_mm = (0..n).map(|i| m.height_map_mm[pick(i)]).collect();
    m.width = w;
    m.height = h;
    m.width_mm = pitch_x * w as f32;
    m.height_mm = pitch_y * h as f32;
}

/// Prints the table.
pub fn print_table(rows: &[Row]) {
    println!("{:<52} {:>12}  unit", "benchmark", "value");
    println!("{}", "-".repeat(72));
    for r in rows {
        println!("{:<52} {:>12.3}  {}", r.what, r.value, r.unit);
    }
}
