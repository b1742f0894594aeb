//! The `svbrdf-inspector` binary: the inspector window (default) and the
//! command-line tools (simulate, render, eval, bench).

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use svbrdf_inspector::io::exr_io::{self, ChannelSpec};
use svbrdf_inspector::io::fits::read_any_fit;
use svbrdf_inspector::io::ubofab::{LoadOptions, Material};
use svbrdf_inspector::model::Vec3;
use svbrdf_inspector::rerender::{self, MeasuredImage};
use svbrdf_inspector::sim::{ScanSettings, SetSpec, simulate_set};
use svbrdf_inspector::{bench, eval, ui};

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
    Open {
        /// Folders to open.
        paths: Vec<PathBuf>,
        /// Start on this tab: compare, errors or maps; or `set` for the test-set view.
        #[arg(long, default_value = "compare")]
        tab: String,
        /// Start on this observation (index, 0 = the first).
        #[arg(long, default_value_t = 0)]
        observation: usize,
        /// Start under the free light at THETA,PHI degrees (polar, azimuth).
        #[arg(long, value_name = "THETA,PHI")]
        free_light: Option<String>,
        /// Probe this pixel once the material is loaded.
        #[arg(long, value_name = "COL,ROW")]
        probe: Option<String>,
        /// Select this material of the set (index, 0 = the first).
        #[arg(long, default_value_t = 0)]
        material: usize,
    },
    /// Write a simulated test set in the scanner layout, with ground-truth fits.
    Simulate {
        /// Output folder (materials go to OUT/matNNNN).
        #[arg(long)]
        out: PathBuf,
        /// Number of materials.
        #[arg(long, default_value_t = 8)]
        materials: usize,
        /// Edge length in pixels.
        #[arg(long, default_value_t = 128)]
        size: usize,
        /// Seed (the same seed gives the same bytes).
        #[arg(long, default_value_t = 2019)]
        seed: u64,
        /// Relative sensor noise.
        #[arg(long, default_value_t = 0.01)]
        noise: f32,
        /// Skip the linear-light-source images.
        #[arg(long)]
        no_lls: bool,
        /// Instead of a scanner set: a directional-light capture of this shape
        /// (`sphere`: every normal of the visible hemisphere; `ridges`: a height
        /// field whose flanks reach 80 degrees and shadow each other), with 16-bit
        /// PNGs, a mask and per-light colours and strengths, into OUT itself.
        #[arg(long, value_name = "SHAPE")]
        capture: Option<String>,
        /// With --capture: the number of lights.
        #[arg(long, default_value_t = 96)]
        lights: usize,
        /// With --capture ridges: no cast shadows (only attached ones).
        #[arg(long)]
        no_shadows: bool,
        /// With --capture ridges: one bounce of diffuse light between the
        /// flanks (a lit flank lights its shadowed neighbour) instead of a
        /// constant 3 % in cast shadows.
        #[arg(long)]
        interreflection: bool,
        /// A scanner set's relief: family (each family's own threads, grain or
        /// brushing), ridges (threads whose flanks reach 80 degrees and shadow
        /// each other) or dome (a hemisphere on the sample: every normal up to
        /// the rim); the reflectance maps stay the family's.
        #[arg(long, default_value = "family")]
        geometry: String,
        /// With --capture: shift each image by up to this many pixels against
        /// the mask and the truth (registration error).
        #[arg(long, default_value_t = 0.0)]
        misregister: f32,
        /// With --capture: the lights' largest zenith angle in degrees.
        #[arg(long, default_value_t = 70.0)]
        max_zenith: f32,
        /// The material's true BRDF: ward (the fitted model), ggx (microfacet
        /// lobe with Smith masking, the Ward widths as roughness) or sheen (a
        /// fabric sheen lobe on GGX); with --capture also ggx-aniso and beckmann.
        #[arg(long, default_value = "ward")]
        brdf: String,
        /// Clip reflectance factors above this value (stored as -1, as a
        /// saturated sensor pixel).
        #[arg(long)]
        saturation: Option<f32>,
        /// Calibration error: render every LED up to this many mm away from
        /// where the calibration file says it is.
        #[arg(long, default_value_t = 0.0)]
        led_error: f32,
        /// Intensity drift: each LED up to this fraction brighter or darker.
        #[arg(long, default_value_t = 0.0)]
        drift: f32,
    },
    /// Re-render a fit under a measured observation or a free point light.
    Render {
        /// The material folder (geometry and calibration).
        #[arg(long)]
        material: PathBuf,
        /// The fit (maps folder or AxF file).
        #[arg(long)]
        fit: PathBuf,
        /// A measured image: a pan channel, a poly channel, or a poly image name without colour (RGB).
        #[arg(long, conflicts_with = "light", required_unless_present = "light")]
        image: Option<String>,
        /// A free point light at X,Y,Z mm: radiance, irradiance 1 at 500 mm, seen
        /// from the camera of observation 0 (as the window's free light, which
        /// opens on it).
        #[arg(long, value_parser = parse_vec3)]
        light: Option<Vec3>,
        /// Output .exr (linear) or .png (exposure, sRGB).
        #[arg(long)]
        out: PathBuf,
        /// Exposure in stops for PNG output.
        #[arg(long, default_value_t = 0.0)]
        exposure: f32,
        /// Replace an earlier output of this program at the output path (never anything else).
        #[arg(long)]
        force: bool,
    },
    /// Convert a fit between a maps folder and an AxF file (either direction).
    Convert {
        /// The fit to read: a maps folder or an .axf file.
        input: PathBuf,
        /// What to write: an .axf file, or a new maps folder.
        output: PathBuf,
        /// The material id written into an AxF file (default: the input's material folder name, else mat0001).
        #[arg(long)]
        id: Option<String>,
        /// Replace an earlier output of this program at the output path (never anything else).
        #[arg(long)]
        force: bool,
    },
    /// Fit SVBRDF parameter maps to a material's measurements (or a directional-light capture).
    Fit {
        /// Fitting method: `reference` (the classical per-pixel optimiser) or `learned` (the network).
        #[arg(long, default_value = "reference")]
        method: String,
        /// With --method learned: a model file (default: the shipped patch model; `pixel` names the shipped ablation).
        #[arg(long)]
        model: Option<PathBuf>,
        /// The material folder, or a directional-light capture folder (with filenames.txt).
        #[arg(long)]
        material: PathBuf,
        /// The output maps folder (e.g. MATERIAL/fits/reference).
        #[arg(long)]
        out: PathBuf,
        /// Warm-start every pixel from this fit (a maps folder of the same size).
        #[arg(long)]
        init: Option<PathBuf>,
        /// With --init: also run a cold start and report iterations, time and how far the results differ.
        #[arg(long, requires = "init")]
        compare_cold: bool,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// With --method learned: keep the network's own albedo maps instead of
        /// solving them from the measurements given its lobe and normal.
        #[arg(long)]
        network_albedos: bool,
        /// With --method learned: keep the network's lobe and normal instead
        /// of refining them for the measurements (no lobe search, no LM
        /// polish; the albedos are still solved unless --network-albedos).
        #[arg(long)]
        network_lobe: bool,
        /// With --method learned: Levenberg-Marquardt iterations that polish
        /// the network's normal, F0 and lobe after the lobe search (default 8;
        /// 0 keeps the network's normal and F0).
        #[arg(long)]
        polish: Option<usize>,
        /// With --method learned: the lobe search and the polish use the 48
        /// brightest observations and one in N of the rest, reweighted
        /// (default 8; 1 uses all).
        #[arg(long)]
        polish_stride: Option<usize>,
        /// With --method reference: fewest usable observations for the full fit
        /// (default 12); pixels with fewer (but at least 3) get the constrained
        /// fit (Lambertian normal, isotropic lobe), validity 0.75.
        #[arg(long)]
        min_observations: Option<usize>,
        /// With --method reference: keep the Cauchy scale in sensor-noise units
        /// everywhere (by default a pixel whose residuals spread wider than twice
        /// the noise, i.e. model error, is refitted at a scale from that spread).
        #[arg(long)]
        fixed_robust_scale: bool,
        /// With --method reference: weight of the isotropy prior (noise units per
        /// factor e between sigma_x and sigma_y) on pixels whose lobe fewer than 4
        /// observations see; default 2, 0 turns it off.
        #[arg(long)]
        isotropy: Option<f64>,
        /// Replace an earlier output of this program at the output path (never anything else).
        #[arg(long)]
        force: bool,
    },
    /// Train the learned fit's network on a set with label fits (simulated ground truth or reference fits).
    Train {
        /// The training set (a folder of materials).
        #[arg(long)]
        set: PathBuf,
        /// The model file to write (e.g. assets/models/patch.svbrdfnet).
        #[arg(long)]
        out: PathBuf,
        /// `patch` (CNN over patches) or `pixel` (the pixel-wise ablation).
        #[arg(long, default_value = "patch")]
        variant: String,
        /// Optimiser steps.
        #[arg(long, default_value_t = 1000)]
        steps: usize,
        /// Seed of initialisation and sampling.
        #[arg(long, default_value_t = 7)]
        seed: u64,
        /// Resume from this checkpoint folder (default checkpoint folder: OUT.ckpt).
        #[arg(long)]
        resume: Option<PathBuf>,
        /// The fit used as labels.
        #[arg(long, default_value = "ground-truth")]
        labels: String,
        /// Patch edge in pixels.
        #[arg(long, default_value_t = 32)]
        patch: usize,
        /// Peak learning rate of Adam.
        #[arg(long, default_value_t = 2e-3)]
        lr: f64,
        /// Weight of the rendering loss against the parameter loss.
        #[arg(long, default_value_t = 0.3)]
        render_weight: f32,
        /// Replace one training material by a freshly simulated one every N
        /// steps (0: train on the set as it is). The fresh materials live in
        /// OUT.ckpt/fresh/.
        #[arg(long, default_value_t = 0)]
        fresh_every: usize,
        /// Fine-tune: start from this model's weights (a model file, or
        /// `patch` / `pixel` for the shipped ones) with a new optimiser and
        /// schedule, e.g. on real scans with --labels reference.
        #[arg(long)]
        init_model: Option<PathBuf>,
        /// With --fresh-every: the fresh materials are rendered in turn with the
        /// Ward model, GGX and sheen on GGX, every other one with clipping, LED
        /// position error and drift (labelled by the maps they came from).
        #[arg(long, requires = "fresh_every")]
        fresh_truths: bool,
        /// Replace an earlier output of this program at the output path (never anything else).
        #[arg(long)]
        force: bool,
    },
    /// Evaluate a test set: SPEC 5's MAD, RMSE and parameter errors per material.
    Eval {
        /// The test-set folder.
        #[arg(long, required_unless_present = "normals")]
        set: Option<PathBuf>,
        /// Instead of a set: compare a fit's normals with this ground-truth normal
        /// map (.mat H x W x 3, .exr X/Y/Z or an RGB .png) over a directional
        /// capture's mask (with --capture and --fit).
        #[arg(long, conflicts_with = "set", requires_all = ["capture", "fit"])]
        normals: Option<PathBuf>,
        /// With --normals: the directional-light capture folder (its mask).
        #[arg(long)]
        capture: Option<PathBuf>,
        /// With --normals: the fit (a maps folder or an AxF).
        #[arg(long)]
        fit: Option<PathBuf>,
        /// The fit used as reference.
        #[arg(long, default_value = "reference")]
        reference: String,
        /// The fit used as learned.
        #[arg(long, default_value = "learned")]
        learned: String,
        /// The report (.json; a .csv and the Figure 2 and 3 PNGs are written beside
        /// it). With --normals the default is FIT.normals.json beside the fit.
        #[arg(long, required_unless_present = "normals")]
        out: Option<PathBuf>,
        /// The observation (index) of Figure 3's crops.
        #[arg(long, default_value_t = 0)]
        observation: usize,
        /// Replace an earlier output of this program at the output path (never anything else).
        #[arg(long)]
        force: bool,
    },
    /// Measure simulation, loading and model speed; prints a table.
    Bench {
        /// Also load a simulated 1306 x 1199 material with all 688 point-lit images (slow; needs ~4 GB disk).
        #[arg(long)]
        large: bool,
        /// Also time the reference fit at 128 x 128 and 512 x 512 (minutes).
        #[arg(long)]
        fit: bool,
        /// Only the GPU renderer's rows (frames per second of the compare view).
        #[arg(long)]
        gpu_only: bool,
        /// Folder for the benchmark's files (default: a temporary folder).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
}

/// `convert`: maps folder <-> AxF, by the output rules (SPEC 10).
fn convert(
    input: &std::path::Path,
    output: &std::path::Path,
    id: Option<String>,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::axf::{is_axf, write_axf};
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    let kind = if is_axf(output) {
        OutputKind::Axf
    } else {
        OutputKind::MapsFolder
    };
    let opts = OutputOptions {
        force,
        inputs: vec![input.to_path_buf()],
    };
    let prepared = prepare(output, kind, &opts)?;
    print_notes(&prepared.notes);
    let maps = read_any_fit(input)?;
    if is_axf(output) {
        // The material folder a maps folder sits in: matXXXX/fits/NAME.
        let id = id.unwrap_or_else(|| {
            input
                .ancestors()
                .find_map(|a| {
                    let n = a.file_name()?.to_string_lossy().into_owned();
                    (n.starts_with("mat") && n.len() == 7).then_some(n)
                })
                .unwrap_or_else(|| "mat0001".into())
        });
        prepared.write_file(|tmp| write_axf(tmp, &maps, &id))?;
    } else {
        let producer = svbrdf_inspector::io::maps_folder::Producer {
            method: "converted".into(),
            settings: serde_json::json!({ "from": input.display().to_string() }),
            seconds: 0.0,
        };
        svbrdf_inspector::io::maps_folder::write_fit_prepared(prepared, &maps, &producer)?;
    }
    println!(
        "{} -> {} ({} x {} px)",
        input.display(),
        output.display(),
        maps.width,
        maps.height
    );
    Ok(())
}

/// `simulate --capture`: a directional-light capture, built in a temporary
/// folder and swapped into place.
fn capture_command(
    out: &Path,
    shape: &str,
    brdf: &str,
    (size, lights, max_zenith): (usize, usize, f32),
    seed: u64,
    (noise, shadows, misregister, interreflection): (f32, bool, f32, bool),
) -> Result<()> {
    use svbrdf_inspector::io::output::{CAPTURE_FORMAT, OutputKind, OutputOptions, prepare};
    use svbrdf_inspector::sim::capture::{CaptureSpec, write_capture};
    let Some(shape_kind) = svbrdf_inspector::sim::capture::CaptureShape::parse(shape) else {
        bail!("--capture {shape:?}: the shapes are: sphere, ridges");
    };
    if !(8..=2048).contains(&size)
        || lights == 0
        || !(0.0..90.0).contains(&max_zenith)
        || !(0.0..=4.0).contains(&misregister)
    {
        bail!(
            "--capture needs --size 8-2048, --lights >= 1, --max-zenith below 90 and --misregister 0-4 px"
        );
    }
    let Some(truth) = svbrdf_inspector::sim::truth::TruthBrdf::named(brdf) else {
        bail!(
            "--brdf {brdf:?}: expected one of {}",
            svbrdf_inspector::sim::truth::TruthBrdf::NAMES.join(", ")
        );
    };
    let spec = CaptureSpec {
        shape: shape_kind,
        size,
        lights,
        max_zenith_deg: max_zenith,
        noise,
        seed,
        brdf: truth,
        shadows,
        misregistration_px: misregister,
        interreflection,
        ..CaptureSpec::default()
    };
    let prepared = prepare(out, OutputKind::SimulatedCapture, &OutputOptions::default())?;
    print_notes(&prepared.notes);
    let t = std::time::Instant::now();
    prepared.replace_dir(|tmp| {
        write_capture(tmp, &spec)?;
        let marker = serde_json::json!({
            "format": CAPTURE_FORMAT,
            "shape": shape,
            "brdf": brdf,
            "size": size,
            "lights": lights,
            "max_zenith_deg": max_zenith,
            "seed": seed,
            "noise": noise,
            "shadows": shadows,
            "misregister_px": misregister,
            "interreflection": interreflection,
        });
        svbrdf_inspector::io::atomic::write_bytes_atomically(
            &tmp.join(svbrdf_inspector::io::output::SET_MARKER),
            marker.to_string().as_bytes(),
        )
    })?;
    println!(
        "wrote a {size} x {size} {shape} capture ({brdf}) with {lights} lights to {} in {:.1} s (true normals in truth/normal.exr)",
        out.display(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `eval --normals`: a fit's normals against a capture's ground truth.
fn normals_command(
    truth: &Path,
    capture: &Path,
    fit: &Path,
    out: Option<PathBuf>,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    let out = out.unwrap_or_else(|| {
        let name = fit
            .file_name()
            .map_or_else(|| "fit".to_string(), |n| n.to_string_lossy().into_owned());
        fit.with_file_name(format!("{name}.normals.json"))
    });
    let prepared = prepare(
        &out,
        OutputKind::Report,
        &OutputOptions {
            force,
            inputs: vec![truth.into(), capture.into(), fit.into()],
        },
    )?;
    print_notes(&prepared.notes);
    let report = eval::evaluate_normals(capture, fit, truth)?;
    let e = &report.errors;
    let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
    println!(
        "{:<14} {:>8} {:>10} {:>12}",
        "true zenith", "pixels", "mean deg", "median deg"
    );
    for b in e.bands.iter().chain(std::iter::once(&e.all)) {
        println!(
            "{:<14} {:>8} {:>10} {:>12}",
            format!("{:.0}-{:.0}", b.zenith_deg.0, b.zenith_deg.1),
            b.pixels,
            f(b.mean_deg),
            f(b.median_deg)
        );
    }
    if e.invalid > 0 {
        println!(
            "{} pixels of the mask are invalid in the fit (not counted)",
            e.invalid
        );
    }
    let json = serde_json::to_string_pretty(&report)?;
    prepared.write_files(&[(out.clone(), json.into_bytes())])?;
    println!("wrote {}", out.display());
    Ok(())
}

/// Says what reading a directional capture dropped or skipped.
fn report_capture(c: &svbrdf_inspector::io::directional::DirectionalCapture) {
    for w in &c.warnings {
        eprintln!("warning: {w}");
    }
    if c.clipped > 0 {
        eprintln!(
            "note: {} samples clipped at the sensor's maximum were dropped (a clipped value is a lower bound, not a measurement)",
            c.clipped
        );
    }
}

/// Prints what recovery of killed runs did (restored or removed leftovers).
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
/// line updated in place, in a log a line per 10 %.
struct Progress {
    label: String,
    last: std::sync::atomic::AtomicI32,
    tty: bool,
}

impl Progress {
    fn new(label: impl Into<String>) -> Self {
        use std::io::IsTerminal;
        Self {
            label: label.into(),
            last: std::sync::atomic::AtomicI32::new(-1),
            tty: std::io::stderr().is_terminal(),
        }
    }

    /// Reports `pct` percent (and `detail`); a value at or below one already
    /// shown is dropped.
    fn update(&self, pct: i32, detail: &str) {
        let pct = pct.clamp(0, 100);
        let step = if self.tty { 1 } else { 10 };
        let shown = pct / step * step;
        let before = self
            .last
            .fetch_max(shown, std::sync::atomic::Ordering::Relaxed);
        if shown <= before {
            return;
        }
        if self.tty {
            eprint!("\r{}: {pct:3}%{detail}", self.label);
            if pct == 100 {
                eprintln!();
            }
        } else {
            eprintln!("{}: {shown:3}%{detail}", self.label);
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

fn render(
    material: &Path,
    fit: &Path,
    image: Option<&str>,
    light: Option<Vec3>,
    out: &Path,
    exposure: f32,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("exr" | "png")) {
        bail!("{}: output must end in .exr or .png", out.display());
    }
    let prepared = prepare(
        out,
        OutputKind::Image,
        &OutputOptions {
            force,
            inputs: vec![material.to_path_buf(), fit.to_path_buf()],
        },
    )?;
    print_notes(&prepared.notes);
    let mat = Material::load(material, LoadOptions::geometry_only(), &mut |_| true)?;
    let maps = read_any_fit(fit)?;
    if (maps.width, maps.height) != (mat.width, mat.height) {
        bail!(
            "{}: fit is {} x {}, material {} is {} x {}",
            fit.display(),
            maps.width,
            maps.height,
            material.display(),
            mat.width,
            mat.height
        );
    }
    let (w, h) = (mat.width, mat.height);
    let channels: Vec<Vec<f32>> = if let Some(name) = image {
        let obs = rerender::observations(&mat);
        if let Some(MeasuredImage { geometry: o, .. }) =
            obs.iter().find(|o| o.name.to_string() == name)
        {
            let mut img = vec![0.0; w * h];
            rerender::render_observation(&maps, &mat.xyz_mm, o, &mut img);
            vec![img]
        } else {
            let rgb: Vec<_> = obs
                .iter()
                .filter(|o| o.name.without_colour().to_string() == name && o.name.colour.is_some())
                .collect();
            if rgb.len() != 3 {
                bail!(
                    "{}: no image named {name:?} (pan channels like pan_cv01_il009_rot000, poly channels like poly_cv01_il026_rot000_R, or a poly image without colour)",
                    material.display()
                );
            }
            rgb.iter()
                .map(|MeasuredImage { geometry: o, .. }| {
                    let mut img = vec![0.0; w * h];
                    rerender::render_observation(&maps, &mat.xyz_mm, o, &mut img);
                    img
                })
                .collect()
        }
    } else {
        let light_mm = light.context("--light or --image is required")?;
        // The window's rule: seen from the camera of the observation it
        // opens on (observation 0), irradiance 1 at 500 mm.
        let fl = rerender::free_light(&rerender::observations(&mat), 0, light_mm);
        let rad = rerender::render_free_light(&maps, &mat.xyz_mm, &fl);
        (0..3).map(|c| rad.iter().map(|p| p[c]).collect()).collect()
    };
    match ext.as_deref() {
        Some("exr") => {
            let names: &[&str] = if channels.len() == 1 {
                &["Y"]
            } else {
                &["R", "G", "B"]
            };
            let specs: Vec<ChannelSpec> = names.iter().map(|n| ChannelSpec::float(*n)).collect();
            prepared.write_file(|tmp| {
                exr_io::write_planes_marked(tmp, w, h, &specs, &channels, true)
            })?;
        }
        Some("png") => {
            let mut rgb = Vec::with_capacity(w * h * 3);
            for i in 0..w * h {
                let px = if channels.len() == 1 {
                    [channels[0][i]; 3]
                } else {
                    [channels[0][i], channels[1][i], channels[2][i]]
                };
                rgb.extend(rerender::tonemap_srgb8(px.map(|v| v.max(0.0)), exposure));
            }
            let bytes = svbrdf_inspector::io::output::png_bytes(w, h, &rgb);
            prepared.write_files(&[(out.to_path_buf(), bytes)])?;
        }
        _ => bail!("{}: output must end in .exr or .png", out.display()),
    }
    println!("wrote {}", out.display());
    Ok(())
}

fn fit_command(
    material: &Path,
    out: &Path,
    init: Option<&Path>,
    compare_cold: bool,
    settings: &svbrdf_inspector::fit::reference::ReferenceSettings,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::fit::observations::{
        DirectionalSource, ObservationSource, ScannerSource,
    };
    use svbrdf_inspector::fit::reference::fit_source;
    use svbrdf_inspector::io::directional::DirectionalCapture;
    let mut inputs = vec![material.to_path_buf()];
    inputs.extend(init.map(Path::to_path_buf));
    let prepared = prepare_fit_output(out, force, inputs)?;
    let t_load = std::time::Instant::now();
    let capture;
    let mat;
    let source: Box<dyn ObservationSource> = if material.join("filenames.txt").is_file() {
        capture = DirectionalCapture::read(material, &mut |_| true)?;
        report_capture(&capture);
        Box::new(DirectionalSource::new(&capture))
    } else {
        mat = Material::load(material, LoadOptions::default(), &mut |_| true)?;
        Box::new(ScannerSource::new(&mat))
    };
    let load_seconds = t_load.elapsed().as_secs_f64();
    let init_maps = match init {
        Some(dir) => {
            let m = read_any_fit(dir)?;
            svbrdf_inspector::fit::reference::check_init(dir, &m, source.as_ref())?;
            Some(m)
        }
        None => None,
    };
    let total = source.width() * source.height();
    let bar = Progress::new(format!("fitting {total} pixels"));
    let progress = |p: svbrdf_inspector::fit::reference::FitProgress| {
        bar.update((p.done * 100 / p.total.max(1)) as i32, "");
        true
    };
    let run = svbrdf_inspector::fit::run::fit_and_write(
        material,
        source.as_ref(),
        init.zip(init_maps.as_ref()),
        settings,
        prepared,
        &progress,
        &|_| {},
    )?;
    let (stats, seconds) = (&run.stats, run.seconds);
    let px = stats.pixels.max(1) as f64;
    println!(
        "loaded in {load_seconds:.2} s; fitted {} pixels ({} invalid, {} constrained: fewer than {} observations) in {seconds:.2} s = {:.0} pixels/s",
        stats.pixels,
        stats.invalid,
        stats.constrained,
        settings.min_observations,
        stats.pixels as f64 / seconds
    );
    println!(
        "iterations per pixel {:.1}; lowest-cost start won {:.1} %; lobe-estimate start won {:.1} % (lowest-cost in {:.1} %); final/initial cost {:.3}",
        stats.iterations as f64 / px,
        100.0 * stats.first_start_won as f64 / px,
        100.0 * stats.lobe_start_won as f64 / px,
        100.0 * stats.lobe_start_first as f64 / px,
        stats.cost_ratio_sum / px
    );
    println!(
        "isotropy prior on {:.1} % of the pixels (fewer than 4 observations see their lobe); Cauchy scale from the residuals on {:.1} % (model error above twice the noise)",
        100.0 * stats.isotropy_prior as f64 / px,
        100.0 * stats.adapted as f64 / px
    );
    println!(
        "cpu seconds: init {:.2}, LM {:.2}, colour {:.2}",
        stats.init_seconds, stats.lm_seconds, stats.colour_seconds
    );
    if compare_cold {
        let t = std::time::Instant::now();
        let (cold, cold_stats) =
            fit_source(source.as_ref(), None, settings, &|_| true, &|_| {}).context("cancelled")?;
        let cold_seconds = t.elapsed().as_secs_f64();
        let moved = svbrdf_inspector::metrics::param_errors(&run.maps, &cold).context("sizes")?;
        println!("{:<8} {:>12} {:>10}", "start", "iterations", "seconds");
        println!("{:<8} {:>12} {:>10.2}", "warm", stats.iterations, seconds);
        println!(
            "{:<8} {:>12} {:>10.2}",
            "cold", cold_stats.iterations, cold_seconds
        );
        println!(
            "warm vs cold: a_d MAE {:.5}, a_s*F0 MAE {:.5}, log sigma MAE {:.4}, normal {:.3} deg, anisotropy {:.2} deg",
            moved.diffuse_mae,
            moved.specular_mae,
            moved.log_sigma_mae,
            moved.normal_deg,
            moved.anisotropy_deg
        );
    }
    println!("wrote {}", out.display());
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn train_command(
    set: &Path,
    out: &Path,
    variant: &str,
    steps: usize,
    seed: u64,
    resume: Option<&Path>,
    labels: &str,
    (patch, learning_rate, render_weight, fresh_every): (usize, f64, f32, usize),
    (init_model, fresh_truths): (Option<PathBuf>, bool),
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    use svbrdf_inspector::learned::train::{TrainSettings, load_set, train};
    // A resumed run rewrites the model it is resuming.
    let mut inputs = vec![set.to_path_buf()];
    inputs.extend(init_model.clone());
    let prepared = prepare(
        out,
        OutputKind::Model,
        &OutputOptions {
            force: force || resume.is_some(),
            inputs,
        },
    )?;
    print_notes(&prepared.notes);
    let variant = svbrdf_inspector::learned::Variant::parse(variant)
        .with_context(|| format!("unknown --variant {variant:?}: expected patch or pixel"))?;
    if patch < 8 || steps == 0 {
        bail!("--patch must be at least 8 and --steps at least 1");
    }
    let settings = TrainSettings {
        variant,
        steps,
        seed,
        patch,
        learning_rate,
        render_weight,
        labels: labels.into(),
        fresh_every,
        init_model,
        fresh_truths,
        ..TrainSettings::default()
    };
    let t = std::time::Instant::now();
    let data = load_set(set, labels, &mut |d, n| {
        eprint!("\rloading training set: {d}/{n}");
    })?;
    eprintln!(
        "\rloaded {} materials with {labels:?} labels in {:.1} s",
        data.len(),
        t.elapsed().as_secs_f64()
    );
    let ckpt = PathBuf::from(format!("{}.ckpt", out.display()));
    let t = std::time::Instant::now();
    let state = train(
        set,
        &data,
        &settings,
        out,
        &ckpt,
        resume,
        &mut |step, total, lp, lr, dt| {
            if step % 10 == 0 || step == total {
                let eta = dt * (total - step) as f64;
                eprintln!(
                    "step {step:>6}/{total}  parameter loss {lp:.4}  rendering loss {lr:.4}  {dt:.2} s/step  ETA {eta:.0} s"
                );
            }
            true
        },
    )?;
    println!(
        "trained {} steps in {:.0} s (this run {:.0} s); wrote {} (checkpoints in {})",
        state.step,
        state.seconds,
        t.elapsed().as_secs_f64(),
        out.display(),
        ckpt.display()
    );
    drop(prepared);
    Ok(())
}

/// Checks and locks a fit's output before the fit runs (a refusal costs nothing,
/// and a second writer of the same output is refused at once).
fn prepare_fit_output(
    out: &Path,
    force: bool,
    inputs: Vec<PathBuf>,
) -> Result<svbrdf_inspector::io::output::Prepared> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    let prepared = prepare(
        out,
        OutputKind::MapsFolder,
        &OutputOptions { force, inputs },
    )?;
    print_notes(&prepared.notes);
    Ok(prepared)
}

/// A fit in which no pixel is valid is a failure, not an output.
fn check_valid_pixels(material: &Path, maps: &svbrdf_inspector::model::SvbrdfMaps) -> Result<()> {
    if let Some(v) = &maps.validity
        && !v.iter().any(|&x| x > 0.5)
    {
        bail!(
            "{}: no pixel has enough valid observations to fit; nothing written",
            material.display()
        );
    }
    Ok(())
}

fn learned_fit_command(
    material: &Path,
    out: &Path,
    model: Option<&Path>,
    network_albedos: bool,
    refinement: svbrdf_inspector::learned::infer::Refinement,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::maps_folder::write_fit_prepared;
    use svbrdf_inspector::learned::tokens::TokenSource;
    use svbrdf_inspector::learned::{LearnedModel, Variant, fit_learned};
    let mut inputs = vec![material.to_path_buf()];
    inputs.extend(
        model
            .filter(|m| !matches!(m.to_str(), Some("patch" | "pixel")))
            .map(Path::to_path_buf),
    );
    let prepared = prepare_fit_output(out, force, inputs)?;
    let mut model = match model {
        None => LearnedModel::shipped(Variant::Patch)?,
        Some(p) if p.as_os_str() == "pixel" => LearnedModel::shipped(Variant::Pixel)?,
        Some(p) if p.as_os_str() == "patch" => LearnedModel::shipped(Variant::Patch)?,
        Some(p) => LearnedModel::load(p)?,
    };
    model.solve_albedos = !network_albedos;
    model.refinement = refinement;
    let t_load = std::time::Instant::now();
    let (mat, capture);
    let source = if material.join("filenames.txt").is_file() {
        capture =
            svbrdf_inspector::io::directional::DirectionalCapture::read(material, &mut |_| true)?;
        report_capture(&capture);
        TokenSource::directional(&capture)
    } else {
        mat = Material::load(
            material,
            LoadOptions {
                measurements: true,
                lls: false,
            },
            &mut |_| true,
        )?;
        TokenSource::new(&mat)
    };
    let load_seconds = t_load.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let bar = Progress::new("learned fit");
    let (maps, stats) = fit_learned(&source, &model, &mut |d, n| {
        bar.update((d * 100 / n.max(1)) as i32, "");
        true
    })?;
    let seconds = t.elapsed().as_secs_f64();
    if let Some(w) = &stats.warning {
        eprintln!("warning: {w}");
    }
    let producer = svbrdf_inspector::learned::producer(&model, &stats, seconds);
    check_valid_pixels(material, &maps)?;
    write_fit_prepared(prepared, &maps, &producer)?;
    let r = &model.refinement;
    let refinement = if model.solve_albedos {
        let mut steps = Vec::new();
        if r.search_lobe {
            steps.push("lobe search".to_string());
        }
        if r.polish_iterations > 0 {
            steps.push(format!(
                "{:.1} LM iterations per pixel",
                stats.polish_iterations
            ));
        }
        steps.push("albedo solve".to_string());
        format!("{:.2} s: {}", stats.albedo_seconds, steps.join(", "))
    } else {
        "none: the network's maps".to_string()
    };
    println!(
        "loaded in {load_seconds:.2} s; learned fit of {} x {} in {seconds:.2} s (encoder {:.2} s, network {:.2} s, refinement {refinement}); wrote {}",
        maps.width,
        maps.height,
        stats.encode_seconds,
        stats.network_seconds,
        out.display()
    );
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        None => ui::run(Vec::new(), ui::app::ViewOptions::default()),
        Some(Command::Open {
            paths,
            tab,
            observation,
            free_light,
            probe,
            material,
        }) => {
            let pair = |s: &str, what: &str| -> anyhow::Result<(f32, f32)> {
                let v: Vec<f32> = s
                    .split(',')
                    .map(|x| x.trim().parse::<f32>())
                    .collect::<Result<_, _>>()
                    .map_err(|e| anyhow::anyhow!("{what}: {s:?}: {e}"))?;
                match v.as_slice() {
                    [a, b] if a.is_finite() && b.is_finite() => Ok((*a, *b)),
                    _ => anyhow::bail!("{what}: expected two numbers A,B, got {s:?}"),
                }
            };
            let tab_kind = match tab.as_str() {
                "compare" | "set" => ui::app::Tab::Compare,
                "errors" => ui::app::Tab::Errors,
                "maps" => ui::app::Tab::Maps,
                other => {
                    anyhow::bail!("--tab: expected compare, errors, maps or set, got {other:?}")
                }
            };
            let free_light = free_light.map(|s| pair(&s, "--free-light")).transpose()?;
            let probe = probe
                .map(|s| {
                    pair(&s, "--probe").and_then(|(c, r)| {
                        anyhow::ensure!(c >= 0.0 && r >= 0.0, "--probe: pixel {s:?} is negative");
                        Ok((c as usize, r as usize))
                    })
                })
                .transpose()?;
            ui::run(
                paths,
                ui::app::ViewOptions {
                    tab: tab_kind,
                    set_view: tab == "set",
                    observation,
                    free_light_deg: free_light,
                    probe,
                    material,
                },
            )
        }
        Some(Command::Simulate {
            out,
            materials,
            size,
            seed,
            noise,
            no_lls,
            capture,
            lights,
            max_zenith,
            no_shadows,
            interreflection,
            misregister,
            geometry,
            brdf,
            saturation,
            led_error,
            drift,
        }) => {
            use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
            if let Some(shape) = capture {
                return capture_command(
                    &out,
                    &shape,
                    &brdf,
                    (size, lights, max_zenith),
                    seed,
                    (noise, !no_shadows, misregister, interreflection),
                );
            }
            if size < 8 || materials == 0 {
                bail!("--size must be at least 8 and --materials at least 1");
            }
            let Some(geometry_kind) = svbrdf_inspector::sim::steep::Geometry::parse(&geometry)
            else {
                bail!(
                    "--geometry {geometry:?}: expected one of {}",
                    svbrdf_inspector::sim::steep::Geometry::NAMES.join(", ")
                );
            };
            let Some(truth) = svbrdf_inspector::sim::scanner::ScanTruth::parse(&brdf) else {
                bail!("--brdf {brdf:?}: a scanner set takes ward, ggx or sheen");
            };
            if saturation.is_some_and(|s| !(s.is_finite() && s > 0.0))
                || !(led_error.is_finite() && led_error >= 0.0)
                || !(0.0..1.0).contains(&drift)
            {
                bail!("--saturation must be positive, --led-error >= 0 and --drift in [0, 1)");
            }
            let spec = SetSpec {
                materials,
                size,
                seed,
                settings: ScanSettings {
                    noise,
                    lls: !no_lls,
                    truth,
                    saturation,
                    led_error_mm: led_error,
                    drift,
                    ..ScanSettings::default()
                },
                geometry: geometry_kind,
            };
            let prepared = prepare(&out, OutputKind::SimulatedSet, &OutputOptions::default())?;
            print_notes(&prepared.notes);
            // Leftovers of a killed run (half-built materials) go first, and are named.
            for k in 0..materials {
                print_notes(&svbrdf_inspector::io::output::recover(
                    &out.join(format!("mat{:04}", k + 1)),
                )?);
            }
            let before = (0..materials)
                .filter(|k| out.join(format!("mat{:04}", k + 1)).is_dir())
                .count();
            if before > 0 {
                eprintln!(
                    "resuming: {before} of {materials} materials exist in {}; simulating the rest",
                    out.display()
                );
            }
            let t = std::time::Instant::now();
            let dirs = simulate_set(&out, &spec, &mut progress_bar("simulating"))?;
            drop(prepared);
            println!(
                "wrote {} materials to {} in {:.1} s",
                dirs.len(),
                out.display(),
                t.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Some(Command::Convert {
            input,
            output,
            id,
            force,
        }) => convert(&input, &output, id, force),
        Some(Command::Render {
            material,
            fit,
            image,
            light,
            out,
            exposure,
            force,
        }) => render(
            &material,
            &fit,
            image.as_deref(),
            light,
            &out,
            exposure,
            force,
        ),
        Some(Command::Train {
            set,
            out,
            variant,
            steps,
            seed,
            resume,
            labels,
            patch,
            lr,
            render_weight,
            fresh_every,
            init_model,
            fresh_truths,
            force,
        }) => train_command(
            &set,
            &out,
            &variant,
            steps,
            seed,
            resume.as_deref(),
            &labels,
            (patch, lr, render_weight, fresh_every),
            (init_model, fresh_truths),
            force,
        ),
        Some(Command::Fit {
            method,
            model,
            material,
            out,
            init,
            compare_cold,
            threads,
            network_albedos,
            network_lobe,
            polish,
            polish_stride,
            isotropy,
            min_observations,
            fixed_robust_scale,
            force,
        }) => {
            if method == "learned" {
                if init.is_some() || min_observations.is_some() || fixed_robust_scale {
                    bail!(
                        "--init, --min-observations and --fixed-robust-scale apply to --method reference only"
                    );
                }
                let refinement = if network_lobe {
                    if polish.is_some() || polish_stride.is_some() {
                        bail!(
                            "--network-lobe keeps the network's lobe: it takes no --polish or --polish-stride"
                        );
                    }
                    svbrdf_inspector::learned::infer::Refinement::ALBEDOS_ONLY
                } else {
                    let d = svbrdf_inspector::learned::infer::Refinement::default();
                    svbrdf_inspector::learned::infer::Refinement {
                        polish_iterations: polish.unwrap_or(d.polish_iterations),
                        stride: polish_stride.unwrap_or(d.stride).max(1),
                        ..d
                    }
                };
                return learned_fit_command(
                    &material,
                    &out,
                    model.as_deref(),
                    network_albedos,
                    refinement,
                    force,
                );
            }
            if network_albedos || network_lobe || polish.is_some() || polish_stride.is_some() {
                bail!(
                    "--network-albedos, --network-lobe, --polish and --polish-stride apply to --method learned only"
                );
            }
            if method != "reference" {
                bail!("unknown --method {method:?}: expected \"reference\" or \"learned\"");
            }
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.unwrap_or(0))
                .thread_name(|i| format!("fit-{i}"))
                .build()?;
            let mut settings = svbrdf_inspector::fit::reference::ReferenceSettings::default();
            if let Some(w) = isotropy {
                if !(w.is_finite() && w >= 0.0) {
                    bail!("--isotropy {w}: expected a weight >= 0");
                }
                settings.isotropy = w;
            }
            settings.adaptive_scale = !fixed_robust_scale;
            if let Some(n) = min_observations {
                if n < svbrdf_inspector::fit::reference::CONSTRAINED_MIN_OBSERVATIONS {
                    bail!(
                        "--min-observations {n}: expected at least {}",
                        svbrdf_inspector::fit::reference::CONSTRAINED_MIN_OBSERVATIONS
                    );
                }
                settings.min_observations = n;
            }
            pool.install(|| {
                fit_command(
                    &material,
                    &out,
                    init.as_deref(),
                    compare_cold,
                    &settings,
                    force,
                )
            })
        }
        Some(Command::Eval {
            normals: Some(truth),
            capture: Some(capture),
            fit: Some(fit),
            out,
            force,
            ..
        }) => normals_command(&truth, &capture, &fit, out, force),
        Some(Command::Eval {
            set: Some(set),
            reference,
            learned,
            out: Some(out),
            observation,
            force,
            ..
        }) => {
            use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
            let prepared = prepare(
                &out,
                OutputKind::Report,
                &OutputOptions {
                    force,
                    inputs: vec![set.clone()],
                },
            )?;
            print_notes(&prepared.notes);
            for d in svbrdf_inspector::io::ubofab::list_materials(&set)? {
                print_notes(&svbrdf_inspector::io::output::recover_fits(&d));
            }
            let roles = eval::FitRoles { reference, learned };
            let mut bar = progress_bar("evaluating");
            let bar = std::sync::Mutex::new(&mut bar);
            let report = eval::evaluate_set(&set, &roles, &|d, t, f| {
                bar.lock().map_or(true, |mut b| b(d, t, f))
            })?;
            println!(
                "{:<12} {:>12} {:>14} {:>14} {:>14}",
                "material", "observations", "MAD meas-ref", "MAD meas-lrn", "MAD lrn-ref"
            );
            for m in &report.materials {
                let f = |k: &str| m.mad.get(k).map_or("-".to_string(), |v| format!("{v:.5}"));
                println!(
                    "{:<12} {:>12} {:>14} {:>14} {:>14}",
                    m.name,
                    m.observations,
                    f("measured_reference"),
                    f("measured_learned"),
                    f("learned_reference")
                );
            }
            // The report, its table and both figures appear together or not at all.
            let mut files = eval::report_files(&report, &out)?;
            files.extend(svbrdf_inspector::figures::figure_files(
                &report,
                &out,
                observation,
            )?);
            let names: Vec<String> = files.iter().map(|(p, _)| p.display().to_string()).collect();
            prepared.write_files(&files)?;
            println!("wrote {}", names.join(", "));
            let problems = report.problems();
            if !problems.is_empty() {
                eprintln!(
                    "error: the report is incomplete ({} problems):",
                    problems.len()
                );
                for p in &problems {
                    eprintln!("  {p}");
                }
                std::process::exit(2);
            }
            Ok(())
        }
        Some(Command::Eval { .. }) => {
            bail!("eval needs --set and --out, or --normals with --capture and --fit")
        }
        Some(Command::Bench {
            large,
            fit,
            gpu_only,
            dir,
        }) => {
            if gpu_only {
                bench::print_table(&bench::gpu_only());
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
            let rows = bench::run(&dir, large, fit)?;
            bench::print_table(&rows);
            if temporary {
                let _ = std::fs::remove_dir_all(&dir);
            }
            Ok(())
        }
    }
}
