//! The numbers beside the in-sample ones: each pair over the observations a
//! fit held out (`fit --hold-out`) and over the linear-light-source images no
//! fit reads.

use super::observed_pair_numbers;
use crate::io::error::{FormatError, Result};
use crate::io::ubofab::Material;
use crate::model::SvbrdfMaps;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A material's numbers split by hold-out (the fits' `fit --hold-out`): each
/// pair's MAD and RMSE over the observations its fits were fitted to and over
/// those they never saw, normalised as the in-sample numbers (docs/metrics.md#mad-and-rmse), and the
/// ratio held-out / fitted (a fit that only explains its inputs has a ratio
/// well above 1).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HeldOutNumbers {
    /// The hold-out rule per fit role (`reference`, `learned`) that had one.
    pub rules: BTreeMap<String, String>,
    /// Valid observations no compared fit held out.
    pub observations_fitted: u64,
    /// Valid observations every compared fit held out.
    pub observations_held_out: u64,
    /// MAD per pair over the fitted observations.
    pub mad_fitted: BTreeMap<String, f64>,
    /// MAD per pair over the held-out observations.
    pub mad_held_out: BTreeMap<String, f64>,
    /// RMSE per pair over the fitted observations.
    pub rmse_fitted: BTreeMap<String, f64>,
    /// RMSE per pair over the held-out observations.
    pub rmse_held_out: BTreeMap<String, f64>,
}

impl HeldOutNumbers {
    /// MAD held-out / fitted of `pair`, where both exist.
    #[must_use]
    pub fn mad_ratio(&self, pair: &str) -> Option<f64> {
        let f = *self.mad_fitted.get(pair)?;
        let h = *self.mad_held_out.get(pair)?;
        (f > 0.0).then(|| h / f)
    }
}

/// A material's pairs over its LLS images (docs/model.md#linear-light-source):
/// a test no fit was fitted to, normalised as the point-lit numbers.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LlsNumbers {
    /// Valid LLS observations compared.
    pub observations: u64,
    /// MAD per pair.
    pub mad: BTreeMap<String, f64>,
    /// RMSE per pair.
    pub rmse: BTreeMap<String, f64>,
}

/// The pairs over the LLS images of `material` (`Ok(None)` where it has
/// none or there is no normaliser).
pub(super) fn lls_numbers(
    material: &Material,
    (reference, learned, truth): (
        Option<&SvbrdfMaps>,
        Option<&SvbrdfMaps>,
        Option<&SvbrdfMaps>,
    ),
    normaliser: Option<f64>,
    within: Option<&[bool]>,
    progress: &(dyn Fn(f32) -> bool + Sync),
) -> Result<Option<LlsNumbers>> {
    let Some(n) = normaliser.filter(|_| material.lls.images() > 0) else {
        return Ok(None);
    };
    let c = crate::metrics::compare_lls(material, (reference, learned), within, progress)
        .ok_or_else(|| FormatError::Cancelled {
            path: material.files.dir.clone(),
        })?;
    let mut l = LlsNumbers {
        observations: c.observations,
        ..LlsNumbers::default()
    };
    for (key, m, r) in observed_pair_numbers(&c, n) {
        l.mad.insert(key.to_string(), m);
        l.rmse.insert(key.to_string(), r);
    }
    // The noise floor under the bar where the truth is known (as the
    // point-lit one, `super::NOISE_FLOOR`).
    if let Some(t) = truth {
        let floor = crate::metrics::compare_lls(material, (Some(t), None), within, &|_| true)
            .and_then(|f| f.measured_reference)
            .filter(|s| s.count > 0);
        if let Some(s) = floor {
            l.mad.insert(super::NOISE_FLOOR.to_string(), s.mad(n));
            l.rmse.insert(super::NOISE_FLOOR.to_string(), s.rmse(n));
        }
    }
    Ok(Some(l))
}
