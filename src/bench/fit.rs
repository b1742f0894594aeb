//! The `bench --fit` rows: the reference fit against the ground truth, the
//! learned fit and the network alone against the reference fit, one run.

#[allow(clippy::wildcard_imports)]
use super::*;

/// Accuracy of a fit against the ground truth over pixels that no shadow or mask
/// touches (the goals of docs/fitting.md#accuracy-goals), and MAD(measured, fit) / MAD(measured, truth).
pub(super) fn accuracy_rows(
    m: &Material,
    src: &dyn crate::fit::observations::ObservationSource,
    fit: &crate::model::SvbrdfMaps,
    gt: &crate::model::SvbrdfMaps,
    label: &str,
    rows: &mut Vec<Row>,
) {
    let a = crate::metrics::clean_accuracy(src, fit, gt);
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

pub(super) fn fit_rows(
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
    // accuracy ratios (docs/metrics.md#mad-and-rmse's MAD over every point-lit observation) and speed.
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
            "    reference fit time / learned fit time (goal >= 5 at 512^2)",
            secs / learned_secs,
            "x",
        ));
    }
    network_rows(&m, label, secs, rows)?;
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
    hold_out_rows(&m, label, secs, stats.lm_evaluations, rows)?;
    if compare_finite_differences {
        uncertainty_rows(&m, label, rows)?;
    }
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

/// The reference fit of `m` holding out every eighth image (the demo's
/// rule) against the full fit's `secs` and `lm_evaluations`, per fitted
/// observation: a hold-out should cost no more per observation it fits.
fn hold_out_rows(
    m: &Material,
    label: &str,
    secs: f64,
    lm_evaluations: u64,
    rows: &mut Vec<Row>,
) -> anyhow::Result<()> {
    use crate::fit::observations::ScannerSource;
    use crate::fit::reference::{ReferenceSettings, fit_source};
    let mut held = m.clone();
    let rule = crate::demo::demo_hold_out();
    let record = crate::fit::holdout::HeldOut::apply_to_material(&mut held, &rule)?;
    let fitted_share = 1.0 - record.images.len() as f64 / record.of.max(1) as f64;
    let src = ScannerSource::new(&held);
    let t = Instant::now();
    let (_, stats) = fit_source(
        &src,
        None,
        &ReferenceSettings::default(),
        &|_| true,
        &|_| {},
    )
    .ok_or_else(|| anyhow::anyhow!("cancelled"))?;
    let held_secs = t.elapsed().as_secs_f64();
    rows.push(row(
        format!("{label}: reference fit, --hold-out {rule} wall time"),
        held_secs,
        "s",
    ));
    rows.push(row(
        "    time per fitted observation, held out / all (goal <= 1.1)",
        (held_secs / fitted_share) / secs,
        "x",
    ));
    rows.push(row(
        "    LM model evaluations, held out / all",
        stats.lm_evaluations as f64 / lm_evaluations.max(1) as f64,
        "x",
    ));
    Ok(())
}

/// The error bars' cost: the reference fit with and without them, in
/// alternating runs on the same material (this machine's speed drifts, so
/// each pair is compared in turn), the median of the pairs' ratios.
pub(super) fn uncertainty_rows(
    m: &Material,
    label: &str,
    rows: &mut Vec<Row>,
) -> anyhow::Result<()> {
    use crate::fit::observations::ScannerSource;
    use crate::fit::reference::{ReferenceSettings, fit_source};
    let src = ScannerSource::new(m);
    let time = |uncertainty: bool| -> anyhow::Result<f64> {
        let settings = ReferenceSettings {
            uncertainty,
            ..ReferenceSettings::default()
        };
        let t = Instant::now();
        fit_source(&src, None, &settings, &|_| true, &|_| {})
            .ok_or_else(|| anyhow::anyhow!("cancelled"))?;
        Ok(t.elapsed().as_secs_f64())
    };
    let mut ratios = Vec::new();
    let (mut with, mut without) = (0.0, 0.0);
    for _ in 0..4 {
        let w = time(true)?;
        let o = time(false)?;
        with += w;
        without += o;
        ratios.push(w / o);
    }
    ratios.sort_by(f64::total_cmp);
    rows.push(row(
        format!("{label}: reference fit with / without error bars (4 alternating pairs)"),
        0.5 * (ratios[1] + ratios[2]),
        "x (goal <= 1.15)",
    ));
    rows.push(row("    mean wall time with error bars", with / 4.0, "s"));
    rows.push(row("    mean wall time without", without / 4.0, "s"));
    Ok(())
}

/// The network alone (set encoder and CNN, no refinement) against the
/// reference fit's `reference_secs`: on the CPU, and on the GPU where one
/// opens (a real GPU, or any adapter with `SVBRDF_INSPECTOR_NETWORK=gpu`).
fn network_rows(
    m: &Material,
    label: &str,
    reference_secs: f64,
    rows: &mut Vec<Row>,
) -> anyhow::Result<()> {
    use crate::learned::infer::NetworkDevice;
    use crate::learned::{LearnedModel, Variant, fit_learned, tokens::TokenSource};
    let mut model = LearnedModel::shipped(Variant::Patch)?;
    model.solve_albedos = false;
    let src = TokenSource::new(m);
    let gpu = match NetworkDevice::from_env().map_err(|e| anyhow::anyhow!(e))? {
        NetworkDevice::Cpu => NetworkDevice::Auto,
        other => other,
    };
    for device in [NetworkDevice::Cpu, gpu] {
        model.network_device = Some(device);
        let (_, stats) = fit_learned(&src, &model, &mut |_, _| true)?;
        if device != NetworkDevice::Cpu && stats.network_device == "cpu" {
            rows.push(row(
                format!("{label}: network alone on a GPU: none here (not timed)"),
                0.0,
                "",
            ));
            continue;
        }
        let secs = stats.encode_seconds + stats.network_seconds;
        rows.push(row(
            format!("{label}: network alone on {}", stats.network_device),
            secs,
            "s",
        ));
        rows.push(row("    set encoder", stats.encode_seconds, "s"));
        rows.push(row("    CNN tiles and heads", stats.network_seconds, "s"));
        rows.push(row(
            "    reference fit time / network time (goal >= 10)",
            reference_secs / secs,
            "x",
        ));
    }
    Ok(())
}

/// Times the shipped patch model's learned fit of a loaded material with a
/// refinement (and its peak memory); returns the seconds and the fit.
pub(super) fn learned_rows(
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
