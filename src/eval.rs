//! The evaluation report of a test set (SPEC 5): per material the MAD and RMSE of
//! the three pairs where both fits exist, and parameter errors against the
//! reference and against ground truth. Written as JSON with a CSV beside it.

use crate::io::error::{FormatError, Result};
use crate::io::ubofab::{LoadOptions, Material};
use crate::metrics::{ParamErrors, compare_stacks, param_errors};
use crate::model::SvbrdfMaps;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod parts;
pub use parts::{REPORT_PART_FORMAT, ReportPart, evaluate_shard, merge_parts};

/// `format` of the report.
pub const REPORT_FORMAT: &str = crate::io::output::REPORT_FORMAT;
/// Its version.
pub const REPORT_VERSION: u32 = 1;
/// The fit name of the simulator's ground truth.
pub const GROUND_TRUTH: &str = "ground-truth";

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
    if fit.ends_with("_svfresnel.axf") {
        "PANT"
    } else if fit == GROUND_TRUTH {
        "GT"
    } else {
        "REF"
    }
}

impl Default for FitRoles {
    fn default() -> Self {
        Self {
            reference: "reference".into(),
            learned: "learned".into(),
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

/// SPEC 5's normalised MAD and RMSE of each pair a comparison has:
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

/// Evaluates one material folder.
pub fn evaluate_material(
    dir: &Path,
    roles: &FitRoles,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Result<MaterialReport> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let material = Material::load(dir, LoadOptions::default(), &mut |f| progress(0.3 * f))?;
    let (w, h) = (material.width, material.height);
    let mut problems = Vec::new();
    let reference = load_fit(dir, &roles.reference, w, h, &mut problems);
    let learned = load_fit(dir, &roles.learned, w, h, &mut problems);
    let truth = load_fit(dir, GROUND_TRUTH, w, h, &mut problems);
    let cmp = compare_stacks(&material, reference.as_ref(), learned.as_ref(), &|f| {
        progress(0.3 + 0.7 * f)
    })
    .ok_or_else(|| FormatError::Cancelled { path: dir.into() })?;
    let normaliser = reference
        .as_ref()
        .map(|r| f64::from(r.max_diffuse()).max(1e-6));
    let mut mad = BTreeMap::new();
    let mut rmse = BTreeMap::new();
    if let Some(n) = normaliser {
        for (key, m, r) in pair_numbers(&cmp, n) {
            mad.insert(key.to_string(), m);
            rmse.insert(key.to_string(), r);
        }
    }
    let mut params = BTreeMap::new();
    let pairs = [
        ("reference_vs_ground_truth", &reference, &truth),
        ("learned_vs_ground_truth", &learned, &truth),
        ("learned_vs_reference", &learned, &reference),
    ];
    for (key, a, b) in pairs {
        if let (Some(a), Some(b)) = (a, b)
            && let Some(e) = param_errors(a, b)
        {
            params.insert(key.to_string(), e);
        }
    }
    // Against ground truth, also split by region: pixels where some observation
    // is masked or in a cast shadow (what the patch network is for) and the rest.
    if truth.is_some() && (reference.is_some() || learned.is_some()) {
        use rayon::prelude::*;
        let src = crate::fit::observations::ScannerSource::new(&material);
        let clean: Vec<bool> = (0..w * h)
            .into_par_iter()
            .map(|i| {
                use crate::fit::observations::ObservationSource;
                src.clean(i % w, i / w)
            })
            .collect();
        let shadowed: Vec<bool> = clean.iter().map(|c| !c).collect();
        for (name, fit) in [("reference", &reference), ("learned", &learned)] {
            if let (Some(a), Some(b)) = (fit, &truth) {
                for (region, mask) in [("shadowed", &shadowed), ("clean", &clean)] {
                    if let Some(e) = crate::metrics::param_errors_where(a, b, Some(mask)) {
                        params.insert(format!("{name}_vs_ground_truth_{region}"), e);
                    }
                }
            }
        }
    }
    Ok(MaterialReport {
        name,
        observations: cmp.observations,
        normaliser,
        mad,
        rmse,
        params,
        problems,
    })
}

/// Evaluates every material of a set. `progress(material, total, fraction)`
/// returns false to cancel.
pub fn evaluate_set(
    set: &Path,
    roles: &FitRoles,
    progress: &(dyn Fn(usize, usize, f32) -> bool + Sync),
) -> Result<Report> {
    let dirs = crate::io::shard::shard_materials(set, crate::io::shard::Shard::ALL)?;
    let mut materials = evaluate_materials(&dirs, roles, progress)?;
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
    progress: &(dyn Fn(usize, usize, f32) -> bool + Sync),
) -> Result<Vec<MaterialReport>> {
    let mut materials = Vec::with_capacity(dirs.len());
    for (k, d) in dirs.iter().enumerate() {
        materials.push(evaluate_material(d, roles, &|f| {
            progress(k, dirs.len(), f)
        })?);
    }
    Ok(materials)
}

const PAIRS: [&str; 3] = [
    "learned_reference",
    "measured_reference",
    "measured_learned",
];
const PARAM_PAIRS: [&str; 3] = [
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
/// the mask of the directional capture at `capture` (SPEC 2.2), or over every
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

/// The CSV of a report: one row per material, empty cells where a pair is missing.
#[must_use]
pub fn to_csv(report: &Report) -> String {
    let mut head = vec!["material".to_string(), "observations".into()];
    for p in PAIRS {
        head.push(format!("mad_{p}"));
    }
    for p in PAIRS {
        head.push(format!("rmse_{p}"));
    }
    for p in PARAM_PAIRS {
        for f in [
            "diffuse_mae",
            "specular_mae",
            "log_sigma_mae",
            "normal_deg",
            "anisotropy_deg",
        ] {
            head.push(format!("{p}_{f}"));
        }
    }
    let mut out = head.join(",") + "\n";
    let fmt = |v: Option<f64>| v.map(|x| format!("{x:.6e}")).unwrap_or_default();
    for m in &report.materials {
        let mut row = vec![m.name.replace(',', "_"), m.observations.to_string()];
        for p in PAIRS {
            row.push(fmt(m.mad.get(p).copied()));
        }
        for p in PAIRS {
            row.push(fmt(m.rmse.get(p).copied()));
        }
        for p in PARAM_PAIRS {
            let e = m.params.get(p);
            for v in [
                e.map(|e| e.diffuse_mae),
                e.map(|e| e.specular_mae),
                e.map(|e| e.log_sigma_mae),
                e.map(|e| e.normal_deg),
                e.map(|e| e.anisotropy_deg),
            ] {
                row.push(fmt(v));
            }
        }
        out += &(row.join(",") + "\n");
    }
    out
}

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
/// output rules (SPEC 10; `opts` says whether an earlier report is replaced),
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
