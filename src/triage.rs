//! Failure triage of a test set: per material a flag and a free-text note,
//! saved as `triage.json` in the set folder (atomic writes, a versioned format,
//! fields this version does not know kept as they were), and a CSV export with
//! the metrics.

use crate::eval::MaterialReport;
use crate::io::error::{FormatError, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The format name in the file.
pub const TRIAGE_FORMAT: &str = "svbrdf-inspector triage";
/// The version this program writes; it reads this one and older.
pub const TRIAGE_VERSION: u32 = 1;
/// The file name in the set folder.
pub const TRIAGE_FILE: &str = "triage.json";

/// A material's verdict.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Flag {
    /// Not looked at yet.
    #[default]
    Unchecked,
    /// The learned fit is fine.
    Ok,
    /// The learned fit fails here.
    Failure,
    /// Someone should look again.
    NeedsALook,
}

impl Flag {
    /// Every flag, in menu order.
    pub const ALL: [Self; 4] = [Self::Unchecked, Self::Ok, Self::Failure, Self::NeedsALook];

    /// As shown and exported.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::Unchecked => "unchecked",
            Self::Ok => "ok",
            Self::Failure => "failure",
            Self::NeedsALook => "needs a look",
        }
    }
}

/// One material's entry.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// The verdict.
    #[serde(default)]
    pub flag: Flag,
    /// Free text.
    #[serde(default)]
    pub note: String,
    /// Fields of a newer version, kept.
    #[serde(flatten)]
    pub other: BTreeMap<String, serde_json::Value>,
}

/// The most bytes `triage.json` may hold (4 MiB: thousands of materials with
/// notes).
pub const TRIAGE_LIMIT: u64 = 4 << 20;

/// The triage of a set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Triage {
    /// Always [`TRIAGE_FORMAT`].
    pub format: String,
    /// The version that wrote it.
    pub version: u32,
    /// Per material folder name.
    #[serde(default)]
    pub materials: BTreeMap<String, Entry>,
    /// Fields of a newer version, kept.
    #[serde(flatten)]
    pub other: BTreeMap<String, serde_json::Value>,
}

impl Default for Triage {
    fn default() -> Self {
        Self {
            format: TRIAGE_FORMAT.into(),
            version: TRIAGE_VERSION,
            materials: BTreeMap::new(),
            other: BTreeMap::new(),
        }
    }
}

/// The header row of the exported `triage.csv` (how an earlier export of ours
/// is recognised).
pub const CSV_HEADER: &str = crate::io::output::TRIAGE_CSV_HEADER;

impl Triage {
    /// The file of a set folder.
    #[must_use]
    pub fn path(set_dir: &Path) -> PathBuf {
        set_dir.join(TRIAGE_FILE)
    }

    /// Reads a set's triage; a missing file is an empty triage, a damaged or
    /// foreign one an error (it is never silently replaced).
    pub fn load(set_dir: &Path) -> Result<Self> {
        let path = Self::path(set_dir);
        if std::fs::symlink_metadata(&path).is_err() {
            return Ok(Self::default());
        }
        // Notes are a few lines each: a file far larger is not a triage of ours
        // (and a huge note would only choke the window).
        let bytes = crate::io::bounded::read_bytes(&path, TRIAGE_LIMIT)?;
        let t: Self = serde_json::from_slice(&bytes)
            .map_err(|e| FormatError::invalid(&path, format!("not a triage file: {e}")))?;
        if t.format != TRIAGE_FORMAT {
            return Err(FormatError::invalid(
                &path,
                format!("format {:?}, expected {TRIAGE_FORMAT:?}", t.format),
            ));
        }
        if t.version > TRIAGE_VERSION {
            return Err(FormatError::UnknownVersion {
                path,
                what: "triage version",
                found: t.version.to_string(),
                supported: format!("1..={TRIAGE_VERSION}"),
            });
        }
        Ok(t)
    }

    /// Writes it atomically into the set folder.
    pub fn save(&self, set_dir: &Path) -> Result<()> {
        let mut out = self.clone();
        out.format = TRIAGE_FORMAT.into();
        out.version = TRIAGE_VERSION;
        let json = serde_json::to_vec_pretty(&out)
            .map_err(|e| FormatError::invalid(Self::path(set_dir), e.to_string()))?;
        crate::io::atomic::write_bytes_atomically(&Self::path(set_dir), &json)
    }

    /// The entry of a material (default when none).
    #[must_use]
    pub fn get(&self, material: &str) -> Entry {
        self.materials.get(material).cloned().unwrap_or_default()
    }

    /// CSV with one row per material of `reports` (in their order): the
    /// figure-2 numbers, the likely-failure score, the flag and the note.
    #[must_use]
    pub fn to_csv(&self, reports: &[(&MaterialReport, Option<f64>)]) -> String {
        use std::fmt::Write as _;
        let mut out = String::from(CSV_HEADER);
        let num = |m: &BTreeMap<String, f64>, k: &str| {
            m.get(k).map_or_else(String::new, |v| format!("{v:.6}"))
        };
        for (r, score) in reports {
            let e = self.get(&r.name);
            let note = e.note.replace('"', "\"\"");
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},\"{note}\"",
                r.name,
                num(&r.mad, "learned_reference"),
                num(&r.mad, "measured_reference"),
                num(&r.mad, "measured_learned"),
                num(&r.rmse, "learned_reference"),
                num(&r.rmse, "measured_reference"),
                num(&r.rmse, "measured_learned"),
                score.map_or_else(String::new, |s| format!("{s:.6}")),
                e.flag.label(),
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_keeps_unknown_fields() {
        let dir = std::env::temp_dir().join(format!("svbrdf-triage-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(Triage::load(&dir).unwrap(), Triage::default());
        // A file from a later minor revision with fields we do not know.
        std::fs::write(
            Triage::path(&dir),
            r#"{"format": "svbrdf-inspector triage", "version": 1, "reviewer": "ak",
                "materials": {"mat0002": {"flag": "failure", "note": "lobe \"too\" wide", "region": [1, 2]}}}"#,
        )
        .unwrap();
        let mut t = Triage::load(&dir).unwrap();
        assert_eq!(t.get("mat0002").flag, Flag::Failure);
        t.materials.entry("mat0001".into()).or_default().flag = Flag::Ok;
        t.save(&dir).unwrap();
        let back = Triage::load(&dir).unwrap();
        assert_eq!(back, t);
        assert_eq!(back.other["reviewer"], "ak");
        assert_eq!(
            back.materials["mat0002"].other["region"],
            serde_json::json!([1, 2])
        );
        let csv = back.to_csv(&[]);
        assert!(csv.starts_with("material,"));
        // Damaged: an error, and the file is left alone.
        std::fs::write(Triage::path(&dir), b"{ nope").unwrap();
        assert!(
            Triage::load(&dir)
                .unwrap_err()
                .to_string()
                .contains("triage.json")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
