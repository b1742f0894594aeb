//! `eval`'s mean FLIP per material (docs/metrics.md#perceptual-errors).

use crate::io::error::{FormatError, Result};
use crate::io::ubofab::Material;
use crate::metrics::perceptual::{FLIP_IMAGES, Source, mean_flip};
use crate::model::SvbrdfMaps;
use std::collections::BTreeMap;

/// The mean FLIP of each pair `eval` reports MAD for (REF vs OURS, the
/// measurement vs each fit, and the measurement vs the truth where known),
/// keyed as `mad`; pairs whose fits are missing are left out.
pub(super) fn flip_numbers(
    material: &Material,
    (reference, learned, truth): (
        Option<&SvbrdfMaps>,
        Option<&SvbrdfMaps>,
        Option<&SvbrdfMaps>,
    ),
    within: Option<&[bool]>,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Result<BTreeMap<String, f64>> {
    let mut keys = Vec::new();
    let mut pairs = Vec::new();
    if let (Some(r), Some(l)) = (reference, learned) {
        keys.push("learned_reference");
        pairs.push((Source::Fit(r), Source::Fit(l)));
    }
    for (key, fit) in [
        ("measured_reference", reference),
        ("measured_learned", learned),
        (super::NOISE_FLOOR, truth),
    ] {
        if let Some(f) = fit {
            keys.push(key);
            pairs.push((Source::Measured, Source::Fit(f)));
        }
    }
    if pairs.is_empty() {
        return Ok(BTreeMap::new());
    }
    let means = mean_flip(material, &pairs, FLIP_IMAGES, within, progress).ok_or_else(|| {
        FormatError::Cancelled {
            path: material.files.dir.clone(),
        }
    })?;
    Ok(keys
        .into_iter()
        .zip(means)
        .filter_map(|(k, m)| Some((k.to_string(), m?)))
        .collect())
}
