//! Named regions saved with a set: `regions.json` beside `triage.json`
//! (docs/formats.md#regions), written atomically, versioned, fields and
//! entries this version cannot read kept as they were.

use super::region::{Rect, RegionError};
use crate::io::error::{FormatError, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The format name in the file.
pub const REGIONS_FORMAT: &str = "svbrdf-inspector regions";
/// The version this program writes; it reads this one and older.
pub const REGIONS_VERSION: u32 = 1;
/// The file name in the set folder.
pub const REGIONS_FILE: &str = "regions.json";
/// The most bytes `regions.json` may hold (4 MiB).
pub const REGIONS_LIMIT: u64 = 4 << 20;

/// One saved region of a material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SavedRegion {
    /// Its name (unique per material).
    pub name: String,
    /// The rectangle.
    #[serde(flatten)]
    pub rect: Rect,
    /// The width and height of the material it was drawn on.
    pub material_size: [usize; 2],
}

/// A set's regions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Regions {
    /// Always [`REGIONS_FORMAT`].
    pub format: String,
    /// The version that wrote it.
    pub version: u32,
    /// Per material folder name, its regions as stored (an entry this version
    /// cannot read is kept, and reported by [`Regions::of`]).
    #[serde(default)]
    pub materials: BTreeMap<String, Vec<serde_json::Value>>,
    /// Fields of a newer version, kept.
    #[serde(flatten)]
    pub other: BTreeMap<String, serde_json::Value>,
}

impl Default for Regions {
    fn default() -> Self {
        Self {
            format: REGIONS_FORMAT.into(),
            version: REGIONS_VERSION,
            materials: BTreeMap::new(),
            other: BTreeMap::new(),
        }
    }
}

impl Regions {
    /// The file of a set folder.
    #[must_use]
    pub fn path(set_dir: &Path) -> PathBuf {
        set_dir.join(REGIONS_FILE)
    }

    /// Reads a set's regions; a missing file is none, a damaged or foreign
    /// one an error naming it (it is never silently replaced).
    pub fn load(set_dir: &Path) -> Result<Self> {
        let path = Self::path(set_dir);
        if std::fs::symlink_metadata(&path).is_err() {
            return Ok(Self::default());
        }
        let bytes = crate::io::bounded::read_bytes(&path, REGIONS_LIMIT)?;
        let r: Self = serde_json::from_slice(&bytes)
            .map_err(|e| FormatError::invalid(&path, format!("not a regions file: {e}")))?;
        if r.format != REGIONS_FORMAT {
            return Err(FormatError::invalid(
                &path,
                format!("format {:?}, expected {REGIONS_FORMAT:?}", r.format),
            ));
        }
        if r.version > REGIONS_VERSION {
            return Err(FormatError::UnknownVersion {
                path,
                what: "regions version",
                found: r.version.to_string(),
                supported: format!("1..={REGIONS_VERSION}"),
            });
        }
        Ok(r)
    }

    /// Writes it atomically into the set folder.
    pub fn save(&self, set_dir: &Path) -> Result<()> {
        let mut out = self.clone();
        out.format = REGIONS_FORMAT.into();
        out.version = REGIONS_VERSION;
        let json = serde_json::to_vec_pretty(&out)
            .map_err(|e| FormatError::invalid(Self::path(set_dir), e.to_string()))?;
        crate::io::atomic::write_bytes_atomically(&Self::path(set_dir), &json)
    }

    /// A material's regions, and a line for each stored entry that is not a
    /// region this version reads (kept in the file).
    #[must_use]
    pub fn of(&self, material: &str) -> (Vec<SavedRegion>, Vec<String>) {
        let mut ok = Vec::new();
        let mut problems = Vec::new();
        for (k, v) in self
            .materials
            .get(material)
            .into_iter()
            .flatten()
            .enumerate()
        {
            match serde_json::from_value::<SavedRegion>(v.clone()) {
                Ok(r) => ok.push(r),
                Err(e) => problems.push(format!(
                    "{REGIONS_FILE}: {material}'s region {} is not readable ({e}); kept as it is",
                    k + 1
                )),
            }
        }
        (ok, problems)
    }

    /// Adds a region to a material, replacing the one of the same name.
    pub fn put(&mut self, material: &str, region: &SavedRegion) {
        let list = self.materials.entry(material.into()).or_default();
        let value = serde_json::to_value(region).unwrap_or_default();
        if let Some(slot) = list
            .iter_mut()
            .find(|v| v.get("name").and_then(|n| n.as_str()) == Some(region.name.as_str()))
        {
            *slot = value;
        } else {
            list.push(value);
        }
    }

    /// Removes a material's region by name; whether there was one.
    pub fn remove(&mut self, material: &str, name: &str) -> bool {
        let Some(list) = self.materials.get_mut(material) else {
            return false;
        };
        let before = list.len();
        list.retain(|v| v.get("name").and_then(|n| n.as_str()) != Some(name));
        before != list.len()
    }

    /// The rows of a CSV of every readable region: material, name, x, y, w, h,
    /// and the material size it was drawn on.
    #[must_use]
    pub fn to_csv(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::from(crate::io::markers::REGIONS_CSV_HEADER);
        for m in self.materials.keys() {
            for r in self.of(m).0 {
                let _ = writeln!(
                    out,
                    "{},\"{}\",{},{},{},{},{},{}",
                    m,
                    r.name.replace('"', "\"\""),
                    r.rect.x,
                    r.rect.y,
                    r.rect.w,
                    r.rect.h,
                    r.material_size[0],
                    r.material_size[1]
                );
            }
        }
        out
    }
}

/// A region a user named for a material of `width` x `height` px: `X,Y,W,H`
/// (clamped to the image, with a note where it was cut) or the name of one
/// saved in the set's `regions.json` (refused where it was drawn on a material
/// of another size).
///
/// # Errors
/// A malformed, empty or outside rectangle, an unknown name, another size, or
/// a damaged regions file.
pub fn resolve(
    set_dir: &Path,
    material: &str,
    (width, height): (usize, usize),
    spec: &str,
) -> std::result::Result<(Rect, Option<String>), String> {
    let looks_like_numbers = spec.contains(',');
    let rect = if looks_like_numbers {
        Rect::parse(spec).map_err(|e| e.to_string())?
    } else {
        let regions = Regions::load(set_dir).map_err(|e| e.to_string())?;
        let (saved, _) = regions.of(material);
        let Some(r) = saved.into_iter().find(|r| r.name == spec) else {
            return Err(format!(
                "{}: {material} has no region named {spec:?} (a region is X,Y,W,H in pixels or a saved name)",
                Regions::path(set_dir).display()
            ));
        };
        if r.material_size != [width, height] {
            return Err(format!(
                "region {spec:?} was drawn on a {} x {} px material; {material} is {width} x {height} px",
                r.material_size[0], r.material_size[1]
            ));
        }
        r.rect
    };
    let (cut, was_cut) = rect
        .clamped(width, height)
        .map_err(|e: RegionError| format!("{material}: {e}"))?;
    Ok((
        cut,
        was_cut.then(|| format!("{material}: region {rect} cut to the image: {cut}")),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_round_trip_keep_what_they_cannot_read_and_refuse_damage() {
        let dir = std::env::temp_dir().join(format!("svbrdf-regions-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(Regions::load(&dir).unwrap(), Regions::default());
        // A file with an entry this version cannot read and a field it does not know.
        std::fs::write(
            Regions::path(&dir),
            r#"{"format": "svbrdf-inspector regions", "version": 1, "author": "ak",
                "materials": {"mat0001": [{"name": "stain", "x": 1, "y": 2, "w": 3, "h": 4, "material_size": [32, 32]},
                                          {"name": "lasso", "points": [[1, 2], [3, 4]]}]}}"#,
        )
        .unwrap();
        let mut r = Regions::load(&dir).unwrap();
        let (ok, problems) = r.of("mat0001");
        assert_eq!(ok.len(), 1);
        assert_eq!(
            ok[0].rect,
            Rect {
                x: 1,
                y: 2,
                w: 3,
                h: 4
            }
        );
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(problems[0].contains("region 2"), "{problems:?}");
        r.put(
            "mat0001",
            &SavedRegion {
                name: "crossing".into(),
                rect: Rect {
                    x: 0,
                    y: 0,
                    w: 8,
                    h: 8,
                },
                material_size: [32, 32],
            },
        );
        r.save(&dir).unwrap();
        let back = Regions::load(&dir).unwrap();
        assert_eq!(back, r);
        assert_eq!(
            back.materials["mat0001"].len(),
            3,
            "the unreadable entry is kept"
        );
        assert_eq!(back.other["author"], "ak");
        assert!(back.to_csv().contains("mat0001,\"crossing\",0,0,8,8,32,32"));
        // By name, by numbers, cut, another size, unknown.
        assert_eq!(
            resolve(&dir, "mat0001", (32, 32), "stain").unwrap(),
            (
                Rect {
                    x: 1,
                    y: 2,
                    w: 3,
                    h: 4
                },
                None
            )
        );
        let (cut, note) = resolve(&dir, "mat0001", (32, 32), "30,30,8,8").unwrap();
        assert_eq!(
            cut,
            Rect {
                x: 30,
                y: 30,
                w: 2,
                h: 2
            }
        );
        assert!(note.unwrap().contains("cut"));
        let e = resolve(&dir, "mat0001", (64, 64), "stain").unwrap_err();
        assert!(e.contains("32 x 32") && e.contains("64 x 64"), "{e}");
        let e = resolve(&dir, "mat0001", (32, 32), "nope").unwrap_err();
        assert!(e.contains("regions.json") && e.contains("nope"), "{e}");
        assert!(resolve(&dir, "mat0001", (32, 32), "40,0,2,2").is_err());
        let mut r2 = back.clone();
        assert!(r2.remove("mat0001", "stain"));
        assert!(!r2.remove("mat0001", "stain"));
        // Damaged: an error naming the file, and the file left alone.
        std::fs::write(Regions::path(&dir), b"{ nope").unwrap();
        let e = Regions::load(&dir).unwrap_err().to_string();
        assert!(e.contains("regions.json"), "{e}");
        assert_eq!(std::fs::read(Regions::path(&dir)).unwrap(), b"{ nope");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
