//! A report in shards: `eval --shard K/N` evaluates shard K's materials into a
//! part, and `eval --merge` puts the parts back together into the report one
//! `eval` of the whole set writes, number for number (the materials are
//! evaluated one by one either way and sorted by the same total order).

use super::{FitRoles, MaterialReport, REPORT_FORMAT, REPORT_VERSION, Report, figure2_order};
use crate::io::error::{FormatError, Result};
use crate::io::shard::{Shard, shard_materials};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `format` of a report part.
pub const REPORT_PART_FORMAT: &str = crate::io::markers::REPORT_PART_FORMAT;

/// One shard's part of a report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportPart {
    /// Always [`REPORT_PART_FORMAT`].
    pub format: String,
    /// Always the report's [`REPORT_VERSION`].
    pub version: u32,
    /// The set folder.
    pub set: String,
    /// The fits used for each role.
    pub fits: FitRoles,
    /// Which shard (`K/N`).
    pub shard: String,
    /// Every material of the set when the part was made (by folder name), so
    /// that a merge can tell a missing part or a set that changed.
    pub set_materials: Vec<String>,
    /// This shard's materials, in set order.
    pub materials: Vec<MaterialReport>,
}

fn folder_name(p: &Path) -> String {
    p.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}

/// Evaluates the materials of `shard` of `set` (each restricted to `region`
/// where given, as `evaluate_set_in`).
pub fn evaluate_shard(
    set: &Path,
    roles: &FitRoles,
    shard: Shard,
    region: Option<&str>,
    progress: &(dyn Fn(usize, usize, f32) -> bool + Sync),
) -> Result<ReportPart> {
    let all = shard_materials(set, Shard::ALL)?;
    let dirs = shard.pick(&all);
    // The set as an absolute, resolved path: parts made with `--set S` and
    // `--set /abs/S` are of one set, and a merge run from anywhere finds it.
    let set_abs = std::fs::canonicalize(set).unwrap_or_else(|_| set.to_path_buf());
    Ok(ReportPart {
        format: REPORT_PART_FORMAT.into(),
        version: REPORT_VERSION,
        set: set_abs.display().to_string(),
        fits: roles.clone(),
        shard: shard.to_string(),
        set_materials: all.iter().map(|d| folder_name(d)).collect(),
        materials: super::evaluate_materials(&dirs, roles, region, progress)?,
    })
}

/// Reads a part file.
pub fn read_part(path: &Path) -> Result<ReportPart> {
    let len = std::fs::metadata(path)
        .map_err(|e| FormatError::io(path, "cannot read", e))?
        .len();
    if len > 256 << 20 {
        return Err(FormatError::Implausible {
            path: path.into(),
            what: format!("a report part of {len} bytes"),
        });
    }
    let text = crate::io::bounded::read_text(path, crate::io::bounded::JSON_LIMIT)?;
    let part: ReportPart = serde_json::from_str(&text).map_err(|e| {
        FormatError::invalid(
            path,
            format!("not a report part of this program (eval --shard): {e}"),
        )
    })?;
    if part.format != REPORT_PART_FORMAT || part.version != REPORT_VERSION {
        return Err(FormatError::invalid(
            path,
            format!(
                "format {:?} version {}; expected {REPORT_PART_FORMAT:?} version {REPORT_VERSION}",
                part.format, part.version
            ),
        ));
    }
    Ok(part)
}

/// Merges the parts in `paths` into the report of the whole set. Every shard
/// 1..=N of one set, one roles pair and one listing of the set must be there
/// exactly once; anything else is an error naming the part.
pub fn merge_parts(paths: &[PathBuf]) -> Result<Report> {
    let Some(first_path) = paths.first() else {
        return Err(FormatError::invalid(
            Path::new("--merge"),
            "no report parts given",
        ));
    };
    let parts = paths
        .iter()
        .map(|p| read_part(p).map(|part| (p, part)))
        .collect::<Result<Vec<_>>>()?;
    let first = &parts[0].1;
    let count = first
        .shard
        .parse::<Shard>()
        .map_err(|e| FormatError::invalid(first_path, format!("shard: {e}")))?
        .count;
    let mut seen = vec![None::<&PathBuf>; count];
    for (path, part) in &parts {
        let shard = part
            .shard
            .parse::<Shard>()
            .map_err(|e| FormatError::invalid(path, format!("shard: {e}")))?;
        let differs = |what: &str| {
            FormatError::invalid(
                path,
                format!(
                    "{what} differs from {} (parts of different runs?)",
                    first_path.display()
                ),
            )
        };
        if shard.count != count {
            return Err(differs("the shard count"));
        }
        let resolved = |s: &str| std::fs::canonicalize(s).unwrap_or_else(|_| PathBuf::from(s));
        if part.set != first.set && resolved(&part.set) != resolved(&first.set) {
            return Err(differs("the set"));
        }
        if part.fits != first.fits {
            return Err(differs("the fit roles"));
        }
        if part.set_materials != first.set_materials {
            return Err(differs("the set's list of materials"));
        }
        if let Some(other) = seen[shard.index - 1].replace(path) {
            return Err(FormatError::invalid(
                path,
                format!("shard {shard} is also in {}", other.display()),
            ));
        }
        let want = shard.pick(&first.set_materials);
        let got: Vec<String> = part.materials.iter().map(|m| m.name.clone()).collect();
        if got != want {
            return Err(FormatError::invalid(
                path,
                format!("shard {shard} should hold {want:?}, holds {got:?}"),
            ));
        }
    }
    if let Some(k) = seen.iter().position(Option::is_none) {
        return Err(FormatError::invalid(
            first_path,
            format!("shard {}/{count} is missing among the parts given", k + 1),
        ));
    }
    let (set, fits) = (first.set.clone(), first.fits.clone());
    let mut materials: Vec<MaterialReport> = parts
        .into_iter()
        .flat_map(|(_, part)| part.materials)
        .collect();
    materials.sort_by(figure2_order);
    Ok(Report {
        format: REPORT_FORMAT.into(),
        version: REPORT_VERSION,
        set,
        fits,
        materials,
    })
}
