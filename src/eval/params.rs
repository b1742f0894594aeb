//! `eval`'s parameter errors between fits (docs/metrics.md#parameter-errors),
//! and the report's empty material.

use super::MaterialReport;
use crate::io::ubofab::Material;
use crate::metrics::ParamErrors;
use crate::model::{FitRole, SvbrdfMaps};
use std::collections::BTreeMap;

/// The parameter errors of each pair of fits present (against the truth also
/// over shadowed and clean pixels), over the pixels `within` marks where
/// given.
pub(super) fn param_numbers(
    material: &Material,
    (reference, learned, truth): (
        Option<&SvbrdfMaps>,
        Option<&SvbrdfMaps>,
        Option<&SvbrdfMaps>,
    ),
    within: Option<&[bool]>,
) -> BTreeMap<String, ParamErrors> {
    let (w, h) = (material.width, material.height);
    let mut params = BTreeMap::new();
    let pairs = [
        ("reference_vs_ground_truth", reference, truth),
        ("learned_vs_ground_truth", learned, truth),
        ("learned_vs_reference", learned, reference),
    ];
    for (key, a, b) in pairs {
        if let (Some(a), Some(b)) = (a, b)
            && let Some(e) = crate::metrics::param_errors_where(a, b, within)
        {
            params.insert(key.to_string(), e);
        }
    }
    // Against ground truth, also split by region: pixels where some observation
    // is masked or in a cast shadow (what the patch network is for) and the rest.
    if truth.is_some() && (reference.is_some() || learned.is_some()) {
        use rayon::prelude::*;
        let src = crate::fit::observations::ScannerSource::new(material);
        let inside = |i: usize| within.is_none_or(|m| m[i]);
        let clean: Vec<bool> = (0..w * h)
            .into_par_iter()
            .map(|i| {
                use crate::fit::observations::ObservationSource;
                inside(i) && src.clean(i % w, i / w)
            })
            .collect();
        let shadowed: Vec<bool> = (0..w * h).map(|i| inside(i) && !clean[i]).collect();
        for (name, fit) in [
            (FitRole::Reference.name(), reference),
            (FitRole::Learned.name(), learned),
        ] {
            if let (Some(a), Some(b)) = (fit, truth) {
                for (region, mask) in [("shadowed", &shadowed), ("clean", &clean)] {
                    if let Some(e) = crate::metrics::param_errors_where(a, b, Some(mask)) {
                        params.insert(format!("{name}_vs_ground_truth_{region}"), e);
                    }
                }
            }
        }
    }
    params
}

impl MaterialReport {
    /// A material with no numbers and one problem.
    #[must_use]
    pub fn with_problem(name: String, problem: String) -> Self {
        Self {
            problems: vec![problem],
            ..Self::empty(name)
        }
    }

    /// A material with no numbers.
    #[must_use]
    pub fn empty(name: String) -> Self {
        Self {
            name,
            observations: 0,
            normaliser: None,
            mad: BTreeMap::new(),
            rmse: BTreeMap::new(),
            params: BTreeMap::new(),
            problems: Vec::new(),
            held_out: None,
            uncertainty: BTreeMap::new(),
            regions: None,
            lls: None,
            flip: BTreeMap::new(),
            region: None,
        }
    }
}
