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

/// Accuracy of a fit against the ground truth over pixels that no shadow or mask
/// touches (SPEC 7's goals), and MAD(measured, fit) / MAD(measured, truth).
fn accuracy_rows(
    m: &Material,
    src: &dyn crate::fit::observations::ObservationSource,
    fit: &crate::model::SvbrdfMaps,
    gt: &crate::model::SvbrdfMaps,
    label: &str,
    rows: &mut Vec<Row>,
) {
    let a = crate::fit::accuracy::clean_accuracy(src, fit, gt);
    rows.push(row(
        format!("{label}: clean pixels (no shadow, no mask)"),
        100.0 * a.clean_pixels as f64 / a.pixels as f64,
        "%",
    ));
    rows.push(row("    mean normal error (goal < 1)", a.normal_deg, "deg"));
    rows.push(row("    a_d MAE (goal < 0.005)", a.diffuse_mae, ""));
    rows.push(row(
        "    MAE of ln sigma (goal < 0.05)",
        a.log_sigma_mae,
        "",
    ));
    let f = crate::metrics::compare_stacks(m, Some(fit), None, &|_| true)
        .and_then(|c| c.measured_reference);
    let g = crate::metrics::compare_stacks(m, Some(gt), None, &|_| true)
        .and_then(|c| c.measured_reference);
    if let (Some(f), Some(g)) = (f, g) {
        rows.push(row(
            "    MAD(meas, fit) / MAD(meas, truth) (goal <= 1.1)",
            f.mad(1.0) / g.mad(1.0),
            "x",
        ));
    }
}

fn fit_rows(
    dir: &Path,
    label: &str,
    rows: &mut Vec<Row>,
    evals_per_second: f64,
    compare_finite_differences: bool,
) -> anyhow::Result<()> {
    use crate::fit::observations::ScannerSource;
    use crate::fit::reference::{ReferenceSettings, fit_source};
    let m = Material::load(dir, LoadOptions::default(), &mut |_| true)?;
    let src = ScannerSource::new(&m);
    let t = Instant::now();
    let (fit, stats) = fit_source(
        &src,
        None,
        &ReferenceSettings::default(),
        &|_| true,
        &|_| {},
    )
    .ok_or_else(|| anyhow::anyhow!("cancelled"))?;
    let secs = t.elapsed().as_secs_f64();
    let (gt, _) = crate::io::maps_folder::read_fit(&dir.join("fits/ground-truth"))?;
    accuracy_rows(&m, &src, &fit, &gt, label, rows);
    // The learned fit as shipped (network, lobe search, LM polish on a
    // subset, albedo solve) and the network with only the albedos solved
    // (`fit --network-lobe`), each against this reference fit: the issue's
    // accuracy ratios (SPEC 5's MAD over every point-lit observation) and speed.
    for (what, refinement) in [
        ("learned fit", crate::learned::infer::Refinement::default()),
        (
            "learned fit, network's lobe and normal (--network-lobe)",
            crate::learned::infer::Refinement::ALBEDOS_ONLY,
        ),
    ] {
        let (learned_secs, learned) =
            learned_rows(&m, &format!("{label}: {what}"), refinement, rows)?;
        if let Some(c) = crate::metrics::compare_stacks(&m, Some(&fit), Some(&learned), &|_| true)
            && let (Some(mr), Some(ml), Some(lr)) = (
                c.measured_reference,
                c.measured_learned,
                c.learned_reference,
            )
        {
            let base = mr.mad(1.0);
            rows.push(row(
                "    MAD(meas, learned) / MAD(meas, reference) (goal <= 1.2)",
                ml.mad(1.0) / base,
                "x",
            ));
            rows.push(row(
                "    MAD(learned, reference) / MAD(meas, reference) (goal <= 1)",
                lr.mad(1.0) / base,
                "x",
            ));
        }
        rows.push(row(
            "    reference fit time / learned fit time (goal >= 100)",
            secs / learned_secs,
            "x",
        ));
    }
    let px = stats.pixels.max(1) as f64;
    rows.push(row(format!("{label}: reference fit wall time"), secs, "s"));
    rows.push(row(
        format!("{label}: reference fit"),
        px / secs,
        "pixels/s",
    ));
    let cpu = stats.init_seconds + stats.lm_seconds + stats.colour_seconds;
    rows.push(row(format!("{label}: share init / LM / colour"), 0.0, ""));
    rows.push(row(
        "    initialisation (Lambertian + coarse search)",
        100.0 * stats.init_seconds / cpu,
        "%",
    ));
    rows.push(row(
        "    Levenberg-Marquardt",
        100.0 * stats.lm_seconds / cpu,
        "%",
    ));
    rows.push(row(
        "    colour stage",
        100.0 * stats.colour_seconds / cpu,
        "%",
    ));
    rows.push(row(
        format!("{label}: LM iterations per pixel"),
        stats.iterations as f64 / px,
        "",
    ));
    if compare_finite_differences {
        // The same fit with every Jacobian column by forward differences (the
        // solver before the exact columns), in the same run.
        let t = Instant::now();
        let settings = ReferenceSettings {
            finite_differences: true,
            ..ReferenceSettings::default()
        };
        let (fd_fit, fd_stats) = fit_source(&src, None, &settings, &|_| true, &|_| {})
            .ok_or_else(|| anyhow::anyhow!("cancelled"))?;
        let fd_secs = t.elapsed().as_secs_f64();
        rows.push(row(
            format!("{label}: reference fit, forward-difference Jacobian"),
            fd_stats.pixels.max(1) as f64 / fd_secs,
            "pixels/s",
        ));
        rows.push(row(
            "    exact-column Jacobian speed-up",
            fd_secs / secs,
            "x",
        ));
        accuracy_rows(&m, &src, &fd_fit, &gt, "    forward differences", rows);
    }
    // The solver's own cost shows as a lower evaluation rate inside LM than the
    // bare model's single-thread rate measured above.
    rows.push(row(
        format!("{label}: model evaluations inside LM, per CPU second"),
        stats.lm_evaluations as f64 / stats.lm_seconds / 1e6,
        "M/s",
    ));
    rows.push(row(
        "    (bare model, one thread)",
        evals_per_second / 1e6,
        "M/s",
    ));
    Ok(())
}

/// Times the shipped patch model's learned fit of a loaded material with a
/// refinement (and its peak memory); returns the seconds and the fit.
fn learned_rows(
    m: &Material,
    label: &str,
    refinement: crate::learned::infer::Refinement,
    rows: &mut Vec<Row>,
) -> anyhow::Result<(f64, crate::model::SvbrdfMaps)> {
    use crate::learned::{LearnedModel, Variant, fit_learned, tokens::TokenSource};
    let mut model = LearnedModel::shipped(Variant::Patch)?;
    model.refinement = refinement;
    let src = TokenSource::new(m);
    let rss0 = rss_bytes().unwrap_or(0);
    reset_peak_rss();
    let t = Instant::now();
    let (maps, stats) = fit_learned(&src, &model, &mut |_, _| true)?;
    let secs = t.elapsed().as_secs_f64();
    rows.push(row(format!("{label}: wall time"), secs, "s"));
    rows.push(row(
        "    set encoder (fused, all observations)",
        stats.encode_seconds,
        "s",
    ));
    rows.push(row("    CNN tiles and heads", stats.network_seconds, "s"));
    rows.push(row(
        if refinement.polish_iterations > 0 {
            "    lobe search, LM polish (subset), albedo solve"
        } else {
            "    albedo solve"
        },
        stats.albedo_seconds,
        "s",
    ));
    if refinement.polish_iterations > 0 {
        rows.push(row(
            "    LM iterations per pixel (polish)",
            stats.polish_iterations,
            "",
        ));
    }
    rows.push(row(
        "    learned fit",
        (m.width * m.height) as f64 / secs,
        "pixels/s",
    ));
    if let Some(peak) = peak_rss_bytes() {
        rows.push(row(
            "    memory added during the learned fit (peak RSS)",
            peak.saturating_sub(rss0) as f64 / 1e6,
            "MB",
        ));
    }
    Ok((secs, maps))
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
