//! The plausible physical size of a map or material, checked where it is read
//! (a maps folder's `fit.json`, an AxF's `WidthMM`/`HeightMM`), so that the
//! file that claims it is the one blamed.

use super::error::{FormatError, Result};
use std::path::Path;

/// The plausible physical size of a map, per side (docs/formats.md#maps-folder: mm): 0.1 mm to 10 m.
pub const SIZE_MM_RANGE: (f32, f32) = (0.1, 10_000.0);

/// Checks a map's physical size (a zero or absurd size would make every
/// position, and so every rendering, wrong).
pub fn check_sizes_mm(path: &Path, width_mm: f32, height_mm: f32) -> Result<()> {
    for (what, v) in [("width_mm", width_mm), ("height_mm", height_mm)] {
        if !(v.is_finite() && (SIZE_MM_RANGE.0..=SIZE_MM_RANGE.1).contains(&v)) {
            return Err(FormatError::invalid(
                path,
                format!(
                    "{what} is {v}, expected a physical size from {} mm to {} mm",
                    SIZE_MM_RANGE.0, SIZE_MM_RANGE.1
                ),
            ));
        }
    }
    Ok(())
}
