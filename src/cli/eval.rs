//! `eval`: docs/metrics.md#mad-and-rmse's report over a test set, or a fit's normals against ground
//! truth.

#[allow(clippy::wildcard_imports)]
use super::*;
use svbrdf_inspector::model::FitRole;

#[derive(clap::Args)]
#[allow(clippy::struct_excessive_bools)]
pub(crate) struct EvalArgs {
    /// The test-set folder.
    #[arg(long, required_unless_present_any = ["normals", "merge"])]
    pub(crate) set: Option<PathBuf>,
    /// With --set: evaluate only shard K of N (every N-th material by name,
    /// from the K-th) and write a part (JSON only) for `--merge`.
    #[arg(long, requires = "set")]
    pub(crate) shard: Option<svbrdf_inspector::io::shard::Shard>,
    /// Instead of --set: merge the parts of every shard (`eval --shard`) into
    /// the report of the whole set (the same JSON, CSV and figures).
    #[arg(long, num_args = 1.., conflicts_with_all = ["set", "normals"])]
    pub(crate) merge: Vec<PathBuf>,
    /// Instead of a set: compare a fit's normals with this ground-truth normal
    /// map (.mat H x W x 3, .exr X/Y/Z or an RGB .png) over a directional
    /// capture's mask (with --capture and --fit).
    #[arg(long, conflicts_with = "set", requires_all = ["capture", "fit"])]
    pub(crate) normals: Option<PathBuf>,
    /// With --normals: the directional-light capture folder (its mask).
    #[arg(long)]
    pub(crate) capture: Option<PathBuf>,
    /// With --normals: the fit (a maps folder or an AxF).
    #[arg(long)]
    pub(crate) fit: Option<PathBuf>,
    /// The fit used as reference.
    #[arg(long, default_value = FitRole::Reference.name())]
    pub(crate) reference: String,
    /// The fit used as learned.
    #[arg(long, default_value = FitRole::Learned.name())]
    pub(crate) learned: String,
    /// The report (.json; a .csv and the Figure 2 and 3 PNGs are written beside
    /// it). With --normals the default is FIT.normals.json beside the fit.
    #[arg(long, required_unless_present = "normals")]
    pub(crate) out: Option<PathBuf>,
    /// The observation (index) of Figure 3's crops.
    #[arg(long, default_value_t = 0)]
    pub(crate) observation: usize,
    /// Figure 2 also draws each material's MEAS vs REF and MEAS vs OURS over
    /// the observations its fits never saw (`fit --hold-out`), dashed.
    #[arg(long)]
    pub(crate) held_out_series: bool,
    /// Restrict every number to a region of each material: X,Y,W,H in pixels
    /// (cut to the image) or the name of a region saved in the set's
    /// regions.json (docs/metrics.md#regions).
    #[arg(long)]
    pub(crate) region: Option<String>,
    /// Replace an earlier output of this program at the output path (never anything else).
    #[arg(long)]
    pub(crate) force: bool,
}

pub(crate) fn run(a: EvalArgs) -> Result<()> {
    let EvalArgs {
        set,
        shard,
        merge,
        normals,
        capture,
        fit,
        reference,
        learned,
        out,
        observation,
        held_out_series,
        region,
        force,
    } = a;
    let figures = svbrdf_inspector::figures::FigureOptions {
        observation,
        held_out: held_out_series,
    };
    let roles = svbrdf_inspector::eval::FitRoles { reference, learned };
    match (set, normals, capture, fit, out, shard) {
        (_, Some(truth), Some(capture), Some(fit), out, _) => {
            normals_command(&truth, &capture, &fit, out, force)
        }
        (None, None, _, _, Some(out), _) if !merge.is_empty() => {
            merge_command(&merge, &out, &figures, force)
        }
        (Some(set), None, _, _, Some(out), Some(shard)) => {
            shard_command(&set, shard, &roles, region.as_deref(), &out, force)
        }
        (Some(set), None, _, _, Some(out), None) => {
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
            report_name(&out)?;
            for d in svbrdf_inspector::io::ubofab::list_materials(&set)? {
                print_notes(&svbrdf_inspector::io::output::recover_fits(&d));
            }
            let mut bar = progress_bar("evaluating");
            let bar = std::sync::Mutex::new(&mut bar);
            let report = svbrdf_inspector::eval::evaluate_set_in(
                &set,
                &roles,
                region.as_deref(),
                &|d, t, f| bar.lock().map_or(true, |mut b| b(d, t, f)),
            )?;
            // Nothing to compare: say so instead of writing an empty report.
            if report
                .materials
                .iter()
                .all(|m| m.normaliser.is_none() && m.problems.is_empty())
            {
                bail!(
                    "{}: none of its {} materials has a fit in the reference role (fits/{}); nothing written. Fit them first (batch fit --set {}), or name another fit with --reference (e.g. --reference ground-truth)",
                    set.display(),
                    report.materials.len(),
                    roles.reference,
                    set.display()
                );
            }
            write_report(&report, &out, &figures, prepared)
        }
        _ => bail!("eval needs --set and --out, or --normals with --capture and --fit"),
    }
}

/// The report is the JSON; its CSV and figures are named after it, so any
/// other name would make the group collide with itself. Checked after the
/// output rules (which refuse a measurement file there first), before the work.
fn report_name(out: &Path) -> Result<()> {
    if out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
    {
        // Its longest member, STEM.figure3.png, must fit beside it too.
        let stem = out.file_stem().map_or(0, std::ffi::OsStr::len);
        let max = svbrdf_inspector::io::output::MAX_NAME_BYTES;
        if stem + ".figure3.png".len() > max {
            bail!(
                "--out {}: the report's figures would be named {stem} + 12 bytes (STEM.figure3.png), more than the {max} an output may have; choose a shorter name",
                out.display()
            );
        }
        return Ok(());
    }
    bail!(
        "--out {}: name the report's JSON (e.g. {}); its .csv and figures are written beside it",
        out.display(),
        out.with_extension("json").display()
    )
}

/// Prints the report's table and writes it (JSON, CSV and both figures, all
/// or nothing) into `prepared`; exits 2 where the report is incomplete.
fn write_report(
    report: &svbrdf_inspector::eval::Report,
    out: &Path,
    figures: &svbrdf_inspector::figures::FigureOptions,
    prepared: svbrdf_inspector::io::output::Prepared,
) -> Result<()> {
    report_name(out)?;
    // Restricted to a region: say which pixels the numbers are over.
    for m in &report.materials {
        if let Some(r) = m.region {
            println!(
                "{}: every number over region x {} y {}, {} x {} px",
                m.name, r.x, r.y, r.w, r.h
            );
        }
    }
    println!(
        "{:<12} {:>12} {:>14} {:>14} {:>14} {:>15} {:>15}",
        "material",
        "observations",
        "MAD meas-ref",
        "MAD meas-lrn",
        "MAD lrn-ref",
        "FLIP meas-ref",
        "FLIP lrn-ref"
    );
    for m in &report.materials {
        let f = |k: &str| m.mad.get(k).map_or("-".to_string(), |v| format!("{v:.5}"));
        let flip = |k: &str| m.flip.get(k).map_or("-".to_string(), |v| format!("{v:.4}"));
        println!(
            "{:<12} {:>12} {:>14} {:>14} {:>14} {:>15} {:>15}",
            m.name,
            m.observations,
            f("measured_reference"),
            f("measured_learned"),
            f("learned_reference"),
            flip("measured_reference"),
            flip("learned_reference")
        );
    }
    // Where fits held observations out: how well they predict what they never saw.
    let split: Vec<_> = report
        .materials
        .iter()
        .filter_map(|m| m.held_out.as_ref().map(|h| (m, h)))
        .collect();
    if !split.is_empty() {
        println!();
        println!(
            "{:<12} {:>24} {:>24} {:>10} {:>10}",
            "held out", "MAD meas-ref fit/held", "MAD meas-lrn fit/held", "ratio ref", "ratio lrn"
        );
        for (m, h) in split {
            let pair = |k: &str| {
                let f = |v: Option<&f64>| v.map_or("-".to_string(), |v| format!("{v:.5}"));
                format!("{} / {}", f(h.mad_fitted.get(k)), f(h.mad_held_out.get(k)))
            };
            let ratio = |k: &str| {
                h.mad_ratio(k)
                    .map_or("-".to_string(), |r| format!("{r:.2}"))
            };
            println!(
                "{:<12} {:>24} {:>24} {:>10} {:>10}",
                m.name,
                pair("measured_reference"),
                pair("measured_learned"),
                ratio("measured_reference"),
                ratio("measured_learned")
            );
        }
    }
    // The linear-light-source images: a test no fit was fitted to.
    let lls: Vec<_> = report
        .materials
        .iter()
        .filter_map(|m| m.lls.as_ref().map(|l| (m, l)))
        .collect();
    if !lls.is_empty() {
        println!();
        println!(
            "{:<12} {:>12} {:>22} {:>22}",
            "LLS (never fitted)", "observations", "MAD meas-ref lit/LLS", "MAD meas-lrn lit/LLS"
        );
        for (m, l) in lls {
            let pair = |k: &str| {
                let f = |v: Option<&f64>| v.map_or("-".to_string(), |v| format!("{v:.5}"));
                format!("{} / {}", f(m.mad.get(k)), f(l.mad.get(k)))
            };
            println!(
                "{:<18} {:>6} {:>22} {:>22}",
                m.name,
                l.observations,
                pair("measured_reference"),
                pair("measured_learned")
            );
        }
    }
    // The report, its table and both figures appear together or not at all.
    let mut files = svbrdf_inspector::eval::report_files(report, out)?;
    files.extend(svbrdf_inspector::figures::figure_files(
        report, out, figures,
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

/// `eval --shard K/N`: one shard's part of the report.
fn shard_command(
    set: &Path,
    shard: svbrdf_inspector::io::shard::Shard,
    roles: &svbrdf_inspector::eval::FitRoles,
    region: Option<&str>,
    out: &Path,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    let prepared = prepare(
        out,
        OutputKind::Report,
        &OutputOptions {
            force,
            inputs: vec![set.to_path_buf()],
        },
    )?;
    print_notes(&prepared.notes);
    let mut bar = progress_bar("evaluating");
    let bar = std::sync::Mutex::new(&mut bar);
    let part = svbrdf_inspector::eval::evaluate_shard(set, roles, shard, region, &|d, t, f| {
        bar.lock().map_or(true, |mut b| b(d, t, f))
    })?;
    let json = serde_json::to_string_pretty(&part)?;
    prepared.write_files(&[(out.to_path_buf(), json.into_bytes())])?;
    println!(
        "wrote {} (shard {shard}: {} of {} materials)",
        out.display(),
        part.materials.len(),
        part.set_materials.len()
    );
    Ok(())
}

/// `eval --merge PARTS`: the parts of every shard into the whole report.
fn merge_command(
    parts: &[PathBuf],
    out: &Path,
    figures: &svbrdf_inspector::figures::FigureOptions,
    force: bool,
) -> Result<()> {
    use svbrdf_inspector::io::output::{OutputKind, OutputOptions, prepare};
    let report = svbrdf_inspector::eval::merge_parts(parts)?;
    let mut inputs = parts.to_vec();
    inputs.push(PathBuf::from(&report.set));
    let prepared = prepare(out, OutputKind::Report, &OutputOptions { force, inputs })?;
    print_notes(&prepared.notes);
    println!(
        "merged {} parts: {} materials",
        parts.len(),
        report.materials.len()
    );
    write_report(&report, out, figures, prepared)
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
    let report = svbrdf_inspector::eval::evaluate_normals(capture, fit, truth)?;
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
