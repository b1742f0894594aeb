//! The evaluation report of a test set (docs/metrics.md#mad-and-rmse): per material the MAD and RMSE of
//! the three pairs where both fits exist, and parameter errors against the
//! reference and against ground truth. Written as JSON with a CSV beside it.

use crate::io::error::{FormatError, Result};
use crate::io::ubofab::{LoadOptions, Material};
use crate::metrics::ParamErrors;
use crate::model::FitRole;
use crate::model::SvbrdfMaps;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod csv;
mod error_bars;
mod params;
mod parts;
mod perceptual;
mod split;
pub use csv::to_csv;
use error_bars::error_bar_numbers;
pub use error_bars::{RegionCounts, uncertainty_summary};
pub use parts::{REPORT_PART_FORMAT, ReportPart, evaluate_shard, merge_parts};
use split::lls_numbers;
pub use split::{HeldOutNumbers, LlsNumbers};

/// `format` of the report.
pub const REPORT_FORMAT: &str = crate::io::output::REPORT_FORMAT;
/// Its version.
pub const REPORT_VERSION: u32 = 1;
/// The fit name of the simulator's ground truth.
pub const GROUND_TRUTH: &str = crate::io::fits::GROUND_TRUTH;

/// Which fits play which role.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FitRoles {
    /// The fit used as reference (default `reference`).
    pub reference: String,
    /// The fit used as learned (default `learned`).
    pub learned: String,
}

impl FitRoles {
    /// What the reference role is called in panels, legends and figures: PANT
    /// for the vendor's fit (Pantora's `matXXXX_svfresnel.axf`), GT for the
    /// simulator's ground truth, REF for our reference fit (or any other).
    #[must_use]
    pub fn reference_label(&self) -> &'static str {
        role_label(&self.reference)
    }
}

/// The short name of a fit in the reference role (see
/// [`FitRoles::reference_label`]).
#[must_use]
pub fn role_label(fit: &str) -> &'static str {
    use crate::model::FitRole;
    match FitRole::of(fit) {
        r @ (FitRole::GroundTruth | FitRole::VendorAxf) => r.label(),
        _ => FitRole::Reference.label(),
    }
}

impl Default for FitRoles {
    fn default() -> Self {
        Self {
            reference: crate::model::FitRole::Reference.name().into(),
            learned: crate::model::FitRole::Learned.name().into(),
        }
    }
}

/// One material's numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaterialReport {
    /// Folder name.
    pub name: String,
    /// Valid observations compared.
    pub observations: u64,
    /// The normaliser N (largest RGB diffuse albedo of the reference fit).
    pub normaliser: Option<f64>,
    /// MAD per pair (`learned_reference`, `measured_reference`, `measured_learned`).
    pub mad: BTreeMap<String, f64>,
    /// RMSE per pair.
    pub rmse: BTreeMap<String, f64>,
    /// Parameter errors (`reference_vs_ground_truth`, `learned_vs_ground_truth`,
    /// `learned_vs_reference`; against ground truth also over `_shadowed` pixels,
    /// where some observation is masked or cast-shadowed, and `_clean` ones).
    pub params: BTreeMap<String, ParamErrors>,
    /// Problems with this material (a fit that could not be read, ...).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub problems: Vec<String>,
    /// Where a fit held observations out: the same pairs over the observations
    /// fitted and over those held out (absent where no fit held any out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_out: Option<HeldOutNumbers>,
    /// Per fit role that carries an uncertainty (`reference`, `learned`), per
    /// parameter (`ParamSigma::NAMES`): the median and the 95th percentile of
    /// its standard deviation over the fit's fully fitted pixels.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub uncertainty: BTreeMap<String, BTreeMap<String, [f64; 2]>>,
    /// Where the reference carries an uncertainty and both fits exist: how
    /// many of the failure ranking's 4 x 4 regions are "REF unsure" (most of
    /// their pixels beyond [`crate::ranking::REF_UNSURE_NORMAL_DEG`] or
    /// [`crate::ranking::REF_UNSURE_LN_SIGMA`]), and how many are within the
    /// fits' error bars (not failures of OURS).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regions: Option<RegionCounts>,
    /// The pairs over the linear-light-source images, which no fit reads
    /// (absent where the material has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lls: Option<LlsNumbers>,
    /// Mean FLIP per pair (the keys of `mad`, the noise floor's included) over
    /// the displayed images as the window shows them at exposure 0
    /// (docs/metrics.md#perceptual-errors).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub flip: BTreeMap<String, f64>,
    /// The region the numbers are restricted to (`eval --region`), absent for
    /// the whole material.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<crate::metrics::region::Rect>,
}

/// The whole report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Always [`REPORT_FORMAT`].
    pub format: String,
    /// Always [`REPORT_VERSION`].
    pub version: u32,
    /// The set folder.
    pub set: String,
    /// The fits used for each role.
    pub fits: FitRoles,
    /// Materials sorted by learned-vs-reference MAD (those without it last, by name).
    pub materials: Vec<MaterialReport>,
}

fn load_fit(
    dir: &Path,
    name: &str,
    w: usize,
    h: usize,
    problems: &mut Vec<String>,
) -> Option<SvbrdfMaps> {
    let fit_dir = crate::io::fits::fit_path(dir, name);
    if !fit_dir.join("fit.json").exists() && !fit_dir.is_file() {
        return None;
    }
    match crate::io::fits::read_any_fit(&fit_dir) {
        Ok(m) if m.width == w && m.height == h => Some(m),
        Ok(m) => {
            problems.push(format!(
                "fit {name} is {} x {}, the material {w} x {h}",
                m.width, m.height
            ));
            None
        }
        Err(e) => {
            problems.push(e.to_string());
            None
        }
    }
}

/// The order of Figure 2: by learned-vs-reference MAD, those without it last
/// (by name).
#[must_use]
pub fn figure2_order(a: &MaterialReport, b: &MaterialReport) -> std::cmp::Ordering {
    let ka = a.mad.get("learned_reference");
    let kb = b.mad.get("learned_reference");
    match (ka, kb) {
        (Some(x), Some(y)) => x.total_cmp(y).then_with(|| a.name.cmp(&b.name)),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => a.name.cmp(&b.name),
    }
}

/// The held-out error a material is ranked by: MEAS vs OURS over the
/// observations its fits never saw, or MEAS vs REF where there is no OURS.
#[must_use]
pub fn held_out_error(m: &MaterialReport) -> Option<f64> {
    let h = m.held_out.as_ref()?;
    h.mad_held_out
        .get("measured_learned")
        .or_else(|| h.mad_held_out.get("measured_reference"))
        .copied()
}

/// The x axis's label of Figure 2 in [`held_out_order`].
pub const HELD_OUT_ORDER: &str = "held-out MEAS vs OURS MAD (MEAS vs REF without OURS)";

/// The order of the failure ranking by prediction: by [`held_out_error`],
/// best first, those without one last (then as [`figure2_order`]).
#[must_use]
pub fn held_out_order(a: &MaterialReport, b: &MaterialReport) -> std::cmp::Ordering {
    match (held_out_error(a), held_out_error(b)) {
        (Some(x), Some(y)) => x.total_cmp(&y).then_with(|| a.name.cmp(&b.name)),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => figure2_order(a, b),
    }
}

/// docs/metrics.md#mad-and-rmse's normalised MAD and RMSE of each pair a comparison has:
/// (`learned_reference` | `measured_reference` | `measured_learned`, MAD, RMSE).
#[must_use]
pub fn pair_numbers(
    cmp: &crate::metrics::StackComparison,
    normaliser: f64,
) -> Vec<(&'static str, f64, f64)> {
    [
        ("learned_reference", cmp.learned_reference),
        ("measured_reference", cmp.measured_reference),
        ("measured_learned", cmp.measured_learned),
    ]
    .into_iter()
    .filter_map(|(key, sums)| sums.map(|s| (key, s.mad(normaliser), s.rmse(normaliser))))
    .collect()
}

/// [`pair_numbers`] of the pairs that have observations in `cmp` (a subset
/// such as the held-out observations may leave a pair none: no number rather
/// than 0).
#[must_use]
pub fn observed_pair_numbers(
    cmp: &crate::metrics::StackComparison,
    normaliser: f64,
) -> Vec<(&'static str, f64, f64)> {
    let count = |key: &str| {
        match key {
            "learned_reference" => cmp.learned_reference,
            "measured_reference" => cmp.measured_reference,
            _ => cmp.measured_learned,
        }
        .map_or(0, |s| s.count)
    };
    pair_numbers(cmp, normaliser)
        .into_iter()
        .filter(|(key, _, _)| count(key) > 0)
        .collect()
}

/// Evaluates one material folder.
pub fn evaluate_material(
    dir: &Path,
    roles: &FitRoles,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Result<MaterialReport> {
    evaluate_material_in(dir, roles, None, progress)
}

/// [`evaluate_material`] restricted to a region (`X,Y,W,H` or a name saved in
/// the set's `regions.json`, docs/metrics.md#regions): every pair, the
/// hold-out split, the LLS images, FLIP and the parameter errors over its
/// pixels only, with the whole material's normaliser; the error-bar
/// summaries are left out.
pub fn evaluate_material_in(
    dir: &Path,
    roles: &FitRoles,
    region: Option<&str>,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Result<MaterialReport> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let material = Material::load(dir, LoadOptions::with_lls(), &mut |f| progress(0.3 * f))?;
    let (rect, cut_note) = match region {
        Some(spec) => {
            let set = dir.parent().unwrap_or(dir);
            match crate::metrics::regions_file::resolve(
                set,
                &name,
                (material.width, material.height),
                spec,
            ) {
                Ok((rect, note)) => (Some(rect), note),
                // Reported, not fatal: a set's other materials go on.
                Err(e) => return Ok(MaterialReport::with_problem(name, e)),
            }
        }
        None => (None, None),
    };
    let within_mask = rect.map(|r| r.mask(material.width, material.height));
    let within = within_mask.as_deref();
    // The point-lit comparison's share of the progress bar, the rest the LLS.
    // (0.3 loading, the last 0.1 the mean FLIP.)
    let lit_share = if material.lls.images() > 0 { 0.4 } else { 0.6 };
    let (w, h) = (material.width, material.height);
    let mut problems: Vec<String> = cut_note.into_iter().collect();
    let reference = load_fit(dir, &roles.reference, w, h, &mut problems);
    let learned = load_fit(dir, &roles.learned, w, h, &mut problems);
    let truth = load_fit(dir, GROUND_TRUTH, w, h, &mut problems);
    // Which observations each fit never saw (recorded in its fit.json).
    let held = |fit: &Option<SvbrdfMaps>, name: &str| {
        fit.as_ref()?;
        crate::fit::holdout::recorded(&crate::io::fits::fit_path(dir, name))
    };
    let (ref_held, learned_held) = (
        held(&reference, &roles.reference),
        held(&learned, &roles.learned),
    );
    let masks =
        [&ref_held, &learned_held].map(|h| h.as_ref().map(|h| h.observation_mask(&material)));
    let split = crate::metrics::compare_stacks_split(
        &material,
        (reference.as_ref(), learned.as_ref()),
        [masks[0].as_deref(), masks[1].as_deref()],
        within,
        &|f| progress(0.3 + lit_share * f),
    )
    .ok_or_else(|| FormatError::Cancelled { path: dir.into() })?;
    let cmp = split.all;
    let normaliser = reference
        .as_ref()
        .map(|r| f64::from(r.max_diffuse()).max(1e-6));
    let mut mad = BTreeMap::new();
    let mut rmse = BTreeMap::new();
    let mut held_out = None;
    if let Some(n) = normaliser {
        for (key, m, r) in pair_numbers(&cmp, n) {
            mad.insert(key.to_string(), m);
            rmse.insert(key.to_string(), r);
        }
        if let Some((m, r)) = noise_floor(&material, truth.as_ref(), n, within, &|f| {
            progress(0.3 + lit_share * f)
        })? {
            mad.insert(NOISE_FLOOR.to_string(), m);
            rmse.insert(NOISE_FLOOR.to_string(), r);
        }
        if ref_held.is_some() || learned_held.is_some() {
            let mut h = HeldOutNumbers {
                observations_fitted: split.fitted.observations,
                observations_held_out: split.held_out.observations,
                ..HeldOutNumbers::default()
            };
            for (role, record) in [
                (FitRole::Reference.name(), &ref_held),
                (FitRole::Learned.name(), &learned_held),
            ] {
                if let Some(r) = record {
                    h.rules.insert(role.into(), r.rule.clone());
                }
            }
            for (key, m, r) in observed_pair_numbers(&split.fitted, n) {
                h.mad_fitted.insert(key.to_string(), m);
                h.rmse_fitted.insert(key.to_string(), r);
            }
            // A pair whose fits held nothing out in common has no held-out
            // observations, and no held-out number.
            for (key, m, r) in observed_pair_numbers(&split.held_out, n) {
                h.mad_held_out.insert(key.to_string(), m);
                h.rmse_held_out.insert(key.to_string(), r);
            }
            held_out = Some(h);
        }
    }
    let lls = lls_numbers(
        &material,
        (reference.as_ref(), learned.as_ref(), truth.as_ref()),
        normaliser,
        within,
        &|f| progress(0.3 + lit_share + (0.6 - lit_share) * f),
    )?;
    let flip = perceptual::flip_numbers(
        &material,
        (reference.as_ref(), learned.as_ref(), truth.as_ref()),
        within,
        &|f| progress(0.9 + 0.1 * f),
    )?;
    let params = params::param_numbers(
        &material,
        (reference.as_ref(), learned.as_ref(), truth.as_ref()),
        within,
    );
    let (uncertainty, regions) = if rect.is_some() {
        (BTreeMap::new(), None)
    } else {
        error_bar_numbers(&material, reference.as_ref(), learned.as_ref())
    };
    Ok(MaterialReport {
        name,
        observations: cmp.observations,
        normaliser,
        mad,
        rmse,
        params,
        problems,
        held_out,
        uncertainty,
        regions,
        lls,
        flip,
        region: rect,
    })
}

/// The noise floor where the truth is known: MAD and RMSE (normaliser `n`)
/// of the measurements against the truth re-rendered (noise, shadows,
/// clipping), which no fit can be expected to beat.
fn noise_floor(
    material: &Material,
    truth: Option<&SvbrdfMaps>,
    n: f64,
    within: Option<&[bool]>,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Result<Option<(f64, f64)>> {
    let Some(t) = truth else {
        return Ok(None);
    };
    let floor = crate::metrics::compare_stacks_split(
        material,
        (Some(t), None),
        [None, None],
        within,
        progress,
    )
    .ok_or_else(|| FormatError::Cancelled {
        path: material.files.dir.clone(),
    })?;
    Ok(floor
        .all
        .measured_reference
        .filter(|s| s.count > 0)
        .map(|s| (s.mad(n), s.rmse(n))))
}

/// Evaluates every material of a set. `progress(material, total, fraction)`
/// returns false to cancel.
pub fn evaluate_set(
    set: &Path,
    roles: &FitRoles,
    progress: &(dyn Fn(usize, usize, f32) -> bool + Sync),
) -> Result<Report> {
    evaluate_set_in(set, roles, None, progress)
}

/// [`evaluate_set`] with every material restricted to `region`
/// ([`evaluate_material_in`]); a material it cannot apply to is reported
/// with that problem and no numbers.
pub fn evaluate_set_in(
    set: &Path,
    roles: &FitRoles,
    region: Option<&str>,
    progress: &(dyn Fn(usize, usize, f32) -> bool + Sync),
) -> Result<Report> {
    let dirs = crate::io::shard::shard_materials(set, crate::io::shard::Shard::ALL)?;
    let mut materials = evaluate_materials(&dirs, roles, region, progress)?;
    materials.sort_by(figure2_order);
    Ok(Report {
        format: REPORT_FORMAT.into(),
        version: REPORT_VERSION,
        set: set.display().to_string(),
        fits: roles.clone(),
        materials,
    })
}

/// Evaluates the materials in `dirs`, in order.
fn evaluate_materials(
    dirs: &[PathBuf],
    roles: &FitRoles,
    region: Option<&str>,
    progress: &(dyn Fn(usize, usize, f32) -> bool + Sync),
) -> Result<Vec<MaterialReport>> {
    let mut materials = Vec::with_capacity(dirs.len());
    for (k, d) in dirs.iter().enumerate() {
        materials.push(evaluate_material_in(d, roles, region, &|f| {
            progress(k, dirs.len(), f)
        })?);
    }
    Ok(materials)
}

/// The key of the noise floor in a material's `mad` and `rmse`: measured vs
/// ground truth re-rendered, where the set has its truth.
pub const NOISE_FLOOR: &str = "measured_ground_truth";

pub(crate) const PAIRS: [&str; 3] = [
    "learned_reference",
    "measured_reference",
    "measured_learned",
];
pub(crate) const PARAM_PAIRS: [&str; 3] = [
    "reference_vs_ground_truth",
    "learned_vs_ground_truth",
    "learned_vs_reference",
];

/// `format` of a normal-error report (`eval --normals`).
pub const NORMALS_FORMAT: &str = crate::io::output::NORMALS_FORMAT;

/// A fit's normals against a directional capture's ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NormalsReport {
    /// Always [`NORMALS_FORMAT`].
    pub format: String,
    /// The capture folder.
    pub capture: String,
    /// The fit.
    pub fit: String,
    /// The ground-truth normal map.
    pub truth: String,
    /// The errors, overall and by the true normal's zenith.
    pub errors: crate::metrics::NormalErrors,
}

/// Compares the normals of the fit at `fit` with the ground truth `truth` over
/// the mask of the directional capture at `capture` (docs/formats.md#directional-light-captures), or over every
/// pixel of a scanner material there.
pub fn evaluate_normals(capture: &Path, fit: &Path, truth: &Path) -> Result<NormalsReport> {
    // A directional capture has a mask; a scanner material counts every pixel.
    let (width, height, mask) = if capture.join("filenames.txt").is_file() {
        crate::io::directional::DirectionalCapture::read_mask(capture)?
    } else {
        let m = Material::load(capture, LoadOptions::geometry_only(), &mut |_| true)?;
        (m.width, m.height, vec![true; m.width * m.height])
    };
    let maps = crate::io::fits::read_any_fit(fit)?;
    if (maps.width, maps.height) != (width, height) {
        return Err(FormatError::SizeMismatch {
            path: fit.into(),
            what: "fit".into(),
            found_width: maps.width,
            found_height: maps.height,
            expected_width: width,
            expected_height: height,
        });
    }
    let t = crate::io::normal_map::read_normal_map(truth, width, height, &mask)?;
    let errors =
        crate::metrics::normal_errors(&t.normals, &maps.normal, &mask, maps.validity.as_deref());
    Ok(NormalsReport {
        format: NORMALS_FORMAT.into(),
        capture: capture.display().to_string(),
        fit: fit.display().to_string(),
        truth: truth.display().to_string(),
        errors,
    })
}

/// How the CSV's header row starts (how an earlier report table of ours is recognised).
pub const CSV_HEADER_START: &str = crate::io::output::REPORT_CSV_START;

impl Report {
    /// Every problem of every material, named by material: a report with any is
    /// incomplete (the `eval` command exits 2).
    #[must_use]
    pub fn problems(&self) -> Vec<String> {
        self.materials
            .iter()
            .flat_map(|m| m.problems.iter().map(move |p| format!("{}: {p}", m.name)))
            .collect()
    }
}

/// The report's files for `path`: the JSON itself and the CSV beside it (same stem).
pub fn report_files(report: &Report, path: &Path) -> Result<Vec<(PathBuf, Vec<u8>)>> {
    let json = serde_json::to_string_pretty(report)
        .map_err(|e| FormatError::invalid(path, e.to_string()))?;
    Ok(vec![
        (path.to_path_buf(), json.into_bytes()),
        (path.with_extension("csv"), to_csv(report).into_bytes()),
    ])
}

/// Writes `report` as JSON at `path` and CSV beside it (same stem), by the
/// output rules (docs/outputs.md; `opts` says whether an earlier report is replaced),
/// all or nothing. Returns the CSV's path.
pub fn write_report(
    report: &Report,
    path: &Path,
    opts: &crate::io::output::OutputOptions,
) -> Result<PathBuf> {
    let files = report_files(report, path)?;
    let csv = files[1].0.clone();
    crate::io::output::prepare(path, crate::io::output::OutputKind::Report, opts)?
        .write_files(&files)?;
    Ok(csv)
}
