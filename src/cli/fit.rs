//! `fit`: the reference or the learned fit of a material or capture.

#[allow(clippy::wildcard_imports)]
use super::*;
use svbrdf_inspector::model::FitRole;

/// Which fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Method {
    /// The classical per-pixel optimiser.
    Reference,
    /// The network, refined against the measurements.
    Learned,
}

#[derive(clap::Args)]
#[allow(clippy::struct_excessive_bools)]
pub(crate) struct FitArgs {
    /// Fitting method: `reference` (the classical per-pixel optimiser) or `learned` (the network).
    #[arg(long, value_enum, default_value_t = Method::Reference)]
    pub(crate) method: Method,
    /// With --method learned: a model file (default: the shipped patch model; `pixel` names the shipped ablation).
    #[arg(long)]
    pub(crate) model: Option<PathBuf>,
    /// The material folder, or a directional-light capture folder (with filenames.txt).
    #[arg(long)]
    pub(crate) material: PathBuf,
    /// The output maps folder (e.g. MATERIAL/fits/reference).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Warm-start every pixel from this fit (a maps folder of the same size).
    #[arg(long)]
    pub(crate) init: Option<PathBuf>,
    /// With --init: also run a cold start and report iterations, time and how far the results differ.
    #[arg(long, requires = "init")]
    pub(crate) compare_cold: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// With --method learned: keep the network's own albedo maps instead of
    /// solving them from the measurements given its lobe and normal.
    #[arg(long)]
    pub(crate) network_albedos: bool,
    /// With --method learned: keep the network's lobe and normal instead
    /// of refining them for the measurements (no lobe search, no LM
    /// polish; the albedos are still solved unless --network-albedos).
    #[arg(long)]
    pub(crate) network_lobe: bool,
    /// With --method learned: Levenberg-Marquardt iterations that polish
    /// the network's normal, F0 and lobe after the lobe search (default 8;
    /// 0 keeps the network's normal and F0).
    #[arg(long)]
    pub(crate) polish: Option<usize>,
    /// With --method learned: the lobe search and the polish use the 48
    /// brightest observations and one in N of the rest, reweighted
    /// (default 8; 1 uses all).
    #[arg(long)]
    pub(crate) polish_stride: Option<usize>,
    /// With --method learned: where the set encoder and the CNN run: `auto`
    /// (a real GPU where there is one, else the CPU), `cpu`, or `gpu` (any
    /// adapter, a software one included). Default: $SVBRDF_INSPECTOR_NETWORK,
    /// else auto.
    #[arg(long)]
    pub(crate) network_device: Option<String>,
    /// With --method reference: fewest usable observations for the full fit
    /// (default 12); pixels with fewer (but at least 3) get the constrained
    /// fit (Lambertian normal, isotropic lobe), validity 0.75.
    #[arg(long)]
    pub(crate) min_observations: Option<usize>,
    /// With --method reference: keep the Cauchy scale in sensor-noise units
    /// everywhere (by default a pixel whose residuals spread wider than twice
    /// the noise, i.e. model error, is refitted at a scale from that spread).
    #[arg(long)]
    pub(crate) fixed_robust_scale: bool,
    /// With --method reference: weight of the isotropy prior (noise units per
    /// factor e between sigma_x and sigma_y) on pixels whose lobe fewer than 4
    /// observations see; default 2, 0 turns it off.
    #[arg(long)]
    pub(crate) isotropy: Option<f64>,
    /// Hold these point-lit images out of the fit (it never sees them; eval
    /// reports the error on them apart): every:N, leds:1,9,17, camera:cv04,
    /// rotation:090 or random:FRACTION:SEED. The names go to fit.json.
    #[arg(long)]
    pub(crate) hold_out: Option<svbrdf_inspector::fit::holdout::HoldOutRule>,
    /// Replace an earlier output of this program at the output path (never anything else).
    #[arg(long)]
    pub(crate) force: bool,
}

pub(crate) fn run(a: FitArgs) -> Result<()> {
    let FitArgs {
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
        network_device,
        min_observations,
        fixed_robust_scale,
        isotropy,
        hold_out,
        force,
    } = a;
    // `fits/ground-truth` is where a set keeps its truth; eval, train and the
    // window read whatever is there as truth, so a fit may never take that name.
    // (An existing truth there is refused by the output rules, after they
    // check the inputs.)
    if std::fs::symlink_metadata(&out).is_err()
        && out
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n == svbrdf_inspector::eval::GROUND_TRUTH)
    {
        bail!(
            "{}: `{}` is the name of a material's ground truth (the user's data, read as truth by eval, train and the window); a fit is never written there, with or without --force; choose another name, e.g. {}",
            out.display(),
            svbrdf_inspector::eval::GROUND_TRUTH,
            out.with_file_name(if method == Method::Learned {
                FitRole::Learned.name()
            } else {
                FitRole::Reference.name()
            })
            .display()
        );
    }
    if method == Method::Learned {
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
        let device = network_device
            .map(|d| {
                svbrdf_inspector::learned::infer::gpu::NetworkDevice::parse(&d)
                    .with_context(|| format!("--network-device {d:?}: expected auto, cpu or gpu"))
            })
            .transpose()?;
        return learned_fit_command(
            &material,
            &out,
            (model.as_deref(), device),
            network_albedos,
            refinement,
            hold_out.as_ref(),
            force,
        );
    }
    if network_albedos
        || network_lobe
        || polish.is_some()
        || polish_stride.is_some()
        || network_device.is_some()
    {
        bail!(
            "--network-albedos, --network-lobe, --polish, --polish-stride and --network-device apply to --method learned only"
        );
    }
    let pool = worker_pool(threads, "fit")?;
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
            hold_out.as_ref(),
            force,
        )
    })
}

fn fit_command(
    material: &Path,
    out: &Path,
    init: Option<&Path>,
    compare_cold: bool,
    settings: &svbrdf_inspector::fit::reference::ReferenceSettings,
    hold_out: Option<&svbrdf_inspector::fit::holdout::HoldOutRule>,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::fit::holdout::HeldOut;
    use svbrdf_inspector::fit::observations::{
        DirectionalSource, ObservationSource, ScannerSource,
    };
    use svbrdf_inspector::fit::reference::fit_source;
    use svbrdf_inspector::io::directional::DirectionalCapture;
    let mut inputs = vec![material.to_path_buf()];
    inputs.extend(init.map(Path::to_path_buf));
    let prepared = prepare_fit_output(out, force, inputs)?;
    let t_load = std::time::Instant::now();
    let mut capture;
    let mut mat;
    let mut held = None;
    let source: Box<dyn ObservationSource> = if material.join("filenames.txt").is_file() {
        capture = DirectionalCapture::read(material, &mut |_| true)?;
        report_capture(&capture);
        if let Some(rule) = hold_out {
            held = Some(HeldOut::apply_to_capture(&mut capture, rule)?);
        }
        Box::new(DirectionalSource::new(&capture))
    } else {
        mat = Material::load(material, LoadOptions::default(), &mut |_| true)?;
        if let Some(rule) = hold_out {
            held = Some(HeldOut::apply_to_material(&mut mat, rule)?);
        }
        Box::new(ScannerSource::new(&mat))
    };
    if let Some(h) = &held {
        println!(
            "holding out {} of {} point-lit images ({}); the fit never sees them",
            h.images.len(),
            h.of,
            h.rule
        );
    }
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
        held.as_ref(),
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
        "cpu seconds: init {:.2}, LM {:.2}, colour {:.2}, uncertainty {:.2}",
        stats.init_seconds, stats.lm_seconds, stats.colour_seconds, stats.uncertainty_seconds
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

fn learned_fit_command(
    material: &Path,
    out: &Path,
    (model, device): (
        Option<&Path>,
        Option<svbrdf_inspector::learned::infer::gpu::NetworkDevice>,
    ),
    network_albedos: bool,
    refinement: svbrdf_inspector::learned::infer::Refinement,
    hold_out: Option<&svbrdf_inspector::fit::holdout::HoldOutRule>,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::learned::{LearnedModel, Variant};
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
    model.network_device = device;
    let bar = Progress::new("learned fit");
    let run = svbrdf_inspector::learned::run::fit_and_write(
        material,
        &model,
        hold_out,
        prepared,
        &mut |d, n| {
            bar.update((d * 100 / n.max(1)) as i32, "");
            true
        },
    )?;
    for w in &run.warnings {
        eprintln!("warning: {w}");
    }
    print_notes(&run.notes);
    let (maps, stats, seconds, load_seconds) =
        (&run.maps, &run.stats, run.seconds, run.load_seconds);
    if let Some(w) = &stats.warning {
        eprintln!("warning: {w}");
    }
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
        let f = &stats.refinement;
        format!(
            "{:.2} s: {}; CPU s gather {:.1}, restart check {:.1}, search {:.1}, polish {:.1}, albedos {:.1}",
            stats.albedo_seconds,
            steps.join(", "),
            f.gather_seconds,
            f.init_seconds,
            f.search_seconds,
            f.lm_seconds,
            f.colour_seconds
        )
    } else {
        "none: the network's maps".to_string()
    };
    println!(
        "loaded in {load_seconds:.2} s; learned fit of {} x {} in {seconds:.2} s (encoder {:.2} s, network {:.2} s on {}, refinement {refinement}); wrote {}",
        maps.width,
        maps.height,
        stats.encode_seconds,
        stats.network_seconds,
        stats.network_device,
        out.display()
    );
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
