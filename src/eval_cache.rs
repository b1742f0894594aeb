//! A cache of per-material evaluation reports keyed by their inputs: the
//! identity (name, size, modification time) of every measurement file of the
//! material and of the fits in each role, and the roles. A changed or refitted
//! input gives a new key, so a stale report is never shown. Entries are small
//! JSON files, written atomically; an unreadable entry is a miss.

use crate::eval::{FitRoles, MaterialReport};
use crate::io::fits::fit_path;
use crate::model::FitRole;
use serde::{Deserialize, Serialize};
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};

/// Bump when [`MaterialReport`]'s meaning changes.
const CACHE_VERSION: u32 = 8;

#[derive(Serialize, Deserialize)]
struct Entry {
    version: u32,
    key: String,
    report: MaterialReport,
}

fn identity(path: &Path, out: &mut String) {
    use std::fmt::Write as _;
    if let Ok(meta) = std::fs::metadata(path) {
        let mtime = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos());
        let _ = write!(out, "{}:{}:{mtime};", path.display(), meta.len());
    } else {
        let _ = write!(out, "{}:missing;", path.display());
    }
}

/// The key of a material's report: its measurement files and the fits of
/// both roles.
#[must_use]
pub fn key(material_dir: &Path, roles: &FitRoles) -> String {
    let mut out = format!("v{CACHE_VERSION};{}|{};", roles.reference, roles.learned);
    let mut files: Vec<PathBuf> = std::fs::read_dir(material_dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    for f in &files {
        identity(f, &mut out);
    }
    for name in [
        &roles.reference,
        &roles.learned,
        &FitRole::GroundTruth.name().to_string(),
    ] {
        let p = fit_path(material_dir, name);
        if p.is_dir() {
            identity(&p.join("fit.json"), &mut out);
        } else {
            identity(&p, &mut out);
        }
    }
    out
}

fn entry_path(cache_dir: &Path, key: &str) -> PathBuf {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    key.hash(&mut h);
    cache_dir.join(format!("{:016x}.json", h.finish()))
}

/// The cached report for `key`, if any.
#[must_use]
pub fn get(cache_dir: &Path, key: &str) -> Option<MaterialReport> {
    let bytes = std::fs::read(entry_path(cache_dir, key)).ok()?;
    let e: Entry = serde_json::from_slice(&bytes).ok()?;
    (e.version == CACHE_VERSION && e.key == key).then_some(e.report)
}

/// Stores a report (errors are ignored: a cache is a convenience).
pub fn put(cache_dir: &Path, key: &str, report: &MaterialReport) {
    let e = Entry {
        version: CACHE_VERSION,
        key: key.to_string(),
        report: report.clone(),
    };
    if let Ok(json) = serde_json::to_vec(&e) {
        let _ = std::fs::create_dir_all(cache_dir);
        let _ = crate::io::atomic::write_bytes_atomically(&entry_path(cache_dir, key), &json);
    }
}
