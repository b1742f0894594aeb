//! The virtual scanner (SPEC 6): writes simulated test sets in the scanner layout
//! with their ground-truth fits. A stand-in for a real TAC7-class device; every
//! other module reads the geometry it used from the calibration files it writes.

pub mod families;
pub mod rig;
pub mod rng;
pub mod scanner;
pub mod texture_sets;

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
}

impl Default for SetSpec {
    fn default() -> Self {
        Self {
            materials: 8,
            size: 128,
            seed: 2019,
            settings: ScanSettings::default(),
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

/// Simulates a whole set into `out/matNNNN/`; `progress(done, total, fraction)`
/// reports materials done and the current one's progress, and returns false to
/// cancel. Returns the material folders.
pub fn simulate_set(
    out: &Path,
    spec: &SetSpec,
    progress: &mut dyn FnMut(usize, usize, f32) -> bool,
) -> Result<Vec<PathBuf>> {
    let mut dirs = Vec::new();
    for k in 0..spec.materials {
        let id = format!("mat{:04}", k + 1);
        let dir = out.join(&id);
        let family = family_of(k);
        let seed = material_seed(spec.seed, k);
        let maps = families::generate(family, spec.size, seed);
        scanner::scan_material(&dir, &id, family, &maps, seed, &spec.settings, &mut |f| {
            progress(k, spec.materials, f)
        })?;
        dirs.push(dir);
    }
    progress(spec.materials, spec.materials, 1.0);
    Ok(dirs)
}
