//! What the fits' error bars say in a report: each role's summaries per
//! parameter, and the failure ranking's regions by the error bars.

use crate::io::ubofab::Material;
use crate::model::FitRole;
use crate::model::SvbrdfMaps;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Per fit role, per parameter: the median and 95th percentile of its sd.
pub type Summaries = BTreeMap<String, BTreeMap<String, [f64; 2]>>;

/// The failure ranking's regions by what the error bars say of them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionCounts {
    /// Regions ranked.
    pub total: usize,
    /// Where the reference itself is unsure.
    pub ref_unsure: usize,
    /// Where the fits agree within their combined error bars.
    pub within_error: usize,
}

/// The median and 95th percentile of each standard deviation of `fit` over
/// its fully fitted pixels (validity 1); empty where it has no uncertainty.
#[must_use]
pub fn uncertainty_summary(fit: &SvbrdfMaps) -> BTreeMap<String, [f64; 2]> {
    use crate::model::maps::ParamSigma;
    let Some(u) = &fit.uncertainty else {
        return BTreeMap::new();
    };
    let full: Vec<&ParamSigma> = u
        .iter()
        .enumerate()
        .filter(|(i, _)| fit.validity.as_ref().is_none_or(|v| v[*i] > 0.99))
        .map(|(_, s)| s)
        .collect();
    let mut out = BTreeMap::new();
    if full.is_empty() {
        return out;
    }
    for (k, name) in ParamSigma::NAMES.iter().enumerate() {
        let mut v: Vec<f64> = full.iter().map(|s| f64::from(s.to_array()[k])).collect();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        out.insert((*name).to_string(), [at(0.5), at(0.95)]);
    }
    out
}

/// Each fit's error-bar summaries (per role, [`uncertainty_summary`]) and,
/// where the reference has error bars and both fits exist, the ranking's
/// regions by what they say ([`RegionCounts`]).
pub(super) fn error_bar_numbers(
    material: &Material,
    reference: Option<&SvbrdfMaps>,
    learned: Option<&SvbrdfMaps>,
) -> (Summaries, Option<RegionCounts>) {
    let mut uncertainty = BTreeMap::new();
    for (role, fit) in [
        (FitRole::Reference.name(), reference),
        (FitRole::Learned.name(), learned),
    ] {
        if let Some(f) = fit {
            let s = uncertainty_summary(f);
            if !s.is_empty() {
                uncertainty.insert(role.to_string(), s);
            }
        }
    }
    let regions = match (reference, learned) {
        (Some(r), Some(l)) if r.uncertainty.is_some() => {
            let rk = crate::ranking::rank_material(material, r, l, 4, 8);
            Some(RegionCounts {
                total: rk.regions.len(),
                ref_unsure: rk.ref_unsure_regions(),
                within_error: rk.regions.iter().filter(|g| g.explained_by_error()).count(),
            })
        }
        _ => None,
    };
    (uncertainty, regions)
}
