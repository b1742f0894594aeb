//! The virtual scanner (docs/fitting.md#simulator): writes simulated test sets in the scanner layout
//! with their ground-truth fits. A stand-in for a real TAC7-class device; every
//! other module reads the geometry it used from the calibration files it writes.

pub mod capture;
pub mod families;
pub mod rig;
pub mod rng;
pub mod scanner;
pub mod steep;
pub mod texture_sets;
pub mod truth;

use crate::io::error::Result;
pub use families::Family;
pub use scanner::ScanSettings;
use std::path::{Path, PathBuf};

/// What to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct SetSpec {
    /// Number of materials.
    pub materials: usize,
    /// Edge length in pixels (square materials).
    pub size: usize,
    /// Seed; the same seed gives the same bytes.
    pub seed: u64,
    /// Scanner settings.
    pub settings: ScanSettings,
    /// The materials' relief: their family's, or steep geometry in its place.
    pub geometry: steep::Geometry,
}

impl Default for SetSpec {
    fn default() -> Self {
        Self {
            materials: 8,
            size: 128,
            seed: 2019,
            settings: ScanSettings::default(),
            geometry: steep::Geometry::Family,
        }
    }
}

/// The family of material `index` of a set.
#[must_use]
pub fn family_of(index: usize) -> Family {
    Family::ALL[index % Family::ALL.len()]
}

/// The seed of material `index` of a set with seed `seed`.
#[must_use]
pub fn material_seed(seed: u64, index: usize) -> u64 {
    rng::mix(seed.wrapping_mul(1_000_003).wrapping_add(index as u64))
}

/// What `simulate.json` records: the settings that decide a material's bytes
/// (the number of materials is not among them: a rerun may add more).
fn set_marker(spec: &SetSpec) -> serde_json::Value {
    let s = &spec.settings;
    let mut marker = serde_json::json!({
        "format": "svbrdf-inspector-simulated-set",
        "size": spec.size,
        "seed": spec.seed,
        "settings": {
            "noise": s.noise,
            "shadow_residual": s.shadow_residual,
            "lls": s.lls,
            "truth": format!("{:?}", s.truth).to_lowercase(),
            "saturation": s.saturation,
            "led_error_mm": s.led_error_mm,
            "drift": s.drift,
        },
    });
    // Recorded only where it is not the family's, so sets simulated before the
    // option existed still resume.
    if spec.geometry != steep::Geometry::Family {
        marker["geometry"] = format!("{:?}", spec.geometry).into();
    }
    marker
}

/// Simulates a whole set into `out/matNNNN/`; `progress(done, total, fraction)`
/// reports materials done and the current one's progress, and returns false to
/// cancel. Returns the material folders.
///
/// Each material is built in a temporary folder beside its name and renamed into
/// place when complete, so a killed run never leaves half a material; a rerun
/// with the same settings keeps the materials that exist and simulates the
/// missing ones (the same seed gives the same bytes). `out/simulate.json` records
/// the settings; a folder simulated with others is refused.
pub fn simulate_set(
    out: &Path,
    spec: &SetSpec,
    progress: &mut dyn FnMut(usize, usize, f32) -> bool,
) -> Result<Vec<PathBuf>> {
    use crate::io::error::FormatError;
    let marker_path = out.join(crate::io::output::SET_MARKER);
    let marker = set_marker(spec);
    // A run killed while writing the marker left only its temporary.
    crate::io::output::recover(&marker_path)?;
    if std::fs::symlink_metadata(&marker_path).is_ok() {
        let text = crate::io::bounded::read_text(&marker_path, crate::io::bounded::JSON_LIMIT)?;
        let found: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        // Sets written before the settings were JSON fields recorded them as
        // one debug string: the same settings either way.
        let mut legacy = marker.clone();
        legacy["settings"] = format!("{:?}", spec.settings).into();
        if found != marker && found != legacy {
            return Err(FormatError::OutputRefused {
                path: out.into(),
                reason: format!(
                    "it holds a set simulated with other settings ({found}); choose a new folder"
                ),
            });
        }
    } else {
        std::fs::create_dir_all(out)
            .map_err(|e| FormatError::io(out, "cannot create folder", e))?;
        let text = serde_json::to_string_pretty(&marker)
            .map_err(|e| FormatError::invalid(&marker_path, e.to_string()))?;
        crate::io::atomic::write_bytes_atomically(&marker_path, text.as_bytes())?;
    }
    let mut dirs = Vec::new();
    for k in 0..spec.materials {
        let id = format!("mat{:04}", k + 1);
        let dir = out.join(&id);
        // Leftovers of a killed run (its half-built material) go first.
        crate::io::output::recover(&dir)?;
        if let Ok(meta) = std::fs::symlink_metadata(&dir) {
            // Renamed into place only when complete: this one is done, if it
            // is a material folder (not a file, a link or an empty folder
            // someone put under its name).
            if meta.is_dir() && crate::io::ubofab::is_material_dir(&dir) {
                dirs.push(dir);
                continue;
            }
            return Err(FormatError::OutputRefused {
                path: dir.clone(),
                reason: format!(
                    "the set's material {id} is {}, not a complete material of this run; move it away and run again to simulate it",
                    crate::io::output::describe(&dir)
                ),
            });
        }
        let tmp = out.join(format!(".{id}.tmp-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        let family = family_of(k);
        let seed = material_seed(spec.seed, k);
        let mut maps = families::generate(family, spec.size, seed);
        steep::apply(&mut maps, spec.geometry);
        let built =
            scanner::scan_material(&tmp, &id, family, &maps, seed, &spec.settings, &mut |f| {
                progress(k, spec.materials, f)
            })
            .and_then(|()| {
                std::fs::rename(&tmp, &dir)
                    .map_err(|e| FormatError::io(&dir, "cannot move the material into place", e))
            });
        if let Err(e) = built {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        dirs.push(dir);
    }
    progress(spec.materials, spec.materials, 1.0);
    Ok(dirs)
}
